//! A fixed-length stepping loop for instruction-count profiling:
//! `valgrind --tool=callgrind target/release/examples/step_loop 200000`.
use shared::scenario::SplitMix64;
use shared::{Ablation, ScenarioSet, UavIsacEnv, WorldConfig};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let mut rng = SplitMix64::new(42);
    let actions: Vec<[f64; 7]> = (0..4096)
        .map(|_| {
            let mut a = [0.0; 7];
            for x in &mut a {
                *x = rng.uniform(-1.0, 1.0);
            }
            a[0] *= 0.3;
            a[1] *= 0.3;
            a
        })
        .collect();
    let mut env = UavIsacEnv::new(WorldConfig::default(), Ablation::None).unwrap();
    let mut episode = 0;
    env.reset(ScenarioSet::Train.seed(0));
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        let s = env.step(&actions[i as usize % actions.len()]).unwrap();
        acc += s.reward.total;
        if s.terminated {
            episode += 1;
            env.reset(ScenarioSet::Train.seed(episode));
        }
    }
    let dt = t0.elapsed();
    println!(
        "{n} steps in {dt:?}: {:.2} M steps/s (checksum {acc:.3}, {episode} episodes)",
        n as f64 / dt.as_secs_f64() / 1e6
    );
}
