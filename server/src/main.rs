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
    /// Rounds over all variants; each row reports its best round (shared machines).
    #[arg(long, default_value_t = 3)]
    repeat: usize,
                bf16: !a.no_bf16,
                straight: !a.no_straight,
                python: !a.no_python,
                device: a.device.resolve(),
            };
            let report = server::bench::run(&cfg, &mut |line| eprintln!("bench: {line}"));
            println!("{}", report.render());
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
                repeat: a.repeat,
