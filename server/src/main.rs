//! `server`: the edge server's command line. Each subcommand is one library call.

use std::process::ExitCode;

use anyhow::Context;

use clap::Parser;
use tracing_subscriber::EnvFilter;

use server::cli::{Cli, Command};

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .with_ansi(proto::cli::use_color())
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
                device: a.device.available()?,
                repeat: a.repeat,
                hidden: a.hidden,
            };
            let report = server::bench::run(&cfg, &mut |line| eprintln!("bench: {line}"));
            println!("{}", report.render());
        }
        Command::Train(a) => {
            let resolved = server::train::ResolvedProfile::resolve(&a.profile, &a.sets)?;
            let profile_header = resolved.header();
            let mut profile = resolved.profile;
            if let Some(e) = a.episodes {
                profile.run.episodes = e;
            }
            if let Some(t) = a.time_budget_s {
                profile.run.time_budget_s = t;
            }
            if let Some(n) = a.env_steps {
                profile.run.env_steps = n;
            }
            if let Some(seed) = a.seed {
                profile.learner.seed = seed;
            }
            if let Some(d) = a.device {
                profile.learner.device = d;
            }
            if a.no_progress {
                profile.run.progress_bar = false;
            }
            let opts = server::train::TrainOptions {
                profile,
                link: proto::link::LinkConfig::new(a.fleet.fleet()?),
                resume: a.resume.or_else(|| {
                    a.resume_existing
                        .then(|| server::train::existing_checkpoint(&a.out))
                        .flatten()
                }),
                out_dir: a.out,
                profile_header,
            };
            // Ctrl-C / SIGTERM: stop, checkpoint, export.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(sig, stop.clone())?;
            }
            let s = server::train::train(&opts, &stop)?;
            println!(
                "episodes={} env_steps={} updates={} weights_version={} wall_s={:.1} completion_100={:.3} ee_100={:.3} transitions_lost={} transitions_dropped_onboard={} validation_completion={} best_validation_at_s={} frames_refused={} transitions_refused={} transport_errors={} run={} transitions_off_policy={} validation_margin={}",
                s.episodes,
                s.env_steps,
                s.updates,
                s.weights_version,
                s.wall_s,
                s.completion_last_100,
                s.ee_last_100,
                s.transitions_lost,
                s.transitions_dropped_onboard,
                s.validation_completion
                    .map_or("-".into(), |v| format!("{v:.3}")),
                s.best_validation_at_s
                    .map_or("-".into(), |v| format!("{v:.0}")),
                s.input_skipped.frames_refused,
                s.input_skipped.transitions_refused,
                s.transport_errors,
                s.run,
                s.transitions_off_policy,
                s.validation_margin
                    .map_or("-".into(), |v| format!("{v:.4}")),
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
        Command::Frontier { runs, out } => {
            let out = out.unwrap_or_else(|| runs[0].join("ee-plane.png"));
            let (frontier, margins) = server::frontier::compare(&runs, &out)
                .context("comparing the runs with the planner frontier")?;
            print!("{}", server::frontier::render(&frontier, &margins));
            println!("ee-plane: {}", out.display());
        }
        Command::Report { eval, regenerate } => {
            let command =
                regenerate.unwrap_or_else(|| std::env::args().collect::<Vec<_>>().join(" "));
            let r = server::report::report(&eval, &command)
                .with_context(|| format!("reporting on {}", eval.display()))?;
            print!("{}", r.text);
            println!("report: {}", r.markdown.display());
        }
        Command::Curves { run } => {
            let path = server::curves::draw(&run)
                .with_context(|| format!("drawing the curves of {}", run.display()))?;
            println!("curves: {}", path.display());
        }
        Command::Config { profile, sets, get } => {
            let resolved = server::train::ResolvedProfile::resolve(&profile, &sets)?;
            match get {
                Some(key) => println!("{}", resolved.get(&key)?),
                None => print!("{}", resolved.render()?),
            }
        }
        Command::Seeds { runs } => {
            print!("{}", server::seeds::table(&runs)?);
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
