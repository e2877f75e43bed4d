//! Demonstrations (not in the paper): missions flown by the project's mission planner
//! ([`shared::planner::MissionPlanner`], at V_eco or a faster cruise, with a hover over each
//! CU), recorded as the learner's transitions. A share of every batch comes from them
//! (`learner.demo_fraction`), so the critics learn what the planner's flight is worth, and a
//! behaviour-cloning term pulls the actor towards the planner's action where the critics
//! rate it higher (`learner.bc_weight`, `learner.bc_q_filter`; Nair et al. 2018).
//!
//! Why: under `efficient_time_priced` the learned actors' own reward ranks the planner's
//! flight above theirs, and they do not find it (README "Making it learn", step 15). Samples
//! of that flight are free here: the world model steps millions of times a second.
//!
//! The server steps the world for them as validation does (the world model is a pure
//! function); they are flown under the task the actors fly now, because the rewards depend
//! on the curriculum values, and on training scenarios the actors never get.

use serde::{Deserialize, Serialize};
use shared::planner::MissionPlanner;
use shared::{
    Ablation, EpisodeMetrics, EvalSummary, Scenario, ScenarioSet, Task, UavIsacEnv, WorldConfig,
};

use crate::replay::{Replay, ReplayError};

/// `[demonstrations]` of a training profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DemonstrationConfig {
    /// Planner missions held (counts episodes; 0: no demonstrations).
    pub episodes: u64,
    /// Steps the planner hovers over each CU once it is served (the frontier's knob).
    pub hover_steps: u32,
    /// Cruise speed between nodes in m/s; 0: V_eco (the frontier's planner). 31 m/s with 10
    /// steps of hover lies above the V_eco frontier (README, "The yardstick").
    pub cruise_mps: f64,
    /// Fly them again under the current curriculum values whenever its progress has moved
    /// this far since they were flown, and once when it reaches 1 (a fraction of the
    /// curriculum, in (0, 1]).
    pub refresh_progress: f64,
}

impl Default for DemonstrationConfig {
    fn default() -> Self {
        Self {
            episodes: 0,
            hover_steps: 10,
            cruise_mps: 0.0,
            refresh_progress: 0.1,
        }
    }
}

impl DemonstrationConfig {
    /// The planner these settings describe.
    pub fn planner(&self) -> MissionPlanner {
        let p = MissionPlanner::new(self.hover_steps);
        if self.cruise_mps > 0.0 {
            p.with_cruise_speed(self.cruise_mps)
        } else {
            p
        }
    }

    /// Checks every field; the error names the first bad one (without its section).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.cruise_mps.is_finite() && self.cruise_mps >= 0.0) {
            return Err((
                "cruise_mps",
                format!(
                    "must be a finite speed >= 0 m/s (0: V_eco), got {}",
                    self.cruise_mps
                ),
            ));
        }
        let r = self.refresh_progress;
        if !(r.is_finite() && r > 0.0 && r <= 1.0) {
            return Err((
                "refresh_progress",
                format!("must be a fraction of the curriculum in (0, 1], got {r}"),
            ));
        }
        if self.episodes > MAX_EPISODES {
            return Err((
                "episodes",
                format!(
                    "at most {MAX_EPISODES} missions (each up to N_max transitions in memory), got {}",
                    self.episodes
                ),
            ));
        }
        Ok(())
    }
}

/// Most demonstration missions a profile may ask for (≈ 100 transitions of 212 bytes each:
/// 2 GB at this many).
pub const MAX_EPISODES: u64 = 100_000;

/// Demonstrations take training-set scenarios from this index on, far beyond the episodes of
/// any run, so they are missions the actors are not also flying.
pub const FIRST_SCENARIO: u64 = 1 << 40;

/// Why demonstrations could not be flown.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The world refused the configuration or a step.
    #[error("world model: {0}")]
    World(String),
    /// A transition the replay refuses (a non-finite value).
    #[error("demonstration transition")]
    Replay(#[from] ReplayError),
}

/// What a set of demonstrations holds.
#[derive(Debug)]
pub struct DemoSet {
    /// The transitions, in the replay's row layout (policy version 0).
    pub replay: Replay,
    /// The spec §4 summary of the missions flown.
    pub summary: EvalSummary,
}

/// Flies `cfg.episodes` planner missions in `world` under `task`, on the training scenarios
/// from index `first_scenario` on, full episodes. Every step is a transition as the actors
/// send it: the world's reward total, `terminated` at every end outcome (spec §3.9).
pub fn fly_demonstrations(
    world: &WorldConfig,
    ablation: Ablation,
    task: Task,
    cfg: &DemonstrationConfig,
    first_scenario: u64,
) -> Result<DemoSet, DemoError> {
    let world_err = |e: &dyn std::fmt::Display| DemoError::World(e.to_string());
    let mut env = UavIsacEnv::new(world.clone(), ablation).map_err(|e| world_err(&e))?;
    let mut metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
    let mut planner = cfg.planner();
    type Row = (
        [f32; shared::OBS_DIM],
        [f32; shared::ACT_DIM],
        f32,
        [f32; shared::OBS_DIM],
        bool,
    );
    let mut rows: Vec<Row> = Vec::new();
    let mut reports = Vec::with_capacity(cfg.episodes as usize);
    for i in 0..cfg.episodes {
        let scenario = Scenario::from_set(
            ScenarioSet::Train,
            first_scenario + i,
            &world.area,
            &world.scenario,
        );
        let mut obs = env.reset_with(scenario, task).map_err(|e| world_err(&e))?;
        metrics.clear();
        loop {
            let action = planner.act(&env);
            let step = env.step(&action).map_err(|e| world_err(&e))?;
            metrics.observe(&step);
            rows.push((
                obs,
                action.map(|a| a.clamp(-1.0, 1.0) as f32),
                step.reward.total as f32,
                step.obs,
                step.terminated,
            ));
            obs = step.obs;
            if step.terminated {
                break;
            }
        }
        reports.push(metrics.report());
    }
    let mut replay = Replay::new(rows.len().max(1));
    for (o, a, r, o2, done) in &rows {
        replay.push(o, a, *r, o2, *done, 0)?;
    }
    Ok(DemoSet {
        replay,
        summary: EvalSummary::from_reports(&reports, task.r_min_bps, task.gamma_sens),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::Preset;

    #[test]
    fn demonstrations_are_the_planners_missions_as_transitions() {
        let world = Preset::EfficientLeanSensing.world();
        let cfg = DemonstrationConfig {
            episodes: 4,
            hover_steps: 10,
            cruise_mps: 31.0,
            ..DemonstrationConfig::default()
        };
        let task = Task::final_for(&world);
        let d = fly_demonstrations(&world, Ablation::None, task, &cfg, FIRST_SCENARIO).unwrap();
        // Every mission is one transition per step, and the planner completes them.
        assert_eq!(d.summary.episodes, 4);
        assert_eq!(d.summary.completion_rate, 1.0);
        let mean_steps = |d: &DemoSet| d.summary.mean_steps_completed.unwrap();
        assert_eq!(d.replay.len() as f64, mean_steps(&d) * 4.0);
        // One terminal transition per mission, the last of each.
        let st = d.replay.state();
        let done: usize = st
            .rows
            .chunks(crate::replay::ROW)
            .filter(|r| r[crate::replay::COL_DONE] == 1.0)
            .count();
        assert_eq!(done, 4);
        // Deterministic, and another first scenario flies other missions.
        let again = fly_demonstrations(&world, Ablation::None, task, &cfg, FIRST_SCENARIO).unwrap();
        assert_eq!(again.replay.state().rows, st.rows);
        let other =
            fly_demonstrations(&world, Ablation::None, task, &cfg, FIRST_SCENARIO + 4).unwrap();
        assert_ne!(other.replay.state().rows, st.rows);
        // The faster cruise is what was flown: faster than the V_eco planner's missions.
        let v_eco = DemonstrationConfig {
            cruise_mps: 0.0,
            ..cfg.clone()
        };
        let slow =
            fly_demonstrations(&world, Ablation::None, task, &v_eco, FIRST_SCENARIO).unwrap();
        assert!(
            mean_steps(&slow) > mean_steps(&d),
            "{} vs {}",
            mean_steps(&slow),
            mean_steps(&d)
        );
    }

    #[test]
    fn bad_settings_are_named() {
        for (cfg, field) in [
            (
                DemonstrationConfig {
                    cruise_mps: -1.0,
                    ..Default::default()
                },
                "cruise_mps",
            ),
            (
                DemonstrationConfig {
                    refresh_progress: 0.0,
                    ..Default::default()
                },
                "refresh_progress",
            ),
            (
                DemonstrationConfig {
                    episodes: MAX_EPISODES + 1,
                    ..Default::default()
                },
                "episodes",
            ),
        ] {
            assert_eq!(cfg.validate().unwrap_err().0, field);
        }
        DemonstrationConfig::default().validate().unwrap();
    }
}
