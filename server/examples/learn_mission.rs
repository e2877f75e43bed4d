//! Development tool (not the deployment path): CG-SAC's learner on full missions of the world
//! model in one process, for quick measurements of reward, observation and learner settings.
//! The main job (`deploy/run.sh`) trains through the live onboard daemon; this loop is the
//! same learner (`LearnerCore`), curriculum, scenario sets and evaluation rules without the
//! edge link, so a variant can be judged in minutes before it goes into a profile.
//!
//! `cargo run --release -p server --example learn_mission` — settings by environment:
//! `LM_PRESET` (guided), `LM_NAV` (λ_nav override), `LM_EE` (λ_EE override), `LM_EE_PRICE`
//! (η* of the `bits_minus_energy` EE form, bit/J), `LM_KB` (κ_β, the user
//! allocation's softmax sharpness), `LM_RSCALE` (reward scale for the
//! learner, 1), `LM_TRUNC` (training episodes cut after this many steps, bootstrapped; 0 = off),
//! `LM_TIME` (training seconds, 300), `LM_HORIZON` (curriculum horizon episodes, 300),
//! `LM_THREADS` (1), `LM_BATCH` (256), `LM_WARMUP` (5000), `LM_EVAL` (held-out scenarios, 100),
//! `LM_SEED` (7), `LM_UTD` (updates per insert, 1), `LM_GAMMA` (0.99), `LM_TAU` (0.005), `LM_LR` (3e-4),
//! `LM_SET` (`test` or `validation`: the scenarios evaluated, test),
//! `LM_DUMP` (print every 5th step of the first two evaluation episodes),
//! `LM_RHEAD` (the critics' reward head: `off`, `shared` or `myopic_radio`; off),
//! `LM_ACTOR_OUT` (write the trained actor there as safetensors, for `ee_breakdown`).

use std::time::Instant;

use onboard::policy::ActorPolicy;
use proto::actor::HeadKind;
use server::config::{DeviceSpec, LearnerConfig, RewardHead};
use server::core::LearnerCore;
use server::rng::Rng;
use shared::{
    Ablation, CurriculumConfig, EpisodeMetrics, EvalSummary, Outcome, Preset, Scenario,
    ScenarioSet, Task, UavIsacEnv, WorldConfig,
};

fn env_f(key: &str, default: f64) -> f64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

enum Mode<'a> {
    Uniform(&'a mut Rng),
    Sample(&'a mut ActorPolicy, &'a mut Rng),
    Mean(&'a mut ActorPolicy),
}

struct Episode {
    report: shared::EpisodeReport,
    ret: f64,
}

#[allow(clippy::too_many_arguments)]
fn run_episode(
    env: &mut UavIsacEnv,
    metrics: &mut EpisodeMetrics,
    scen: Scenario,
    task: Task,
    mut mode: Mode,
    cut: u32,
    mut sink: impl FnMut(&[f32; 22], &[f32; 7], f32, &[f32; 22], bool),
) -> anyhow::Result<Episode> {
    let mut obs = env.reset_with(scen, task)?;
    metrics.clear();
    let mut ret = 0.0;
    loop {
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
        if DUMP.load(std::sync::atomic::Ordering::Relaxed) && step.t % 5 == 1 {
            println!(
                "  t {:3} q ({:4.0},{:4.0},{:3.0}) |v| {:4.1} obs12-14 ({:5.2},{:5.2},{:2}) a [{}] served {:?} r {:6.1}",
                step.t,
                step.position_m[0],
                step.position_m[1],
                step.position_m[2],
                step.speed_xy_mps,
                obs[12],
                obs[13],
                obs[14],
                a.iter()
                    .map(|x| format!("{x:5.2}"))
                    .collect::<Vec<_>>()
                    .join(","),
                step.served.map(u8::from),
                step.reward.total
            );
        }
        metrics.observe(&step);
        ret += step.reward.total;
        sink(
            &obs,
            &a,
            step.reward.total as f32,
            &step.obs,
            step.terminated,
        );
        obs = step.obs;
        if step.terminated || (cut > 0 && step.t >= cut) {
            break;
        }
    }
    Ok(Episode {
        report: metrics.report(),
        ret,
    })
}

/// Whether `run_episode` prints the steps it flies (`LM_DUMP`).
static DUMP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn main() -> anyhow::Result<()> {
    let preset = Preset::parse(&std::env::var("LM_PRESET").unwrap_or("guided".into()))?;
    let mut world: WorldConfig = preset.world();
    if let Ok(v) = std::env::var("LM_NAV") {
        world.reward.lambda_nav = v.parse()?;
    }
    if let Ok(v) = std::env::var("LM_EE") {
        world.reward.lambda_ee = v.parse()?;
    }
    if let Ok(v) = std::env::var("LM_KB") {
        world.power.beta_softmax_sharpness = v.parse()?;
    }
    if let Ok(v) = std::env::var("LM_EE_PRICE") {
        world.reward.ee_price_bit_per_j = v.parse()?;
    }
    let cut = env_f("LM_TRUNC", 0.0) as u32;
    let budget_s = env_f("LM_TIME", 300.0);
    let n_eval = env_f("LM_EVAL", 100.0) as u64;
    let curriculum = CurriculumConfig {
        horizon_episodes: env_f("LM_HORIZON", 300.0) as u64,
        ..CurriculumConfig::default()
    };
    let mut env = UavIsacEnv::new(world.clone(), Ablation::None)?;
    let mut metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
    let cfg = LearnerConfig {
        batch_size: env_f("LM_BATCH", 256.0) as usize,
        warmup_steps: env_f("LM_WARMUP", 5000.0) as u64,
        updates_per_insert: env_f("LM_UTD", 1.0),
        weights_publish_every: 50,
        rate_tolerance_updates: 10.0,
        device: DeviceSpec::Cpu,
        threads: env_f("LM_THREADS", 1.0) as usize,
        seed: env_f("LM_SEED", 7.0) as u64,
        gamma: env_f("LM_GAMMA", 0.99),
        tau: env_f("LM_TAU", 0.005),
        reward_scale: env_f("LM_RSCALE", 1.0),
        lr: env_f("LM_LR", 3e-4),
        reward_head: match std::env::var("LM_RHEAD") {
            Ok(v) => RewardHead::parse(&v).ok_or_else(|| {
                anyhow::anyhow!("LM_RHEAD must be `off`, `shared` or `myopic_radio`, got `{v}`")
            })?,
            Err(_) => RewardHead::Off,
        },
        ..LearnerConfig::default()
    };
    println!(
        "learn_mission: preset {} reward head {} λ_nav {} reward scale {} γ {} τ {} cut {cut} \
         horizon {} batch {} warmup {} threads {} budget {budget_s} s",
        preset.name(),
        cfg.reward_head.as_str(),
        world.reward.lambda_nav,
        cfg.reward_scale,
        cfg.gamma,
        cfg.tau,
        curriculum.horizon_episodes,
        cfg.batch_size,
        cfg.warmup_steps,
        cfg.threads
    );
    let mut core = LearnerCore::build(cfg);
    let mut act_rng = Rng::new(2);
    let mut policy: Option<ActorPolicy> = None;
    let t0 = Instant::now();
    let mut hist: Vec<(bool, u32, u32, f64)> = Vec::new();
    let mut last = server::learner::UpdateStats::default();
    let mut e: u64 = 0;
    while t0.elapsed().as_secs_f64() < budget_s {
        core.begin_episode(curriculum.progress(e), &curriculum);
        let task = curriculum.task(e, &world.task);
        let scen = Scenario::from_set(ScenarioSet::Train, e, &world.area, &world.scenario);
        let version = core.weights_version();
        let mut pending = Vec::new();
        let mode = match policy.as_mut() {
            Some(p) if !core.in_warmup() => Mode::Sample(p, &mut act_rng),
            _ => Mode::Uniform(&mut act_rng),
        };
        let ep = run_episode(
            &mut env,
            &mut metrics,
            scen,
            task,
            mode,
            cut,
            |o, a, r, o2, d| {
                pending.push((*o, *a, r, *o2, d));
            },
        )?;
        for (o, a, r, o2, d) in pending {
            let (stats, published) = core.insert_and_learn(&o, &a, r, &o2, d, version)?;
            last = stats.unwrap_or(last);
            if let Some(w) = published {
                policy = Some(ActorPolicy::from_parts(
                    &w.arch.layer_sizes,
                    HeadKind::SquashedGaussian,
                    &w.params,
                    w.version,
                )?);
            }
        }
        core.end_episode();
        hist.push((
            ep.report.outcome == Outcome::Success,
            ep.report.served,
            ep.report.steps,
            ep.ret,
        ));
        e += 1;
        if e.is_multiple_of(20) {
            let n = hist.len().min(50);
            let w = &hist[hist.len() - n..];
            let succ = w.iter().filter(|h| h.0).count() as f64 / n as f64;
            let served = w.iter().map(|h| f64::from(h.1)).sum::<f64>() / n as f64;
            let steps = w.iter().map(|h| f64::from(h.2)).sum::<f64>() / n as f64;
            let ret = w.iter().map(|h| h.3).sum::<f64>() / n as f64;
            println!(
                "ep {e:5} steps {:7} upd {:6} α {:.3} H {:6.2} Q {:9.2} lq {:9.3} | last50: \
                 succ {:5.1}% served {:.2} len {:5.0} ret {:8.1} | c {:.2} {:.0} s",
                core.progress().env_steps,
                core.learner().updates(),
                core.learner().alpha().unwrap_or(0.0),
                last.entropy,
                last.qf1_mean,
                last.qf1_loss,
                100.0 * succ,
                served,
                steps,
                ret,
                curriculum.progress(e),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let w = core.publish_weights()?;
    let mut trained = ActorPolicy::from_parts(
        &w.arch.layer_sizes,
        HeadKind::SquashedGaussian,
        &w.params,
        w.version,
    )?;
    if let Ok(path) = std::env::var("LM_ACTOR_OUT") {
        let meta = proto::actor::ActorMeta {
            version: w.version,
            learner_step: core.learner().updates(),
            preset: Some(preset),
        };
        proto::actor::write_safetensors_file(
            &path,
            &w.arch.layer_sizes,
            HeadKind::SquashedGaussian,
            &w.params,
            &meta,
        )?;
        println!("actor: {path}");
    }
    let final_task = Task::final_for(&world);
    // Design choices are made on the validation set; the test set is for reported figures.
    let eval_set = match std::env::var("LM_SET").as_deref() {
        Ok("validation") => ScenarioSet::Validation,
        Ok("test") | Err(_) => ScenarioSet::Test,
        Ok(other) => anyhow::bail!("LM_SET must be `test` or `validation`, got `{other}`"),
    };
    let mut reports = Vec::new();
    for i in 0..n_eval {
        DUMP.store(
            i < 2 && std::env::var("LM_DUMP").is_ok(),
            std::sync::atomic::Ordering::Relaxed,
        );
        let scen = Scenario::from_set(eval_set, i, &world.area, &world.scenario);
        let ep = run_episode(
            &mut env,
            &mut metrics,
            scen,
            final_task,
            Mode::Mean(&mut trained),
            0,
            |_, _, _, _, _| {},
        )?;
        reports.push(ep.report);
    }
    let s = EvalSummary::from_reports(&reports, 25e6, 1e10);
    println!(
        "eval: episodes={} completion={:.3} served={:.2} steps_completed={} ee_completed={} \
         outcomes={:?} train_episodes={e} updates={} wall_s={:.0}",
        s.episodes,
        s.completion_rate,
        s.mean_served,
        s.mean_steps_completed
            .map_or("-".into(), |v| format!("{v:.1}")),
        s.mean_ee_completed_mbit_per_j
            .map_or("-".into(), |v| format!("{v:.3}")),
        s.outcomes,
        core.learner().updates(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
