//! Env steps per second on one core (the paper, `efficient_radio`, `efficient_tour`,
//! `efficient_ranked`, `efficient_ranked_tour` and `efficient_near_sensing` presets), with a
//! fixed action stream
//! (resets included when an episode ends). Goal: ≥ 5 M steps/s.
//!
//! `cargo bench -p shared --bench env_step`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use shared::scenario::SplitMix64;
use shared::{Ablation, Action, Preset, ScenarioSet, UavIsacEnv, WorldConfig};
use std::hint::black_box;

const STREAM: usize = 4096;
const STEPS_PER_ITER: u64 = 10_000;

fn action_stream() -> Vec<Action> {
    let mut rng = SplitMix64::new(42);
    (0..STREAM)
        .map(|_| {
            let mut a = [0.0; 7];
            for x in &mut a {
                *x = rng.uniform(-1.0, 1.0);
            }
            // a gentle drift so episodes last (mostly timeouts and some out-of-area)
            a[0] *= 0.3;
            a[1] *= 0.3;
            a
        })
        .collect()
}

fn bench_step(c: &mut Criterion) {
    let actions = action_stream();
    let mut group = c.benchmark_group("env");
    group.throughput(Throughput::Elements(STEPS_PER_ITER));
    // The paper's world, the default profile's, and the tour order's (which searches the
    // shortest path through the unserved nodes for the tracked node, up to 720 orders), and
    // the channel-rank allocation's (three channel gains more per decode), and the held
    // hover's (a service-window check per tracked-node lookup).
    for (name, cfg) in [
        ("step_paper_preset", WorldConfig::default()),
        (
            "step_efficient_radio_preset",
            Preset::EfficientRadio.world(),
        ),
        ("step_efficient_tour_preset", Preset::EfficientTour.world()),
        (
            "step_efficient_ranked_preset",
            Preset::EfficientRanked.world(),
        ),
        (
            "step_efficient_ranked_tour_preset",
            Preset::EfficientRankedTour.world(),
        ),
        (
            "step_efficient_near_sensing_preset",
            Preset::EfficientNearSensing.world(),
        ),
        // `reference` to step 27, and since (the rank at q_{t+1}: one motion preview per
        // decode in place of nothing).
        (
            "step_efficient_time_priced_preset",
            Preset::EfficientTimePriced.world(),
        ),
        (
            "step_efficient_time_priced_next_preset",
            Preset::EfficientTimePricedNext.world(),
        ),
    ] {
        let mut env = UavIsacEnv::new(cfg, Ablation::None).unwrap();
        let mut episode = 0u64;
        env.reset(ScenarioSet::Train.seed(episode));
        let mut i = 0usize;
        group.bench_function(name, |b| {
            b.iter(|| {
                for _ in 0..STEPS_PER_ITER {
                    let s = env.step(&actions[i % STREAM]).unwrap();
                    i += 1;
                    black_box(&s.obs);
                    if s.terminated {
                        episode += 1;
                        env.reset(ScenarioSet::Train.seed(episode));
                    }
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
