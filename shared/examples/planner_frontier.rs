//! The mission planner's EE–steps frontier over its hover knob, pure world model (no
//! processes): `cargo run --release -p shared --example planner_frontier [N] [HOVER...]`.
//! The evaluation suite's figures come from `onboard fly --policy planner --hover K`,
//! which flies the same planner through the daemon's loop and metrics.

use shared::planner::MissionPlanner;
use shared::{
    Ablation, EpisodeMetrics, EvalSummary, Preset, Scenario, ScenarioSet, Task, UavIsacEnv,
};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let hovers: Vec<u32> = if args.len() > 2 {
        args[2..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![0, 5, 10, 20, 30]
    };
    let cfg = Preset::Paper.world();
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
    println!(
        "{:>6} {:>11} {:>8} {:>12} {:>12} {:>9} {:>9}",
        "hover", "completion", "steps", "EE completed", "EE all", "rate sat", "sens sat"
    );
    for hover in hovers {
        let mut planner = MissionPlanner::new(hover);
        let mut reports = Vec::new();
        for i in 0..n {
            let sc = Scenario::from_set(ScenarioSet::Test, i, &cfg.area, &cfg.scenario);
            env.reset_with(sc, Task::final_for(&cfg)).unwrap();
            let mut m = EpisodeMetrics::new(cfg.kinematics.dt_s, cfg.kinematics.n_max);
            loop {
                let a = planner.act(&env);
                let s = env.step(&a).unwrap();
                m.observe(&s);
                if s.terminated {
                    break;
                }
            }
            reports.push(m.report());
        }
        let s = EvalSummary::from_reports(&reports, 25e6, 1e10);
        println!(
            "{:>6} {:>10.1}% {:>8.1} {:>12.3} {:>12.3} {:>8.1}% {:>8.1}%",
            hover,
            100.0 * s.completion_rate,
            s.mean_steps_completed.unwrap_or(f64::NAN),
            s.mean_ee_completed_mbit_per_j.unwrap_or(f64::NAN),
            s.mean_ee_mbit_per_j,
            100.0 * s.rate_satisfaction.unwrap_or(f64::NAN),
            100.0 * s.sensing_satisfaction.unwrap_or(f64::NAN)
        );
    }
}
