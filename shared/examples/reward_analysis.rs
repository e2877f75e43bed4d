//! What the reward as printed pays for: the discounted return (γ = 0.99) from the start
//! state of a non-learned planner that completes the mission, against a loiterer that
//! circles at V_eco until the step cap and a policy that flies straight out of the area, on the first N test scenarios, paper preset, final
//! curriculum values, for the `paper` preset and the project's `finish` preset.
//! The `guided` preset too; a second argument sets γ (the `default` profile learns with 0.95).
//! `cargo run --release -p shared --example reward_analysis [N] [GAMMA]`

use shared::planner::{greedy_nearest_action, loiter_action};
use shared::{Ablation, EpisodeMetrics, Outcome, Preset, Scenario, ScenarioSet, Task, UavIsacEnv};

struct Row {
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
    loop {
        let a = policy(env);
        let s = env.step(&a).unwrap();
        m.observe(&s);
        disc += g * s.reward.total;
        g *= gamma;
        if s.terminated {
            break;
        }
    }
    let r = m.report();
    Row {
        discounted: disc,
        undiscounted: r.episode_return,
        completed: r.outcome == Outcome::Success,
        steps: r.steps,
        ee: r.ee_mbit_per_j,
    }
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
    for preset in [Preset::Paper, Preset::Finish, Preset::Guided] {
        let cfg = preset.world();
        let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None).unwrap();
        let policies: [(&str, Box<dyn Fn(&UavIsacEnv) -> [f64; 7]>); 3] = [
            (
                "greedy planner (completes)",
                Box::new(greedy_nearest_action),
            ),
            (
                "loiter at V_eco until the cap",
                Box::new(|e: &UavIsacEnv| loiter_action(e, 150.0)),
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
        println!(
            "{:<32} {:>12} {:>14} {:>11} {:>8} {:>9}",
            "policy", "disc. return", "undisc. return", "completion", "steps", "EE Mbit/J"
        );
        for (name, p) in &policies {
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
            println!(
                "{:<32} {:>12.1} {:>14.1} {:>10.0}% {:>8.1} {:>9.3}",
                name,
                disc,
                mean(&|r| r.undiscounted),
                100.0 * mean(&|r| f64::from(u8::from(r.completed))),
                mean(&|r| f64::from(r.steps)),
                mean(&|r| r.ee)
            );
            line.push(format!(
                "{}_{}={disc:.1}",
                preset.name(),
                ["planner", "loiter", "leave"][line.len() % 3]
            ));
        }
    }
    println!("\n{}", line.join(" "));
}
