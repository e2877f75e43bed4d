//! The `onboard` command line (clap derive). In the library so that tests can parse the
//! deployment files' command lines (`deploy/systemd/`) with the real parser.

use crate::weight_slot::SwapPolicy;
use clap::{Parser, Subcommand};
use shared::{Ablation, Preset, ScenarioSet};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "onboard",
    version,
    about = "UAV onboard daemon: actor-only inference over the UAV-ISAC world model"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Step the world model over a scenario's action list and print one JSON line per step (spec §5).
    Trace {
        /// Input JSON: cus, targets, [start, task, preset, ablation, interference], actions.
        #[arg(long)]
        scenario: PathBuf,
    },
    /// Fly an exported actor with its mean action on held-out scenarios (no server needed).
    Fly(FlyArgs),
    /// Join a fleet: fly the server's tasks with its weights, stream transitions back.
    Train(TrainArgs),
    /// Forward latency of every kernel, then a real-time run while weight updates arrive.
    Bench(BenchArgs),
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Timed forward calls per kernel.
    #[arg(long, default_value_t = 200_000)]
    pub iters: u64,
    /// Weight updates delivered during the real-time run.
    #[arg(long, default_value_t = 100)]
    pub swaps: u64,
    /// Control tick of the real-time run, microseconds.
    #[arg(long, default_value_t = 1000)]
    pub tick_us: u64,
    /// Gap between weight updates, milliseconds.
    #[arg(long, default_value_t = 30)]
    pub update_every_ms: u64,
    /// SCHED_FIFO priority of the control thread during the real-time run (0: default scheduling).
    #[arg(long, default_value_t = 10)]
    pub rt_priority: i32,
    /// Spin this many microseconds before each deadline instead of sleeping. Spinning a
    /// whole tick under SCHED_FIFO runs into the kernel's RT throttling (50 ms per second).
    #[arg(long, default_value_t = 150)]
    pub spin_us: u64,
}

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    #[command(flatten)]
    pub fleet: proto::link::FleetArgs,
    /// This UAV's actor id within the fleet.
    #[arg(long, default_value_t = 0)]
    pub actor_id: u32,
    /// Pace the control loop in real time (one step per δt / speed-up) and count deadline misses.
    #[arg(long)]
    pub realtime: bool,
    /// Speed-up of real-time pacing: 1000 gives a 1 ms tick for δt = 1 s.
    #[arg(long, default_value_t = 1.0, requires = "realtime")]
    pub speedup: f64,
    /// When new weights may replace the flying ones.
    #[arg(long, value_enum, default_value_t = SwapPolicy::AnyStep)]
    pub swap_at: SwapPolicy,
    /// Transitions per wire frame.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Weights to fly until the server's first update (safetensors).
    #[arg(long)]
    pub initial_weights: Option<PathBuf>,
    /// Exit after this many episodes.
    #[arg(long)]
    pub max_episodes: Option<u64>,
    /// Telemetry period in milliseconds.
    #[arg(long, default_value_t = 500)]
    pub telemetry_ms: u64,
    /// Seed of the exploration noise.
    #[arg(long, default_value_t = 0x5EED)]
    pub seed: u64,
    /// Run the control thread under SCHED_FIFO at this priority (1-99; needs root or CAP_SYS_NICE).
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// With --realtime, spin this many microseconds before each deadline instead of sleeping.
    #[arg(long, default_value_t = 150)]
    pub spin_us: u64,
    /// Longest a transition frame waits for room in the server's buffer before it is dropped
    /// and counted, ms. Default: 250 when free-running (the learner's pace throttles the
    /// actor), 1 with --realtime (a control step never waits on the link).
    #[arg(long)]
    pub send_timeout_ms: Option<u64>,
}

#[derive(Debug, clap::Args)]
pub struct FlyArgs {
    /// Who flies: an exported actor (--weights) or the non-learned mission planner.
    #[arg(long, value_enum, default_value_t = PolicyArg::Actor)]
    pub policy: PolicyArg,
    /// Actor weights (safetensors, as `server export` writes them); required with
    /// `--policy actor`.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// With `--policy planner`: steps it hovers over each CU after serving it (0: none).
    #[arg(long)]
    pub hover: Option<u32>,
    /// With `--policy planner`: cruise between nodes at this horizontal speed in m/s instead
    /// of V_eco (the demonstrations' planner flies 31).
    #[arg(long, value_name = "M/S")]
    pub cruise_mps: Option<f64>,
    /// With `--policy planner`: the factor on the sensing power that just meets Γ (default
    /// 1.1, the evaluation suite's planner; the demonstrations of `reference` use 2).
    #[arg(long, value_name = "FACTOR")]
    pub sensing_margin: Option<f64>,
    /// With `--policy planner`: price its transit speed at this EE, Mbit/J (slow where the
    /// channel is good, fast where it is poor, the cruise speed as the cap; `[demonstrations]
    /// ee_price_mbit_per_j`). Default: none, a constant cruise.
    #[arg(long, value_name = "MBIT/J")]
    pub ee_price: Option<f64>,
    /// With `--ee-price`: the slowest it flies between nodes, m/s (default 4).
    #[arg(long, value_name = "M/S", requires = "ee_price")]
    pub ee_floor: Option<f64>,
    /// With `--policy planner`: aim for a point of each target's service disc this share of
    /// its radius from the target, nearest the way on, instead of the target itself (in
    /// (0, 1); `[demonstrations] target_radius_share`).
    #[arg(long, value_name = "SHARE")]
    pub target_radius_share: Option<f64>,
    /// With `--policy planner`: switch the sensing power on this far (3-D, m) before the
    /// tracked target's service sphere, with the power that meets Γ at d_th times the margin
    /// (`[demonstrations] sensing_lead_m`). Default: 0, only inside it.
    #[arg(long, value_name = "M")]
    pub sensing_lead_m: Option<f64>,
    /// Planner: fly all 192 points of its knob grid on the same scenarios (the yardstick).
    #[arg(long, conflicts_with_all = ["weights", "hover", "cruise_mps", "sensing_margin",
        "ee_price", "target_radius_share", "sensing_lead_m", "step_speeds"])]
    pub planner_grid: bool,
    /// Number of scenarios from the seeded test set (ignored with --scenario-file).
    #[arg(long, default_value_t = 100)]
    pub scenarios: usize,
    /// Which seeded set --scenarios draws from.
    #[arg(long, value_enum, default_value_t = ScenarioSet::Test)]
    pub set: ScenarioSet,
    /// Scenarios from a file: one JSON object per line, the `trace` input without `actions`.
    #[arg(long, conflicts_with = "scenarios")]
    pub scenario_file: Option<PathBuf>,
    /// World preset. Default: the preset recorded in the weights file (`server train`
    /// records it), else paper.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Reward ablation: changes only reported returns.
    #[arg(long, value_enum, default_value_t = Ablation::None)]
    pub ablation: Ablation,
    /// End episodes that exceed the energy budget (the paper's E_max sweep).
    #[arg(long)]
    pub enforce_energy: bool,
    /// Energy budget E_max in joules.
    #[arg(long)]
    pub e_max_j: Option<f64>,
    /// Sensing-channel scale s_sens (the paper's zeta_sens sweep).
    #[arg(long)]
    pub sensing_scale: Option<f64>,
    /// Rate threshold of the satisfaction share, bit/s.
    #[arg(long, default_value_t = 25e6)]
    pub rate_threshold_bps: f64,
    /// Sensing threshold of the satisfaction share.
    #[arg(long, default_value_t = 1e10)]
    pub sensing_threshold: f64,
    /// One JSON line per episode, then one summary line.
    #[arg(long)]
    pub json: bool,
    /// With `--json`: each episode line also carries `speeds_mps`, the horizontal speed of
    /// every step (the paper's per-step speed distributions).
    #[arg(long, requires = "json")]
    pub step_speeds: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyArg {
    Actor,
    Planner,
}
