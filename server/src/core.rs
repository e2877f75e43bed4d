//! The transport-agnostic learner loop of Algorithm 1 (paper §IV-B): replay, rate limiter,
//! learner, weight publication, curriculum-synchronised α floor, checkpoints. The server's
//! transport (onboard daemons over iceoryx2) drives it:
//!
//! ```text
//! for each received transition t:   core.insert(&t)?
//! while core.can_update():          let stats = core.update()?;   // log stats.named()
//! if core.weights_due():            publish(core.publish_weights()?)
//! at an episode start:              core.begin_episode(c, &curriculum)   // sets α_min(c)
//! at an episode end:                if core.end_episode() { core.save_checkpoint(dir)? }
//! on Ctrl-C:                        core.save_checkpoint(dir)?
//! ```
//!
//! Actors should act uniformly at random while [`LearnerCore::in_warmup`]
//! ([`LearnerCore::exploration`] gives the mode to send them).

use std::path::Path;

use shared::CurriculumConfig;

use crate::checkpoint::{self, CheckpointError, CheckpointMeta, Progress};
use crate::config::LearnerConfig;
use crate::learner::{Learner, LearnerError, UpdateStats};
use crate::replay::{RateLimiter, Replay, ReplayError};
use crate::rng::Rng;

/// Failures of the learner loop.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// From the learner.
    #[error(transparent)]
    Learner(#[from] LearnerError),
    /// From the replay.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// From reading or writing a checkpoint.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The actor average (`actor_average_tau`) is not the actor's size.
    #[error("the actor average holds {average} values, the actor {actor}")]
    AverageSize {
        /// Values in the average.
        average: usize,
        /// Values in the actor.
        actor: usize,
    },
    /// A checkpoint that does not belong to this run.
    #[error("checkpoint in {dir}: {reason}")]
    Mismatch {
        /// The checkpoint directory.
        dir: String,
        /// What differs.
        reason: String,
    },
}

/// Replay + rate limiter + learner + publication and checkpoint cadence.
#[derive(Debug)]
pub struct LearnerCore {
    cfg: LearnerConfig,
    device: tch::Device,
    learner: Box<dyn Learner>,
    replay: Replay,
    limiter: RateLimiter,
    sample_rng: Rng,
    batch_buf: Vec<f32>,
    progress: Progress,
    weights_version: u64,
    last_published_update: u64,
    episodes_since_checkpoint: u64,
    last_checkpoint: std::time::Instant,
    /// This run's identity: drawn fresh, kept by checkpoints, a new epoch per resume. The
    /// weights it publishes carry it, so daemons compare versions within it.
    run: proto::RunIdentity,
    /// Free-form loop state saved with checkpoints.
    pub extra: serde_json::Value,
    /// On-policy learners (PPO): the current policy's transitions since the last round (not
    /// checkpointed: a resumed run collects a new rollout).
    rollout: Vec<proto::Transition>,
    /// On-policy learners: transitions taken in but not learned from, because an earlier
    /// policy version (or another run) chose their actions, or the rollout was full.
    off_policy_discarded: u64,
    /// Demonstrations (`demo_fraction` of every batch, see [`crate::demos`]); not
    /// checkpointed: the training loop flies them again on a resume.
    demos: Option<Replay>,
    demo_buf: Vec<f32>,
    /// Radio labels on the actor's own path (`[demonstrations] radio_relabel_episodes`):
    /// demonstration rows too, whose flight the actor does not clone; not checkpointed.
    radio_labels: Option<Replay>,
    /// Recovery demonstrations (`[demonstrations] recovery_episodes`): the planner's steps
    /// after it took over the actor's missions, cloned in full like the demonstrations; not
    /// checkpointed.
    recovery: Option<Replay>,
    /// The Polyak average of the actor's parameters (`actor_average_tau`), in
    /// [`crate::learner::ActorParams::params`]'s layout; `None` until the first update.
    actor_average: Option<Vec<f32>>,
}

/// The checkpoint tensor that holds [`LearnerCore`]'s actor average (beside the learner's).
const ACTOR_AVERAGE_TENSOR: &str = "core.actor_average";

impl LearnerCore {
    /// A core around any learner built for `cfg` on `device`.
    pub fn new(cfg: LearnerConfig, device: tch::Device, learner: Box<dyn Learner>) -> Self {
        Self {
            replay: Replay::new(cfg.replay_capacity),
            limiter: RateLimiter::for_learner(&cfg),
            sample_rng: Rng::derived(cfg.seed, 3),
            batch_buf: Vec::new(),
            progress: Progress::default(),
            weights_version: 0,
            last_published_update: 0,
            episodes_since_checkpoint: 0,
            last_checkpoint: std::time::Instant::now(),
            run: proto::RunIdentity::fresh(),
            extra: serde_json::Value::Null,
            rollout: Vec::new(),
            off_policy_discarded: 0,
            demos: None,
            demo_buf: Vec::new(),
            radio_labels: None,
            recovery: None,
            actor_average: None,
            device,
            learner,
            cfg,
        }
    }

    /// A core around the learner `cfg.algorithm` names (SAC / CG-SAC, TD3, DDPG): sets the
    /// thread count, resolves `cfg.device`.
    pub fn build(cfg: LearnerConfig) -> Self {
        if cfg.threads > 0 {
            tch::set_num_threads(cfg.threads as i32);
        }
        let device = cfg.device.resolve();
        let learner = crate::learner::build(&cfg, device);
        Self::new(cfg, device, learner)
    }

    /// The configuration.
    pub fn config(&self) -> &LearnerConfig {
        &self.cfg
    }
    /// The learner.
    pub fn learner(&self) -> &dyn Learner {
        self.learner.as_ref()
    }
    /// The device the learner runs on.
    pub fn device(&self) -> tch::Device {
        self.device
    }
    /// The replay.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }
    /// Episodes and steps so far.
    pub fn progress(&self) -> Progress {
        self.progress
    }
    /// The last published weights version (0: none yet).
    pub fn weights_version(&self) -> u64 {
        self.weights_version
    }

    /// On-policy learners: transitions discarded as another policy's (see
    /// [`LearnerCore::insert`]).
    pub fn off_policy_discarded(&self) -> u64 {
        self.off_policy_discarded
    }

    /// Stores one transition from any actor. An on-policy learner (PPO) keeps it only if the
    /// weights it last published chose its action and its rollout is not yet full, and
    /// counts the rest as discarded.
    pub fn insert(&mut self, t: &proto::Transition) -> Result<(), CoreError> {
        if let Some(n) = self.learner.rollout_size() {
            let finite = t
                .obs
                .iter()
                .chain(&t.next_obs)
                .chain(&t.action)
                .all(|v| v.is_finite())
                && t.reward.total.is_finite();
            if !finite {
                return Err(CoreError::Replay(crate::replay::ReplayError::NonFinite {
                    column: 0,
                }));
            }
            self.progress.env_steps += 1;
            // A full rollout waits for its round; what comes meanwhile is not learned from
            // (after the round it is an old policy's).
            if t.policy_run == self.run.id
                && t.policy_version == self.weights_version
                && self.rollout.len() < n
            {
                self.rollout.push(t.clone());
            } else {
                self.off_policy_discarded += 1;
            }
            return Ok(());
        }
        self.replay.push_transition(t)?;
        self.limiter.on_insert(1);
        self.progress.env_steps += 1;
        Ok(())
    }

    /// Stores one transition given by its parts (in-process loops, tests).
    pub fn insert_parts(
        &mut self,
        obs: &[f32; shared::OBS_DIM],
        action: &[f32; shared::ACT_DIM],
        reward: f32,
        next_obs: &[f32; shared::OBS_DIM],
        terminated: bool,
        policy_version: u64,
    ) -> Result<(), CoreError> {
        self.replay
            .push(obs, action, reward, next_obs, terminated, policy_version)?;
        self.limiter.on_insert(1);
        self.progress.env_steps += 1;
        Ok(())
    }

    /// In-process loops (examples, checks): stores one transition, runs every update the
    /// rate limiter now allows, and publishes the actor when it is due. Returns the last
    /// update's statistics (if one ran) and the published weights (if any).
    #[allow(clippy::too_many_arguments)]
    pub fn insert_and_learn(
        &mut self,
        obs: &[f32; shared::OBS_DIM],
        action: &[f32; shared::ACT_DIM],
        reward: f32,
        next_obs: &[f32; shared::OBS_DIM],
        terminated: bool,
        policy_version: u64,
    ) -> Result<(Option<UpdateStats>, Option<proto::weights::ActorWeights>), CoreError> {
        self.insert_parts(obs, action, reward, next_obs, terminated, policy_version)?;
        let mut last = None;
        while let Some(s) = self.update()? {
            last = Some(s);
        }
        let weights = if self.weights_due() {
            Some(self.publish_weights()?)
        } else {
            None
        };
        Ok((last, weights))
    }

    /// Whether actors should still act uniformly at random.
    pub fn in_warmup(&self) -> bool {
        // PPO has no uniform warm-up: its first rollout is its untrained policy's.
        self.learner.rollout_size().is_none()
            && (self.limiter.in_warmup() || self.replay.len() < self.cfg.batch_size)
    }

    /// The exploration mode to send to actors now.
    pub fn exploration(&self) -> proto::ExplorationMode {
        if self.in_warmup() {
            proto::ExplorationMode::Uniform
        } else {
            self.learner.exploration()
        }
    }

    /// Counts everything inserted so far as warm-up data: the update-to-data ratio starts
    /// from here. The training loop calls it once, after it has held the actors and
    /// drained the frames in flight at the end of the warm-up.
    pub fn rebase_warmup(&mut self) {
        self.limiter.rebase_warmup(self.limiter.counters().0);
    }

    /// Whether the rate limiter allows one more update now.
    pub fn can_update(&self) -> bool {
        if let Some(n) = self.learner.rollout_size() {
            return self.rollout.len() >= n;
        }
        !self.in_warmup() && self.limiter.can_sample(self.cfg.batch_size as u64)
    }

    /// Whether the learner is so far behind the data that actors should be held back
    /// (Reverb's insert side of the limiter; advisory).
    pub fn inserts_over_limit(&self) -> bool {
        // On-policy: the daemons never wait; what an old policy flies is discarded, counted.
        self.learner.rollout_size().is_none() && !self.limiter.can_insert(0)
    }

    /// Replaces the demonstrations batches draw `demo_fraction` of their rows from.
    pub fn set_demonstrations(&mut self, demos: Replay) {
        self.demos = Some(demos);
    }

    /// The demonstrations held, if any.
    pub fn demonstrations(&self) -> Option<&Replay> {
        self.demos.as_ref()
    }

    /// Replaces the radio labels on the actor's own path ([`crate::demos::fly_radio_relabelled`]).
    pub fn set_radio_labels(&mut self, labels: Replay) {
        self.radio_labels = Some(labels);
    }

    /// The radio labels held, if any.
    pub fn radio_labels(&self) -> Option<&Replay> {
        self.radio_labels.as_ref()
    }

    /// Replaces the recovery demonstrations ([`crate::demos::fly_recovery_demonstrations`]).
    pub fn set_recovery_demonstrations(&mut self, recovery: Replay) {
        self.recovery = Some(recovery);
    }

    /// The recovery demonstrations held, if any.
    pub fn recovery_demonstrations(&self) -> Option<&Replay> {
        self.recovery.as_ref()
    }

    /// Rows of a batch of `n` drawn from the demonstrations, recovery demonstrations and
    /// radio labels together: `demo_fraction · n`, rounded, at least one replay row; 0
    /// without any of them.
    fn demo_rows(&self, n: usize) -> usize {
        let held = |r: &Option<Replay>| r.as_ref().map_or(0, Replay::len);
        let sets = held(&self.demos) + held(&self.recovery) + held(&self.radio_labels);
        if sets > 0 && self.cfg.demo_fraction > 0.0 {
            ((self.cfg.demo_fraction * n as f64).round() as usize).min(n.saturating_sub(1))
        } else {
            0
        }
    }

    /// `k` demonstration rows split between the demonstrations, the recovery demonstrations
    /// and the radio labels, each by its share of the rows the three hold (rounded; the
    /// demonstrations take what rounding leaves).
    fn shares(&self, k: usize) -> (usize, usize, usize) {
        let held = |r: &Option<Replay>| r.as_ref().map_or(0, Replay::len);
        let (d, c, r) = (
            held(&self.demos),
            held(&self.recovery),
            held(&self.radio_labels),
        );
        let all = d + c + r;
        if all == 0 {
            return (0, 0, 0);
        }
        let part = |x: usize| ((k * x) as f64 / all as f64).round() as usize;
        // Rounding both up can pass k by one: the radio labels give it back. Without
        // demonstrations the two shares' rounding never leaves a row over for them.
        let c_rows = part(c).min(k);
        let r_rows = part(r).min(k - c_rows);
        (k - c_rows - r_rows, c_rows, r_rows)
    }

    /// One update if the limiter allows it (`None` otherwise).
    pub fn update(&mut self) -> Result<Option<UpdateStats>, CoreError> {
        if !self.can_update() {
            return Ok(None);
        }
        if self.learner.rollout_size().is_some() {
            let stats = self.learner.learn_rollout(&self.rollout)?;
            self.rollout.clear();
            return Ok(Some(stats));
        }
        let n = self.cfg.batch_size;
        let k = self.demo_rows(n);
        let batch = if k > 0 {
            // The replay's rows first, then the planner's demonstrations and the recovery
            // ones, the radio labels last (`Batch::demos`, `Batch::radio_only`).
            let (d, c, r) = self.shares(k);
            let versions =
                self.replay
                    .sample_rows(&mut self.sample_rng, n - k, &mut self.batch_buf);
            for (set, rows) in [
                (&self.demos, d),
                (&self.recovery, c),
                (&self.radio_labels, r),
            ] {
                if let Some(set) = set.as_ref().filter(|_| rows > 0) {
                    set.sample_rows(&mut self.sample_rng, rows, &mut self.demo_buf);
                    self.batch_buf.extend_from_slice(&self.demo_buf);
                }
            }
            let mut b = crate::replay::Batch::from_rows(&self.batch_buf, self.device);
            b.versions = versions;
            b.demos = k as i64;
            b.radio_only = r as i64;
            b
        } else {
            self.replay
                .sample(&mut self.sample_rng, n, self.device, &mut self.batch_buf)
        };
        self.limiter.on_sample(n as u64);
        let stats = self.learner.update(&batch)?;
        self.average_actor()?;
        Ok(Some(stats))
    }

    /// Moves the actor average `actor_average_tau` of the way to the actor just updated
    /// (the first update starts it at the actor).
    fn average_actor(&mut self) -> Result<(), CoreError> {
        let Some(tau) = self.cfg.actor_average_tau else {
            return Ok(());
        };
        let live = self.learner.actor_params()?.params;
        match &mut self.actor_average {
            Some(avg) if avg.len() == live.len() => {
                let tau = tau as f32;
                for (a, x) in avg.iter_mut().zip(&live) {
                    *a += tau * (x - *a);
                }
            }
            slot => *slot = Some(live),
        }
        Ok(())
    }

    /// The actor the validations fly and the exports write: the Polyak average of the actor
    /// (`actor_average_tau`) once an update has run, else the live actor.
    pub fn validated_actor_params(&self) -> Result<crate::learner::ActorParams, CoreError> {
        let mut p = self.learner.actor_params()?;
        if let Some(avg) = &self.actor_average {
            // Never the live actor in the average's place unannounced: a validation or an
            // export would fly another actor than the one it names.
            if avg.len() != p.params.len() {
                return Err(CoreError::AverageSize {
                    average: avg.len(),
                    actor: p.params.len(),
                });
            }
            p.params.clone_from(avg);
        }
        Ok(p)
    }

    /// Whether `weights_publish_every` updates passed since the last publication.
    pub fn weights_due(&self) -> bool {
        if self.learner.rollout_size().is_some() {
            // After every round: the next rollout must be the new policy's.
            return self.learner.updates() > self.last_published_update;
        }
        self.learner.updates() >= self.last_published_update + self.cfg.weights_publish_every
    }

    /// The current actor as the next weights version (increments the version).
    pub fn publish_weights(&mut self) -> Result<proto::weights::ActorWeights, CoreError> {
        let p = self.learner.actor_params()?;
        self.weights_version += 1;
        self.last_published_update = self.learner.updates();
        Ok(
            crate::weights::to_actor_weights(&p, self.weights_version, self.last_published_update)
                .with_run(self.run),
        )
    }

    /// This run's identity (`proto::RunIdentity`).
    pub fn run(&self) -> proto::RunIdentity {
        self.run
    }

    /// The run is `fraction` of the way through its budget: the learning rate of the schedule
    /// (`lr_final`; nothing changes without it). Returns the rate in force.
    pub fn set_run_fraction(&mut self, fraction: f64) -> f64 {
        let lr = self.cfg.lr_at(fraction);
        if self.cfg.lr_final.is_some() {
            self.learner.set_learning_rate(lr);
        }
        lr
    }

    /// Starts an episode at curriculum progress `progress` (Algorithm 1 line 7: α_min from
    /// the phase). With `use_alpha_floor = false` (vanilla SAC) the floor stays off.
    pub fn begin_episode(&mut self, progress: f64, curriculum: &CurriculumConfig) {
        let floor = if self.cfg.use_alpha_floor {
            curriculum.alpha_min(progress)
        } else {
            0.0
        };
        self.learner.set_alpha_floor(floor);
    }

    /// Counts a finished episode; returns whether a checkpoint is due
    /// (`checkpoint_every_episodes` episodes or `checkpoint_every_s` seconds since the last).
    pub fn end_episode(&mut self) -> bool {
        self.progress.episodes += 1;
        self.episodes_since_checkpoint += 1;
        let (every_ep, every_s) = (
            self.cfg.checkpoint_every_episodes,
            self.cfg.checkpoint_every_s,
        );
        (every_ep > 0 && self.episodes_since_checkpoint >= every_ep)
            || (every_s > 0 && self.last_checkpoint.elapsed().as_secs() >= every_s)
    }

    /// Writes a checkpoint into `dir` (atomically, see [`crate::checkpoint`]).
    pub fn save_checkpoint(&mut self, dir: &Path) -> Result<(), CoreError> {
        let mut state = self.learner.state()?;
        if let Some(avg) = &self.actor_average {
            state.tensors.insert(
                ACTOR_AVERAGE_TENSOR.to_owned(),
                tch::Tensor::from_slice(avg),
            );
        }
        let meta = CheckpointMeta {
            format: checkpoint::FORMAT.to_owned(),
            learner: self.learner.name().to_owned(),
            learner_meta: serde_json::Value::Null,
            progress: self.progress,
            weights_version: self.weights_version,
            last_published_update: self.last_published_update,
            sample_rng: self.sample_rng.state(),
            limiter: self.limiter.counters(),
            limiter_min_size: Some(self.limiter.min_size()),
            replay_file: None,
            config: self.cfg.clone(),
            run: Some(self.run),
            extra: self.extra.clone(),
        };
        let replay = self.cfg.checkpoint_replay.then(|| self.replay.state());
        checkpoint::save(dir, &meta, &state, replay.as_ref())?;
        self.episodes_since_checkpoint = 0;
        self.last_checkpoint = std::time::Instant::now();
        Ok(())
    }

    /// Continues the run saved in `dir` with a freshly built `learner` of the same kind
    /// (`--resume DIR`). The checkpoint's configuration is used; `threads` and `device`
    /// may differ from it.
    pub fn resume(
        dir: &Path,
        device: tch::Device,
        mut learner: Box<dyn Learner>,
        threads: usize,
    ) -> Result<Self, CoreError> {
        let (meta, mut state, replay) = checkpoint::load(dir, true)?;
        let actor_average = take_actor_average(&mut state)?;
        let mismatch = |reason: String| CoreError::Mismatch {
            dir: dir.display().to_string(),
            reason,
        };
        if meta.learner != learner.name() {
            return Err(mismatch(format!(
                "written by learner {:?}, resuming with {:?}",
                meta.learner,
                learner.name()
            )));
        }
        learner.load_state(&state)?;
        let mut cfg = meta.config.clone();
        cfg.threads = threads;
        let mut core = Self::new(cfg, device, learner);
        if let Some(r) = &replay {
            core.replay.restore(r)?;
        }
        core.sample_rng = Rng::from_state(meta.sample_rng);
        let (inserts, samples) = meta.limiter;
        if replay.is_some() {
            core.limiter.set_counters(inserts, samples);
            if let Some(min) = meta.limiter_min_size {
                core.limiter.rebase_warmup(min);
            }
        }
        // Without the replay the limiter starts over (a new warm-up fills the ring).
        core.progress = meta.progress;
        core.weights_version = meta.weights_version;
        core.last_published_update = meta.last_published_update;
        // The same run, one epoch on; a checkpoint from before run identities starts one.
        core.run = meta
            .run
            .map_or_else(proto::RunIdentity::fresh, |r| r.resumed());
        core.extra = meta.extra;
        core.set_actor_average(actor_average, dir)?;
        Ok(core)
    }

    /// Restores a checkpoint's actor average, refusing one that is not this actor's size.
    fn set_actor_average(&mut self, avg: Option<Vec<f32>>, dir: &Path) -> Result<(), CoreError> {
        if let Some(a) = &avg {
            let n = self.learner.actor_params()?.params.len();
            if a.len() != n {
                return Err(CoreError::Mismatch {
                    dir: dir.display().to_string(),
                    reason: format!(
                        "its actor average ({ACTOR_AVERAGE_TENSOR}) holds {} values, the \
                         actor {n}",
                        a.len()
                    ),
                });
            }
        }
        self.actor_average = avg;
        Ok(())
    }

    fn resume_without_replay(dir: &Path) -> Result<Self, CoreError> {
        let (mut meta, mut state, _) = checkpoint::load(dir, false)?;
        let actor_average = take_actor_average(&mut state)?;
        meta.config.replay_capacity = meta.config.batch_size;
        meta.config.warmup_steps = 0;
        let device = tch::Device::Cpu;
        let mut learner = crate::learner::build(&meta.config, device);
        learner.load_state(&state)?;
        let mut core = Self::new(meta.config, device, learner);
        core.weights_version = meta.weights_version;
        core.set_actor_average(actor_average, dir)?;
        Ok(core)
    }

    /// [`LearnerCore::resume`] with the learner the checkpoint's config names, rebuilt from it.
    pub fn resume_from(dir: &Path, threads: usize) -> Result<Self, CoreError> {
        let (meta, _, _) = checkpoint::load(dir, false)?;
        if threads > 0 {
            tch::set_num_threads(threads as i32);
        }
        let device = meta
            .config
            .device
            .available()
            .map_err(|e| CoreError::Mismatch {
                dir: dir.display().to_string(),
                reason: e.to_string(),
            })?;
        let learner = crate::learner::build(&meta.config, device);
        Self::resume(dir, device, learner, threads)
    }
}

/// Takes the actor average out of a checkpoint's tensors (the learner's own remain).
fn take_actor_average(
    state: &mut crate::learner::LearnerState,
) -> Result<Option<Vec<f32>>, CoreError> {
    state
        .tensors
        .remove(ACTOR_AVERAGE_TENSOR)
        .map(|t| Vec::<f32>::try_from(t.flatten(0, -1)))
        .transpose()
        .map_err(|e| CoreError::from(crate::learner::LearnerError::Torch(e)))
}

/// `server export`: writes the actor of the checkpoint in `dir` to `out` as the onboard
/// safetensors file (the actor average where the run kept one, `actor_average_tau`);
/// returns its `(version, learner_step)` metadata (version = the last published version + 1,
/// so onboard treats it as newer than anything it flew).
pub fn export_checkpoint_actor(dir: &Path, out: &Path) -> Result<(u64, u64), CoreError> {
    let core = LearnerCore::resume_without_replay(dir)?;
    let p = core.validated_actor_params()?;
    let (version, step) = (core.weights_version + 1, core.learner.updates());
    crate::weights::export_safetensors(out, &p, version, step, None).map_err(|e| {
        CoreError::Mismatch {
            dir: out.display().to_string(),
            reason: e.to_string(),
        }
    })?;
    Ok((version, step))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn transition(rng: &mut Rng, i: u64) -> proto::Transition {
        let mut t = proto::samples::transition(0, 0, i as u32);
        rng.fill_normal(&mut t.obs);
        rng.fill_uniform(&mut t.action, -1.0, 1.0);
        rng.fill_normal(&mut t.next_obs);
        t.reward.total = rng.uniform() as f32;
        t.terminated = i % 40 == 39;
        t
    }

    fn cfg() -> LearnerConfig {
        LearnerConfig {
            hidden: 32,
            batch_size: 8,
            replay_capacity: 500,
            warmup_steps: 20,
            updates_per_insert: 0.5,
            rate_tolerance_updates: 2.0,
            weights_publish_every: 4,
            checkpoint_every_episodes: 2,
            device: crate::config::DeviceSpec::Cpu,
            threads: 1,
            ..LearnerConfig::default()
        }
    }

    #[test]
    fn warmup_ratio_and_publication() {
        let mut core = LearnerCore::build(cfg());
        let mut rng = Rng::new(1);
        for i in 0..19 {
            core.insert(&transition(&mut rng, i)).unwrap();
        }
        assert!(core.in_warmup() && core.update().unwrap().is_none());
        assert_eq!(core.exploration(), proto::ExplorationMode::Uniform);
        let mut updates = 0;
        for i in 19..119 {
            core.insert(&transition(&mut rng, i)).unwrap();
            while core.update().unwrap().is_some() {
                updates += 1;
            }
        }
        // (119 − 20)·0.5 + 2 = 51.5 → 51 updates.
        assert_eq!(updates, 51);
        assert!(core.weights_due());
        let w = core.publish_weights().unwrap();
        w.verify().unwrap();
        assert_eq!((w.version, w.learner_step), (1, 51));
        assert!(!core.weights_due());
    }

    #[test]
    fn batches_draw_their_demonstration_share_and_the_actor_clones_from_it() {
        let mut core = LearnerCore::build(LearnerConfig {
            demo_fraction: 0.25,
            bc_weight: 1.0,
            ..cfg()
        });
        let mut rng = Rng::new(2);
        for i in 0..40 {
            core.insert(&transition(&mut rng, i)).unwrap();
        }
        // Without demonstrations the batch is the replay's, and nothing is cloned.
        assert_eq!(core.demo_rows(8), 0);
        let s = core.update().unwrap().unwrap();
        assert_eq!(s.demo_accepted, None);
        let mut demos = Replay::new(16);
        for i in 0..16 {
            demos.push_transition(&transition(&mut rng, i)).unwrap();
        }
        core.set_demonstrations(demos);
        assert_eq!(core.demonstrations().map(Replay::len), Some(16));
        // 0.25 · 8 = 2 rows; never the whole batch.
        assert_eq!(core.demo_rows(8), 2);
        assert_eq!(core.demo_rows(1), 0);
        for i in 40..60 {
            core.insert(&transition(&mut rng, i)).unwrap();
        }
        let s = core.update().unwrap().unwrap();
        let accepted = s.demo_accepted.unwrap();
        assert!((0.0..=1.0).contains(&accepted) && s.bc_loss >= 0.0, "{s:?}");
        // Radio labels share the demonstration rows by how many rows each set holds.
        assert_eq!(core.shares(64).2, 0);
        let mut labels = Replay::new(48);
        for i in 0..48 {
            labels.push_transition(&transition(&mut rng, i)).unwrap();
        }
        core.set_radio_labels(labels);
        assert_eq!(core.radio_labels().map(Replay::len), Some(48));
        assert_eq!(core.demo_rows(8), 2);
        assert_eq!(core.shares(64).2, 48);
        assert_eq!(core.shares(2).2, 2);
        let s = core.update().unwrap().unwrap();
        assert!(s.demo_accepted.is_some() && s.bc_loss >= 0.0, "{s:?}");
        // Radio labels alone are all of the demonstration rows.
        let mut only = LearnerCore::build(LearnerConfig {
            demo_fraction: 0.25,
            bc_weight: 1.0,
            ..cfg()
        });
        let mut labels = Replay::new(16);
        for i in 0..16 {
            labels.push_transition(&transition(&mut rng, i)).unwrap();
        }
        only.set_radio_labels(labels);
        assert_eq!((only.demo_rows(8), only.shares(2).2), (2, 2));
        // Recovery demonstrations take their share of the rows the three sets hold (16
        // demonstrations, 32 recovery rows, 48 radio labels: 1 : 2 : 3), and update.
        let mut recovery = Replay::new(32);
        for i in 0..32 {
            recovery.push_transition(&transition(&mut rng, i)).unwrap();
        }
        core.set_recovery_demonstrations(recovery);
        assert_eq!(core.recovery_demonstrations().map(Replay::len), Some(32));
        assert_eq!(core.shares(96), (16, 32, 48));
        assert_eq!(core.shares(2), (0, 1, 1));
        let (d, c, r) = core.shares(7);
        assert_eq!(d + c + r, 7);
        let s = core.update().unwrap().unwrap();
        assert!(s.demo_accepted.is_some() && s.bc_loss >= 0.0, "{s:?}");
        // Recovery rows alone are all of the demonstration rows, and clone in full.
        let mut rec_only = LearnerCore::build(LearnerConfig {
            demo_fraction: 0.25,
            bc_weight: 1.0,
            ..cfg()
        });
        let mut recovery = Replay::new(16);
        for i in 0..16 {
            recovery.push_transition(&transition(&mut rng, i)).unwrap();
        }
        rec_only.set_recovery_demonstrations(recovery);
        assert_eq!(rec_only.demo_rows(8), 2);
        assert_eq!(rec_only.shares(2), (0, 2, 0));
    }

    #[test]
    fn checkpoint_resume_continues_identically() {
        let dir = tempfile::tempdir().unwrap();
        let curriculum = CurriculumConfig::default();
        let mut a = LearnerCore::build(cfg());
        let mut rng = Rng::new(2);
        for i in 0..30 {
            a.insert(&transition(&mut rng, i)).unwrap();
        }
        // The warm-up is moved past the configured 20 (the checkpoint must keep that).
        a.rebase_warmup();
        for i in 30..60 {
            a.insert(&transition(&mut rng, i)).unwrap();
            while a.update().unwrap().is_some() {}
        }
        a.begin_episode(0.0, &curriculum);
        assert!(!a.end_episode());
        a.save_checkpoint(dir.path()).unwrap();
        let mut b = LearnerCore::resume_from(dir.path(), 1).unwrap();
        assert_eq!(b.progress(), a.progress());
        // The same run, one epoch on; its weights say so.
        assert_ne!(a.run().id, 0);
        assert_eq!(b.run(), a.run().resumed());
        assert_eq!(b.run().epoch, 1);
        let mut rng_b = rng.clone();
        for i in 60..90 {
            a.insert(&transition(&mut rng, i)).unwrap();
            b.insert(&transition(&mut rng_b, i)).unwrap();
            loop {
                let (sa, sb) = (a.update().unwrap(), b.update().unwrap());
                assert_eq!(sa, sb);
                if sa.is_none() {
                    break;
                }
            }
        }
        let (wa, wb) = (a.publish_weights().unwrap(), b.publish_weights().unwrap());
        assert_eq!(wa.params, wb.params);
        assert_eq!((wa.run, wb.run), (a.run(), b.run()));
        // Two fresh runs never share an identity.
        assert_ne!(LearnerCore::build(cfg()).run().id, a.run().id);
    }

    #[test]
    fn validations_fly_the_polyak_average_of_the_actor_and_checkpoints_keep_it() {
        let tau = 0.25f32;
        let mut core = LearnerCore::build(LearnerConfig {
            actor_average_tau: Some(f64::from(tau)),
            ..cfg()
        });
        let mut rng = Rng::new(4);
        for i in 0..20 {
            core.insert(&transition(&mut rng, i)).unwrap();
        }
        // Before any update the live actor is what validations fly.
        let live = core.learner().actor_params().unwrap();
        assert_eq!(core.validated_actor_params().unwrap(), live);
        // The same average computed here from the live actor after each update.
        let mut expected: Option<Vec<f32>> = None;
        let mut updates = 0;
        for i in 20..60 {
            core.insert(&transition(&mut rng, i)).unwrap();
            while core.update().unwrap().is_some() {
                updates += 1;
                let x = core.learner().actor_params().unwrap().params;
                expected = Some(match expected {
                    None => x,
                    Some(mut a) => {
                        for (a, x) in a.iter_mut().zip(&x) {
                            *a += tau * (x - *a);
                        }
                        a
                    }
                });
            }
        }
        assert!(updates > 5, "{updates}");
        let expected = expected.unwrap();
        let avg = core.validated_actor_params().unwrap();
        let live = core.learner().actor_params().unwrap();
        assert_eq!((&avg.layer_sizes, avg.head), (&live.layer_sizes, live.head));
        assert_eq!(avg.params, expected);
        assert_ne!(avg.params, live.params, "the average lags the actor");
        // The published weights (what the daemon acts with) stay the live actor's.
        let w = core.publish_weights().unwrap();
        assert_eq!(w.params, live.params);
        // A checkpoint keeps the average; a resumed run and `server export` carry it on.
        let dir = tempfile::tempdir().unwrap();
        core.save_checkpoint(dir.path()).unwrap();
        let resumed = LearnerCore::resume_from(dir.path(), 1).unwrap();
        assert_eq!(resumed.validated_actor_params().unwrap(), avg);
        let out = dir.path().join("actor.safetensors");
        export_checkpoint_actor(dir.path(), &out).unwrap();
        let exported = proto::actor::read_safetensors_file(&out).unwrap();
        assert_eq!(exported.params, avg.params);
        // A checkpoint whose average is not this actor's size is refused by name.
        core.actor_average = Some(vec![0.0; 3]);
        let e = core.validated_actor_params().unwrap_err().to_string();
        assert!(e.contains("actor average holds 3 values"), "{e}");
        core.save_checkpoint(dir.path()).unwrap();
        let e = LearnerCore::resume_from(dir.path(), 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("actor average") && e.contains("3 values"), "{e}");
        // Without the setting the live actor is flown.
        let plain = LearnerCore::build(cfg());
        assert_eq!(
            plain.validated_actor_params().unwrap(),
            plain.learner().actor_params().unwrap()
        );
    }

    #[test]
    fn td3_and_ddpg_cores_explore_with_noise_resume_and_export_a_deterministic_actor() {
        use crate::config::Algorithm;
        for algorithm in [Algorithm::Td3, Algorithm::Ddpg] {
            let dir = tempfile::tempdir().unwrap();
            let cfg = LearnerConfig {
                algorithm,
                exploration_noise: 0.3,
                ..cfg()
            };
            let mut a = LearnerCore::build(cfg);
            assert_eq!(a.learner().name(), algorithm.as_str());
            let mut rng = Rng::new(7);
            for i in 0..60 {
                a.insert(&transition(&mut rng, i)).unwrap();
                while a.update().unwrap().is_some() {}
            }
            assert_eq!(
                a.exploration(),
                proto::ExplorationMode::MeanPlusNoise { sigma: 0.3 }
            );
            assert_eq!(a.learner().alpha(), None);
            a.save_checkpoint(dir.path()).unwrap();
            let mut b = LearnerCore::resume_from(dir.path(), 1).unwrap();
            assert_eq!(b.learner().name(), algorithm.as_str());
            let mut rng_b = rng.clone();
            for i in 60..80 {
                a.insert(&transition(&mut rng, i)).unwrap();
                b.insert(&transition(&mut rng_b, i)).unwrap();
                loop {
                    let (sa, sb) = (a.update().unwrap(), b.update().unwrap());
                    assert_eq!(sa, sb, "{algorithm:?}");
                    if sa.is_none() {
                        break;
                    }
                }
            }
            let w = b.publish_weights().unwrap();
            assert_eq!(w.params, a.publish_weights().unwrap().params);
            b.save_checkpoint(dir.path()).unwrap();
            let out = dir.path().join("actor.safetensors");
            export_checkpoint_actor(dir.path(), &out).unwrap();
            let file = proto::actor::read_safetensors_file(&out).unwrap();
            assert_eq!(file.head, proto::actor::HeadKind::Deterministic);
            assert_eq!(file.params, w.params);
        }
    }

    #[test]
    fn a_ppo_core_learns_only_its_current_policys_rollouts_and_counts_the_rest() {
        let cfg = LearnerConfig {
            algorithm: crate::config::Algorithm::Ppo,
            ppo_rollout: 40,
            ppo_epochs: 2,
            ..cfg()
        };
        let mut core = LearnerCore::build(cfg);
        assert!(!core.in_warmup());
        assert_eq!(core.exploration(), proto::ExplorationMode::Stochastic);
        let w = core.publish_weights().unwrap();
        let mut rng = Rng::new(3);
        let mut mk = |i: u64, version: u64, run: u64| {
            let mut t = transition(&mut rng, i);
            t.policy_version = version;
            t.policy_run = run;
            t
        };
        // 10 of an older version and 5 of another run: discarded; 40 of version 1: a round.
        for i in 0..10 {
            core.insert(&mk(i, 0, w.run.id)).unwrap();
        }
        for i in 0..5 {
            core.insert(&mk(i, 1, w.run.id ^ 1)).unwrap();
        }
        assert!(!core.can_update() && core.update().unwrap().is_none());
        for i in 0..43 {
            core.insert(&mk(i, 1, w.run.id)).unwrap();
        }
        // 3 beyond the full rollout of 40.
        assert_eq!(core.off_policy_discarded(), 18);
        assert!(core.can_update() && !core.inserts_over_limit());
        let s = core.update().unwrap().unwrap();
        // 2 epochs × 40 / 8 minibatches.
        assert_eq!(s.update, 10);
        assert!(core.weights_due() && !core.can_update());
        assert_eq!(core.publish_weights().unwrap().version, 2);
        assert!(!core.weights_due());
        // Version 1's transitions now count as discarded.
        core.insert(&mk(0, 1, w.run.id)).unwrap();
        assert_eq!(core.off_policy_discarded(), 19);
        assert_eq!(core.progress().env_steps, 59);
    }

    #[test]
    fn export_writes_a_file_onboard_flies() {
        let dir = tempfile::tempdir().unwrap();
        let mut core = LearnerCore::build(cfg());
        let w = core.publish_weights().unwrap();
        core.save_checkpoint(dir.path()).unwrap();
        let out = dir.path().join("actor.safetensors");
        assert_eq!(export_checkpoint_actor(dir.path(), &out).unwrap(), (2, 0));
        let file = proto::actor::read_safetensors_file(&out).unwrap();
        assert_eq!(file.params, w.params);
        assert_eq!(file.version, Some(2));
    }

    #[test]
    fn resume_from_a_bad_directory_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = LearnerCore::resume_from(&dir.path().join("nope"), 1)
            .unwrap_err()
            .to_string();
        assert!(err.contains("learner.safetensors"), "{err}");
    }
}
