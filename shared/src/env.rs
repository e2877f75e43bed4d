//! The UAV-ISAC environment: one step in the order of spec §3, with a Gymnasium-like
//! surface (`reset` → observation, `step(action)` → [`StepResult`]). Physics in f64,
//! observations in f32. No I/O, no clock, no allocation per step.

use crate::config::{
    ACT_DIM, Ablation, AllocationOrder, ConfigError, EeForm, NUM_CUS, NUM_NODES, NUM_TARGETS,
    OBS_DIM, ObservationMode, PenSensScope, SensingSplit, SensingVisit, SpeedForm, Task,
    TrackedOrder, WorldConfig,
};
use crate::physics::{self, Derived};
use crate::scenario::{Scenario, ScenarioSet};
use serde::{Deserialize, Serialize};

/// Observation s_t (spec §3.10), 22 values.
pub type Observation = [f32; OBS_DIM];
/// Action a_t in [−1, 1]⁷ (after tanh).
pub type Action = [f64; ACT_DIM];

/// How an episode ended (spec §3.9), or `Running`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    Running,
    Success,
    OutOfArea,
    Energy,
    Timeout,
}

impl Outcome {
    pub const ALL: [Outcome; 5] = [
        Outcome::Running,
        Outcome::Success,
        Outcome::OutOfArea,
        Outcome::Energy,
        Outcome::Timeout,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::Success => "success",
            Outcome::OutOfArea => "out_of_area",
            Outcome::Energy => "energy",
            Outcome::Timeout => "timeout",
        }
    }

    /// All four end outcomes are terminal (Rem_T is in the state, so the step cap is part
    /// of the MDP and is not bootstrapped).
    pub fn is_terminal(self) -> bool {
        self != Outcome::Running
    }
}

/// Every reward part before weighting, and the weighted total (spec §3.8).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RewardParts {
    /// R_nav in [−1, 1].
    pub nav: f64,
    /// Σ ρ_j over nodes newly served, in [0, 6].
    pub visit: f64,
    /// η̂ in [0, 1].
    pub ee: f64,
    /// R_spd in [1 − max(V_eco, V_max − V_eco)/V_max, 1] = [0.383, 1] for the paper preset.
    pub spd: f64,
    /// Rate penalty in [0, 1].
    pub pen_rate: f64,
    /// Sensing penalty in [0, 1].
    pub pen_sens: f64,
    /// Terminal settlement (already weighted: r_done + λ_term·mean η̂, −ζ_bnd, −ζ_unv·N).
    pub term: f64,
    /// r, the weighted sum.
    pub total: f64,
}

/// An arrival at node j: j was unserved, is within d_th now and was not before (spec §3.7).
/// The same record serves the step, the episode's metrics and the wire
/// (`proto::EpisodeSummary`), so its field order is wire order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Arrival {
    /// Node index in node order (CUs 0..2, targets 3..5).
    pub node: u8,
    /// R_m in bit/s for a CU, ε for a target; `None` where ε is infinite (the target is not
    /// illuminated).
    pub value: Option<f64>,
    /// Whether the service requirement held at the arrival.
    pub met: bool,
    /// Step index of the arrival (the `t + 1` of the step).
    pub step: u32,
}

impl Arrival {
    pub fn is_cu(&self) -> bool {
        (self.node as usize) < NUM_CUS
    }
}

/// The arrivals of one step; at most one per node, kept inline so stepping never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrivals {
    items: [Arrival; NUM_NODES],
    len: u8,
}

impl Default for Arrivals {
    fn default() -> Self {
        Self {
            items: [Arrival {
                node: 0,
                value: None,
                met: false,
                step: 0,
            }; NUM_NODES],
            len: 0,
        }
    }
}

impl Arrivals {
    fn push(&mut self, a: Arrival) {
        if (self.len as usize) < NUM_NODES {
            self.items[self.len as usize] = a;
            self.len += 1;
        }
    }

    pub fn as_slice(&self) -> &[Arrival] {
        &self.items[..self.len as usize]
    }

    pub fn len(&self) -> usize {
        self.len as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Everything one step produces: the model's own numbers, for learners, the trace and metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// Step index after this step (1 for the first step).
    pub t: u32,
    pub obs: Observation,
    pub reward: RewardParts,
    pub outcome: Outcome,
    pub terminated: bool,
    pub arrivals: Arrivals,
    /// q_{t+1}.
    pub position_m: [f64; 3],
    /// v_{t+1} (after the altitude clamp correction).
    pub velocity_mps: [f64; 3],
    /// R_m for each CU, bit/s.
    pub rates_bps: [f64; NUM_CUS],
    /// P_total of this slot.
    pub p_total_w: f64,
    /// E_{t+1}.
    pub energy_j: f64,
    /// ε of each target: finite only for the illuminated k*; +∞ otherwise.
    pub eps_sens: [f64; NUM_TARGETS],
    /// k* as an index among the targets.
    pub tracked: Option<u8>,
    /// b_{t+1}.
    pub served: [bool; NUM_NODES],
    /// ‖v_{t+1,xy}‖.
    pub speed_xy_mps: f64,
}

/// UAV state between steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavState {
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub served: [bool; NUM_NODES],
    pub energy_j: f64,
    pub t: u32,
    /// Σ η̂ over the episode so far (for the terminal EE bonus).
    pub ee_norm_sum: f64,
    /// Bits each CU has received within d_th after it was served (its service window's
    /// use, `reward.cu_window_bit`).
    pub window_bits: [f64; NUM_CUS],
    /// `Running` until the episode ends.
    pub outcome: Outcome,
}

impl UavState {
    /// The state at reset (spec §3): at `start`, at rest, nothing served, no energy used.
    pub fn at_start(start: [f64; 3]) -> Self {
        Self {
            position_m: start,
            velocity_mps: [0.0; 3],
            served: [false; NUM_NODES],
            energy_j: 0.0,
            t: 0,
            ee_norm_sum: 0.0,
            window_bits: [0.0; NUM_CUS],
            outcome: Outcome::Running,
        }
    }
}

/// Why a step could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("the episode has ended ({0:?}); call reset first")]
    EpisodeOver(Outcome),
}

/// Decoded action (spec §3.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedAction {
    pub v_cmd_mps: [f64; 3],
    /// ω, share of P_max for communication.
    pub comm_share: f64,
    /// β on the simplex.
    pub beta: [f64; NUM_CUS],
    pub p_comm_w: f64,
    pub p_sens_w: f64,
    /// p_m = β_m P_comm.
    pub p_cu_w: [f64; NUM_CUS],
}

/// The environment: a world config, one scenario, one task.
#[derive(Debug, Clone)]
pub struct UavIsacEnv {
    cfg: WorldConfig,
    derived: Derived,
    ablation: Ablation,
    scenario: Scenario,
    task: Task,
    state: UavState,
    /// 3-D node positions (z = 0), node order.
    nodes: [[f64; 3]; NUM_NODES],
    /// 3-D distance from q_t to every node, kept from the last step (nav and arrivals need it).
    dist_t: [f64; NUM_NODES],
    /// Held-Karp table of the scenario's nodes ([`tour_table`]; the tour order needs it).
    tour_rest: [[f64; NUM_NODES]; NODE_SUBSETS],
}

#[inline]
fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// θ = atan2(z, r) in degrees. z ≥ H_min > 0 and r ≥ 0, so atan(z / r) is the same
/// angle (r = 0 gives +∞ and 90°) at a lower cost than atan2.
#[inline]
fn elevation_deg_of(z: f64, r: f64) -> f64 {
    (z / r).atan().to_degrees()
}

#[inline]
fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm3([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// Scale of slot 12 in [`ObservationMode::TrackedFrame`]: linear in the last 100 m before a
/// node, where the approach is decided, saturated beyond.
const FRAME_NEAR_M: f64 = 100.0;

/// The tracked node of the observation modes that have one: the unserved node nearest by
/// 3-D distance `dist` (ties to the lower index); `None` when all are served.
fn nearest_unserved(dist: &[f64; NUM_NODES], served: &[bool; NUM_NODES]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for j in 0..NUM_NODES {
        if !served[j] && best.is_none_or(|b| dist[j] < dist[b]) {
            best = Some(j);
        }
    }
    best
}

/// Number of node subsets (bit j: node j).
const NODE_SUBSETS: usize = 1 << NUM_NODES;

/// Held-Karp table of a scenario: `rest[mask][j]`, the shortest horizontal path that starts
/// at node j and visits every node of `mask` (j ∈ mask). Built once per scenario (64 × 6
/// entries), so the tour order costs a handful of distances per step, not a search.
fn tour_table(pair_xy: &[[f64; NUM_NODES]; NUM_NODES]) -> [[f64; NUM_NODES]; NODE_SUBSETS] {
    let mut rest = [[f64::INFINITY; NUM_NODES]; NODE_SUBSETS];
    // Subsets in increasing order: mask without j is always smaller than mask.
    for mask in 1..NODE_SUBSETS {
        for j in 0..NUM_NODES {
            if mask & (1 << j) == 0 {
                continue;
            }
            let others = mask & !(1 << j);
            rest[mask][j] = if others == 0 {
                0.0
            } else {
                (0..NUM_NODES)
                    .filter(|&k| others & (1 << k) != 0)
                    .map(|k| pair_xy[j][k] + rest[others][k])
                    .fold(f64::INFINITY, f64::min)
            };
        }
    }
    rest
}

/// The first node of the shortest horizontal path from `q` through every unserved node
/// (over all orders of the remaining nodes, by the Held-Karp table `rest`; ties to the
/// lower index); `None` when all are served.
fn tour_first(
    q: [f64; 3],
    nodes: &[[f64; 3]; NUM_NODES],
    rest: &[[f64; NUM_NODES]; NODE_SUBSETS],
    served: &[bool; NUM_NODES],
) -> Option<usize> {
    let mask = (0..NUM_NODES)
        .filter(|&j| !served[j])
        .fold(0usize, |m, j| m | (1 << j));
    let mut best: Option<(usize, f64)> = None;
    for j in 0..NUM_NODES {
        if mask & (1 << j) != 0 {
            let first = ((nodes[j][0] - q[0]).powi(2) + (nodes[j][1] - q[1]).powi(2)).sqrt();
            let len = first + rest[mask][j];
            if best.is_none_or(|(_, b)| len < b) {
                best = Some((j, len));
            }
        }
    }
    best.map(|(j, _)| j)
}

/// The node at index `j` as (index, unit horizontal bearing from `q`, horizontal distance);
/// the bearing is (1, 0) when the UAV is exactly above the node.
fn bearing_to(q: [f64; 3], nodes: &[[f64; 3]; NUM_NODES], j: usize) -> (usize, [f64; 2], f64) {
    let (dx, dy) = (nodes[j][0] - q[0], nodes[j][1] - q[1]);
    let r = (dx * dx + dy * dy).sqrt();
    let u = if r > 1e-9 {
        [dx / r, dy / r]
    } else {
        [1.0, 0.0]
    };
    (j, u, r)
}

impl UavIsacEnv {
    /// The tracked node at position `q` with 3-D distances `dist` and served mask `served`
    /// ([`TrackedOrder`]); `None` when all are served.
    fn tracked_index(
        &self,
        q: [f64; 3],
        dist: &[f64; NUM_NODES],
        served: &[bool; NUM_NODES],
    ) -> Option<usize> {
        match self.cfg.tracked_order {
            TrackedOrder::Nearest => nearest_unserved(dist, served),
            TrackedOrder::Tour => tour_first(q, &self.nodes, &self.tour_rest, served),
            TrackedOrder::TourHoldingWindows => self
                .open_window_at(dist, served)
                .or_else(|| tour_first(q, &self.nodes, &self.tour_rest, served)),
        }
    }

    /// The nearest served CU within d_th whose service window is not used up (the window's
    /// use is the current state's): the CU that [`TrackedOrder::TourHoldingWindows`] holds.
    fn open_window_at(&self, dist: &[f64; NUM_NODES], served: &[bool; NUM_NODES]) -> Option<usize> {
        let window = self.cfg.reward.cu_window_bit;
        (0..NUM_CUS)
            .filter(|&m| {
                served[m] && dist[m] <= self.task.d_th_m && self.state.window_bits[m] < window
            })
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
    }

    /// Whether the tracked node `j` at (`dist`, `served`) is a CU held for its open service
    /// window (slot 14 reads 0.5 then).
    fn holds_window(&self, j: usize, dist: &[f64; NUM_NODES], served: &[bool; NUM_NODES]) -> bool {
        self.cfg.tracked_order == TrackedOrder::TourHoldingWindows
            && self.open_window_at(dist, served) == Some(j)
    }

    /// [`Self::tracked_index`] as (index, unit horizontal bearing from `q`, horizontal
    /// distance).
    fn tracked_node(
        &self,
        q: [f64; 3],
        dist: &[f64; NUM_NODES],
        served: &[bool; NUM_NODES],
    ) -> Option<(usize, [f64; 2], f64)> {
        self.tracked_index(q, dist, served)
            .map(|j| bearing_to(q, &self.nodes, j))
    }

    /// A validated environment, reset to scenario 0 of the training set at the final task.
    pub fn new(cfg: WorldConfig, ablation: Ablation) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let derived = Derived::new(&cfg);
        let task = Task::final_for(&cfg);
        let scenario = Scenario::from_set(ScenarioSet::Train, 0, &cfg.area, &cfg.scenario);
        let mut env = Self {
            cfg,
            derived,
            ablation,
            scenario,
            task,
            state: UavState::at_start(scenario.start),
            nodes: [[0.0; 3]; NUM_NODES],
            tour_rest: [[0.0; NUM_NODES]; NODE_SUBSETS],
            dist_t: [0.0; NUM_NODES],
        };
        env.reset_with(scenario, task)?;
        Ok(env)
    }

    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    pub fn derived(&self) -> &Derived {
        &self.derived
    }

    pub fn ablation(&self) -> Ablation {
        self.ablation
    }

    pub fn set_ablation(&mut self, ablation: Ablation) {
        self.ablation = ablation;
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn task(&self) -> &Task {
        &self.task
    }

    pub fn state(&self) -> &UavState {
        &self.state
    }

    /// Gymnasium-like reset: training scenario drawn from `seed`, keeping the current task.
    pub fn reset(&mut self, seed: u64) -> Observation {
        let scenario = Scenario::generate(seed, &self.cfg.area, &self.cfg.scenario);
        self.reset_scenario(scenario)
    }

    /// Reset to a given scenario, keeping the current task.
    pub fn reset_scenario(&mut self, scenario: Scenario) -> Observation {
        self.scenario = scenario;
        for j in 0..NUM_NODES {
            let p = scenario.node_xy(j);
            self.nodes[j] = [p[0], p[1], 0.0];
            self.dist_t[j] = dist3(scenario.start, self.nodes[j]);
        }
        if matches!(
            self.cfg.tracked_order,
            TrackedOrder::Tour | TrackedOrder::TourHoldingWindows
        ) {
            let mut pair_xy = [[0.0; NUM_NODES]; NUM_NODES];
            for (row, a) in pair_xy.iter_mut().zip(&self.nodes) {
                for (p, b) in row.iter_mut().zip(&self.nodes) {
                    *p = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                }
            }
            self.tour_rest = tour_table(&pair_xy);
        }
        self.state = UavState::at_start(scenario.start);
        self.observation(scenario.start, [0.0; 3], 0)
    }

    /// Reset to a scenario and task (validated).
    pub fn reset_with(
        &mut self,
        scenario: Scenario,
        task: Task,
    ) -> Result<Observation, ConfigError> {
        task.validate()?;
        let z = scenario.start[2];
        if !scenario
            .start
            .iter()
            .chain(scenario.cus.iter().flatten())
            .chain(scenario.targets.iter().flatten())
            .all(|v| v.is_finite())
            || !(self.cfg.area.altitude_min_m..=self.cfg.area.altitude_max_m).contains(&z)
        {
            return Err(ConfigError::Invalid {
                field: "scenario.start",
                reason: format!(
                    "positions must be finite and the start altitude within [{}, {}], got start {:?}",
                    self.cfg.area.altitude_min_m, self.cfg.area.altitude_max_m, scenario.start
                ),
            });
        }
        self.task = task;
        Ok(self.reset_scenario(scenario))
    }

    pub fn set_task(&mut self, task: Task) -> Result<(), ConfigError> {
        task.validate()?;
        self.task = task;
        Ok(())
    }

    /// Spec §3.1. Non-finite components count as 0 and values are saturated to [−1, 1],
    /// as an actuator would; the trace interface rejects such input before it gets here.
    pub fn decode_action(&self, action: &Action) -> DecodedAction {
        let a: Action = action.map(saturated);
        let k = &self.cfg.kinematics;
        // (forward, left) in the tracked node's frame → world axes; the paper's presets skip
        // the bearing search on this hot path.
        let bearing = if self.cfg.observation == ObservationMode::TrackedFrame {
            self.frame_bearing()
        } else {
            None
        };
        let (a0, a1) = match bearing {
            Some(u) => (a[0] * u[0] - a[1] * u[1], a[0] * u[1] + a[1] * u[0]),
            None => (a[0], a[1]),
        };
        let v_cmd = velocity_command(k, [a0, a1, a[2]]);
        let comm_share = self.comm_share_of(a[3]);
        let kb = self.cfg.power.beta_softmax_sharpness;
        let logits = [kb * a[4], kb * a[5], kb * a[6]];
        // Shift by the largest logit (exp cannot overflow for any configured sharpness);
        // its own term is exp(0) = 1 exactly, so only the two others need an exp.
        let imax = if logits[0] >= logits[1] && logits[0] >= logits[2] {
            0
        } else if logits[1] >= logits[2] {
            1
        } else {
            2
        };
        let mx = logits[imax];
        let mut e = [1.0; 3];
        for (i, ei) in e.iter_mut().enumerate() {
            if i != imax {
                *ei = (logits[i] - mx).exp();
            }
        }
        let sum = e[0] + e[1] + e[2];
        let mut beta = [e[0] / sum, e[1] / sum, e[2] / sum];
        if let Some(rank) = self.allocation_rank(v_cmd) {
            // beta is in rank order here: slot i belongs to the CU ranked i.
            let ranked = beta;
            for (i, &cu) in rank.iter().enumerate() {
                beta[cu] = ranked[i];
            }
        }
        let p_comm = comm_share * self.cfg.power.p_max_w;
        let p_sens = (1.0 - comm_share) * self.cfg.power.p_max_w;
        DecodedAction {
            v_cmd_mps: v_cmd,
            comm_share,
            beta,
            p_comm_w: p_comm,
            p_sens_w: p_sens,
            p_cu_w: [beta[0] * p_comm, beta[1] * p_comm, beta[2] * p_comm],
        }
    }

    /// The velocity command of a world-axes action `world` (spec §3.1, as
    /// [`UavIsacEnv::decode_action`] reads a0 … a2 without a frame).
    fn world_velocity_command(&self, world: &Action) -> [f64; 3] {
        velocity_command(
            &self.cfg.kinematics,
            [
                saturated(world[0]),
                saturated(world[1]),
                saturated(world[2]),
            ],
        )
    }

    /// The CUs in the order an action's allocation logits a4 … a6 are read for the (world
    /// axes, clamped) velocity command `v_cmd_mps`: by channel gain, best first (ties to the
    /// lower index), at q_t under [`AllocationOrder::ChannelRank`], at the q_{t+1} the
    /// command leads to under [`AllocationOrder::ChannelRankNext`]; `None` under the spec's
    /// order.
    pub fn allocation_rank(&self, v_cmd_mps: [f64; 3]) -> Option<[usize; NUM_CUS]> {
        let q = match self.cfg.power.allocation_order {
            AllocationOrder::Users => return None,
            AllocationOrder::ChannelRank => self.state.position_m,
            AllocationOrder::ChannelRankNext => self.motion(v_cmd_mps).0,
        };
        let g = self.channel_gains_at(q);
        let mut rank = [0, 1, 2];
        // Stable sort: equal gains keep the lower index first.
        rank.sort_by(|&i, &j| g[j].total_cmp(&g[i]));
        Some(rank)
    }

    /// Channel gain g_m of every CU from position `q` (spec §3.5), for policies that choose
    /// the user with the best channel.
    pub fn channel_gains_at(&self, q: [f64; 3]) -> [f64; NUM_CUS] {
        std::array::from_fn(|m| {
            let n = self.nodes[m];
            let r = ((q[0] - n[0]).powi(2) + (q[1] - n[1]).powi(2)).sqrt();
            let p_los = physics::los_probability(&self.cfg, elevation_deg_of(q[2], r));
            physics::channel_gain(&self.derived, dist3(q, n), p_los)
        })
    }

    /// ω for a (saturated) a3, per the configured sensing split.
    #[inline]
    fn comm_share_of(&self, a3: f64) -> f64 {
        let p = &self.cfg.power;
        match p.sensing_split {
            SensingSplit::Linear => (a3 + 1.0) * 0.5,
            SensingSplit::Logarithmic => {
                1.0 - 10f64.powf(-p.sensing_split_decades * (a3 + 1.0) * 0.5)
            }
        }
    }

    /// The a3 that gives sensing `p_sens_w` (clamped to what a3 can reach) under this
    /// world's sensing split: non-learned policies set the split through it.
    pub fn split_action_for_sensing_power(&self, p_sens_w: f64) -> f64 {
        let p = &self.cfg.power;
        let share = (p_sens_w / p.p_max_w).clamp(0.0, 1.0);
        match p.sensing_split {
            SensingSplit::Linear => 1.0 - 2.0 * share,
            SensingSplit::Logarithmic if share > 0.0 => {
                (-2.0 * share.log10() / p.sensing_split_decades - 1.0).clamp(-1.0, 1.0)
            }
            SensingSplit::Logarithmic => 1.0,
        }
    }

    /// The bearing whose frame the horizontal command is read in: `Some` only in
    /// [`ObservationMode::TrackedFrame`] while a node is unserved (computed at q_t, b_t, the
    /// state the observation s_t describes, whose distances `dist_t` holds).
    pub fn frame_bearing(&self) -> Option<[f64; 2]> {
        if self.cfg.observation != ObservationMode::TrackedFrame {
            return None;
        }
        let q = self.state.position_m;
        self.tracked_node(q, &self.dist_t, &self.state.served)
            .map(|(_, u, _)| u)
    }

    /// A world-frame action (spec §3.1: a0, a1 along x and y, a4 … a6 for CU 1 … 3) as this
    /// environment reads actions: rotated into the tracked node's frame in
    /// [`ObservationMode::TrackedFrame`], the allocation logits put in channel-rank order
    /// under [`AllocationOrder::ChannelRank`], unchanged otherwise. Non-learned policies
    /// written in world axes go through it.
    pub fn action_from_world(&self, world: &Action) -> Action {
        let mut a = *world;
        if let Some(u) = self.frame_bearing() {
            a[0] = world[0] * u[0] + world[1] * u[1];
            a[1] = -world[0] * u[1] + world[1] * u[0];
        }
        if let Some(rank) = self.allocation_rank(self.world_velocity_command(world)) {
            for (i, &cu) in rank.iter().enumerate() {
                a[4 + i] = world[4 + cu];
            }
        }
        a
    }

    /// One step, spec §3 steps 1–10 in order (each phase a function below).
    pub fn step(&mut self, action: &Action) -> Result<StepResult, StepError> {
        if self.state.outcome.is_terminal() {
            return Err(StepError::EpisodeOver(self.state.outcome));
        }
        // 1. Decode.
        let act = self.decode_action(action);
        // 2–3. Motion filter, move, altitude clamp.
        let (q, v) = self.motion(act.v_cmd_mps);
        // 4. Power and energy.
        let dt = self.cfg.kinematics.dt_s;
        let speed_xy = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let p_fly = physics::propulsion_power(&self.cfg, &self.derived, v);
        let p_total = physics::total_power(&self.cfg, p_fly);
        let energy = self.state.energy_j + p_total * dt;
        // 5–6. Channel and sensing at q_{t+1}.
        let radio = self.radio_at(q, &act);
        // 7. Service and arrivals.
        let service = self.service(&radio);
        // 8–9. Reward parts, outcome and terminal settlement.
        let t_next = self.state.t + 1;
        let ee_norm_sum = self.state.ee_norm_sum;
        let (paid_bps, window_bits, in_open_window) = self.paid_rate(&radio, &service);
        let (reward, outcome, ee_norm_sum) = self.reward_parts(
            &radio,
            &service,
            Motion {
                q,
                speed_xy,
                p_total,
                energy,
                t_next,
                ee_norm_sum,
                paid_bps,
                in_open_window,
                p_sens_w: act.p_sens_w,
            },
        );

        self.dist_t = radio.dist;
        self.state = UavState {
            position_m: q,
            velocity_mps: v,
            served: service.served,
            energy_j: energy,
            t: t_next,
            ee_norm_sum,
            window_bits,
            outcome,
        };

        // 10. Observation.
        let obs = self.observation_with(
            q,
            v,
            t_next,
            &radio.dist,
            &radio.elevation_deg,
            &service.served,
        );
        Ok(StepResult {
            t: t_next,
            obs,
            reward,
            outcome,
            terminated: outcome.is_terminal(),
            arrivals: service.arrivals,
            position_m: q,
            velocity_mps: v,
            rates_bps: radio.rates,
            p_total_w: p_total,
            energy_j: energy,
            eps_sens: radio.eps,
            tracked: radio.tracked.map(|kk| kk as u8),
            served: service.served,
            speed_xy_mps: speed_xy,
        })
    }

    /// Steps 2–3: the velocity after the motion filter ‖v_{t+1} − v_t‖ ≤ a_max δt, the new
    /// position with the altitude clamped, and v_z made the real vertical motion.
    fn motion(&self, v_cmd: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let cfg = &self.cfg;
        let k = &cfg.kinematics;
        let dt = k.dt_s;
        let q_t = self.state.position_m;
        let v_t = self.state.velocity_mps;
        let dv = [v_cmd[0] - v_t[0], v_cmd[1] - v_t[1], v_cmd[2] - v_t[2]];
        let dv_norm = norm3(dv);
        let scale = if dv_norm > 0.0 {
            (k.a_max_mps2 * dt / dv_norm).min(1.0)
        } else {
            1.0
        };
        let mut v = [
            v_t[0] + scale * dv[0],
            v_t[1] + scale * dv[1],
            v_t[2] + scale * dv[2],
        ];
        let mut q = [q_t[0] + v[0] * dt, q_t[1] + v[1] * dt, q_t[2] + v[2] * dt];
        let (h_min, h_max) = (cfg.area.altitude_min_m, cfg.area.altitude_max_m);
        if q[2] < h_min || q[2] > h_max {
            q[2] = q[2].clamp(h_min, h_max);
            v[2] = (q[2] - q_t[2]) / dt;
        }
        (q, v)
    }

    /// Steps 5–6: distances, elevations, rates at `q`, and the sensing error of the nearest
    /// unserved target k* (per b_t), the only one illuminated.
    fn radio_at(&self, q: [f64; 3], act: &DecodedAction) -> Radio {
        let (cfg, d) = (&self.cfg, &self.derived);
        let served_t = self.state.served;
        let mut dist = [0.0; NUM_NODES];
        for (d, &n) in dist.iter_mut().zip(&self.nodes) {
            *d = dist3(q, n);
        }
        let mut elevation_deg = [0.0; NUM_CUS];
        let mut gain = [0.0; NUM_CUS];
        for m in 0..NUM_CUS {
            let n = self.nodes[m];
            let r = ((q[0] - n[0]).powi(2) + (q[1] - n[1]).powi(2)).sqrt();
            elevation_deg[m] = elevation_deg_of(q[2], r);
            let p_los = physics::los_probability(cfg, elevation_deg[m]);
            gain[m] = physics::channel_gain(d, dist[m], p_los);
        }
        let sinr = physics::sinr(cfg, &act.p_cu_w, &gain);
        let mut rates = [0.0; NUM_CUS];
        for m in 0..NUM_CUS {
            rates[m] = physics::shannon_rate(cfg, sinr[m]);
        }
        let mut tracked: Option<usize> = None;
        for kk in 0..NUM_TARGETS {
            if !served_t[NUM_CUS + kk]
                && tracked.is_none_or(|best| dist[NUM_CUS + kk] < dist[NUM_CUS + best])
            {
                tracked = Some(kk);
            }
        }
        let mut eps = [f64::INFINITY; NUM_TARGETS];
        if let Some(kk) = tracked {
            eps[kk] = physics::sensing_error(
                cfg,
                d,
                self.task.sensing_scale,
                act.p_sens_w,
                dist[NUM_CUS + kk],
            );
        }
        Radio {
            dist,
            elevation_deg,
            rates,
            tracked,
            eps,
        }
    }

    /// Step 7: which unserved nodes are served now, the arrivals, and the visit bonus.
    fn service(&self, radio: &Radio) -> Service {
        let task = self.task;
        let served_t = self.state.served;
        let mut served = served_t;
        let mut arrivals = Arrivals::default();
        let mut visit = 0.0;
        for j in 0..NUM_NODES {
            if served_t[j] {
                continue;
            }
            let within = radio.dist[j] <= task.d_th_m;
            let (value, met, rho) = if j < NUM_CUS {
                let r = radio.rates[j];
                (
                    r,
                    r >= task.r_min_bps,
                    (0.5 * r / task.r_min_bps).clamp(0.0, 1.0),
                )
            } else {
                let kk = j - NUM_CUS;
                let e = radio.eps[kk];
                let met = radio.tracked == Some(kk) && e <= task.gamma_sens;
                let rho = match self.cfg.reward.sensing_visit {
                    SensingVisit::Margin => (0.5 * task.gamma_sens / e).clamp(0.0, 1.0),
                    // `met` is the requirement; ρ counts only where it holds.
                    SensingVisit::Requirement => 1.0,
                };
                (e, met, rho)
            };
            if within {
                if met {
                    served[j] = true;
                    visit += rho;
                }
                if self.dist_t[j] > task.d_th_m {
                    arrivals.push(Arrival {
                        node: j as u8,
                        value: value.is_finite().then_some(value),
                        met,
                        step: self.state.t + 1,
                    });
                }
            }
        }
        Service {
            served,
            arrivals,
            visit,
        }
    }

    /// The bit rate the `bits_minus_energy` term pays this step, each CU's service-window
    /// use after it, and whether the UAV is in an open window (one not used up before this
    /// step): a CU served in b_{t+1} with the UAV within d_th of it is paid only what
    /// is left of its window (`reward.cu_window_bit`; 0, or `cu_window_caps_pay = false`,
    /// pays every bit).
    fn paid_rate(&self, radio: &Radio, service: &Service) -> (f64, [f64; NUM_CUS], bool) {
        let window = self.cfg.reward.cu_window_bit;
        let dt = self.cfg.kinematics.dt_s;
        let mut used = self.state.window_bits;
        let mut paid = 0.0;
        let mut in_open_window = false;
        // why: m is the spec's CU index over rates, served, dist and used in parallel.
        #[allow(clippy::needless_range_loop)]
        for m in 0..NUM_CUS {
            let r = radio.rates[m];
            if window > 0.0 && service.served[m] && radio.dist[m] <= self.task.d_th_m {
                let left = (window - used[m]).max(0.0);
                in_open_window |= left > 0.0;
                paid += if self.cfg.reward.cu_window_caps_pay {
                    (r * dt).min(left) / dt
                } else {
                    r
                };
                used[m] += r * dt;
            } else {
                paid += r;
            }
        }
        (paid, used, in_open_window)
    }

    /// Steps 8–9: every reward part, the outcome with its terminal settlement, the weighted
    /// total (ablations applied), and the updated running sum of η̂.
    fn reward_parts(
        &self,
        radio: &Radio,
        service: &Service,
        m: Motion,
    ) -> (RewardParts, Outcome, f64) {
        let (cfg, d, task) = (&self.cfg, &self.derived, self.task);
        let k = &cfg.kinematics;
        let served_t = self.state.served;
        let rates = radio.rates;
        let mut near_t = f64::INFINITY;
        let mut near_next = f64::INFINITY;
        match cfg.tracked_order {
            TrackedOrder::Nearest => {
                // why: j is the spec's node index over b_t, d_t and d_{t+1} in parallel.
                #[allow(clippy::needless_range_loop)]
                for j in 0..NUM_NODES {
                    if !served_t[j] {
                        near_t = near_t.min(self.dist_t[j]);
                        near_next = near_next.min(radio.dist[j]);
                    }
                }
            }
            // Progress towards the node the tour visits next (chosen at q_t, like the spec's
            // nearest node).
            TrackedOrder::Tour | TrackedOrder::TourHoldingWindows => {
                if let Some(j) = self.tracked_index(self.state.position_m, &self.dist_t, &served_t)
                {
                    near_t = self.dist_t[j];
                    near_next = radio.dist[j];
                }
            }
        }
        let nav = if near_t.is_finite() {
            ((near_t - near_next) / (k.v_max_mps * k.dt_s)).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let rw = &cfg.reward;
        // k* within d_th + margin: where a target's service can happen (the near-service
        // sensing penalty's scope; sensing elsewhere is idle).
        let near_service = radio
            .tracked
            .is_some_and(|kk| radio.dist[NUM_CUS + kk] <= task.d_th_m + rw.pen_sens_margin_m);
        let ee =
            ((rates[0] + rates[1] + rates[2]) / m.p_total / rw.eta_ref_bit_per_j).clamp(0.0, 1.0);
        let ee_term = match rw.ee_form {
            EeForm::Normalised => ee - rw.ee_baseline,
            EeForm::BitsMinusEnergy => {
                let idle_sensing = if near_service {
                    0.0
                } else {
                    rw.idle_sensing_price_bit_per_j * m.p_sens_w
                };
                (m.paid_bps
                    - rw.ee_price_bit_per_j * m.p_total
                    - idle_sensing
                    - rw.ee_time_price_bps)
                    / rw.ee_bits_scale_bps
            }
        };
        let spd = match rw.spd_form {
            SpeedForm::Symmetric => 1.0 - (m.speed_xy - d.v_eco).abs() / k.v_max_mps,
            SpeedForm::OverOnly => 1.0 - (m.speed_xy - d.v_eco).max(0.0) / k.v_max_mps,
            SpeedForm::SymmetricOutsideWindows if m.in_open_window => 1.0,
            SpeedForm::SymmetricOutsideWindows => 1.0 - (m.speed_xy - d.v_eco).abs() / k.v_max_mps,
        };
        let mut pen_rate = 0.0;
        for r in rates {
            pen_rate += (task.r_min_bps - r).max(0.0) / task.r_min_bps;
        }
        pen_rate /= NUM_CUS as f64;
        let pen_sens = match radio.tracked {
            None => 0.0,
            Some(_) if rw.pen_sens_scope == PenSensScope::NearService && !near_service => 0.0,
            Some(kk) => {
                let e = radio.eps[kk];
                let ratio = e / task.gamma_sens;
                // clip(max(0, log10 ratio) / L_sens, 0, 1); the logarithm only where the clip does not decide
                // (saturation is "not below", not ">=", so that a NaN ratio saturates too).
                let below_saturation = ratio < d.pen_sens_saturation_ratio;
                if ratio <= 1.0 {
                    0.0
                } else if !below_saturation {
                    1.0
                } else {
                    (ratio.log10() / rw.l_sens).clamp(0.0, 1.0)
                }
            }
        };

        let q = m.q;
        let t_next = m.t_next;
        let ee_norm_sum = m.ee_norm_sum + ee;
        let n_unserved = service.served.iter().filter(|&&b| !b).count() as f64;
        let side = cfg.area.side_m;
        let (outcome, term) = if n_unserved == 0.0 {
            (
                Outcome::Success,
                rw.r_done + rw.lambda_term * ee_norm_sum / f64::from(t_next),
            )
        } else if !(0.0..=side).contains(&q[0]) || !(0.0..=side).contains(&q[1]) {
            (Outcome::OutOfArea, -rw.zeta_bnd)
        } else if task.enforce_energy && m.energy > task.e_max_j {
            (Outcome::Energy, -rw.zeta_unv * n_unserved)
        } else if t_next >= k.n_max {
            (Outcome::Timeout, -rw.zeta_unv * n_unserved)
        } else {
            (Outcome::Running, 0.0)
        };

        let off = |a: Ablation, w: f64| if self.ablation == a { 0.0 } else { w };
        let w_nav = off(Ablation::NoNav, rw.lambda_nav);
        let w_ee = off(Ablation::NoEe, rw.lambda_ee);
        let w_rate = off(Ablation::NoRate, task.w_pen);
        let w_sens = off(Ablation::NoSens, task.w_pen);
        let visit = service.visit;
        let total = w_nav * nav
            + rw.lambda_visit * visit
            + w_ee * ee_term
            + rw.lambda_spd * (spd - rw.spd_baseline)
            - w_rate * pen_rate
            - w_sens * pen_sens
            + term;
        let parts = RewardParts {
            nav,
            visit,
            ee,
            spd,
            pen_rate,
            pen_sens,
            term,
            total,
        };
        (parts, outcome, ee_norm_sum)
    }

    fn observation(&self, q: [f64; 3], v: [f64; 3], t: u32) -> Observation {
        let mut dist = [0.0; NUM_NODES];
        for (d, &n) in dist.iter_mut().zip(&self.nodes) {
            *d = dist3(q, n);
        }
        let mut elev = [0.0; NUM_CUS];
        // The CUs are the first NUM_CUS nodes; the zip stops there.
        for (e, n) in elev.iter_mut().zip(&self.nodes) {
            let r = ((q[0] - n[0]).powi(2) + (q[1] - n[1]).powi(2)).sqrt();
            *e = elevation_deg_of(q[2], r);
        }
        self.observation_with(q, v, t, &dist, &elev, &self.state.served)
    }

    /// Spec §3.10: x/D, y/D, z/H_max; v/(V_max, V_max, V_zmax); d_m/(√2 D) for the CUs;
    /// 3-D distances/(√2 D) for the targets; θ_m/90; the 6 served flags; Rem_T.
    fn observation_with(
        &self,
        q: [f64; 3],
        v: [f64; 3],
        t: u32,
        dist: &[f64; NUM_NODES],
        elevation_deg: &[f64; NUM_CUS],
        served: &[bool; NUM_NODES],
    ) -> Observation {
        let cfg = &self.cfg;
        let side = cfg.area.side_m;
        let diag = std::f64::consts::SQRT_2 * side;
        let k = &cfg.kinematics;
        let mut o = [0.0f32; OBS_DIM];
        o[0] = (q[0] / side) as f32;
        o[1] = (q[1] / side) as f32;
        o[2] = (q[2] / cfg.area.altitude_max_m) as f32;
        o[3] = (v[0] / k.v_max_mps) as f32;
        o[4] = (v[1] / k.v_max_mps) as f32;
        o[5] = (v[2] / k.v_z_max_mps) as f32;
        for j in 0..NUM_NODES {
            o[6 + j] = (dist[j] / diag) as f32;
        }
        match cfg.observation {
            ObservationMode::Paper => {
                for m in 0..NUM_CUS {
                    o[12 + m] = (elevation_deg[m] / 90.0) as f32;
                }
            }
            ObservationMode::TrackedNode => {
                if let Some(j) = self.tracked_index(q, dist, served) {
                    let n = self.nodes[j];
                    o[12] = ((n[0] - q[0]) / side) as f32;
                    o[13] = ((n[1] - q[1]) / side) as f32;
                    o[14] = if j < NUM_CUS { 1.0 } else { -1.0 };
                }
            }
            ObservationMode::TrackedFrame => {
                if let Some((j, u, r)) = self.tracked_node(q, dist, served) {
                    o[3] = ((v[0] * u[0] + v[1] * u[1]) / k.v_max_mps) as f32;
                    o[4] = ((-v[0] * u[1] + v[1] * u[0]) / k.v_max_mps) as f32;
                    o[12] = (r / FRAME_NEAR_M).min(1.0) as f32;
                    o[13] = (r / side) as f32;
                    o[14] = if self.holds_window(j, dist, served) {
                        0.5
                    } else if j < NUM_CUS {
                        1.0
                    } else {
                        -1.0
                    };
                }
            }
        }
        for j in 0..NUM_NODES {
            o[15 + j] = if served[j] { 1.0 } else { 0.0 };
        }
        // With a service window a served CU's slot shows its use: 0.5 at service, 1 used up.
        let window = cfg.reward.cu_window_bit;
        if window > 0.0 {
            for m in 0..NUM_CUS {
                if served[m] {
                    o[15 + m] = (0.5 + 0.5 * (self.state.window_bits[m] / window).min(1.0)) as f32;
                }
            }
        }
        o[21] = (1.0 - f64::from(t) / f64::from(k.n_max)) as f32;
        o
    }
}

/// Documented range of each observation component, for checks and tests.
/// Position may leave [0, 1] by at most one slot of V_max travel on the terminal
/// `out_of_area` step.
pub fn observation_bounds(cfg: &WorldConfig) -> [(f32, f32); OBS_DIM] {
    let over = (cfg.kinematics.v_max_mps * cfg.kinematics.dt_s / cfg.area.side_m) as f32;
    let zlo = (cfg.area.altitude_min_m / cfg.area.altitude_max_m) as f32;
    let mut b = [(0.0f32, 1.0f32); OBS_DIM];
    b[0] = (-over, 1.0 + over);
    b[1] = (-over, 1.0 + over);
    b[2] = (zlo, 1.0);
    b[3] = (-1.0, 1.0);
    b[4] = (-1.0, 1.0);
    b[5] = (-1.0, 1.0);
    // distances / (√2 D): within [0, 1.01] (the 1 % covers the out-of-area overshoot and altitude)
    for j in 0..NUM_NODES {
        b[6 + j] = (0.0, 1.01);
    }
    for m in 0..NUM_CUS {
        b[12 + m] = match cfg.observation {
            ObservationMode::Paper => (0.0, 1.0),
            // offsets to a node inside the area from a point at most one slot outside it
            ObservationMode::TrackedNode => (-1.0 - over, 1.0 + over),
            ObservationMode::TrackedFrame => [(0.0, 1.0), (0.0, 1.5), (-1.0, 1.0)][m],
        };
    }
    b
}

/// An action component as step 1 reads it: non-finite counts as 0, the rest saturated to
/// [−1, 1].
#[inline]
fn saturated(x: f64) -> f64 {
    if x.is_finite() {
        x.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

/// Step 1's velocity command from saturated motion actions (world axes): a · (V_max, V_max,
/// V_zmax), the horizontal part clamped to V_max.
fn velocity_command(k: &crate::config::KinematicsConfig, a: [f64; 3]) -> [f64; 3] {
    let mut v_cmd = [a[0] * k.v_max_mps, a[1] * k.v_max_mps, a[2] * k.v_z_max_mps];
    let h = (v_cmd[0] * v_cmd[0] + v_cmd[1] * v_cmd[1]).sqrt();
    if h > k.v_max_mps {
        let s = k.v_max_mps / h;
        v_cmd[0] *= s;
        v_cmd[1] *= s;
    }
    v_cmd
}

/// What the radio sees at q_{t+1} (steps 5–6).
struct Radio {
    dist: [f64; NUM_NODES],
    elevation_deg: [f64; NUM_CUS],
    rates: [f64; NUM_CUS],
    /// The target k* that is illuminated (nearest unserved, per b_t).
    tracked: Option<usize>,
    eps: [f64; NUM_TARGETS],
}

/// What step 7 decided.
struct Service {
    served: [bool; NUM_NODES],
    arrivals: Arrivals,
    visit: f64,
}

/// The motion and energy of a step, as the reward needs them (steps 3–4).
#[derive(Clone, Copy)]
struct Motion {
    q: [f64; 3],
    speed_xy: f64,
    p_total: f64,
    energy: f64,
    t_next: u32,
    /// Σ η̂ before this step.
    ee_norm_sum: f64,
    /// Σ R_m the `bits_minus_energy` term pays for (all of it without a service window).
    paid_bps: f64,
    /// Within d_th of a served CU whose service window is not used up.
    in_open_window: bool,
    /// P_sens of the step's action.
    p_sens_w: f64,
}

#[cfg(test)]
mod tests;
