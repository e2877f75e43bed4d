//! The learner interface: whatever algorithm runs (SAC / CG-SAC, TD3, DDPG, PPO; [`build`] picks
//! the profile's `algorithm`), the training loop drives it through [`Learner`] only.

pub mod ddpg;
pub mod ppo;
pub mod sac;
pub mod td3;

use std::collections::BTreeMap;

use tch::{TchError, Tensor};

use crate::replay::Batch;

pub use sac::Sac;
pub use td3::Td3;

/// The learner `cfg.algorithm` names, with fresh networks from `cfg.seed` on `device`.
pub fn build(cfg: &crate::config::LearnerConfig, device: tch::Device) -> Box<dyn Learner> {
    use crate::config::Algorithm;
    match cfg.algorithm {
        Algorithm::Sac => Box::new(Sac::new(cfg, device)),
        Algorithm::Td3 => Box::new(Td3::new(cfg, device)),
        Algorithm::Ddpg => Box::new(ddpg::new(cfg, device)),
        Algorithm::Ppo => Box::new(ppo::Ppo::new(cfg, device)),
    }
}

/// What one update measured (CleanRL's TensorBoard names in [`UpdateStats::named`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    /// `J_Q(φ1)`.
    pub qf1_loss: f64,
    /// `J_Q(φ2)`.
    pub qf2_loss: f64,
    /// `J_π(θ)`.
    pub actor_loss: f64,
    /// `J(α)`.
    pub alpha_loss: f64,
    /// α used in this update (before the temperature step).
    pub alpha: f64,
    /// α after the temperature step and the floor.
    pub alpha_next: f64,
    /// Mean `Q_φ1(s, a)` over the batch.
    pub qf1_mean: f64,
    /// Mean `Q_φ2(s, a)` over the batch.
    pub qf2_mean: f64,
    /// Policy entropy estimate `−E[log π(ã|s)]`.
    pub entropy: f64,
    /// Updates done, this one included.
    pub update: u64,
    /// The behaviour-cloning term of `J_π` (0 without one).
    pub bc_loss: f64,
    /// Share of the batch's demonstration rows the Q-filter let the actor clone (`None`: no
    /// behaviour cloning in this update).
    pub demo_accepted: Option<f64>,
}

impl UpdateStats {
    /// `(name, value)` pairs: `losses/qf1`, `losses/qf2`, `losses/actor`, `losses/alpha`,
    /// `losses/alpha_value`, `values/qf1`, `values/qf2`, `policy/entropy`, `losses/bc`,
    /// `policy/demo_accepted` (NaN: none).
    pub fn named(&self) -> [(&'static str, f64); 10] {
        [
            ("losses/qf1", self.qf1_loss),
            ("losses/qf2", self.qf2_loss),
            ("losses/actor", self.actor_loss),
            ("losses/alpha", self.alpha_loss),
            ("losses/alpha_value", self.alpha),
            ("values/qf1", self.qf1_mean),
            ("values/qf2", self.qf2_mean),
            ("policy/entropy", self.entropy),
            ("losses/bc", self.bc_loss),
            (
                "policy/demo_accepted",
                self.demo_accepted.unwrap_or(f64::NAN),
            ),
        ]
    }
}

/// The actor in the plain parameter layout (see `proto::ActorWeights`).
#[derive(Debug, Clone, PartialEq)]
pub struct ActorParams {
    /// `[22, U, U, out]`.
    pub layer_sizes: Vec<u32>,
    /// Meaning of the last layer.
    pub head: proto::actor::HeadKind,
    /// Per layer: weight `[out, in]` row-major, then bias.
    pub params: Vec<f32>,
}

/// Everything a learner needs to continue exactly: named CPU tensors (networks, targets,
/// optimiser moments) and a JSON value for scalars (α, step counters, RNG state).
#[derive(Debug, Default)]
pub struct LearnerState {
    /// Named f32 tensors on the CPU.
    pub tensors: BTreeMap<String, Tensor>,
    /// Scalars, algorithm-specific.
    pub meta: serde_json::Value,
}

/// Learner failures.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// libtorch refused an operation.
    #[error("libtorch: {0}")]
    Torch(#[from] TchError),
    /// A loss became NaN or infinite; the update was applied, the run should stop.
    #[error("non-finite {what} at update {update}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Update index.
        update: u64,
    },
    /// A restored state does not match this learner.
    #[error("learner state: {0}")]
    BadState(String),
    /// The batch cannot be used.
    #[error("batch: {0}")]
    BadBatch(String),
}

/// A learner behind the training loop (SAC now; the baselines slot in here).
pub trait Learner: Send + std::fmt::Debug {
    /// Short algorithm name, stored in checkpoints (`sac`).
    fn name(&self) -> &'static str;

    /// One gradient update on a mini-batch.
    fn update(&mut self, batch: &Batch) -> Result<UpdateStats, LearnerError>;

    /// Updates done so far.
    fn updates(&self) -> u64;

    /// The current actor as plain parameters (for publishing and export).
    fn actor_params(&self) -> Result<ActorParams, LearnerError>;

    /// Sets the entropy-temperature floor α ≥ `alpha_min` (CG-SAC's curriculum-synchronised
    /// schedule); learners without a temperature ignore it.
    fn set_alpha_floor(&mut self, alpha_min: f64);

    /// Current temperature, if the algorithm has one.
    fn alpha(&self) -> Option<f64>;

    /// Sets the learning rate of the policy's and the value functions' optimisers (the run's
    /// schedule, `lr_final`); a temperature keeps its own.
    fn set_learning_rate(&mut self, lr: f64);

    /// How the daemons explore once the warm-up is over: SAC samples its squashed Gaussian
    /// (`Stochastic`), TD3 and DDPG add Gaussian noise to μ(s) (`MeanPlusNoise`).
    fn exploration(&self) -> proto::ExplorationMode;

    /// On-policy learners (PPO): how many transitions of the current policy one
    /// [`Learner::learn_rollout`] takes. Off-policy learners (`None`) learn from replay batches.
    fn rollout_size(&self) -> Option<usize> {
        None
    }

    /// One optimisation round on a rollout of the current policy (on-policy learners only).
    fn learn_rollout(
        &mut self,
        _rollout: &[proto::Transition],
    ) -> Result<UpdateStats, LearnerError> {
        Err(LearnerError::BadBatch(format!(
            "{} learns from replay batches, not rollouts",
            self.name()
        )))
    }

    /// Snapshot for a checkpoint.
    fn state(&self) -> Result<LearnerState, LearnerError>;

    /// Restores a [`Learner::state`] of a learner built with the same configuration.
    fn load_state(&mut self, state: &LearnerState) -> Result<(), LearnerError>;
}

impl LearnerState {
    /// A state of CPU copies of the named tensors, with `meta` for the scalars.
    pub fn of(tensors: &[(&str, &Tensor)], meta: serde_json::Value) -> Self {
        Self {
            tensors: tensors
                .iter()
                .map(|(name, t)| ((*name).to_owned(), t.to_device(tch::Device::Cpu).copy()))
                .collect(),
            meta,
        }
    }

    /// Copies the named tensors into `dst` (on their device), after checking every one is
    /// there as f32 of its destination's shape: a wrong state changes nothing. The copy goes
    /// through a shallow clone of each destination (the same storage), so a learner hands in
    /// the one tensor list it also gives [`LearnerState::of`].
    pub fn restore_into(&self, dst: &[(&str, &Tensor)]) -> Result<(), LearnerError> {
        for (name, d) in dst {
            let src = self
                .tensors
                .get(*name)
                .ok_or_else(|| LearnerError::BadState(format!("missing tensor {name:?}")))?;
            if src.size() != d.size() || src.kind() != tch::Kind::Float {
                return Err(LearnerError::BadState(format!(
                    "tensor {name:?} is {:?} {:?}, expected {:?} Float",
                    src.kind(),
                    src.size(),
                    d.size()
                )));
            }
        }
        tch::no_grad(|| -> Result<(), LearnerError> {
            for (name, d) in dst {
                let src = self.tensors[*name].to_device(d.device());
                d.shallow_clone().f_copy_(&src)?;
            }
            Ok(())
        })
    }
}

/// Checks a state's `format` and `hidden` against this learner's.
/// One actor step of `loss` (`None`: no actor loss this update, no step), with the critic
/// made trainable again after it (it was frozen for the actor's backward pass). The loss, or
/// 0 without one, for the update's statistics.
pub(crate) fn actor_step(
    loss: Option<Tensor>,
    actor: &mut crate::nets::Actor,
    opt: &mut crate::optim::Adam,
    critic: &crate::nets::FlatParams,
    device: tch::Device,
) -> Result<Tensor, TchError> {
    match loss {
        Some(l) => {
            let grads = Tensor::f_run_backward(&[&l], &actor.p.params, false, false);
            critic.set_trainable(true);
            let g = actor.p.flat_grad(&grads?);
            opt.step(&mut actor.p.flat, &g);
            Ok(l)
        }
        None => {
            critic.set_trainable(true);
            Ok(Tensor::zeros([], (tch::Kind::Float, device)))
        }
    }
}

pub(crate) fn check_format(got: (&str, usize), want: (&str, usize)) -> Result<(), LearnerError> {
    if got.0 != want.0 {
        return Err(LearnerError::BadState(format!(
            "format {:?}, expected {:?}",
            got.0, want.0
        )));
    }
    if got.1 != want.1 {
        return Err(LearnerError::BadState(format!(
            "checkpoint has hidden = {}, the config says {}",
            got.1, want.1
        )));
    }
    Ok(())
}

/// Builds a `[n, k]` f32 tensor from a row-major slice (helper for tests and callers).
pub fn tensor2(data: &[f32], n: i64, k: i64) -> Tensor {
    Tensor::from_slice(data).view([n, k])
}
