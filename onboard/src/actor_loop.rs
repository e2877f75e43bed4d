//! The onboard actor's episode loop (pure: no I/O, no clock). The simulated world stands
//! in for sensors: each control step reads the observation, runs the policy, and applies
//! the action to [`shared::UavIsacEnv`]. Exploration noise comes from a seeded RNG owned
//! here, so a run is reproducible from its seed.

use crate::policy::ActorPolicy;
use proto::ExplorationMode;
use shared::scenario::SplitMix64;
use shared::{
    ACT_DIM, Ablation, ConfigError, EpisodeMetrics, EpisodeReport, OBS_DIM, Observation, Outcome,
    RewardParts, Scenario, Task, UavIsacEnv, WorldConfig,
};

/// One control step as the learner sees it (CleanRL's `terminated` kept apart: every end
/// outcome of this MDP is terminal, spec §3.9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Step index after the step (1 for the first).
    pub step: u32,
    pub obs: Observation,
    /// Post-tanh action in [−1, 1]⁷.
    pub action: [f32; ACT_DIM],
    /// log π(a|s) with the tanh correction; 0 for non-stochastic modes.
    pub log_prob: f32,
    pub reward: RewardParts,
    pub next_obs: Observation,
    pub terminated: bool,
    pub outcome: Outcome,
}

impl StepRecord {
    /// This step as a wire transition. `step` on the wire is the index of the observation
    /// (0 at reset), i.e. the record's step − 1.
    pub fn to_wire(
        &self,
        actor_id: u32,
        episode_id: u64,
        policy_version: u64,
        policy_run: u64,
        stochastic: bool,
        truncated: bool,
    ) -> proto::Transition {
        proto::Transition {
            actor_id,
            episode_id,
            step: self.step.saturating_sub(1),
            policy_version,
            obs: self.obs,
            action: self.action,
            log_prob: stochastic.then_some(self.log_prob),
            reward: proto::RewardParts::from(&self.reward),
            next_obs: self.next_obs,
            terminated: self.terminated,
            truncated,
            outcome: self.outcome,
            policy_run,
        }
    }
}

/// Runs episodes of one world with whatever policy the caller holds.
#[derive(Debug)]
pub struct EpisodeRunner {
    env: UavIsacEnv,
    metrics: EpisodeMetrics,
    rng: SplitMix64,
    obs: Observation,
    exploration: ExplorationMode,
    running: bool,
}

impl EpisodeRunner {
    pub fn new(
        world: WorldConfig,
        ablation: Ablation,
        noise_seed: u64,
    ) -> Result<Self, ConfigError> {
        let dt = world.kinematics.dt_s;
        let n_max = world.kinematics.n_max;
        let env = UavIsacEnv::new(world, ablation)?;
        Ok(Self {
            env,
            metrics: EpisodeMetrics::new(dt, n_max),
            rng: SplitMix64::new(noise_seed),
            obs: [0.0; OBS_DIM],
            exploration: ExplorationMode::Mean,
            running: false,
        })
    }

    pub fn env(&self) -> &UavIsacEnv {
        &self.env
    }

    pub fn set_ablation(&mut self, ablation: Ablation) {
        self.env.set_ablation(ablation);
    }

    /// Start an episode on `scenario` with `task`.
    pub fn begin(
        &mut self,
        scenario: Scenario,
        task: Task,
        exploration: ExplorationMode,
    ) -> Result<Observation, ConfigError> {
        self.obs = self.env.reset_with(scenario, task)?;
        self.metrics.clear();
        self.exploration = exploration;
        self.running = true;
        Ok(self.obs)
    }

    pub fn is_running(&self) -> bool {
        self.running
    }

    pub fn observation(&self) -> &Observation {
        &self.obs
    }

    /// Choose the action for the current observation (no allocation).
    #[inline]
    pub fn act(&mut self, policy: &mut ActorPolicy) -> ([f32; ACT_DIM], f32) {
        match self.exploration {
            ExplorationMode::Mean => (policy.mean_action(&self.obs), 0.0),
            ExplorationMode::Stochastic => {
                let mut noise = [0.0f32; ACT_DIM];
                for n in &mut noise {
                    *n = self.rng.normal() as f32;
                }
                policy.sample_action(&self.obs, &noise)
            }
            ExplorationMode::MeanPlusNoise { sigma } => {
                let mut a = policy.mean_action(&self.obs);
                for x in &mut a {
                    *x = (*x + sigma * self.rng.normal() as f32).clamp(-1.0, 1.0);
                }
                (a, 0.0)
            }
            ExplorationMode::Uniform => {
                let mut a = [0.0f32; ACT_DIM];
                for x in &mut a {
                    *x = self.rng.uniform(-1.0, 1.0) as f32;
                }
                (a, 0.0)
            }
        }
    }

    /// Apply a chosen action; returns `None` when no episode is running.
    #[inline]
    pub fn apply(&mut self, action: [f32; ACT_DIM], log_prob: f32) -> Option<StepRecord> {
        if !self.running {
            return None;
        }
        let a64 = action.map(f64::from);
        let s = self.env.step(&a64).ok()?;
        self.metrics.observe(&s);
        let rec = StepRecord {
            step: s.t,
            obs: self.obs,
            action,
            log_prob,
            reward: s.reward,
            next_obs: s.obs,
            terminated: s.terminated,
            outcome: s.outcome,
        };
        self.obs = s.obs;
        if s.terminated {
            self.running = false;
        }
        Some(rec)
    }

    /// `act` then `apply`.
    #[inline]
    pub fn step(&mut self, policy: &mut ActorPolicy) -> Option<StepRecord> {
        let (a, lp) = self.act(policy);
        self.apply(a, lp)
    }

    /// Spec §4 metrics of the current (or just finished) episode.
    pub fn report(&self) -> EpisodeReport {
        self.metrics.report()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::actor::{HeadKind, PAPER_LAYER_SIZES};
    use shared::ScenarioSet;

    fn zero_policy(head: HeadKind) -> ActorPolicy {
        let mut sizes = PAPER_LAYER_SIZES;
        sizes[3] = head.out_dim() as u32;
        let n: usize = sizes
            .windows(2)
            .map(|w| (w[0] * w[1] + w[1]) as usize)
            .sum();
        ActorPolicy::from_parts(&sizes, head, &vec![0.0; n], 1).unwrap()
    }

    #[test]
    fn zero_mean_policy_hovers_until_timeout() {
        let cfg = WorldConfig::default();
        let mut runner = EpisodeRunner::new(cfg.clone(), Ablation::None, 7).unwrap();
        let mut policy = zero_policy(HeadKind::SquashedGaussian);
        let sc = Scenario::from_set(ScenarioSet::Test, 3, &cfg.area, &cfg.scenario);
        runner
            .begin(sc, Task::final_for(&cfg), ExplorationMode::Mean)
            .unwrap();
        let mut n = 0;
        while let Some(rec) = runner.step(&mut policy) {
            n += 1;
            assert_eq!(rec.action, [0.0; 7]);
            if rec.terminated {
                assert_eq!(rec.outcome, Outcome::Timeout);
            }
        }
        assert_eq!(n, 800);
        let r = runner.report();
        assert_eq!(r.steps, 800);
        assert_eq!(r.outcome, Outcome::Timeout);
        assert!(runner.step(&mut policy).is_none());
    }

    #[test]
    fn exploration_modes_stay_in_bounds_and_are_seeded() {
        let cfg = WorldConfig::default();
        let sc = Scenario::from_set(ScenarioSet::Train, 0, &cfg.area, &cfg.scenario);
        let mut policy = zero_policy(HeadKind::SquashedGaussian);
        let run = |mode, seed| {
            let mut runner = EpisodeRunner::new(cfg.clone(), Ablation::None, seed).unwrap();
            runner.begin(sc, Task::final_for(&cfg), mode).unwrap();
            let mut p = zero_policy(HeadKind::SquashedGaussian);
            (0..50)
                .filter_map(|_| runner.step(&mut p))
                .collect::<Vec<_>>()
        };
        for mode in [
            ExplorationMode::Stochastic,
            ExplorationMode::MeanPlusNoise { sigma: 0.3 },
            ExplorationMode::Uniform,
        ] {
            let a = run(mode, 1);
            assert_eq!(a, run(mode, 1), "{mode:?} is reproducible");
            assert_ne!(a, run(mode, 2), "{mode:?} depends on the seed");
            assert!(
                a.iter()
                    .all(|r| r.action.iter().all(|x| (-1.0..=1.0).contains(x)))
            );
            if mode == ExplorationMode::Stochastic {
                // zero weights: log-std 0, so log π is finite and not zero
                assert!(
                    a.iter()
                        .all(|r| r.log_prob.is_finite() && r.log_prob != 0.0)
                );
            }
        }
        let _ = policy.mean_action(&[0.0; 22]);
    }
}
