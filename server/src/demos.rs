//! Demonstrations (not in the paper): missions flown by the project's mission planner
//! ([`shared::planner::MissionPlanner`], at V_eco or a faster cruise, with a hover over each
//! CU), recorded as the learner's transitions. A share of every batch comes from them
//! (`learner.demo_fraction`), so the critics learn what the planner's flight is worth, and a
//! behaviour-cloning term pulls the actor towards the planner's action where the critics
//! rate it higher (`learner.bc_weight`, `learner.bc_q_filter`; Nair et al. 2018).
//!
//! Why: under `efficient_time_priced` the learned actors' own reward ranks the planner's
//! flight above theirs, and they do not find it (docs/research/time-pricing.md). Samples
//! of that flight are free here: the world model steps millions of times a second.
//!
//! The server steps the world for them as validation does (the world model is a pure
//! function); they are flown under the task the actors fly now, because the rewards depend
//! on the curriculum values, and on training scenarios the actors never get.

use serde::{Deserialize, Serialize};
use shared::planner::rollout::{RolloutPlanner, RolloutSettings};
use shared::planner::{
    EeSpeedLaw, MAX_SENSING_LEAD_M, MissionPlanner, PlannerSettings, SENSING_MARGIN,
    with_planner_radio_lead,
};
use shared::{
    Ablation, Action, EpisodeMetrics, EpisodeReport, EvalSummary, Scenario, ScenarioSet, Task,
    UavIsacEnv, WorldConfig,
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
    /// steps of hover lies above the V_eco frontier (docs/research/planner-frontier.md).
    pub cruise_mps: f64,
    /// Fly them again under the current curriculum values whenever its progress has moved
    /// this far since they were flown, and once when it reaches 1 (a fraction of the
    /// curriculum, in (0, 1]).
    pub refresh_progress: f64,
    /// Missions flown by the current actor's motion with the mission planner's radio
    /// decision (`with_planner_radio`), for the radio alone (counts episodes; 0: none).
    /// DAgger's idea for the radio: the labels are on the actor's own path, where its radio
    /// is judged, not only on the planner's; these rows clone a3 … a6, never the flight.
    pub radio_relabel_episodes: u64,
    /// Fly those again with the then-current actor every this many wall seconds (> 0).
    pub radio_relabel_every_s: f64,
    /// **[choice]** Recovery demonstrations (counts episodes; 0: none): missions the current
    /// actor flies up to a switch step, and the mission planner then takes over where it
    /// stands (`MissionPlanner::take_over`) and finishes; the planner's steps are
    /// demonstration rows like the planner's own missions (cloned in full, learned by the
    /// critics), on the states a clone reaches rather than only on the planner's path.
    /// DAgger's idea (Ross et al. 2011) with the expert's own roll-out, so every row is a
    /// transition that was flown.
    pub recovery_episodes: u64,
    /// Fly those again with the then-current actor every this many wall seconds (> 0).
    pub recovery_every_s: f64,
    /// The switch step of each recovery mission is drawn uniformly from 0 … this (a step
    /// count); a mission that ends before it adds no row.
    pub recovery_switch_max_step: u32,
    /// The planner's factor on the sensing power that exactly meets Γ for a tracked target,
    /// in the demonstrations and the radio labels (≥ 1; the evaluation suite's planner: 1.1).
    /// A clone of "just enough" lands below Γ about as often as above
    /// (docs/research/sensing.md), a clone of a margin above it mostly above.
    pub sensing_margin: f64,
    /// **[choice]** The planner's EE price η for its transit speed, Mbit/J
    /// (`MissionPlanner::with_ee_speed_law`: slow where the channel is good, fast where it is
    /// poor; the cruise speed stays the cap); 0: it cruises at `cruise_mps` between nodes.
    pub ee_price_mbit_per_j: f64,
    /// The slowest that law flies between nodes, m/s (> 0; it leaves a CU at this speed).
    pub ee_floor_mps: f64,
    /// **[choice]** Aim for a point of a target's service disc this share of its radius
    /// from the target, nearest the way on (`MissionPlanner::with_target_waypoints`), in
    /// [0, 1); 0: the target itself.
    pub target_radius_share: f64,
    /// **[choice]** Switch the sensing power on this far (3-D, m) before the tracked
    /// target's service sphere, with the power that meets Γ at d_th times the margin
    /// (`MissionPlanner::with_sensing_lead`), in the demonstrations and the radio labels;
    /// 0: only inside it. A clone learns a switch on d_th a step late.
    pub sensing_lead_m: f64,
    /// **[choice]** The planner missions are flown by that planner improved by one step of
    /// rollout in the world model (`shared::planner::rollout`: candidate speeds and headings
    /// around its command, each scored by flying the planner to the mission's end), once the
    /// curriculum has reached its end (the search is about 60 ms a mission; before that the
    /// plain planner flies them); recovery missions are finished by it too. Search as the
    /// improvement operator, cloning as the distillation (issue 38; docs/research/rollout.md).
    pub rollout: bool,
    /// With `rollout`: the rollout's score is the mission's EE minus this per step, Mbit/J.
    pub rollout_step_price_mbit_per_j: f64,
}

impl Default for DemonstrationConfig {
    fn default() -> Self {
        Self {
            episodes: 0,
            hover_steps: 10,
            cruise_mps: 0.0,
            refresh_progress: 0.1,
            radio_relabel_episodes: 0,
            radio_relabel_every_s: 60.0,
            recovery_episodes: 0,
            recovery_every_s: 60.0,
            recovery_switch_max_step: 100,
            sensing_margin: SENSING_MARGIN,
            ee_price_mbit_per_j: 0.0,
            ee_floor_mps: 4.0,
            target_radius_share: 0.0,
            sensing_lead_m: 0.0,
            rollout: false,
            rollout_step_price_mbit_per_j: RolloutSettings::default().step_price_mbit_per_j,
        }
    }
}

impl DemonstrationConfig {
    /// The planner settings these describe (the fly command's flags describe the same).
    pub fn planner_settings(&self) -> PlannerSettings {
        PlannerSettings {
            hover_steps: self.hover_steps,
            cruise_mps: Some(self.cruise_mps).filter(|&v| v > 0.0),
            sensing_margin: self.sensing_margin,
            ee_speed_law: (self.ee_price_mbit_per_j > 0.0).then_some(EeSpeedLaw {
                ee_price_bit_per_j: self.ee_price_mbit_per_j * 1e6,
                floor_mps: self.ee_floor_mps,
            }),
            target_radius_share: Some(self.target_radius_share).filter(|&t| t > 0.0),
            sensing_lead_m: self.sensing_lead_m,
        }
    }

    /// The planner these settings describe.
    pub fn planner(&self) -> MissionPlanner {
        self.planner_settings().planner()
    }

    /// The rollout these settings describe (with `rollout`).
    pub fn rollout_settings(&self) -> RolloutSettings {
        RolloutSettings {
            step_price_mbit_per_j: self.rollout_step_price_mbit_per_j,
            ..RolloutSettings::default()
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
        for (field, n) in [
            ("episodes", self.episodes),
            ("radio_relabel_episodes", self.radio_relabel_episodes),
            ("recovery_episodes", self.recovery_episodes),
        ] {
            if n > MAX_EPISODES {
                return Err((
                    field,
                    format!(
                        "at most {MAX_EPISODES} missions (each up to N_max transitions in memory), got {n}"
                    ),
                ));
            }
        }
        let m = self.sensing_margin;
        if !(m.is_finite() && (1.0..=MAX_SENSING_MARGIN).contains(&m)) {
            return Err((
                "sensing_margin",
                format!(
                    "must be a factor in [1, {MAX_SENSING_MARGIN}] on the power that just meets Γ, got {m}"
                ),
            ));
        }
        let eta = self.ee_price_mbit_per_j;
        if !(eta.is_finite() && (0.0..=MAX_EE_PRICE_MBIT_PER_J).contains(&eta)) {
            return Err((
                "ee_price_mbit_per_j",
                format!(
                    "must be an EE in [0, {MAX_EE_PRICE_MBIT_PER_J}] Mbit/J (0: cruise at `cruise_mps`), got {eta}"
                ),
            ));
        }
        let f = self.ee_floor_mps;
        if !(f.is_finite() && f > 0.0) {
            return Err((
                "ee_floor_mps",
                format!("must be a finite speed > 0 m/s, got {f}"),
            ));
        }
        let t = self.target_radius_share;
        if !(0.0..1.0).contains(&t) {
            return Err((
                "target_radius_share",
                format!(
                    "must be a share of the target's service radius in [0, 1) (0: the target itself), got {t}"
                ),
            ));
        }
        let l = self.sensing_lead_m;
        if !(0.0..=MAX_SENSING_LEAD_M).contains(&l) {
            return Err((
                "sensing_lead_m",
                format!(
                    "must be a distance in [0, {MAX_SENSING_LEAD_M}] m before the service sphere (0: no lead), got {l}"
                ),
            ));
        }
        self.rollout_settings()
            .validate()
            .map_err(|(_, reason)| ("rollout_step_price_mbit_per_j", reason))?;
        for (field, e) in [
            ("radio_relabel_every_s", self.radio_relabel_every_s),
            ("recovery_every_s", self.recovery_every_s),
        ] {
            if !(e.is_finite() && e > 0.0) {
                return Err((
                    field,
                    format!("must be a finite number of seconds > 0, got {e}"),
                ));
            }
        }
        Ok(())
    }
}

/// Most demonstration missions a profile may ask for (≈ 100 transitions of 212 bytes each:
/// 2 GB at this many).
pub const MAX_EPISODES: u64 = 100_000;

/// Largest sensing margin a profile may ask for.
pub use shared::planner::MAX_SENSING_MARGIN;

/// Largest EE price a profile may ask for.
pub use shared::planner::MAX_EE_PRICE_MBIT_PER_J;

/// Demonstrations take training-set scenarios from this index on, far beyond the episodes of
/// any run, so they are missions the actors are not also flying.
pub const FIRST_SCENARIO: u64 = 1 << 40;

/// The actor's relabelled missions take training-set scenarios from this index on (beyond
/// the planner's demonstrations of any run).
pub const FIRST_RELABEL_SCENARIO: u64 = 1 << 41;

/// The actor's recovery missions take training-set scenarios from this index on (beyond the
/// planner's demonstrations and the radio labels of any run).
pub const FIRST_RECOVERY_SCENARIO: u64 = 1 << 42;

/// Why demonstrations could not be flown.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The world refused the configuration or a step.
    #[error("world model: {0}")]
    World(String),
    /// A transition the replay refuses (a non-finite value).
    #[error("demonstration transition")]
    Replay(#[from] ReplayError),
    /// The actor's parameters do not form an actor.
    #[error("actor for the radio relabelling or the recovery demonstrations")]
    Actor(#[from] crate::validation::ValidationError),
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
    let mut planner = cfg.planner();
    let (rows, reports) = fly_missions(
        world,
        ablation,
        task,
        first_scenario..first_scenario + cfg.episodes,
        |e| planner.act(e),
    )?;
    DemoSet::new(&rows, &reports, task)
}

/// [`fly_demonstrations`] with the planner improved by one step of rollout
/// ([`DemonstrationConfig::rollout`]), the missions split over the machine's cores (the
/// search is the cost: about 60 ms a mission on one core).
pub fn fly_rollout_demonstrations(
    world: &WorldConfig,
    ablation: Ablation,
    task: Task,
    cfg: &DemonstrationConfig,
    first_scenario: u64,
) -> Result<DemoSet, DemoError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let per = cfg.episodes.div_ceil(threads.max(1)).max(1);
    let chunks: Vec<std::ops::Range<u64>> = (0..cfg.episodes)
        .step_by(per as usize)
        .map(|a| first_scenario + a..first_scenario + (a + per).min(cfg.episodes))
        .collect();
    let flown: Vec<Result<Flown, DemoError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|range| {
                scope.spawn(move || {
                    let mut pilot = RolloutPlanner::new(cfg.planner(), cfg.rollout_settings());
                    fly_missions(world, ablation, task, range, |e| pilot.act(e))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a demonstration thread panicked"))
            .collect()
    });
    let (mut rows, mut reports) = (Vec::new(), Vec::new());
    for part in flown {
        let (r, e) = part?;
        rows.extend(r);
        reports.extend(e);
    }
    DemoSet::new(&rows, &reports, task)
}

/// Flies the training scenarios `scenarios` with `act` in `world` under `task`, full
/// episodes: every step a transition as the actors send it (the world's reward total,
/// `terminated` at every end outcome, spec §3.9), and each mission's report.
fn fly_missions(
    world: &WorldConfig,
    ablation: Ablation,
    task: Task,
    scenarios: std::ops::Range<u64>,
    mut act: impl FnMut(&UavIsacEnv) -> Action,
) -> Result<Flown, DemoError> {
    let world_err = |e: &dyn std::fmt::Display| DemoError::World(e.to_string());
    let mut env = UavIsacEnv::new(world.clone(), ablation).map_err(|e| world_err(&e))?;
    let mut metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
    let mut rows: Vec<Row> = Vec::new();
    let mut reports = Vec::with_capacity(scenarios.clone().count());
    for index in scenarios {
        let scenario = Scenario::from_set(ScenarioSet::Train, index, &world.area, &world.scenario);
        let mut obs = env.reset_with(scenario, task).map_err(|e| world_err(&e))?;
        metrics.clear();
        loop {
            let action = act(&env);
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
    Ok((rows, reports))
}

/// Who finishes a recovery mission: the mission planner, or with `rollout` that planner
/// improved by one step of rollout (DAgger with the search as the expert).
enum Expert {
    Planner(MissionPlanner),
    Rollout(Box<RolloutPlanner>),
}

impl Expert {
    fn take_over(cfg: &DemonstrationConfig, env: &UavIsacEnv, flown: &EpisodeMetrics) -> Self {
        if cfg.rollout {
            let mut r = RolloutPlanner::new(cfg.planner(), cfg.rollout_settings());
            let so_far = flown.report();
            r.take_over(env, so_far.bits, so_far.energy_j);
            Expert::Rollout(Box::new(r))
        } else {
            let mut p = cfg.planner();
            p.take_over(env);
            Expert::Planner(p)
        }
    }

    fn act(&mut self, env: &UavIsacEnv) -> Action {
        match self {
            Expert::Planner(p) => p.act(env),
            Expert::Rollout(r) => r.act(env),
        }
    }
}

/// Missions flown: their transitions and their reports.
type Flown = (Vec<Row>, Vec<EpisodeReport>);

impl DemoSet {
    /// The rows as the replay holds them, and the spec §4 summary of the missions' reports.
    fn new(rows: &[Row], reports: &[EpisodeReport], task: Task) -> Result<Self, DemoError> {
        Ok(DemoSet {
            replay: rows_to_replay(rows)?,
            summary: EvalSummary::from_reports(reports, task.r_min_bps, task.gamma_sens),
        })
    }
}

/// One transition as the replay holds it: `s`, `a`, `r`, `s'`, terminated.
type Row = (
    [f32; shared::OBS_DIM],
    [f32; shared::ACT_DIM],
    f32,
    [f32; shared::OBS_DIM],
    bool,
);

fn rows_to_replay(rows: &[Row]) -> Result<Replay, DemoError> {
    let mut replay = Replay::new(rows.len().max(1));
    for (o, a, r, o2, done) in rows {
        replay.push(o, a, *r, o2, *done, 0)?;
    }
    Ok(replay)
}

/// Flies `episodes` missions with the mean action of `actor` for the motion (a0 … a2) and
/// the mission planner's radio decision for that motion command, with the sensing margin and
/// lead of `radio` ([`shared::planner::with_planner_radio_lead`]), in
/// `world` under `task`, on the training scenarios from `first_scenario` on, all in lockstep
/// (one batched forward a step), full episodes. The transitions are what was flown (the planner's radio included), so the
/// critics learn from them as from any other; the actor clones only their radio. The
/// summary is the spec §4 one of these missions (the actor's path with the planner's radio).
pub fn fly_radio_relabelled(
    world: &WorldConfig,
    ablation: Ablation,
    task: Task,
    actor: &crate::learner::ActorParams,
    episodes: u64,
    first_scenario: u64,
    radio: &DemonstrationConfig,
) -> Result<DemoSet, DemoError> {
    let (sensing_margin, sensing_lead_m) = (radio.sensing_margin, radio.sensing_lead_m);
    let world_err = |e: &dyn std::fmt::Display| DemoError::World(e.to_string());
    let actor = crate::validation::BatchedActor::new(actor)?;
    let mut flying = Vec::with_capacity(episodes as usize);
    for i in 0..episodes {
        let mut env = UavIsacEnv::new(world.clone(), ablation).map_err(|e| world_err(&e))?;
        let scenario = Scenario::from_set(
            ScenarioSet::Train,
            first_scenario + i,
            &world.area,
            &world.scenario,
        );
        let obs = env.reset_with(scenario, task).map_err(|e| world_err(&e))?;
        let metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
        flying.push((env, metrics, obs, Vec::<Row>::new()));
    }
    let mut active: Vec<usize> = (0..flying.len()).collect();
    let mut flat = Vec::with_capacity(flying.len() * shared::OBS_DIM);
    while !active.is_empty() {
        flat.clear();
        for &i in &active {
            flat.extend_from_slice(&flying[i].2);
        }
        let mean = actor.mean_action(&flat, active.len());
        let mut still = Vec::with_capacity(active.len());
        for (k, &i) in active.iter().enumerate() {
            let (env, metrics, obs, rows) = &mut flying[i];
            let own: Action = std::array::from_fn(|d| f64::from(mean[k * shared::ACT_DIM + d]));
            let v_cmd = env.decode_action(&own).v_cmd_mps;
            let action = env.action_from_world(&with_planner_radio_lead(
                env,
                v_cmd,
                sensing_margin,
                sensing_lead_m,
            ));
            let step = env.step(&action).map_err(|e| world_err(&e))?;
            metrics.observe(&step);
            rows.push((
                *obs,
                action.map(|a| a.clamp(-1.0, 1.0) as f32),
                step.reward.total as f32,
                step.obs,
                step.terminated,
            ));
            *obs = step.obs;
            if !step.terminated {
                still.push(i);
            }
        }
        active = still;
    }
    let reports: Vec<_> = flying.iter().map(|f| f.1.report()).collect();
    let rows: Vec<Row> = flying.into_iter().flat_map(|f| f.3).collect();
    DemoSet::new(&rows, &reports, task)
}

/// The switch step of recovery mission `scenario`: uniform in 0 ..= `max_step`, a function of
/// the scenario index alone (SplitMix64), so a set is the same whenever it is flown again.
pub fn recovery_switch_step(scenario: u64, max_step: u32) -> u32 {
    let mut z = scenario.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z % (u64::from(max_step) + 1)) as u32
}

/// Flies `episodes` recovery missions (`[demonstrations] recovery_episodes`) in `world`
/// under `task`, on the training scenarios from `first_scenario` on: the mean action of
/// `actor` up to each mission's switch step ([`recovery_switch_step`] of
/// `cfg.recovery_switch_max_step`), then the mission planner of `cfg` taking over where the
/// UAV stands ([`MissionPlanner::take_over`]) to the mission's end. The actor's steps run in
/// lockstep (one batched forward a step) and are not kept; every step of the planner is a
/// transition (what was flown), so the critics learn from them as from the planner's own
/// missions and the actor clones them in full. The summary is the spec §4 one of these
/// missions as flown (the actor's part and the planner's).
pub fn fly_recovery_demonstrations(
    world: &WorldConfig,
    ablation: Ablation,
    task: Task,
    actor: &crate::learner::ActorParams,
    episodes: u64,
    first_scenario: u64,
    cfg: &DemonstrationConfig,
) -> Result<DemoSet, DemoError> {
    let world_err = |e: &dyn std::fmt::Display| DemoError::World(e.to_string());
    let actor = crate::validation::BatchedActor::new(actor)?;
    struct Mission {
        env: UavIsacEnv,
        metrics: EpisodeMetrics,
        obs: shared::Observation,
        switch_step: u32,
        planner: Option<Expert>,
        rows: Vec<Row>,
        done: bool,
    }
    let mut missions = Vec::with_capacity(episodes as usize);
    for i in 0..episodes {
        let mut env = UavIsacEnv::new(world.clone(), ablation).map_err(|e| world_err(&e))?;
        let index = first_scenario + i;
        let scenario = Scenario::from_set(ScenarioSet::Train, index, &world.area, &world.scenario);
        let obs = env.reset_with(scenario, task).map_err(|e| world_err(&e))?;
        missions.push(Mission {
            env,
            metrics: EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max),
            obs,
            switch_step: recovery_switch_step(index, cfg.recovery_switch_max_step),
            planner: None,
            rows: Vec::new(),
            done: false,
        });
    }
    // Each pass: the actor's forward for the missions still before their switch, then one
    // step of every mission still flying.
    let mut flat = Vec::with_capacity(missions.len() * shared::OBS_DIM);
    loop {
        let before: Vec<usize> = (0..missions.len())
            .filter(|&i| {
                let m = &missions[i];
                !m.done && m.planner.is_none() && m.env.state().t < m.switch_step
            })
            .collect();
        flat.clear();
        for &i in &before {
            flat.extend_from_slice(&missions[i].obs);
        }
        let mean = if before.is_empty() {
            Vec::new()
        } else {
            actor.mean_action(&flat, before.len())
        };
        let mut flying = false;
        let mut k = 0;
        for (i, m) in missions.iter_mut().enumerate() {
            if m.done {
                continue;
            }
            flying = true;
            let action: Action = if before.get(k) == Some(&i) {
                let a = std::array::from_fn(|d| f64::from(mean[k * shared::ACT_DIM + d]));
                k += 1;
                a
            } else {
                let planner = m
                    .planner
                    .get_or_insert_with(|| Expert::take_over(cfg, &m.env, &m.metrics));
                planner.act(&m.env)
            };
            let step = m.env.step(&action).map_err(|e| world_err(&e))?;
            m.metrics.observe(&step);
            if m.planner.is_some() {
                m.rows.push((
                    m.obs,
                    action.map(|a| a.clamp(-1.0, 1.0) as f32),
                    step.reward.total as f32,
                    step.obs,
                    step.terminated,
                ));
            }
            m.obs = step.obs;
            m.done = step.terminated;
        }
        if !flying {
            break;
        }
    }
    let reports: Vec<_> = missions.iter().map(|m| m.metrics.report()).collect();
    let rows: Vec<Row> = missions.into_iter().flat_map(|m| m.rows).collect();
    DemoSet::new(&rows, &reports, task)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::Preset;
    use shared::planner::with_planner_radio;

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
        // A sensing margin moves the sensing share a3 near the targets (and the rewards with
        // it) and nothing else: the same path, every target still sensed.
        let margin = DemonstrationConfig {
            sensing_margin: 2.0,
            ..cfg.clone()
        };
        let m = fly_demonstrations(&world, Ablation::None, task, &margin, FIRST_SCENARIO).unwrap();
        assert_eq!(m.summary.sensing_satisfaction, Some(1.0));
        let (plain, more) = (st.rows.clone(), m.replay.state().rows);
        assert_eq!(plain.len(), more.len());
        let a3 = shared::OBS_DIM + 3;
        let mut raised = 0;
        for (p, q) in plain
            .chunks(crate::replay::ROW)
            .zip(more.chunks(crate::replay::ROW))
        {
            for k in 0..crate::replay::ROW {
                if k != a3 && k != crate::replay::COL_REWARD {
                    assert_eq!(p[k], q[k], "column {k}");
                }
            }
            // A lower a3 is a larger sensing share.
            assert!(q[a3] <= p[a3], "{} vs {}", q[a3], p[a3]);
            raised += usize::from(q[a3] < p[a3]);
        }
        assert!(raised >= 3 * 4, "{raised} rows with more sensing power");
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
        // The EE-priced speed law is what was flown: a higher EE than the constant cruise
        // with the same hover.
        let priced = DemonstrationConfig {
            ee_price_mbit_per_j: 0.7,
            ..cfg.clone()
        };
        assert_eq!(
            priced
                .planner()
                .settings()
                .ee_speed_law
                .map(|l| l.ee_price_bit_per_j),
            Some(0.7e6)
        );
        let p = fly_demonstrations(&world, Ablation::None, task, &priced, FIRST_SCENARIO).unwrap();
        assert_eq!(p.summary.completion_rate, 1.0);
        assert!(
            p.summary.mean_ee_completed_mbit_per_j > d.summary.mean_ee_completed_mbit_per_j,
            "{:?} vs {:?}",
            p.summary.mean_ee_completed_mbit_per_j,
            d.summary.mean_ee_completed_mbit_per_j
        );
        // And the target waypoints: shorter missions' worth of energy saved, a higher EE.
        let waypoints = DemonstrationConfig {
            target_radius_share: 0.9,
            ..priced.clone()
        };
        assert_eq!(
            waypoints.planner().settings().target_radius_share,
            Some(0.9)
        );
        let w =
            fly_demonstrations(&world, Ablation::None, task, &waypoints, FIRST_SCENARIO).unwrap();
        assert_eq!(w.summary.completion_rate, 1.0);
        assert_eq!(w.summary.sensing_satisfaction, Some(1.0));
        assert!(
            w.summary.mean_ee_completed_mbit_per_j > p.summary.mean_ee_completed_mbit_per_j,
            "{:?} vs {:?}",
            w.summary.mean_ee_completed_mbit_per_j,
            p.summary.mean_ee_completed_mbit_per_j
        );
        // And the sensing lead: the same path with the sensing power on before the sphere,
        // every target still sensed, the bits that power took from communication lost.
        let lead = DemonstrationConfig {
            sensing_lead_m: 10.0,
            ..waypoints.clone()
        };
        assert_eq!(lead.planner().settings().sensing_lead_m, 10.0);
        // Zero means off: no option where a profile leaves one at 0.
        let settings = DemonstrationConfig::default().planner_settings();
        assert_eq!(
            (
                settings.cruise_mps,
                settings.ee_speed_law,
                settings.target_radius_share
            ),
            (None, None, None)
        );
        assert_eq!(lead.planner().settings(), lead.planner_settings());
        let l = fly_demonstrations(&world, Ablation::None, task, &lead, FIRST_SCENARIO).unwrap();
        assert_eq!(l.summary.sensing_satisfaction, Some(1.0));
        assert_eq!(
            l.summary.mean_steps_completed,
            w.summary.mean_steps_completed
        );
        assert!(
            l.summary.mean_ee_completed_mbit_per_j < w.summary.mean_ee_completed_mbit_per_j,
            "{:?} vs {:?}",
            l.summary.mean_ee_completed_mbit_per_j,
            w.summary.mean_ee_completed_mbit_per_j
        );
    }

    /// A small untrained actor (what the relabelling and recovery tests fly).
    fn untrained_actor() -> crate::learner::ActorParams {
        crate::core::LearnerCore::build(crate::config::LearnerConfig {
            hidden: 32,
            device: crate::config::DeviceSpec::Cpu,
            threads: 1,
            ..Default::default()
        })
        .learner()
        .actor_params()
        .unwrap()
    }

    /// A recovery mission switched at step 0 is the planner's own mission, row for row; one
    /// switched later keeps only the planner's steps: its first row starts where the actor's
    /// mean action left the UAV at the switch step, and its actions are the planner's.
    /// The rollout's missions score at least the planner's on the rollout's own score
    /// (mission by mission: a policy-improvement step), and a recovery mission switched at
    /// step 0 with the rollout as the expert is the rollout's own mission.
    #[test]
    fn rollout_demonstrations_improve_on_the_planner_and_finish_recoveries() {
        let world = Preset::EfficientTimePricedNext.world();
        let task = Task::final_for(&world);
        let cfg = DemonstrationConfig {
            episodes: 3,
            hover_steps: 10,
            cruise_mps: 31.0,
            rollout: true,
            recovery_switch_max_step: 0,
            ..DemonstrationConfig::default()
        };
        let first = FIRST_SCENARIO;
        let planner = fly_demonstrations(&world, Ablation::None, task, &cfg, first).unwrap();
        let rollout =
            fly_rollout_demonstrations(&world, Ablation::None, task, &cfg, first).unwrap();
        let price = cfg.rollout_step_price_mbit_per_j;
        let score = |s: &EvalSummary| {
            s.mean_ee_completed_mbit_per_j.unwrap() - price * s.mean_steps_completed.unwrap()
        };
        assert_eq!(rollout.summary.completion_rate, 1.0);
        assert!(
            score(&rollout.summary) > score(&planner.summary),
            "{:?} vs {:?}",
            rollout.summary,
            planner.summary
        );
        let params = untrained_actor();
        let recovered =
            fly_recovery_demonstrations(&world, Ablation::None, task, &params, 3, first, &cfg)
                .unwrap();
        assert_eq!(recovered.replay.state().rows, rollout.replay.state().rows);
    }

    #[test]
    fn recovery_demonstrations_are_the_planners_steps_after_it_takes_over() {
        let world = Preset::EfficientTimePriced.world();
        let task = Task::final_for(&world);
        let params = untrained_actor();
        let cfg = DemonstrationConfig {
            episodes: 3,
            hover_steps: 10,
            cruise_mps: 31.0,
            recovery_switch_max_step: 0,
            ..DemonstrationConfig::default()
        };
        let first = FIRST_RECOVERY_SCENARIO;
        let fly = |cfg: &DemonstrationConfig| {
            fly_recovery_demonstrations(&world, Ablation::None, task, &params, 3, first, cfg)
                .unwrap()
        };
        let at_start = fly(&cfg);
        let planner = fly_demonstrations(&world, Ablation::None, task, &cfg, first).unwrap();
        assert_eq!(at_start.replay.state().rows, planner.replay.state().rows);
        assert_eq!(at_start.summary.completion_rate, 1.0);
        // Switched at 0 … 30: each mission's rows start at its switch step.
        let later = DemonstrationConfig {
            recovery_switch_max_step: 30,
            ..cfg.clone()
        };
        let d = fly(&later);
        assert_eq!(d.replay.state().rows, fly(&later).replay.state().rows);
        // Replayed by hand one mission at a time (a batch of one: a batched forward's
        // rounding differs by the batch's size).
        let actor = crate::validation::BatchedActor::new(&params).unwrap();
        let mut switched_late = 0;
        for i in 0..3 {
            let one = fly_recovery_demonstrations(
                &world,
                Ablation::None,
                task,
                &params,
                1,
                first + i,
                &later,
            )
            .unwrap();
            let st = one.replay.state();
            let rows: Vec<&[f32]> = st.rows.chunks(crate::replay::ROW).collect();
            let mut at = 0;
            let mut env = UavIsacEnv::new(world.clone(), Ablation::None).unwrap();
            let sc =
                Scenario::from_set(ScenarioSet::Train, first + i, &world.area, &world.scenario);
            let mut obs = env.reset_with(sc, task).unwrap();
            let switch = recovery_switch_step(first + i, 30);
            assert!(switch <= 30);
            let mut ended = false;
            while env.state().t < switch {
                let mean = actor.mean_action(&obs, 1);
                let own: Action = std::array::from_fn(|k| f64::from(mean[k]));
                let step = env.step(&own).unwrap();
                obs = step.obs;
                if step.terminated {
                    ended = true;
                    break;
                }
            }
            if ended {
                assert_eq!(one.replay.len(), 0);
                continue;
            }
            switched_late += usize::from(switch > 0);
            let mut p = later.planner();
            p.take_over(&env);
            loop {
                let row = rows[at];
                assert_eq!(&row[..shared::OBS_DIM], &obs[..], "mission {i}, row {at}");
                let a = p.act(&env);
                let got = &row[shared::OBS_DIM..shared::OBS_DIM + shared::ACT_DIM];
                let want: Vec<f32> = a.iter().map(|x| x.clamp(-1.0, 1.0) as f32).collect();
                assert_eq!(got, &want[..], "mission {i}, row {at}");
                let step = env.step(&a).unwrap();
                obs = step.obs;
                at += 1;
                if step.terminated {
                    assert_eq!(row[crate::replay::COL_DONE], 1.0);
                    break;
                }
            }
            assert_eq!(at, rows.len());
        }
        assert!(switched_late > 0, "no mission switched after step 0");
    }

    #[test]
    fn the_recovery_switch_step_is_uniform_over_its_range() {
        let mut counts = [0u32; 5];
        for i in 0..5000 {
            let s = recovery_switch_step(FIRST_RECOVERY_SCENARIO + i, 4);
            counts[s as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (900..1100).contains(&c)),
            "{counts:?}"
        );
        assert_eq!(recovery_switch_step(7, 0), 0);
    }

    #[test]
    fn radio_labels_fly_the_actors_motion_with_the_planners_radio() {
        let world = Preset::EfficientTimePriced.world();
        let task = Task::final_for(&world);
        let params = untrained_actor();
        let first = FIRST_RELABEL_SCENARIO;
        let fly = || {
            fly_radio_relabelled(
                &world,
                Ablation::None,
                task,
                &params,
                3,
                first,
                &DemonstrationConfig::default(),
            )
            .unwrap()
        };
        let d = fly();
        assert_eq!(d.summary.episodes, 3);
        let st = d.replay.state();
        let rows: Vec<&[f32]> = st.rows.chunks(crate::replay::ROW).collect();
        let done = rows
            .iter()
            .filter(|r| r[crate::replay::COL_DONE] == 1.0)
            .count();
        assert_eq!(done, 3);
        // Each mission's first row, replayed by hand: the actor's motion command with the
        // planner's radio for it, in the preset's action frame.
        let actor = crate::validation::BatchedActor::new(&params).unwrap();
        let mut at = 0;
        for i in 0..3 {
            let mut env = UavIsacEnv::new(world.clone(), Ablation::None).unwrap();
            let sc =
                Scenario::from_set(ScenarioSet::Train, first + i, &world.area, &world.scenario);
            let obs = env.reset_with(sc, task).unwrap();
            let row = rows[at];
            assert_eq!(&row[..shared::OBS_DIM], &obs[..]);
            let mean = actor.mean_action(&obs, 1);
            let own: Action = std::array::from_fn(|k| f64::from(mean[k]));
            let want =
                env.action_from_world(&with_planner_radio(&env, env.decode_action(&own).v_cmd_mps));
            let got = &row[shared::OBS_DIM..shared::OBS_DIM + shared::ACT_DIM];
            for k in 0..shared::ACT_DIM {
                assert!(
                    (f64::from(got[k]) - want[k].clamp(-1.0, 1.0)).abs() < 1e-5,
                    "{k}: {got:?} vs {want:?}"
                );
            }
            // The motion is the actor's own (up to the frame round trip)…
            for k in 0..3 {
                assert!((got[k] - mean[k]).abs() < 1e-4, "{k}: {got:?} vs {mean:?}");
            }
            // …the allocation the planner's: everything to one CU.
            assert_eq!(
                got[4..7].iter().filter(|&&a| a == 1.0).count(),
                1,
                "{got:?}"
            );
            // The next mission starts after this one's terminal row.
            at += rows[at..]
                .iter()
                .position(|r| r[crate::replay::COL_DONE] == 1.0)
                .unwrap()
                + 1;
        }
        assert_eq!(at, rows.len());
        // Deterministic for the same actor and scenarios.
        let again = fly();
        assert_eq!(again.replay.state().rows, st.rows);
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
            (
                DemonstrationConfig {
                    radio_relabel_episodes: MAX_EPISODES + 1,
                    ..Default::default()
                },
                "radio_relabel_episodes",
            ),
            (
                DemonstrationConfig {
                    sensing_margin: 0.9,
                    ..Default::default()
                },
                "sensing_margin",
            ),
            (
                DemonstrationConfig {
                    sensing_margin: f64::NAN,
                    ..Default::default()
                },
                "sensing_margin",
            ),
            (
                DemonstrationConfig {
                    radio_relabel_every_s: 0.0,
                    ..Default::default()
                },
                "radio_relabel_every_s",
            ),
            (
                DemonstrationConfig {
                    ee_price_mbit_per_j: -0.7,
                    ..Default::default()
                },
                "ee_price_mbit_per_j",
            ),
            (
                DemonstrationConfig {
                    ee_price_mbit_per_j: 7e5,
                    ..Default::default()
                },
                "ee_price_mbit_per_j",
            ),
            (
                DemonstrationConfig {
                    ee_floor_mps: 0.0,
                    ..Default::default()
                },
                "ee_floor_mps",
            ),
            (
                DemonstrationConfig {
                    target_radius_share: 1.0,
                    ..Default::default()
                },
                "target_radius_share",
            ),
            (
                DemonstrationConfig {
                    target_radius_share: f64::NAN,
                    ..Default::default()
                },
                "target_radius_share",
            ),
            (
                DemonstrationConfig {
                    sensing_lead_m: -1.0,
                    ..Default::default()
                },
                "sensing_lead_m",
            ),
            (
                DemonstrationConfig {
                    sensing_lead_m: f64::NAN,
                    ..Default::default()
                },
                "sensing_lead_m",
            ),
            (
                DemonstrationConfig {
                    sensing_lead_m: 5000.0,
                    ..Default::default()
                },
                "sensing_lead_m",
            ),
        ] {
            assert_eq!(cfg.validate().unwrap_err().0, field);
        }
        DemonstrationConfig::default().validate().unwrap();
    }
}
