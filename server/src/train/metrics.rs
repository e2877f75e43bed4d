//! What a run measures as it goes: policy lag, the last 100 episodes, the run's summary.

use serde::Serialize;
use std::path::PathBuf;

/// Histogram of policy lag (learner version − version that chose the action).
#[derive(Debug, Clone, Default, Serialize)]
pub struct LagHistogram {
    /// Buckets: 0, 1, 2–3, 4–7, 8–15, 16–31, ≥ 32 versions behind.
    pub buckets: [u64; 7],
    /// Transitions acted by a version this run has not published: another run's weights (a
    /// daemon still flying what its previous server sent, before it takes this run's). Kept
    /// out of the buckets, where they would read as lag 0.
    pub other_run: u64,
}

impl LagHistogram {
    /// A transition acted by `acted` while the learner is at `learner`, in one run.
    pub fn record_versions(&mut self, learner: u64, acted: u64) {
        match learner.checked_sub(acted) {
            Some(lag) => self.record(lag),
            None => self.other_run += 1,
        }
    }

    /// A transition acted by version `acted` of run `acted_run` while learner run `run` is
    /// at `learner`: lag within the run; the untrained placeholder (run 0, version 0) lags
    /// by the learner's version as before any publication; another run's weights (or a
    /// file's) count apart.
    pub fn record_acted(&mut self, run: u64, learner: u64, acted_run: u64, acted: u64) {
        if acted_run == run || (acted_run == 0 && acted == 0) {
            self.record_versions(learner, acted);
        } else {
            self.other_run += 1;
        }
    }

    pub fn record(&mut self, lag: u64) {
        let i = match lag {
            0 => 0,
            1 => 1,
            2..=3 => 2,
            4..=7 => 3,
            8..=15 => 4,
            16..=31 => 5,
            _ => 6,
        };
        self.buckets[i] += 1;
    }

    pub fn mean_bucket_label(&self) -> String {
        const L: [&str; 7] = ["0", "1", "2-3", "4-7", "8-15", "16-31", ">=32"];
        let total: u64 = self.buckets.iter().sum();
        L.iter()
            .zip(self.buckets)
            .map(|(l, n)| {
                format!(
                    "{l}:{:.0}%",
                    if total > 0 {
                        100.0 * n as f64 / total as f64
                    } else {
                        0.0
                    }
                )
            })
            .collect::<Vec<_>>()
            .join(" ")
            + &if self.other_run > 0 {
                format!(
                    " (and {} transitions acted by another run's weights)",
                    self.other_run
                )
            } else {
                String::new()
            }
    }
}

/// Wire input a live run skips instead of ending on: counted, logged the first time per
/// kind. (Only local faults end `server train`.)
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SkippedInput {
    /// Frames refused on any topic (bad header, checksum, payload, schema).
    pub frames_refused: u64,
    /// Decoded transitions the replay buffer cannot hold (a NaN or infinity).
    pub transitions_refused: u64,
}

impl SkippedInput {
    /// A frame the link refused: `Ok` and counted; any other link error is returned.
    pub(super) fn frame<T>(
        &mut self,
        r: Result<T, proto::link::LinkError>,
    ) -> Result<Option<T>, proto::link::LinkError> {
        match r {
            Ok(v) => Ok(Some(v)),
            Err(e @ proto::link::LinkError::Rejected { .. }) => {
                if self.frames_refused == 0 {
                    tracing::warn!(error = %e, "refused a frame; skipping it (counted as frames_refused, logged once)");
                }
                self.frames_refused += 1;
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// A transition the learner cannot take.
    pub(super) fn transition(&mut self, e: &dyn std::fmt::Display) {
        if self.transitions_refused == 0 {
            tracing::warn!(error = %e, "refused a transition; skipping it (counted as transitions_refused, logged once)");
        }
        self.transitions_refused += 1;
    }
}

/// What a training run did.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub episodes: u64,
    pub env_steps: u64,
    pub updates: u64,
    pub weights_version: u64,
    pub wall_s: f64,
    pub completion_last_100: f64,
    pub ee_last_100: f64,
    /// Transitions the daemons sent that never reached the learner, lost anywhere (see
    /// `proto::link::ServerCounters::transitions_lost`).
    pub transitions_lost: u64,
    /// Of those, what the daemons report they could not deliver.
    pub transitions_dropped_onboard: u64,
    /// Wire input skipped (refused frames and transitions).
    pub input_skipped: SkippedInput,
    /// iceoryx2 failures the link counted and survived (`ServerCounters::transport_errors`).
    pub transport_errors: u64,
    /// On-policy learners (PPO): transitions taken in but not learned from, because an
    /// earlier policy version chose their actions or the rollout was full (0 for the
    /// off-policy learners).
    pub transitions_off_policy: u64,
    /// This run's identity (the same across resumes, one epoch more each).
    #[serde(skip)]
    pub run: proto::RunIdentity,
    pub policy_lag: LagHistogram,
    /// Validation completion of the exported actor (`None`: validation off).
    pub validation_completion: Option<f64>,
    /// Wall time at which the exported actor was validated.
    pub best_validation_at_s: Option<f64>,
    /// The exported actor's margin over the planner frontier on the validation scenarios
    /// (Mbit/J; `None`: validation off, or no completed validation mission).
    pub validation_margin: Option<f64>,
    /// The exported actor: the best validated one, or the last without validation.
    pub actor_path: PathBuf,
    pub checkpoint_dir: PathBuf,
}

pub(super) struct Window {
    pub(super) items: std::collections::VecDeque<(bool, f64, u32)>,
}

impl Window {
    pub(super) fn push(&mut self, success: bool, ee: f64, served: u32) {
        if self.items.len() == 100 {
            self.items.pop_front();
        }
        self.items.push_back((success, ee, served));
    }
    pub(super) fn completion(&self) -> f64 {
        if self.items.is_empty() {
            0.0
        } else {
            self.items.iter().filter(|x| x.0).count() as f64 / self.items.len() as f64
        }
    }
    pub(super) fn ee(&self) -> f64 {
        if self.items.is_empty() {
            0.0
        } else {
            self.items.iter().map(|x| x.1).sum::<f64>() / self.items.len() as f64
        }
    }
    pub(super) fn served(&self) -> f64 {
        if self.items.is_empty() {
            0.0
        } else {
            self.items.iter().map(|x| f64::from(x.2)).sum::<f64>() / self.items.len() as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_buckets() {
        let mut h = LagHistogram::default();
        for l in [0, 1, 2, 3, 4, 8, 16, 32, 1000] {
            h.record(l);
        }
        assert_eq!(h.buckets, [1, 1, 2, 1, 1, 1, 2]);
        // a version ahead of the learner is another run's, not lag 0
        h.record_versions(5, 133);
        h.record_versions(5, 5);
        assert_eq!((h.buckets[0], h.other_run), (2, 1));
        // by run: another run's version 3 is not lag 2 of this run's 5
        h.record_acted(77, 5, 78, 3);
        assert_eq!(h.other_run, 2);
        h.record_acted(77, 5, 77, 3);
        assert_eq!(h.buckets[2], 3);
        // the untrained placeholder lags by the learner's version
        h.record_acted(77, 5, 0, 0);
        assert_eq!(h.buckets[3], 2);
        assert!(
            h.mean_bucket_label()
                .contains("2 transitions acted by another run")
        );
    }
}
