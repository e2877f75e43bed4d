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
    }
}
