//! The `server` command line (clap derive). In the library so that tests can parse the
//! deployment files' command lines (`deploy/systemd/`) with the real parser.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

// Help a person can read (issue 36): one line a flag and a subcommand, each `--help` within 60
// lines (`tests::every_help_fits_in_60_lines`); the details of outputs and knobs live in
// docs/. No doc comment of a flag or subcommand has a second paragraph: that is a long help,
// and `--help` would switch to clap's long layout, three lines a flag. `term_width = 0`: one
// line a flag, however long, where clap would move every help under its flag.
#[derive(Debug, Parser)]
#[command(
    version,
    term_width = 0,
    about = "Edge server: the CG-SAC learner for the UAV-ISAC agent"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    // Version, path, threads and CUDA of the linked libtorch; a 2x2 matmul on every device.
    /// Report the linked libtorch and check it on every device (exit non-zero if unusable).
    Doctor,
    // Batch 512 and 256; the PyTorch reference runs from Python in a torch==2.15.0 venv
    // created on first use; last line `updates_per_s=… pytorch_updates_per_s=… ratio=…`.
    /// Learner updates per second against the same update in PyTorch (`updates_per_s=…`).
    Bench(BenchArgs),
    /// Train CG-SAC from the transitions of live `onboard train` daemons of a fleet.
    Train(TrainArgs),
    // From the run's `validation.jsonl` and `metrics.jsonl`, with the mission planner's
    // level (no hover).
    /// Draw the learning curves of a training run (`RUN/curves.png`).
    Curves {
        /// Run folder (as written by `server train --out`).
        #[arg(long)]
        run: PathBuf,
    },
    // Each run folder's `eval-trained.jsonl` and `planner-hover*.jsonl`, as `deploy/run.sh`
    // writes them; prints a table and `frontier:` lines with each margin.
    /// Trained actors against the planner frontier in the EE–steps plane, with a PNG.
    Frontier {
        /// Run folder; repeat for several seeds.
        #[arg(long = "run", required = true)]
        runs: Vec<PathBuf>,
        /// Picture to write (default: `ee-plane.png` in the first run folder).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    // From the flights `deploy/evaluate.sh` wrote (one folder per policy under DIR):
    // `DIR/report.md`, the PNGs beside it, the tables and one `report: policy=… seeds=…
    // completion_mean=… …` line per policy.
    /// The paper's evaluation tables and pictures from `deploy/evaluate.sh`'s flights.
    Report {
        /// Evaluation folder.
        #[arg(long)]
        eval: PathBuf,
        // `deploy/evaluate.sh` passes its own.
        /// The command the report says regenerates it (default: this command line).
        #[arg(long)]
        regenerate: Option<String>,
    },
    /// Print a profile resolved (its `extends` chain and `--set` lines) as TOML, or one value.
    Config {
        /// Profile: a NAME in deploy/profiles/ or a path to a TOML file.
        #[arg(long)]
        profile: PathBuf,
        /// Override one key, `section.key=value` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Print only this dotted key's value, e.g. `run.time_budget_s`.
        #[arg(long, value_name = "KEY")]
        get: Option<String>,
    },
    /// Runs of several seeds side by side: their trained actors' test flights
    /// (`RUN/eval-trained.jsonl`), then one `seeds: n=… …_mean=… …_min=…` line.
    Seeds {
        /// Run folder; repeat for each seed.
        #[arg(long = "run", required = true)]
        runs: Vec<PathBuf>,
    },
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
pub struct TrainArgs {
    #[command(flatten)]
    pub fleet: proto::link::FleetArgs,
    /// Training profile: a NAME in deploy/profiles/ or a path to a TOML file.
    #[arg(long)]
    pub profile: PathBuf,
    /// Override one profile key, `section.key=value` (repeatable; typed by the schema).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Run folder for metrics.jsonl, checkpoint/ and actor.safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue from a checkpoint folder (e.g. OUT/checkpoint).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Continue from OUT/checkpoint if it holds one, else start fresh (for a service).
    #[arg(long, conflicts_with = "resume")]
    pub resume_existing: bool,
    /// Override the profile's episode budget.
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Override the profile's wall-time budget, seconds.
    #[arg(long)]
    pub time_budget_s: Option<u64>,
    /// Override the profile's environment-step budget.
    #[arg(long)]
    pub env_steps: Option<u64>,
    /// Override the learner's seed (initialisation, replay sampling, policy noise).
    #[arg(long)]
    pub seed: Option<u64>,
    /// `auto`, `cpu`, `cuda` or `cuda:N` (overrides the profile).
    #[arg(long)]
    pub device: Option<crate::config::DeviceSpec>,
    /// Hide progress: the bar, or off a terminal the `progress:` line every 30 s.
    #[arg(long)]
    pub no_progress: bool,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// libtorch intra-op threads (and torch.set_num_threads for PyTorch).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Timed updates per row.
    #[arg(long, default_value_t = 200)]
    pub iters: usize,
    /// Untimed updates before each row.
    #[arg(long, default_value_t = 20)]
    pub warmup: usize,
    /// Batch sizes; the first is the headline of the last line.
    #[arg(long, value_delimiter = ',', default_values_t = [512, 256])]
    pub batches: Vec<usize>,
    /// `auto`, `cpu`, `cuda` or `cuda:N` for the tch variants.
    #[arg(long, default_value = "cpu")]
    pub device: crate::config::DeviceSpec,
    /// Skip the PyTorch-from-Python reference (no venv is created).
    #[arg(long)]
    pub no_python: bool,
    /// Skip the straight-port variant.
    #[arg(long)]
    pub no_straight: bool,
    /// Skip the bf16 variant.
    #[arg(long)]
    pub no_bf16: bool,
    /// Rounds over all variants; each row reports its best round (shared machines).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    // The straight port and PyTorch run the paper's 256.
    /// Hidden widths U of this learner's rows (comma-separated; the first is the headline).
    #[arg(long, value_delimiter = ',', default_values_t = [256])]
    pub hidden: Vec<usize>,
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
}
