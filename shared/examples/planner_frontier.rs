//! The mission planner's EE–steps frontier over its hover knob, pure world model (no
//! processes): `cargo run --release -p shared --example planner_frontier [N] [HOVER...]`.
//! The evaluation suite's figures come from `onboard fly --policy planner --hover K`,
//! which flies the same planner through the daemon's loop and metrics.

use shared::planner::fly_planner;
use shared::{Ablation, Preset, ScenarioSet};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let hovers: Vec<u32> = if args.len() > 2 {
        args[2..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![0, 5, 10, 20, 30]
    };
    let cfg = Preset::Paper.world();
    println!(
        "{:>6} {:>11} {:>8} {:>12} {:>12} {:>9} {:>9}",
        "hover", "completion", "steps", "EE completed", "EE all", "rate sat", "sens sat"
    );
    for hover in hovers {
        let s = fly_planner(&cfg, Ablation::None, ScenarioSet::Test, n, hover)
            .expect("the paper preset is valid");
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
