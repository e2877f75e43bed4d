//! Pure UAV-ISAC world model of CG-SAC (Guo & Lai, "Curriculum-Guided Reinforcement
//! Learning for Energy-Efficient UAV-ISAC in Post-Disaster Search-and-Rescue Operations"),
//! exactly as fixed by the project's executable specification (`spec/model.md`).
//!
//! No I/O, no clock, seeded: the same inputs give the same numbers on every machine.
//!
//! ```
//! use shared::{UavIsacEnv, WorldConfig, Ablation, Task, Scenario, ScenarioSet};
//! let cfg = WorldConfig::default(); // the `paper` preset
//! let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
//! let scenario = Scenario::from_set(ScenarioSet::Test, 0, &cfg.area, &cfg.scenario);
//! let obs = env.reset_with(scenario, Task::final_for(&cfg)).unwrap();
//! assert_eq!(obs.len(), 22);
//! let step = env.step(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
//! assert_eq!(step.t, 1);
//! ```

pub mod config;
pub mod curriculum;
pub mod env;
pub mod metrics;
pub mod physics;
pub mod planner;
pub mod scenario;

pub use config::{
    ACT_DIM, Ablation, AllocationOrder, ConfigError, EeForm, Interference, NUM_CUS, NUM_NODES,
    NUM_TARGETS, OBS_DIM, PenSensScope, Preset, SensingSplit, SensingVisit, SpeedForm, Task,
    TrackedOrder, WorldConfig,
};
pub use curriculum::{CurriculumConfig, CurriculumValues};
pub use env::{
    Action, Arrival, Observation, Outcome, RewardParts, StepError, StepResult, UavIsacEnv,
};
pub use metrics::{EpisodeMetrics, EpisodeReport, EvalSummary};
pub use scenario::{Scenario, ScenarioSet};
