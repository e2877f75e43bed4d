//! The mission planner's EE–steps frontier over its hover knob, pure world model (no
//! processes): `cargo run --release -p shared --example planner_frontier [N] [HOVER...]`.
//! `PF_CRUISE=28,30` flies it at those cruise speeds (m/s) as well as at V_eco;
//! `PF_PRESET=NAME` in that preset's world (default `paper`; `deploy/run.sh` flies the
//! frontier in the run's preset, whose user allocation is sharper).
//! The evaluation suite's figures come from `onboard fly --policy planner --hover K`,
//! which flies the same planner through the daemon's loop and metrics.

use shared::planner::{MissionPlanner, fly_mission_planner};
use shared::{Ablation, Preset, ScenarioSet};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let hovers: Vec<u32> = if args.len() > 2 {
        args[2..].iter().filter_map(|s| s.parse().ok()).collect()
    } else {
        vec![0, 5, 10, 20, 30]
    };
    let cruise_list = std::env::var("PF_CRUISE").unwrap_or_default();
    let cruises: Vec<Option<f64>> = std::iter::once(None)
        .chain(
            cruise_list
                .split(',')
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(|s| match s.parse::<f64>() {
                    Ok(v) if v.is_finite() && v > 0.0 => Some(v),
                    _ => {
                        eprintln!(
                            "PF_CRUISE: `{s}` is not a speed > 0 in m/s (e.g. PF_CRUISE=29,31)"
                        );
                        std::process::exit(2)
                    }
                }),
        )
        .collect();
    let preset = match std::env::var("PF_PRESET") {
        Ok(name) => Preset::parse(&name).unwrap_or_else(|e| {
            eprintln!("PF_PRESET: {e}");
            std::process::exit(2)
        }),
        Err(_) => Preset::Paper,
    };
    let cfg = preset.world();
    println!(
        "{:>7} {:>6} {:>11} {:>8} {:>12} {:>12} {:>9} {:>9}",
        "cruise", "hover", "completion", "steps", "EE completed", "EE all", "rate sat", "sens sat"
    );
    for cruise in cruises {
        for &hover in &hovers {
            let planner = match cruise {
                Some(v) => MissionPlanner::new(hover).with_cruise_speed(v),
                None => MissionPlanner::new(hover),
            };
            let s = fly_mission_planner(&cfg, Ablation::None, ScenarioSet::Test, n, planner)
                .expect("every preset is valid");
            println!(
                "{:>7} {:>6} {:>10.1}% {:>8.1} {:>12.3} {:>12.3} {:>8.1}% {:>8.1}%",
                cruise.map_or("V_eco".to_string(), |v| format!("{v:.1}")),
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
}
