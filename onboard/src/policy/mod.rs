//! The onboard actor `π_θ` of CG-SAC (paper §IV-B, Fig. "Architecture and
//! update flow of the SAC agent"; complexity analysis in §IV-D).
//!
//! The paper keeps the replay buffer, the twin critics and all gradient work on
//! the ground edge server; the UAV holds **only the actor** and runs its forward
//! pass once per control step ("the mean action of the trained actor is used
//! for deterministic control", §IV-D). This module is that forward pass:
//!
//! * architecture: an MLP `22 → 256 → 256 → 14` with ReLU between layers
//!   ([`OBS_DIM`] → hidden → [`HeadKind::out_dim`]); the head emits the 7
//!   action means followed by the 7 log-standard-deviations
//!   ([`HeadKind::SquashedGaussian`]) or only the 7 pre-tanh actions
//!   ([`HeadKind::Deterministic`]). Actions are squashed with `tanh` into
//!   `[-1, 1]` (paper §IV-A "Action Space": velocity and split outputs are
//!   mapped through `tanh(·)` and then scaled; the scaling and the softmax for
//!   `β` are the caller's job);
//! * f32 weights, no libtorch, **no allocation and no panic** on the control
//!   path ([`ActorPolicy::mean_action`], [`ActorPolicy::forward_raw`],
//!   [`ActorPolicy::sample_action`]): all buffers are allocated when the policy
//!   is built, which happens on the decoder thread, off the control path;
//! * a kernel picked once at construction by runtime CPU-feature detection
//!   ([`KernelKind::detect`]): AVX-512F, AVX2+FMA, NEON, or a portable
//!   auto-vectorisable loop that runs everywhere.
//!
//! Weights arrive either as the plain layout shared with the wire message
//! `proto::ActorWeights` ([`ActorPolicy::from_parts`]) or as the safetensors
//! file the server exports ([`ActorPolicy::from_safetensors_bytes`], tensor
//! names in [`TENSOR_NAMES`], header metadata keys in [`meta_keys`]).
//!
//! The actor's contract (shape, head, plain layout, validation, the safetensors file) is
//! `proto::actor`'s; this module flies it.

pub mod bench;
mod kernels;
mod reference;

use std::fmt;

pub use kernels::{KernelKind, KernelUnsupported};
pub use reference::reference_forward_f64;

use kernels::{Block, PackedLayer};

use proto::actor::{
    ActorError, ActorFile, HeadKind, LOG_STD_MAX, LOG_STD_MIN, meta_keys, read_safetensors,
    read_safetensors_file, validate_parts,
};
use shared::{ACT_DIM, OBS_DIM};
/// The onboard actor network, ready to fly.
///
/// Owns the weights in the kernel's packed layout plus two scratch buffers,
/// so every control-path call is allocation-free. Build it with
/// [`ActorPolicy::from_parts`] or [`ActorPolicy::from_safetensors_bytes`] on
/// a non-real-time thread, then hand it to the control loop through
/// [`crate::weight_slot::WeightSlot`].
#[derive(Clone)]
pub struct ActorPolicy {
    layers: Box<[PackedLayer]>,
    layer_sizes: Box<[u32]>,
    head: HeadKind,
    version: u64,
    /// Id of the learner run that published these weights (0: none, e.g. a file).
    run_id: u64,
    kernel: KernelKind,
    buf_a: Box<[Block]>,
    buf_b: Box<[Block]>,
}

impl fmt::Debug for ActorPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ActorPolicy")
            .field("layer_sizes", &self.layer_sizes)
            .field("head", &self.head)
            .field("version", &self.version)
            .field("kernel", &self.kernel)
            .finish_non_exhaustive()
    }
}

impl ActorPolicy {
    /// Builds the actor from the plain layout (see the module docs), after
    /// [`validate_parts`]. Picks the fastest kernel this CPU supports
    /// ([`KernelKind::detect`]). Allocates; call it off the control path.
    pub fn from_parts(
        layer_sizes: &[u32],
        head: HeadKind,
        params: &[f32],
        version: u64,
    ) -> Result<Self, ActorError> {
        validate_parts(layer_sizes, head, params)?;
        let mut layers = Vec::with_capacity(layer_sizes.len() - 1);
        let mut off = 0usize;
        let mut max_blocks = 1usize;
        for pair in layer_sizes.windows(2) {
            let (inp, out) = (pair[0] as usize, pair[1] as usize);
            let w = &params[off..off + out * inp];
            off += out * inp;
            let b = &params[off..off + out];
            off += out;
            let layer = PackedLayer::pack(inp, out, w, b);
            max_blocks = max_blocks.max(layer.blocks());
            layers.push(layer);
        }
        Ok(Self {
            layers: layers.into_boxed_slice(),
            layer_sizes: layer_sizes.into(),
            head,
            version,
            run_id: 0,
            kernel: KernelKind::detect(),
            buf_a: vec![Block::ZERO; max_blocks].into_boxed_slice(),
            buf_b: vec![Block::ZERO; max_blocks].into_boxed_slice(),
        })
    }

    /// Builds the actor from a safetensors file's bytes (`proto::actor::file`). The file
    /// must carry [`meta_keys::VERSION`]; a file written by tch's `VarStore::save` has no
    /// metadata — use [`ActorPolicy::from_file`] with an explicit version for those.
    pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<Self, ActorError> {
        Self::from_file(read_safetensors(bytes)?, None)
    }

    /// [`ActorPolicy::from_safetensors_bytes`] on a file.
    pub fn from_safetensors_file(path: impl AsRef<std::path::Path>) -> Result<Self, ActorError> {
        Self::from_file(read_safetensors_file(path)?, None)
    }

    /// Builds the actor from a decoded file. `version` overrides the file's; one of the two
    /// is required.
    pub fn from_file(f: ActorFile, version: Option<u64>) -> Result<Self, ActorError> {
        let version = version.or(f.version).ok_or(ActorError::MissingMetadata {
            key: meta_keys::VERSION,
        })?;
        Self::from_parts(&f.layer_sizes, f.head, &f.params, version)
    }

    /// Deterministic control action `tanh(μ(s))` ∈ `[-1, 1]^7`, the action
    /// the paper flies at inference time (§IV-D). No allocation, no panic.
    ///
    /// A non-finite observation yields unspecified (possibly non-finite)
    /// actions; the control loop should check its observation first.
    #[inline]
    pub fn mean_action(&mut self, obs: &[f32; OBS_DIM]) -> [f32; ACT_DIM] {
        let out = self.forward_head(obs);
        let mut a = [0.0f32; ACT_DIM];
        for (a, m) in a.iter_mut().zip(out) {
            *a = m.tanh();
        }
        a
    }

    /// Raw head outputs: the pre-tanh mean and the **unclamped** log-std.
    /// For a [`HeadKind::Deterministic`] head `out_log_std` is filled with
    /// [`LOG_STD_MIN`] (no spread). No allocation, no panic.
    #[inline]
    pub fn forward_raw(
        &mut self,
        obs: &[f32; OBS_DIM],
        out_mean: &mut [f32; ACT_DIM],
        out_log_std: &mut [f32; ACT_DIM],
    ) {
        let head = self.head;
        let out = self.forward_head(obs);
        for (m, v) in out_mean.iter_mut().zip(out) {
            *m = *v;
        }
        match head {
            HeadKind::SquashedGaussian => {
                for (s, v) in out_log_std.iter_mut().zip(out.iter().skip(ACT_DIM)) {
                    *s = *v;
                }
            }
            HeadKind::Deterministic => *out_log_std = [LOG_STD_MIN; ACT_DIM],
        }
    }

    /// Stochastic SAC action by the reparameterisation `a = tanh(μ + σ·ε)`
    /// with caller-supplied standard-normal noise `ε` (the policy owns no
    /// RNG), and its log-density with the tanh change-of-variables
    /// correction (Haarnoja et al. 2018, appendix C):
    ///
    /// `log π(a|s) = Σ_i [ −ε_i²/2 − log σ_i − ½ log 2π − log(1 − tanh²(u_i)) ]`
    ///
    /// with `log σ` clamped to [`LOG_STD_MIN`]`..=`[`LOG_STD_MAX`] and
    /// `log(1 − tanh²(u)) = 2(log 2 − u − softplus(−2u))` evaluated in that
    /// exact, stable form (SB3 and CleanRL use `log(1 − a² + 1e-6)`, which
    /// differs only for saturated actions).
    ///
    /// For a [`HeadKind::Deterministic`] head the noise is ignored and the
    /// log-prob is reported as `0.0`. No allocation, no panic.
    #[inline]
    pub fn sample_action(
        &mut self,
        obs: &[f32; OBS_DIM],
        noise: &[f32; ACT_DIM],
    ) -> ([f32; ACT_DIM], f32) {
        const HALF_LN_2PI: f32 = 0.918_938_5;
        let head = self.head;
        let out = self.forward_head(obs);
        let mut a = [0.0f32; ACT_DIM];
        match head {
            HeadKind::Deterministic => {
                for (a, m) in a.iter_mut().zip(out) {
                    *a = m.tanh();
                }
                (a, 0.0)
            }
            HeadKind::SquashedGaussian => {
                let mut logp = 0.0f32;
                let means = out.iter();
                let log_stds = out.iter().skip(ACT_DIM);
                for (((a, &m), &ls), &eps) in a.iter_mut().zip(means).zip(log_stds).zip(noise) {
                    // Constant, ordered bounds: `clamp` cannot panic here.
                    let ls = ls.clamp(LOG_STD_MIN, LOG_STD_MAX);
                    let u = m + ls.exp() * eps;
                    *a = u.tanh();
                    logp += -0.5 * eps * eps - ls - HALF_LN_2PI;
                    logp -= 2.0 * (std::f32::consts::LN_2 - u - softplus(-2.0 * u));
                }
                (a, logp)
            }
        }
    }

    /// Version of these weights (the server's monotone counter).
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Id of the learner run that published these weights (`proto::RunIdentity::id`; 0 for
    /// weights of no run).
    pub fn run_id(&self) -> u64 {
        self.run_id
    }

    /// The same policy, tagged as published by run `run_id`.
    pub fn with_run_id(mut self, run_id: u64) -> Self {
        self.run_id = run_id;
        self
    }

    /// The kernel this policy runs.
    pub fn kernel(&self) -> KernelKind {
        self.kernel
    }

    /// Forces a kernel (benches, tests, or an operator override). Fails
    /// without changing anything if this CPU cannot run it.
    pub fn set_kernel(&mut self, kind: KernelKind) -> Result<(), KernelUnsupported> {
        if !kind.is_supported() {
            return Err(KernelUnsupported(kind));
        }
        self.kernel = kind;
        Ok(())
    }

    /// Head kind.
    pub fn head(&self) -> HeadKind {
        self.head
    }

    /// Layer sizes, `[22, …, out]`.
    pub fn layer_sizes(&self) -> &[u32] {
        &self.layer_sizes
    }

    /// Runs every layer; returns the head's outputs (`head.out_dim()` values
    /// followed by zero padding). No allocation, no panic: the kernels only
    /// touch buffers whose sizes were fixed when the layers were packed.
    #[inline]
    fn forward_head(&mut self, obs: &[f32; OBS_DIM]) -> &[f32] {
        let kernel = self.kernel;
        let n = self.layers.len();
        let mut cur: &mut [Block] = &mut self.buf_a;
        let mut other: &mut [Block] = &mut self.buf_b;
        let mut layers = self.layers.iter();
        if let Some(first) = layers.next() {
            kernels::run_layer(kernel, first, obs, cur, n > 1);
        }
        for (k, layer) in layers.enumerate() {
            let relu = k + 2 < n;
            kernels::run_layer(kernel, layer, kernels::as_f32(cur), other, relu);
            std::mem::swap(&mut cur, &mut other);
        }
        kernels::as_f32(cur)
    }

    /// Runs the forward pass with a given kernel without changing the
    /// policy's own choice (benches). `None` if the CPU lacks the kernel.
    pub fn mean_action_with(
        &mut self,
        kind: KernelKind,
        obs: &[f32; OBS_DIM],
    ) -> Option<[f32; ACT_DIM]> {
        if !kind.is_supported() {
            return None;
        }
        let saved = self.kernel;
        self.kernel = kind;
        let a = self.mean_action(obs);
        self.kernel = saved;
        Some(a)
    }
}

/// `ln(1 + e^z)`, overflow-free.
#[inline]
fn softplus(z: f32) -> f32 {
    z.max(0.0) + (-z.abs()).exp().ln_1p()
}

#[cfg(test)]
pub(crate) mod test_util {
    use super::*;

    /// xorshift64* — deterministic, dependency-free test randomness.
    #[derive(Debug, Clone)]
    pub struct Rng(pub u64);
    impl Rng {
        pub fn next_u64(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            self.0 = x;
            x.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
        /// Uniform in `[-1, 1)`.
        pub fn sym(&mut self) -> f32 {
            ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        }
    }

    /// PyTorch-like `nn.Linear` init: U(-1/√in, 1/√in) for weights and biases.
    pub fn random_params(sizes: &[u32], seed: u64) -> Vec<f32> {
        proto::actor::init_params(sizes, seed)
    }

    pub fn random_obs(seed: u64) -> [f32; OBS_DIM] {
        let mut rng = Rng(seed | 1);
        std::array::from_fn(|_| rng.sym() * 3.0)
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;
    use proto::actor::{PAPER_LAYER_SIZES, RejectReason, params_crc32};

    fn paper_policy(seed: u64) -> (Vec<f32>, ActorPolicy) {
        let p = random_params(&PAPER_LAYER_SIZES, seed);
        let pol = ActorPolicy::from_parts(&PAPER_LAYER_SIZES, HeadKind::SquashedGaussian, &p, 1)
            .expect("valid");
        (p, pol)
    }

    #[test]
    fn every_kernel_matches_f64_reference() {
        let archs: &[&[u32]] = &[
            &PAPER_LAYER_SIZES,
            &[22, 1, 14],
            &[22, 15, 17, 7],
            &[22, 63, 65, 14],
            &[22, 100, 14],
            &[22, 14],
            &[22, 48, 32, 16, 7],
            &[22, 300, 129, 14],
        ];
        for (ai, sizes) in archs.iter().enumerate() {
            let head = HeadKind::from_out_dim(*sizes.last().unwrap() as usize).unwrap();
            let params = random_params(sizes, 7 + ai as u64);
            let mut pol = ActorPolicy::from_parts(sizes, head, &params, 3).unwrap();
            for kind in KernelKind::available() {
                pol.set_kernel(kind).unwrap();
                for s in 0..20 {
                    let obs = random_obs(1000 + s);
                    let want = reference_forward_f64(sizes, &params, &obs).unwrap();
                    let mut mean = [0.0; ACT_DIM];
                    let mut ls = [0.0; ACT_DIM];
                    pol.forward_raw(&obs, &mut mean, &mut ls);
                    for i in 0..ACT_DIM {
                        assert!(
                            (mean[i] as f64 - want[i]).abs() < 1e-5,
                            "{kind} {sizes:?} mean[{i}] {} vs {}",
                            mean[i],
                            want[i]
                        );
                        if head == HeadKind::SquashedGaussian {
                            assert!((ls[i] as f64 - want[ACT_DIM + i]).abs() < 1e-5);
                        }
                    }
                    let a = pol.mean_action(&obs);
                    for i in 0..ACT_DIM {
                        assert!((a[i] as f64 - want[i].tanh()).abs() < 1e-5);
                    }
                }
            }
        }
    }

    #[test]
    fn detected_kernel_is_supported_and_listed() {
        let k = KernelKind::detect();
        assert!(k.is_supported());
        assert!(KernelKind::available().contains(&k));
        assert!(KernelKind::available().contains(&KernelKind::Portable));
        let (_, pol) = paper_policy(1);
        assert_eq!(pol.kernel(), k);
    }

    #[test]
    fn sample_action_log_prob_matches_f64_formula() {
        let (params, mut pol) = paper_policy(11);
        let obs = random_obs(5);
        let noise = [0.3, -1.2, 0.0, 2.0, -0.5, 0.9, -2.5];
        let raw = reference_forward_f64(&PAPER_LAYER_SIZES, &params, &obs).unwrap();
        let mut want_lp = 0.0f64;
        let mut want_a = [0.0f64; ACT_DIM];
        for i in 0..ACT_DIM {
            let ls = raw[ACT_DIM + i].clamp(LOG_STD_MIN as f64, LOG_STD_MAX as f64);
            let e = noise[i] as f64;
            let u = raw[i] + ls.exp() * e;
            want_a[i] = u.tanh();
            let normal = -0.5 * e * e - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
            want_lp += normal - (1.0 - u.tanh().powi(2)).ln();
        }
        for kind in KernelKind::available() {
            pol.set_kernel(kind).unwrap();
            let (a, lp) = pol.sample_action(&obs, &noise);
            for i in 0..ACT_DIM {
                assert!((a[i] as f64 - want_a[i]).abs() < 1e-5);
            }
            assert!(
                (lp as f64 - want_lp).abs() < 1e-3 * want_lp.abs().max(1.0),
                "{lp} vs {want_lp}"
            );
        }
        // zero noise gives the mean action
        let (a, _) = pol.sample_action(&obs, &[0.0; ACT_DIM]);
        assert_eq!(a, pol.mean_action(&obs));
    }

    #[test]
    fn log_std_is_clamped() {
        // Head bias drives log-std to +50 and -50: sampling must use 2 and -20.
        let sizes = [22u32, 14];
        let mut params = vec![0.0f32; 14 * 22 + 14];
        let bias = &mut params[14 * 22..];
        bias[ACT_DIM] = 50.0;
        bias[ACT_DIM + 1] = -50.0;
        let mut pol =
            ActorPolicy::from_parts(&sizes, HeadKind::SquashedGaussian, &params, 1).unwrap();
        let mut m = [0.0; ACT_DIM];
        let mut ls = [0.0; ACT_DIM];
        pol.forward_raw(&[0.0; OBS_DIM], &mut m, &mut ls);
        assert_eq!(ls[0], 50.0, "forward_raw reports the raw value");
        let mut noise = [0.0; ACT_DIM];
        noise[0] = 0.1;
        let (a, _) = pol.sample_action(&[0.0; OBS_DIM], &noise);
        assert!((a[0] - (0.1f32 * 2.0f32.exp()).tanh()).abs() < 1e-6);
        noise = [0.0; ACT_DIM];
        noise[1] = 1.0;
        let (a, lp) = pol.sample_action(&[0.0; OBS_DIM], &noise);
        assert!((a[1] - (-20.0f32).exp().tanh()).abs() < 1e-9);
        assert!(lp.is_finite());
    }

    #[test]
    fn deterministic_head() {
        let sizes = [22u32, 32, 7];
        let params = random_params(&sizes, 9);
        let mut pol = ActorPolicy::from_parts(&sizes, HeadKind::Deterministic, &params, 2).unwrap();
        let obs = random_obs(3);
        let want = reference_forward_f64(&sizes, &params, &obs).unwrap();
        let a = pol.mean_action(&obs);
        let (s, lp) = pol.sample_action(&obs, &[1.0; ACT_DIM]);
        assert_eq!(a, s);
        assert_eq!(lp, 0.0);
        let mut m = [0.0; ACT_DIM];
        let mut ls = [0.0; ACT_DIM];
        pol.forward_raw(&obs, &mut m, &mut ls);
        assert_eq!(ls, [LOG_STD_MIN; ACT_DIM]);
        for i in 0..ACT_DIM {
            assert!((a[i] as f64 - want[i].tanh()).abs() < 1e-5);
        }
    }

    #[test]
    fn validation_errors_are_structured() {
        let p = random_params(&PAPER_LAYER_SIZES, 1);
        let sg = HeadKind::SquashedGaussian;
        assert!(matches!(
            ActorPolicy::from_parts(&[22], sg, &[], 1),
            Err(ActorError::TooFewLayers { got: 1 })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[21, 256, 256, 14], sg, &p, 1),
            Err(ActorError::ObsDimMismatch {
                expected: 22,
                got: 21
            })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, HeadKind::Deterministic, &p, 1),
            Err(ActorError::HeadDimMismatch {
                expected: 7,
                got: 14,
                ..
            })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[22, 0, 14], sg, &p, 1),
            Err(ActorError::ZeroWidth { layer: 1 })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, sg, &p[1..], 1),
            Err(ActorError::ParamCount { .. })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[22, u32::MAX, u32::MAX, 14], sg, &p, 1),
            Err(ActorError::TooLarge { .. }) | Err(ActorError::ParamCount { .. })
        ));
        // NaN in fc2.bias index 5
        let mut bad = p.clone();
        let fc2_bias = 256 * 22 + 256 + 256 * 256 + 5;
        bad[fc2_bias] = f32::NAN;
        match ActorPolicy::from_parts(&PAPER_LAYER_SIZES, sg, &bad, 1) {
            Err(e @ ActorError::NonFinite { .. }) => {
                assert_eq!(e.reject_reason(), RejectReason::NonFinite);
                let ActorError::NonFinite { tensor, index, .. } = e else {
                    unreachable!()
                };
                assert_eq!(tensor, "fc2.bias");
                assert_eq!(index, 5);
            }
            other => panic!("{other:?}"),
        }
        bad[fc2_bias] = 0.0;
        bad[3] = f32::INFINITY;
        assert!(matches!(
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, sg, &bad, 1),
            Err(ActorError::NonFinite { index: 3, .. })
        ));
    }

    #[test]
    fn crc_is_over_le_bytes() {
        let p = [1.0f32, -2.5, 3.25];
        let mut bytes = Vec::new();
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(params_crc32(&p), crc32fast::hash(&bytes));
        let big = random_params(&PAPER_LAYER_SIZES, 3);
        let bytes: Vec<u8> = big.iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(params_crc32(&big), crc32fast::hash(&bytes));
    }

    mod prop {
        use super::super::*;
        use proptest::prelude::*;

        /// Random architecture (0–3 hidden layers of 1–80 units), weights in
        /// [-2, 2], plus one observation and noise.
        fn case() -> impl Strategy<Value = (Vec<u32>, HeadKind, Vec<f32>, Vec<f32>, Vec<f32>)> {
            (prop::collection::vec(1u32..80, 0..=3), prop::bool::ANY).prop_flat_map(
                |(hidden, sg)| {
                    let head = if sg {
                        HeadKind::SquashedGaussian
                    } else {
                        HeadKind::Deterministic
                    };
                    let mut sizes = vec![OBS_DIM as u32];
                    sizes.extend(hidden);
                    sizes.push(head.out_dim() as u32);
                    let n: usize = sizes
                        .windows(2)
                        .map(|p| (p[0] * p[1] + p[1]) as usize)
                        .sum();
                    (
                        Just(sizes),
                        Just(head),
                        prop::collection::vec(-2.0f32..2.0, n),
                        prop::collection::vec(-10.0f32..10.0, OBS_DIM),
                        prop::collection::vec(-4.0f32..4.0, ACT_DIM),
                    )
                },
            )
        }

        /// Forward error bound for f32 accumulation in any order: each
        /// output's error is at most `γ · M` with `M` the forward pass on
        /// `|W|`, `|b|`, `|x|` (magnitude of the terms summed) and
        /// `γ = (total fan-in) · 2⁻²³` (a generous constant on the standard
        /// `n·ε` summation bound). This matters: with [-2, 2] weights the
        /// terms reach 10⁴ and cancel, so kernels that sum in different
        /// orders legitimately differ by ~10⁻³ at such outputs.
        fn f32_error_bound(sizes: &[u32], params: &[f32], obs: &[f32]) -> Vec<f64> {
            let mut m: Vec<f64> = obs.iter().map(|v| v.abs() as f64).collect();
            let mut off = 0;
            let mut fan_in = 0usize;
            for pair in sizes.windows(2) {
                let (i, o) = (pair[0] as usize, pair[1] as usize);
                fan_in += i + 1;
                let w = &params[off..off + o * i];
                let b = &params[off + o * i..off + o * i + o];
                off += o * i + o;
                m = (0..o)
                    .map(|r| {
                        b[r].abs() as f64
                            + (0..i)
                                .map(|c| w[r * i + c].abs() as f64 * m[c])
                                .sum::<f64>()
                    })
                    .collect();
            }
            let gamma = fan_in as f64 * f32::EPSILON as f64;
            m.iter().map(|v| gamma * v + 1e-6).collect()
        }

        proptest! {
            #[test]
            fn outputs_finite_and_bounded((sizes, head, params, obs, noise) in case()) {
                let obs: [f32; OBS_DIM] = obs.try_into().unwrap();
                let noise: [f32; ACT_DIM] = noise.try_into().unwrap();
                let mut pol = ActorPolicy::from_parts(&sizes, head, &params, 1).unwrap();
                let want = reference_forward_f64(&sizes, &params, &obs).unwrap();
                let tol = f32_error_bound(&sizes, &params, &obs);
                for kind in KernelKind::available() {
                    pol.set_kernel(kind).unwrap();
                    let a = pol.mean_action(&obs);
                    let (s, lp) = pol.sample_action(&obs, &noise);
                    for v in a.iter().chain(&s) {
                        prop_assert!(v.is_finite() && (-1.0..=1.0).contains(v), "{kind}: {v}");
                    }
                    prop_assert!(lp.is_finite(), "{kind}: log-prob {lp}");
                    let mut m = [0.0; ACT_DIM];
                    let mut ls = [0.0; ACT_DIM];
                    pol.forward_raw(&obs, &mut m, &mut ls);
                    prop_assert!(m.iter().chain(&ls).all(|v| v.is_finite()));
                    let outs = m.iter().chain(if head == HeadKind::SquashedGaussian {
                        &ls[..]
                    } else {
                        &[]
                    });
                    for (i, v) in outs.enumerate() {
                        let err = (*v as f64 - want[i]).abs();
                        prop_assert!(
                            err <= tol[i],
                            "{kind} out[{i}]: {v} vs {} (bound {})",
                            want[i],
                            tol[i]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn policy_is_send_and_sync() {
        fn check<T: Send + Sync>() {}
        check::<ActorPolicy>();
    }
}
