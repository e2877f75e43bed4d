//! Soft Actor-Critic with automatic temperature — Haarnoja et al., "Soft Actor-Critic
//! Algorithms and Applications", arXiv:1812.05905 (2018), Algorithm 1 — and the CG-SAC
//! temperature floor of the paper (§IV-B "SAC Update and Curriculum Schedule", Algorithm 1
//! line "update α by minimizing J(α) subject to α ≥ α_min").
//!
//! One [`Sac::update`] on a batch `(s, a, r, s', d)`:
//! 1. target `y = r + γ(1 − d)(min_c Q̂_c(s', ã') − α log π(ã'|s'))`, `ã' ~ π(·|s')`;
//! 2. critics: minimise `J_Q(φ_c) = E[½ (Q_c(s, a) − y)²]` for c = 1, 2 (one Adam step on both);
//! 3. actor: minimise `J_π(θ) = E[α log π(ã|s) − min_c Q_c(s, ã)]` with `ã = tanh(μ + σε)`
//!    (reparameterised, through the critics just updated, frozen: no critic-parameter
//!    gradients);
//! 4. temperature: minimise `J(α) = E[−log α · (log π(ã|s) + H̄)]` (softlearning's and SB3's
//!    log-α form) with the log π of step 3, then **the floor**: `log α ← max(log α, log α_min)`,
//!    the projection of the Adam step onto the feasible set `α ≥ α_min(e)`. The Adam moments
//!    are kept, so while α sits on the floor its momentum keeps pushing down, and α leaves
//!    the floor as soon as the gradient turns;
//! 5. targets: `φ̂_c ← τ φ_c + (1 − τ) φ̂_c`.
//!
//! α of the update is the value before step 4 (as in CleanRL). Vanilla SAC is this with the
//! floor off (`use_alpha_floor = false`) and the final constraints from episode 0.
//!
//! With a reward head (`reward_head = shared | myopic_radio`, not in the paper) each critic
//! outputs `[R_c, F_c]` and `Q_c = R_c + F_c`: step 2 minimises
//! `½ (R_c − r)² + ½ (sg(R_c) + F_c − y)²` (`sg`: no gradient), and step 3 uses `Q_c`, or
//! under `myopic_radio` `R_c(s, ã) + F_c(s, [ã_flight, sg(ã_radio)])`.

use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use super::{ActorParams, Learner, LearnerError, LearnerState, UpdateStats};
use crate::config::{LearnerConfig, RewardHead};
use crate::nets::{ACT_DIM, Actor, TwinCritic, squash};
use crate::optim::{Adam, ScalarAdam};
use crate::replay::{Batch, ROW};
use crate::rng::Rng;

const STATE_FORMAT: &str = "sac/1";

/// `y = r + γ (1 − d) (min_q_next − α log π(ã'|s'))`, all `[B, 1]`.
pub fn td_target(
    reward: &Tensor,
    done: &Tensor,
    min_q_next: &Tensor,
    log_prob_next: &Tensor,
    alpha: f64,
    gamma: f64,
) -> Tensor {
    let v = min_q_next - log_prob_next * alpha;
    reward + (1.0 - done) * v * gamma
}

/// `[J_Q(φ1), J_Q(φ2)]` = `½ mean((Q_c − y)²)` for twin outputs `q_c [B, 1]`, `y [B, 1]`.
pub fn critic_losses(q: &[Tensor; 2], y: &Tensor) -> [Tensor; 2] {
    let l = |qc: &Tensor| (qc - y).square().mean(Kind::Float) * 0.5;
    [l(&q[0]), l(&q[1])]
}

/// The action's first `FLIGHT_DIMS` components are the velocity command; the rest (a3 … a6)
/// the radio: the comm/sensing split and the user allocation.
pub const FLIGHT_DIMS: i64 = 3;

/// `[J_c]` = `½ mean((R_c − r)²) + ½ mean((sg(R_c) + F_c − y)²)` for reward-head critic
/// outputs `out_c = [R_c, F_c]` `[B, 2]`, step rewards `r [B, 1]` and TD targets `y [B, 1]`.
pub fn reward_head_losses(out: &[Tensor; 2], r: &Tensor, y: &Tensor) -> [Tensor; 2] {
    let l = |o: &Tensor| {
        let rc = o.narrow(1, 0, 1);
        let q = rc.detach() + o.narrow(1, 1, 1);
        ((&rc - r).square().mean(Kind::Float) + (q - y).square().mean(Kind::Float)) * 0.5
    };
    [l(&out[0]), l(&out[1])]
}

/// `Q_c = R_c + F_c` `[B, 1]` of reward-head outputs `[B, 2]`.
pub fn q_of_heads(out: &Tensor) -> Tensor {
    out.sum_dim_intlist(1, true, Kind::Float)
}

/// `J_π = mean(α log π − min_c Q_c)` for `log_prob [B, 1]`, twin `q_c [B, 1]`.
pub fn actor_loss(log_prob: &Tensor, q: &[Tensor; 2], alpha: f64) -> Tensor {
    (log_prob * alpha - q[0].minimum(&q[1])).mean(Kind::Float)
}

/// The behaviour-cloning term on demonstration rows and the share of them it clones:
/// `scale · mean(m · Σ_i β_i (tanh μ_i(s) − a_demo,i)² / |A|)`, `m = [q_demo > q_pi]` with the
/// Q-filter, else 1. `mean_action` (tanh μ, with autograd) and `demo_action` are `[D, 7]`,
/// `weights` (β_i per action dimension) `[1, 7]` or per row `[D, 7]`, `q_demo` and `q_pi`
/// (no autograd) `[D, 1]`; `scale` is `mean|Q|` of the batch (TD3+BC's normalisation).
pub fn bc_loss(
    mean_action: &Tensor,
    demo_action: &Tensor,
    q_demo: &Tensor,
    q_pi: &Tensor,
    q_filter: bool,
    weights: &Tensor,
    scale: &Tensor,
) -> (Tensor, Tensor) {
    let per_row = ((mean_action - demo_action).square() * weights).mean_dim(1, true, Kind::Float);
    let m = if q_filter {
        q_demo.gt_tensor(q_pi).to_kind(Kind::Float)
    } else {
        Tensor::ones_like(q_demo)
    };
    let loss = (per_row * &m).mean(Kind::Float) * scale;
    (loss, m.mean(Kind::Float))
}

/// `(J(α), ∂J/∂log α)` for `J(α) = −log α · (mean log π + H̄)`.
pub fn alpha_loss_and_grad(log_alpha: f64, mean_log_prob: f64, target_entropy: f64) -> (f64, f64) {
    let g = -(mean_log_prob + target_entropy);
    (log_alpha * g, g)
}

/// Scalars of the SAC state (the tensors travel separately).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SacMeta {
    format: String,
    hidden: usize,
    /// Absent in states written before the option existed: `off`.
    #[serde(default)]
    reward_head: RewardHead,
    log_alpha: f64,
    alpha_floor: f64,
    alpha_opt: ScalarAdam,
    actor_opt_t: u64,
    critic_opt_t: u64,
    updates: u64,
    noise_rng: u64,
}

/// SAC / CG-SAC learner.
#[derive(Debug)]
pub struct Sac {
    hidden: usize,
    gamma: f64,
    tau: f64,
    reward_scale: f64,
    target_entropy: f64,
    use_floor: bool,
    reward_head: RewardHead,
    cloning: CloningTerm,
    /// `learner.actor_rl_weight`: the weight of `mean(α log π − min Q)` in `J_π`.
    actor_rl_weight: f64,
    device: Device,
    actor: Actor,
    critic: TwinCritic,
    target: TwinCritic,
    actor_opt: Adam,
    critic_opt: Adam,
    log_alpha: f64,
    alpha_opt: ScalarAdam,
    alpha_floor: f64,
    noise_rng: Rng,
    noise: Vec<f32>,
    updates: u64,
}

impl Sac {
    /// Fresh networks from `cfg.seed` on `device` (targets = critics).
    pub fn new(cfg: &LearnerConfig, device: Device) -> Self {
        let mut init = Rng::derived(cfg.seed, 1);
        let h = cfg.hidden as i64;
        let actor = Actor::new(device, h, cfg.bf16_matmul, &mut init);
        let outputs = if cfg.reward_head == RewardHead::Off {
            1
        } else {
            2
        };
        let critic =
            TwinCritic::with_outputs(device, h, cfg.bf16_matmul, true, 2, outputs, &mut init);
        let mut target =
            TwinCritic::with_outputs(device, h, cfg.bf16_matmul, false, 2, outputs, &mut init);
        tch::no_grad(|| target.p.flat.copy_(&critic.p.flat));
        Self {
            hidden: cfg.hidden,
            gamma: cfg.gamma,
            tau: cfg.tau,
            reward_scale: cfg.reward_scale,
            target_entropy: cfg.target_entropy,
            use_floor: cfg.use_alpha_floor,
            reward_head: cfg.reward_head,
            cloning: CloningTerm::new(cfg, device),
            actor_rl_weight: cfg.actor_rl_weight,
            device,
            actor_opt: Adam::new(&actor.p.flat, cfg.lr),
            critic_opt: Adam::new(&critic.p.flat, cfg.lr),
            actor,
            critic,
            target,
            log_alpha: cfg.initial_alpha.ln(),
            alpha_opt: ScalarAdam::new(cfg.lr),
            alpha_floor: 0.0,
            noise_rng: Rng::derived(cfg.seed, 2),
            noise: Vec::new(),
            updates: 0,
        }
    }

    /// The actor network (for evaluation and tests).
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// The device the networks live on.
    pub fn device(&self) -> Device {
        self.device
    }

    fn apply_floor(&mut self) {
        if self.use_floor && self.alpha_floor > 0.0 {
            self.log_alpha = self.log_alpha.max(self.alpha_floor.ln());
        }
    }

    /// Every tensor of the checkpoint, by name: the one list `state` writes and `load_state`
    /// restores.
    fn checkpoint_tensors(&self) -> [(&'static str, &Tensor); 7] {
        [
            ("actor", &self.actor.p.flat),
            ("critic", &self.critic.p.flat),
            ("critic_target", &self.target.p.flat),
            ("adam_actor.m", &self.actor_opt.m),
            ("adam_actor.v", &self.actor_opt.v),
            ("adam_critic.m", &self.critic_opt.m),
            ("adam_critic.v", &self.critic_opt.v),
        ]
    }
}

impl Learner for Sac {
    fn name(&self) -> &'static str {
        "sac"
    }

    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnerError> {
        let n = batch.len();
        if n == 0 || batch.data.size().get(1) != Some(&(ROW as i64)) {
            return Err(LearnerError::BadBatch(format!(
                "shape {:?}, expected [B > 0, {ROW}]",
                batch.data.size()
            )));
        }
        let alpha = self.log_alpha.exp();
        // ε for s' and for s, drawn from the learner's own generator (checkpointed).
        self.noise.resize((2 * n * ACT_DIM) as usize, 0.0);
        self.noise_rng.fill_normal(&mut self.noise);
        let noise = Tensor::from_slice(&self.noise)
            .view([2, n, ACT_DIM])
            .to_device(self.device);
        let (obs, next_obs) = (batch.obs(), batch.next_obs());
        let heads = self.reward_head != RewardHead::Off;
        let reward = batch.reward() * self.reward_scale;

        // 1. TD target, no autograd.
        let y = tch::no_grad(|| {
            let next = self.actor.sample(&next_obs, &noise.get(0));
            let mut q_next = self
                .target
                .forward(&Tensor::cat(&[&next_obs, &next.action], 1));
            if heads {
                q_next = q_next.map(|o| q_of_heads(&o));
            }
            td_target(
                &reward,
                &batch.done(),
                &q_next[0].minimum(&q_next[1]),
                &next.log_prob,
                alpha,
                self.gamma,
            )
        });

        // 2. Critics: one backward for both, gradients only for the critic parameters.
        let out = self.critic.forward(&batch.obs_action());
        let (qf_losses, q) = if heads {
            let l = reward_head_losses(&out, &reward, &y);
            (l, out.each_ref().map(q_of_heads))
        } else {
            (critic_losses(&out, &y), out)
        };
        let grads = Tensor::f_run_backward(
            &[&qf_losses[0] + &qf_losses[1]],
            &self.critic.p.params,
            false,
            false,
        )?;
        let g = self.critic.p.flat_grad(&grads);
        self.critic_opt.step(&mut self.critic.p.flat, &g);

        // 3. Actor through the updated critics, which are frozen meanwhile: autograd records
        //    no parameter-gradient work for them (asking `run_backward` for the actor's
        //    gradients only is not enough: 107 → 120 updates/s at batch 512, BENCHMARKS.md).
        self.critic.p.set_trainable(false);
        let (pi_mean, pi_log_std) = self.actor.forward(&obs);
        let pi = squash(&pi_mean, &pi_log_std, &noise.get(1));
        let out_pi = self.critic.forward(&Tensor::cat(&[&obs, &pi.action], 1));
        let q_pi = match self.reward_head {
            RewardHead::Off => out_pi,
            RewardHead::Shared => out_pi.each_ref().map(q_of_heads),
            RewardHead::MyopicRadio => {
                // Same action values, the radio's gradient path cut for F.
                let flight = pi.action.narrow(1, 0, FLIGHT_DIMS);
                let radio = pi
                    .action
                    .narrow(1, FLIGHT_DIMS, ACT_DIM - FLIGHT_DIMS)
                    .detach();
                let out_f = self
                    .critic
                    .forward(&Tensor::cat(&[&obs, &flight, &radio], 1));
                [0, 1].map(|c| out_pi[c].narrow(1, 0, 1) + out_f[c].narrow(1, 1, 1))
            }
        };
        // The RL term, entropy and Q together, times `actor_rl_weight` (1: untouched, bit for
        // bit; 0: left out, the cloning term alone trains the actor).
        let w = self.actor_rl_weight;
        let mut pi_loss = (w > 0.0).then(|| {
            let rl = actor_loss(&pi.log_prob, &q_pi, alpha);
            if w == 1.0 { rl } else { rl * w }
        });
        // 3b. Behaviour cloning on the batch's demonstration rows (the last `demos`).
        let (bc, accepted) = if self.cloning.active(batch) {
            let (q_data, q_pi_min) =
                tch::no_grad(|| (q[0].minimum(&q[1]), q_pi[0].minimum(&q_pi[1])));
            // tanh on the demonstration rows only: the rest of the batch is not cloned.
            let action = CloningTerm::demo_rows(batch, &pi_mean).tanh();
            let (bc, accepted) = self.cloning.loss(batch, &action, &q_data, &q_pi_min);
            pi_loss = Some(match pi_loss.take() {
                Some(mut l) => {
                    l += &bc;
                    l
                }
                None => bc.shallow_clone(),
            });
            (Some(bc), Some(accepted))
        } else {
            (None, None)
        };
        // No actor loss (weight 0, no demonstration rows in the batch): no actor step.
        let pi_loss = super::actor_step(
            pi_loss,
            &mut self.actor,
            &mut self.actor_opt,
            &self.critic.p,
            self.device,
        )?;

        // One device → host copy for every scalar of the update.
        let scalars = tch::no_grad(|| {
            Tensor::stack(
                &[
                    qf_losses[0].shallow_clone(),
                    qf_losses[1].shallow_clone(),
                    pi_loss.shallow_clone(),
                    pi.log_prob.mean(Kind::Float),
                    q[0].mean(Kind::Float),
                    q[1].mean(Kind::Float),
                    bc.as_ref().map_or_else(
                        || Tensor::zeros([], (Kind::Float, self.device)),
                        |t| t.detach(),
                    ),
                    accepted.as_ref().map_or_else(
                        || Tensor::zeros([], (Kind::Float, self.device)),
                        |t| t.shallow_clone(),
                    ),
                ],
                0,
            )
            .to_kind(Kind::Double)
            .to_device(Device::Cpu)
        });
        let s = Vec::<f64>::try_from(&scalars)?;

        // 4. Temperature, then the CG-SAC floor (projection onto α ≥ α_min).
        let (alpha_loss, g_alpha) = alpha_loss_and_grad(self.log_alpha, s[3], self.target_entropy);
        self.log_alpha = self.alpha_opt.step(self.log_alpha, g_alpha);
        self.apply_floor();

        // 5. Targets.
        self.target.soft_update_from(&self.critic, self.tau);
        self.updates += 1;

        let stats = UpdateStats {
            qf1_loss: s[0],
            qf2_loss: s[1],
            actor_loss: s[2],
            alpha_loss,
            alpha,
            alpha_next: self.log_alpha.exp(),
            qf1_mean: s[4],
            qf2_mean: s[5],
            entropy: -s[3],
            update: self.updates,
            bc_loss: s[6],
            demo_accepted: accepted.is_some().then_some(s[7]),
        };
        for (what, v) in [
            ("critic loss", s[0] + s[1]),
            ("actor loss", s[2]),
            ("log alpha", self.log_alpha),
        ] {
            if !v.is_finite() {
                return Err(LearnerError::NonFinite {
                    what,
                    update: self.updates,
                });
            }
        }
        Ok(stats)
    }

    fn updates(&self) -> u64 {
        self.updates
    }

    fn actor_params(&self) -> Result<ActorParams, LearnerError> {
        self.actor.actor_params()
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.actor_opt.lr = lr;
        self.critic_opt.lr = lr;
    }

    fn set_alpha_floor(&mut self, alpha_min: f64) {
        self.alpha_floor = if alpha_min.is_finite() && alpha_min > 0.0 {
            alpha_min
        } else {
            0.0
        };
        self.apply_floor();
    }

    fn alpha(&self) -> Option<f64> {
        Some(self.log_alpha.exp())
    }

    fn exploration(&self) -> proto::ExplorationMode {
        proto::ExplorationMode::Stochastic
    }

    fn state(&self) -> Result<LearnerState, LearnerError> {
        let meta = SacMeta {
            format: STATE_FORMAT.to_owned(),
            hidden: self.hidden,
            reward_head: self.reward_head,
            log_alpha: self.log_alpha,
            alpha_floor: self.alpha_floor,
            alpha_opt: self.alpha_opt,
            actor_opt_t: self.actor_opt.t,
            critic_opt_t: self.critic_opt.t,
            updates: self.updates,
            noise_rng: self.noise_rng.state(),
        };
        let meta = serde_json::to_value(meta)
            .map_err(|e| LearnerError::BadState(format!("encoding the SAC scalars: {e}")))?;
        Ok(LearnerState::of(&self.checkpoint_tensors(), meta))
    }

    fn load_state(&mut self, st: &LearnerState) -> Result<(), LearnerError> {
        let meta: SacMeta = serde_json::from_value(st.meta.clone())
            .map_err(|e| LearnerError::BadState(format!("SAC scalars: {e}")))?;
        super::check_format((&meta.format, meta.hidden), (STATE_FORMAT, self.hidden))?;
        if meta.reward_head != self.reward_head {
            return Err(LearnerError::BadState(format!(
                "the state's critics have reward_head `{}`, this learner's `{}`",
                meta.reward_head.as_str(),
                self.reward_head.as_str()
            )));
        }
        st.restore_into(&self.checkpoint_tensors())?;
        self.actor_opt.t = meta.actor_opt_t;
        self.critic_opt.t = meta.critic_opt_t;
        self.log_alpha = meta.log_alpha;
        self.alpha_floor = meta.alpha_floor;
        self.alpha_opt = meta.alpha_opt;
        self.updates = meta.updates;
        self.noise_rng = Rng::from_state(meta.noise_rng);
        Ok(())
    }
}

/// The behaviour-cloning term of an off-policy actor loss (SAC's, TD3's and DDPG's, one
/// definition): [`bc_loss`] on a batch's demonstration rows, the last [`Batch::demos`], of
/// which the last [`Batch::radio_only`] are radio labels whose flight is not cloned.
#[derive(Debug)]
pub struct CloningTerm {
    /// Any β_i > 0.
    on: bool,
    /// β_i per action dimension, `[1, 7]`: `bc_weight` on the flight, `bc_radio_weight` (or
    /// `bc_weight`) on the radio.
    weights: Tensor,
    /// `weights` with the flight's β set to 0: radio-label rows.
    radio_only_weights: Tensor,
    q_filter: bool,
}

impl CloningTerm {
    /// The term `cfg` asks for (`bc_weight`, `bc_radio_weight`, `bc_q_filter`).
    pub fn new(cfg: &LearnerConfig, device: Device) -> Self {
        Self {
            on: cfg.behaviour_cloning(),
            weights: bc_weight_row(cfg.bc_weight, cfg, device),
            radio_only_weights: bc_weight_row(0.0, cfg, device),
            q_filter: cfg.bc_q_filter,
        }
    }

    /// Whether the term applies to `batch`: on, and the batch holds demonstration rows.
    pub fn active(&self, batch: &Batch) -> bool {
        self.on && batch.demos > 0
    }

    /// The demonstration rows of a per-row tensor of `batch` (`[B, …]` → `[D, …]`).
    pub fn demo_rows(batch: &Batch, x: &Tensor) -> Tensor {
        let n = x.size()[0];
        let k = batch.demos.clamp(1, n);
        x.narrow(0, n - k, k)
    }

    /// `(loss, share of the demonstration rows cloned)` for the actor's deterministic action
    /// on the demonstration rows `action` (`[D, 7]`, [`Self::demo_rows`], with autograd), the
    /// critics' value of the batch's own actions `q_data` and of the actor's `q_pi` on every
    /// row (`[B, 1]`, no autograd; the Q-filter compares them, and `mean|q_pi|` over the
    /// batch scales the term). Call only when [`Self::active`].
    pub fn loss(
        &self,
        batch: &Batch,
        action: &Tensor,
        q_data: &Tensor,
        q_pi: &Tensor,
    ) -> (Tensor, Tensor) {
        let rows = |x: &Tensor| Self::demo_rows(batch, x);
        let k = action.size()[0];
        let scale = q_pi.abs().mean(Kind::Float);
        // Radio-label rows last: their flight is the actor's own, not cloned.
        let r = batch.radio_only.clamp(0, k);
        let weights = if r > 0 {
            Tensor::cat(
                &[
                    self.weights.expand([k - r, ACT_DIM], false),
                    self.radio_only_weights.expand([r, ACT_DIM], false),
                ],
                0,
            )
        } else {
            self.weights.shallow_clone()
        };
        bc_loss(
            action,
            &rows(&batch.action()),
            &rows(q_data),
            &rows(q_pi),
            self.q_filter,
            &weights,
            &scale,
        )
    }
}

/// The behaviour-cloning weights β per action dimension, `[1, ACT_DIM]`: `flight` on a0 … a2,
/// `bc_radio_weight` (else `bc_weight`) on the radio a3 … a6.
fn bc_weight_row(flight: f64, cfg: &LearnerConfig, device: Device) -> Tensor {
    let radio = cfg.bc_radio_weight.unwrap_or(cfg.bc_weight);
    let w: Vec<f32> = (0..ACT_DIM)
        .map(|d| if d < FLIGHT_DIMS { flight } else { radio } as f32)
        .collect();
    Tensor::from_slice(&w).view([1, ACT_DIM]).to_device(device)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::replay::{Batch, Replay};

    fn t(v: &[f32], shape: &[i64]) -> Tensor {
        Tensor::from_slice(v).view(shape)
    }
    fn vals(x: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&x.reshape([-1])).unwrap()
    }

    #[test]
    fn td_target_by_hand() {
        // Row 1: r = 1, d = 0, min Q' = 10, log π' = −2, α = 0.5, γ = 0.9:
        //        y = 1 + 0.9·(10 + 1) = 10.9.
        // Row 2: terminated: y = r = −3.
        let y = td_target(
            &t(&[1.0, -3.0], &[2, 1]),
            &t(&[0.0, 1.0], &[2, 1]),
            &t(&[10.0, 99.0], &[2, 1]),
            &t(&[-2.0, 5.0], &[2, 1]),
            0.5,
            0.9,
        );
        let y = vals(&y);
        assert!(
            (y[0] - 10.9).abs() < 1e-5 && (y[1] + 3.0).abs() < 1e-6,
            "{y:?}"
        );
    }

    #[test]
    fn critic_losses_by_hand() {
        // y = [1, 2]; Q1 = [2, 2] → ½·mean(1, 0) = 0.25; Q2 = [0, 5] → ½·mean(1, 9) = 2.5.
        let q = [t(&[2.0, 2.0], &[2, 1]), t(&[0.0, 5.0], &[2, 1])];
        let l: Vec<f32> = critic_losses(&q, &t(&[1.0, 2.0], &[2, 1]))
            .iter()
            .map(|x| x.double_value(&[]) as f32)
            .collect();
        assert!(
            (l[0] - 0.25).abs() < 1e-6 && (l[1] - 2.5).abs() < 1e-6,
            "{l:?}"
        );
    }

    #[test]
    fn actor_loss_by_hand() {
        // log π = [−1, 3], α = 0.2; Q1 = [4, 1], Q2 = [2, 6] → min = [2, 1];
        // J = mean(−0.2 − 2, 0.6 − 1) = mean(−2.2, −0.4) = −1.3.
        let l = actor_loss(
            &t(&[-1.0, 3.0], &[2, 1]),
            &[t(&[4.0, 1.0], &[2, 1]), t(&[2.0, 6.0], &[2, 1])],
            0.2,
        );
        assert!((l.double_value(&[]) + 1.3).abs() < 1e-6);
    }

    #[test]
    fn reward_head_losses_by_hand() {
        // Critic 1: R = [1, 0], F = [2, 1]; r = [0, 0], y = [3, 3]:
        //   ½·mean(1, 0) + ½·mean((3 − 3)², (1 − 3)²) = 0.25 + 1 = 1.25.
        // Critic 2: R = r, F = y − r: zero.
        let out = [
            t(&[1.0, 2.0, 0.0, 1.0], &[2, 2]),
            t(&[0.0, 3.0, 0.0, 3.0], &[2, 2]),
        ];
        let r = t(&[0.0, 0.0], &[2, 1]);
        let y = t(&[3.0, 3.0], &[2, 1]);
        let l: Vec<f64> = reward_head_losses(&out, &r, &y)
            .iter()
            .map(|x| x.double_value(&[]))
            .collect();
        assert!((l[0] - 1.25).abs() < 1e-6 && l[1].abs() < 1e-9, "{l:?}");
        assert_eq!(vals(&q_of_heads(&out[0])), [3.0, 1.0]);
    }

    #[test]
    fn the_td_error_leaves_the_reward_head_alone() {
        // R already equals r; a TD error on Q must move F only: the gradient of the loss
        // with respect to R's column is zero.
        let out = t(&[0.5, 0.0, -1.0, 0.0], &[2, 2]).set_requires_grad(true);
        let r = t(&[0.5, -1.0], &[2, 1]);
        let y = t(&[10.0, 10.0], &[2, 1]);
        let l = reward_head_losses(&[out.shallow_clone(), out.shallow_clone()], &r, &y);
        let g = Tensor::run_backward(&[&l[0]], &[&out], false, false);
        let g = vals(&g[0]);
        assert!(g[0].abs() < 1e-9 && g[2].abs() < 1e-9, "{g:?}");
        assert!(g[1] < -1.0 && g[3] < -1.0, "{g:?}");
    }

    #[test]
    fn alpha_loss_by_hand() {
        // log α = ln 0.5, mean log π = 3 (entropy −3), H̄ = −7: g = −(3 − 7) = 4 > 0, so a
        // descent step lowers α: the policy is more random than the target asks for.
        // J = log α · g = 4 ln 0.5 = −2.772589.
        let (loss, g) = alpha_loss_and_grad(0.5f64.ln(), 3.0, -7.0);
        assert!((g - 4.0).abs() < 1e-12);
        assert!((loss - 4.0 * 0.5f64.ln()).abs() < 1e-12);
    }

    fn filled_replay(n: usize, seed: u64) -> Replay {
        filled_replay_with(n, seed, |rng, _, i| {
            (rng.uniform() as f32 - 0.5, i % 50 == 49)
        })
    }

    /// `n` random transitions; `reward_done(rng, a, i)` gives each one's reward and end.
    fn filled_replay_with(
        n: usize,
        seed: u64,
        reward_done: impl Fn(&mut Rng, &[f32; 7], usize) -> (f32, bool),
    ) -> Replay {
        let mut r = Replay::new(n);
        let mut rng = Rng::new(seed);
        for i in 0..n {
            let mut o = [0.0f32; 22];
            let mut a = [0.0f32; 7];
            let mut o2 = [0.0f32; 22];
            rng.fill_normal(&mut o);
            rng.fill_uniform(&mut a, -1.0, 1.0);
            rng.fill_normal(&mut o2);
            let (r_, done) = reward_done(&mut rng, &a, i);
            r.push(&o, &a, r_, &o2, done, 0).unwrap();
        }
        r
    }

    fn small_cfg() -> LearnerConfig {
        LearnerConfig {
            hidden: 32,
            batch_size: 16,
            seed: 11,
            ..LearnerConfig::default()
        }
    }

    #[test]
    fn the_learning_rate_set_is_the_step_the_networks_take() {
        tch::set_num_threads(1);
        let replay = filled_replay(200, 1);
        let mut buf = Vec::new();
        let batch = replay.sample(&mut Rng::new(3), 16, Device::Cpu, &mut buf);
        // Adam's first step moves every parameter by at most lr (by ≈ lr where the gradient
        // is not ≈ 0), so the largest move of one update is the rate in force.
        let largest_move = |lr: Option<f64>| {
            let mut sac = Sac::new(&small_cfg(), Device::Cpu);
            if let Some(lr) = lr {
                sac.set_learning_rate(lr);
            }
            let before = sac.actor_params().unwrap().params;
            sac.update(&batch).unwrap();
            let after = sac.actor_params().unwrap().params;
            before
                .iter()
                .zip(&after)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max) as f64
        };
        let configured = largest_move(None);
        let lowered = largest_move(Some(3e-6));
        assert!(
            configured > 0.5 * 3e-4 && configured <= 3e-4 * 1.01,
            "{configured}"
        );
        assert!(lowered > 0.5 * 3e-6 && lowered <= 3e-6 * 1.01, "{lowered}");
    }

    #[test]
    fn floor_clamps_alpha_and_vanilla_does_not() {
        tch::set_num_threads(1);
        let replay = filled_replay(200, 1);
        // lr 0.5 drives α down fast: log π ≫ −7 for a fresh 7-d policy (entropy too high).
        for (use_floor, expect_floor) in [(true, true), (false, false)] {
            let cfg = LearnerConfig {
                lr: 0.05,
                use_alpha_floor: use_floor,
                ..small_cfg()
            };
            let mut sac = Sac::new(&cfg, Device::Cpu);
            sac.set_alpha_floor(0.5);
            let mut rng = Rng::new(3);
            let mut buf = Vec::new();
            let mut last = UpdateStats::default();
            for _ in 0..40 {
                let b = replay.sample(&mut rng, 16, Device::Cpu, &mut buf);
                last = sac.update(&b).unwrap();
            }
            let alpha = sac.alpha().unwrap();
            if expect_floor {
                assert!((alpha - 0.5).abs() < 1e-12, "{alpha}");
            } else {
                assert!(alpha < 0.5, "{alpha}");
            }
            assert!(last.qf1_loss.is_finite() && last.entropy.is_finite());
        }
    }

    #[test]
    fn critic_loss_falls_on_a_fixed_batch() {
        tch::set_num_threads(1);
        let replay = filled_replay(64, 2);
        let cfg = LearnerConfig {
            lr: 1e-3,
            gamma: 0.0, // y = r: a plain regression
            ..small_cfg()
        };
        let mut sac = Sac::new(&cfg, Device::Cpu);
        let mut buf = Vec::new();
        let b = replay.sample(&mut Rng::new(4), 64, Device::Cpu, &mut buf);
        let first = sac.update(&b).unwrap();
        let mut last = first;
        for _ in 0..200 {
            last = sac.update(&b).unwrap();
        }
        assert!(
            last.qf1_loss < 0.3 * first.qf1_loss && last.qf2_loss < 0.3 * first.qf2_loss,
            "{first:?} → {last:?}"
        );
    }

    #[test]
    fn learns_a_one_step_bandit() {
        for head in [RewardHead::Off, RewardHead::Shared, RewardHead::MyopicRadio] {
            learn_a_one_step_bandit(head);
        }
    }

    fn learn_a_one_step_bandit(reward_head: RewardHead) {
        // One-step episodes (d = 1), r = −Σ_i (a_i − 0.5)²: Q learns r, the actor must move
        // its mean action towards 0.5 in every dimension (from ≈ 0 at initialisation).
        tch::set_num_threads(1);
        let mut r = Replay::new(4096);
        let mut rng = Rng::new(12);
        for _ in 0..4096 {
            let mut o = [0.0f32; 22];
            rng.fill_normal(&mut o);
            let mut a = [0.0f32; 7];
            rng.fill_uniform(&mut a, -1.0, 1.0);
            let rew: f32 = -a.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f32>();
            r.push(&o, &a, rew, &o, true, 0).unwrap();
        }
        let cfg = LearnerConfig {
            hidden: 64,
            batch_size: 128,
            lr: 1e-3,
            reward_head,
            ..small_cfg()
        };
        let mut sac = Sac::new(&cfg, Device::Cpu);
        let mut buf = Vec::new();
        for _ in 0..1500 {
            let b = r.sample(&mut rng, 128, Device::Cpu, &mut buf);
            sac.update(&b).unwrap();
        }
        let mut o = vec![0.0f32; 64 * 22];
        rng.fill_normal(&mut o);
        let a = sac.actor().mean_action(&t(&o, &[64, 22]));
        // Every dimension, the radio ones (a3 … a6) included: under `myopic_radio` only R
        // steers those.
        let means: Vec<f64> = (0..ACT_DIM)
            .map(|d| a.narrow(1, d, 1).mean(Kind::Float).double_value(&[]))
            .collect();
        for (what, dims) in [("flight", 0..FLIGHT_DIMS), ("radio", FLIGHT_DIMS..ACT_DIM)] {
            let m = dims.clone().map(|d| means[d as usize]).sum::<f64>() / dims.count() as f64;
            assert!(
                (m - 0.5).abs() < 0.15,
                "{reward_head:?}: mean {what} action {m} ({means:?})"
            );
        }
    }

    #[test]
    fn bc_loss_by_hand() {
        // Two demonstration rows, 7 dimensions: row 1 off by 1 in every dimension (mean
        // squared error 1), row 2 exact. Q-filter: row 1's demo is better (3 > 1), row 2's
        // worse; β = 2, scale 0.5.
        let mean = t(&[[0.0f32; 7], [0.5; 7]].concat(), &[2, 7]);
        let demo = t(&[[1.0f32; 7], [0.5; 7]].concat(), &[2, 7]);
        let q_demo = t(&[3.0, 0.0], &[2, 1]);
        let q_pi = t(&[1.0, 2.0], &[2, 1]);
        let scale = Tensor::from(0.5f32);
        let two = Tensor::from_slice(&[2.0f32; 7]).view([1, 7]);
        let (l, m) = bc_loss(&mean, &demo, &q_demo, &q_pi, true, &two, &scale);
        // mean(1·1, 0·0) · 0.5 · 2 = 0.5; one of two rows cloned.
        assert!((l.double_value(&[]) - 0.5).abs() < 1e-6);
        assert!((m.double_value(&[]) - 0.5).abs() < 1e-6);
        // Without the filter, row 2 counts too (error 0): the same loss, both rows cloned.
        let (l, m) = bc_loss(&mean, &demo, &q_demo, &q_pi, false, &two, &scale);
        assert!((l.double_value(&[]) - 0.5).abs() < 1e-6);
        assert!((m.double_value(&[]) - 1.0).abs() < 1e-6);
        // The worse demo alone: filtered out entirely.
        let (l, _) = bc_loss(
            &mean,
            &demo,
            &t(&[0.0, 0.0], &[2, 1]),
            &q_pi,
            true,
            &two,
            &scale,
        );
        assert_eq!(l.double_value(&[]), 0.0);
        // Per-dimension weights: 7 on the flight (a0 … a2), none on the radio: row 1's
        // error counts 3 · 7 / 7 = 3, so mean(3, 0) · 0.5 = 0.75.
        let flight = Tensor::from_slice(&[7.0f32, 7.0, 7.0, 0.0, 0.0, 0.0, 0.0]).view([1, 7]);
        let (l, _) = bc_loss(&mean, &demo, &q_demo, &q_pi, true, &flight, &scale);
        assert!((l.double_value(&[]) - 0.75).abs() < 1e-6);
    }

    /// A batch of 96 replay rows and, last, 32 demonstration rows (`Batch::demos` = 32).
    pub(crate) fn mixed_batch(
        replay: &Replay,
        demos: &Replay,
        rng: &mut Rng,
        (buf, demo_buf): &mut (Vec<f32>, Vec<f32>),
    ) -> Batch {
        replay.sample_rows(rng, 96, buf);
        demos.sample_rows(rng, 32, demo_buf);
        buf.extend_from_slice(demo_buf);
        let mut b = Batch::from_rows(buf, Device::Cpu);
        b.demos = 32;
        b
    }

    /// The one-step bandit `r = −Σ_i (a_i − 0.5)²` with a quarter of each batch from
    /// demonstrations that all take `demo_action` (radio labels, `Batch::radio_only`, with
    /// `radio_only`), the actor's RL term weighted by `actor_rl_weight`; the mean action over
    /// fresh states, of the flight (a0 … a2) and of the radio (a3 … a6).
    fn bandit_with_demonstrations(
        demo_action: f32,
        bc_q_filter: bool,
        radio_only: bool,
        actor_rl_weight: f64,
    ) -> (f64, f64) {
        tch::set_num_threads(1);
        let reward = |a: &[f32; 7]| -a.iter().map(|x| (x - 0.5) * (x - 0.5)).sum::<f32>();
        let mut rng = Rng::new(12);
        let mut r = Replay::new(4096);
        let mut demos = Replay::new(1024);
        for i in 0..5120 {
            let mut o = [0.0f32; 22];
            rng.fill_normal(&mut o);
            let mut a = [demo_action; 7];
            if i < 4096 {
                rng.fill_uniform(&mut a, -1.0, 1.0);
                r.push(&o, &a, reward(&a), &o, true, 0).unwrap();
            } else {
                demos.push(&o, &a, reward(&a), &o, true, 0).unwrap();
            }
        }
        let cfg = LearnerConfig {
            hidden: 64,
            batch_size: 128,
            lr: 1e-3,
            demo_fraction: 0.25,
            bc_weight: 5.0,
            bc_q_filter,
            actor_rl_weight,
            ..small_cfg()
        };
        cfg.validate().unwrap();
        let mut sac = Sac::new(&cfg, Device::Cpu);
        let mut bufs = (Vec::new(), Vec::new());
        let mut accepted = 0.0;
        for _ in 0..1500 {
            let mut b = mixed_batch(&r, &demos, &mut rng, &mut bufs);
            b.radio_only = if radio_only { 32 } else { 0 };
            let s = sac.update(&b).unwrap();
            accepted = s.demo_accepted.unwrap();
            assert!(s.bc_loss.is_finite() && s.bc_loss >= 0.0, "{s:?}");
        }
        if bc_q_filter && demo_action != 0.5 {
            // By the end the critics know the demonstration is the worse action.
            assert!(accepted < 0.2, "{accepted}");
        }
        let mut o = vec![0.0f32; 64 * 22];
        rng.fill_normal(&mut o);
        let mean = sac.actor().mean_action(&t(&o, &[64, 22]));
        let part = |from: i64, len: i64| {
            mean.narrow(1, from, len)
                .mean(Kind::Float)
                .double_value(&[])
        };
        (
            part(0, FLIGHT_DIMS),
            part(FLIGHT_DIMS, ACT_DIM - FLIGHT_DIMS),
        )
    }

    /// Both parts' mean action, weighted by their dimensions.
    fn bandit_mean(demo_action: f32, bc_q_filter: bool) -> f64 {
        bandit_mean_weighted(demo_action, bc_q_filter, 1.0)
    }

    /// [`bandit_mean`] with the actor's RL term weighted by `actor_rl_weight`.
    fn bandit_mean_weighted(demo_action: f32, bc_q_filter: bool, actor_rl_weight: f64) -> f64 {
        let (f, r) = bandit_with_demonstrations(demo_action, bc_q_filter, false, actor_rl_weight);
        (f * FLIGHT_DIMS as f64 + r * (ACT_DIM - FLIGHT_DIMS) as f64) / ACT_DIM as f64
    }

    #[test]
    fn behaviour_cloning_pulls_the_actor_to_the_demonstrations_unless_the_q_filter_knows_better() {
        // The Q-filter lets it learn the reward's optimum despite demonstrations of −0.5.
        let filtered = bandit_mean(-0.5, true);
        // Unfiltered, the same BC term pulls the actor well towards the worse −0.5.
        let cloned = bandit_mean(-0.5, false);
        assert!((filtered - 0.5).abs() < 0.2, "mean action {filtered}");
        assert!(
            cloned < filtered - 0.2,
            "mean action {cloned} vs {filtered}"
        );
        // A demonstration of the optimum is cloned and learned.
        let good = bandit_mean(0.5, true);
        assert!((good - 0.5).abs() < 0.15, "mean action {good}");
    }

    #[test]
    fn with_actor_rl_weight_0_the_actor_sits_on_the_demonstrations_with_1_it_is_pulled_away() {
        // Unfiltered demonstrations of −0.5, the reward's optimum +0.5. Cloning alone (the
        // cloning-only control) learns the demonstrations; with the RL term as today the
        // critics pull the actor away from them, towards +0.5.
        let alone = bandit_mean_weighted(-0.5, false, 0.0);
        let with_rl = bandit_mean_weighted(-0.5, false, 1.0);
        assert!((alone + 0.5).abs() < 0.1, "mean action {alone}");
        assert!(with_rl > alone + 0.2, "mean action {with_rl} vs {alone}");
    }

    #[test]
    fn with_actor_rl_weight_0_a_batch_without_demonstrations_moves_the_critics_and_alpha_only() {
        let replay = filled_replay(256, 3);
        let cfg = LearnerConfig {
            demo_fraction: 0.25,
            bc_weight: 1.0,
            actor_rl_weight: 0.0,
            ..small_cfg()
        };
        cfg.validate().unwrap();
        let mut sac = Sac::new(&cfg, Device::Cpu);
        let (a0, c0, alpha0) = (
            sac.actor.p.flat.copy(),
            sac.critic.p.flat.copy(),
            sac.log_alpha,
        );
        let mut buf = Vec::new();
        let b = replay.sample(&mut Rng::new(4), 64, Device::Cpu, &mut buf);
        assert_eq!(b.demos, 0);
        let s = sac.update(&b).unwrap();
        assert!(sac.actor.p.flat.equal(&a0), "the actor moved");
        assert!(!sac.critic.p.flat.equal(&c0) && sac.log_alpha != alpha0);
        assert_eq!((s.actor_loss, s.bc_loss, s.demo_accepted), (0.0, 0.0, None));
    }

    #[test]
    fn radio_labels_clone_the_radio_and_leave_the_flight_to_the_critics() {
        // Unfiltered demonstrations of −0.5 on every dimension, as radio labels: the radio
        // is pulled towards −0.5 as plain demonstrations pull it, the flight learns the
        // reward's optimum 0.5 as without any demonstrations.
        let (flight, radio) = bandit_with_demonstrations(-0.5, false, true, 1.0);
        let (_, radio_plain) = bandit_with_demonstrations(-0.5, false, false, 1.0);
        assert!((flight - 0.5).abs() < 0.2, "flight {flight}");
        assert!(radio < flight - 0.2, "radio {radio} vs flight {flight}");
        assert!(
            (radio - radio_plain).abs() < 0.15,
            "{radio} vs {radio_plain}"
        );
    }

    #[test]
    fn the_reward_head_learns_the_step_reward_under_bootstrapping() {
        // Non-terminal transitions with r = a4 (a radio dimension) and γ = 0.9: after
        // training on a fixed batch, R tracks r (the TD part lives in F).
        tch::set_num_threads(1);
        let replay = filled_replay_with(256, 21, |_, a, _| (a[4], false));
        let cfg = LearnerConfig {
            hidden: 64,
            lr: 3e-3,
            gamma: 0.9,
            reward_head: RewardHead::Shared,
            ..small_cfg()
        };
        let mut sac = Sac::new(&cfg, Device::Cpu);
        let mut buf = Vec::new();
        let b = replay.sample(&mut Rng::new(4), 256, Device::Cpu, &mut buf);
        for _ in 0..400 {
            sac.update(&b).unwrap();
        }
        let out = tch::no_grad(|| sac.critic.forward(&b.obs_action()));
        let err = (out[0].narrow(1, 0, 1) - b.reward())
            .abs()
            .mean(Kind::Float)
            .double_value(&[]);
        // r is uniform on [−1, 1]: mean |r| = 0.5.
        assert!(err < 0.1, "mean |R − r| = {err}");
    }

    #[test]
    fn a_state_with_another_reward_head_is_refused_by_name() {
        let cfg = small_cfg();
        let st = Sac::new(&cfg, Device::Cpu).state().unwrap();
        let mut b = Sac::new(
            &LearnerConfig {
                reward_head: RewardHead::MyopicRadio,
                ..cfg
            },
            Device::Cpu,
        );
        let err = b.load_state(&st).unwrap_err().to_string();
        assert!(err.contains("reward_head"), "{err}");
    }

    #[test]
    fn state_round_trip_gives_identical_next_updates() {
        tch::set_num_threads(1);
        let replay = filled_replay(300, 5);
        let cfg = small_cfg();
        let mut a = Sac::new(&cfg, Device::Cpu);
        let mut rng = Rng::new(8);
        let mut buf = Vec::new();
        for _ in 0..5 {
            let b = replay.sample(&mut rng, 16, Device::Cpu, &mut buf);
            a.update(&b).unwrap();
        }
        a.set_alpha_floor(0.05);
        let st = a.state().unwrap();
        let rng_at = rng.state();
        // A learner from another seed, then restored.
        let mut b = Sac::new(
            &LearnerConfig {
                seed: 999,
                ..cfg.clone()
            },
            Device::Cpu,
        );
        b.load_state(&st).unwrap();
        let mut rng_b = Rng::from_state(rng_at);
        for _ in 0..3 {
            let ba = replay.sample(&mut rng, 16, Device::Cpu, &mut buf);
            let sa = a.update(&ba).unwrap();
            let bb = replay.sample(&mut rng_b, 16, Device::Cpu, &mut buf);
            let sb = b.update(&bb).unwrap();
            assert_eq!(sa, sb);
        }
        assert_eq!(
            a.actor_params().unwrap().params,
            b.actor_params().unwrap().params
        );
    }

    #[test]
    fn bad_states_are_refused_by_name() {
        let cfg = small_cfg();
        let a = Sac::new(&cfg, Device::Cpu);
        let mut st = a.state().unwrap();
        st.tensors.remove("adam_critic.v");
        let mut b = Sac::new(&cfg, Device::Cpu);
        let err = b.load_state(&st).unwrap_err().to_string();
        assert!(err.contains("adam_critic.v"), "{err}");
        let st = a.state().unwrap();
        let mut c = Sac::new(&LearnerConfig { hidden: 16, ..cfg }, Device::Cpu);
        let err = c.load_state(&st).unwrap_err().to_string();
        assert!(err.contains("hidden"), "{err}");
    }

    #[test]
    fn actor_step_computes_no_critic_gradients() {
        // The critics' parameters are not inputs of the actor backward: their .grad stays
        // undefined (no accumulation anywhere) after full updates.
        let replay = filled_replay(64, 6);
        let mut sac = Sac::new(&small_cfg(), Device::Cpu);
        let mut buf = Vec::new();
        let b = replay.sample(&mut Rng::new(1), 16, Device::Cpu, &mut buf);
        sac.update(&b).unwrap();
        for p in sac.critic.p.params.iter().chain(&sac.actor.p.params) {
            assert!(!p.grad().defined());
            // The freeze of the actor step is undone.
            assert!(p.requires_grad());
        }
    }
}
