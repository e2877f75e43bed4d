//! `onboard`: the daemon that flies. Thin: parse, set up tracing, call the library.

use anyhow::Result;
use clap::Parser;
use std::process::ExitCode;

use onboard::cli::{Cli, Command};

fn init_tracing() {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(proto::cli::use_color())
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
        Command::Fly(a) if a.planner_grid => {
            let opts = onboard::fly_grid::options_from_args(a)?;
            let stdout = std::io::stdout();
            onboard::fly_grid::run(&opts, std::io::BufWriter::new(stdout.lock()))?;
            Ok(())
        }
        Command::Fly(a) => {
            let opts = onboard::fly::FlyOptions::from_args(a)?;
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
            opts.swap_policy = a.swap_at;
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
