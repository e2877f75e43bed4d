//! PPO — Schulman et al., "Proximal Policy Optimization Algorithms", arXiv:1707.06347 (2017),
//! the clipped objective (their eq. 7) with generalised advantage estimation (Schulman et al.,
//! arXiv:1506.02438) — the paper's PPO baseline (§VI-A), in the form of CleanRL's
//! `ppo_continuous_action` (advantages normalised per minibatch, gradients clipped at norm
//! 0.5, no entropy bonus), on the project's squashed-Gaussian actor so that the daemons fly
//! it as they fly SAC's.
//!
//! **On-policy through the split path.** The learner takes only transitions of the policy it
//! last published ([`crate::core::LearnerCore`] discards and counts the rest: a daemon keeps
//! flying while an optimisation round runs). Once `ppo_rollout` of them are in, one
//! [`Ppo::learn_rollout`]:
//! 1. orders the rollout by (actor, episode, step); a segment ends where the next transition
//!    is not the same episode's next step, at a termination or a truncation;
//! 2. `log π_old(a|s)` and `V(s)`, `V(s')` under the networks that flew it (the current ones:
//!    the ratio starts at exactly 1);
//! 3. GAE: `δ_t = r_t + γ (1 − d_t) V(s_{t+1}) − V(s_t)`, `A_t = δ_t + γλ A_{t+1}` within a
//!    segment (a truncated or unfinished segment bootstraps from `V(s')`), returns `A + V`;
//! 4. `ppo_epochs` passes over shuffled minibatches of `batch_size`: minimise
//!    `E[max(−Â ρ, −Â clip(ρ, 1 − ε, 1 + ε))]` (ρ = π/π_old, Â normalised) for the actor and
//!    `½ E[(V − R)²]` for the value network, one Adam step each.
//!
//! The weights are published after every round (the core does that), so the next rollout
//! is the new policy's.

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::{ActorParams, Learner, LearnerError, LearnerState, UpdateStats};
use crate::config::LearnerConfig;
use crate::nets::{ACT_DIM, Actor, OBS_DIM, ValueNet};
use crate::optim::Adam;
use crate::rng::Rng;

const STATE_FORMAT: &str = "ppo/1";

/// GAE over one ordered rollout: `values[i] = V(s_i)`, `next_values[i] = V(s_{i+1})`,
/// `terminated[i]` (no bootstrap), `segment_end[i]` (the recursion stops after `i`).
/// Returns the advantages.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    next_values: &[f32],
    terminated: &[bool],
    segment_end: &[bool],
    gamma: f64,
    lambda: f64,
) -> Vec<f32> {
    let n = rewards.len();
    let mut adv = vec![0.0f32; n];
    let mut next_adv = 0.0f64;
    for i in (0..n).rev() {
        if segment_end[i] {
            next_adv = 0.0;
        }
        let bootstrap = if terminated[i] {
            0.0
        } else {
            f64::from(next_values[i])
        };
        let delta = f64::from(rewards[i]) + gamma * bootstrap - f64::from(values[i]);
        next_adv = delta + gamma * lambda * next_adv;
        adv[i] = next_adv as f32;
    }
    adv
}

/// `mean(max(−Â ρ, −Â clip(ρ, 1 − ε, 1 + ε)))` for `[B, 1]` advantages and log-ratios.
pub fn clipped_policy_loss(adv: &Tensor, log_ratio: &Tensor, clip: f64) -> Tensor {
    let ratio = log_ratio.exp();
    let a = -(adv * &ratio);
    let b = -(adv * ratio.clamp(1.0 - clip, 1.0 + clip));
    a.maximum(&b).mean(Kind::Float)
}

/// Scales a flat gradient to norm ≤ `max_norm` (`clip_grad_norm_`).
fn clip_norm(g: Tensor, max_norm: f64) -> Tensor {
    let norm = g.norm().double_value(&[]);
    if norm.is_finite() && norm > max_norm {
        g * (max_norm / (norm + 1e-6))
    } else {
        g
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct PpoMeta {
    format: String,
    hidden: usize,
    actor_opt_t: u64,
    value_opt_t: u64,
    updates: u64,
    rounds: u64,
    shuffle_rng: u64,
}

/// PPO learner.
#[derive(Debug)]
pub struct Ppo {
    hidden: usize,
    gamma: f64,
    lambda: f64,
    clip: f64,
    epochs: u32,
    minibatch: usize,
    rollout: usize,
    reward_scale: f64,
    max_grad_norm: f64,
    device: Device,
    actor: Actor,
    value: ValueNet,
    actor_opt: Adam,
    value_opt: Adam,
    shuffle_rng: Rng,
    updates: u64,
    rounds: u64,
}

impl Ppo {
    /// Fresh networks from `cfg.seed` on `device`.
    pub fn new(cfg: &LearnerConfig, device: Device) -> Self {
        let mut init = Rng::derived(cfg.seed, 1);
        let h = cfg.hidden as i64;
        let actor = Actor::new(device, h, false, &mut init);
        let value = ValueNet::new(device, h, &mut init);
        Self {
            hidden: cfg.hidden,
            gamma: cfg.gamma,
            lambda: cfg.gae_lambda,
            clip: cfg.ppo_clip,
            epochs: cfg.ppo_epochs.max(1),
            minibatch: cfg.batch_size.max(1),
            rollout: cfg.ppo_rollout.max(1),
            reward_scale: cfg.reward_scale,
            max_grad_norm: cfg.max_grad_norm,
            device,
            actor_opt: Adam::new(&actor.p.flat, cfg.lr),
            value_opt: Adam::new(&value.p.flat, cfg.lr),
            actor,
            value,
            shuffle_rng: Rng::derived(cfg.seed, 3),
            updates: 0,
            rounds: 0,
        }
    }

    /// Optimisation rounds done (one per rollout).
    pub fn rounds(&self) -> u64 {
        self.rounds
    }

    /// Every tensor of the checkpoint, by name: the one list `state` writes and `load_state`
    /// restores.
    fn checkpoint_tensors(&self) -> [(&'static str, &Tensor); 6] {
        [
            ("actor", &self.actor.p.flat),
            ("value", &self.value.p.flat),
            ("adam_actor.m", &self.actor_opt.m),
            ("adam_actor.v", &self.actor_opt.v),
            ("adam_value.m", &self.value_opt.m),
            ("adam_value.v", &self.value_opt.v),
        ]
    }
}

/// Where each segment of an ordered rollout ends.
fn segment_ends(order: &[&proto::Transition]) -> Vec<bool> {
    (0..order.len())
        .map(|i| {
            let t = order[i];
            t.terminated
                || t.truncated
                || order.get(i + 1).is_none_or(|n| {
                    (n.actor_id, n.episode_id, n.step) != (t.actor_id, t.episode_id, t.step + 1)
                })
        })
        .collect()
}

impl Learner for Ppo {
    fn name(&self) -> &'static str {
        "ppo"
    }

    /// PPO learns from rollouts, never from replay batches.
    fn update(&mut self, _batch: &crate::replay::Batch) -> Result<UpdateStats, LearnerError> {
        Err(LearnerError::BadBatch(
            "PPO is on-policy: it learns from rollouts (learn_rollout), not replay batches".into(),
        ))
    }

    fn rollout_size(&self) -> Option<usize> {
        Some(self.rollout)
    }

    fn learn_rollout(
        &mut self,
        rollout: &[proto::Transition],
    ) -> Result<UpdateStats, LearnerError> {
        let n = rollout.len();
        if n == 0 {
            return Err(LearnerError::BadBatch("an empty rollout".into()));
        }
        let mut order: Vec<&proto::Transition> = rollout.iter().collect();
        order.sort_by_key(|t| (t.actor_id, t.episode_id, t.step));
        let ends = segment_ends(&order);
        let flat = |f: &dyn Fn(&proto::Transition) -> &[f32]| -> Vec<f32> {
            order.iter().flat_map(|t| f(t).iter().copied()).collect()
        };
        let dev = self.device;
        let n_i = n as i64;
        let obs = Tensor::from_slice(&flat(&|t| &t.obs[..]))
            .view([n_i, OBS_DIM])
            .to_device(dev);
        let next_obs = Tensor::from_slice(&flat(&|t| &t.next_obs[..]))
            .view([n_i, OBS_DIM])
            .to_device(dev);
        let actions = Tensor::from_slice(&flat(&|t| &t.action[..]))
            .view([n_i, ACT_DIM])
            .to_device(dev);
        let to_vec = |x: &Tensor| -> Result<Vec<f32>, LearnerError> {
            Ok(Vec::<f32>::try_from(
                &x.reshape([-1]).to_device(Device::Cpu),
            )?)
        };
        let (log_old, values, next_values) = tch::no_grad(|| {
            (
                self.actor.log_prob_of(&obs, &actions),
                self.value.forward(&obs),
                self.value.forward(&next_obs),
            )
        });
        let rewards: Vec<f32> = order
            .iter()
            .map(|t| (f64::from(t.reward.total) * self.reward_scale) as f32)
            .collect();
        let terminated: Vec<bool> = order.iter().map(|t| t.terminated).collect();
        let v = to_vec(&values)?;
        let adv = gae(
            &rewards,
            &v,
            &to_vec(&next_values)?,
            &terminated,
            &ends,
            self.gamma,
            self.lambda,
        );
        let returns: Vec<f32> = adv.iter().zip(&v).map(|(a, v)| a + v).collect();
        let adv_t = Tensor::from_slice(&adv).view([n_i, 1]).to_device(dev);
        let ret_t = Tensor::from_slice(&returns).view([n_i, 1]).to_device(dev);

        let mb = self.minibatch.min(n);
        let mut idx: Vec<i64> = (0..n_i).collect();
        let (mut pg_last, mut v_last, mut ent_last) = (0.0, 0.0, 0.0);
        for _ in 0..self.epochs {
            // Fisher–Yates with the learner's own (checkpointed) generator.
            for i in (1..idx.len()).rev() {
                let j = self.shuffle_rng.below(i as u64 + 1) as usize;
                idx.swap(i, j);
            }
            for chunk in idx.chunks(mb) {
                let ix = Tensor::from_slice(chunk).to_device(dev);
                let (o, a) = (obs.index_select(0, &ix), actions.index_select(0, &ix));
                let a_mb = adv_t.index_select(0, &ix);
                let a_mb = if chunk.len() > 1 {
                    (&a_mb - a_mb.mean(Kind::Float)) / (a_mb.std(true) + 1e-8)
                } else {
                    a_mb
                };
                let log_new = self.actor.log_prob_of(&o, &a);
                let pg = clipped_policy_loss(
                    &a_mb,
                    &(&log_new - log_old.index_select(0, &ix)),
                    self.clip,
                );
                let grads = Tensor::f_run_backward(&[&pg], &self.actor.p.params, false, false)?;
                let g = clip_norm(self.actor.p.flat_grad(&grads), self.max_grad_norm);
                self.actor_opt.step(&mut self.actor.p.flat, &g);

                let v_pred = self.value.forward(&o);
                let v_loss = (v_pred - ret_t.index_select(0, &ix))
                    .square()
                    .mean(Kind::Float)
                    * 0.5;
                let grads = Tensor::f_run_backward(&[&v_loss], &self.value.p.params, false, false)?;
                let g = clip_norm(self.value.p.flat_grad(&grads), self.max_grad_norm);
                self.value_opt.step(&mut self.value.p.flat, &g);
                self.updates += 1;
                pg_last = pg.double_value(&[]);
                v_last = v_loss.double_value(&[]);
                ent_last = -log_new.mean(Kind::Float).double_value(&[]);
            }
        }
        self.rounds += 1;
        for (what, x) in [("policy loss", pg_last), ("value loss", v_last)] {
            if !x.is_finite() {
                return Err(LearnerError::NonFinite {
                    what,
                    update: self.updates,
                });
            }
        }
        let v_mean = f64::from(v.iter().sum::<f32>()) / n as f64;
        Ok(UpdateStats {
            qf1_loss: v_last,
            qf2_loss: v_last,
            actor_loss: pg_last,
            qf1_mean: v_mean,
            qf2_mean: v_mean,
            entropy: ent_last,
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
        proto::ExplorationMode::Stochastic
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.actor_opt.lr = lr;
        self.value_opt.lr = lr;
    }

    /// No temperature.
    fn set_alpha_floor(&mut self, _alpha_min: f64) {}

    fn alpha(&self) -> Option<f64> {
        None
    }

    fn state(&self) -> Result<LearnerState, LearnerError> {
        let meta = serde_json::to_value(PpoMeta {
            format: STATE_FORMAT.to_owned(),
            hidden: self.hidden,
            actor_opt_t: self.actor_opt.t,
            value_opt_t: self.value_opt.t,
            updates: self.updates,
            rounds: self.rounds,
            shuffle_rng: self.shuffle_rng.state(),
        })
        .map_err(|e| LearnerError::BadState(format!("encoding the PPO scalars: {e}")))?;
        Ok(LearnerState::of(&self.checkpoint_tensors(), meta))
    }

    fn load_state(&mut self, st: &LearnerState) -> Result<(), LearnerError> {
        let meta: PpoMeta = serde_json::from_value(st.meta.clone())
            .map_err(|e| LearnerError::BadState(format!("PPO scalars: {e}")))?;
        super::check_format((&meta.format, meta.hidden), (STATE_FORMAT, self.hidden))?;
        st.restore_into(&self.checkpoint_tensors())?;
        self.actor_opt.t = meta.actor_opt_t;
        self.value_opt.t = meta.value_opt_t;
        self.updates = meta.updates;
        self.rounds = meta.rounds;
        self.shuffle_rng = Rng::from_state(meta.shuffle_rng);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_by_hand() {
        // Segment [0, 1] ends by truncation at 1 (bootstraps V(s') = 10), segment [2] is
        // terminated. γ = 0.9, λ = 0.5, V = [1, 2, 3].
        // δ1 = 0 + 0.9·10 − 2 = 7; A1 = 7.
        // δ0 = 1 + 0.9·5 − 1 = 4.5 (V(s'_0) = 5); A0 = 4.5 + 0.45·7 = 7.65.
        // δ2 = 2 − 3 = −1 (terminated); A2 = −1.
        let a = gae(
            &[1.0, 0.0, 2.0],
            &[1.0, 2.0, 3.0],
            &[5.0, 10.0, 99.0],
            &[false, false, true],
            &[false, true, true],
            0.9,
            0.5,
        );
        for (x, w) in a.iter().zip([7.65, 7.0, -1.0]) {
            assert!((x - w).abs() < 1e-5, "{a:?}");
        }
    }

    #[test]
    fn clipped_loss_by_hand() {
        // Â = 1, ρ = 1.5 → min(1.5, 1.2) = 1.2 → loss −1.2; Â = −1, ρ = 0.5 → max(0.5, 0.8)
        // → −(−0.8)... per row: max(−Âρ, −Â clip ρ): row 2: max(0.5, 0.8) = 0.8.
        // mean(−1.2, 0.8) = −0.2.
        let adv = Tensor::from_slice(&[1.0f32, -1.0]).view([2, 1]);
        let lr = Tensor::from_slice(&[1.5f32.ln(), 0.5f32.ln()]).view([2, 1]);
        let l = clipped_policy_loss(&adv, &lr, 0.2).double_value(&[]);
        assert!((l + 0.2).abs() < 1e-5, "{l}");
    }

    fn transition(
        actor: u32,
        episode: u64,
        step: u32,
        rng: &mut Rng,
        reward: f32,
    ) -> proto::Transition {
        let mut t = proto::samples::transition(actor, episode, step);
        t.actor_id = actor;
        t.episode_id = episode;
        t.step = step;
        rng.fill_normal(&mut t.obs);
        rng.fill_normal(&mut t.next_obs);
        rng.fill_uniform(&mut t.action, -0.9, 0.9);
        t.reward.total = reward;
        t.terminated = false;
        t.truncated = false;
        t
    }

    #[test]
    fn segments_split_where_the_episode_or_the_step_sequence_breaks() {
        let mut rng = Rng::new(1);
        let mut ts = [
            transition(0, 1, 0, &mut rng, 0.0),
            transition(0, 1, 1, &mut rng, 0.0),
            transition(0, 1, 3, &mut rng, 0.0), // step 2 was discarded
            transition(1, 1, 0, &mut rng, 0.0),
        ];
        ts[3].terminated = true;
        let order: Vec<&proto::Transition> = ts.iter().collect();
        assert_eq!(segment_ends(&order), [false, true, true, true]);
    }

    #[test]
    fn a_round_raises_the_log_prob_of_advantaged_actions() {
        // Reward +1 for a0 > 0, −1 otherwise, one-step episodes: after a round the policy
        // puts more density on the rewarded actions than before.
        let cfg = LearnerConfig {
            hidden: 32,
            batch_size: 64,
            lr: 1e-3,
            ppo_rollout: 512,
            ppo_epochs: 10,
            ..LearnerConfig::default()
        };
        let mut ppo = Ppo::new(&cfg, Device::Cpu);
        let mut rng = Rng::new(2);
        let ts: Vec<proto::Transition> = (0..512)
            .map(|i| {
                let mut t = transition(0, i, 0, &mut rng, 0.0);
                t.reward.total = if t.action[0] > 0.0 { 1.0 } else { -1.0 };
                t.terminated = true;
                t
            })
            .collect();
        let mean_logp = |ppo: &Ppo, good: bool| {
            let sel: Vec<&proto::Transition> =
                ts.iter().filter(|t| (t.action[0] > 0.0) == good).collect();
            let o: Vec<f32> = sel.iter().flat_map(|t| t.obs).collect();
            let a: Vec<f32> = sel.iter().flat_map(|t| t.action).collect();
            let n = sel.len() as i64;
            tch::no_grad(|| {
                ppo.actor
                    .log_prob_of(
                        &Tensor::from_slice(&o).view([n, 22]),
                        &Tensor::from_slice(&a).view([n, 7]),
                    )
                    .mean(Kind::Float)
                    .double_value(&[])
            })
        };
        let (g0, b0) = (mean_logp(&ppo, true), mean_logp(&ppo, false));
        let s = ppo.learn_rollout(&ts).unwrap();
        let (g1, b1) = (mean_logp(&ppo, true), mean_logp(&ppo, false));
        assert!(
            g1 - g0 > 0.05 && b1 - b0 < g1 - g0,
            "good {g0} → {g1}, bad {b0} → {b1}"
        );
        assert_eq!((ppo.updates(), ppo.rounds()), (80, 1));
        assert!(s.actor_loss.is_finite() && s.qf1_loss.is_finite());
        // The state round-trips and a second learner continues identically.
        let st = ppo.state().unwrap();
        let mut b = Ppo::new(&LearnerConfig { seed: 9, ..cfg }, Device::Cpu);
        b.load_state(&st).unwrap();
        assert_eq!(
            ppo.learn_rollout(&ts).unwrap(),
            b.learn_rollout(&ts).unwrap()
        );
        let replay = crate::learner::td3::tests::filled_replay(64, 1);
        let batch = replay.sample(&mut rng, 8, Device::Cpu, &mut Vec::new());
        assert!(
            ppo.update(&batch)
                .unwrap_err()
                .to_string()
                .contains("on-policy")
        );
    }
}
