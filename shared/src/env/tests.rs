//! Hand-worked cases, one constructed action sequence per outcome, and property tests.

use super::*;
use crate::config::{Interference, Preset};
use proptest::prelude::*;

/// A fixed layout for hand computations: start (500, 500, 100).
fn hand_scenario() -> Scenario {
    Scenario {
        cus: [[500.0, 600.0], [700.0, 500.0], [200.0, 200.0]],
        targets: [[800.0, 800.0], [300.0, 700.0], [900.0, 100.0]],
        start: [500.0, 500.0, 100.0],
    }
}

fn env_with(task: Task) -> UavIsacEnv {
    let mut env = UavIsacEnv::new(WorldConfig::default(), Ablation::None).unwrap();
    env.reset_with(hand_scenario(), task).unwrap();
    env
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

#[test]
fn hover_with_all_power_to_communication() {
    // a = (0, 0, 0, 1, 0, 0, 0): hover, ω = 1 (P_comm = 5 W, P_sens = 0), β = (1/3, 1/3, 1/3).
    // q stays (500, 500, 100); P_total = 80 + 0 + 5 + 10 = 95 W.
    // CU0 (500, 600): r = 100, d = 141.421 m, θ = 45°,
    //   P_LoS = 1/(1 + 9.61 e^{−0.16·35.39}) = 0.96769, FSPL = 81.4727 dB,
    //   g0 = 1/(P·10^8.24727 + (1−P)·10^10.14727) = 1.60127e-9
    // CU1 (700, 500): d = 223.607, θ = 26.565°, g1 = 7.17712e-11
    // CU2 (200, 200): d = 435.890, θ = 13.263°, g2 = 8.87814e-12
    // p = 5/3 W each. SINR0 = p g0 / (p g1 + p g2 + 1e-11) = 18.47987 → R0 = 10e6·log2(19.47987) = 42.8391 Mbps
    //   SINR1 = 0.0444089 → R1 = 0.626866 Mbps; SINR2 = 0.00528763 → R2 = 0.0760834 Mbps
    // k* = target 1 (300, 700) at 300 m (targets at 435.9 and 574.5 m); ε = ∞ (no sensing power)
    // nav = 0 (no motion); ee = 43.5420e6 / 95 / 2e6 = 0.229169; spd = 1 − 24.694/40 = 0.382642
    // pen_rate = ((25 − 0)/25 + (25 − 0.627)/25 + (25 − 0.076)/25)/3 = 0.657294 (R0 ≥ R_min adds 0)
    // pen_sens = 1 (ε infinite); r = 20·0.229169 + 50·0.382642 − 5·(0.657294 + 1) = 15.429010
    let mut env = env_with(Task::default());
    let s = env.step(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(s.position_m, [500.0, 500.0, 100.0]);
    assert_eq!(s.p_total_w, 95.0);
    assert_eq!(s.energy_j, 95.0);
    let want = [
        42_839_118.275_244_39,
        626_865.927_362_232_2,
        76_083.404_360_874_26,
    ];
    for (m, &w) in want.iter().enumerate() {
        assert!(rel(s.rates_bps[m], w) < 1e-9, "R{m} = {}", s.rates_bps[m]);
    }
    assert_eq!(s.tracked, Some(1));
    assert!(s.eps_sens.iter().all(|e| e.is_infinite()));
    let r = s.reward;
    assert_eq!(r.nav, 0.0);
    assert!(rel(r.ee, 0.229_168_776_878_776_3) < 1e-9);
    assert!(rel(r.spd, 0.382_642_081_001_391_85) < 1e-9);
    assert!(rel(r.pen_rate, 0.657_294_008_910_358_6) < 1e-9);
    assert_eq!(r.pen_sens, 1.0);
    assert_eq!(r.visit, 0.0);
    assert_eq!(r.term, 0.0);
    assert!(rel(r.total, 15.429_009_543_093_327) < 1e-9, "{}", r.total);
    assert_eq!(s.outcome, Outcome::Running);
    // Observation: Rem_T = 1 − 1/800; θ0/90 = 0.5; d0/(√2·1000) = 0.1
    assert!((s.obs[21] - (1.0 - 1.0 / 800.0) as f32).abs() < 1e-7);
    assert!((s.obs[12] - 0.5).abs() < 1e-6);
    assert!((s.obs[6] - 0.1).abs() < 1e-6);
}

#[test]
fn moving_step_with_motion_filter() {
    // a = (0.5, 1, −0.4, 0.2, 1, −1, 0.3):
    //   v_cmd = (20, 40, −8) → horizontal norm 44.72 > 40, scaled to (17.889, 35.777, −8)
    //   Δv norm = 40.79 > a_max δt = 5 → v = Δv · 5/40.79 = (2.19265, 4.38529, −0.98058)
    //   q = (502.1926, 504.3853, 99.0194); ‖v_xy‖ = 4.90290
    //   P_total = 80 + κ·4.9029³ + 0 + 15 = 95.31306 W
    //   ω = 0.6: P_comm = 3 W, P_sens = 2 W; β = softmax(3, −3, 0.9) = (0.888940, 0.002203, 0.108856)
    //   rates (85.6327, 0.00139, 0.00810) Mbps; k* = target 1, ε = 3.48921e12
    //   nav = (300 − d_next)/40 = 0.093893; pen_sens = clip(log10(348.92)/2) = 1
    //   r = 2·0.093893 + 20·0.449268 + 50·0.505215 − 5·(0.666540 + 1) = 26.101178
    let mut env = env_with(Task::default());
    let s = env.step(&[0.5, 1.0, -0.4, 0.2, 1.0, -1.0, 0.3]).unwrap();
    let q = [
        502.192_645_048_267_6,
        504.385_290_096_535_13,
        99.019_419_324_309_08,
    ];
    for (got, want) in s.position_m.iter().zip(&q) {
        assert!((got - want).abs() < 1e-9);
    }
    assert!(rel(s.p_total_w, 95.313_060_987_957_21) < 1e-12);
    assert!(rel(s.rates_bps[0], 85_632_724.442_120_9) < 1e-9);
    assert!(rel(s.eps_sens[1], 3_489_207_619_351.983) < 1e-9);
    assert!(rel(s.reward.nav, 0.093_893_141_199_767_17) < 1e-9);
    assert!(rel(s.reward.ee, 0.449_267_975_857_142_95) < 1e-9);
    assert!(rel(s.reward.spd, 0.505_214_665_462_756_8) < 1e-9);
    assert!(rel(s.reward.pen_rate, 0.666_540_166_353_399_7) < 1e-9);
    assert_eq!(s.reward.pen_sens, 1.0);
    assert!(
        rel(s.reward.total, 26.101_178_240_913_235) < 1e-9,
        "{}",
        s.reward.total
    );
    let dec = env.decode_action(&[0.5, 1.0, -0.4, 0.2, 1.0, -1.0, 0.3]);
    assert!((dec.beta[0] - 0.888_940_107_302_954_6).abs() < 1e-12);
}

#[test]
fn altitude_clamp_corrects_vertical_velocity() {
    // Descend at full rate from 100 m: after 10 steps of a_max = 5 m/s² the UAV would pass
    // 50 m; the clamp holds it at H_min and v_z becomes the real motion.
    let mut env = env_with(Task::default());
    let mut last = None;
    for _ in 0..30 {
        last = Some(env.step(&[0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0]).unwrap());
    }
    let s = last.unwrap();
    assert_eq!(s.position_m[2], 50.0);
    assert_eq!(s.velocity_mps[2], 0.0);
    // Climbing costs κ_z·v_z: one step of +5 m/s from rest adds 60 W.
    let mut env = env_with(Task::default());
    let s = env.step(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(s.velocity_mps[2], 5.0);
    assert!((s.p_total_w - 155.0).abs() < 1e-12);
}

use crate::planner::greedy_nearest_action as scripted_action;

#[test]
fn success_by_a_scripted_sequence() {
    let mut env = env_with(Task::default());
    let mut s = None;
    for _ in 0..800 {
        let a = scripted_action(&env);
        let r = env.step(&a).unwrap();
        let done = r.terminated;
        s = Some(r);
        if done {
            break;
        }
    }
    let s = s.unwrap();
    assert_eq!(
        s.outcome,
        Outcome::Success,
        "served {:?} at t = {}",
        s.served,
        s.t
    );
    assert!(s.served.iter().all(|&b| b));
    // term = r_done + λ_term · mean η̂ over the episode, which lies in [0, 1]
    assert!(s.reward.term >= 500.0 && s.reward.term <= 800.0);
    assert!(
        env.step(&[0.0; 7]).is_err(),
        "stepping after the end is an error"
    );
}

#[test]
fn out_of_area_by_flying_east() {
    let mut env = env_with(Task::default());
    for i in 0..200 {
        let s = env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        if s.terminated {
            assert_eq!(s.outcome, Outcome::OutOfArea);
            assert!(s.position_m[0] > 1000.0);
            assert_eq!(s.reward.term, -300.0);
            assert!(i > 10);
            return;
        }
    }
    panic!("never left the area");
}

#[test]
fn energy_by_a_small_budget() {
    // 95 W per hover step: a 1000 J budget is exceeded at step 11 (11 · 95 = 1045 J).
    let task = Task {
        enforce_energy: true,
        e_max_j: 1000.0,
        ..Task::default()
    };
    let mut env = env_with(task);
    for i in 1..=20u32 {
        let s = env.step(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
        if s.terminated {
            assert_eq!(s.outcome, Outcome::Energy);
            assert_eq!(i, 11);
            assert_eq!(s.reward.term, -80.0 * 6.0);
            return;
        }
    }
    panic!("energy budget never ended the episode");
}

#[test]
fn timeout_by_hovering() {
    let mut env = env_with(Task::default());
    for i in 1..=800u32 {
        let s = env.step(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        if i < 800 {
            assert_eq!(s.outcome, Outcome::Running);
        } else {
            assert_eq!(s.outcome, Outcome::Timeout);
            assert_eq!(s.reward.term, -480.0);
            assert_eq!(s.obs[21], 0.0);
        }
    }
}

#[test]
fn arrival_is_recorded_once_and_unmet_requirement_does_not_serve() {
    // Fly to CU0 (100 m north) with all power on sensing: the CU rate is 0, so the
    // arrival is recorded as not met and the node stays unserved.
    let mut env = env_with(Task::default());
    let mut arrivals = vec![];
    for _ in 0..40 {
        let st = env.state().position_m;
        let dy = (600.0 - st[1]).clamp(-10.0, 10.0) / 40.0;
        let s = env.step(&[0.0, dy, -1.0, -1.0, 0.0, 0.0, 0.0]).unwrap();
        arrivals.extend(s.arrivals.as_slice().iter().copied());
    }
    let cu0: Vec<_> = arrivals.iter().filter(|a| a.node == 0).collect();
    assert_eq!(cu0.len(), 1, "{arrivals:?}");
    assert!(!cu0[0].met);
    assert_eq!(cu0[0].value, Some(0.0));
    assert!(!env.state().served[0]);
}

#[test]
fn ablations_zero_one_weight() {
    let a = [0.5, 1.0, -0.4, 0.2, 1.0, -1.0, 0.3];
    let base = env_with(Task::default()).step(&a).unwrap().reward;
    for (abl, delta) in [
        (Ablation::NoNav, 2.0 * base.nav),
        (Ablation::NoEe, 20.0 * base.ee),
        (Ablation::NoRate, -5.0 * base.pen_rate),
        (Ablation::NoSens, -5.0 * base.pen_sens),
    ] {
        let mut env = env_with(Task::default());
        env.set_ablation(abl);
        let r = env.step(&a).unwrap().reward;
        assert!((base.total - r.total - delta).abs() < 1e-9, "{abl:?}");
        assert_eq!(r.nav, base.nav, "parts are reported before weighting");
    }
}

#[test]
fn broadcast_interference_changes_only_sinr() {
    let mut cfg = WorldConfig::default();
    cfg.channel.interference = Interference::Broadcast;
    let mut env = UavIsacEnv::new(cfg, Ablation::None).unwrap();
    env.reset_with(hand_scenario(), Task::default()).unwrap();
    let s = env.step(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    // broadcast: SINR0 = p g0 / (g0 · 2p + σ²) < 1/2 → R0 < 10e6·log2(1.5)
    assert!(s.rates_bps[0] < 10e6 * 1.5f64.log2());
    assert_eq!(s.p_total_w, 95.0);
}

fn action_strategy() -> impl Strategy<Value = Action> {
    prop::array::uniform7(-1.0f64..=1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn invariants_hold_along_random_trajectories(
        seed in any::<u64>(),
        actions in prop::collection::vec(action_strategy(), 1..300),
    ) {
        let cfg = WorldConfig::default();
        let bounds = observation_bounds(&cfg);
        let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
        env.reset(seed);
        let mut v_prev = [0.0; 3];
        for a in &actions {
            let dec = env.decode_action(a);
            prop_assert!((dec.beta.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            prop_assert!(dec.beta.iter().all(|&b| (0.0..=1.0).contains(&b)));
            prop_assert!((dec.p_comm_w + dec.p_sens_w - cfg.power.p_max_w).abs() < 1e-12);
            let s = env.step(a).unwrap();
            let v = s.velocity_mps;
            // The motion filter bounds ‖v_{t+1} − v_t‖ by a_max δt. The altitude clamp that
            // follows (spec §3.3) may then stop vertical motion at once, as the ground or
            // ceiling would: the 3-D bound is checked on unclamped steps, the horizontal
            // one always.
            let dv_xy = ((v[0]-v_prev[0]).powi(2) + (v[1]-v_prev[1]).powi(2)).sqrt();
            let dv = (dv_xy.powi(2) + (v[2]-v_prev[2]).powi(2)).sqrt();
            let a_dt = cfg.kinematics.a_max_mps2 * cfg.kinematics.dt_s;
            prop_assert!(dv_xy <= a_dt + 1e-9, "dv_xy = {}", dv_xy);
            let z = s.position_m[2];
            if z > 50.0 && z < 150.0 {
                prop_assert!(dv <= a_dt + 1e-9, "dv = {}", dv);
            }
            prop_assert!((v[0]*v[0] + v[1]*v[1]).sqrt() <= cfg.kinematics.v_max_mps + 1e-9);
            prop_assert!(v[2].abs() <= cfg.kinematics.v_z_max_mps + 1e-9);
            prop_assert!((50.0..=150.0).contains(&s.position_m[2]));
            for (i, (&o, &(lo, hi))) in s.obs.iter().zip(bounds.iter()).enumerate() {
                prop_assert!(o.is_finite() && o >= lo - 1e-6 && o <= hi + 1e-6, "obs[{}] = {} not in [{}, {}]", i, o, lo, hi);
            }
            let r = s.reward;
            prop_assert!((-1.0..=1.0).contains(&r.nav));
            prop_assert!((0.0..=6.0).contains(&r.visit));
            prop_assert!((0.0..=1.0).contains(&r.ee));
            let v_eco = env.derived().v_eco;
            prop_assert!(r.spd >= 1.0 - v_eco.max(40.0 - v_eco) / 40.0 - 1e-12 && r.spd <= 1.0);
            prop_assert!((0.0..=1.0).contains(&r.pen_rate));
            prop_assert!((0.0..=1.0).contains(&r.pen_sens));
            prop_assert!(r.total.is_finite() && s.p_total_w.is_finite() && s.energy_j.is_finite());
            prop_assert!(s.rates_bps.iter().all(|x| x.is_finite() && *x >= 0.0));
            v_prev = v;
            if s.terminated { break; }
        }
    }

    #[test]
    fn identical_seeds_give_identical_trajectories(
        seed in any::<u64>(),
        actions in prop::collection::vec(action_strategy(), 1..100),
    ) {
        let mut a = UavIsacEnv::new(WorldConfig::default(), Ablation::None).unwrap();
        let mut b = UavIsacEnv::new(WorldConfig::default(), Ablation::None).unwrap();
        prop_assert_eq!(a.reset(seed), b.reset(seed));
        for act in &actions {
            let (sa, sb) = (a.step(act).unwrap(), b.step(act).unwrap());
            prop_assert_eq!(sa, sb);
            if sa.terminated { break; }
        }
    }
}

#[test]
fn finish_preset_shifts_speed_and_ee_terms_by_their_weights() {
    // Same step under `paper` and `finish`: parts identical, total lower by λ_spd + λ_EE = 70.
    let a = [0.5, 1.0, -0.4, 0.2, 1.0, -1.0, 0.3];
    let paper = env_with(Task::default()).step(&a).unwrap();
    let mut env = UavIsacEnv::new(Preset::Finish.world(), Ablation::None).unwrap();
    env.reset_with(hand_scenario(), Task::default()).unwrap();
    let finish = env.step(&a).unwrap();
    assert_eq!(finish.reward.spd, paper.reward.spd);
    assert_eq!(finish.reward.ee, paper.reward.ee);
    assert!((paper.reward.total - finish.reward.total - 70.0).abs() < 1e-9);
    assert_eq!(finish.obs, paper.obs);
}

#[test]
fn efficient_preset_prices_energy_in_the_total_and_keeps_the_reported_ee_part() {
    // Same step under `guided` and `efficient` (same frame, same λ_nav): the parts are equal
    // and the totals differ exactly by the EE term's two forms.
    let a = [0.5, 1.0, -0.4, 0.2, 1.0, -1.0, 0.3];
    let step = |preset: Preset| {
        let mut env = UavIsacEnv::new(preset.world(), Ablation::None).unwrap();
        env.reset_with(hand_scenario(), Task::default()).unwrap();
        env.step(&a).unwrap()
    };
    let (g, e) = (step(Preset::Guided), step(Preset::Efficient));
    assert_eq!(e.reward.ee, g.reward.ee);
    assert_eq!(e.obs, g.obs);
    let w = Preset::Efficient.world().reward;
    let sum: f64 = e.rates_bps.iter().sum();
    let priced = w.lambda_ee * (sum - 0.9e6 * e.p_total_w) / 1.0e8;
    let normalised = 20.0 * (g.reward.ee - 1.0);
    assert!((e.reward.total - g.reward.total - (priced - normalised)).abs() < 1e-9);
    // A step in transit is below the price: it costs.
    assert!(priced < 0.0, "{priced}");
    // Ablation no_ee removes the priced term too.
    let mut env = UavIsacEnv::new(Preset::Efficient.world(), Ablation::NoEe).unwrap();
    env.reset_with(hand_scenario(), Task::default()).unwrap();
    let no_ee = env.step(&a).unwrap();
    assert!((e.reward.total - no_ee.reward.total - priced).abs() < 1e-9);
}

#[test]
fn logarithmic_sensing_split_spans_its_decades_and_inverts() {
    let env = UavIsacEnv::new(Preset::EfficientRadio.world(), Ablation::None).unwrap();
    let p_sens = |a3: f64| {
        env.decode_action(&[0.0, 0.0, 0.0, a3, 0.0, 0.0, 0.0])
            .p_sens_w
    };
    assert!((p_sens(-1.0) - 5.0).abs() < 1e-12);
    assert!((p_sens(1.0) - 5.0e-3).abs() < 1e-12);
    assert!((p_sens(0.0) - 5.0 * 10f64.powf(-1.5)).abs() < 1e-12);
    for p in [5.0, 1.0, 0.3, 0.01, 0.005] {
        let a3 = env.split_action_for_sensing_power(p);
        assert!((p_sens(a3) - p).abs() < 1e-9 * p.max(1.0), "{p} → {a3}");
    }
    // Below the floor: a3 = +1, the least sensing the scale reaches.
    assert_eq!(env.split_action_for_sensing_power(0.0), 1.0);
    let d = env.decode_action(&[0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0]);
    assert!((d.p_comm_w + d.p_sens_w - 5.0).abs() < 1e-12);
    // The spec's linear split inverts too.
    let paper = UavIsacEnv::new(Preset::Paper.world(), Ablation::None).unwrap();
    assert_eq!(paper.split_action_for_sensing_power(1.25), 0.5);
    assert_eq!(paper.split_action_for_sensing_power(0.0), 1.0);
}

#[test]
fn channel_rank_allocation_reads_a4_as_the_best_channel_cu() {
    // CU order reversed from the hand layout: from (500, 500, 100) CU 2 at (500, 600) is
    // nearest (100 m), then CU 1 (200 m), then CU 0 (≈ 424 m).
    let sc = Scenario {
        cus: [[200.0, 200.0], [700.0, 500.0], [500.0, 600.0]],
        ..hand_scenario()
    };
    let mut env = UavIsacEnv::new(Preset::EfficientRanked.world(), Ablation::None).unwrap();
    env.reset_with(sc, Task::default()).unwrap();
    assert_eq!(env.allocation_rank([0.0; 3]), Some([2, 1, 0]));
    let all_to_best = env.decode_action(&[0.0, 0.0, 0.0, 1.0, 1.0, -1.0, -1.0]);
    assert!(all_to_best.beta[2] > 0.999_999, "{:?}", all_to_best.beta);
    let second = env.decode_action(&[0.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0]);
    assert!(second.beta[1] > 0.999_999, "{:?}", second.beta);
    // A world-order allocation comes back unchanged through action_from_world + decode.
    let mut radio = UavIsacEnv::new(Preset::EfficientRadio.world(), Ablation::None).unwrap();
    radio.reset_with(sc, Task::default()).unwrap();
    let world = [0.3, -0.7, 0.2, 0.1, 0.05, -0.02, 0.04];
    let a = radio.decode_action(&radio.action_from_world(&world));
    let b = env.decode_action(&env.action_from_world(&world));
    for m in 0..NUM_CUS {
        assert!(
            (a.beta[m] - b.beta[m]).abs() < 1e-12,
            "{:?} vs {:?}",
            a.beta,
            b.beta
        );
    }
    // Every other preset keeps the spec's order.
    assert_eq!(radio.allocation_rank([0.0; 3]), None);
}

#[test]
fn next_rank_allocation_reads_a4_as_the_best_channel_cu_where_the_step_ends() {
    // At rest 2 m left of the midpoint between CU0 (400, 500) and CU1 (600, 500): CU0 has the
    // better channel at q_t; full speed along +x moves the UAV a_max · dt = 5 m, past the
    // midpoint, where CU1's channel is the better one and the rates are computed.
    let sc = Scenario {
        cus: [[400.0, 500.0], [600.0, 500.0], [100.0, 100.0]],
        start: [498.0, 500.0, 100.0],
        ..hand_scenario()
    };
    let east = [40.0, 0.0, 0.0];
    let mut now = UavIsacEnv::new(Preset::EfficientTimePriced.world(), Ablation::None).unwrap();
    now.reset_with(sc, Task::default()).unwrap();
    let mut next =
        UavIsacEnv::new(Preset::EfficientTimePricedNext.world(), Ablation::None).unwrap();
    next.reset_with(sc, Task::default()).unwrap();
    assert_eq!(now.allocation_rank(east), Some([0, 1, 2]));
    assert_eq!(next.allocation_rank(east), Some([1, 0, 2]));
    // At rest the UAV stays on CU0's side: the same rank either way.
    assert_eq!(next.allocation_rank([0.0; 3]), Some([0, 1, 2]));
    // The planner's world-axes "all to CU1" (the best where the step ends) is a4 = 1 here,
    // the second slot under the rank at q_t.
    let world = [1.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0];
    let a_next = next.action_from_world(&world);
    let a_now = now.action_from_world(&world);
    assert_eq!(&a_next[4..], &[1.0, -1.0, -1.0]);
    assert_eq!(&a_now[4..], &[-1.0, 1.0, -1.0]);
    for env in [&now, &next] {
        let d = env.decode_action(&env.action_from_world(&world));
        assert!(d.beta[1] > 0.999_999, "{:?}", d.beta);
    }
    // The constant "all to a4" with the same motion: the rate goes to CU1 under the rank at
    // q_{t+1}, to CU0 (now the worse channel) under the rank at q_t.
    let mut constant = a_next;
    constant[4..].copy_from_slice(&[1.0, -1.0, -1.0]);
    let r_next = next.step(&constant).unwrap();
    let mut constant_now = a_now;
    constant_now[4..].copy_from_slice(&[1.0, -1.0, -1.0]);
    let r_now = now.step(&constant_now).unwrap();
    assert_eq!(r_next.position_m, r_now.position_m);
    assert!(r_next.position_m[0] > 500.0, "{:?}", r_next.position_m);
    assert!(
        r_next.rates_bps[1] > r_next.rates_bps[0],
        "{:?}",
        r_next.rates_bps
    );
    assert!(
        r_now.rates_bps[0] > r_now.rates_bps[1],
        "{:?}",
        r_now.rates_bps
    );
    assert!(r_next.rates_bps[1] > r_now.rates_bps[0]);
}

#[test]
fn tracked_node_observation_points_at_the_nearest_unserved_node() {
    // From (500, 500, 100) the nearest node in 3-D is CU0 at (500, 600): offset (0, 0.1), kind +1.
    let mut env = UavIsacEnv::new(Preset::FinishTracked.world(), Ablation::None).unwrap();
    let obs0 = env.reset_with(hand_scenario(), Task::default()).unwrap();
    assert_eq!(&obs0[12..15], &[0.0, 0.1, 1.0]);
    let s = env.step(&[0.0; 7]).unwrap();
    assert_eq!(&s.obs[12..15], &[0.0, 0.1, 1.0]);
    // everything else is the paper's observation
    let paper = env_with(Task::default()).step(&[0.0; 7]).unwrap();
    assert_eq!(&s.obs[..12], &paper.obs[..12]);
    assert_eq!(&s.obs[15..], &paper.obs[15..]);
}

#[test]
fn guided_frame_reads_forward_as_towards_the_tracked_node() {
    // Tracked node from (500, 500, 100): CU0 at (500, 600), bearing (0, 1). "Forward" (a0 = 1)
    // is +y in world axes, "left" (a1 = 1) is −x; the world-axis planner action comes back
    // unchanged through action_from_world + decode.
    let mut env = UavIsacEnv::new(Preset::Guided.world(), Ablation::None).unwrap();
    let obs0 = env.reset_with(hand_scenario(), Task::default()).unwrap();
    assert_eq!(&obs0[12..15], &[1.0, 0.1, 1.0]);
    assert_eq!(env.frame_bearing(), Some([0.0, 1.0]));
    let fwd = env.decode_action(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(fwd.v_cmd_mps[0].abs() < 1e-12 && (fwd.v_cmd_mps[1] - 40.0).abs() < 1e-12);
    let left = env.decode_action(&[0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!((left.v_cmd_mps[0] + 20.0).abs() < 1e-12 && left.v_cmd_mps[1].abs() < 1e-12);
    let world = [0.3, -0.7, 0.2, 0.1, 0.5, -0.5, 0.0];
    let paper = env_with(Task::default()).decode_action(&world);
    let guided = env.decode_action(&env.action_from_world(&world));
    for i in 0..3 {
        assert!((paper.v_cmd_mps[i] - guided.v_cmd_mps[i]).abs() < 1e-9);
    }
    // After one forward step the velocity is (0, 5) m/s: all forward, none left; the node is
    // now 95 m away horizontally (slot 12 = 0.95, slot 13 = 0.095).
    let s = env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!((s.velocity_mps[1] - 5.0).abs() < 1e-9 && s.velocity_mps[0].abs() < 1e-9);
    assert!((s.obs[3] - 5.0 / 40.0).abs() < 1e-6 && s.obs[4].abs() < 1e-6);
    assert!((s.obs[12] - 0.95).abs() < 1e-6 && (s.obs[13] - 0.095).abs() < 1e-6);
    // Same world, same reward as the world-axis command (0, 1) without the frame.
    let mut world_axes = Preset::Guided.world();
    world_axes.observation = crate::config::ObservationMode::Paper;
    let mut e = UavIsacEnv::new(world_axes, Ablation::None).unwrap();
    e.reset_with(hand_scenario(), Task::default()).unwrap();
    let w = e.step(&[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(s.reward, w.reward);
    assert_eq!(s.position_m, w.position_m);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn channel_rank_order_flies_a_world_order_policy_exactly_as_the_spec_order(
        seed in any::<u64>(),
        actions in prop::collection::vec(action_strategy(), 1..120),
    ) {
        // The same world-order actions through action_from_world: the same rates, reward and
        // path under efficient_ranked as under efficient_radio, whichever CU is best.
        let mut ranked = UavIsacEnv::new(Preset::EfficientRanked.world(), Ablation::None).unwrap();
        let mut users = UavIsacEnv::new(Preset::EfficientRadio.world(), Ablation::None).unwrap();
        ranked.reset(seed);
        users.reset(seed);
        for w in &actions {
            let r = ranked.step(&ranked.action_from_world(w)).unwrap();
            let u = users.step(&users.action_from_world(w)).unwrap();
            for m in 0..NUM_CUS {
                prop_assert!((r.rates_bps[m] - u.rates_bps[m]).abs() <= 1e-6 * u.rates_bps[m].max(1.0));
            }
            prop_assert!((r.reward.total - u.reward.total).abs() < 1e-9);
            prop_assert_eq!(r.position_m, u.position_m);
            if r.terminated { break; }
        }
    }

    #[test]
    fn tracked_observations_stay_in_their_bounds(
        preset in prop::sample::select(vec![Preset::FinishTracked, Preset::Guided, Preset::EfficientHover]),
        seed in any::<u64>(),
        actions in prop::collection::vec(action_strategy(), 1..200),
    ) {
        let cfg = preset.world();
        let bounds = observation_bounds(&cfg);
        let mut env = UavIsacEnv::new(cfg, Ablation::None).unwrap();
        env.reset(seed);
        for a in &actions {
            let s = env.step(a).unwrap();
            for (i, (&o, &(lo, hi))) in s.obs.iter().zip(bounds.iter()).enumerate() {
                prop_assert!(o.is_finite() && o >= lo - 1e-6 && o <= hi + 1e-6, "obs[{}] = {}", i, o);
            }
            if preset != Preset::FinishTracked {
                // the frame is a rotation: the horizontal speed is the world's
                let sp = f64::from(s.obs[3]).hypot(f64::from(s.obs[4])) * 40.0;
                prop_assert!((sp - s.speed_xy_mps).abs() < 1e-3, "{} vs {}", sp, s.speed_xy_mps);
            }
            if s.terminated { break; }
        }
    }
}

/// Every order of the unserved nodes, by brute force: the first node of the shortest
/// horizontal path from `q`.
fn brute_force_tour_first(sc: &Scenario, q: [f64; 3], served: &[bool; NUM_NODES]) -> Option<usize> {
    fn orders(left: Vec<usize>) -> Vec<Vec<usize>> {
        if left.is_empty() {
            return vec![vec![]];
        }
        let mut all = Vec::new();
        for (i, &j) in left.iter().enumerate() {
            let mut rest = left.clone();
            rest.remove(i);
            for mut o in orders(rest) {
                o.insert(0, j);
                all.push(o);
            }
        }
        all
    }
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let left: Vec<usize> = (0..NUM_NODES).filter(|&j| !served[j]).collect();
    let mut best: Option<(f64, usize)> = None;
    for o in orders(left) {
        if o.is_empty() {
            return None;
        }
        let mut len = d([q[0], q[1]], sc.node_xy(o[0]));
        for w in o.windows(2) {
            len += d(sc.node_xy(w[0]), sc.node_xy(w[1]));
        }
        if best.is_none_or(|(b, _)| len < b - 1e-9) {
            best = Some((len, o[0]));
        }
    }
    best.map(|(_, j)| j)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn tour_order_tracks_the_first_node_of_the_shortest_path(
        seed in any::<u64>(),
        served in prop::array::uniform6(any::<bool>()),
        qx in 0.0..1000.0f64,
        qy in 0.0..1000.0f64,
    ) {
        let mut env = UavIsacEnv::new(Preset::EfficientTour.world(), Ablation::None).unwrap();
        env.reset(seed);
        let sc = *env.scenario();
        let q = [qx, qy, 100.0];
        let dist = std::array::from_fn(|j| dist3(q, env.nodes[j]));
        let got = env.tracked_index(q, &dist, &served);
        let want = brute_force_tour_first(&sc, q, &served);
        match (got, want) {
            (Some(g), Some(w)) if g != w => {
                // A tie: both paths equally short.
                let len_from = |first: usize| {
                    let mut s2 = served;
                    s2[first] = true;
                    let n = sc.node_xy(first);
                    let rest = brute_force_len(&sc, [n[0], n[1], 0.0], &s2);
                    (n[0] - qx).hypot(n[1] - qy) + rest
                };
                prop_assert!((len_from(g) - len_from(w)).abs() < 1e-6, "{} vs {}", g, w);
            }
            (g, w) => prop_assert_eq!(g.is_some(), w.is_some()),
        }
    }
}

/// Length of the shortest horizontal path from `q` through the unserved nodes.
fn brute_force_len(sc: &Scenario, q: [f64; 3], served: &[bool; NUM_NODES]) -> f64 {
    match brute_force_tour_first(sc, q, served) {
        None => 0.0,
        Some(j) => {
            let mut s2 = *served;
            s2[j] = true;
            let n = sc.node_xy(j);
            (n[0] - q[0]).hypot(n[1] - q[1]) + brute_force_len(sc, [n[0], n[1], 0.0], &s2)
        }
    }
}

#[test]
fn tour_order_pays_nav_towards_the_tour_node_not_the_nearest() {
    // From the start (500, 500) the nearest node is CU0 (500, 600), but the shortest path
    // through all six begins elsewhere when CU0 lies between two far ends; find a layout
    // where the two differ and check the nav term follows the tour's node.
    let cfg = Preset::EfficientTour.world();
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
    let mut differs = 0;
    for i in 0..200 {
        let sc = Scenario::from_set(ScenarioSet::Test, i, &cfg.area, &cfg.scenario);
        env.reset_with(sc, Task::final_for(&cfg)).unwrap();
        let served = [false; NUM_NODES];
        let q = sc.start;
        let tour = env.tracked_index(q, &env.dist_t, &served).unwrap();
        let nearest = nearest_unserved(&env.dist_t, &served).unwrap();
        if tour == nearest {
            continue;
        }
        differs += 1;
        // Fly one step straight at the tour's node (world frame → the tracked frame).
        let n = sc.node_xy(tour);
        let (dx, dy) = (n[0] - q[0], n[1] - q[1]);
        let r = dx.hypot(dy);
        let a = env.action_from_world(&[dx / r * 0.5, dy / r * 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let d_before = env.dist_t[tour];
        let s = env.step(&a).unwrap();
        let d_after = dist3(s.position_m, env.nodes[tour]);
        let want = ((d_before - d_after) / (cfg.kinematics.v_max_mps * cfg.kinematics.dt_s))
            .clamp(-1.0, 1.0);
        assert!(
            (s.reward.nav - want).abs() < 1e-12,
            "{} vs {want}",
            s.reward.nav
        );
        assert!(s.reward.nav > 0.0);
    }
    assert!(
        differs > 10,
        "only {differs} of 200 layouts start off the nearest node"
    );
}

#[test]
fn service_window_pays_a_served_cus_bits_up_to_the_window_and_shows_its_use() {
    let mut cfg = Preset::EfficientHover.world();
    let window = 3.0e8;
    cfg.reward.cu_window_bit = window;
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
    // Start above CU0 at H_min: served at the first step, then a hover with the whole RF
    // budget for it.
    let mut sc = hand_scenario();
    sc.start = [500.0, 600.0, cfg.area.altitude_min_m];
    env.reset_with(sc, Task::final_for(&cfg)).unwrap();
    let a3 = env.split_action_for_sensing_power(0.0);
    let a = env.action_from_world(&[0.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
    let w = cfg.reward.clone();
    let mut used = 0.0;
    let mut paid_steps = 0;
    for _ in 0..6 {
        let s = env.step(&a).unwrap();
        assert!(s.served[0]);
        let rates: f64 = s.rates_bps.iter().sum();
        let r0 = s.rates_bps[0];
        let paid = (r0 * 1.0).min((window - used).max(0.0)) + (rates - r0);
        used += r0;
        let ee = w.lambda_ee * (paid - w.ee_price_bit_per_j * s.p_total_w) / w.ee_bits_scale_bps;
        let others = w.lambda_nav * s.reward.nav
            + w.lambda_visit * s.reward.visit
            + w.lambda_spd * (s.reward.spd - w.spd_baseline)
            - Task::final_for(&cfg).w_pen * (s.reward.pen_rate + s.reward.pen_sens)
            + s.reward.term;
        assert!(
            (s.reward.total - others - ee).abs() < 1e-9,
            "{} vs {}",
            s.reward.total - others,
            ee
        );
        // At rest in an open window the speed term costs nothing; once the window is used
        // up, a hover is priced as the spec prices it (|0 − V_eco| / V_max).
        let open = used - r0 < window;
        let v_eco = env.derived().v_eco;
        let want_spd = if open {
            1.0
        } else {
            1.0 - v_eco / cfg.kinematics.v_max_mps
        };
        assert!(
            (s.reward.spd - want_spd).abs() < 1e-12,
            "{} vs {want_spd}",
            s.reward.spd
        );
        assert_eq!(
            f64::from(s.obs[15]),
            (0.5 + 0.5 * (used / window).min(1.0)) as f32 as f64
        );
        if paid > rates - r0 {
            paid_steps += 1;
        }
        assert_eq!(env.state().window_bits[0], used);
    }
    // ≈ 145 Mbps: the 300 Mbit window lasts three steps, the rest are unpaid.
    assert_eq!(paid_steps, 3);
    assert_eq!(s_obs_used_up(&mut env, &a), 1.0);
}

fn s_obs_used_up(env: &mut UavIsacEnv, a: &Action) -> f32 {
    env.step(a).unwrap().obs[15]
}

#[test]
fn over_only_speed_form_charges_only_speed_above_v_eco() {
    let mut cfg = Preset::EfficientHover.world();
    cfg.reward.spd_form = SpeedForm::OverOnly;
    let mut env = UavIsacEnv::new(cfg, Ablation::None).unwrap();
    let v_eco = env.derived().v_eco;
    let v_max = env.config().kinematics.v_max_mps;
    env.reset_with(hand_scenario(), Task::default()).unwrap();
    // Accelerate in steps of a_max·δt and read R_spd at each speed.
    for _ in 0..12 {
        let s = env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let want = 1.0 - (s.speed_xy_mps - v_eco).max(0.0) / v_max;
        assert!((s.reward.spd - want).abs() < 1e-12);
        if s.terminated {
            break;
        }
    }
}

#[test]
fn holding_windows_tracks_a_served_cu_until_its_window_is_used_then_the_tour() {
    let mut cfg = Preset::EfficientRankedHover.world();
    assert_eq!(cfg.tracked_order, TrackedOrder::TourHoldingWindows);
    let window = 3.0e8;
    cfg.reward.cu_window_bit = window;
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
    // 10 m east of CU0 at H_min: served at the first step, then held at rest.
    let mut sc = hand_scenario();
    sc.start = [510.0, 600.0, cfg.area.altitude_min_m];
    env.reset_with(sc, Task::final_for(&cfg)).unwrap();
    let served0 = [false; NUM_NODES];
    let tour_first_at_start = env.tracked_index(sc.start, &env.dist_t, &served0).unwrap();
    assert_eq!(
        tour_first_at_start, 0,
        "CU0 is under the UAV, the tour starts there"
    );
    let a3 = env.split_action_for_sensing_power(0.0);
    let rest = [0.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0];
    let mut used = 0.0;
    let mut held_steps = 0;
    for _ in 0..6 {
        let a = env.action_from_world(&rest);
        let s = env.step(&a).unwrap();
        assert!(s.served[0]);
        used += s.rates_bps[0];
        let held = used < window;
        // The frame points at CU0 (west of the UAV) while held, slot 14 says "window".
        let u = env.frame_bearing().unwrap();
        if held {
            held_steps += 1;
            assert_eq!(s.obs[14], 0.5);
            assert!((u[0] + 1.0).abs() < 1e-9 && u[1].abs() < 1e-9, "{u:?}");
        } else {
            let j = env
                .tracked_index(s.position_m, &env.dist_t, &env.state().served)
                .unwrap();
            assert_ne!(j, 0);
            let want = if j < NUM_CUS { 1.0 } else { -1.0 };
            assert_eq!(s.obs[14], want);
        }
    }
    // ≈ 145 Mbps: the 300 Mbit window is used up within the third step.
    assert_eq!(held_steps, 2);

    // Leaving a held CU costs nav: fly east, away from CU0, from inside a fresh window.
    env.reset_with(sc, Task::final_for(&cfg)).unwrap();
    env.step(&env.action_from_world(&rest)).unwrap();
    assert_eq!(env.frame_bearing().map(|u| u[0] < 0.0), Some(true));
    let d_before = env.dist_t[0];
    let away = env.action_from_world(&[1.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
    let s = env.step(&away).unwrap();
    let d_after = env.dist_t[0];
    let want =
        ((d_before - d_after) / (cfg.kinematics.v_max_mps * cfg.kinematics.dt_s)).clamp(-1.0, 1.0);
    assert!(want < 0.0);
    assert!(
        (s.reward.nav - want).abs() < 1e-12,
        "{} vs {want}",
        s.reward.nav
    );
}

#[test]
fn holding_windows_without_a_window_is_a_config_error() {
    let mut cfg = Preset::EfficientRankedHover.world();
    cfg.reward.cu_window_bit = 0.0;
    let err = UavIsacEnv::new(cfg, Ablation::None).unwrap_err();
    assert!(err.to_string().contains("tracked_order"), "{err}");
    assert!(err.to_string().contains("cu_window_bit"), "{err}");
}

/// Two worlds flown side by side from the same scenario and task (one reward term apart).
fn side_by_side(a: WorldConfig, b: WorldConfig, sc: Scenario, task: Task) -> [UavIsacEnv; 2] {
    let mut envs = [
        UavIsacEnv::new(a, Ablation::None).unwrap(),
        UavIsacEnv::new(b, Ablation::None).unwrap(),
    ];
    for env in &mut envs {
        env.reset_with(sc, task).unwrap();
    }
    envs
}

/// One step of each of `envs` on the same world-frame action.
fn step_both(envs: &mut [UavIsacEnv; 2], world: &Action) -> [StepResult; 2] {
    envs.each_mut().map(|env| {
        let a = env.action_from_world(world);
        env.step(&a).unwrap()
    })
}

#[test]
fn near_service_scope_charges_pen_sens_only_near_the_tracked_target() {
    // The same far-from-every-target flight under both scopes: the spec's penalty is charged
    // (no sensing power, ε = ∞: pen 1), the near-service one is not until k* is within
    // d_th + margin.
    let everywhere = Preset::EfficientRankedHover.world();
    let near = Preset::EfficientNearSensing.world();
    assert_eq!(near.reward.pen_sens_scope, PenSensScope::NearService);
    let margin = near.reward.pen_sens_margin_m;
    let task = Task::final_for(&near);
    let mut sc = hand_scenario();
    // Start 200 m west of target 0 (800, 800) at H_min, fly east at it without sensing.
    sc.start = [600.0, 800.0, near.area.altitude_min_m];
    let mut envs = side_by_side(everywhere, near, sc, task);
    let a3 = envs[0].split_action_for_sensing_power(0.0);
    let (mut charged_far, mut charged_near) = (0, 0);
    for _ in 0..15 {
        let steps = step_both(&mut envs, &[1.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
        assert_eq!(steps[0].position_m, steps[1].position_m);
        let d = dist3(steps[1].position_m, [800.0, 800.0, 0.0]);
        assert_eq!(
            steps[0].reward.pen_sens, 1.0,
            "the spec charges at {d:.0} m"
        );
        if d > task.d_th_m + margin {
            assert_eq!(steps[1].reward.pen_sens, 0.0, "charged at {d:.0} m");
            charged_far += 1;
        } else {
            assert_eq!(steps[1].reward.pen_sens, 1.0, "not charged at {d:.0} m");
            charged_near += 1;
        }
        if steps.iter().any(|s| s.terminated) {
            break;
        }
    }
    assert!(
        charged_far > 0 && charged_near > 0,
        "{charged_far} {charged_near}"
    );
}

#[test]
fn lean_sensing_prices_idle_sensing_and_pays_a_target_visit_for_the_requirement() {
    // The same flight at a target in `efficient_near_sensing` and `efficient_lean_sensing`,
    // once for each of several sensing powers: far from k* the lean world charges exactly
    // the idle price on P_sens, near it nothing more; at the service step its visit pays 1
    // where the spec's ½Γ/ε pays less.
    let near = Preset::EfficientNearSensing.world();
    let lean = Preset::EfficientLeanSensing.world();
    assert_eq!(lean.reward.sensing_visit, SensingVisit::Requirement);
    let price = lean.reward.idle_sensing_price_bit_per_j;
    assert!(price > 0.0);
    let task = Task::final_for(&lean);
    let mut sc = hand_scenario();
    sc.start = [600.0, 800.0, lean.area.altitude_min_m];
    let (mut idle_steps, mut margin_short_of_full) = (0, 0);
    for p_sens in [0.2, 0.5, 1.0, 2.0, 5.0] {
        let mut envs = side_by_side(near.clone(), lean.clone(), sc, task);
        let a3 = envs[0].split_action_for_sensing_power(p_sens);
        for _ in 0..20 {
            let steps = step_both(&mut envs, &[1.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
            let (s_near, s_lean) = (&steps[0], &steps[1]);
            assert_eq!(s_near.position_m, s_lean.position_m);
            assert_eq!(s_near.served, s_lean.served);
            assert!(
                !s_lean.served[..NUM_CUS].contains(&true),
                "a CU on this flight"
            );
            let d = dist3(s_lean.position_m, [800.0, 800.0, 0.0]);
            let idle = s_lean.tracked.is_none() || d > task.d_th_m + lean.reward.pen_sens_margin_m;
            let diff = s_lean.reward.total - s_near.reward.total;
            if s_lean.served[NUM_CUS] {
                // Target 0 served at this step (the flight ends with it).
                let rho = (0.5 * task.gamma_sens / s_lean.eps_sens[0]).clamp(0.0, 1.0);
                assert_eq!(s_lean.reward.visit, 1.0, "{p_sens} W");
                assert!(rel(s_near.reward.visit, rho) < 1e-12, "{p_sens} W");
                let want = lean.reward.lambda_visit * (1.0 - rho);
                assert!(rel(diff, want) < 1e-9, "{p_sens} W: {diff} vs {want}");
                margin_short_of_full += usize::from(rho < 1.0);
                break;
            } else if idle {
                let want = -lean.reward.lambda_ee * price * p_sens / lean.reward.ee_bits_scale_bps;
                assert!(
                    rel(diff, want) < 1e-9,
                    "{p_sens} W at {d:.0} m: {diff} vs {want}"
                );
                idle_steps += 1;
            } else {
                assert_eq!(diff, 0.0, "{p_sens} W at {d:.0} m");
            }
            if s_lean.terminated {
                break;
            }
        }
    }
    assert!(
        idle_steps > 0 && margin_short_of_full > 0,
        "{idle_steps} {margin_short_of_full}"
    );
}

#[test]
fn lean_radio_prices_the_approach_as_idle_and_sharpens_the_allocation() {
    // The same flight at a target in `efficient_lean_sensing` and `efficient_lean_radio`:
    // between d_th and d_th + 30 m of k* the first charges the sensing penalty and no idle
    // price, the second the idle price and no penalty; everywhere else they pay alike.
    let lean = Preset::EfficientLeanSensing.world();
    let radio = Preset::EfficientLeanRadio.world();
    assert_eq!(radio.reward.pen_sens_margin_m, 0.0);
    let band = lean.reward.pen_sens_margin_m;
    assert!(band > 0.0);
    let price = radio.reward.idle_sensing_price_bit_per_j;
    let task = Task::final_for(&radio);
    let mut sc = hand_scenario();
    sc.start = [600.0, 800.0, radio.area.altitude_min_m];
    let mut band_steps = 0;
    for p_sens in [0.2, 1.0, 5.0] {
        let mut envs = side_by_side(lean.clone(), radio.clone(), sc, task);
        let a3 = envs[0].split_action_for_sensing_power(p_sens);
        for _ in 0..20 {
            let steps = step_both(&mut envs, &[1.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
            let (s_lean, s_radio) = (&steps[0], &steps[1]);
            assert_eq!(s_lean.position_m, s_radio.position_m);
            assert_eq!(s_lean.served, s_radio.served);
            let d = dist3(s_radio.position_m, [800.0, 800.0, 0.0]);
            let diff = s_radio.reward.total - s_lean.reward.total;
            if s_radio.tracked == Some(0) && d > task.d_th_m && d <= task.d_th_m + band {
                assert_eq!(s_radio.reward.pen_sens, 0.0, "{p_sens} W at {d:.0} m");
                let want = task.w_pen * s_lean.reward.pen_sens
                    - radio.reward.lambda_ee * price * p_sens / radio.reward.ee_bits_scale_bps;
                assert!(
                    (diff - want).abs() < 1e-6,
                    "{p_sens} W at {d:.0} m: {diff} vs {want}"
                );
                band_steps += 1;
            } else {
                // κ_β differs, but at a4 = 1, a5 = a6 = −1 both give the best CU all but
                // e^(−20) of the power.
                assert!(diff.abs() < 1e-6, "{p_sens} W at {d:.0} m: {diff}");
            }
            // Once target 0 is served k* moves on and `d` no longer measures it.
            if s_radio.terminated || s_radio.served[NUM_CUS] {
                break;
            }
        }
    }
    assert!(band_steps > 0);
    // A logit gap of 0.3 (the reference actors' ≈ 92 %) gives the best CU ≥ 99.9 % here.
    let mut envs = side_by_side(lean, radio, hand_scenario(), task);
    let a = [0.0, 0.0, 0.0, 1.0, 0.3, 0.0, 0.0];
    let [b_lean, b_radio] = envs.each_mut().map(|env| env.decode_action(&a).beta);
    let best = |b: [f64; NUM_CUS]| b.iter().cloned().fold(0.0, f64::max);
    assert!(best(b_lean) < 0.92, "{b_lean:?}");
    assert!(best(b_radio) > 0.999, "{b_radio:?}");
}

#[test]
fn time_priced_charges_time_in_the_ee_term_and_nothing_for_speed() {
    // `efficient_time_priced` against itself without the time price and with the speed
    // term of `efficient_lean_sensing` put back: the same flight, at V_eco and at 35 m/s,
    // differs by exactly λ_EE·μ / scale a step (the EE term) and λ_spd·(R_spd − 1).
    let priced = Preset::EfficientTimePriced.world();
    let lean = Preset::EfficientLeanSensing.world();
    assert_eq!(priced.reward.lambda_spd, 0.0);
    let mut unpriced = priced.clone();
    unpriced.reward.ee_time_price_bps = 0.0;
    unpriced.reward.lambda_spd = lean.reward.lambda_spd;
    let mu = priced.reward.ee_time_price_bps;
    assert!(mu > 0.0);
    let task = Task::final_for(&priced);
    for speed in [24.694, 35.0] {
        let mut envs = side_by_side(priced.clone(), unpriced.clone(), hand_scenario(), task);
        let s = speed / priced.kinematics.v_max_mps;
        let a3 = envs[0].split_action_for_sensing_power(0.0);
        for _ in 0..10 {
            let steps = step_both(&mut envs, &[s, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
            let (p, u) = (&steps[0], &steps[1]);
            assert_eq!(p.position_m, u.position_m);
            let want = -priced.reward.lambda_ee * mu / priced.reward.ee_bits_scale_bps
                - lean.reward.lambda_spd * (u.reward.spd - unpriced.reward.spd_baseline);
            let diff = p.reward.total - u.reward.total;
            assert!((diff - want).abs() < 1e-9, "{speed} m/s: {diff} vs {want}");
            if p.terminated {
                break;
            }
        }
    }
}

#[test]
fn margin_priced_pays_the_bits_past_a_window_and_keeps_the_window_as_a_guide() {
    // At rest over CU0 from its service on, `efficient_margin_priced` against itself with
    // the window capping pay: inside the window the two pay alike; once the window is used
    // up the capped one stops paying CU0's bits and the uncapped one goes on, by exactly
    // λ_EE · R_0 / scale a step. The tracked CU, slot 14 and the window's observed use are
    // the same in both.
    let margin = Preset::EfficientMarginPriced.world();
    assert!(!margin.reward.cu_window_caps_pay);
    assert!(margin.reward.cu_window_bit > 0.0);
    let mut capped = margin.clone();
    capped.reward.cu_window_caps_pay = true;
    let window = 3.0e8;
    let (mut margin, mut capped) = (margin, capped);
    margin.reward.cu_window_bit = window;
    capped.reward.cu_window_bit = window;
    let mut sc = hand_scenario();
    sc.start = [510.0, 600.0, margin.area.altitude_min_m];
    let task = Task::final_for(&margin);
    let mut envs = side_by_side(margin.clone(), capped, sc, task);
    let a3 = envs[0].split_action_for_sensing_power(0.0);
    let rest = [0.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0];
    let w = margin.reward.lambda_ee / margin.reward.ee_bits_scale_bps;
    let mut used = 0.0;
    let mut past_window = 0;
    for _ in 0..6 {
        let steps = step_both(&mut envs, &rest);
        let (m, c) = (&steps[0], &steps[1]);
        assert!(m.served[0]);
        assert_eq!(m.obs, c.obs, "the window guides both alike");
        let r0 = m.rates_bps[0];
        let left = (window - used).max(0.0);
        let unpaid = r0 - r0.min(left);
        used += r0;
        let diff = m.reward.total - c.reward.total;
        assert!((diff - w * unpaid).abs() < 1e-9, "{diff} vs {}", w * unpaid);
        if left == 0.0 {
            past_window += 1;
        }
    }
    assert!(
        past_window >= 3,
        "≈ 145 Mbps uses the 300 Mbit window in 3 steps"
    );
}

#[test]
fn lifting_the_window_cap_without_a_window_is_a_config_error() {
    let mut cfg = Preset::EfficientTimePriced.world();
    cfg.tracked_order = TrackedOrder::Tour;
    cfg.reward.cu_window_bit = 0.0;
    cfg.reward.cu_window_caps_pay = false;
    let err = UavIsacEnv::new(cfg, Ablation::None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("reward.cu_window_caps_pay"), "{err}");
    assert!(err.contains("cu_window_bit"), "{err}");
}
