//! Learning check (not a test): CG-SAC's learner on a one-node task of the real world model.
//!
//! The UAV starts at a random point of the central 200 m × 200 m square at 100 m altitude;
//! communication user 0 sits at (700, 600) m, the other five nodes in the far corners. An
//! episode succeeds when the UAV comes within d_th = 80 m (horizontally) of user 0, and ends there;
//! it is cut after 60 steps otherwise (not a terminal state: bootstrapped). Reward: the world
//! model's navigation term R_nav (progress towards the nearest unserved node, in [−1, 1]),
//! +5 on success, −5 when the world ends the episode otherwise (e.g. out of the area).
//!
//! The loop is the deployment path in miniature: transitions go into `LearnerCore`, the rate
//! limiter decides the updates, the published `ActorWeights` are loaded into the onboard
//! `ActorPolicy`, which acts (sampled actions while training, `tanh(mean)` when evaluated).
//!
//! The CI's learning regression check (`tests/it/learning_regression.rs`) runs this
//! same check and requires a wide margin over the random policy.
//!
//! `cargo run --release -p server --example learn_one_node` (≈ 2–3 min on one core;
//! `LEARN_THREADS=2` for two libtorch threads on an idle machine; `LEARN_STEPS`,
//! `LEARN_GAMMA`, `LEARN_TAU` override the run, `LEARN_BF16=1` turns on bf16 matmuls).
//!
//! Measured (2026-12-14, 1 thread): random 13.5 %, trained (mean action) 97.0 % after
//! 10 000 steps / 8 013 updates, 129 s; with `LEARN_BF16=1` 100.0 % (92 s). γ = 0.9 here, not the paper's 0.99: with 0.99 this
//! toy reached 100 % training success after ~3 000 updates and then unlearned it (mean Q
//! rising to 24, above the ≈ 12 a successful episode returns; success back to 0 %). R_nav is
//! a progress term, not potential-based shaping, and the 60-step cut is bootstrapped as if
//! the episode went on: with γ = 0.99, flying towards the node and away again is worth more
//! than entering it and ending the episode. A property of this check's reward, not of the
//! learner (with γ = 0.9 it is stable), but worth knowing for the real reward's shaping.

use std::time::Instant;

use onboard::policy::ActorPolicy;
use proto::actor::HeadKind;
use server::config::{DeviceSpec, LearnerConfig};
use server::core::LearnerCore;
use server::rng::Rng;
use shared::{Ablation, CurriculumConfig, Scenario, UavIsacEnv, WorldConfig};

const MAX_STEPS: u32 = 60;
const GOAL: [f64; 2] = [700.0, 600.0];
const BONUS: f32 = 5.0;
const TRAIN_STEPS: u64 = 10_000;
fn train_steps() -> u64 {
    std::env::var("LEARN_STEPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(TRAIN_STEPS)
}
const EVAL_EPISODES: usize = 200;

fn env_or(key: &str, default: f64) -> f64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn scenario(rng: &mut Rng) -> Scenario {
    let start = [
        400.0 + 200.0 * rng.uniform(),
        400.0 + 200.0 * rng.uniform(),
        100.0,
    ];
    Scenario {
        cus: [GOAL, [50.0, 50.0], [50.0, 950.0]],
        targets: [[950.0, 50.0], [950.0, 950.0], [60.0, 60.0]],
        start,
    }
}

/// Horizontal distance to user 0 (the world's own service test is 3-D; horizontal keeps the
/// check a pure navigation task).
fn goal_distance(p: [f64; 3]) -> f64 {
    ((p[0] - GOAL[0]).powi(2) + (p[1] - GOAL[1]).powi(2)).sqrt()
}

/// How an episode's actions are chosen.
enum Mode<'a> {
    Uniform(&'a mut Rng),
    Sample(&'a mut ActorPolicy, &'a mut Rng),
    Mean(&'a mut ActorPolicy),
}

/// Runs one episode; `sink` gets every transition. Returns whether it reached the goal.
fn episode(
    env: &mut UavIsacEnv,
    task: shared::Task,
    scen: Scenario,
    mut mode: Mode,
    mut sink: impl FnMut(&[f32; 22], &[f32; 7], f32, &[f32; 22], bool),
) -> anyhow::Result<bool> {
    let mut obs = env.reset_with(scen, task)?;
    let d_th = task.d_th_m;
    for _ in 0..MAX_STEPS {
        let mut a = [0.0f32; 7];
        match &mut mode {
            Mode::Uniform(rng) => rng.fill_uniform(&mut a, -1.0, 1.0),
            Mode::Sample(pol, rng) => {
                let mut eps = [0.0f32; 7];
                rng.fill_normal(&mut eps);
                a = pol.sample_action(&obs, &eps).0;
            }
            Mode::Mean(pol) => a = pol.mean_action(&obs),
        }
        let step = env.step(&a.map(f64::from))?;
        let success = goal_distance(step.position_m) <= d_th;
        // The world's own terminal outcomes (leaving the area, ...) end the MDP too, with
        // the negative of the success bonus (without it, leaving early is free).
        let terminated = success || step.terminated;
        let end = match (success, terminated) {
            (true, _) => BONUS,
            (false, true) => -BONUS,
            (false, false) => 0.0,
        };
        let reward = step.reward.nav as f32 + end;
        sink(&obs, &a, reward, &step.obs, terminated);
        obs = step.obs;
        if terminated {
            return Ok(success);
        }
    }
    Ok(false)
}

fn evaluate(
    env: &mut UavIsacEnv,
    task: shared::Task,
    policy: Option<&mut ActorPolicy>,
) -> anyhow::Result<f64> {
    let mut rng = Rng::new(0xE7A1);
    let mut act_rng = Rng::new(0xAC7);
    let mut wins = 0;
    let mut policy = policy;
    for _ in 0..EVAL_EPISODES {
        let scen = scenario(&mut rng);
        let mode = match policy.as_deref_mut() {
            Some(p) => Mode::Mean(p),
            None => Mode::Uniform(&mut act_rng),
        };
        if episode(env, task, scen, mode, |_, _, _, _, _| {})? {
            wins += 1;
        }
    }
    Ok(wins as f64 / EVAL_EPISODES as f64)
}

/// The onboard actor of published weights.
fn policy_of(w: &proto::ActorWeights) -> anyhow::Result<ActorPolicy> {
    Ok(ActorPolicy::from_parts(
        &w.arch.layer_sizes,
        HeadKind::SquashedGaussian,
        &w.params,
        w.version,
    )?)
}

/// What one learning check measured.
#[derive(Debug, Clone, Copy)]
pub struct CheckResult {
    /// Success rate of the uniformly random policy.
    pub random: f64,
    /// Success rate of the untrained actor's mean action (the weights before any update).
    pub untrained: f64,
    /// Success rate of the trained policy's mean action.
    pub trained: f64,
    /// Learner updates made.
    pub updates: u64,
}

/// Trains for `steps` environment steps and evaluates; `verbose` prints the progress lines.
pub fn run(steps: u64, verbose: bool) -> anyhow::Result<CheckResult> {
    let world = WorldConfig::default();
    let curriculum = CurriculumConfig::default();
    let task = curriculum.task_at_progress(0.0, &world.task);
    let mut env = UavIsacEnv::new(world, Ablation::None)?;

    let cfg = LearnerConfig {
        warmup_steps: 2_000,
        replay_capacity: 100_000,
        weights_publish_every: 50,
        rate_tolerance_updates: 10.0,
        use_alpha_floor: false,
        device: DeviceSpec::Cpu,
        // One intra-op thread: on a 2-core machine shared with other work, two OpenMP threads
        // spend most of their time spinning at barriers (`server bench` measures 2 threads).
        threads: std::env::var("LEARN_THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(1),
        seed: 7,
        gamma: env_or("LEARN_GAMMA", 0.9),
        tau: env_or("LEARN_TAU", 0.005),
        bf16_matmul: env_or("LEARN_BF16", 0.0) != 0.0,
        ..LearnerConfig::default()
    };
    if verbose {
        println!(
            "learn_one_node: SAC (hidden {}, batch {}, lr {}, γ {}, τ {}, bf16 {}), {} env steps, \
         {} libtorch threads, d_th = {} m",
            cfg.hidden,
            cfg.batch_size,
            cfg.lr,
            cfg.gamma,
            cfg.tau,
            cfg.bf16_matmul,
            steps,
            cfg.threads,
            task.d_th_m
        );
    }
    let random = evaluate(&mut env, task, None)?;
    if verbose {
        println!("random policy success: {:.1}%", 100.0 * random);
    }

    let mut core = LearnerCore::build(cfg);
    let mut initial = policy_of(&core.publish_weights()?)?;
    let untrained = evaluate(&mut env, task, Some(&mut initial))?;
    if verbose {
        println!("untrained actor success: {:.1}%", 100.0 * untrained);
    }
    let mut rng = Rng::new(1);
    let mut act_rng = Rng::new(2);
    let mut policy: Option<ActorPolicy> = None;
    let t0 = Instant::now();
    let (mut episodes, mut recent) = (0u64, Vec::new());
    let mut last_stats = server::learner::UpdateStats::default();
    while core.progress().env_steps < steps {
        let scen = scenario(&mut rng);
        let version = core.weights_version();
        let mut pending = Vec::new();
        let mode = match policy.as_mut() {
            Some(p) if !core.in_warmup() => Mode::Sample(p, &mut act_rng),
            _ => Mode::Uniform(&mut act_rng),
        };
        // Collect the episode, then feed it step by step with the updates it allows.
        let won = episode(&mut env, task, scen, mode, |o, a, r, o2, d| {
            pending.push((*o, *a, r, *o2, d));
        })?;
        for (o, a, r, o2, d) in pending {
            let (stats, published) = core.insert_and_learn(&o, &a, r, &o2, d, version)?;
            last_stats = stats.unwrap_or(last_stats);
            if let Some(w) = published {
                policy = Some(policy_of(&w)?);
            }
        }
        episodes += 1;
        recent.push(won);
        if verbose && episodes % 25 == 0 {
            let n = recent.len().min(25);
            let rate = recent[recent.len() - n..].iter().filter(|&&w| w).count() as f64 / n as f64;
            println!(
                "  episode {episodes:5}  steps {:6}  updates {:6}  α {:.3}  Q {:7.2}  loss_q {:.3}  \
                 entropy {:6.2}  train success (last 25) {:5.1}%  {:.0} s",
                core.progress().env_steps,
                core.learner().updates(),
                core.learner().alpha().unwrap_or(0.0),
                last_stats.qf1_mean,
                last_stats.qf1_loss,
                last_stats.entropy,
                100.0 * rate,
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let mut trained = policy_of(&core.publish_weights()?)?;
    let learned = evaluate(&mut env, task, Some(&mut trained))?;
    if verbose {
        println!(
            "random policy success: {:.1}%   trained policy (mean action) success: {:.1}%   \
             ({} updates, {:.0} s)",
            100.0 * random,
            100.0 * learned,
            core.learner().updates(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(CheckResult {
        random,
        untrained,
        trained: learned,
        updates: core.learner().updates(),
    })
}

#[allow(dead_code)] // the regression test includes this file as a module
fn main() -> anyhow::Result<()> {
    run(train_steps(), true).map(|_| ())
}
