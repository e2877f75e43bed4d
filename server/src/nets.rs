//! The networks of SAC (Haarnoja et al. 2018, arXiv:1812.05905, §5 and appendix C; the CG-SAC
//! paper §IV-B, "2-layer, 256-unit" MLPs, ReLU): a squashed-Gaussian actor and twin critics.
//!
//! Every network keeps **all of its parameters in one flat tensor** (`FlatParams::flat`);
//! the named weights are views of it, registered in the network's own `VarStore`. That makes
//! the whole optimiser step, the soft target update and checkpoints a handful of operations
//! on one buffer per network instead of a dozen small ones per layer.
//!
//! * Actor `22 → U → U → 14`, tensors `fc1.weight [U, 22]`, `fc1.bias`, `fc2.*`,
//!   `head.weight [14, U]`, `head.bias` in `nn.Linear`'s `[out, in]` layout and in that order,
//!   so `flat` *is* the plain parameter layout of `proto::ActorWeights` and of the onboard
//!   safetensors file (`proto::actor::TENSOR_NAMES`).
//! * Twin critics `Q_φ1, Q_φ2: 29 → U → U → 1` in one flat buffer (weights `[in, out]`).

use std::f64::consts::LN_2;

use tch::nn::VarStore;
use tch::{Device, Kind, TchError, Tensor};

use crate::rng::Rng;

/// Observation size |S|.
pub const OBS_DIM: i64 = shared::OBS_DIM as i64;
/// Action size |A|.
pub const ACT_DIM: i64 = shared::ACT_DIM as i64;
/// Lower log-std clamp, the same as the onboard actor's (`proto::actor::LOG_STD_MIN`).
pub const LOG_STD_MIN: f64 = proto::actor::LOG_STD_MIN as f64;
/// Upper log-std clamp (`proto::actor::LOG_STD_MAX`).
pub const LOG_STD_MAX: f64 = proto::actor::LOG_STD_MAX as f64;
/// ½ ln 2π.
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// One named parameter inside a [`FlatParams`].
#[derive(Debug, Clone)]
struct ParamSpec {
    name: String,
    shape: Vec<i64>,
    /// Initialisation bound 1/√fan_in (PyTorch's `nn.Linear` default for weight and bias).
    bound: f32,
}

/// All parameters of one network in one contiguous f32 tensor, plus named leaf views of it.
#[derive(Debug)]
pub struct FlatParams {
    /// The buffer (no autograd); optimiser, soft update and checkpoints work on it.
    pub flat: Tensor,
    /// Leaf views of `flat` in declaration order (`requires_grad` when trainable).
    pub params: Vec<Tensor>,
    /// Names of `params`, e.g. `fc1.weight`.
    pub names: Vec<String>,
    /// The network's VarStore: the same views, by name.
    pub vs: VarStore,
}

impl FlatParams {
    fn new(specs: &[ParamSpec], device: Device, trainable: bool, rng: &mut Rng) -> Self {
        let sizes: Vec<i64> = specs.iter().map(|s| s.shape.iter().product()).collect();
        let mut init = vec![0.0f32; sizes.iter().sum::<i64>() as usize];
        let mut off = 0usize;
        for (spec, &n) in specs.iter().zip(&sizes) {
            let n = n as usize;
            rng.fill_uniform(&mut init[off..off + n], -spec.bound, spec.bound);
            off += n;
        }
        let flat = Tensor::from_slice(&init).to_device(device);
        let vs = VarStore::new(device);
        let mut params = Vec::with_capacity(specs.len());
        let mut off = 0i64;
        for (spec, &n) in specs.iter().zip(&sizes) {
            let view = flat.narrow(0, off, n).view(spec.shape.as_slice()).detach();
            off += n;
            let mut path = vs.root();
            let mut parts = spec.name.split('.').peekable();
            let mut leaf = "";
            while let Some(p) = parts.next() {
                if parts.peek().is_some() {
                    path = path.sub(p);
                } else {
                    leaf = p;
                }
            }
            params.push(path.add(leaf, view, trainable));
        }
        Self {
            flat,
            params,
            names: specs.iter().map(|s| s.name.clone()).collect(),
            vs,
        }
    }

    /// Switches autograd tracking of every parameter on or off (freezing a network while
    /// another one is differentiated through it).
    pub fn set_trainable(&self, on: bool) {
        for p in &self.params {
            let _ = p.set_requires_grad(on);
        }
    }

    /// Number of scalars.
    pub fn numel(&self) -> i64 {
        self.flat.size()[0]
    }

    /// Concatenates per-parameter gradients (as returned by `run_backward` for `params`)
    /// into one flat gradient matching `flat`.
    pub fn flat_grad(&self, grads: &[Tensor]) -> Tensor {
        let views: Vec<Tensor> = grads.iter().map(|g| g.reshape([-1])).collect();
        Tensor::cat(&views, 0)
    }

    /// Overwrites the values from `src` (same length), without autograd.
    pub fn copy_from(&mut self, src: &Tensor) -> Result<(), TchError> {
        tch::no_grad(|| self.flat.f_copy_(src))
    }
}

/// One dense layer `y = b + x·w` (`w` already oriented `[in, out]`), then ReLU for hidden
/// layers. With `bf16` the product runs on bf16 operands (oneDNN's AMX kernels on the CPU,
/// tensor cores on a GPU): the fp32 master weights are cast inside the forward, hidden
/// activations stay bf16 and the last layer's output returns to fp32, so autograd hands fp32
/// gradients to the optimiser.
fn dense(x: &Tensor, w: &Tensor, b: &Tensor, hidden: bool, bf16: bool) -> Tensor {
    let mut y = if bf16 {
        let xb = if x.kind() == Kind::BFloat16 {
            x.shallow_clone()
        } else {
            x.to_kind(Kind::BFloat16)
        };
        b.to_kind(Kind::BFloat16)
            .addmm(&xb, &w.to_kind(Kind::BFloat16))
    } else {
        b.addmm(x, w)
    };
    if hidden {
        // In place: addmm's backward does not need its output. (`_addmm_activation` would
        // fuse the ReLU but has no autograd formula.)
        let _ = y.relu_();
        y
    } else if bf16 {
        y.to_kind(Kind::Float)
    } else {
        y
    }
}

/// The actor: SAC's π_θ(a|s), a diagonal Gaussian over pre-tanh actions squashed by tanh
/// (`HeadKind::SquashedGaussian`, 14 outputs), or the deterministic μ_θ(s) = tanh(·) of TD3
/// and DDPG (`HeadKind::Deterministic`, 7 outputs).
#[derive(Debug)]
pub struct Actor {
    /// Parameters, in the plain `ActorWeights` layout.
    pub p: FlatParams,
    layer_sizes: Vec<i64>,
    head: proto::actor::HeadKind,
    bf16: bool,
}

/// An actor sample: the action in `[-1, 1]^7` and its log-density.
#[derive(Debug)]
pub struct ActorSample {
    /// `a = tanh(μ + σ ε)`, `[B, 7]`.
    pub action: Tensor,
    /// `log π(a|s)` with the tanh correction, `[B, 1]`.
    pub log_prob: Tensor,
}

impl Actor {
    /// A freshly initialised squashed-Gaussian actor `22 → hidden → hidden → 14`.
    pub fn new(device: Device, hidden: i64, bf16: bool, rng: &mut Rng) -> Self {
        Self::with_head(
            device,
            hidden,
            bf16,
            proto::actor::HeadKind::SquashedGaussian,
            rng,
        )
    }

    /// A freshly initialised actor `22 → hidden → hidden → head.out_dim()`.
    pub fn with_head(
        device: Device,
        hidden: i64,
        bf16: bool,
        head: proto::actor::HeadKind,
        rng: &mut Rng,
    ) -> Self {
        let sizes = vec![OBS_DIM, hidden, hidden, head.out_dim() as i64];
        let names = ["fc1", "fc2", "head"];
        let mut specs = Vec::new();
        for (pair, name) in sizes.windows(2).zip(names) {
            let bound = 1.0 / (pair[0] as f32).sqrt();
            specs.push(ParamSpec {
                name: format!("{name}.weight"),
                shape: vec![pair[1], pair[0]],
                bound,
            });
            specs.push(ParamSpec {
                name: format!("{name}.bias"),
                shape: vec![pair[1]],
                bound,
            });
        }
        Self {
            p: FlatParams::new(&specs, device, true, rng),
            layer_sizes: sizes,
            head,
            bf16,
        }
    }

    /// A copy with its own buffer and no autograd (a target actor μ_θ̂ of TD3 and DDPG).
    pub fn frozen_copy(&self, rng: &mut Rng) -> Self {
        let hidden = self.layer_sizes[1];
        let mut c = Self::with_head(self.p.flat.device(), hidden, self.bf16, self.head, rng);
        c.p.set_trainable(false);
        tch::no_grad(|| c.p.flat.copy_(&self.p.flat));
        c
    }

    /// Soft update `θ̂ ← τ θ + (1 − τ) θ̂` of `self` (a target actor) towards `src`.
    pub fn soft_update_from(&mut self, src: &Actor, tau: f64) {
        tch::no_grad(|| {
            let _ = self.p.flat.lerp_(&src.p.flat, tau);
        });
    }

    /// The head kind.
    pub fn head(&self) -> proto::actor::HeadKind {
        self.head
    }

    /// The actor as plain parameters with its layer sizes and head (publishing, export).
    pub fn actor_params(
        &self,
    ) -> Result<crate::learner::ActorParams, crate::learner::LearnerError> {
        let sizes: Vec<u32> = self.layer_sizes.iter().map(|&x| x as u32).collect();
        crate::weights::actor_params_from_varstore(&self.p.vs, &sizes, self.head)
            .map_err(|e| crate::learner::LearnerError::BadState(e.to_string()))
    }

    /// `[22, U, U, 14]` (or `[22, U, U, 7]` for a deterministic head).
    pub fn layer_sizes(&self) -> &[i64] {
        &self.layer_sizes
    }

    /// Head outputs: the pre-tanh mean `[B, 7]` and log σ clamped to
    /// [`LOG_STD_MIN`]`..=`[`LOG_STD_MAX`] `[B, 7]`.
    pub fn forward(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let w = &self.p.params;
        let h = dense(obs, &w[0].tr(), &w[1], true, self.bf16);
        let h = dense(&h, &w[2].tr(), &w[3], true, self.bf16);
        let out = dense(&h, &w[4].tr(), &w[5], false, self.bf16);
        let mean = out.narrow(1, 0, ACT_DIM);
        let log_std = out
            .narrow(1, ACT_DIM, ACT_DIM)
            .clamp(LOG_STD_MIN, LOG_STD_MAX);
        (mean, log_std)
    }

    /// The deterministic action `tanh(μ(s))` the UAV flies at evaluation (paper §IV-D).
    pub fn mean_action(&self, obs: &Tensor) -> Tensor {
        tch::no_grad(|| self.action(obs))
    }

    /// `tanh(μ(s))` `[B, 7]` with autograd (the deterministic policy gradient of TD3 and
    /// DDPG differentiates through it); for a Gaussian head, its mean.
    pub fn action(&self, obs: &Tensor) -> Tensor {
        let w = &self.p.params;
        let h = dense(obs, &w[0].tr(), &w[1], true, self.bf16);
        let h = dense(&h, &w[2].tr(), &w[3], true, self.bf16);
        let out = dense(&h, &w[4].tr(), &w[5], false, self.bf16);
        out.narrow(1, 0, ACT_DIM).tanh()
    }

    /// Reparameterised sample `a = tanh(u)`, `u = μ + σ ε`, with caller-supplied standard
    /// normal noise `ε [B, 7]`, and its log-density with the change-of-variables correction
    /// (Haarnoja et al. 2018, appendix C, eq. 21):
    ///
    /// `log π(a|s) = Σ_i [ −ε_i²/2 − log σ_i − ½ log 2π − log(1 − tanh²(u_i)) ]`,
    /// with `log(1 − tanh²u) = 2 (log 2 − u − softplus(−2u))`, exact and stable for large |u|
    /// (the same formula as `onboard::policy::ActorPolicy::sample_action`).
    pub fn sample(&self, obs: &Tensor, eps: &Tensor) -> ActorSample {
        let (mean, log_std) = self.forward(obs);
        squash(&mean, &log_std, eps)
    }

    /// The parameters as the plain layout (weight `[out, in]` then bias, per layer), on the CPU.
    pub fn params_vec(&self) -> Result<Vec<f32>, TchError> {
        let cpu = self.p.flat.to_device(Device::Cpu);
        Vec::<f32>::try_from(&cpu)
    }
}

impl Actor {
    /// `log π(a|s)` `[B, 1]` of given squashed actions `a [B, 7]` (with autograd): the same
    /// density as [`Actor::sample`]'s, at `u = atanh(a)`, `ε = (u − μ)/σ`. PPO's ratio needs
    /// it for stored actions; `a` is clamped to ±(1 − 1e-6) so a saturated action stays
    /// finite (|u| ≤ 7.25).
    pub fn log_prob_of(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        let (mean, log_std) = self.forward(obs);
        let u = action.clamp(-1.0 + 1e-6, 1.0 - 1e-6).atanh();
        let eps = (&u - mean) / log_std.exp();
        let log_det: Tensor = ((&u * -2.0).softplus() + &u - LN_2) * 2.0;
        (eps.square() * -0.5 - log_std - HALF_LN_2PI + log_det).sum_dim_intlist(
            [1i64].as_slice(),
            true,
            Kind::Float,
        )
    }
}

/// PPO's state-value network `V_ψ: 22 → U → U → 1` (weights `[in, out]`, like the critics).
#[derive(Debug)]
pub struct ValueNet {
    /// Parameters `l1`, `l2`, `l3` `.{weight,bias}`.
    pub p: FlatParams,
}

impl ValueNet {
    /// A freshly initialised value network.
    pub fn new(device: Device, hidden: i64, rng: &mut Rng) -> Self {
        let spec = |name: &str, shape: Vec<i64>, fan_in: i64| ParamSpec {
            name: name.to_owned(),
            shape,
            bound: 1.0 / (fan_in as f32).sqrt(),
        };
        let specs = [
            spec("l1.weight", vec![OBS_DIM, hidden], OBS_DIM),
            spec("l1.bias", vec![hidden], OBS_DIM),
            spec("l2.weight", vec![hidden, hidden], hidden),
            spec("l2.bias", vec![hidden], hidden),
            spec("l3.weight", vec![hidden, 1], hidden),
            spec("l3.bias", vec![1], hidden),
        ];
        Self {
            p: FlatParams::new(&specs, device, true, rng),
        }
    }

    /// `V(s)` `[B, 1]`.
    pub fn forward(&self, obs: &Tensor) -> Tensor {
        let w = &self.p.params;
        let h = dense(obs, &w[0], &w[1], true, false);
        let h = dense(&h, &w[2], &w[3], true, false);
        dense(&h, &w[4], &w[5], false, false)
    }
}

/// The squashed-Gaussian sample and log-prob of [`Actor::sample`], on given head outputs.
pub fn squash(mean: &Tensor, log_std: &Tensor, eps: &Tensor) -> ActorSample {
    let u = mean + log_std.exp() * eps;
    let action = u.tanh();
    // log(1 − tanh²u) = 2(log 2 − u − softplus(−2u))
    let log_det: Tensor = ((&u * -2.0).softplus() + &u - LN_2) * 2.0;
    let log_prob = (eps.square() * -0.5 - log_std - HALF_LN_2PI + log_det).sum_dim_intlist(
        [1i64].as_slice(),
        true,
        Kind::Float,
    );
    ActorSample { action, log_prob }
}

/// Twin critics `Q_φ1, Q_φ2 : (s, a) ↦ ℝ`, both in one flat buffer (one Adam step, one
/// soft update for the pair).
///
/// The first layers of both critics are one product `[B, 29] × [29, 2U]` (they see the same
/// input); the rest is evaluated per critic with `addmm`: on the CPU two `[B, U] × [U, U]`
/// products measured faster than one batched `baddbmm` over `[2, B, U]` (see BENCHMARKS.md).
#[derive(Debug)]
pub struct TwinCritic {
    /// Parameters `l1.{weight,bias}` (both critics' first layers, `[29, 2U]`: columns `0..U`
    /// are Q1's), then `q{1,2}.l{2,3}.{weight,bias}`; weights `[in, out]`, biases `[out]`.
    pub p: FlatParams,
    hidden: i64,
    /// 2 (SAC, TD3), or 1: DDPG's single critic, the same layout with Q1 only.
    critics: i64,
    /// Outputs of each critic's last layer: 1 (Q), or 2 (`[R, F]`, SAC's reward head:
    /// `Q = R + F`, see `RewardHead` in the learner config).
    outputs: i64,
    bf16: bool,
}

impl TwinCritic {
    /// Fresh twin critics `29 → hidden → hidden → 1` (independent initialisations).
    /// A target network is built with `trainable = false` and then copied from the critics.
    pub fn new(device: Device, hidden: i64, bf16: bool, trainable: bool, rng: &mut Rng) -> Self {
        Self::with_count(device, hidden, bf16, trainable, 2, rng)
    }

    /// One critic Q1 alone (DDPG) or the twin pair (`critics` = 1 or 2).
    pub fn with_count(
        device: Device,
        hidden: i64,
        bf16: bool,
        trainable: bool,
        critics: i64,
        rng: &mut Rng,
    ) -> Self {
        Self::with_outputs(device, hidden, bf16, trainable, critics, 1, rng)
    }

    /// `critics` critics (1 or 2) whose last layers have `outputs` columns (1 or 2); with
    /// one output this is exactly [`TwinCritic::with_count`] (same layout, same draws).
    pub fn with_outputs(
        device: Device,
        hidden: i64,
        bf16: bool,
        trainable: bool,
        critics: i64,
        outputs: i64,
        rng: &mut Rng,
    ) -> Self {
        let critics = critics.clamp(1, 2);
        let outputs = outputs.clamp(1, 2);
        let inp = OBS_DIM + ACT_DIM;
        let b_in = 1.0 / (inp as f32).sqrt();
        let b_h = 1.0 / (hidden as f32).sqrt();
        let spec = |name: String, shape: Vec<i64>, bound: f32| ParamSpec { name, shape, bound };
        // First layers of both critics side by side: one [B, 29] × [29, 2U] product.
        let mut specs = vec![
            spec("l1.weight".into(), vec![inp, critics * hidden], b_in),
            spec("l1.bias".into(), vec![critics * hidden], b_in),
        ];
        for c in 1..=critics {
            specs.push(spec(format!("q{c}.l2.weight"), vec![hidden, hidden], b_h));
            specs.push(spec(format!("q{c}.l2.bias"), vec![hidden], b_h));
            specs.push(spec(format!("q{c}.l3.weight"), vec![hidden, outputs], b_h));
            specs.push(spec(format!("q{c}.l3.bias"), vec![outputs], b_h));
        }
        Self {
            p: FlatParams::new(&specs, device, trainable, rng),
            hidden,
            critics,
            outputs,
            bf16,
        }
    }

    /// Columns of each critic's output (1: Q; 2: `[R, F]`).
    pub fn outputs(&self) -> i64 {
        self.outputs
    }

    /// How many critics (1 or 2).
    pub fn count(&self) -> i64 {
        self.critics
    }

    /// `[Q1(s,a), Q2(s,a)]`, each `[B, outputs]` (`[B, 1]`: Q), for `sa = [s, a]` of shape
    /// `[B, 29]`. A single critic returns Q1 twice (the same tensor).
    pub fn forward(&self, sa: &Tensor) -> [Tensor; 2] {
        let mut q = self.forward_all(sa).into_iter();
        let q1 = q.next().expect("at least one critic");
        let q2 = q.next().unwrap_or_else(|| q1.shallow_clone());
        [q1, q2]
    }

    /// Every critic's output `[B, outputs]` (`Q_c(s, a)` `[B, 1]` with one output), in order.
    pub fn forward_all(&self, sa: &Tensor) -> Vec<Tensor> {
        let w = &self.p.params;
        let h1 = dense(sa, &w[0], &w[1], true, self.bf16);
        let halves = h1.split(self.hidden, 1);
        (0..self.critics as usize)
            .map(|c| {
                let w = &w[2 + 4 * c..6 + 4 * c];
                let h = dense(&halves[c], &w[0], &w[1], true, self.bf16);
                dense(&h, &w[2], &w[3], false, self.bf16)
            })
            .collect()
    }

    /// Soft update `φ̂ ← τ φ + (1 − τ) φ̂` of `self` (the target) towards `src`: one `lerp_`.
    pub fn soft_update_from(&mut self, src: &TwinCritic, tau: f64) {
        tch::no_grad(|| {
            let _ = self.p.flat.lerp_(&src.p.flat, tau);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: &[f32], shape: &[i64]) -> Tensor {
        Tensor::from_slice(v).view(shape)
    }

    fn vec(x: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(&x.reshape([-1])).unwrap()
    }

    #[test]
    fn log_prob_correction_matches_hand_values() {
        // μ = 0, log σ = 0, ε = 0 → u = 0, a = 0, log π = −½ ln 2π per dim, no correction.
        // Second row: μ = 1, log σ = ln 0.5, ε = 2 → u = 1 + 0.5·2 = 2, a = tanh 2 = 0.964028,
        // log N = −2 − ln 0.5 − 0.918939 = −2.225791,
        // log(1 − tanh²2) = 2(ln 2 − 2 − softplus(−4)) = 2(0.693147 − 2 − 0.018150) = −2.650005,
        // log π = −2.225791 + 2.650005 = 0.424214 (per dim).
        let mean = t(&[0.0, 1.0], &[2, 1]);
        let log_std = t(&[0.0, 0.5f32.ln()], &[2, 1]);
        let eps = t(&[0.0, 2.0], &[2, 1]);
        let s = squash(&mean, &log_std, &eps);
        let a = vec(&s.action);
        let lp = vec(&s.log_prob);
        assert!(
            (a[0] - 0.0).abs() < 1e-7 && (a[1] - 0.964_028).abs() < 1e-6,
            "{a:?}"
        );
        assert!((lp[0] + 0.918_939).abs() < 1e-5, "{lp:?}");
        assert!((lp[1] - 0.424_214).abs() < 1e-5, "{lp:?}");
    }

    #[test]
    fn log_prob_of_a_sampled_action_is_the_samples_log_prob() {
        let mut rng = Rng::new(9);
        let actor = Actor::new(Device::Cpu, 16, false, &mut rng);
        let mut obs = vec![0.0f32; 4 * OBS_DIM as usize];
        rng.fill_normal(&mut obs);
        let mut eps = vec![0.0f32; 4 * ACT_DIM as usize];
        rng.fill_normal(&mut eps);
        let obs = t(&obs, &[4, OBS_DIM]);
        let s = actor.sample(&obs, &t(&eps, &[4, ACT_DIM]));
        let again = tch::no_grad(|| actor.log_prob_of(&obs, &s.action));
        for (a, b) in vec(&s.log_prob).iter().zip(vec(&again)) {
            assert!((a - b).abs() < 2e-3, "{a} vs {b}");
        }
    }

    #[test]
    fn log_prob_is_stable_when_saturated() {
        // u = 30: 1 − tanh² underflows in f32, the exact form gives 2(ln2 − 30 − ~0) = −58.6137.
        let s = squash(
            &t(&[30.0], &[1, 1]),
            &t(&[0.0], &[1, 1]),
            &t(&[0.0], &[1, 1]),
        );
        let lp = vec(&s.log_prob)[0];
        assert!((lp - (-0.918_939 + 58.613_706)).abs() < 1e-3, "{lp}");
    }

    #[test]
    fn log_prob_sums_dims_and_matches_onboard() {
        let mut rng = Rng::new(5);
        let actor = Actor::new(Device::Cpu, 16, false, &mut rng);
        let mut obs = vec![0.0f32; 3 * OBS_DIM as usize];
        rng.fill_normal(&mut obs);
        let mut eps = vec![0.0f32; 3 * ACT_DIM as usize];
        rng.fill_normal(&mut eps);
        let s = actor.sample(&t(&obs, &[3, OBS_DIM]), &t(&eps, &[3, ACT_DIM]));
        let sizes: Vec<u32> = actor.layer_sizes().iter().map(|&x| x as u32).collect();
        let mut pol = onboard::policy::ActorPolicy::from_parts(
            &sizes,
            proto::actor::HeadKind::SquashedGaussian,
            &actor.params_vec().unwrap(),
            1,
        )
        .unwrap();
        let (a, lp) = (vec(&s.action), vec(&s.log_prob));
        for i in 0..3 {
            let o: [f32; 22] = obs[i * 22..(i + 1) * 22].try_into().unwrap();
            let e: [f32; 7] = eps[i * 7..(i + 1) * 7].try_into().unwrap();
            let (oa, olp) = pol.sample_action(&o, &e);
            for j in 0..7 {
                assert!((oa[j] - a[i * 7 + j]).abs() < 1e-5);
            }
            assert!((olp - lp[i]).abs() < 1e-3, "{olp} vs {}", lp[i]);
        }
    }

    #[test]
    fn twin_critic_outputs_both_mlps() {
        let mut rng = Rng::new(9);
        let q = TwinCritic::new(Device::Cpu, 8, false, true, &mut rng);
        let mut x = vec![0.0f32; 4 * 29];
        rng.fill_normal(&mut x);
        let x = t(&x, &[4, 29]);
        let out = q.forward(&x);
        assert_eq!(out[1].size(), [4, 1]);
        let w = &q.p.params;
        for (c, out_c) in out.iter().enumerate() {
            let w1 = w[0].narrow(1, 8 * c as i64, 8);
            let b1 = w[1].narrow(0, 8 * c as i64, 8);
            let h = (x.mm(&w1) + b1).relu();
            let w = &w[2 + 4 * c..];
            let h = (h.mm(&w[0]) + &w[1]).relu();
            let y = h.mm(&w[2]) + &w[3];
            let diff = (y - out_c).abs().max().double_value(&[]);
            assert!(diff < 1e-5, "{diff}");
        }
    }

    #[test]
    fn bf16_forward_is_close_to_fp32_and_gradients_are_fp32() {
        let mut rng = Rng::new(4);
        let a32 = Actor::new(Device::Cpu, 64, false, &mut rng);
        let mut rng = Rng::new(4);
        let a16 = Actor::new(Device::Cpu, 64, true, &mut rng);
        let mut x = vec![0.0f32; 8 * 22];
        rng.fill_normal(&mut x);
        let x = t(&x, &[8, 22]);
        let (m32, _) = a32.forward(&x);
        let (m16, ls16) = a16.forward(&x);
        assert_eq!(m16.kind(), Kind::Float);
        let diff = (&m32 - &m16).abs().max().double_value(&[]);
        assert!(diff < 0.05, "{diff}");
        let g = Tensor::run_backward(
            &[(m16.sum(Kind::Float) + ls16.sum(Kind::Float))],
            &a16.p.params,
            false,
            false,
        );
        assert!(g.iter().all(|g| g.kind() == Kind::Float));
    }

    #[test]
    fn soft_update_is_lerp() {
        // φ̂ = 1, φ = 3, τ = 0.25 → 0.25·3 + 0.75·1 = 1.5.
        let mut rng = Rng::new(1);
        let src = TwinCritic::new(Device::Cpu, 4, false, true, &mut rng);
        let mut dst = TwinCritic::new(Device::Cpu, 4, false, false, &mut rng);
        tch::no_grad(|| {
            let _ = src.p.flat.shallow_clone().fill_(3.0);
        });
        let _ = dst.p.flat.shallow_clone().fill_(1.0);
        dst.soft_update_from(&src, 0.25);
        assert!(vec(&dst.p.flat).iter().all(|&v| (v - 1.5).abs() < 1e-7));
        // The named views see the new values.
        assert!(
            vec(&dst.p.params[2])
                .iter()
                .all(|&v| (v - 1.5).abs() < 1e-7)
        );
    }

    #[test]
    fn actor_varstore_has_the_onboard_names() {
        let actor = Actor::new(Device::Cpu, 256, false, &mut Rng::new(1));
        let mut names: Vec<String> = actor.p.vs.variables().into_keys().collect();
        names.sort();
        let mut expected: Vec<String> = proto::actor::TENSOR_NAMES
            .iter()
            .map(|s| s.to_string())
            .collect();
        expected.sort();
        assert_eq!(names, expected);
        assert_eq!(actor.p.names, proto::actor::TENSOR_NAMES);
        assert_eq!(
            actor.p.numel(),
            22 * 256 + 256 + 256 * 256 + 256 + 14 * 256 + 14
        );
    }
}
