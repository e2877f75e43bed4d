//! Progress where the bar draws nothing (issue 36): off a terminal (a log file, a pipe, the
//! journal), `server train` writes one plain line to stderr every [`EVERY`] of wall time:
//!
//! `progress: elapsed_s=… episodes=… env_steps=… updates=… validation_completion=… validation_ee=…`
//!
//! with the last validation's completion and EE on completed missions (Mbit/J), `-` before
//! the first. On a terminal the indicatif bar shows progress instead; `--no-progress` (or
//! `[run] progress_bar = false`) turns both off.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Wall time between two progress lines.
pub(crate) const EVERY: Duration = Duration::from_secs(30);

/// When the next line is due and what the last validation measured.
#[derive(Debug)]
pub(crate) struct ProgressLines {
    on: bool,
    last: Instant,
    validation: Option<(f64, Option<f64>)>,
}

impl ProgressLines {
    /// Lines only when progress is wanted and stderr is not a terminal (where the bar is).
    pub(crate) fn new(wanted: bool) -> Self {
        Self {
            on: wanted && !std::io::stderr().is_terminal(),
            last: Instant::now(),
            validation: None,
        }
    }

    /// A validation's completion and EE on completed missions (none completed: `None`).
    pub(crate) fn validated(&mut self, completion: f64, ee_completed: Option<f64>) {
        self.validation = Some((completion, ee_completed));
    }

    /// Writes the line to stderr when one is due (cheap otherwise: one clock read).
    pub(crate) fn tick(&mut self, elapsed: Duration, episodes: u64, env_steps: u64, updates: u64) {
        if self.on && self.last.elapsed() >= EVERY {
            self.last = Instant::now();
            eprintln!(
                "{}",
                line(elapsed, episodes, env_steps, updates, self.validation)
            );
        }
    }
}

/// The progress line (without its newline).
pub(crate) fn line(
    elapsed: Duration,
    episodes: u64,
    env_steps: u64,
    updates: u64,
    validation: Option<(f64, Option<f64>)>,
) -> String {
    let completion = validation.map_or("-".into(), |(c, _)| format!("{c:.3}"));
    let ee = validation
        .and_then(|(_, ee)| ee)
        .map_or("-".into(), |e| format!("{e:.3}"));
    format!(
        "progress: elapsed_s={} episodes={episodes} env_steps={env_steps} updates={updates} \
         validation_completion={completion} validation_ee={ee}",
        elapsed.as_secs()
    )
}

#[cfg(test)]
mod tests {
    use super::line;
    use std::time::Duration;

    #[test]
    fn progress_line_keys_and_dashes() {
        assert_eq!(
            line(Duration::from_millis(61_900), 12, 3456, 789, None),
            "progress: elapsed_s=61 episodes=12 env_steps=3456 updates=789 \
             validation_completion=- validation_ee=-"
        );
        assert_eq!(
            line(
                Duration::from_secs(90),
                1,
                2,
                3,
                Some((0.875, Some(0.71234)))
            ),
            "progress: elapsed_s=90 episodes=1 env_steps=2 updates=3 \
             validation_completion=0.875 validation_ee=0.712"
        );
        assert!(
            line(Duration::ZERO, 0, 0, 0, Some((0.0, None)))
                .ends_with("validation_completion=0.000 validation_ee=-")
        );
    }
}
