//! The `server` command line (clap derive). In the library so that tests can parse the
//! deployment files' command lines (`deploy/systemd/`) with the real parser.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Edge server: the CG-SAC learner for the UAV-ISAC agent"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Report the linked libtorch (version, path, threads, CUDA) and check a 2x2 matmul on
    /// every available device; exits non-zero if libtorch is not usable.
    Doctor,
    /// Learner updates per second at batch 512 and 256 against the same update in PyTorch
    /// from Python (a torch==2.15.0 venv is created on first use); last line
    /// `updates_per_s=… pytorch_updates_per_s=… ratio=…`.
    Bench(BenchArgs),
    /// Train CG-SAC from the transitions of live `onboard train` daemons of a fleet.
    Train(TrainArgs),
    /// Draw the learning curves of a training run (`RUN/curves.png`) from its
    /// `validation.jsonl` and `metrics.jsonl`, with the mission planner's level (no hover).
    Curves {
        /// Run folder (as written by `server train --out`).
        #[arg(long)]
        run: PathBuf,
    },
    /// The trained actors of runs against the planner frontier in the EE–steps plane (each
    /// run folder's `eval-trained.jsonl` and `planner-hover*.jsonl`, as `deploy/run.sh`
    /// writes them): a table, `frontier:` lines with each margin, and a PNG.
    Frontier {
        /// Run folder; repeat for several seeds.
        #[arg(long = "run", required = true)]
        runs: Vec<PathBuf>,
        /// Picture to write. Default: `ee-plane.png` in the first run folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The paper's evaluation tables and pictures from the flights `deploy/evaluate.sh` wrote
    /// (one folder per policy under DIR): `DIR/report.md`, the PNGs beside it, the tables and
    /// one `report: policy=… seeds=… completion_mean=… …` line per policy.
    Report {
        /// Evaluation folder.
        #[arg(long)]
        eval: PathBuf,
        /// The command the report names as the one that regenerates it (default: this
        /// command line; `deploy/evaluate.sh` passes its own).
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
    /// Continue from OUT/checkpoint when it holds a checkpoint, start fresh otherwise (what a
    /// service that restarts wants).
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
    /// Override the learner's seed (network initialisation, replay sampling, policy noise).
    #[arg(long)]
    pub seed: Option<u64>,
    /// `auto`, `cpu`, `cuda` or `cuda:N` (overrides the profile).
    #[arg(long)]
    pub device: Option<crate::config::DeviceSpec>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// libtorch intra-op threads (and torch.set_num_threads for the Python reference).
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
    /// Hidden widths U of this learner's rows (comma-separated; the first is the headline);
    /// the straight port and PyTorch run the paper's 256.
    #[arg(long, value_delimiter = ',', default_values_t = [256])]
    pub hidden: Vec<usize>,
}
