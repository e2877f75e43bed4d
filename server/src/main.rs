//! `server`: the edge server's command line. Each subcommand is one library call.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Edge server: the CG-SAC learner for the UAV-ISAC agent"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Report the linked libtorch (version, path, threads, CUDA) and check a 2x2 matmul on
    /// every available device; exits non-zero if libtorch is not usable.
    Doctor,
    /// Learner updates per second at batch 512 and 256 against the same update in PyTorch
    /// from Python (a torch==2.15.0 venv is created on first use); last line
    /// `updates_per_s=… pytorch_updates_per_s=… ratio=…`.
    Bench(BenchArgs),
    /// Train CG-SAC from the transitions of live `onboard train` daemons of a fleet.
    Train(TrainArgs),
    /// Write the actor of a checkpoint as the safetensors file `onboard fly --weights` reads.
    Export {
        /// Checkpoint directory (as written by the learner, e.g. the `--resume` folder).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Output file, e.g. actor.safetensors.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    #[command(flatten)]
    fleet: proto::link::FleetArgs,
    /// Training profile (TOML: [run], [learner], [curriculum], [task]); see deploy/profiles/.
    #[arg(long)]
    profile: PathBuf,
    /// Run folder for metrics.jsonl, checkpoint/ and actor.safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Continue from a checkpoint folder (e.g. OUT/checkpoint).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Override the profile's episode budget.
    #[arg(long)]
    episodes: Option<u64>,
    /// Override the profile's wall-time budget, seconds.
    #[arg(long)]
    time_budget_s: Option<u64>,
    /// `auto`, `cpu`, `cuda` or `cuda:N` (overrides the profile).
    #[arg(long)]
    device: Option<server::config::DeviceSpec>,
    /// Hide the progress bar.
    #[arg(long)]
    no_progress: bool,
}

#[derive(Debug, clap::Args)]
struct BenchArgs {
    /// libtorch intra-op threads (and torch.set_num_threads for the Python reference).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Timed updates per row.
    #[arg(long, default_value_t = 200)]
    iters: usize,
    /// Untimed updates before each row.
    #[arg(long, default_value_t = 20)]
    warmup: usize,
    /// Batch sizes; the first is the headline of the last line.
    #[arg(long, value_delimiter = ',', default_values_t = [512, 256])]
    batches: Vec<usize>,
    /// `auto`, `cpu`, `cuda` or `cuda:N` for the tch variants.
    #[arg(long, default_value = "cpu")]
    device: server::config::DeviceSpec,
    /// Skip the PyTorch-from-Python reference (no venv is created).
    #[arg(long)]
    no_python: bool,
    /// Skip the straight-port variant.
    #[arg(long)]
    no_straight: bool,
    /// Skip the bf16 variant.
    #[arg(long)]
    no_bf16: bool,
    /// Rounds over all variants; each row reports its best round (shared machines).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Doctor => {
            let report = server::doctor::check()?;
            println!("{report}");
        }
        Command::Bench(a) => {
            let cfg = server::bench::BenchConfig {
                batches: a.batches,
                warmup: a.warmup,
                iters: a.iters,
                threads: a.threads,
                bf16: !a.no_bf16,
                straight: !a.no_straight,
                python: !a.no_python,
                device: a.device.resolve(),
                repeat: a.repeat,
            };
            let report = server::bench::run(&cfg, &mut |line| eprintln!("bench: {line}"));
            println!("{}", report.render());
        }
        Command::Train(a) => {
            let mut profile = server::train::TrainProfile::from_file(&a.profile)?;
            if let Some(e) = a.episodes {
                profile.run.episodes = e;
            }
            if let Some(t) = a.time_budget_s {
                profile.run.time_budget_s = t;
            }
            if let Some(d) = a.device {
                profile.learner.device = d;
            }
            if a.no_progress {
                profile.run.progress_bar = false;
            }
            profile.validate()?;
            let opts = server::train::TrainOptions {
                profile,
                link: proto::link::LinkConfig::new(a.fleet.fleet()?),
                out_dir: a.out,
                resume: a.resume,
            };
            // Ctrl-C / SIGTERM: stop, checkpoint, export.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(sig, stop.clone())?;
            }
            let s = server::train::train(&opts, &stop)?;
            println!(
                "episodes={} env_steps={} updates={} weights_version={} wall_s={:.1} completion_100={:.3} ee_100={:.3} transitions_lost={}",
                s.episodes,
                s.env_steps,
                s.updates,
                s.weights_version,
                s.wall_s,
                s.completion_last_100,
                s.ee_last_100,
                s.transitions_lost
            );
            println!(
                "policy lag (versions behind): {}",
                s.policy_lag.mean_bucket_label()
            );
            println!(
                "actor: {}  checkpoint: {}",
                s.actor_path.display(),
                s.checkpoint_dir.display()
            );
        }
        Command::Export { checkpoint, out } => {
            let (version, step) = server::core::export_checkpoint_actor(&checkpoint, &out)
                .with_context(|| format!("exporting {}", checkpoint.display()))?;
            println!(
                "wrote {} (weights version {version}, learner step {step})",
                out.display()
            );
        }
    }
    Ok(())
}
