//! `server train`: CG-SAC (paper Algorithm 1) driven by live onboard daemons over the
//! edge link. The server steps no training episode: it owns the episode counter and the
//! curriculum, sends each episode's task, learns from the transitions that come back,
//! publishes weights every K updates, and writes metrics and checkpoints. (It flies the
//! world model itself only for validations and for a profile's planner demonstrations,
//! [`crate::demos`].)
//!
//! [`profile`] is the profile schema; [`metrics`] what a run measures as it goes; this file
//! the loop.

mod metrics;
mod overlay;
mod profile;
mod progress;

use metrics::Window;
pub use metrics::{LagHistogram, SkippedInput, TrainSummary};
pub use overlay::{PROFILES_DIR, ResolvedProfile, profile_path};
pub use profile::{RunConfig, TrainProfile, ValidationRank};

use crate::config::ConfigError;
use crate::core::{CoreError, LearnerCore};
use crate::learner::UpdateStats;
use proto::link::{LinkConfig, LinkError, ServerLink};
use serde::{Deserialize, Serialize};
use shared::Preset;
use shared::scenario::ScenarioSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("edge link")]
    Link(#[from] LinkError),
    #[error("learner")]
    Core(#[from] CoreError),
    #[error("profile")]
    Config(#[from] ConfigError),
    #[error("profile `{path}`")]
    Profile {
        path: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error(
        "`{path}` already holds a checkpoint and would be overwritten; continue it with \
         `--resume {path}` (or `--resume-existing`), or choose another --out"
    )]
    WouldOverwrite { path: String },
    #[error("cannot write `{path}`")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

fn task_config(
    profile: &TrainProfile,
    episode: u64,
    progress: f64,
    exploration: proto::ExplorationMode,
) -> proto::TaskConfig {
    let task = profile.curriculum.task_at_progress(progress, &profile.task);
    let (preset, ablation) = (profile.run.preset, profile.run.ablation);
    proto::TaskConfig {
        task_id: episode + 1,
        actor: None,
        curriculum_episode: episode,
        curriculum: proto::Curriculum::from(&task),
        enforce_energy: task.enforce_energy,
        e_max_j: task.e_max_j,
        sensing_scale: task.sensing_scale,
        preset,
        ablation,
        interference: preset.world().channel.interference,
        scenario_seed: ScenarioSet::Train.seed(episode),
        exploration,
        episode_step_limit: profile.run.episode_step_limit,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Warmup {
    Collecting,
    Draining(Instant),
    Done,
}

/// Options of one `server train` run.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub profile: TrainProfile,
    pub link: LinkConfig,
    /// Run folder: `metrics.jsonl`, `checkpoint/`, `actor.safetensors`.
    pub out_dir: PathBuf,
    /// Continue from this checkpoint folder.
    pub resume: Option<PathBuf>,
    /// Comment lines heading the run folder's `profile.toml` (the profile chain and the
    /// `--set` lines, [`ResolvedProfile::header`]).
    pub profile_header: String,
}

/// `OUT/checkpoint` when it holds a checkpoint (what `--resume-existing` continues and what a
/// fresh run refuses to overwrite).
pub fn existing_checkpoint(out_dir: &Path) -> Option<PathBuf> {
    let dir = out_dir.join("checkpoint");
    dir.join(crate::checkpoint::LEARNER_FILE)
        .exists()
        .then_some(dir)
}

/// Writes the actor file `onboard fly --weights` reads, recording the run's preset.
fn export_actor(
    path: &Path,
    params: &crate::learner::ActorParams,
    version: u64,
    learner_step: u64,
    preset: Preset,
) -> Result<(), TrainError> {
    crate::weights::export_safetensors(path, params, version, learner_step, Some(preset)).map_err(
        |e| TrainError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(e.to_string()),
        },
    )
}

/// Summaries taken in per turn of the loop: enough to keep up with any fleet, few enough
/// that the transitions, the updates and the flow control get their turn in between. (An
/// unbounded inner loop let a free-running daemon's summaries keep the server from ever
/// draining transitions again: issue 14.)
const SUMMARIES_PER_TURN: usize = 8;

/// The fields of a learner config as (name, value) text, in key order.
fn toml_fields(c: &crate::config::LearnerConfig) -> Vec<(String, String)> {
    match toml::Value::try_from(c) {
        Ok(toml::Value::Table(t)) => t.into_iter().map(|(k, v)| (k, v.to_string())).collect(),
        _ => Vec::new(),
    }
}

/// How often the server repeats the current hold state (`Stop` or `Start`) to its daemons.
const HOLD_REFRESH: Duration = Duration::from_millis(250);

/// The best validated actor so far, kept in checkpoints (`extra.best_validation`).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct BestValidation {
    completion: f64,
    ee_completed_mbit_per_j: Option<f64>,
    steps_completed: Option<f64>,
    wall_s: f64,
    env_steps: u64,
    updates: u64,
    /// [`crate::validation::score`] of this validation (what a later one must beat, also
    /// after a resume).
    score: [f64; 3],
    /// The ranking `score` was taken under (checkpoints from before it existed: `ee`).
    #[serde(default)]
    rank: ValidationRank,
    /// The margin over the validation frontier, where one was flown.
    #[serde(default)]
    margin_mbit_per_j: Option<f64>,
    /// Sensing and rate satisfaction (what the service bars judge; checkpoints from before
    /// they were kept: none, which meets no bar above 0).
    #[serde(default)]
    sensing_satisfaction: Option<f64>,
    #[serde(default)]
    rate_satisfaction: Option<f64>,
}

impl BestValidation {
    /// Scores this validation again under `rank` / `ranking` from what it kept. Under
    /// `frontier_margin` and `paper_point` the kept fields give the score exactly (the
    /// frontier is flown again on the same scenarios), so it is always rescored: a resume
    /// may change the step limit or the service bars. Under `ee` only a change of ranking
    /// rescores, because the kept fields lack the all-episode EE a validation without a
    /// completed mission ranks by.
    fn rescore(
        &mut self,
        rank: ValidationRank,
        max_steps: f64,
        ranking: &crate::validation::Ranking,
    ) {
        if self.rank == rank && rank == ValidationRank::Ee {
            return;
        }
        let mut s = shared::EvalSummary::from_reports(&[], 1.0, 1.0);
        s.completion_rate = self.completion;
        s.mean_ee_completed_mbit_per_j = self.ee_completed_mbit_per_j;
        s.mean_ee_mbit_per_j = self.ee_completed_mbit_per_j.unwrap_or(0.0);
        s.mean_steps_completed = self.steps_completed;
        s.sensing_satisfaction = self.sensing_satisfaction;
        s.rate_satisfaction = self.rate_satisfaction;
        self.score = crate::validation::score(&s, max_steps, ranking);
        self.rank = rank;
    }
}

/// Train until a budget (episodes, environment steps, wall time) is reached, or `stop`.
pub fn train(opts: &TrainOptions, stop: &AtomicBool) -> Result<TrainSummary, TrainError> {
    let started = Instant::now();
    let profile = &opts.profile;
    let run = &profile.run;
    // Bad settings are an error here, not a panic in `task_config` later.
    profile.validate()?;
    let (preset, ablation) = (run.preset, run.ablation);
    let mut world = preset.world();
    world.task = profile.task.clone();
    let io = |path: &Path| {
        let p = path.display().to_string();
        move |source| TrainError::Io {
            path: p.clone(),
            source,
        }
    };
    let ckpt_dir = opts.out_dir.join("checkpoint");
    // A fresh run must not replace what an earlier run learned in the same folder.
    if opts.resume.is_none()
        && let Some(dir) = existing_checkpoint(&opts.out_dir)
    {
        return Err(TrainError::WouldOverwrite {
            path: dir.display().to_string(),
        });
    }
    std::fs::create_dir_all(&opts.out_dir).map_err(io(&opts.out_dir))?;
    let metrics_path = opts.out_dir.join("metrics.jsonl");
    let validation_path = opts.out_dir.join("validation.jsonl");
    let actor_path = opts.out_dir.join("actor.safetensors");
    let last_actor_path = opts.out_dir.join("actor-last.safetensors");
    let mut core = match &opts.resume {
        Some(dir) => {
            let core = LearnerCore::resume_from(dir, profile.learner.threads)?;
            // A resumed learner is the checkpoint's (its nets, optimisers and replay were
            // built with those settings); say so where the profile asks for others.
            let (ckpt, asked) = (core.config(), &profile.learner);
            if ckpt != asked {
                let differ: Vec<String> = toml_fields(ckpt)
                    .into_iter()
                    .zip(toml_fields(asked))
                    .filter(|(a, b)| a != b)
                    .map(|((k, a), (_, b))| format!("{k}: checkpoint {a}, profile {b}"))
                    .collect();
                tracing::warn!(
                    differences = %differ.join("; "),
                    "resuming with the checkpoint's [learner] settings; the profile's differ and are not applied"
                );
            }
            core
        }
        None => {
            profile.learner.device.available()?;
            LearnerCore::build(profile.learner.clone())
        }
    };
    // A fresh run starts its curves afresh; a resumed one continues them.
    let open_log = |path: &Path| {
        let mut o = std::fs::OpenOptions::new();
        o.create(true);
        if opts.resume.is_some() {
            o.append(true);
        } else {
            o.write(true).truncate(true);
        }
        o.open(path).map(std::io::BufWriter::new).map_err(io(path))
    };
    // The run's profile as it ran (`server curves` and readers of the run folder use it).
    let profile_path = opts.out_dir.join("profile.toml");
    let profile_text = toml::to_string(profile).map_err(|e| TrainError::Profile {
        path: profile_path.display().to_string(),
        source: Box::new(e),
    })?;
    let profile_text = format!("{}\n{profile_text}", opts.profile_header);
    std::fs::write(&profile_path, profile_text).map_err(io(&profile_path))?;
    let mut metrics = open_log(&metrics_path)?;
    let mut validation_log = open_log(&validation_path)?;
    if opts.resume.is_none() {
        // The untrained actor, so the main job can fly it beside the trained one.
        let initial = opts.out_dir.join("actor-initial.safetensors");
        let params = core.learner().actor_params().map_err(CoreError::from)?;
        export_actor(&initial, &params, 1, 0, preset)?;
    }
    let mut best: Option<BestValidation> = core
        .extra
        .get("best_validation")
        .and_then(|v| serde_json::from_value(v.clone()).ok());
    let validation_every = (run.validation_every_s > 0 && run.validation_scenarios > 0)
        .then(|| Duration::from_secs(run.validation_every_s));
    // The yardstick on the validation scenarios, for the margin every validation logs and
    // `frontier_margin` ranks by: the planner grid's upper envelope (192 settings, a few
    // seconds), and the hover-only line beside it (logged as `hover_margin`). Flown before
    // the link opens: a daemon's transitions would wait undrained meanwhile.
    let (validation_frontier, hover_frontier) = match validation_every {
        Some(_) => {
            let frontier_error = |e| TrainError::Profile {
                path: "<validation frontier>".into(),
                source: Box::new(e),
            };
            let n = run.validation_scenarios;
            let envelope =
                crate::validation::planner_envelope(&world, ablation, n).map_err(frontier_error)?;
            let hover =
                crate::validation::planner_frontier(&world, ablation, n).map_err(frontier_error)?;
            for p in &envelope {
                tracing::info!(
                    hover_steps = p.hover_steps,
                    steps = p.point.steps,
                    ee_mbit_per_j = p.point.ee_mbit_per_j,
                    completion = p.point.completion,
                    "validation envelope: a planner grid point on the validation scenarios"
                );
            }
            (envelope, hover)
        }
        None => (Vec::new(), Vec::new()),
    };
    let mut link = ServerLink::open(&opts.link)?;
    tracing::info!(
        run = %core.run(),
        resumed = opts.resume.is_some(),
        "learner run (its weights carry this identity; daemons compare versions within it)"
    );
    let mut episode = core.progress().episodes;
    let progress = |episode: u64, core: &LearnerCore| {
        profile
            .curriculum
            .progress_at(episode, core.progress().env_steps)
    };
    core.begin_episode(progress(episode, &core), &profile.curriculum);
    // Demonstrations (`[demonstrations]`): flown now under the current curriculum values,
    // and again as the curriculum moves (the rewards depend on its values).
    let demo_cfg = &profile.demonstrations;
    let mut demo_generation = 0u64;
    let fly_demos = |core: &mut LearnerCore, c: f64, generation: u64| -> Result<(), TrainError> {
        let task = profile.curriculum.task_at_progress(c, &profile.task);
        let first = crate::demos::FIRST_SCENARIO + generation * demo_cfg.episodes;
        // The search only once the curriculum has ended: before that the task moves within
        // seconds and the plain planner's missions are cheap.
        let (fly, what) = if demo_cfg.rollout && c >= 1.0 {
            let what = "demonstrations flown by the mission planner improved by rollout";
            (crate::demos::fly_rollout_demonstrations as FlyDemos, what)
        } else {
            let what = "demonstrations flown by the mission planner";
            (crate::demos::fly_demonstrations as FlyDemos, what)
        };
        let d = fly(&world, ablation, task, demo_cfg, first).map_err(demo_error)?;
        log_demo_set(&d, generation, c, what);
        core.set_demonstrations(d.replay);
        Ok(())
    };
    let mut demo_progress = f64::NAN;
    if demo_cfg.episodes > 0 {
        demo_progress = progress(episode, &core);
        fly_demos(&mut core, demo_progress, demo_generation)?;
    }
    // Radio labels on the current actor's own path (`radio_relabel_episodes`): flown now and
    // again every `radio_relabel_every_s`, each time with the then-current actor and task.
    let mut relabel_generation = 0u64;
    let relabel = |core: &mut LearnerCore, c: f64, generation: u64| -> Result<(), TrainError> {
        let task = profile.curriculum.task_at_progress(c, &profile.task);
        let n = demo_cfg.radio_relabel_episodes;
        let first = crate::demos::FIRST_RELABEL_SCENARIO + generation * n;
        let params = core.learner().actor_params().map_err(CoreError::from)?;
        let d =
            crate::demos::fly_radio_relabelled(&world, ablation, task, &params, n, first, demo_cfg)
                .map_err(demo_error)?;
        let what = "radio labels flown: the actor's path with the mission planner's radio";
        log_demo_set(&d, generation, c, what);
        core.set_radio_labels(d.replay);
        Ok(())
    };
    let relabel_every = std::time::Duration::from_secs_f64(demo_cfg.radio_relabel_every_s);
    let mut relabelled_at = std::time::Instant::now();
    if demo_cfg.radio_relabel_episodes > 0 {
        let c = progress(episode, &core);
        relabel(&mut core, c, relabel_generation)?;
    }
    // Recovery demonstrations (`recovery_episodes`): the actor flown up to each mission's
    // switch step, the planner taking over; flown now and again every `recovery_every_s`,
    // each time with the then-current actor (the one validations fly) and task.
    let mut recovery_generation = 0u64;
    let recover = |core: &mut LearnerCore, c: f64, generation: u64| -> Result<(), TrainError> {
        let task = profile.curriculum.task_at_progress(c, &profile.task);
        let n = demo_cfg.recovery_episodes;
        let first = crate::demos::FIRST_RECOVERY_SCENARIO + generation * n;
        let params = core.validated_actor_params()?;
        let d = crate::demos::fly_recovery_demonstrations(
            &world, ablation, task, &params, n, first, demo_cfg,
        )
        .map_err(demo_error)?;
        let what =
            "recovery demonstrations flown: the actor's missions taken over by the mission planner";
        log_demo_set(&d, generation, c, what);
        core.set_recovery_demonstrations(d.replay);
        Ok(())
    };
    let recovery_every = std::time::Duration::from_secs_f64(demo_cfg.recovery_every_s);
    let mut recovered_at = std::time::Instant::now();
    if demo_cfg.recovery_episodes > 0 {
        let c = progress(episode, &core);
        recover(&mut core, c, recovery_generation)?;
    }
    link.publish_weights(core.publish_weights()?);
    let mut exploration = core.exploration();
    link.publish_task(task_config(
        profile,
        episode,
        progress(episode, &core),
        exploration,
    ));

    // The bar counts what ends the run: seconds when there is a time budget, else episodes,
    // else environment steps.
    let (bar_len, bar_unit) = if run.time_budget_s > 0 {
        (run.time_budget_s, "s")
    } else if run.episodes > 0 {
        (run.episodes, "ep")
    } else {
        (run.env_steps, "steps")
    };
    let bar = if run.progress_bar {
        let b = indicatif::ProgressBar::new(bar_len);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {bar_unit} {{msg}}"
            ))
            .expect("static template")
            .progress_chars("=> "),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut progress_lines = progress::ProgressLines::new(run.progress_bar);
    let bar_position = |episode: u64, core: &LearnerCore| match bar_unit {
        "s" => started.elapsed().as_secs(),
        "ep" => episode,
        _ => core.progress().env_steps,
    };
    let mut window = Window {
        items: Default::default(),
    };
    let mut lag = LagHistogram::default();
    let mut buf = Vec::with_capacity(4096);
    let mut last_stats = UpdateStats::default();
    let mut updates_at_last_ep = 0u64;
    let mut time_at_last_ep = Instant::now();
    let mut paused = false;
    let mut hold_sent = Instant::now();
    let mut skipped = SkippedInput::default();
    let mut refusals_said = std::collections::HashSet::new();
    let mut warmup = if core.in_warmup() {
        Warmup::Collecting
    } else {
        Warmup::Done
    };
    let budget = (run.time_budget_s > 0).then(|| Duration::from_secs(run.time_budget_s));
    // How far through its budget the run is (the learning-rate schedule, `lr_final`): the
    // largest used fraction of the budgets that are on.
    let run_fraction = |episode: u64, core: &LearnerCore| {
        let mut f: f64 = 0.0;
        if run.episodes > 0 {
            f = f.max(episode as f64 / run.episodes as f64);
        }
        if run.env_steps > 0 {
            f = f.max(core.progress().env_steps as f64 / run.env_steps as f64);
        }
        if let Some(b) = budget {
            f = f.max(started.elapsed().as_secs_f64() / b.as_secs_f64());
        }
        f
    };
    let mut lr = core.set_run_fraction(run_fraction(episode, &core));
    let within_episodes = |episode: u64| run.episodes == 0 || episode < run.episodes;
    let within_steps =
        |core: &LearnerCore| run.env_steps == 0 || core.progress().env_steps < run.env_steps;
    let ranking = match run.validation_rank {
        ValidationRank::Ee => crate::validation::Ranking::Ee,
        ValidationRank::FrontierMargin => crate::validation::Ranking::FrontierMargin {
            frontier: validation_frontier.clone(),
            min_completion: run.validation_min_completion,
            min_sensing: run.validation_min_sensing,
            min_rate: run.validation_min_rate,
        },
        ValidationRank::PaperPoint => crate::validation::Ranking::PaperPoint {
            min_completion: run.validation_min_completion,
            min_sensing: run.validation_min_sensing,
            min_rate: run.validation_min_rate,
        },
    };
    // A checkpoint's best is scored again under this run's ranking from what it kept (its
    // summary), so that the first validation after a resume does not replace a better actor
    // only because the scales differ, nor keep one that misses bars this run sets.
    if let Some(b) = best.as_mut() {
        b.rescore(run.validation_rank, run.validation_max_steps, &ranking);
    }
    let mut last_validation = Instant::now();

    // Flies the current actor on the validation set, logs it, and exports it as
    // `actor.safetensors` when it is the best so far.
    let validate = |core: &mut LearnerCore,
                    best: &mut Option<BestValidation>,
                    log: &mut std::io::BufWriter<std::fs::File>|
     -> Result<(f64, Option<f64>), TrainError> {
        let params = core.validated_actor_params()?;
        let s = crate::validation::evaluate(&params, &world, ablation, run.validation_scenarios)
            .map_err(|e| TrainError::Profile {
                path: "<validation>".into(),
                source: Box::new(e),
            })?;
        let score = crate::validation::score(&s, run.validation_max_steps, &ranking);
        // `None` without a completed mission (the frontier is never empty here).
        let margin = crate::validation::frontier_margin(&s, &validation_frontier);
        let hover_margin = crate::validation::frontier_margin(&s, &hover_frontier);
        let improved = best.as_ref().is_none_or(|b| score > b.score);
        let wall_s = started.elapsed().as_secs_f64();
        let line = serde_json::json!({
            "wall_s": wall_s,
            "learner/env_steps": core.progress().env_steps,
            "learner/updates": core.learner().updates(),
            "episode": core.progress().episodes,
            "validation/scenarios": s.episodes,
            "validation/completion": s.completion_rate,
            "validation/served": s.mean_served,
            "validation/ee_mbit_per_j": s.mean_ee_mbit_per_j,
            "validation/ee_completed_mbit_per_j": s.mean_ee_completed_mbit_per_j,
            "validation/steps_completed": s.mean_steps_completed,
            "validation/mean_speed_mps": s.mean_speed_mps,
            "validation/frontier_margin_mbit_per_j": margin,
            "validation/hover_margin_mbit_per_j": hover_margin,
            "validation/rate_satisfaction": s.rate_satisfaction,
            "validation/sensing_satisfaction": s.sensing_satisfaction,
            "validation/best": improved,
            "validation/actor_average": core.config().actor_average_tau.is_some(),
        });
        writeln!(log, "{line}").map_err(io(&validation_path))?;
        log.flush().map_err(io(&validation_path))?;
        if improved {
            export_actor(
                &actor_path,
                &params,
                core.weights_version() + 1,
                core.learner().updates(),
                preset,
            )?;
            let b = BestValidation {
                completion: s.completion_rate,
                ee_completed_mbit_per_j: s.mean_ee_completed_mbit_per_j,
                steps_completed: s.mean_steps_completed,
                wall_s,
                env_steps: core.progress().env_steps,
                updates: core.learner().updates(),
                score,
                rank: run.validation_rank,
                margin_mbit_per_j: margin,
                sensing_satisfaction: s.sensing_satisfaction,
                rate_satisfaction: s.rate_satisfaction,
            };
            core.extra = serde_json::json!({ "best_validation": b });
            *best = Some(b);
        }
        Ok((s.completion_rate, s.mean_ee_completed_mbit_per_j))
    };

    while within_episodes(episode)
        && within_steps(&core)
        && !stop.load(Ordering::Relaxed)
        && budget.is_none_or(|b| started.elapsed() < b)
    {
        if !(warmup == Warmup::Done && core.can_update()) {
            link.wait(Duration::from_millis(2));
        }
        buf.clear();
        skipped.frame(link.drain_transitions(&mut buf))?;
        let version = core.weights_version();
        let run_id = core.run().id;
        for t in &buf {
            match core.insert(t) {
                Ok(()) => lag.record_acted(run_id, version, t.policy_run, t.policy_version),
                Err(CoreError::Replay(e)) => skipped.transition(&e),
                Err(e) => return Err(e.into()),
            }
        }
        // End of warm-up: hold the actors, take in what is in flight, and start the ratio
        // from there (a free-running actor overshoots the warm-up size by up to a receive
        // buffer; counted against the ratio, that would stall it for thousands of updates).
        match warmup {
            Warmup::Collecting if !core.in_warmup() => {
                if link
                    .send_command(&proto::Control::Stop { actor: None })
                    .is_ok_and(|d| d.is_delivered())
                {
                    paused = true;
                }
                warmup = Warmup::Draining(Instant::now());
            }
            Warmup::Draining(since) if since.elapsed() >= Duration::from_millis(100) => {
                core.rebase_warmup();
                warmup = Warmup::Done;
                last_validation = Instant::now();
            }
            _ => {}
        }
        // One update per turn keeps the link drained between updates.
        if warmup == Warmup::Done
            && let Some(s) = core.update()?
        {
            last_stats = s;
        }
        if core.weights_due() {
            link.publish_weights(core.publish_weights()?);
        }
        if core.exploration() != exploration {
            exploration = core.exploration();
            link.publish_task(task_config(
                profile,
                episode,
                progress(episode, &core),
                exploration,
            ));
        }
        // Flow control: hold the actors back while the learner is behind the ratio. The hold
        // is a state, not an edge: it is sent again every HOLD_REFRESH, so a daemon that
        // (re)joins, or one still held by a server that died, gets the current one at once.
        let want_hold = if warmup == Warmup::Done {
            core.inserts_over_limit()
        } else {
            paused
        };
        if want_hold != paused || hold_sent.elapsed() >= HOLD_REFRESH {
            let cmd = if want_hold {
                proto::Control::Stop { actor: None }
            } else {
                proto::Control::Start { actor: None }
            };
            let change = want_hold != paused;
            hold_sent = Instant::now();
            match link.send_command(&cmd) {
                Ok(d) if d.is_delivered() => {
                    if change {
                        tracing::debug!(hold = want_hold, "flow control");
                    }
                    paused = want_hold;
                }
                Ok(d) if change => tracing::warn!(
                    ?d,
                    hold = want_hold,
                    "flow-control command not delivered; retrying"
                ),
                Ok(_) => {}
                Err(e) => tracing::warn!(error = %e, "flow-control command failed; retrying"),
            }
        }
        if warmup == Warmup::Done
            && let Some(every) = validation_every
            && last_validation.elapsed() >= every
        {
            let (completion, ee) = validate(&mut core, &mut best, &mut validation_log)?;
            progress_lines.validated(completion, ee);
            last_validation = Instant::now();
        }
        // Telemetry: what the daemons refuse is said here, once per task.
        for _ in 0..SUMMARIES_PER_TURN {
            let Some(t) = skipped.frame(link.try_recv_telemetry())?.flatten() else {
                break;
            };
            if let Some(r) = &t.refused_task
                && refusals_said.insert((t.actor_id, r.task_id))
            {
                tracing::warn!(
                    actor = t.actor_id,
                    task = r.task_id,
                    reason = %r.reason,
                    "a daemon refused a task it cannot fly"
                );
            }
        }
        for _ in 0..SUMMARIES_PER_TURN {
            if !within_episodes(episode) {
                break;
            }
            let Some(s) = skipped.frame(link.try_recv_summary())?.flatten() else {
                break;
            };
            episode += 1;
            let success = s.outcome == proto::Outcome::Success;
            window.push(success, s.ee_mbit_per_j, u32::from(s.served));
            let updates = core.learner().updates();
            let dt = time_at_last_ep.elapsed().as_secs_f64().max(1e-9);
            let ups = (updates - updates_at_last_ep) as f64 / dt;
            updates_at_last_ep = updates;
            time_at_last_ep = Instant::now();
            // What the episode ran with (its task may be a few episodes old), and where
            // the curriculum stands now.
            let c_now = progress(episode, &core);
            let mut line = serde_json::json!({
                "episode": episode - 1,
                "actor": s.actor_id,
                "outcome": format!("{:?}", s.outcome),
                "served": s.served,
                "steps": s.steps,
                "ee_mbit_per_j": s.ee_mbit_per_j,
                "mean_speed_mps": s.mean_speed_mps,
                "return": s.episode_return,
                "charts/completion_100": window.completion(),
                "charts/ee_100": window.ee(),
                "charts/served_100": window.served(),
                "curriculum/progress": c_now,
                "curriculum/r_min_bps": s.curriculum.r_min_bps,
                "curriculum/gamma_sens": s.curriculum.gamma_sens,
                "curriculum/d_th_m": s.curriculum.d_th_m,
                "curriculum/w_pen": s.curriculum.w_pen,
                "curriculum/alpha_min": profile.curriculum.alpha_min(c_now),
                "policy/lag_min": version.saturating_sub(s.policy_versions.last),
                "policy/lag_max": version.saturating_sub(s.policy_versions.first),
                "learner/updates": updates,
                "learner/updates_per_s": ups,
                "learner/env_steps": core.progress().env_steps,
                "learner/weights_version": core.weights_version(),
                "wall_s": started.elapsed().as_secs_f64(),
            });
            for (k, v) in last_stats.named() {
                line[k] = serde_json::json!(v);
            }
            line["alpha"] = serde_json::json!(last_stats.alpha_next);
            line["learner/lr"] = serde_json::json!(lr);
            writeln!(metrics, "{line}").map_err(io(&metrics_path))?;
            bar.set_message(format!(
                "done(100) {:.0}%  served(100) {:.2}  EE(100) {:.3} Mbit/J  α {:.3}  {:.0} upd/s",
                100.0 * window.completion(),
                window.served(),
                window.ee(),
                last_stats.alpha_next,
                ups
            ));
            if core.end_episode() {
                metrics.flush().map_err(io(&metrics_path))?;
                core.save_checkpoint(&ckpt_dir)?;
            }
            let c = progress(episode, &core);
            if demo_cfg.episodes > 0
                && (c - demo_progress >= demo_cfg.refresh_progress
                    || (c >= 1.0 && demo_progress < 1.0))
            {
                demo_generation += 1;
                demo_progress = c;
                fly_demos(&mut core, c, demo_generation)?;
            }
            if demo_cfg.radio_relabel_episodes > 0 && relabelled_at.elapsed() >= relabel_every {
                relabel_generation += 1;
                relabelled_at = std::time::Instant::now();
                relabel(&mut core, c, relabel_generation)?;
            }
            if demo_cfg.recovery_episodes > 0 && recovered_at.elapsed() >= recovery_every {
                recovery_generation += 1;
                recovered_at = std::time::Instant::now();
                recover(&mut core, c, recovery_generation)?;
            }
            core.begin_episode(c, &profile.curriculum);
            lr = core.set_run_fraction(run_fraction(episode, &core));
            link.publish_task(task_config(profile, episode, c, exploration));
        }
        bar.set_position(bar_position(episode, &core));
        progress_lines.tick(
            started.elapsed(),
            episode,
            core.progress().env_steps,
            core.learner().updates(),
        );
    }
    bar.finish();
    // Count what reached this server: summaries first (they say how far each stream was
    // sent), then the transitions sent before them. Bounded: the daemons keep flying (the
    // send window stops them once nothing is acknowledged any more).
    for _ in 0..1024 {
        if skipped
            .frame(link.try_recv_summary())?
            .is_some_and(|s| s.is_none())
        {
            break;
        }
    }
    buf.clear();
    skipped.frame(link.drain_transitions(&mut buf))?;
    metrics.flush().map_err(io(&metrics_path))?;
    // The last actor is a candidate too.
    if validation_every.is_some() && warmup == Warmup::Done {
        validate(&mut core, &mut best, &mut validation_log)?;
    }
    core.save_checkpoint(&ckpt_dir)?;
    let params = core.validated_actor_params()?;
    let version = core.weights_version() + 1;
    export_actor(
        &last_actor_path,
        &params,
        version,
        core.learner().updates(),
        preset,
    )?;
    if best.is_none() {
        // No validation ran: the last actor is the one to fly.
        export_actor(
            &actor_path,
            &params,
            version,
            core.learner().updates(),
            preset,
        )?;
    }
    let link_counters = link.counters();
    Ok(TrainSummary {
        episodes: episode,
        env_steps: core.progress().env_steps,
        updates: core.learner().updates(),
        weights_version: core.weights_version(),
        wall_s: started.elapsed().as_secs_f64(),
        completion_last_100: window.completion(),
        ee_last_100: window.ee(),
        transitions_lost: link_counters.transitions_lost,
        transitions_dropped_onboard: link_counters.transitions_dropped_onboard,
        input_skipped: skipped,
        transport_errors: link_counters.transport_errors,
        transitions_off_policy: core.off_policy_discarded(),
        run: core.run(),
        policy_lag: lag,
        validation_completion: best.as_ref().map(|b| b.completion),
        best_validation_at_s: best.as_ref().map(|b| b.wall_s),
        validation_margin: best.as_ref().and_then(|b| b.margin_mbit_per_j),
        actor_path,
        checkpoint_dir: ckpt_dir,
    })
}

/// A demonstration set that could not be flown, as a training error.
fn demo_error(e: crate::demos::DemoError) -> TrainError {
    TrainError::Profile {
        path: "<demonstrations>".into(),
        source: Box::new(e),
    }
}

/// Logs what a demonstration set holds (`what` says which set).
/// [`crate::demos::fly_demonstrations`] or its rollout twin.
type FlyDemos = fn(
    &shared::WorldConfig,
    shared::Ablation,
    shared::Task,
    &crate::demos::DemonstrationConfig,
    u64,
) -> Result<crate::demos::DemoSet, crate::demos::DemoError>;

fn log_demo_set(d: &crate::demos::DemoSet, generation: u64, c: f64, what: &str) {
    tracing::info!(
        generation,
        curriculum_progress = c,
        missions = d.summary.episodes,
        transitions = d.replay.len(),
        completion = d.summary.completion_rate,
        steps_completed = d.summary.mean_steps_completed,
        ee_completed_mbit_per_j = d.summary.mean_ee_completed_mbit_per_j,
        "{what}"
    );
}

#[cfg(test)]
mod overwrite_guard {
    use super::*;

    /// A fresh run into a folder that holds a checkpoint stops before it touches anything
    /// (and before it opens the link), naming the checkpoint and how to continue it.
    #[test]
    fn fresh_run_refuses_to_overwrite_a_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let ckpt = dir.path().join("checkpoint");
        std::fs::create_dir_all(&ckpt).unwrap();
        std::fs::write(ckpt.join(crate::checkpoint::LEARNER_FILE), b"learned").unwrap();
        let opts = TrainOptions {
            profile: TrainProfile::default(),
            profile_header: String::new(),
            link: LinkConfig::new(proto::link::Fleet::new("overwrite-guard").unwrap()),
            out_dir: dir.path().to_path_buf(),
            resume: None,
        };
        let err = train(&opts, &AtomicBool::new(false)).unwrap_err();
        assert!(matches!(err, TrainError::WouldOverwrite { .. }), "{err}");
        assert!(err.to_string().contains("--resume"), "{err}");
        assert_eq!(
            std::fs::read(ckpt.join(crate::checkpoint::LEARNER_FILE)).unwrap(),
            b"learned"
        );
        assert!(!dir.path().join("metrics.jsonl").exists());
    }
}

#[cfg(test)]
mod best_validation {
    use super::*;
    use crate::frontier::{FrontierPoint, PlanePoint};
    use crate::validation::Ranking;

    fn kept(sensing: Option<f64>) -> BestValidation {
        BestValidation {
            completion: 1.0,
            ee_completed_mbit_per_j: Some(0.62),
            steps_completed: Some(100.0),
            wall_s: 600.0,
            env_steps: 1,
            updates: 1,
            score: [0.95, 0.02, 1.0],
            rank: ValidationRank::FrontierMargin,
            margin_mbit_per_j: Some(0.02),
            sensing_satisfaction: sensing,
            rate_satisfaction: Some(1.0),
        }
    }

    fn ranking(min_sensing: f64) -> Ranking {
        Ranking::FrontierMargin {
            frontier: vec![FrontierPoint {
                hover_steps: 0,
                point: PlanePoint {
                    steps: 100.0,
                    ee_mbit_per_j: 0.6,
                    completion: 1.0,
                },
            }],
            min_completion: 0.95,
            min_sensing,
            min_rate: 0.0,
        }
    }

    /// A resumed run that sets a sensing bar judges the checkpoint's best by it: one kept
    /// before the bar (or without a sensing figure) no longer outranks a validation that
    /// meets it; without the bar its score is what it was.
    #[test]
    fn a_resume_judges_the_kept_best_by_this_runs_bars() {
        let rank = ValidationRank::FrontierMargin;
        let mut b = kept(Some(0.90));
        b.rescore(rank, 105.0, &ranking(0.0));
        assert!((b.score[1] - 0.02).abs() < 1e-12, "{:?}", b.score);
        b.rescore(rank, 105.0, &ranking(0.95));
        assert!(b.score[1] < -900.0, "{:?}", b.score);
        let mut old = kept(None);
        old.rescore(rank, 105.0, &ranking(0.95));
        assert!(old.score[1] < -900.0, "{:?}", old.score);
        let mut ok = kept(Some(0.97));
        ok.rescore(rank, 105.0, &ranking(0.95));
        assert!((ok.score[1] - 0.02).abs() < 1e-12, "{:?}", ok.score);
        // Under `ee` a best kept under `ee` keeps its score.
        let mut ee = kept(Some(0.90));
        ee.rank = ValidationRank::Ee;
        ee.score = [1.0, 0.5, -100.0];
        ee.rescore(ValidationRank::Ee, 105.0, &Ranking::Ee);
        assert_eq!(ee.score, [1.0, 0.5, -100.0]);
    }
}
