//! One-step rollout over the mission planner (Bertsekas' rollout): at every step, score a
//! few motion commands around the planner's own by flying the planner from each to the
//! mission's end in the world model, and fly the best. A policy-improvement step: it is
//! never worse than the planner on the score it maximises, and it needs the model, so it
//! runs on the server (demonstrations a learner clones), never onboard.
//!
//! Why speed and heading only: measured over `reference`'s demonstrator, candidates on the
//! radio (sensing split, CU allocation) added +0.0002 Mbit/J where speed and heading added
//! +0.021 (issue 38; docs/research/rollout.md).

use super::MissionPlanner;
use crate::env::{Action, Outcome, UavIsacEnv};

/// What a [`RolloutPlanner`] tries and how it scores a mission.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutSettings {
    /// The mission's score is its EE (Mbit/J) minus this per step: EE can be bought with
    /// time, and this is about the slope of the planner envelope near 110 steps, so the
    /// rollout trades steps for EE at the rate the yardstick does.
    pub step_price_mbit_per_j: f64,
    /// Candidates: the planner's horizontal speed times each factor (its heading kept).
    pub speed_factors: Vec<f64>,
    /// Candidates: the planner's horizontal command turned by each angle, degrees (its
    /// speed kept).
    pub heading_turns_deg: Vec<f64>,
}

impl Default for RolloutSettings {
    /// The candidates measured in issue 38: speed × 0, 0.5, 0.8, 1.2, 1.5; heading ±12°, ±30°.
    fn default() -> Self {
        Self {
            step_price_mbit_per_j: 0.0054,
            speed_factors: vec![0.0, 0.5, 0.8, 1.2, 1.5],
            heading_turns_deg: vec![-30.0, -12.0, 12.0, 30.0],
        }
    }
}

impl RolloutSettings {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let p = self.step_price_mbit_per_j;
        if !(p.is_finite() && p >= 0.0) {
            return Err(("step_price_mbit_per_j", format!("must be >= 0, got {p}")));
        }
        if let Some(f) = self
            .speed_factors
            .iter()
            .find(|f| !(f.is_finite() && **f >= 0.0))
        {
            return Err(("speed_factors", format!("must be finite and >= 0, got {f}")));
        }
        if let Some(a) = self
            .heading_turns_deg
            .iter()
            .find(|a| !(a.is_finite() && a.abs() <= 180.0))
        {
            return Err((
                "heading_turns_deg",
                format!("must be in [-180, 180], got {a}"),
            ));
        }
        Ok(())
    }

    /// The candidate commands around the planner's `v` (world axes, m/s), `v` itself first.
    pub fn candidates(&self, v: [f64; 3]) -> Vec<[f64; 3]> {
        let mut out =
            Vec::with_capacity(1 + self.speed_factors.len() + self.heading_turns_deg.len());
        out.push(v);
        for &f in &self.speed_factors {
            out.push([v[0] * f, v[1] * f, v[2]]);
        }
        for &deg in &self.heading_turns_deg {
            let (s, c) = deg.to_radians().sin_cos();
            out.push([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]);
        }
        out
    }
}

/// The mission planner improved by one step of rollout ([`RolloutSettings`]).
///
/// Like the planner it keeps state between steps: call [`Self::act`] once per step and step
/// the world with its action. The score is the EE of the whole mission, so it counts the
/// rates and powers of the steps it chose (as its own rollout of the chosen command flew
/// them: the world model is deterministic).
#[derive(Debug, Clone)]
pub struct RolloutPlanner {
    base: MissionPlanner,
    settings: RolloutSettings,
    /// Σ_t Σ_m R_m and Σ_t P_total of the mission so far (EE = their ratio: dt cancels).
    rate_sum: f64,
    power_sum: f64,
}

/// A candidate's rollout: its score and its first step's Σ_m R_m and P_total.
struct Scored {
    score: f64,
    rate: f64,
    power: f64,
}

impl RolloutPlanner {
    pub fn new(base: MissionPlanner, settings: RolloutSettings) -> Self {
        Self {
            base,
            settings,
            rate_sum: 0.0,
            power_sum: 0.0,
        }
    }

    pub fn settings(&self) -> &RolloutSettings {
        &self.settings
    }

    /// The base planner it improves.
    pub fn base(&self) -> &MissionPlanner {
        &self.base
    }

    /// Takes a mission over where it stands, as [`MissionPlanner::take_over`] does, with
    /// the bits and the energy (J) flown so far (the score is the whole mission's EE).
    pub fn take_over(&mut self, env: &UavIsacEnv, bits: f64, energy_j: f64) {
        let dt = env.config().kinematics.dt_s;
        self.base.take_over(env);
        self.rate_sum = bits / dt;
        self.power_sum = energy_j / dt;
    }

    /// The best candidate's action for the current state.
    pub fn act(&mut self, env: &UavIsacEnv) -> Action {
        if env.state().t == 0 {
            self.rate_sum = 0.0;
            self.power_sum = 0.0;
        }
        let own = self.base.command(env);
        let mut best: Option<(Scored, [f64; 3])> = None;
        for v in self.settings.candidates(own) {
            let s = self.score(env, v);
            // Strictly better only: ties keep the earlier candidate, the planner's own first.
            if best.as_ref().is_none_or(|(b, _)| s.score > b.score) {
                best = Some((s, v));
            }
        }
        let (s, v) = best.expect("the planner's own command is a candidate");
        self.rate_sum += s.rate;
        self.power_sum += s.power;
        self.base.radio(env, v)
    }

    /// Flies `v` now and the planner after it to the mission's end: the mission's EE minus
    /// the step price (−∞ for a mission that does not succeed).
    fn score(&self, env: &UavIsacEnv, v: [f64; 3]) -> Scored {
        let mut env = env.clone();
        let mut planner = self.base.clone();
        let (mut rate_sum, mut power_sum) = (self.rate_sum, self.power_sum);
        let mut action = planner.radio(&env, v);
        let mut first: Option<(f64, f64)> = None;
        loop {
            let step = env.step(&action).expect("a running mission steps");
            let (rate, power) = (step.rates_bps.iter().sum::<f64>(), step.p_total_w);
            first.get_or_insert((rate, power));
            rate_sum += rate;
            power_sum += power;
            if step.terminated {
                let score = if step.outcome == Outcome::Success && power_sum > 0.0 {
                    rate_sum / power_sum / 1e6
                        - self.settings.step_price_mbit_per_j * f64::from(step.t)
                } else {
                    f64::NEG_INFINITY
                };
                let (rate, power) = first.expect("one step at least");
                return Scored { score, rate, power };
            }
            action = planner.act(&env);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Ablation, Task};
    use crate::{EpisodeMetrics, Preset, Scenario, ScenarioSet};

    fn fly(
        env: &mut UavIsacEnv,
        mut act: impl FnMut(&UavIsacEnv) -> Action,
    ) -> crate::EpisodeReport {
        let cfg = env.config().clone();
        let mut m = EpisodeMetrics::new(cfg.kinematics.dt_s, cfg.kinematics.n_max);
        loop {
            let a = act(env);
            let step = env.step(&a).unwrap();
            m.observe(&step);
            if step.terminated {
                return m.report();
            }
        }
    }

    #[test]
    fn candidates_scale_and_turn_the_planners_command() {
        let s = RolloutSettings::default();
        let c = s.candidates([3.0, 4.0, -1.0]);
        assert_eq!(c.len(), 10);
        assert_eq!(c[0], [3.0, 4.0, -1.0]);
        assert_eq!(c[1], [0.0, 0.0, -1.0]);
        assert_eq!(c[5], [4.5, 6.0, -1.0]);
        for turned in &c[6..] {
            let n = (turned[0].hypot(turned[1]) - 5.0).abs();
            assert!(n < 1e-12 && turned[2] == -1.0, "{turned:?}");
        }
        assert!(
            RolloutSettings {
                speed_factors: vec![-1.0],
                ..s.clone()
            }
            .validate()
            .is_err()
        );
        assert!(
            RolloutSettings {
                step_price_mbit_per_j: f64::NAN,
                ..s.clone()
            }
            .validate()
            .is_err()
        );
        s.validate().unwrap();
    }

    /// With no candidate but its own, the rollout flies the planner's missions exactly;
    /// with the default candidates it scores at least as well as the planner on its own
    /// score (a policy-improvement step), mission by mission.
    #[test]
    fn the_rollout_is_the_planner_without_candidates_and_no_worse_with_them() {
        let world = Preset::EfficientTimePricedNext.world();
        let task = Task::final_for(&world);
        let price = RolloutSettings::default().step_price_mbit_per_j;
        let score = |r: &crate::EpisodeReport| r.ee_mbit_per_j - price * f64::from(r.steps);
        let mut better = 0;
        for i in 0..3 {
            let scenario =
                Scenario::from_set(ScenarioSet::Validation, i, &world.area, &world.scenario);
            let mut env = UavIsacEnv::new(world.clone(), Ablation::None).unwrap();
            env.reset_with(scenario, task).unwrap();
            let mut planner = MissionPlanner::new(10);
            let base = fly(&mut env.clone(), |e| planner.act(e));
            let none = RolloutSettings {
                speed_factors: vec![],
                heading_turns_deg: vec![],
                ..Default::default()
            };
            let mut same = RolloutPlanner::new(MissionPlanner::new(10), none);
            let same_r = fly(&mut env.clone(), |e| same.act(e));
            assert_eq!(
                (same_r.steps, same_r.bits, same_r.energy_j),
                (base.steps, base.bits, base.energy_j)
            );
            let mut roll = RolloutPlanner::new(MissionPlanner::new(10), RolloutSettings::default());
            let r = fly(&mut env.clone(), |e| roll.act(e));
            assert_eq!(r.outcome, Outcome::Success);
            assert!(
                score(&r) >= score(&base) - 1e-12,
                "{i}: {} < {}",
                score(&r),
                score(&base)
            );
            better += usize::from(score(&r) > score(&base) + 1e-6);
        }
        assert!(better >= 1, "the rollout improved no mission");
    }
}
