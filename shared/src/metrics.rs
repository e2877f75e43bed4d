//! Episode and evaluation metrics (spec §4). An [`EpisodeMetrics`] accumulator is fed
//! every [`StepResult`] of one episode by whatever policy runs it; [`EvalSummary`]
//! aggregates finished episodes over a test set.

use crate::config::NUM_NODES;
use crate::env::{Arrival, Outcome, StepResult};
use serde::{Deserialize, Serialize};

/// The metrics of one finished (or cut) episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeReport {
    pub outcome: Outcome,
    pub steps: u32,
    pub served: u32,
    pub served_mask: [bool; NUM_NODES],
    /// Σ_t Σ_m R_m δt.
    pub bits: f64,
    /// Σ_t P_total δt.
    pub energy_j: f64,
    /// bits / energy, in Mbit/J.
    pub ee_mbit_per_j: f64,
    pub mean_speed_mps: f64,
    /// ‖v_xy‖ of every step.
    pub speeds_mps: Vec<f64>,
    pub arrivals: Vec<Arrival>,
    /// Undiscounted return Σ r_t.
    pub episode_return: f64,
}

/// Accumulates spec §4 metrics step by step.
#[derive(Debug, Clone)]
pub struct EpisodeMetrics {
    dt_s: f64,
    outcome: Outcome,
    steps: u32,
    served_mask: [bool; NUM_NODES],
    bits: f64,
    energy_j: f64,
    speeds: Vec<f64>,
    arrivals: Vec<Arrival>,
    episode_return: f64,
}

impl EpisodeMetrics {
    pub fn new(dt_s: f64, n_max: u32) -> Self {
        Self {
            dt_s,
            outcome: Outcome::Running,
            steps: 0,
            served_mask: [false; NUM_NODES],
            bits: 0.0,
            energy_j: 0.0,
            speeds: Vec::with_capacity(n_max as usize),
            arrivals: Vec::with_capacity(2 * NUM_NODES),
            episode_return: 0.0,
        }
    }

    /// Start a new episode, keeping the allocations.
    pub fn clear(&mut self) {
        self.outcome = Outcome::Running;
        self.steps = 0;
        self.served_mask = [false; NUM_NODES];
        self.bits = 0.0;
        self.energy_j = 0.0;
        self.speeds.clear();
        self.arrivals.clear();
        self.episode_return = 0.0;
    }

    pub fn observe(&mut self, s: &StepResult) {
        self.steps = s.t;
        self.outcome = s.outcome;
        self.served_mask = s.served;
        self.bits += s.rates_bps.iter().sum::<f64>() * self.dt_s;
        self.energy_j += s.p_total_w * self.dt_s;
        self.speeds.push(s.speed_xy_mps);
        self.episode_return += s.reward.total;
        self.arrivals.extend_from_slice(s.arrivals.as_slice());
    }

    pub fn steps(&self) -> u32 {
        self.steps
    }

    pub fn report(&self) -> EpisodeReport {
        let mean_speed = if self.speeds.is_empty() {
            0.0
        } else {
            self.speeds.iter().sum::<f64>() / self.speeds.len() as f64
        };
        EpisodeReport {
            outcome: self.outcome,
            steps: self.steps,
            served: self.served_mask.iter().filter(|&&b| b).count() as u32,
            served_mask: self.served_mask,
            bits: self.bits,
            energy_j: self.energy_j,
            ee_mbit_per_j: if self.energy_j > 0.0 {
                self.bits / self.energy_j / 1e6
            } else {
                0.0
            },
            mean_speed_mps: mean_speed,
            speeds_mps: self.speeds.clone(),
            arrivals: self.arrivals.clone(),
            episode_return: self.episode_return,
        }
    }
}

/// Test-set aggregates (spec §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    pub episodes: usize,
    pub completed: usize,
    /// completed / episodes.
    pub completion_rate: f64,
    /// Mean EE over all episodes (Mbit/J).
    pub mean_ee_mbit_per_j: f64,
    /// Mean EE over completed episodes; `None` if none completed.
    pub mean_ee_completed_mbit_per_j: Option<f64>,
    /// Mean steps over completed episodes.
    pub mean_steps_completed: Option<f64>,
    /// Mean served nodes per episode.
    pub mean_served: f64,
    /// Share of CU arrivals with R_m ≥ the threshold it was computed for.
    pub rate_satisfaction: Option<f64>,
    pub rate_threshold_bps: f64,
    /// Share of target arrivals with ε ≤ the sensing threshold.
    pub sensing_satisfaction: Option<f64>,
    pub sensing_threshold: f64,
    /// Mean of per-episode mean horizontal speeds.
    pub mean_speed_mps: f64,
    /// Count of each outcome, in [`Outcome::ALL`] order.
    pub outcomes: [usize; 5],
}

/// Share of CU arrivals whose recorded rate meets `threshold_bps` (the 10–85 Mbps sweep).
pub fn rate_satisfaction(reports: &[EpisodeReport], threshold_bps: f64) -> Option<f64> {
    let (mut n, mut ok) = (0usize, 0usize);
    for a in reports
        .iter()
        .flat_map(|r| r.arrivals.iter())
        .filter(|a| a.is_cu())
    {
        n += 1;
        ok += usize::from(a.value.is_some_and(|v| v >= threshold_bps));
    }
    (n > 0).then(|| ok as f64 / n as f64)
}

/// Share of target arrivals whose ε meets `threshold`.
pub fn sensing_satisfaction(reports: &[EpisodeReport], threshold: f64) -> Option<f64> {
    let (mut n, mut ok) = (0usize, 0usize);
    for a in reports
        .iter()
        .flat_map(|r| r.arrivals.iter())
        .filter(|a| !a.is_cu())
    {
        n += 1;
        ok += usize::from(a.value.is_some_and(|v| v <= threshold));
    }
    (n > 0).then(|| ok as f64 / n as f64)
}

fn mean(xs: impl Iterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

impl EvalSummary {
    /// Aggregate reports with the paper's thresholds (25 Mbps, ε ≤ 1e10) or others.
    pub fn from_reports(
        reports: &[EpisodeReport],
        rate_threshold_bps: f64,
        sensing_threshold: f64,
    ) -> Self {
        let completed: Vec<&EpisodeReport> = reports
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .collect();
        let mut outcomes = [0usize; 5];
        for r in reports {
            let i = Outcome::ALL
                .iter()
                .position(|&o| o == r.outcome)
                .unwrap_or(0);
            outcomes[i] += 1;
        }
        Self {
            episodes: reports.len(),
            completed: completed.len(),
            completion_rate: if reports.is_empty() {
                0.0
            } else {
                completed.len() as f64 / reports.len() as f64
            },
            mean_ee_mbit_per_j: mean(reports.iter().map(|r| r.ee_mbit_per_j)).unwrap_or(0.0),
            mean_ee_completed_mbit_per_j: mean(completed.iter().map(|r| r.ee_mbit_per_j)),
            mean_steps_completed: mean(completed.iter().map(|r| f64::from(r.steps))),
            mean_served: mean(reports.iter().map(|r| f64::from(r.served))).unwrap_or(0.0),
            rate_satisfaction: rate_satisfaction(reports, rate_threshold_bps),
            rate_threshold_bps,
            sensing_satisfaction: sensing_satisfaction(reports, sensing_threshold),
            sensing_threshold,
            mean_speed_mps: mean(reports.iter().map(|r| r.mean_speed_mps)).unwrap_or(0.0),
            outcomes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(
        outcome: Outcome,
        steps: u32,
        bits: f64,
        energy: f64,
        arrivals: Vec<Arrival>,
    ) -> EpisodeReport {
        EpisodeReport {
            outcome,
            steps,
            served: if outcome == Outcome::Success { 6 } else { 2 },
            served_mask: [outcome == Outcome::Success; NUM_NODES],
            bits,
            energy_j: energy,
            ee_mbit_per_j: bits / energy / 1e6,
            mean_speed_mps: 20.0,
            speeds_mps: vec![20.0; steps as usize],
            arrivals,
            episode_return: 0.0,
        }
    }

    #[test]
    fn aggregates_by_hand() {
        let a = |node, value: Option<f64>| Arrival {
            node,
            step: 1,
            value,
            met: true,
        };
        let reports = vec![
            report(
                Outcome::Success,
                100,
                1e9,
                2e4,
                vec![a(0, Some(30e6)), a(1, Some(20e6)), a(3, Some(1e9))],
            ),
            report(
                Outcome::Success,
                120,
                6e8,
                3e4,
                vec![a(2, Some(90e6)), a(4, None)],
            ),
            report(Outcome::Timeout, 800, 1e8, 1e5, vec![]),
        ];
        let s = EvalSummary::from_reports(&reports, 25e6, 1e10);
        assert_eq!(s.completed, 2);
        assert!((s.completion_rate - 2.0 / 3.0).abs() < 1e-12);
        // EE: 1e9/2e4 = 50 kbit/J = 0.05 Mbit/J; 6e8/3e4 = 0.02; 1e8/1e5 = 0.001
        assert!((s.mean_ee_mbit_per_j - (0.05 + 0.02 + 0.001) / 3.0).abs() < 1e-12);
        assert!((s.mean_ee_completed_mbit_per_j.unwrap() - 0.035).abs() < 1e-12);
        assert_eq!(s.mean_steps_completed, Some(110.0));
        // CU arrivals 30, 20, 90 Mbps: 2 of 3 meet 25 Mbps; 1 of 3 meets 85 Mbps
        assert!((s.rate_satisfaction.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!((rate_satisfaction(&reports, 85e6).unwrap() - 1.0 / 3.0).abs() < 1e-12);
        // target arrivals ε = 1e9 (met) and ∞ (not): 1 of 2
        assert_eq!(s.sensing_satisfaction, Some(0.5));
        assert_eq!(s.outcomes, [0, 2, 0, 0, 1]);
    }

    #[test]
    fn empty_sets_report_none() {
        let s = EvalSummary::from_reports(&[], 25e6, 1e10);
        assert_eq!(s.completion_rate, 0.0);
        assert_eq!(s.mean_steps_completed, None);
        assert_eq!(s.rate_satisfaction, None);
    }
}
