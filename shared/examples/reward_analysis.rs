//! What the reward as printed pays for: the discounted return (γ = 0.99) from the start
//! state of a non-learned planner that completes the mission, against a loiterer that
//! circles at V_eco until the step cap and a policy that flies straight out of the area, on the first N test scenarios, paper preset, final
//! curriculum values, for the `paper` preset and the project's `finish` preset.
//! The `guided` and `efficient` presets too; a second argument sets γ (the `default` profile
//! learns with 0.95). The mission planner's rows (and its path with a worse power split or
//! at 1.3 × the speed, and the planner cruising at 31 m/s) show what each weighted term
//! (discounted, right-hand columns) pays for the power split and for V_eco.
//! `RA_EE_PRICE`, `RA_WINDOW` and `RA_EE` override η*, the service window and λ_EE of every
//! preset; `RA_NAV` and `RA_TIME_PRICE` λ_nav and the time price of `efficient_time_priced`
//! and `efficient_margin_priced`.
//! `cargo run --release -p shared --example reward_analysis [N] [GAMMA]`

use shared::planner::{MissionPlanner, greedy_nearest_action, loiter_action};
use shared::{Ablation, EpisodeMetrics, Outcome, Preset, Scenario, ScenarioSet, Task, UavIsacEnv};
use std::cell::RefCell;

/// A policy under analysis: the action it takes in the environment's current state.
type Policy = Box<dyn Fn(&UavIsacEnv) -> [f64; 7]>;

struct Row {
    /// Discounted sums of the weighted terms: nav, visit, EE, speed, penalties, terminal.
    terms: [f64; 6],
    discounted: f64,
    undiscounted: f64,
    completed: bool,
    steps: u32,
    ee: f64,
}

fn run(
    env: &mut UavIsacEnv,
    sc: Scenario,
    gamma: f64,
    policy: &dyn Fn(&UavIsacEnv) -> [f64; 7],
) -> Row {
    let cfg = env.config().clone();
    env.reset_with(sc, Task::final_for(&cfg)).unwrap();
    let mut m = EpisodeMetrics::new(cfg.kinematics.dt_s, cfg.kinematics.n_max);
    let (mut disc, mut g) = (0.0, 1.0);
    let mut terms = [0.0; 6];
    let w = &cfg.reward;
    let w_pen = Task::final_for(&cfg).w_pen;
    loop {
        let a = policy(env);
        let s = env.step(&a).unwrap();
        m.observe(&s);
        let p = &s.reward;
        let parts = [
            w.lambda_nav * p.nav,
            w.lambda_visit * p.visit,
            0.0,
            w.lambda_spd * (p.spd - w.spd_baseline),
            -w_pen * (p.pen_rate + p.pen_sens),
            p.term,
        ];
        // The EE term is what the total holds beyond the others (its form is the preset's).
        let ee = p.total - parts.iter().sum::<f64>();
        for (i, x) in parts.iter().enumerate() {
            terms[i] += g * if i == 2 { ee } else { *x };
        }
        disc += g * s.reward.total;
        g *= gamma;
        if s.terminated {
            break;
        }
    }
    let r = m.report();
    Row {
        terms,
        discounted: disc,
        undiscounted: r.episode_return,
        completed: r.outcome == Outcome::Success,
        steps: r.steps,
        ee: r.ee_mbit_per_j,
    }
}

/// One step of hover over CU 1 at H_min with the whole RF budget for it, after it is served:
/// (Σ R_m in Mbps, P_total in W, the weighted EE term, the weighted speed term, the total).
fn hover_step(preset: Preset) -> (f64, f64, f64, f64, f64) {
    let cfg = preset.world();
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
    let mut sc = Scenario::from_set(ScenarioSet::Test, 0, &cfg.area, &cfg.scenario);
    let cu = sc.node_xy(0);
    sc.start = [cu[0], cu[1], cfg.area.altitude_min_m];
    env.reset_with(sc, Task::final_for(&cfg)).unwrap();
    let a3 = env.split_action_for_sensing_power(0.0);
    let mut out = (0.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..3 {
        let a = env.action_from_world(&[0.0, 0.0, 0.0, a3, 1.0, -1.0, -1.0]);
        let s = env.step(&a).unwrap();
        let w = &cfg.reward;
        let p = &s.reward;
        let spd = w.lambda_spd * (p.spd - w.spd_baseline);
        let others = w.lambda_nav * p.nav + w.lambda_visit * p.visit + spd
            - Task::final_for(&cfg).w_pen * (p.pen_rate + p.pen_sens)
            + p.term;
        out = (
            s.rates_bps.iter().sum::<f64>() / 1e6,
            s.p_total_w,
            p.total - others,
            spd,
            p.total,
        );
    }
    out
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let mut line = Vec::new();
    let gamma: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.99);
    for preset in [
        Preset::Paper,
        Preset::Finish,
        Preset::Guided,
        Preset::Efficient,
        Preset::EfficientRadio,
        Preset::EfficientTour,
        Preset::EfficientHover,
        Preset::EfficientRankedTour,
        Preset::EfficientRankedHover,
        Preset::EfficientNearSensing,
        Preset::EfficientLeanSensing,
        Preset::EfficientTimePriced,
        Preset::EfficientMarginPriced,
    ] {
        let mut cfg = preset.world();
        if let Ok(v) = std::env::var("RA_EE_PRICE") {
            cfg.reward.ee_price_bit_per_j = v
                .parse()
                .unwrap_or_else(|e| panic!("RA_EE_PRICE must be a number, got {v:?}: {e}"));
        }
        if let Ok(v) = std::env::var("RA_WINDOW") {
            cfg.reward.cu_window_bit = v
                .parse()
                .unwrap_or_else(|e| panic!("RA_WINDOW must be a number, got {v:?}: {e}"));
        }
        // RA_NAV and RA_TIME_PRICE size `efficient_time_priced` and `efficient_margin_priced`
        // (the only presets they touch).
        let time_priced = matches!(
            preset,
            Preset::EfficientTimePriced | Preset::EfficientMarginPriced
        );
        if let Some(v) = std::env::var("RA_NAV").ok().filter(|_| time_priced) {
            cfg.reward.lambda_nav = v
                .parse()
                .unwrap_or_else(|e| panic!("RA_NAV must be a number, got {v:?}: {e}"));
        }
        if let Some(v) = std::env::var("RA_TIME_PRICE").ok().filter(|_| time_priced) {
            cfg.reward.ee_time_price_bps = v
                .parse()
                .unwrap_or_else(|e| panic!("RA_TIME_PRICE must be a number, got {v:?}: {e}"));
        }
        if let Ok(v) = std::env::var("RA_EE") {
            cfg.reward.lambda_ee = v
                .parse()
                .unwrap_or_else(|e| panic!("RA_EE must be a number, got {v:?}: {e}"));
        }
        let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
        let planner = |hover: u32| {
            let p = RefCell::new(MissionPlanner::new(hover));
            move |e: &UavIsacEnv| p.borrow_mut().act(e)
        };
        let fast_planner = |hover: u32| {
            let p = RefCell::new(MissionPlanner::new(hover).with_cruise_speed(31.0));
            move |e: &UavIsacEnv| p.borrow_mut().act(e)
        };
        let policies: [(&str, Policy); 11] = [
            (
                "greedy planner (completes)",
                Box::new(greedy_nearest_action),
            ),
            (
                "loiter at V_eco until the cap",
                Box::new(|e: &UavIsacEnv| loiter_action(e, 150.0)),
            ),
            ("mission planner, no hover", Box::new(planner(0))),
            ("mission planner, hover 5", Box::new(planner(5))),
            ("mission planner, hover 10", Box::new(planner(10))),
            ("mission planner, hover 20", Box::new(planner(20))),
            // Cruise at 31 m/s instead of V_eco: fewer steps in transit for a little more
            // energy per metre, the steps spent hovering (above the V_eco frontier).
            ("planner at 31 m/s, hover 10", Box::new(fast_planner(10))),
            ("planner at 31 m/s, hover 15", Box::new(fast_planner(15))),
            (
                // The same path with 20 % of the RF power for communication: what the
                // reward pays for the power split.
                "planner, comm share 20 %",
                Box::new({
                    let p = planner(0);
                    move |e: &UavIsacEnv| {
                        let mut a = p(e);
                        a[3] = a[3].min(-0.6);
                        a
                    }
                }),
            ),
            (
                // The same path at 1.3 × the speed (32 m/s cruise instead of V_eco):
                // what the reward pays for V_eco. Frame-independent: a scale of (a0, a1).
                "planner at 1.3 x speed",
                Box::new({
                    let p = planner(0);
                    move |e: &UavIsacEnv| {
                        let mut a = p(e);
                        a[0] *= 1.3;
                        a[1] *= 1.3;
                        a
                    }
                }),
            ),
            (
                "leave the area at full speed",
                Box::new(|e: &UavIsacEnv| {
                    e.action_from_world(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                }),
            ),
        ];
        println!(
            "\n{} preset, final curriculum, first {n} test scenarios, γ = {gamma}",
            preset.name()
        );
        let (rate, p_total, ee_w, spd_w, total) = hover_step(preset);
        println!(
            "a hover step over a served CU at H_min, whole RF budget to it: Σ R = {rate:.1} Mbps, \
             P_total = {p_total:.1} W, EE term {ee_w:.1}, speed term {spd_w:.1}, reward {total:.1}"
        );
        println!(
            "{:<32} {:>12} {:>14} {:>11} {:>8} {:>9} | {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}",
            "policy",
            "disc. return",
            "undisc. return",
            "completion",
            "steps",
            "EE Mbit/J",
            "nav",
            "visit",
            "EE",
            "speed",
            "pen",
            "term"
        );
        for (i, (name, p)) in policies.iter().enumerate() {
            let rows: Vec<Row> = (0..n)
                .map(|i| {
                    run(
                        &mut env,
                        Scenario::from_set(ScenarioSet::Test, i, &cfg.area, &cfg.scenario),
                        gamma,
                        p.as_ref(),
                    )
                })
                .collect();
            let mean =
                |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
            let disc = mean(&|r| r.discounted);
            let t: Vec<f64> = (0..6).map(|i| mean(&|r| r.terms[i])).collect();
            println!(
                "{:<32} {:>12.1} {:>14.1} {:>10.0}% {:>8.1} {:>9.3} | {:>7.0} {:>7.0} {:>7.0} {:>7.0} {:>7.0} {:>7.0}",
                name,
                disc,
                mean(&|r| r.undiscounted),
                100.0 * mean(&|r| f64::from(u8::from(r.completed))),
                mean(&|r| f64::from(r.steps)),
                mean(&|r| r.ee),
                t[0],
                t[1],
                t[2],
                t[3],
                t[4],
                t[5]
            );
            line.push(format!(
                "{}_{}={disc:.1}",
                preset.name(),
                [
                    "planner",
                    "loiter",
                    "mission",
                    "mission_hover5",
                    "mission_hover10",
                    "mission_hover20",
                    "fast_cruise_hover10",
                    "fast_cruise_hover15",
                    "split20",
                    "fast",
                    "leave"
                ][i]
            ));
        }
    }
    println!("\n{}", line.join(" "));
}
