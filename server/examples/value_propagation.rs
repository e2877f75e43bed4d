//! Known-answer check of how fast the critics' values propagate (not a test: minutes).
//!
//! Every transition pays R (default −1) and never ends; observations and actions are uniform
//! noise, so Q ≡ R / (1 − γ) = −100 for the paper's γ = 0.99 (the entropy term adds a little).
//! The learner (paper settings: γ 0.99, τ 0.005, lr 3e-4, batch 256) reports its mean Q every
//! 2000 inserts. With target networks a critic moves about one e-fold towards its fixed point
//! every 1 / (τ (1 − γ)) = 20 000 updates. Measured (2026-12-16, one core): Q = −50.3 after
//! 17 101 updates. `R`, `GAMMA`, `TAU`, `LR` override the run.
//!
//! `cargo run --release -p server --example value_propagation`

use server::config::{DeviceSpec, LearnerConfig};
use server::core::LearnerCore;
use server::rng::Rng;
fn main() -> anyhow::Result<()> {
    let var = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let r = var("R", -1.0) as f32;
    let cfg = LearnerConfig {
        warmup_steps: 1000,
        replay_capacity: 100_000,
        device: DeviceSpec::Cpu,
        threads: 1,
        batch_size: 256,
        updates_per_insert: 1.0,
        gamma: var("GAMMA", 0.99),
        tau: var("TAU", 0.005),
        lr: var("LR", 3e-4),
        ..LearnerConfig::default()
    };
    println!(
        "value_propagation: reward {r} per step, γ {} τ {} lr {}: Q → {:.1} (plus the entropy term)",
        cfg.gamma,
        cfg.tau,
        cfg.lr,
        f64::from(r) / (1.0 - cfg.gamma)
    );
    let mut core = LearnerCore::build(cfg);
    let mut rng = Rng::new(3);
    let mut last = server::learner::UpdateStats::default();
    for i in 0..20000u64 {
        let mut o = [0f32; 22];
        rng.fill_uniform(&mut o, 0.0, 1.0);
        let mut o2 = [0f32; 22];
        rng.fill_uniform(&mut o2, 0.0, 1.0);
        let mut a = [0f32; 7];
        rng.fill_uniform(&mut a, -1.0, 1.0);
        core.insert_parts(&o, &a, r, &o2, false, 0)?;
        while let Some(s) = core.update()? {
            last = s;
        }
        if i % 2000 == 0 {
            println!(
                "i {i} upd {} Q1 {:.2} Q2 {:.2} α {:.3} H {:.2} lq {:.3}",
                core.learner().updates(),
                last.qf1_mean,
                last.qf2_mean,
                last.alpha,
                last.entropy,
                last.qf1_loss
            );
        }
    }
    Ok(())
}
