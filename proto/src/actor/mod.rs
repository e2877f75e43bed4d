//! The actor as both processes know it: its shape, its head, the clamps of its log-std, the
//! plain parameter layout with its checksum and validation, and the safetensors file the
//! server exports and the daemon flies ([`file`]). The forward pass itself is the onboard
//! daemon's (`onboard::policy`); the learner's is in libtorch. Both must agree with what is
//! written here.
//!
//! # Plain parameter layout
//! `layer_sizes = [22, h1, …, hk, out]` and `params` holds, for each layer in order, the
//! weight `[out, in]` row-major (PyTorch's `nn.Linear.weight` layout, which is also what
//! tch's `VarStore` stores) followed by the bias `[out]`. Checksums over it are CRC32 of the
//! little-endian bytes of `params` ([`params_crc32`]). [`crate::ActorWeights`] carries the
//! same layout on the wire.

pub mod file;

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::{ACT_DIM, OBS_DIM};

pub use file::{
    ActorFile, ActorMeta, BIAS_SUFFIX, FORMAT_TAG, HEAD_TENSOR, HIDDEN_TENSOR_PREFIX, TENSOR_NAMES,
    WEIGHT_SUFFIX, meta_keys, read_safetensors, read_safetensors_file, read_safetensors_prefixed,
    tensor_names, write_safetensors, write_safetensors_file,
};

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

/// What the last layer of the actor emits (in files, on the wire, in the learner).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum HeadKind {
    /// SAC head: `2·ACT_DIM` outputs, the 7 means then the 7 log-stds of a
    /// diagonal Gaussian whose sample is squashed by `tanh`.
    #[default]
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
/// ([`ActorError::reject_reason`]).
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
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
}

/// Telemetry bucket of a rejected update (the onboard daemon counts rejections by it).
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

impl ActorError {
    /// Which telemetry bucket this error falls into. Everything that is not a
    /// non-finite value or a checksum mismatch counts as `BadShape`
    /// (malformed container, missing tensor, wrong dtype, bad metadata …).
    pub fn reject_reason(&self) -> RejectReason {
        match self {
            ActorError::NonFinite { .. } => RejectReason::NonFinite,
            ActorError::ChecksumMismatch { .. } => RejectReason::BadChecksum,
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
/// names (`fc1.weight`, …, `head.bias`).
pub fn layer_tensor_name(layer: usize, num_layers: usize, bias: bool) -> String {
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
/// Both sides run it: the onboard daemon before it builds a policy, the server before it
/// exports or sends one.
pub fn validate_parts(
    layer_sizes: &[u32],
    head: HeadKind,
    params: &[f32],
) -> Result<usize, ActorError> {
    if layer_sizes.len() < 2 {
        return Err(ActorError::TooFewLayers {
            got: layer_sizes.len(),
        });
    }
    let sizes: Vec<usize> = layer_sizes.iter().map(|&s| s as usize).collect();
    if sizes[0] != OBS_DIM {
        return Err(ActorError::ObsDimMismatch {
            expected: OBS_DIM,
            got: sizes[0],
        });
    }
    let last = sizes[sizes.len() - 1];
    if last != head.out_dim() {
        return Err(ActorError::HeadDimMismatch {
            head,
            expected: head.out_dim(),
            got: last,
        });
    }
    if let Some(layer) = sizes.iter().position(|&s| s == 0) {
        return Err(ActorError::ZeroWidth { layer });
    }
    let num_layers = sizes.len() - 1;
    let mut expected = 0usize;
    for (layer, pair) in sizes.windows(2).enumerate() {
        let (inp, out) = (pair[0], pair[1]);
        expected = out
            .checked_mul(inp)
            .and_then(|w| w.checked_add(out))
            .and_then(|n| n.checked_add(expected))
            .ok_or(ActorError::TooLarge { layer })?;
    }
    if params.len() != expected {
        return Err(ActorError::ParamCount {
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
                    return Err(ActorError::NonFinite {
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

/// Deterministic weights in the plain layout for `layer_sizes`, drawn like PyTorch's default
/// `nn.Linear` init (U(±1/√in) for weights and biases) from a xorshift64* stream seeded by
/// `seed`: what the benches and tests fly when they need an actor that is not all zeros.
pub fn init_params(layer_sizes: &[u32], seed: u64) -> Vec<f32> {
    let mut x = seed | 1;
    let mut sym = move || {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        let r = x.wrapping_mul(0x2545_f491_4f6c_dd1d);
        ((r >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let mut p = Vec::new();
    for pair in layer_sizes.windows(2) {
        let (i, o) = (pair[0] as usize, pair[1] as usize);
        let k = 1.0 / (i as f32).sqrt();
        p.extend((0..o * i + o).map(|_| sym() * k));
    }
    p
}
