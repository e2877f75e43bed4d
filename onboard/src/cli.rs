//! The `onboard` command line (clap derive). In the library so that tests can parse the
//! deployment files' command lines (`deploy/systemd/`) with the real parser.

use crate::weight_slot::SwapPolicy;
use clap::{Parser, Subcommand, ValueEnum};
use shared::{Ablation, Preset, ScenarioSet};
use std::path::PathBuf;

// Help a person can read (issue 36): every flag and every value is one line of `--help`, and
// each subcommand's fits in 60 lines (`tests::every_help_fits_in_60_lines`). The notes behind
// the presets are in docs/presets.md, the planner's knobs in docs/fly.md. A flag whose values
// carry help of their own hides clap's value list and names the values in its help instead:
// otherwise `--help` switches to clap's long layout, three lines a flag and more. `term_width
// = 0`: one line a flag, however long, where clap would move every help under its flag.
#[derive(Debug, Parser)]
#[command(
    name = "onboard",
    version,
    term_width = 0,
    about = "UAV onboard daemon: actor-only inference over the UAV-ISAC world model"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Step the world model over a scenario's actions, one JSON line per step (spec §5).
    Trace {
        /// Input JSON: cus, targets, [start, task, preset, ablation, interference], actions.
        #[arg(long)]
        scenario: PathBuf,
    },
    /// Fly an exported actor with its mean action on held-out scenarios (no server needed).
    #[command(after_help = values_table::<Preset>("Presets (notes: docs/presets.md):"))]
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
    /// SCHED_FIFO priority of the control thread in the real-time run (0: none).
    #[arg(long, default_value_t = 10)]
    pub rt_priority: i32,
    // Spinning a whole tick under SCHED_FIFO runs into the kernel's RT throttling (50 ms
    // per second).
    /// Spin this many µs before each deadline instead of sleeping.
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
    /// Pace the control loop in real time (δt / speed-up a step); count deadline misses.
    #[arg(long)]
    pub realtime: bool,
    /// Speed-up of real-time pacing (1000: a 1 ms tick for δt = 1 s).
    #[arg(long, default_value_t = 1.0, requires = "realtime")]
    pub speedup: f64,
    #[arg(
        long,
        value_enum,
        default_value_t = SwapPolicy::AnyStep,
        hide_possible_values = true,
        help = format!("When new weights may replace the flying ones: {}", names::<SwapPolicy>())
    )]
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
    /// Telemetry period, ms.
    #[arg(long, default_value_t = 500)]
    pub telemetry_ms: u64,
    /// Seed of the exploration noise.
    #[arg(long, default_value_t = 0x5EED)]
    pub seed: u64,
    /// SCHED_FIFO priority of the control thread (1-99; root or CAP_SYS_NICE).
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// With --realtime: spin this many µs before each deadline instead of sleeping.
    #[arg(long, default_value_t = 150)]
    pub spin_us: u64,
    // Default 250 when free-running (the learner's pace throttles the actor), 1 with
    // --realtime (a control step never waits on the link).
    /// Longest a frame waits for room at the server before it is dropped, ms (250; 1 realtime).
    #[arg(long)]
    pub send_timeout_ms: Option<u64>,
}

#[derive(Debug, clap::Args)]
pub struct FlyArgs {
    /// Who flies: an exported actor (--weights) or the mission planner.
    #[arg(long, value_enum, default_value_t = PolicyArg::Actor)]
    pub policy: PolicyArg,
    /// Actor weights (safetensors from `server export`); needed with --policy actor.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Planner: steps it hovers over each CU after serving it (0: none).
    #[arg(long)]
    pub hover: Option<u32>,
    /// Planner: cruise speed between nodes, m/s (default V_eco).
    #[arg(long, value_name = "M/S")]
    pub cruise_mps: Option<f64>,
    /// Planner: factor on the sensing power that just meets Γ (default 1.1).
    #[arg(long, value_name = "FACTOR")]
    pub sensing_margin: Option<f64>,
    /// Planner: price its transit speed at this EE, Mbit/J (default: constant cruise).
    #[arg(long, value_name = "MBIT/J")]
    pub ee_price: Option<f64>,
    /// With --ee-price: the slowest it flies between nodes, m/s (default 4).
    #[arg(long, value_name = "M/S", requires = "ee_price")]
    pub ee_floor: Option<f64>,
    /// Planner: aim this share of a target's service radius from it, in (0, 1).
    #[arg(long, value_name = "SHARE")]
    pub target_radius_share: Option<f64>,
    /// Planner: switch sensing on this far before a target's sphere, m (default 0).
    #[arg(long, value_name = "M")]
    pub sensing_lead_m: Option<f64>,
    /// Planner: improve it by one step of rollout in the world model (the server's teacher).
    // shared::planner::rollout, flown here to measure it (docs/research/rollout.md).
    #[arg(long)]
    pub rollout: bool,
    /// With --rollout: the score is EE minus this per step, Mbit/J (default 0.0054).
    // About the envelope's slope near 110 steps.
    #[arg(long, value_name = "MBIT/J", requires = "rollout")]
    pub rollout_step_price: Option<f64>,
    /// Planner: fly all 192 points of its knob grid on the same scenarios (the yardstick).
    #[arg(long, conflicts_with_all = ["weights", "hover", "cruise_mps", "sensing_margin",
        "ee_price", "target_radius_share", "sensing_lead_m", "rollout", "step_speeds"])]
    pub planner_grid: bool,
    /// Number of scenarios from the seeded set (ignored with --scenario-file).
    #[arg(long, default_value_t = 100)]
    pub scenarios: usize,
    /// Which seeded set --scenarios draws from.
    #[arg(long, value_enum, default_value_t = ScenarioSet::Test)]
    pub set: ScenarioSet,
    /// Scenarios from a file: one JSON object a line (the `trace` input, no actions).
    #[arg(long, conflicts_with = "scenarios")]
    pub scenario_file: Option<PathBuf>,
    /// World preset, listed below (default: the weights file's, else paper).
    #[arg(long, value_enum, hide_possible_values = true)]
    pub preset: Option<Preset>,
    #[arg(
        long,
        value_enum,
        default_value_t = Ablation::None,
        hide_possible_values = true,
        help = format!("Reward ablation, reported returns only: {}", names::<Ablation>())
    )]
    pub ablation: Ablation,
    /// End episodes that exceed the energy budget (the paper's E_max sweep).
    #[arg(long)]
    pub enforce_energy: bool,
    /// Energy budget E_max, J.
    #[arg(long)]
    pub e_max_j: Option<f64>,
    /// Sensing-channel scale s_sens (the paper's ζ_sens sweep).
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
    /// With --json: each episode line carries `speeds_mps`, every step's speed.
    #[arg(long, requires = "json")]
    pub step_speeds: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyArg {
    Actor,
    Planner,
}

/// A value enum's names, `a, b, c`, for the help of a flag whose values carry help of their
/// own (see the top of this file).
fn names<E: ValueEnum>() -> String {
    E::value_variants()
        .iter()
        .filter_map(E::to_possible_value)
        .filter(|v| !v.is_hide_set())
        .map(|v| v.get_name().to_owned())
        .collect::<Vec<_>>()
        .join(", ")
}

/// `heading`, then one line a value: its name and its help.
fn values_table<E: ValueEnum>(heading: &str) -> String {
    let values: Vec<_> = E::value_variants()
        .iter()
        .filter_map(E::to_possible_value)
        .filter(|v| !v.is_hide_set())
        .collect();
    let width = values.iter().map(|v| v.get_name().len()).max().unwrap_or(0);
    let mut out = heading.to_owned();
    for v in values {
        let help = v.get_help().map(ToString::to_string).unwrap_or_default();
        out.push_str(&format!("\n  {:width$}  {help}", v.get_name()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Issue 36: each subcommand's `--help` fits in 60 lines, one line a flag: nothing has a
    /// long help, so `--help` prints what `-h` does.
    #[test]
    fn every_help_fits_in_60_lines() {
        let problems = proto::cli::help_problems(Cli::command());
        assert!(problems.is_empty(), "{}", problems.join("\n"));
    }

    fn help_of(args: &[&str]) -> String {
        let err = Cli::command()
            .try_get_matches_from(std::iter::once("onboard").chain(args.iter().copied()))
            .expect_err("a help flag");
        err.render().to_string()
    }

    #[test]
    fn fly_help_lists_every_preset_on_one_line() {
        let help = help_of(&["fly", "--help"]);
        for p in shared::Preset::ALL {
            let line = help
                .lines()
                .find(|l| l.split_whitespace().next() == Some(p.name()));
            assert!(
                line.is_some(),
                "fly --help lists no `{}`:\n{help}",
                p.name()
            );
        }
        assert!(help.contains("docs/presets.md"), "{help}");
    }
}
