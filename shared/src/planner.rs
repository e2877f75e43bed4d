//! Non-learned reference policies on the world model: the yardsticks a learner must beat
//! (and the probes of what the reward pays for). Pure functions of the environment state.
//! They think in world axes and return actions as the environment reads them
//! ([`UavIsacEnv::action_from_world`]), so they fly the same way under every preset.

use crate::config::{Ablation, ConfigError, NUM_CUS, NUM_NODES, NUM_TARGETS, Task, WorldConfig};
use crate::env::{Action, UavIsacEnv};
use crate::{EpisodeMetrics, EvalSummary, Scenario, ScenarioSet};

/// Every planner knob as `onboard fly` takes it, and the declared grid over them (the
/// yardstick's envelope).
pub mod grid;
/// The planner improved by one step of rollout in the world model (server-side search).
pub mod rollout;

/// Greedy planner: the nearest unserved node first, cruise at about V_eco (24 m/s),
/// slowing down near the node, descend to H_min (service needs a 3-D distance ≤ d_th),
/// all communication power to the CU it approaches, or all power to sensing for a target.
pub fn greedy_nearest_action(env: &UavIsacEnv) -> Action {
    let st = env.state();
    let sc = env.scenario();
    let q = st.position_m;
    let v_max = env.config().kinematics.v_max_mps;
    let mut best: Option<(usize, f64, [f64; 2])> = None;
    for j in 0..NUM_NODES {
        if st.served[j] {
            continue;
        }
        let p = sc.node_xy(j);
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        if best.is_none_or(|(_, bd, _)| d < bd) {
            best = Some((j, d, p));
        }
    }
    let Some((j, d, p)) = best else {
        return [0.0; 7];
    };
    let speed = (d * 0.15).min(24.0) / v_max;
    let (dx, dy) = if d > 1e-9 {
        ((p[0] - q[0]) / d, (p[1] - q[1]) / d)
    } else {
        (0.0, 0.0)
    };
    let mut a = [dx * speed, dy * speed, -1.0, 0.0, -1.0, -1.0, -1.0];
    if j < NUM_CUS {
        a[3] = 1.0;
        a[4 + j] = 1.0;
    } else {
        a[3] = -1.0;
    }
    env.action_from_world(&a)
}

/// Loiterer: circle at V_eco on a circle of `radius_m` through the start point (centre
/// `radius_m` east of it), communication power split evenly, never serving on purpose: the
/// behaviour the printed reward pays for. Radii below V_eco²/a_max (122 m in the paper
/// preset) cannot be held at V_eco.
pub fn loiter_action(env: &UavIsacEnv, radius_m: f64) -> Action {
    let st = env.state();
    let s0 = env.scenario().start;
    let c = [s0[0] + radius_m, s0[1]];
    let q = st.position_m;
    let (rx, ry) = (q[0] - c[0], q[1] - c[1]);
    let r = (rx * rx + ry * ry).sqrt().max(1e-9);
    // tangent direction plus a radial correction toward the circle
    let (tx, ty) = (-ry / r, rx / r);
    let k = ((radius_m - r) / radius_m).clamp(-1.0, 1.0);
    let (ux, uy) = (tx + k * rx / r, ty + k * ry / r);
    let n = (ux * ux + uy * uy).sqrt().max(1e-9);
    let s = env.derived().v_eco / env.config().kinematics.v_max_mps;
    env.action_from_world(&[s * ux / n, s * uy / n, 0.0, 0.0, 0.0, 0.0, 0.0])
}

/// The mission planner a practitioner tries first (the evaluation suite's non-learned
/// baseline): the shortest visiting order over all 720 orders of the six nodes, cruise at
/// V_eco at H_min (service needs a 3-D distance ≤ d_th), all communication power to the CU
/// with the best channel at the next position, the sensing share just large enough to meet
/// Γ when the tracked target will be within d_th, and `hover_steps` steps over each CU
/// after serving it (the knob that trades steps for EE: hovering is the most efficient
/// thing the UAV can do, Σ R_m / P_total at P_hover).
///
/// It keeps its plan between steps: call [`MissionPlanner::act`] once per step; a step
/// with `t == 0` starts a new plan.
#[derive(Debug, Clone)]
pub struct MissionPlanner {
    settings: PlannerSettings,
    order: [usize; NUM_NODES],
    served_seen: [bool; NUM_NODES],
    /// (CU being hovered over, steps left).
    hover: Option<(usize, u32)>,
}

/// What a [`MissionPlanner`] is built from: the one description that `onboard fly`'s planner
/// flags and a profile's `[demonstrations]` both turn into a planner
/// ([`PlannerSettings::planner`]), and that a planner reports back
/// ([`MissionPlanner::settings`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSettings {
    /// Steps it hovers over each CU after serving it (the frontier's knob).
    pub hover_steps: u32,
    /// Cruise speed between nodes, m/s; `None` = V_eco (the frontier of the evaluation suite).
    pub cruise_mps: Option<f64>,
    /// Factor on the sensing power that exactly meets Γ at the predicted distance (≥ 1).
    pub sensing_margin: f64,
    /// EE-priced transit speed; `None`: the cruise speed wherever it does not brake.
    pub ee_speed_law: Option<EeSpeedLaw>,
    /// Aim for a point of a target's service disc, this share of its radius from the
    /// target, instead of the target itself; `None`: the target.
    pub target_radius_share: Option<f64>,
    /// Switch the sensing power on this far (3-D, m) before the tracked target's service
    /// sphere; 0: only inside it.
    pub sensing_lead_m: f64,
}

impl PlannerSettings {
    /// The evaluation suite's planner with `hover_steps`: V_eco, [`SENSING_MARGIN`], no
    /// options.
    pub fn new(hover_steps: u32) -> Self {
        Self {
            hover_steps,
            cruise_mps: None,
            sensing_margin: SENSING_MARGIN,
            ee_speed_law: None,
            target_radius_share: None,
            sensing_lead_m: 0.0,
        }
    }

    /// The planner these settings describe. Panics where a builder of [`MissionPlanner`]
    /// would (a caller's bug: flags and profiles are checked before they get here).
    pub fn planner(&self) -> MissionPlanner {
        let mut p = MissionPlanner::new(self.hover_steps)
            .with_sensing_margin(self.sensing_margin)
            .with_sensing_lead(self.sensing_lead_m);
        if let Some(v) = self.cruise_mps {
            p = p.with_cruise_speed(v);
        }
        if let Some(law) = self.ee_speed_law {
            p = p.with_ee_speed_law(law.ee_price_bit_per_j, law.floor_mps);
        }
        if let Some(share) = self.target_radius_share {
            p = p.with_target_waypoints(share);
        }
        p
    }
}

/// The settings of [`MissionPlanner::with_ee_speed_law`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EeSpeedLaw {
    /// η, the EE at which the law prices time (bit/J).
    pub ee_price_bit_per_j: f64,
    /// The slowest it flies between nodes (m/s), so that it leaves a CU at all: the law's
    /// speed is 0 straight over one.
    pub floor_mps: f64,
}

/// Largest EE price a caller may ask for, Mbit/J (a bound that catches bit/J written for
/// Mbit/J: the hover EE of the paper preset is about 1.5).
pub const MAX_EE_PRICE_MBIT_PER_J: f64 = 100.0;

/// The planner's factor on the sensing power that exactly meets Γ at the predicted distance
/// (the evaluation suite's planner).
pub const SENSING_MARGIN: f64 = 1.1;

/// Largest sensing lead a caller may ask for, m (a bound that catches centimetres; d_th is
/// 60–80 m).
pub const MAX_SENSING_LEAD_M: f64 = 1000.0;

/// Largest sensing margin a caller may ask for (a bound that catches a percentage written
/// for a factor; the sensing power is capped at P_max anyway).
pub const MAX_SENSING_MARGIN: f64 = 100.0;

impl MissionPlanner {
    pub fn new(hover_steps: u32) -> Self {
        Self {
            settings: PlannerSettings::new(hover_steps),
            order: [0, 1, 2, 3, 4, 5],
            served_seen: [false; NUM_NODES],
            hover: None,
        }
    }

    /// The settings it was built with.
    pub fn settings(&self) -> PlannerSettings {
        self.settings
    }

    /// The same planner switching the sensing power on `lead_m` (3-D) before the tracked
    /// target's service sphere: from there on it gives the power that meets Γ at d_th (times
    /// the margin), inside the sphere the power at the predicted distance, as without a lead.
    /// Why: a clone of the planner has to learn the switch as a function of its observation,
    /// and a switch that sits exactly on d_th is learned late by a step, so the arrival step
    /// finds the power still rising (docs/research/sensing.md, step 24). The lead costs the
    /// communication power that the sensing takes over those steps.
    ///
    /// Panics unless 0 ≤ `lead_m` ≤ [`MAX_SENSING_LEAD_M`] (a caller's bug; flags and
    /// profiles are checked before they get here).
    pub fn with_sensing_lead(mut self, lead_m: f64) -> Self {
        assert!(
            (0.0..=MAX_SENSING_LEAD_M).contains(&lead_m),
            "MissionPlanner::with_sensing_lead: the lead must lie in [0, {MAX_SENSING_LEAD_M}] m, got {lead_m}"
        );
        self.settings.sensing_lead_m = lead_m;
        self
    }

    /// The same planner pricing its transit speed by EE: wherever it flies (not hovering) it
    /// goes no faster than v = ((R_hover − R(q)) / (2 η κ))^(1/3) and no slower than
    /// `floor_mps`, where R(q) is the best CU's rate at full communication power at q and
    /// R_hover that rate straight over a CU at H_min. Why: per metre flown at speed v, bits −
    /// η·energy − μ·time is (R − η(P_hover + P_max + P_elec) − μ)/v − ηκv², largest at that v
    /// when μ = R_hover − η·(P_hover + P_max + P_elec), the time price at which a step of hover
    /// over a CU is worth exactly its energy at EE η. So it crawls where the channel is nearly
    /// as good as over a CU and races where it is poor; the cruise speed stays the cap.
    /// Measured on the validation scenarios: docs/research/planner-frontier.md, step 23.
    ///
    /// Panics unless `ee_price_bit_per_j` and `floor_mps` are finite and > 0 (a caller's bug;
    /// flags and profiles are checked before they get here).
    pub fn with_ee_speed_law(mut self, ee_price_bit_per_j: f64, floor_mps: f64) -> Self {
        assert!(
            ee_price_bit_per_j.is_finite()
                && ee_price_bit_per_j > 0.0
                && floor_mps.is_finite()
                && floor_mps > 0.0,
            "MissionPlanner::with_ee_speed_law: the EE price and the floor speed must be finite and > 0, got {ee_price_bit_per_j} bit/J, {floor_mps} m/s"
        );
        self.settings.ee_speed_law = Some(EeSpeedLaw {
            ee_price_bit_per_j,
            floor_mps,
        });
        self
    }

    /// The same planner flying to a target's service disc rather than to the target: a
    /// target is served anywhere within d_th of it (3-D), a horizontal radius of
    /// √(d_th² − z²) (33 m at 50 m with d_th = 60), so it aims for the point of the disc of
    /// `radius_share` times that radius nearest its way on to the next node (the point of
    /// the straight way from here to that node nearest the target when the way crosses the
    /// disc), and brakes there as it would at the target. The share < 1 keeps the step's end
    /// inside the disc. The sensing power it then needs is larger (ε ∝ d⁴), the path shorter.
    /// Measured: docs/research/planner-frontier.md, step 23.
    ///
    /// Panics unless 0 < `radius_share` < 1 (a caller's bug; flags and profiles are checked).
    pub fn with_target_waypoints(mut self, radius_share: f64) -> Self {
        assert!(
            radius_share > 0.0 && radius_share < 1.0,
            "MissionPlanner::with_target_waypoints: the share of the service radius must lie in (0, 1), got {radius_share}"
        );
        self.settings.target_radius_share = Some(radius_share);
        self
    }

    /// The same planner cruising at `cruise_mps` between nodes instead of V_eco. V_eco
    /// minimises the energy per metre, but only to second order near it, while the steps a
    /// faster transit saves can be spent hovering at P_hover (the cheapest flight there is):
    /// this knob measures whether the V_eco frontier is the best a planner can do.
    ///
    /// Panics unless `cruise_mps` is a finite speed > 0 (a caller's bug, not input to recover from).
    pub fn with_cruise_speed(mut self, cruise_mps: f64) -> Self {
        assert!(
            cruise_mps.is_finite() && cruise_mps > 0.0,
            "MissionPlanner::with_cruise_speed: the cruise speed must be a finite number > 0 m/s, got {cruise_mps}"
        );
        self.settings.cruise_mps = Some(cruise_mps);
        self
    }

    /// The same planner giving a tracked target `sensing_margin` times the sensing power that
    /// exactly meets Γ instead of [`SENSING_MARGIN`] times (capped at P_max). For
    /// demonstrations a learner clones: a clone of "just enough" lands below Γ about as
    /// often as above, a clone of twice that mostly above (docs/research/sensing.md, step 17).
    ///
    /// Panics unless `sensing_margin` is finite and ≥ 1 (a caller's bug; profiles are
    /// checked before they get here).
    pub fn with_sensing_margin(mut self, sensing_margin: f64) -> Self {
        assert!(
            sensing_margin.is_finite() && sensing_margin >= 1.0,
            "MissionPlanner::with_sensing_margin: the margin must be a finite factor >= 1, got {sensing_margin}"
        );
        self.settings.sensing_margin = sensing_margin;
        self
    }

    /// The visiting order it flies (node order: CUs, then targets).
    pub fn order(&self) -> [usize; NUM_NODES] {
        self.order
    }

    /// Shortest horizontal path from the start through all nodes (all 720 orders).
    pub fn plan(&mut self, env: &UavIsacEnv) {
        let sc = env.scenario();
        self.plan_from(env, [sc.start[0], sc.start[1]], [false; NUM_NODES]);
    }

    /// Takes a mission over where it stands (another policy flew it so far): the shortest
    /// horizontal path from the UAV's position through the nodes not yet served (all 720
    /// orders), no hover pending. The nodes served so far count as seen, so none of them
    /// starts a hover; a hover the other policy cut short is not flown again, since the
    /// observation does not hold how long it lasted. Why: recovery demonstrations
    /// (`[demonstrations] recovery_episodes`) show the planner's way on from the states a
    /// learner reaches, not only from its own (docs/research/demonstrations.md, step 26).
    pub fn take_over(&mut self, env: &UavIsacEnv) {
        let st = env.state();
        self.plan_from(env, [st.position_m[0], st.position_m[1]], st.served);
    }

    /// The shortest horizontal path from `from` through the nodes `served` leaves (the served
    /// ones, skipped, keep their places in the order): all 720 orders, the first shortest.
    fn plan_from(&mut self, env: &UavIsacEnv, from: [f64; 2], served: [bool; NUM_NODES]) {
        let sc = env.scenario();
        let p: [[f64; 2]; NUM_NODES] = std::array::from_fn(|j| sc.node_xy(j));
        let dist =
            |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let mut perm = [0, 1, 2, 3, 4, 5];
        let mut best = (f64::INFINITY, perm);
        // Heap's algorithm over all 720 permutations.
        let mut c = [0usize; NUM_NODES];
        let eval = |perm: &[usize; NUM_NODES], best: &mut (f64, [usize; NUM_NODES])| {
            let mut at = from;
            let mut len = 0.0;
            for &j in perm.iter().filter(|&&j| !served[j]) {
                len += dist(at, p[j]);
                at = p[j];
            }
            if len < best.0 {
                *best = (len, *perm);
            }
        };
        eval(&perm, &mut best);
        let mut i = 0;
        while i < NUM_NODES {
            if c[i] < i {
                if i % 2 == 0 {
                    perm.swap(0, i);
                } else {
                    perm.swap(c[i], i);
                }
                eval(&perm, &mut best);
                c[i] += 1;
                i = 0;
            } else {
                c[i] = 0;
                i += 1;
            }
        }
        self.order = best.1;
        self.served_seen = served;
        self.hover = None;
    }

    /// The action for the current state, in the preset's action frame: its motion command
    /// ([`Self::command`]) with its radio for that command ([`Self::radio`]).
    pub fn act(&mut self, env: &UavIsacEnv) -> Action {
        let v_cmd = self.command(env);
        self.radio(env, v_cmd)
    }

    /// The world-axes velocity command for the current state (m/s). Call it once per step:
    /// it advances the plan (a new plan at `t == 0`, the hover over a CU just served).
    pub fn command(&mut self, env: &UavIsacEnv) -> [f64; 3] {
        let st = env.state();
        if st.t == 0 {
            self.plan(env);
        }
        // Newly served CUs start a hover.
        for j in 0..NUM_NODES {
            if st.served[j] && !self.served_seen[j] {
                self.served_seen[j] = true;
                if j < NUM_CUS && self.settings.hover_steps > 0 {
                    self.hover = Some((j, self.settings.hover_steps));
                }
            }
        }
        let cfg = env.config();
        let k = &cfg.kinematics;
        let sc = env.scenario();
        let q = st.position_m;
        let v_cruise = self.settings.cruise_mps.unwrap_or(env.derived().v_eco);
        let next = self.order.iter().copied().find(|&j| !st.served[j]);
        let (goal, speed): ([f64; 2], f64) = match (self.hover, next) {
            (Some((j, left)), _) => {
                self.hover = if left > 1 { Some((j, left - 1)) } else { None };
                (sc.node_xy(j), 0.0)
            }
            // Brake into every node: on the test set this beat passing through at 3, 6,
            // 12, 18 or 24.7 m/s (83.2 steps against 83.3–85.0 without hover), since a
            // turn at speed costs more time than braking does.
            (None, Some(j)) => match self.settings.target_radius_share {
                Some(share) if j >= NUM_CUS => {
                    let after = self
                        .order
                        .iter()
                        .copied()
                        .find(|&n| !st.served[n] && n != j);
                    (target_waypoint(env, q, j, after, share), 0.0)
                }
                _ => (sc.node_xy(j), 0.0),
            },
            (None, None) => ([q[0], q[1]], 0.0),
        };
        // Brake so as to reach `speed` at the goal: v² = v_pass² + 2·a·r.
        let r = ((goal[0] - q[0]).powi(2) + (goal[1] - q[1]).powi(2)).sqrt();
        let v_goal = (speed * speed + 2.0 * k.a_max_mps2 * r)
            .sqrt()
            .min(v_cruise);
        let v_goal = v_goal.min(r / k.dt_s + speed);
        let v_goal = match self.settings.ee_speed_law {
            Some(law) => {
                v_goal.min(ee_priced_speed(env, q, law.ee_price_bit_per_j).max(law.floor_mps))
            }
            None => v_goal,
        };
        let (ux, uy) = unit([goal[0] - q[0], goal[1] - q[1]]);
        let h_min = cfg.area.altitude_min_m;
        let vz = ((h_min - q[2]) / k.dt_s).clamp(-k.v_z_max_mps, k.v_z_max_mps);
        [ux * v_goal, uy * v_goal, vz]
    }

    /// Its radio decision for the motion command `v_cmd` (world axes, m/s), as the action
    /// in the preset's action frame ([`with_planner_radio_lead`] with its margin and lead).
    pub fn radio(&self, env: &UavIsacEnv, v_cmd: [f64; 3]) -> Action {
        let a = with_planner_radio_lead(
            env,
            v_cmd,
            self.settings.sensing_margin,
            self.settings.sensing_lead_m,
        );
        env.action_from_world(&a)
    }
}

/// The mission planner's radio decision for a world-axes velocity command `v_cmd_mps`, as a
/// world-axes action (motion `v_cmd / v_max`, then the radio slots): all communication power
/// to the CU with the best channel where the command puts the UAV, and the sensing power that
/// just meets Γ for the tracked target when that point is within d_th of it, none elsewhere.
/// Shared by the planner and by diagnostics that fly another policy's path with this radio.
pub fn with_planner_radio(env: &UavIsacEnv, v_cmd_mps: [f64; 3]) -> Action {
    with_planner_radio_margin(env, v_cmd_mps, SENSING_MARGIN)
}

/// [`with_planner_radio`] with `sensing_margin` times the sensing power that exactly meets Γ
/// (capped at P_max) instead of [`SENSING_MARGIN`] times.
pub fn with_planner_radio_margin(
    env: &UavIsacEnv,
    v_cmd_mps: [f64; 3],
    sensing_margin: f64,
) -> Action {
    with_planner_radio_lead(env, v_cmd_mps, sensing_margin, 0.0)
}

/// [`with_planner_radio_margin`] switching the sensing power on `sensing_lead_m` before the
/// tracked target's service sphere, with the power that meets Γ at d_th there
/// ([`MissionPlanner::with_sensing_lead`]).
pub fn with_planner_radio_lead(
    env: &UavIsacEnv,
    v_cmd_mps: [f64; 3],
    sensing_margin: f64,
    sensing_lead_m: f64,
) -> Action {
    let st = env.state();
    let cfg = env.config();
    let k = &cfg.kinematics;
    let sc = env.scenario();
    let q = st.position_m;
    let h_min = cfg.area.altitude_min_m;
    let v_cmd = v_cmd_mps;
    // Where the motion filter puts the UAV at the end of this step.
    let v = st.velocity_mps;
    let dv = [v_cmd[0] - v[0], v_cmd[1] - v[1], v_cmd[2] - v[2]];
    let dvn = (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]).sqrt();
    let f = if dvn > 0.0 {
        (k.a_max_mps2 * k.dt_s / dvn).min(1.0)
    } else {
        1.0
    };
    let q1 = [
        q[0] + (v[0] + f * dv[0]) * k.dt_s,
        q[1] + (v[1] + f * dv[1]) * k.dt_s,
        (q[2] + (v[2] + f * dv[2]) * k.dt_s).clamp(h_min, cfg.area.altitude_max_m),
    ];
    let mut a = [
        v_cmd[0] / k.v_max_mps,
        v_cmd[1] / k.v_max_mps,
        v_cmd[2] / k.v_z_max_mps,
        1.0,
        -1.0,
        -1.0,
        -1.0,
    ];
    // All communication power to the CU with the best channel at q1.
    a[4 + best_index(&env.channel_gains_at(q1))] = 1.0;
    // Sensing: the tracked target is the nearest unserved one at q1; give it just the
    // power that meets Γ there, and only where it can be served (within d_th).
    let task = env.task();
    let mut tracked: Option<(usize, f64)> = None;
    for kk in 0..NUM_TARGETS {
        if st.served[NUM_CUS + kk] {
            continue;
        }
        let t = sc.targets[kk];
        let dist = ((q1[0] - t[0]).powi(2) + (q1[1] - t[1]).powi(2) + q1[2] * q1[2]).sqrt();
        if tracked.is_none_or(|(_, bd)| dist < bd) {
            tracked = Some((kk, dist));
        }
    }
    if let Some((_, dist)) = tracked.filter(|&(_, dist)| dist <= task.d_th_m + sensing_lead_m) {
        let d = dist.min(task.d_th_m);
        let d2 = d * d;
        let p_need = cfg.sensing.error_scale * d2 * d2
            / (task.sensing_scale * env.derived().radar_snr_coeff * task.gamma_sens);
        let p_sens = (p_need * sensing_margin).min(cfg.power.p_max_w);
        a[3] = env.split_action_for_sensing_power(p_sens);
    } else {
        a[3] = env.split_action_for_sensing_power(0.0);
    }
    a
}

/// The point of target `j`'s service disc (radius `share` · √(d_th² − z²) around it, z the
/// altitude of `q`) that [`MissionPlanner::with_target_waypoints`] aims for from `q` on the
/// way to node `after` (`None`: `j` is the last node, so the nearest point of the disc).
fn target_waypoint(
    env: &UavIsacEnv,
    q: [f64; 3],
    j: usize,
    after: Option<usize>,
    share: f64,
) -> [f64; 2] {
    let d_th = env.task().d_th_m;
    let h = q[2].max(env.config().area.altitude_min_m);
    let r_in = (d_th * d_th - h * h).max(0.0).sqrt() * share;
    let t = env.scenario().node_xy(j);
    // The point of the straight way q → next node nearest the target.
    let aim = match after {
        Some(n) => {
            let b = env.scenario().node_xy(n);
            let (sx, sy) = (b[0] - q[0], b[1] - q[1]);
            let l2 = sx * sx + sy * sy;
            let u = if l2 > 0.0 {
                (((t[0] - q[0]) * sx + (t[1] - q[1]) * sy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            [q[0] + u * sx, q[1] + u * sy]
        }
        None => [q[0], q[1]],
    };
    let (dx, dy) = (aim[0] - t[0], aim[1] - t[1]);
    let dn = (dx * dx + dy * dy).sqrt();
    if dn <= r_in {
        aim
    } else {
        [t[0] + r_in * dx / dn, t[1] + r_in * dy / dn]
    }
}

/// The EE-priced transit speed at `q` (see [`MissionPlanner::with_ee_speed_law`]).
fn ee_priced_speed(env: &UavIsacEnv, q: [f64; 3], ee_price_bit_per_j: f64) -> f64 {
    let cfg = env.config();
    let h_min = cfg.area.altitude_min_m;
    let full =
        |g: f64| crate::physics::shannon_rate(cfg, cfg.power.p_max_w * g / cfg.channel.noise_w);
    let here = env.channel_gains_at(q).into_iter().fold(0.0, f64::max);
    // Straight over a CU at H_min the gain is the same for every CU: take the first.
    let n0 = env.scenario().node_xy(0);
    let over = env.channel_gains_at([n0[0], n0[1], h_min])[0];
    let gap = (full(over) - full(here)).max(0.0);
    (gap / (2.0 * ee_price_bit_per_j * env.derived().kappa)).cbrt()
}

/// Index of the largest value (the first of equals).
pub fn best_index(values: &[f64; NUM_CUS]) -> usize {
    let mut best = 0;
    for m in 1..NUM_CUS {
        if values[m] > values[best] {
            best = m;
        }
    }
    best
}

/// Flies the mission planner over the first `scenarios` scenarios of `set` in `world`
/// (final curriculum values, full episodes) and summarises them (spec §4).
pub fn fly_planner(
    world: &WorldConfig,
    ablation: Ablation,
    set: ScenarioSet,
    scenarios: u64,
    hover_steps: u32,
) -> Result<EvalSummary, ConfigError> {
    fly_mission_planner(
        world,
        ablation,
        set,
        scenarios,
        MissionPlanner::new(hover_steps),
    )
}

/// [`fly_planner`] for a given planner (its hover and cruise settings).
pub fn fly_mission_planner(
    world: &WorldConfig,
    ablation: Ablation,
    set: ScenarioSet,
    scenarios: u64,
    mut planner: MissionPlanner,
) -> Result<EvalSummary, ConfigError> {
    let mut env = UavIsacEnv::new(world.clone(), ablation)?;
    let task = Task::final_for(world);
    let mut metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
    let mut reports = Vec::with_capacity(scenarios as usize);
    for i in 0..scenarios {
        env.reset_with(
            Scenario::from_set(set, i, &world.area, &world.scenario),
            task,
        )?;
        metrics.clear();
        loop {
            let step = env
                .step(&planner.act(&env))
                .expect("a running episode steps");
            metrics.observe(&step);
            if step.terminated {
                break;
            }
        }
        reports.push(metrics.report());
    }
    Ok(EvalSummary::from_reports(
        &reports,
        task.r_min_bps,
        task.gamma_sens,
    ))
}

fn unit(v: [f64; 2]) -> (f64, f64) {
    let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
    if n > 1e-9 {
        (v[0] / n, v[1] / n)
    } else {
        (0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Preset;

    fn fly(preset: Preset, hover: u32, n: u64) -> EvalSummary {
        fly_planner(
            &preset.world(),
            crate::Ablation::None,
            ScenarioSet::Test,
            n,
            hover,
        )
        .unwrap()
    }

    /// The least `len` over every order of the six nodes, enumerated lexicographically (not
    /// as the planner does).
    fn shortest_of_every_order(len: impl Fn(&[usize]) -> f64) -> f64 {
        let mut best = f64::INFINITY;
        for code in 0..6usize.pow(6) {
            let o: Vec<usize> = (0..6).map(|i| code / 6usize.pow(i) % 6).collect();
            let mut seen = [false; 6];
            if o.iter().all(|&j| !std::mem::replace(&mut seen[j], true)) {
                best = best.min(len(&o));
            }
        }
        best
    }

    #[test]
    fn plan_is_the_shortest_of_all_orders() {
        let cfg = Preset::Paper.world();
        let mut env = UavIsacEnv::new(cfg.clone(), crate::Ablation::None).unwrap();
        let sc = Scenario::from_set(ScenarioSet::Test, 4, &cfg.area, &cfg.scenario);
        env.reset_scenario(sc);
        let mut planner = MissionPlanner::new(0);
        planner.plan(&env);
        let order = planner.order();
        let mut sorted = order;
        sorted.sort_unstable();
        assert_eq!(sorted, [0, 1, 2, 3, 4, 5]);
        let len = |o: &[usize]| {
            let mut at = [sc.start[0], sc.start[1]];
            let mut l = 0.0;
            for &j in o {
                let p = sc.node_xy(j);
                l += ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt();
                at = p;
            }
            l
        };
        // Against every order by a different enumeration (lexicographic).
        let best = shortest_of_every_order(len);
        assert!(
            (len(&order) - best).abs() < 1e-9,
            "{} vs {best}",
            len(&order)
        );
    }

    /// Taking over at the start is planning; taking over a mission another policy began
    /// plans the shortest way on from where it stands through what it left, starts no
    /// hover for a CU served before, and completes the mission.
    #[test]
    fn a_planner_takes_a_mission_over_where_another_policy_left_it() {
        let cfg = Preset::EfficientTimePriced.world();
        let mut env = UavIsacEnv::new(cfg.clone(), crate::Ablation::None).unwrap();
        let task = Task::final_for(&cfg);
        for index in 0..6 {
            let sc = Scenario::from_set(ScenarioSet::Validation, index, &cfg.area, &cfg.scenario);
            env.reset_with(sc, task).unwrap();
            let mut planned = MissionPlanner::new(10);
            planned.plan(&env);
            let mut taken = MissionPlanner::new(10);
            taken.take_over(&env);
            assert_eq!(planned.order(), taken.order());
            // The greedy planner serves two nodes (it visits nearest first), then this one
            // takes over.
            let mut served = 0;
            while served < 2 {
                let step = env.step(&greedy_nearest_action(&env)).unwrap();
                assert!(!step.terminated, "{index}: {:?}", step.outcome);
                served = env.state().served.iter().filter(|&&x| x).count();
            }
            let st = *env.state();
            let mut planner = MissionPlanner::new(10);
            planner.take_over(&env);
            // Its way on is the shortest through the unserved nodes from here.
            let len = |o: &[usize]| {
                let mut at = [st.position_m[0], st.position_m[1]];
                let mut l = 0.0;
                for &j in o.iter().filter(|&&j| !st.served[j]) {
                    let p = sc.node_xy(j);
                    l += ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2)).sqrt();
                    at = p;
                }
                l
            };
            let best = shortest_of_every_order(len);
            assert!((len(&planner.order()) - best).abs() < 1e-9, "{index}");
            // No hover for the CUs served before: the first action heads for a node.
            let a = planner.act(&env);
            let v = env.decode_action(&a).v_cmd_mps;
            assert!(v[0].hypot(v[1]) > 1.0, "{index}: {v:?}");
            let outcome = loop {
                let step = env.step(&planner.act(&env)).unwrap();
                if step.terminated {
                    break step.outcome;
                }
            };
            assert_eq!(outcome, crate::Outcome::Success, "{index}");
        }
    }

    #[test]
    fn planner_radio_keeps_the_command_and_powers_the_best_cu() {
        let cfg = Preset::EfficientRadio.world();
        let mut env = UavIsacEnv::new(cfg.clone(), crate::Ablation::None).unwrap();
        let sc = Scenario::from_set(ScenarioSet::Test, 3, &cfg.area, &cfg.scenario);
        env.reset_with(sc, Task::final_for(&cfg)).unwrap();
        let v_cmd = [6.0, -4.0, -2.0];
        let a = env.action_from_world(&with_planner_radio(&env, v_cmd));
        let dec = env.decode_action(&a);
        for (got, want) in dec.v_cmd_mps.iter().zip(&v_cmd) {
            assert!((got - want).abs() < 1e-9, "{dec:?}");
        }
        // Far from every target at the start: no sensing power beyond the split's floor,
        // and nearly all of the communication power to one CU.
        assert!(dec.p_sens_w < 0.01, "{dec:?}");
        assert!(dec.beta.iter().any(|&b| b > 0.99), "{dec:?}");
    }

    #[test]
    fn a_sensing_margin_scales_the_power_near_a_target_and_nothing_else() {
        let cfg = Preset::EfficientTimePriced.world();
        let mut env = UavIsacEnv::new(cfg.clone(), crate::Ablation::None).unwrap();
        let sc = Scenario::from_set(ScenarioSet::Test, 5, &cfg.area, &cfg.scenario);
        env.reset_with(sc, Task::final_for(&cfg)).unwrap();
        let mut planner = MissionPlanner::new(10);
        let p_max = cfg.power.p_max_w;
        let (mut near, mut far) = (0, 0);
        loop {
            let a = planner.act(&env);
            let v_cmd = env.decode_action(&a).v_cmd_mps;
            let plain = env.decode_action(&env.action_from_world(&with_planner_radio(&env, v_cmd)));
            let twice = env.decode_action(
                &env.action_from_world(&with_planner_radio_margin(&env, v_cmd, 2.0)),
            );
            // The same motion and allocation; only the sensing power moves.
            assert_eq!(plain.v_cmd_mps, twice.v_cmd_mps);
            assert_eq!(plain.beta, twice.beta);
            if plain.p_sens_w > 0.01 {
                near += 1;
                let want = (plain.p_sens_w * 2.0 / SENSING_MARGIN).min(p_max);
                assert!(
                    (twice.p_sens_w - want).abs() < 1e-6 * p_max,
                    "{} W at margin 2 against {} W at {SENSING_MARGIN}",
                    twice.p_sens_w,
                    plain.p_sens_w
                );
            } else {
                far += 1;
                assert_eq!(plain.p_sens_w, twice.p_sens_w);
            }
            if env.step(&a).unwrap().terminated {
                break;
            }
        }
        assert!(
            near >= 3 && far > near,
            "{near} steps near a target, {far} away"
        );
        // The planner with that margin completes as the plain one does, every target sensed.
        let world = Preset::EfficientTimePriced.world();
        let s = fly_mission_planner(
            &world,
            crate::Ablation::None,
            ScenarioSet::Test,
            20,
            MissionPlanner::new(10).with_sensing_margin(2.0),
        )
        .unwrap();
        assert_eq!(s.completion_rate, 1.0);
        assert_eq!(s.sensing_satisfaction, Some(1.0));
    }

    #[test]
    fn completes_and_hover_trades_steps_for_ee() {
        let none = fly(Preset::Paper, 0, 20);
        let hover = fly(Preset::Paper, 10, 20);
        for s in [&none, &hover] {
            assert_eq!(s.completion_rate, 1.0);
            assert_eq!(s.rate_satisfaction, Some(1.0));
            assert_eq!(s.sensing_satisfaction, Some(1.0));
        }
        let (s0, s10) = (
            none.mean_steps_completed.unwrap(),
            hover.mean_steps_completed.unwrap(),
        );
        // Three CUs, ten steps each, plus braking: about 30 more steps.
        assert!(s10 > s0 + 20.0 && s10 < s0 + 40.0, "{s0} → {s10}");
        let (e0, e10) = (
            none.mean_ee_completed_mbit_per_j.unwrap(),
            hover.mean_ee_completed_mbit_per_j.unwrap(),
        );
        assert!(e10 > e0 + 0.1, "{e0} → {e10}");
        // The spec's world frame and the tracked frame fly the same missions, and so does
        // `efficient_radio` (the planner sets powers through the world's scales).
        let guided = fly(Preset::Guided, 0, 20);
        assert_eq!(guided.mean_steps_completed, none.mean_steps_completed);
        let split = fly(Preset::EfficientRadio, 0, 20);
        assert_eq!(split.mean_steps_completed, none.mean_steps_completed);
        assert_eq!(split.sensing_satisfaction, Some(1.0));
        let ee = split.mean_ee_completed_mbit_per_j.unwrap();
        // Its 5 mW sensing floor costs under 1 %; its sharper allocation (κ_β = 10) gains.
        assert!(ee > 0.99 * e0 && ee < 1.05 * e0, "{e0} vs {ee}");
    }

    #[test]
    fn a_faster_cruise_spends_the_saved_steps_hovering_above_the_v_eco_frontier() {
        let world = Preset::EfficientLeanSensing.world();
        let fly_at = |hover: u32, cruise: Option<f64>| {
            let p = match cruise {
                Some(v) => MissionPlanner::new(hover).with_cruise_speed(v),
                None => MissionPlanner::new(hover),
            };
            let s = fly_mission_planner(&world, crate::Ablation::None, ScenarioSet::Test, 50, p)
                .unwrap();
            assert_eq!(s.completion_rate, 1.0, "{cruise:?} hover {hover}");
            assert_eq!(s.sensing_satisfaction, Some(1.0));
            (
                s.mean_steps_completed.unwrap(),
                s.mean_ee_completed_mbit_per_j.unwrap(),
            )
        };
        // V_eco is the default: the same missions as `fly_planner`.
        let v_eco = UavIsacEnv::new(world.clone(), crate::Ablation::None)
            .unwrap()
            .derived()
            .v_eco;
        assert_eq!(fly_at(10, None), fly_at(10, Some(v_eco)));
        let (s5, e5) = fly_at(5, None);
        let (s10, e10) = fly_at(10, None);
        let (s, e) = fly_at(10, Some(31.0));
        // Fewer steps than the V_eco planner with the same hover, more than with hover 5,
        // and above the straight line between those two frontier points.
        assert!(s < s10 && s > s5, "{s5} < {s} < {s10}");
        let frontier = e5 + (e10 - e5) * (s - s5) / (s10 - s5);
        assert!(
            e > frontier + 0.01,
            "{e} at {s} steps vs the frontier's {frontier}"
        );
    }

    #[test]
    fn the_ee_speed_law_crawls_over_a_cu_and_races_where_the_channel_is_poor() {
        let mut env = UavIsacEnv::new(Preset::Paper.world(), crate::Ablation::None).unwrap();
        env.reset_with(
            crate::Scenario::from_set(
                ScenarioSet::Test,
                0,
                &env.config().area.clone(),
                &env.config().scenario.clone(),
            ),
            Task::final_for(env.config()),
        )
        .unwrap();
        let h = env.config().area.altitude_min_m;
        let cu = env.scenario().node_xy(0);
        let eta = 0.7e6;
        // Straight over a CU the law would stop (the floor is what lets it leave).
        assert!(ee_priced_speed(&env, [cu[0], cu[1], h], eta) < 1e-6);
        // It speeds up monotonically away from the CU (along a line that stays nearest it).
        let far = (0..NUM_CUS)
            .map(|m| env.scenario().node_xy(m))
            .collect::<Vec<_>>();
        let mut last = 0.0;
        for r in [10.0, 30.0, 60.0] {
            let q = [cu[0] + r / 2f64.sqrt(), cu[1] + r / 2f64.sqrt(), h];
            let nearest = far.iter().enumerate().min_by(|a, b| {
                let d = |p: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
                d(a.1).total_cmp(&d(b.1))
            });
            assert_eq!(nearest.unwrap().0, 0, "CU 0 stays the nearest at {r} m");
            let v = ee_priced_speed(&env, q, eta);
            assert!(v > last, "{v} m/s at {r} m after {last}");
            last = v;
        }
        // A higher price on time (a lower η) races harder everywhere.
        let q = [cu[0] + 40.0, cu[1], h];
        assert!(ee_priced_speed(&env, q, 0.5e6) > ee_priced_speed(&env, q, 0.9e6));
    }

    #[test]
    fn the_ee_speed_law_lies_above_the_constant_cruise_planners() {
        let world = Preset::EfficientLeanSensing.world();
        let fly_with = |p: MissionPlanner| {
            let s = fly_mission_planner(&world, crate::Ablation::None, ScenarioSet::Test, 50, p)
                .unwrap();
            assert_eq!(s.completion_rate, 1.0);
            assert_eq!(s.sensing_satisfaction, Some(1.0));
            (
                s.mean_steps_completed.unwrap(),
                s.mean_ee_completed_mbit_per_j.unwrap(),
            )
        };
        let law = MissionPlanner::new(9)
            .with_cruise_speed(34.0)
            .with_ee_speed_law(0.7e6, 4.0);
        assert_eq!(
            law.settings().ee_speed_law,
            Some(EeSpeedLaw {
                ee_price_bit_per_j: 0.7e6,
                floor_mps: 4.0
            })
        );
        let (s, e) = fly_with(law);
        // The V_eco frontier around it, and the 31 m/s cruise planner (+0.01 over it).
        let (s5, e5) = fly_with(MissionPlanner::new(5));
        let (s10, e10) = fly_with(MissionPlanner::new(10));
        assert!(s > s5 && s < s10, "{s5} < {s} < {s10}");
        let frontier = e5 + (e10 - e5) * (s - s5) / (s10 - s5);
        let (c10, e10c) = fly_with(MissionPlanner::new(10).with_cruise_speed(31.0));
        let (c14, e14c) = fly_with(MissionPlanner::new(14).with_cruise_speed(31.0));
        assert!(s > c10 && s < c14, "{c10} < {s} < {c14}");
        let cruise = e10c + (e14c - e10c) * (s - c10) / (c14 - c10);
        assert!(
            e > frontier + 0.015 && e > cruise + 0.005,
            "{e} at {s} steps vs the V_eco frontier's {frontier} and the 31 m/s planner's {cruise}"
        );
    }

    #[test]
    fn a_planner_reports_the_settings_it_was_built_from() {
        let plain = PlannerSettings::new(7);
        assert_eq!(plain.planner().settings(), plain);
        assert_eq!(MissionPlanner::new(7).settings(), plain);
        let all = PlannerSettings {
            hover_steps: 9,
            cruise_mps: Some(31.0),
            sensing_margin: 2.0,
            ee_speed_law: Some(EeSpeedLaw {
                ee_price_bit_per_j: 0.7e6,
                floor_mps: 4.0,
            }),
            target_radius_share: Some(0.9),
            sensing_lead_m: 10.0,
        };
        let p = all.planner();
        assert_eq!(p.settings(), all);
        let got = p.settings();
        assert_eq!(
            (got.hover_steps, got.cruise_mps, got.sensing_margin),
            (9, Some(31.0), 2.0)
        );
        assert_eq!(
            (got.target_radius_share, got.sensing_lead_m),
            (Some(0.9), 10.0)
        );
    }

    #[test]
    fn a_sensing_lead_switches_the_power_on_before_the_sphere_at_the_d_th_power() {
        let cfg = Preset::EfficientTimePriced.world();
        let mut env = UavIsacEnv::new(cfg.clone(), crate::Ablation::None).unwrap();
        let sc = Scenario::from_set(ScenarioSet::Test, 5, &cfg.area, &cfg.scenario);
        env.reset_with(sc, Task::final_for(&cfg)).unwrap();
        let mut planner = MissionPlanner::new(9)
            .with_cruise_speed(31.0)
            .with_target_waypoints(0.9)
            .with_sensing_margin(2.0)
            .with_sensing_lead(10.0);
        assert_eq!(planner.settings().sensing_lead_m, 10.0);
        let (mut lead_only, mut inside) = (Vec::new(), Vec::new());
        loop {
            let a = planner.act(&env);
            let v_cmd = env.decode_action(&a).v_cmd_mps;
            let radio = |lead| {
                env.decode_action(
                    &env.action_from_world(&with_planner_radio_lead(&env, v_cmd, 2.0, lead)),
                )
            };
            let (plain, led) = (radio(0.0), radio(10.0));
            // What the planner flies is the lead's radio.
            assert_eq!(env.decode_action(&a).p_sens_w, led.p_sens_w);
            assert_eq!(plain.beta, led.beta);
            if plain.p_sens_w > 0.01 {
                assert_eq!(plain.p_sens_w, led.p_sens_w);
                inside.push(plain.p_sens_w);
            } else if led.p_sens_w > 0.01 {
                lead_only.push(led.p_sens_w);
            }
            if env.step(&a).unwrap().terminated {
                break;
            }
        }
        // At least a step before each of the three spheres, each at the power that meets Γ at
        // d_th (times the margin): no less than anywhere inside, where ε ∝ d⁴ needs less.
        assert!(lead_only.len() >= 3, "{lead_only:?}");
        let w = lead_only[0];
        for &p in &lead_only {
            assert!((p - w).abs() < 1e-9 * w, "{lead_only:?}");
        }
        assert!(inside.iter().all(|&p| p <= w + 1e-9), "{w} vs {inside:?}");
    }

    #[test]
    fn target_waypoints_meet_every_target_on_a_shorter_way_at_a_higher_ee() {
        let world = Preset::EfficientTimePriced.world();
        let mut env = UavIsacEnv::new(world.clone(), crate::Ablation::None).unwrap();
        let task = Task::final_for(&world);
        let (mut plain_len, mut cut_len) = (0.0, 0.0);
        for i in 0..20 {
            for cut in [false, true] {
                let mut p = MissionPlanner::new(9).with_cruise_speed(31.0);
                if cut {
                    p = p.with_target_waypoints(0.9);
                    assert_eq!(p.settings().target_radius_share, Some(0.9));
                }
                env.reset_with(
                    crate::Scenario::from_set(ScenarioSet::Test, i, &world.area, &world.scenario),
                    task,
                )
                .unwrap();
                let mut len = 0.0;
                loop {
                    let before = env.state().position_m;
                    let step = env.step(&p.act(&env)).unwrap();
                    let after = env.state().position_m;
                    len += (after[0] - before[0]).hypot(after[1] - before[1]);
                    // Every target arrival meets Γ (the sensing power follows the distance).
                    for a in step.arrivals.as_slice().iter().filter(|a| !a.is_cu()) {
                        assert!(a.met, "scenario {i}: {a:?}");
                    }
                    if step.terminated {
                        assert_eq!(step.outcome, crate::Outcome::Success, "scenario {i}");
                        break;
                    }
                }
                if cut {
                    cut_len += len;
                } else {
                    plain_len += len;
                }
            }
        }
        // 36.6 km against 38.0 km when written: about 23 m a target.
        assert!(
            cut_len < plain_len - 15.0 * 60.0,
            "{cut_len} m against {plain_len} m"
        );
        // Less energy for about the same bits and steps: a higher EE (+0.014 Mbit/J on 200
        // validation scenarios with the EE-priced speed).
        let ee = |p: MissionPlanner| {
            fly_mission_planner(&world, crate::Ablation::None, ScenarioSet::Test, 20, p)
                .unwrap()
                .mean_ee_completed_mbit_per_j
                .unwrap()
        };
        let plain = MissionPlanner::new(9).with_cruise_speed(31.0);
        let (e_plain, e_cut) = (ee(plain.clone()), ee(plain.with_target_waypoints(0.9)));
        assert!(e_cut > e_plain + 0.005, "{e_cut} against {e_plain}");
    }

    #[test]
    fn target_waypoints_lie_in_the_disc_and_on_the_way_when_it_crosses_it() {
        let world = Preset::Paper.world();
        let mut env = UavIsacEnv::new(world.clone(), crate::Ablation::None).unwrap();
        env.reset_with(
            crate::Scenario::from_set(ScenarioSet::Test, 0, &world.area, &world.scenario),
            Task::final_for(&world),
        )
        .unwrap();
        let h = world.area.altitude_min_m;
        let d_th = env.task().d_th_m;
        let r = 0.9 * (d_th * d_th - h * h).sqrt();
        let j = NUM_CUS;
        let t = env.scenario().node_xy(j);
        let b = env.scenario().node_xy(0);
        // From far away: on the disc's rim, on the side facing the way to the next node.
        let q = [t[0] - 300.0, t[1] - 300.0, h];
        let w = target_waypoint(&env, q, j, Some(0), 0.9);
        assert!(((w[0] - t[0]).hypot(w[1] - t[1]) - r).abs() < 1e-9);
        // A way that crosses the disc: the waypoint is that way's point nearest the target.
        let u = {
            let (dx, dy) = (b[0] - t[0], b[1] - t[1]);
            let n = dx.hypot(dy);
            [dx / n, dy / n]
        };
        let q = [
            t[0] - 200.0 * u[0] + 5.0 * u[1],
            t[1] - 200.0 * u[1] - 5.0 * u[0],
            h,
        ];
        let w = target_waypoint(&env, q, j, Some(0), 0.9);
        let off = (w[0] - t[0]).hypot(w[1] - t[1]);
        assert!(off <= 5.0 + 1e-9 && off < r, "{off}");
        // on the way q → b, and nearer the target than its other points nearby
        let cross = (w[0] - q[0]) * (b[1] - q[1]) - (w[1] - q[1]) * (b[0] - q[0]);
        assert!(
            cross.abs() < 1e-6 * (b[0] - q[0]).hypot(b[1] - q[1]),
            "{cross}"
        );
        for e in [-1.0, 1.0] {
            let (dx, dy) = (b[0] - q[0], b[1] - q[1]);
            let n = dx.hypot(dy);
            let p = [w[0] + e * dx / n, w[1] + e * dy / n];
            assert!((p[0] - t[0]).hypot(p[1] - t[1]) > off);
        }
        // The last node: the nearest point of the disc.
        let q = [t[0] + 100.0, t[1], h];
        let w = target_waypoint(&env, q, j, None, 0.9);
        assert!((w[0] - (t[0] + r)).abs() < 1e-9 && (w[1] - t[1]).abs() < 1e-9);
    }
}
