//! TD3 — Fujimoto, van Hoof and Meger, "Addressing Function Approximation Error in
//! Actor-Critic Methods", ICML 2018 (arXiv:1802.09477), Algorithm 1 — the paper's TD3
//! baseline (§VI-A), and, with its three changes switched off, the DDPG it starts from
//! ([`super::ddpg`]).
//!
//! One [`Td3::update`] on a batch `(s, a, r, s', d)`:
//! 1. target action `ã' = clip(μ_θ̂(s') + clip(ε, −c, c), −1, 1)`, `ε ~ N(0, σ̃²)` (target
//!    policy smoothing; DDPG: `ã' = μ_θ̂(s')`);
//! 2. `y = r + γ (1 − d) min_c Q̂_c(s', ã')` (clipped double Q; DDPG: its one critic);
//! 3. critics: minimise `½ E[(Q_c(s, a) − y)²]` (one Adam step on all of them);
//! 4. every `policy_delay` updates (DDPG: every update): actor by the deterministic policy
//!    gradient, minimise `−E[Q_φ1(s, μ_θ(s))]` through the updated critic (frozen), then
//!    the soft target updates `θ̂ ← τθ + (1 − τ)θ̂`, `φ̂ ← τφ + (1 − τ)φ̂`.
//!
//! With `bc_weight` / `bc_radio_weight` > 0 the actor's loss in step 4 adds SAC's
//! behaviour-cloning term on the batch's demonstration rows ([`super::sac::CloningTerm`],
//! scaled by `mean|Q_φ1(s, μ_θ(s))|`): TD3+BC (Fujimoto and Gu, NeurIPS 2021,
//! arXiv:2106.06860) with α = 1 / β, so a learner beside CG-SAC can take the same
//! demonstrations.
//!
//! Exploration is the daemons' (`ExplorationMode::MeanPlusNoise`: `clip(μ(s) + N(0, σ²))`),
//! so the learner only publishes μ_θ (`HeadKind::Deterministic`, 7 outputs).

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::sac::CloningTerm;
use super::{ActorParams, Learner, LearnerError, LearnerState, UpdateStats};
use crate::config::LearnerConfig;
use crate::nets::{ACT_DIM, Actor, TwinCritic};
use crate::optim::Adam;
use crate::replay::{Batch, ROW};
use crate::rng::Rng;

/// What sets TD3 apart from DDPG (Fujimoto et al. §5 and §6.1): each is a switch here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Td3Variant {
    /// `td3` or `ddpg` (the checkpoint's and the log's name).
    pub name: &'static str,
    /// 2: clipped double Q (TD3); 1: one critic (DDPG).
    pub critics: i64,
    /// Actor and targets every this many updates (TD3: 2; DDPG: 1).
    pub policy_delay: u32,
    /// σ̃ of the target policy smoothing (TD3: 0.2; DDPG: 0, none).
    pub target_noise: f64,
    /// Its clip c (TD3: 0.5).
    pub target_noise_clip: f64,
}

impl Td3Variant {
    /// TD3 with the profile's delay and smoothing.
    pub fn td3(cfg: &LearnerConfig) -> Self {
        Self {
            name: "td3",
            critics: 2,
            policy_delay: cfg.policy_delay.max(1),
            target_noise: cfg.target_noise,
            target_noise_clip: cfg.target_noise_clip,
        }
    }
}

/// `y = r + γ (1 − d) q_next`, all `[B, 1]`.
pub fn td_target(reward: &Tensor, done: &Tensor, q_next: &Tensor, gamma: f64) -> Tensor {
    reward + (1.0 - done) * q_next * gamma
}

/// `clip(μ̂ + clip(σ̃ ε, −c, c), −1, 1)` for target actions `mu [B, 7]` and standard normal
/// `eps [B, 7]`.
pub fn smoothed_target_action(mu: &Tensor, eps: &Tensor, sigma: f64, clip: f64) -> Tensor {
    (mu + (eps * sigma).clamp(-clip, clip)).clamp(-1.0, 1.0)
}

/// Scalars of the TD3 / DDPG state (the tensors travel separately).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Td3Meta {
    format: String,
    variant: String,
    hidden: usize,
    actor_opt_t: u64,
    critic_opt_t: u64,
    updates: u64,
    noise_rng: u64,
    /// The last policy step's loss as IEEE bits (a JSON number may not round-trip exactly,
    /// and a resumed run reports it until its next policy step).
    last_actor_loss_bits: u64,
}

/// TD3 / DDPG learner.
#[derive(Debug)]
pub struct Td3 {
    variant: Td3Variant,
    hidden: usize,
    gamma: f64,
    tau: f64,
    reward_scale: f64,
    exploration_noise: f64,
    device: Device,
    actor: Actor,
    actor_target: Actor,
    critic: TwinCritic,
    target: TwinCritic,
    actor_opt: Adam,
    critic_opt: Adam,
    noise_rng: Rng,
    noise: Vec<f32>,
    updates: u64,
    last_actor_loss: f64,
    cloning: CloningTerm,
    /// `learner.actor_rl_weight`: the weight of `−mean Q1` in the actor's loss.
    actor_rl_weight: f64,
    /// The last policy step's cloning term and the share of demonstration rows it cloned
    /// (for the log; not checkpointed: a resumed run reports 0 until its next policy step).
    last_bc_loss: f64,
    last_demo_accepted: Option<f64>,
}

impl Td3 {
    /// TD3 from `cfg` (its `policy_delay`, `target_noise`, `target_noise_clip`).
    pub fn new(cfg: &LearnerConfig, device: Device) -> Self {
        Self::with_variant(cfg, device, Td3Variant::td3(cfg))
    }

    /// Fresh networks from `cfg.seed` on `device` (targets = the networks).
    pub fn with_variant(cfg: &LearnerConfig, device: Device, variant: Td3Variant) -> Self {
        let mut init = Rng::derived(cfg.seed, 1);
        let h = cfg.hidden as i64;
        let head = proto::actor::HeadKind::Deterministic;
        let actor = Actor::with_head(device, h, cfg.bf16_matmul, head, &mut init);
        let actor_target = actor.frozen_copy(&mut init);
        let critic =
            TwinCritic::with_count(device, h, cfg.bf16_matmul, true, variant.critics, &mut init);
        let mut target = TwinCritic::with_count(
            device,
            h,
            cfg.bf16_matmul,
            false,
            variant.critics,
            &mut init,
        );
        tch::no_grad(|| target.p.flat.copy_(&critic.p.flat));
        Self {
            variant,
            hidden: cfg.hidden,
            gamma: cfg.gamma,
            tau: cfg.tau,
            reward_scale: cfg.reward_scale,
            exploration_noise: cfg.exploration_noise,
            device,
            actor_opt: Adam::new(&actor.p.flat, cfg.lr),
            critic_opt: Adam::new(&critic.p.flat, cfg.lr),
            actor,
            actor_target,
            critic,
            target,
            noise_rng: Rng::derived(cfg.seed, 2),
            noise: Vec::new(),
            updates: 0,
            last_actor_loss: 0.0,
            cloning: CloningTerm::new(cfg, device),
            actor_rl_weight: cfg.actor_rl_weight,
            last_bc_loss: 0.0,
            last_demo_accepted: None,
        }
    }

    /// The variant's switches.
    pub fn variant(&self) -> Td3Variant {
        self.variant
    }

    /// The actor network (for evaluation and tests).
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// Every tensor of the checkpoint, by name: the one list `state` writes and `load_state`
    /// restores.
    fn checkpoint_tensors(&self) -> [(&'static str, &Tensor); 8] {
        [
            ("actor", &self.actor.p.flat),
            ("actor_target", &self.actor_target.p.flat),
            ("critic", &self.critic.p.flat),
            ("critic_target", &self.target.p.flat),
            ("adam_actor.m", &self.actor_opt.m),
            ("adam_actor.v", &self.actor_opt.v),
            ("adam_critic.m", &self.critic_opt.m),
            ("adam_critic.v", &self.critic_opt.v),
        ]
    }
}

impl Learner for Td3 {
    fn name(&self) -> &'static str {
        self.variant.name
    }

    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnerError> {
        let n = batch.len();
        if n == 0 || batch.data.size().get(1) != Some(&(ROW as i64)) {
            return Err(LearnerError::BadBatch(format!(
                "shape {:?}, expected [B > 0, {ROW}]",
                batch.data.size()
            )));
        }
        let (obs, next_obs) = (batch.obs(), batch.next_obs());

        // 1–2. Target, no autograd. The smoothing noise comes from the learner's own
        //      (checkpointed) generator; DDPG draws none.
        let y = tch::no_grad(|| -> Tensor {
            let mu_next = self.actor_target.action(&next_obs);
            let a_next = if self.variant.target_noise > 0.0 {
                self.noise.resize((n * ACT_DIM) as usize, 0.0);
                self.noise_rng.fill_normal(&mut self.noise);
                let eps = Tensor::from_slice(&self.noise)
                    .view([n, ACT_DIM])
                    .to_device(self.device);
                smoothed_target_action(
                    &mu_next,
                    &eps,
                    self.variant.target_noise,
                    self.variant.target_noise_clip,
                )
            } else {
                mu_next
            };
            let q_next = self
                .target
                .forward_all(&Tensor::cat(&[&next_obs, &a_next], 1));
            let min_q = q_next[1..]
                .iter()
                .fold(q_next[0].shallow_clone(), |m, q| m.minimum(q));
            td_target(
                &(batch.reward() * self.reward_scale),
                &batch.done(),
                &min_q,
                self.gamma,
            )
        });

        // 3. Critics: one backward for all of them.
        let q = self.critic.forward_all(&batch.obs_action());
        let losses: Vec<Tensor> = q
            .iter()
            .map(|qc| (qc - &y).square().mean(Kind::Float) * 0.5)
            .collect();
        let total = losses[1..]
            .iter()
            .fold(losses[0].shallow_clone(), |s, l| s + l);
        let grads = Tensor::f_run_backward(&[&total], &self.critic.p.params, false, false)?;
        let g = self.critic.p.flat_grad(&grads);
        self.critic_opt.step(&mut self.critic.p.flat, &g);
        self.updates += 1;

        // 4. Delayed actor and targets, through the updated critic Q1 (frozen meanwhile).
        let policy_step = self
            .updates
            .is_multiple_of(u64::from(self.variant.policy_delay));
        let actor_loss = if policy_step {
            self.critic.p.set_trainable(false);
            let a = self.actor.action(&obs);
            let q1 = self
                .critic
                .forward_all(&Tensor::cat(&[&obs, &a], 1))
                .swap_remove(0);
            // The policy gradient's −mean Q1 times `actor_rl_weight` (1: untouched, bit for
            // bit; 0: left out, the cloning term alone trains the actor).
            let w = self.actor_rl_weight;
            let mut loss = (w > 0.0).then(|| {
                let rl = -q1.mean(Kind::Float);
                if w == 1.0 { rl } else { rl * w }
            });
            // TD3+BC on the demonstration rows, against Q1 as the policy gradient uses it.
            let bc = self.cloning.active(batch).then(|| {
                let (q_data, q_pi) = tch::no_grad(|| (q[0].detach(), q1.detach()));
                let action = CloningTerm::demo_rows(batch, &a);
                self.cloning.loss(batch, &action, &q_data, &q_pi)
            });
            if let Some((b, _)) = &bc {
                loss = Some(match loss.take() {
                    Some(mut l) => {
                        l += b;
                        l
                    }
                    None => b.shallow_clone(),
                });
            }
            // No actor loss (weight 0, no demonstration rows in the batch): no actor step;
            // the targets follow as on every policy step.
            let loss = super::actor_step(
                loss,
                &mut self.actor,
                &mut self.actor_opt,
                &self.critic.p,
                self.device,
            )?;
            self.actor_target.soft_update_from(&self.actor, self.tau);
            self.target.soft_update_from(&self.critic, self.tau);
            Some((loss, bc))
        } else {
            None
        };

        // One device → host copy for every scalar of the update.
        let mut parts: Vec<Tensor> = losses.iter().map(|l| l.shallow_clone()).collect();
        parts.extend(q.iter().map(|qc| qc.mean(Kind::Float)));
        if let Some((l, bc)) = &actor_loss {
            parts.push(l.shallow_clone());
            if let Some((b, accepted)) = bc {
                parts.extend([b.shallow_clone(), accepted.shallow_clone()]);
            }
        }
        let s = Vec::<f64>::try_from(
            &tch::no_grad(|| Tensor::stack(&parts, 0))
                .to_kind(Kind::Double)
                .to_device(Device::Cpu),
        )?;
        let c = q.len();
        if let Some((_, bc)) = &actor_loss {
            self.last_actor_loss = s[2 * c];
            (self.last_bc_loss, self.last_demo_accepted) = match bc {
                Some(_) => (s[2 * c + 1], Some(s[2 * c + 2])),
                None => (0.0, None),
            };
        }
        let (l1, q1) = (s[0], s[c]);
        let (l2, q2) = if c > 1 { (s[1], s[c + 1]) } else { (l1, q1) };
        for (what, v) in [
            ("critic loss", l1 + l2),
            ("actor loss", self.last_actor_loss),
            ("behaviour-cloning loss", self.last_bc_loss),
        ] {
            if !v.is_finite() {
                return Err(LearnerError::NonFinite {
                    what,
                    update: self.updates,
                });
            }
        }
        Ok(UpdateStats {
            qf1_loss: l1,
            qf2_loss: l2,
            actor_loss: self.last_actor_loss,
            qf1_mean: q1,
            qf2_mean: q2,
            bc_loss: self.last_bc_loss,
            demo_accepted: self.last_demo_accepted,
            update: self.updates,
            ..UpdateStats::default()
        })
    }

    fn updates(&self) -> u64 {
        self.updates
    }

    fn actor_params(&self) -> Result<ActorParams, LearnerError> {
        self.actor.actor_params()
    }

    fn exploration(&self) -> proto::ExplorationMode {
        proto::ExplorationMode::MeanPlusNoise {
            sigma: self.exploration_noise as f32,
        }
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.actor_opt.lr = lr;
        self.critic_opt.lr = lr;
    }

    /// No temperature: the curriculum's α floor does not apply.
    fn set_alpha_floor(&mut self, _alpha_min: f64) {}

    fn alpha(&self) -> Option<f64> {
        None
    }

    fn state(&self) -> Result<LearnerState, LearnerError> {
        let meta = Td3Meta {
            format: format!("{}/1", self.variant.name),
            variant: self.variant.name.to_owned(),
            hidden: self.hidden,
            actor_opt_t: self.actor_opt.t,
            critic_opt_t: self.critic_opt.t,
            updates: self.updates,
            noise_rng: self.noise_rng.state(),
            last_actor_loss_bits: self.last_actor_loss.to_bits(),
        };
        let meta = serde_json::to_value(meta)
            .map_err(|e| LearnerError::BadState(format!("encoding the TD3 scalars: {e}")))?;
        Ok(LearnerState::of(&self.checkpoint_tensors(), meta))
    }

    fn load_state(&mut self, st: &LearnerState) -> Result<(), LearnerError> {
        let meta: Td3Meta = serde_json::from_value(st.meta.clone())
            .map_err(|e| LearnerError::BadState(format!("{} scalars: {e}", self.variant.name)))?;
        let format = format!("{}/1", self.variant.name);
        super::check_format((&meta.format, meta.hidden), (&format, self.hidden))?;
        st.restore_into(&self.checkpoint_tensors())?;
        self.actor_opt.t = meta.actor_opt_t;
        self.critic_opt.t = meta.critic_opt_t;
        self.updates = meta.updates;
        self.noise_rng = Rng::from_state(meta.noise_rng);
        self.last_actor_loss = f64::from_bits(meta.last_actor_loss_bits);
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::replay::Replay;

    fn t(v: &[f32], shape: &[i64]) -> Tensor {
        Tensor::from_slice(v).view(shape)
    }
    fn vals(x: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&x.reshape([-1])).unwrap()
    }

    #[test]
    fn td_target_by_hand() {
        // r = 1, d = 0, q' = 10, γ = 0.9 → 10; terminated: y = r = −3.
        let y = vals(&td_target(
            &t(&[1.0, -3.0], &[2, 1]),
            &t(&[0.0, 1.0], &[2, 1]),
            &t(&[10.0, 99.0], &[2, 1]),
            0.9,
        ));
        assert!(
            (y[0] - 10.0).abs() < 1e-5 && (y[1] + 3.0).abs() < 1e-6,
            "{y:?}"
        );
    }

    #[test]
    fn target_smoothing_clips_the_noise_then_the_action() {
        // σ̃ = 0.2, c = 0.5: ε = 1 → +0.2; ε = 10 → +0.5 (clipped); μ̂ = 0.9, ε = 5 → 1.0.
        let a = vals(&smoothed_target_action(
            &t(&[0.0, 0.0, 0.9, -0.3], &[1, 4]),
            &t(&[1.0, 10.0, 5.0, -1.0], &[1, 4]),
            0.2,
            0.5,
        ));
        let want = [0.2, 0.5, 1.0, -0.5];
        for (a, w) in a.iter().zip(want) {
            assert!((a - w).abs() < 1e-6, "{a} vs {w}");
        }
    }

    pub(crate) fn filled_replay(n: usize, seed: u64) -> Replay {
        let mut r = Replay::new(n);
        let mut rng = Rng::new(seed);
        for i in 0..n {
            let mut o = [0.0f32; 22];
            let mut a = [0.0f32; 7];
            let mut o2 = [0.0f32; 22];
            rng.fill_normal(&mut o);
            rng.fill_uniform(&mut a, -1.0, 1.0);
            rng.fill_normal(&mut o2);
            let r_ = rng.uniform() as f32 - 0.5;
            r.push(&o, &a, r_, &o2, i % 50 == 49, 0).unwrap();
        }
        r
    }

    pub(crate) fn small_cfg() -> LearnerConfig {
        LearnerConfig {
            hidden: 32,
            batch_size: 64,
            algorithm: crate::config::Algorithm::Td3,
            ..LearnerConfig::default()
        }
    }

    #[test]
    fn the_actor_moves_only_every_policy_delay_updates() {
        let cfg = small_cfg();
        let mut td3 = Td3::new(&cfg, Device::Cpu);
        let replay = filled_replay(256, 3);
        let mut rng = Rng::new(4);
        let mut buf = Vec::new();
        let a0 = td3.actor.p.flat.copy();
        let t0 = td3.actor_target.p.flat.copy();
        let c0 = td3.critic.p.flat.copy();
        td3.update(&replay.sample(&mut rng, 64, Device::Cpu, &mut buf))
            .unwrap();
        // Update 1 of a delay of 2: the critics moved, actor and targets did not.
        assert!(!td3.critic.p.flat.equal(&c0));
        assert!(td3.actor.p.flat.equal(&a0) && td3.actor_target.p.flat.equal(&t0));
        td3.update(&replay.sample(&mut rng, 64, Device::Cpu, &mut buf))
            .unwrap();
        assert!(!td3.actor.p.flat.equal(&a0) && !td3.actor_target.p.flat.equal(&t0));
        assert_eq!(td3.updates(), 2);
        assert_eq!(td3.actor_params().unwrap().layer_sizes, [22, 32, 32, 7]);
    }

    #[test]
    fn learns_a_one_step_bandit() {
        // Reward = −‖a − a*‖² with a* = 0.5 in every dimension, every transition terminal:
        // Q(s, a) = r, and the deterministic policy gradient pulls μ(s) to a*.
        let cfg = LearnerConfig {
            lr: 1e-3,
            hidden: 64,
            ..small_cfg()
        };
        let mut td3 = Td3::new(&cfg, Device::Cpu);
        let mut replay = Replay::new(4096);
        let mut rng = Rng::new(11);
        let mut buf = Vec::new();
        for _ in 0..4096 {
            let mut o = [0.0f32; 22];
            let mut a = [0.0f32; 7];
            rng.fill_normal(&mut o);
            rng.fill_uniform(&mut a, -1.0, 1.0);
            let r: f32 = -a.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f32>();
            replay.push(&o, &a, r, &o, true, 0).unwrap();
        }
        let mut o = vec![0.0f32; 32 * 22];
        rng.fill_normal(&mut o);
        let obs = t(&o, &[32, 22]);
        let err = |td3: &Td3| {
            let a = vals(&td3.actor.mean_action(&obs));
            a.iter().map(|x| (x - 0.5).abs()).sum::<f32>() / a.len() as f32
        };
        let before = err(&td3);
        for _ in 0..3000 {
            td3.update(&replay.sample(&mut rng, 128, Device::Cpu, &mut buf))
                .unwrap();
        }
        // Untrained μ(s) ≈ 0 (error ≈ 0.5); a critic of 64 units fits the paraboloid only
        // roughly, so the bound is loose, but an actor that went the wrong way or saturated
        // (μ = ±1: error ≥ 0.5) fails it.
        let after = err(&td3);
        assert!(
            before > 0.4 && after < 0.25,
            "mean |μ(s) − a*|: {before} → {after}"
        );
    }

    /// TD3+BC and DDPG+BC: the bandit above (best action +0.5), a quarter of every batch from
    /// demonstrations that all take −0.5, cloned with β = 200 and no Q-filter. The states are
    /// alike, so μ settles where the two pulls balance: with `mean|Q| ≈ 7 (0.5 − a)²` and a
    /// quarter of the rows cloned, `(β / 4)(0.5 − a)(a + 0.5) = 1`, a ≈ −0.48 (without the
    /// term +0.5, `learns_a_one_step_bandit`). The log gets the term and the share cloned on
    /// every policy step.
    #[test]
    fn cloning_pulls_the_deterministic_actor_to_the_demonstrations() {
        for variant in ["td3", "ddpg"] {
            let mean = cloned_bandit_mean(variant, 200.0, 1.0);
            assert!(
                mean < -0.3,
                "{variant}: mean action {mean}, demonstrations −0.5"
            );
        }
    }

    /// With β = 2 the policy gradient outweighs the cloning term (as the balance above has no
    /// root): μ goes to the reward's +0.5. With `actor_rl_weight` 0, the cloning-only control,
    /// the same pipeline's actor sits on the demonstrations' −0.5.
    #[test]
    fn with_actor_rl_weight_0_the_deterministic_actor_sits_on_the_demonstrations() {
        for variant in ["td3", "ddpg"] {
            let alone = cloned_bandit_mean(variant, 2.0, 0.0);
            let with_rl = cloned_bandit_mean(variant, 2.0, 1.0);
            assert!((alone + 0.5).abs() < 0.1, "{variant}: mean action {alone}");
            assert!(with_rl > 0.0, "{variant}: mean action {with_rl} vs {alone}");
        }
    }

    #[test]
    fn with_actor_rl_weight_0_a_batch_without_demonstrations_leaves_the_actor() {
        let cfg = LearnerConfig {
            demo_fraction: 0.25,
            bc_weight: 1.0,
            actor_rl_weight: 0.0,
            policy_delay: 1,
            ..small_cfg()
        };
        cfg.validate().unwrap();
        let mut td3 = Td3::new(&cfg, Device::Cpu);
        let replay = filled_replay(256, 3);
        let mut buf = Vec::new();
        let (a0, t0, c0) = (
            td3.actor.p.flat.copy(),
            td3.target.p.flat.copy(),
            td3.critic.p.flat.copy(),
        );
        let b = replay.sample(&mut Rng::new(4), 64, Device::Cpu, &mut buf);
        assert_eq!(b.demos, 0);
        let s = td3.update(&b).unwrap();
        assert!(td3.actor.p.flat.equal(&a0), "the actor moved");
        assert!(!td3.critic.p.flat.equal(&c0) && !td3.target.p.flat.equal(&t0));
        assert_eq!((s.actor_loss, s.bc_loss, s.demo_accepted), (0.0, 0.0, None));
    }

    /// The bandit of `cloning_pulls_the_deterministic_actor_to_the_demonstrations` with
    /// cloning weight `bc_weight` and the policy gradient weighted by `actor_rl_weight`: the
    /// mean action over fresh states after 2000 updates.
    fn cloned_bandit_mean(variant: &str, bc_weight: f64, actor_rl_weight: f64) -> f32 {
        let cfg = LearnerConfig {
            lr: 1e-3,
            hidden: 64,
            demo_fraction: 0.25,
            bc_weight,
            bc_q_filter: false,
            actor_rl_weight,
            ..small_cfg()
        };
        cfg.validate().unwrap();
        let mut learner = match variant {
            "td3" => Td3::new(&cfg, Device::Cpu),
            _ => super::super::ddpg::new(&cfg, Device::Cpu),
        };
        let reward = |a: &[f32; 7]| -a.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f32>();
        let mut rng = Rng::new(13);
        let (mut replay, mut demos) = (Replay::new(4096), Replay::new(1024));
        for i in 0..5120 {
            let mut o = [0.0f32; 22];
            rng.fill_normal(&mut o);
            let mut a = [-0.5f32; 7];
            if i < 4096 {
                rng.fill_uniform(&mut a, -1.0, 1.0);
                replay.push(&o, &a, reward(&a), &o, true, 0).unwrap();
            } else {
                demos.push(&o, &a, reward(&a), &o, true, 0).unwrap();
            }
        }
        let mut bufs = (Vec::new(), Vec::new());
        for _ in 0..2000 {
            let b = super::super::sac::tests::mixed_batch(&replay, &demos, &mut rng, &mut bufs);
            let s = learner.update(&b).unwrap();
            if learner.updates() % u64::from(learner.variant().policy_delay) == 0 {
                assert!(s.bc_loss.is_finite() && s.bc_loss > 0.0, "{variant}: {s:?}");
                assert_eq!(s.demo_accepted, Some(1.0), "{variant}");
            }
        }
        let mut o = vec![0.0f32; 32 * 22];
        rng.fill_normal(&mut o);
        let a = vals(&learner.actor.mean_action(&t(&o, &[32, 22])));
        a.iter().sum::<f32>() / a.len() as f32
    }

    #[test]
    fn state_round_trips_and_refuses_another_variant() {
        let cfg = small_cfg();
        let replay = filled_replay(256, 5);
        let mut rng = Rng::new(6);
        let mut buf = Vec::new();
        let mut a = Td3::new(&cfg, Device::Cpu);
        for _ in 0..3 {
            a.update(&replay.sample(&mut rng, 64, Device::Cpu, &mut buf))
                .unwrap();
        }
        let st = a.state().unwrap();
        let mut b = Td3::new(
            &LearnerConfig {
                seed: 99,
                ..cfg.clone()
            },
            Device::Cpu,
        );
        b.load_state(&st).unwrap();
        let batch = replay.sample(&mut rng, 64, Device::Cpu, &mut buf);
        let (sa, sb) = (a.update(&batch).unwrap(), b.update(&batch).unwrap());
        assert_eq!(sa, sb);
        assert!(a.actor.p.flat.equal(&b.actor.p.flat));
        let mut d = super::super::ddpg::new(&cfg, Device::Cpu);
        let e = d.load_state(&st).unwrap_err().to_string();
        assert!(e.contains("ddpg/1") || e.contains("td3"), "{e}");
    }
}
