//! `onboard`: the daemon that flies. Thin: parse, set up tracing, call the library.

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "onboard",
    version,
    about = "UAV onboard daemon: actor-only inference over the UAV-ISAC world model"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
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
struct BenchArgs {
    /// Timed forward calls per kernel.
    #[arg(long, default_value_t = 200_000)]
    iters: u64,
    /// Weight updates delivered during the real-time run.
    #[arg(long, default_value_t = 100)]
    swaps: u64,
    /// Control tick of the real-time run, microseconds.
    #[arg(long, default_value_t = 1000)]
    tick_us: u64,
    /// Gap between weight updates, milliseconds.
    #[arg(long, default_value_t = 30)]
    update_every_ms: u64,
    /// SCHED_FIFO priority of the control thread during the real-time run (0: default scheduling).
    #[arg(long, default_value_t = 10)]
    rt_priority: i32,
    /// Spin this many microseconds before each deadline instead of sleeping. Spinning a
    /// whole tick under SCHED_FIFO runs into the kernel's RT throttling (50 ms per second).
    #[arg(long, default_value_t = 150)]
    spin_us: u64,
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    #[command(flatten)]
    fleet: proto::link::FleetArgs,
    /// This UAV's actor id within the fleet.
    #[arg(long, default_value_t = 0)]
    actor_id: u32,
    /// Pace the control loop in real time (one step per δt / speed-up) and count deadline misses.
    #[arg(long)]
    realtime: bool,
    /// Speed-up of real-time pacing: 1000 gives a 1 ms tick for δt = 1 s.
    #[arg(long, default_value_t = 1.0, requires = "realtime")]
    speedup: f64,
    /// When new weights may replace the flying ones.
    #[arg(long, value_enum, default_value_t = SwapAt::AnyStep)]
    swap_at: SwapAt,
    /// Transitions per wire frame.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Weights to fly until the server's first update (safetensors).
    #[arg(long)]
    initial_weights: Option<PathBuf>,
    /// Exit after this many episodes.
    #[arg(long)]
    max_episodes: Option<u64>,
    /// Telemetry period in milliseconds.
    #[arg(long, default_value_t = 500)]
    telemetry_ms: u64,
    /// Seed of the exploration noise.
    #[arg(long, default_value_t = 0x5EED)]
    seed: u64,
    /// Run the control thread under SCHED_FIFO at this priority (1-99; needs root or CAP_SYS_NICE).
    #[arg(long)]
    rt_priority: Option<i32>,
    /// With --realtime, spin this many microseconds before each deadline instead of sleeping.
    #[arg(long, default_value_t = 150)]
    spin_us: u64,
    /// Longest a transition frame waits for room in the server's buffer before it is dropped
    /// and counted, ms. Default: 250 when free-running (the learner's pace throttles the
    /// actor), 1 with --realtime (a control step never waits on the link).
    #[arg(long)]
    send_timeout_ms: Option<u64>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SwapAt {
    AnyStep,
    EpisodeBoundary,
}

#[derive(Debug, clap::Args)]
struct FlyArgs {
    /// Actor weights (safetensors, as `server export` writes them).
    #[arg(long)]
    weights: PathBuf,
    /// Number of scenarios from the seeded test set (ignored with --scenario-file).
    #[arg(long, default_value_t = 100)]
    scenarios: usize,
    /// Which seeded set --scenarios draws from.
    #[arg(long, value_enum, default_value_t = SetArg::Test)]
    set: SetArg,
    /// Scenarios from a file: one JSON object per line, the `trace` input without `actions`.
    #[arg(long, conflicts_with = "scenarios")]
    scenario_file: Option<PathBuf>,
    /// World preset.
    #[arg(long, default_value = "paper")]
    preset: String,
    /// Reward ablation (none, no_nav, no_rate, no_sens, no_ee): changes only reported returns.
    #[arg(long, default_value = "none")]
    ablation: String,
    /// End episodes that exceed the energy budget (the paper's E_max sweep).
    #[arg(long)]
    enforce_energy: bool,
    /// Energy budget E_max in joules.
    #[arg(long)]
    e_max_j: Option<f64>,
    /// Sensing-channel scale s_sens (the paper's zeta_sens sweep).
    #[arg(long)]
    sensing_scale: Option<f64>,
    /// Rate threshold of the satisfaction share, bit/s.
    #[arg(long, default_value_t = 25e6)]
    rate_threshold_bps: f64,
    /// Sensing threshold of the satisfaction share.
    #[arg(long, default_value_t = 1e10)]
    sensing_threshold: f64,
    /// One JSON line per episode, then one summary line.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum SetArg {
    Test,
    Ablation,
    Train,
}

fn init_tracing() {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_tracing();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("onboard: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Trace { scenario } => {
            let stdout = std::io::stdout();
            let mut out = std::io::BufWriter::new(stdout.lock());
            onboard::trace::trace_file(&scenario, &mut out)?;
            Ok(())
        }
        Command::Fly(a) => {
            use onboard::fly::{FlyOptions, ScenarioSource, TaskOverrides};
            let set = match a.set {
                SetArg::Test => shared::ScenarioSet::Test,
                SetArg::Ablation => shared::ScenarioSet::Ablation,
                SetArg::Train => shared::ScenarioSet::Train,
            };
            let opts = FlyOptions {
                weights: a.weights,
                source: match a.scenario_file {
                    Some(f) => ScenarioSource::File(f),
                    None => ScenarioSource::Set {
                        set,
                        count: a.scenarios,
                    },
                },
                preset: shared::Preset::parse(&a.preset)?,
                ablation: shared::Ablation::parse(&a.ablation)?,
                overrides: TaskOverrides {
                    enforce_energy: a.enforce_energy.then_some(true),
                    e_max_j: a.e_max_j,
                    sensing_scale: a.sensing_scale,
                },
                json: a.json,
                rate_threshold_bps: a.rate_threshold_bps,
                sensing_threshold: a.sensing_threshold,
            };
            let stdout = std::io::stdout();
            onboard::fly::fly(&opts, std::io::BufWriter::new(stdout.lock()))?;
            Ok(())
        }
        Command::Bench(a) => {
            if a.iters == 0 || a.swaps == 0 || a.tick_us == 0 || a.update_every_ms == 0 {
                anyhow::bail!(
                    "--iters, --swaps, --tick-us and --update-every-ms must all be at least 1"
                );
            }
            let opts = onboard::bench::BenchOptions {
                forward_iters: a.iters,
                swaps: a.swaps,
                tick: std::time::Duration::from_micros(a.tick_us),
                update_every: std::time::Duration::from_millis(a.update_every_ms),
                rt_priority: (a.rt_priority > 0).then_some(a.rt_priority),
                spin_margin: std::time::Duration::from_micros(a.spin_us),
            };
            let res = onboard::bench::run_bench(&opts)?;
            print!("{}", res.render(&opts));
            Ok(())
        }
        Command::Train(a) => {
            use onboard::daemon::{Pacing, TrainOptions};
            if a.batch == 0 {
                anyhow::bail!("--batch must be at least 1");
            }
            if !(a.speedup.is_finite() && a.speedup > 0.0) {
                anyhow::bail!("--speedup must be a positive number, got {}", a.speedup);
            }
            let mut link = proto::link::LinkConfig::new(a.fleet.fleet()?).with_actor(a.actor_id);
            link.send_timeout =
                std::time::Duration::from_millis(a.send_timeout_ms.unwrap_or(if a.realtime {
                    1
                } else {
                    250
                }));
            let mut opts = TrainOptions::new(link);
            let dt = shared::WorldConfig::default().kinematics.dt_s;
            opts.pacing = if a.realtime {
                Pacing::RealTime {
                    tick: std::time::Duration::from_secs_f64(dt / a.speedup),
                }
            } else {
                Pacing::Free
            };
            opts.swap_policy = match a.swap_at {
                SwapAt::AnyStep => onboard::weight_slot::SwapPolicy::AnyStep,
                SwapAt::EpisodeBoundary => onboard::weight_slot::SwapPolicy::EpisodeBoundary,
            };
            opts.batch_transitions = a.batch;
            opts.initial_weights = a.initial_weights;
            opts.max_episodes = a.max_episodes;
            opts.telemetry_period = std::time::Duration::from_millis(a.telemetry_ms.max(1));
            opts.noise_seed = a.seed;
            opts.rt_priority = a.rt_priority;
            opts.spin_margin = std::time::Duration::from_micros(a.spin_us);
            // SIGINT/SIGTERM: finish the current step, flush, print the table, exit 0.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(sig, stop.clone())?;
            }
            let report = onboard::daemon::run_train(&opts, &stop)?;
            print!("{}", report.render());
            Ok(())
        }
    }
}
