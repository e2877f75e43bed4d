//! Development tool: how well can the actor network fly the mission planner by imitation
//! alone? Behaviour cloning (mean squared error of `tanh μ(s)` to the planner's action) on the
//! same demonstrations `[demonstrations]` gives the learner, then the actor flies the
//! validation scenarios with its mean action and is judged against the planner frontier
//! there, as the main job's validations are. It bounds what the behaviour-cloning term of
//! `reference_demos` can bring: if the network cannot represent the planner from its
//! observation, no weight on that term makes the actor fly like it
//! (docs/research/demonstrations.md).
//!
//! `cargo run --release -p server --example clone_planner` — settings by environment:
//! `CP_PRESET` (efficient_time_priced), `CP_EPISODES` (demonstration missions, 1000),
//! `CP_HOVER` (10), `CP_CRUISE` (m/s, 0 = V_eco; 31), `CP_UPDATES` (20000), `CP_BATCH` (256),
//! `CP_HIDDEN` (128), `CP_LR` (1e-3), `CP_SEED` (1), `CP_SCENARIOS` (validation scenarios,
//! 200). Ends with a `clone: completion=… ee_completed=… steps=… margin=…` line.

use anyhow::Context;
use server::demos::{DemonstrationConfig, FIRST_SCENARIO, fly_demonstrations};
use server::nets::Actor;
use server::optim::Adam;
use server::rng::Rng;
use shared::{Ablation, Preset, Task};
use tch::{Device, Kind, Tensor};

fn env_f(key: &str, default: f64) -> anyhow::Result<f64> {
    match std::env::var(key) {
        Ok(v) => v
            .parse()
            .with_context(|| format!("{key}: `{v}` is not a number")),
        Err(_) => Ok(default),
    }
}

fn main() -> anyhow::Result<()> {
    tch::set_num_threads(1);
    let preset: Preset = match std::env::var("CP_PRESET") {
        Ok(name) => Preset::parse(&name).map_err(|e| anyhow::anyhow!("CP_PRESET: {e}"))?,
        Err(_) => Preset::EfficientTimePriced,
    };
    let demos = DemonstrationConfig {
        episodes: env_f("CP_EPISODES", 1000.0)? as u64,
        hover_steps: env_f("CP_HOVER", 10.0)? as u32,
        cruise_mps: env_f("CP_CRUISE", 31.0)?,
        ..DemonstrationConfig::default()
    };
    demos
        .validate()
        .map_err(|(f, r)| anyhow::anyhow!("CP_{}: {r}", f.to_uppercase()))?;
    let updates = env_f("CP_UPDATES", 20_000.0)? as u64;
    let batch = env_f("CP_BATCH", 256.0)? as usize;
    let hidden = env_f("CP_HIDDEN", 128.0)? as i64;
    let lr = env_f("CP_LR", 1e-3)?;
    let seed = env_f("CP_SEED", 1.0)? as u64;
    let scenarios = env_f("CP_SCENARIOS", 200.0)? as usize;
    anyhow::ensure!(
        updates > 0 && batch > 0 && hidden > 0 && scenarios > 0 && lr > 0.0,
        "CP_UPDATES, CP_BATCH, CP_HIDDEN, CP_SCENARIOS and CP_LR must be > 0"
    );
    let world = preset.world();
    let task = Task::final_for(&world);
    let d = fly_demonstrations(&world, Ablation::None, task, &demos, FIRST_SCENARIO)?;
    println!(
        "demonstrations: {} missions, {} transitions, planner EE {:.3} at {:.1} steps (training scenarios)",
        d.summary.episodes,
        d.replay.len(),
        d.summary.mean_ee_completed_mbit_per_j.unwrap_or(f64::NAN),
        d.summary.mean_steps_completed.unwrap_or(f64::NAN),
    );
    let mut rng = Rng::new(seed);
    let mut actor = Actor::new(Device::Cpu, hidden, false, &mut Rng::derived(seed, 1));
    let mut opt = Adam::new(&actor.p.flat, lr);
    let mut buf = Vec::new();
    let frontier = server::validation::planner_frontier(&world, Ablation::None, scenarios)?;
    let judge = |actor: &Actor, n: usize| -> anyhow::Result<(shared::EvalSummary, Option<f64>)> {
        let s = server::validation::evaluate(&actor.actor_params()?, &world, Ablation::None, n)?;
        let m = server::validation::frontier_margin(&s, &frontier);
        Ok((s, m))
    };
    let bar = indicatif::ProgressBar::new(updates);
    for u in 1..=updates {
        let b = d.replay.sample(&mut rng, batch, Device::Cpu, &mut buf);
        let loss = (actor.action(&b.obs()) - b.action())
            .square()
            .mean(Kind::Float);
        let grads = Tensor::f_run_backward(&[&loss], &actor.p.params, false, false)?;
        let g = actor.p.flat_grad(&grads);
        opt.step(&mut actor.p.flat, &g);
        bar.inc(1);
        if u % (updates / 4).max(1) == 0 {
            let (s, m) = judge(&actor, 50)?;
            bar.suspend(|| println!(
                "update {u}: mse {:.4}; 50 validation scenarios: completion {:.1} %, EE {:.3} at {:.1} steps, margin {:+.3}",
                loss.double_value(&[]),
                100.0 * s.completion_rate,
                s.mean_ee_completed_mbit_per_j.unwrap_or(f64::NAN),
                s.mean_steps_completed.unwrap_or(f64::NAN),
                m.unwrap_or(f64::NAN)
            ));
        }
    }
    bar.finish_and_clear();
    let (s, m) = judge(&actor, scenarios)?;
    println!(
        "clone: completion={:.3} ee_completed={:.3} steps={:.1} speed={:.1} rate_sat={:.3} sens_sat={:.3} margin={:+.4} scenarios={scenarios}",
        s.completion_rate,
        s.mean_ee_completed_mbit_per_j.unwrap_or(f64::NAN),
        s.mean_steps_completed.unwrap_or(f64::NAN),
        s.mean_speed_mps,
        s.rate_satisfaction.unwrap_or(f64::NAN),
        s.sensing_satisfaction.unwrap_or(f64::NAN),
        m.unwrap_or(f64::NAN)
    );
    Ok(())
}
