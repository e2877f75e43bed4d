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
//! # Plain parameter layout
//! `layer_sizes = [22, h1, …, hk, out]` and `params` holds, for each layer in
//! order, the weight `[out, in]` row-major (PyTorch's `nn.Linear.weight`
//! layout, which is also what tch's `VarStore` stores) followed by the bias
//! `[out]`. Checksums over it are CRC32 of the little-endian bytes of `params`
//! ([`params_crc32`]).

pub mod bench;
mod file;
mod kernels;
mod reference;

use std::fmt;

pub use file::{
    ActorFile, ActorMeta, BIAS_SUFFIX, FORMAT_TAG, HEAD_TENSOR, HIDDEN_TENSOR_PREFIX, TENSOR_NAMES,
    WEIGHT_SUFFIX, meta_keys, read_safetensors, read_safetensors_file, read_safetensors_prefixed,
    tensor_names, write_safetensors, write_safetensors_file,
};
pub use kernels::KernelKind;
pub use reference::reference_forward_f64;

use kernels::{Block, PackedLayer};

/// Observation size `|S|` (paper §IV-A "State Space": position, velocity,
/// distances to users and targets, elevation angles, visited mask, remaining
/// time).
pub const OBS_DIM: usize = 22;
/// Action size `|A|` (paper §IV-A "Action Space": `v_x, v_y, v_z, ω_r, β_1..β_M`).
pub const ACT_DIM: usize = 7;
/// Hidden width of the paper's actor ("2-layer, 256-unit multi-layer
/// perceptron", §IV-D). Other hidden sizes are accepted; this is the default
/// the benches and the server use.
pub const PAPER_HIDDEN: usize = 256;
/// The paper's layer sizes for the SAC actor (squashed-Gaussian head).
pub const PAPER_LAYER_SIZES: [u32; 4] = [
    OBS_DIM as u32,
    PAPER_HIDDEN as u32,
    PAPER_HIDDEN as u32,
    (2 * ACT_DIM) as u32,
];

/// Lower clamp of the head's log-std before sampling. Same hard clamp
/// `[-20, 2]` as Stable-Baselines3 and the reference SAC implementation
/// (`softlearning`); note CleanRL instead rescales `tanh(log_std)` into
/// `[-5, 2]` — the server must use the clamp for its log-probs to match.
pub const LOG_STD_MIN: f32 = -20.0;
/// Upper clamp of the head's log-std, see [`LOG_STD_MIN`].
pub const LOG_STD_MAX: f32 = 2.0;

/// What the last layer of the actor emits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HeadKind {
    /// SAC head: `2·ACT_DIM` outputs, the 7 means then the 7 log-stds of a
    /// diagonal Gaussian whose sample is squashed by `tanh`.
    SquashedGaussian,
    /// Deterministic head (TD3/DDPG-style or a distilled SAC mean):
    /// `ACT_DIM` outputs, `tanh` applied.
    Deterministic,
}

impl HeadKind {
    /// Number of outputs the last layer must have.
    pub const fn out_dim(self) -> usize {
        match self {
            HeadKind::SquashedGaussian => 2 * ACT_DIM,
            HeadKind::Deterministic => ACT_DIM,
        }
    }

    /// Stable name used in the safetensors metadata (`head_kind`).
    pub const fn as_str(self) -> &'static str {
        match self {
            HeadKind::SquashedGaussian => "squashed_gaussian",
            HeadKind::Deterministic => "deterministic",
        }
    }

    /// Inverse of [`HeadKind::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "squashed_gaussian" => Some(HeadKind::SquashedGaussian),
            "deterministic" => Some(HeadKind::Deterministic),
            _ => None,
        }
    }

    /// Head kind implied by a last-layer width, if any.
    pub const fn from_out_dim(out: usize) -> Option<Self> {
        if out == 2 * ACT_DIM {
            Some(HeadKind::SquashedGaussian)
        } else if out == ACT_DIM {
            Some(HeadKind::Deterministic)
        } else {
            None
        }
    }
}

impl fmt::Display for HeadKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a set of actor weights was refused. Every variant is structured so a
/// rejection can be logged and counted without parsing strings
/// ([`PolicyError::reject_reason`]).
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// `layer_sizes` has fewer than two entries (no layer at all).
    #[error("actor needs at least one layer, got layer_sizes of length {got}")]
    TooFewLayers {
        /// Length of `layer_sizes`.
        got: usize,
    },
    /// The first layer does not take an observation of [`OBS_DIM`] values.
    #[error("actor input is {got}, the observation has {expected} values")]
    ObsDimMismatch {
        /// [`OBS_DIM`].
        expected: usize,
        /// First entry of `layer_sizes`.
        got: usize,
    },
    /// The last layer's width does not fit the head kind.
    #[error("{head} head needs {expected} outputs, the last layer has {got}")]
    HeadDimMismatch {
        /// Declared head kind.
        head: HeadKind,
        /// [`HeadKind::out_dim`].
        expected: usize,
        /// Last entry of `layer_sizes`.
        got: usize,
    },
    /// A layer has zero width.
    #[error("layer {layer} has zero width")]
    ZeroWidth {
        /// Index into `layer_sizes`.
        layer: usize,
    },
    /// A layer's input does not match the previous layer's output (safetensors
    /// files, where each tensor carries its own shape).
    #[error("layer {layer} takes {got} inputs, the previous layer emits {expected}")]
    ShapeMismatch {
        /// 0-based layer index (0 = first hidden layer).
        layer: usize,
        /// Width of the previous layer.
        expected: usize,
        /// Input width of this layer.
        got: usize,
    },
    /// A tensor has the wrong shape.
    #[error("tensor {tensor} has shape {got:?}, expected {expected:?}")]
    TensorShape {
        /// Tensor name, e.g. `fc2.weight`.
        tensor: String,
        /// Expected shape.
        expected: Vec<usize>,
        /// Shape found.
        got: Vec<usize>,
    },
    /// `params.len()` does not match what `layer_sizes` implies.
    #[error("layer sizes imply {expected} parameters, got {got}")]
    ParamCount {
        /// Parameter count implied by `layer_sizes`.
        expected: usize,
        /// `params.len()`.
        got: usize,
    },
    /// The parameter count overflows `usize`.
    #[error("layer {layer} is too large")]
    TooLarge {
        /// Index of the offending layer.
        layer: usize,
    },
    /// A NaN or infinity in the weights.
    #[error("non-finite value {value} in {tensor} at flat index {index}")]
    NonFinite {
        /// Tensor name, e.g. `fc1.weight` or `head.bias`.
        tensor: String,
        /// Flat (row-major) index inside that tensor.
        index: usize,
        /// The offending value.
        value: f32,
    },
    /// CRC32 of the parameters differs from the one declared.
    #[error("params checksum 0x{got:08x}, expected 0x{expected:08x}")]
    ChecksumMismatch {
        /// Declared checksum.
        expected: u32,
        /// Checksum computed over the received parameters.
        got: u32,
    },
    /// A tensor the format requires is absent from the safetensors file.
    #[error("safetensors file lacks tensor {name}")]
    MissingTensor {
        /// Full tensor name looked up.
        name: String,
    },
    /// A tensor is not stored as f32.
    #[error("tensor {name} is {dtype}, expected F32")]
    WrongDtype {
        /// Tensor name.
        name: String,
        /// Dtype found, as the safetensors crate spells it.
        dtype: String,
    },
    /// A metadata key the operation needs is absent.
    #[error("safetensors metadata lacks key {key}")]
    MissingMetadata {
        /// The key.
        key: &'static str,
    },
    /// A metadata value cannot be parsed or contradicts the tensors.
    #[error("safetensors metadata {key} = {value:?} is invalid")]
    BadMetadata {
        /// The key.
        key: &'static str,
        /// The raw value.
        value: String,
    },
    /// The safetensors container itself is malformed.
    #[error("malformed safetensors data: {0}")]
    Safetensors(#[from] safetensors::SafeTensorError),
    /// Reading or writing the weights file failed.
    #[error("weights file {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// [`ActorPolicy::set_kernel`] asked for a kernel this CPU lacks.
    #[error("kernel {kind} is not supported on this CPU")]
    KernelUnsupported {
        /// The kernel asked for.
        kind: KernelKind,
    },
}

/// Telemetry bucket of a rejected update (`RejectCounts` in
/// [`crate::weight_slot`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectReason {
    /// Architecture, sizes or container do not fit (anything structural).
    BadShape,
    /// A NaN or infinity in the weights.
    NonFinite,
    /// Declared checksum does not match.
    BadChecksum,
    /// Version not newer than the one flying or pending.
    StaleVersion,
}

impl RejectReason {
    /// Snake-case name, for logs and telemetry keys.
    pub const fn as_str(self) -> &'static str {
        match self {
            RejectReason::BadShape => "bad_shape",
            RejectReason::NonFinite => "non_finite",
            RejectReason::BadChecksum => "bad_checksum",
            RejectReason::StaleVersion => "stale_version",
        }
    }
}

impl fmt::Display for RejectReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl PolicyError {
    /// Which telemetry bucket this error falls into. Everything that is not a
    /// non-finite value or a checksum mismatch counts as `BadShape`
    /// (malformed container, missing tensor, wrong dtype, bad metadata …).
    pub fn reject_reason(&self) -> RejectReason {
        match self {
            PolicyError::NonFinite { .. } => RejectReason::NonFinite,
            PolicyError::ChecksumMismatch { .. } => RejectReason::BadChecksum,
            _ => RejectReason::BadShape,
        }
    }
}

/// CRC32 (IEEE, as `crc32fast`) of the little-endian bytes of `params` — the
/// checksum carried by `proto::ActorWeights` and by the safetensors metadata
/// key [`meta_keys::PARAMS_CRC32`].
pub fn params_crc32(params: &[f32]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = [0u8; 4 * 256];
    for chunk in params.chunks(256) {
        let mut n = 0;
        for (dst, v) in buf.chunks_exact_mut(4).zip(chunk) {
            dst.copy_from_slice(&v.to_le_bytes());
            n += 4;
        }
        hasher.update(buf.get(..n).unwrap_or(&[]));
    }
    hasher.finalize()
}

/// Name of a layer's tensor in the plain layout, matching the safetensors
/// names (`fc1.weight`, …, `head.bias`). Used in error messages.
pub(crate) fn layer_tensor_name(layer: usize, num_layers: usize, bias: bool) -> String {
    let suffix = if bias { BIAS_SUFFIX } else { WEIGHT_SUFFIX };
    if layer + 1 == num_layers {
        format!("{HEAD_TENSOR}{suffix}")
    } else {
        format!("{HIDDEN_TENSOR_PREFIX}{}{suffix}", layer + 1)
    }
}

/// Checks the plain layout: architecture against [`OBS_DIM`] / the head,
/// parameter count, finiteness. Returns the total parameter count.
///
/// This is the validation [`ActorPolicy::from_parts`] runs; it is public so
/// exporters (the server) can check before they send.
pub fn validate_parts(
    layer_sizes: &[u32],
    head: HeadKind,
    params: &[f32],
) -> Result<usize, PolicyError> {
    if layer_sizes.len() < 2 {
        return Err(PolicyError::TooFewLayers {
            got: layer_sizes.len(),
        });
    }
    let sizes: Vec<usize> = layer_sizes.iter().map(|&s| s as usize).collect();
    if sizes[0] != OBS_DIM {
        return Err(PolicyError::ObsDimMismatch {
            expected: OBS_DIM,
            got: sizes[0],
        });
    }
    let last = sizes[sizes.len() - 1];
    if last != head.out_dim() {
        return Err(PolicyError::HeadDimMismatch {
            head,
            expected: head.out_dim(),
            got: last,
        });
    }
    if let Some(layer) = sizes.iter().position(|&s| s == 0) {
        return Err(PolicyError::ZeroWidth { layer });
    }
    let num_layers = sizes.len() - 1;
    let mut expected = 0usize;
    for (layer, pair) in sizes.windows(2).enumerate() {
        let (inp, out) = (pair[0], pair[1]);
        expected = out
            .checked_mul(inp)
            .and_then(|w| w.checked_add(out))
            .and_then(|n| n.checked_add(expected))
            .ok_or(PolicyError::TooLarge { layer })?;
    }
    if params.len() != expected {
        return Err(PolicyError::ParamCount {
            expected,
            got: params.len(),
        });
    }
    if let Some(pos) = params.iter().position(|v| !v.is_finite()) {
        // Locate the tensor for a helpful message.
        let mut off = 0usize;
        for (layer, pair) in sizes.windows(2).enumerate() {
            let (inp, out) = (pair[0], pair[1]);
            for (bias, n) in [(false, out * inp), (true, out)] {
                if pos < off + n {
                    return Err(PolicyError::NonFinite {
                        tensor: layer_tensor_name(layer, num_layers, bias),
                        index: pos - off,
                        value: params[pos],
                    });
                }
                off += n;
            }
        }
    }
    Ok(expected)
}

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
    ) -> Result<Self, PolicyError> {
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
            kernel: KernelKind::detect(),
            buf_a: vec![Block::ZERO; max_blocks].into_boxed_slice(),
            buf_b: vec![Block::ZERO; max_blocks].into_boxed_slice(),
        })
    }

    /// Builds the actor from a safetensors file's bytes (names in
    /// [`TENSOR_NAMES`]). The file must carry [`meta_keys::VERSION`]; a file
    /// written by tch's `VarStore::save` has no metadata — use
    /// [`read_safetensors`] and [`ActorFile::into_policy`] with an explicit
    /// version for those.
    pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<Self, PolicyError> {
        read_safetensors(bytes)?.into_policy(None)
    }

    /// [`ActorPolicy::from_safetensors_bytes`] on a file.
    pub fn from_safetensors_file(path: impl AsRef<std::path::Path>) -> Result<Self, PolicyError> {
        read_safetensors_file(path)?.into_policy(None)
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

    /// The kernel this policy runs.
    pub fn kernel(&self) -> KernelKind {
        self.kernel
    }

    /// Forces a kernel (benches, tests, or an operator override). Fails
    /// without changing anything if this CPU cannot run it.
    pub fn set_kernel(&mut self, kind: KernelKind) -> Result<(), PolicyError> {
        if !kind.is_supported() {
            return Err(PolicyError::KernelUnsupported { kind });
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
        let mut rng = Rng(seed | 1);
        let mut p = Vec::new();
        for pair in sizes.windows(2) {
            let (i, o) = (pair[0] as usize, pair[1] as usize);
            let k = 1.0 / (i as f32).sqrt();
            for _ in 0..(o * i + o) {
                p.push(rng.sym() * k);
            }
        }
        p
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
            Err(PolicyError::TooFewLayers { got: 1 })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[21, 256, 256, 14], sg, &p, 1),
            Err(PolicyError::ObsDimMismatch {
                expected: 22,
                got: 21
            })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, HeadKind::Deterministic, &p, 1),
            Err(PolicyError::HeadDimMismatch {
                expected: 7,
                got: 14,
                ..
            })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[22, 0, 14], sg, &p, 1),
            Err(PolicyError::ZeroWidth { layer: 1 })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, sg, &p[1..], 1),
            Err(PolicyError::ParamCount { .. })
        ));
        assert!(matches!(
            ActorPolicy::from_parts(&[22, u32::MAX, u32::MAX, 14], sg, &p, 1),
            Err(PolicyError::TooLarge { .. }) | Err(PolicyError::ParamCount { .. })
        ));
        // NaN in fc2.bias index 5
        let mut bad = p.clone();
        let fc2_bias = 256 * 22 + 256 + 256 * 256 + 5;
        bad[fc2_bias] = f32::NAN;
        match ActorPolicy::from_parts(&PAPER_LAYER_SIZES, sg, &bad, 1) {
            Err(e @ PolicyError::NonFinite { .. }) => {
                assert_eq!(e.reject_reason(), RejectReason::NonFinite);
                let PolicyError::NonFinite { tensor, index, .. } = e else {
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
            Err(PolicyError::NonFinite { index: 3, .. })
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
