//! Non-learned reference policies on the world model: the yardsticks a learner must beat
//! (and the probes of what the reward pays for). Pure functions of the environment state.
//! They think in world axes and return actions as the environment reads them
//! ([`UavIsacEnv::action_from_world`]), so they fly the same way under every preset.

use crate::config::{NUM_CUS, NUM_NODES};
use crate::env::{Action, UavIsacEnv};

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
