//! [`ActorWeights`]: the actor network as plain f32 parameters, with its checksum.
//!
//! Parameter layout: for each layer in order, the weight matrix `[out, in]` row-major, then
//! the bias `[out]`. The checksum is CRC32 (crc32fast) over the little-endian bytes of the
//! parameters. On the wire the parameters travel as one length-prefixed run of
//! little-endian bytes (not one varint per float), which keeps encoding and decoding of the
//! ~300 KB message a memory copy.

use serde::{Deserialize, Serialize};

use crate::OBS_DIM;
pub use crate::actor::HeadKind;

/// Hidden-layer activation. Only ReLU (the paper's MLP) exists: the daemon's forward pass
/// implements nothing else, so nothing else may be declared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Activation {
    /// `max(0, x)`.
    #[default]
    Relu,
}

/// Shape of the actor MLP.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ActorArch {
    /// Widths from input to output, e.g. `[22, 256, 256, 14]`.
    pub layer_sizes: Vec<u32>,
    /// Activation between layers (not after the last).
    pub activation: Activation,
    /// Meaning of the last layer.
    pub head: HeadKind,
}

/// Where one layer's parameters sit in [`ActorWeights::params`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerSlice {
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// Offset of the `[out, in]` row-major weight matrix.
    pub weight_offset: usize,
    /// Offset of the `[out]` bias.
    pub bias_offset: usize,
}

impl ActorArch {
    /// The paper's actor: 2 hidden layers of 256, ReLU, squashed Gaussian head.
    pub fn paper() -> Self {
        ActorArch {
            layer_sizes: vec![
                OBS_DIM as u32,
                256,
                256,
                HeadKind::SquashedGaussian.out_dim() as u32,
            ],
            activation: Activation::Relu,
            head: HeadKind::SquashedGaussian,
        }
    }

    /// Number of parameters the layout needs; `None` on overflow.
    pub fn param_count(&self) -> Option<usize> {
        let mut n: usize = 0;
        for w in self.layer_sizes.windows(2) {
            let (i, o) = (w[0] as usize, w[1] as usize);
            n = n.checked_add(i.checked_mul(o)?.checked_add(o)?)?;
        }
        Some(n)
    }

    /// Offsets of every layer (layout of the module docs). Call [`ActorArch::check`] first.
    pub fn layers(&self) -> Vec<LayerSlice> {
        let mut off = 0;
        self.layer_sizes
            .windows(2)
            .map(|w| {
                let (i, o) = (w[0] as usize, w[1] as usize);
                let s = LayerSlice {
                    inputs: i,
                    outputs: o,
                    weight_offset: off,
                    bias_offset: off + i * o,
                };
                off += i * o + o;
                s
            })
            .collect()
    }

    /// Checks that the shape fits the world: input 22, output as the head needs, no empty
    /// layer, and a parameter count that does not overflow.
    pub fn check(&self) -> Result<usize, WeightsError> {
        let sizes = &self.layer_sizes;
        if sizes.len() < 2 {
            return Err(WeightsError::TooFewLayers { got: sizes.len() });
        }
        if let Some(layer) = sizes.iter().position(|&s| s == 0) {
            return Err(WeightsError::EmptyLayer { layer });
        }
        if sizes[0] != OBS_DIM as u32 {
            return Err(WeightsError::InputWidth {
                expected: OBS_DIM as u32,
                got: sizes[0],
            });
        }
        let last = *sizes.last().expect("len >= 2");
        if last != self.head.out_dim() as u32 {
            return Err(WeightsError::OutputWidth {
                head: self.head,
                expected: self.head.out_dim() as u32,
                got: last,
            });
        }
        self.param_count().ok_or(WeightsError::TooLarge)
    }
}

/// Why a weights update cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    /// CRC32 over the parameters differs from the one sent.
    #[error(
        "weights checksum mismatch: message says {expected:#010x}, parameters give {computed:#010x}"
    )]
    ChecksumMismatch {
        /// Checksum carried in the message.
        expected: u32,
        /// Checksum of the parameters received.
        computed: u32,
    },
    /// Parameter count does not match the architecture.
    #[error("weights carry {got} parameters but the architecture {layer_sizes:?} needs {expected}")]
    ParamCount {
        /// Layer sizes of the architecture.
        layer_sizes: Vec<u32>,
        /// Count the architecture needs.
        expected: usize,
        /// Count carried.
        got: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("weights parameter {index} is not finite ({value})")]
    NonFinite {
        /// Index into `params`.
        index: usize,
        /// The value.
        value: f32,
    },
    /// Fewer than two layer sizes.
    #[error("actor architecture needs at least an input and an output width, got {got} sizes")]
    TooFewLayers {
        /// Number of sizes.
        got: usize,
    },
    /// A layer of width 0.
    #[error("actor architecture has an empty layer at position {layer}")]
    EmptyLayer {
        /// Position in `layer_sizes`.
        layer: usize,
    },
    /// First width is not the observation length.
    #[error("actor input width is {got}, the observation has {expected} values")]
    InputWidth {
        /// Observation length.
        expected: u32,
        /// First layer size.
        got: u32,
    },
    /// Last width does not fit the head.
    #[error(
        "actor head {head:?} needs an output width of {expected}, the architecture ends with {got}"
    )]
    OutputWidth {
        /// Head kind.
        head: HeadKind,
        /// Width it needs.
        expected: u32,
        /// Last layer size.
        got: u32,
    },
    /// Parameter count overflows.
    #[error("actor architecture is too large to address")]
    TooLarge,
}

/// The actor's parameters as sent from the learner to the onboard actors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorWeights {
    /// Increases with every publication; onboard only swaps to newer versions.
    pub version: u64,
    /// Learner gradient step the weights come from.
    pub learner_step: u64,
    /// Network shape.
    pub arch: ActorArch,
    /// Parameters, layout in the module docs.
    #[serde(with = "f32_le_bytes")]
    pub params: Vec<f32>,
    /// CRC32 over the little-endian bytes of `params`.
    pub checksum: u32,
    /// The learner run that published them (schema 7): `version` counts within it.
    pub run: crate::RunIdentity,
}

impl ActorWeights {
    /// Builds the message and fills in the checksum; of no run ([`crate::RunIdentity::NONE`]
    /// until [`ActorWeights::with_run`]).
    pub fn new(version: u64, learner_step: u64, arch: ActorArch, params: Vec<f32>) -> Self {
        let checksum = Self::compute_checksum(&params);
        ActorWeights {
            version,
            learner_step,
            arch,
            params,
            checksum,
            run: crate::RunIdentity::NONE,
        }
    }

    /// The same weights, published by `run`.
    pub fn with_run(mut self, run: crate::RunIdentity) -> Self {
        self.run = run;
        self
    }

    /// CRC32 (crc32fast) over the little-endian bytes of `params`.
    pub fn compute_checksum(params: &[f32]) -> u32 {
        let mut h = crc32fast::Hasher::new();
        #[cfg(target_endian = "little")]
        h.update(f32_le_bytes::as_bytes(params));
        #[cfg(not(target_endian = "little"))]
        for p in params {
            h.update(&p.to_le_bytes());
        }
        h.finalize()
    }

    /// Checks architecture, parameter count, checksum and finiteness, in that order.
    pub fn verify(&self) -> Result<(), WeightsError> {
        let expected = self.arch.check()?;
        if expected != self.params.len() {
            return Err(WeightsError::ParamCount {
                layer_sizes: self.arch.layer_sizes.clone(),
                expected,
                got: self.params.len(),
            });
        }
        let computed = Self::compute_checksum(&self.params);
        if computed != self.checksum {
            return Err(WeightsError::ChecksumMismatch {
                expected: self.checksum,
                computed,
            });
        }
        if let Some(index) = self.params.iter().position(|p| !p.is_finite()) {
            return Err(WeightsError::NonFinite {
                index,
                value: self.params[index],
            });
        }
        Ok(())
    }
}

/// Serde adapter: `Vec<f32>` as one byte string of little-endian floats.
pub(crate) mod f32_le_bytes {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    /// The bytes of a float slice (little-endian targets only: there they are the wire bytes).
    #[cfg(target_endian = "little")]
    pub(crate) fn as_bytes(v: &[f32]) -> &[u8] {
        // SAFETY: f32 has no padding and no invalid bit patterns as bytes; the length is
        // exact, u8 has alignment 1, and the borrow ties the lifetime to `v`.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) }
    }

    pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
        #[cfg(target_endian = "little")]
        {
            s.serialize_bytes(as_bytes(v))
        }
        #[cfg(not(target_endian = "little"))]
        {
            let b: Vec<u8> = v.iter().flat_map(|p| p.to_le_bytes()).collect();
            s.serialize_bytes(&b)
        }
    }

    fn from_le(b: &[u8]) -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }

    struct V;
    impl<'de> Visitor<'de> for V {
        type Value = Vec<f32>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a byte string of little-endian f32 values")
        }
        fn visit_bytes<E: Error>(self, b: &[u8]) -> Result<Vec<f32>, E> {
            if !b.len().is_multiple_of(4) {
                return Err(E::invalid_length(b.len(), &"a multiple of 4 bytes"));
            }
            Ok(from_le(b))
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f32>, A::Error> {
            let mut bytes = Vec::new();
            while let Some(b) = seq.next_element::<u8>()? {
                bytes.push(b);
            }
            self.visit_bytes(&bytes)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
        d.deserialize_bytes(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(params: Vec<f32>) -> ActorWeights {
        let arch = ActorArch {
            layer_sizes: vec![22, 2, 7],
            activation: Activation::Relu,
            head: HeadKind::Deterministic,
        };
        ActorWeights::new(3, 30, arch, params)
    }

    #[test]
    fn paper_arch_has_75k_params() {
        assert_eq!(
            ActorArch::paper().check(),
            Ok(22 * 256 + 256 + 256 * 256 + 256 + 256 * 14 + 14)
        );
        assert_eq!(ActorArch::paper().param_count(), Some(75_278));
    }

    #[test]
    fn layer_offsets_follow_layout() {
        let l = ActorArch::paper().layers();
        assert_eq!(l.len(), 3);
        assert_eq!(
            l[0],
            LayerSlice {
                inputs: 22,
                outputs: 256,
                weight_offset: 0,
                bias_offset: 5632
            }
        );
        assert_eq!(l[1].weight_offset, 5632 + 256);
        assert_eq!(l[2].bias_offset + l[2].outputs, 75_278);
    }

    #[test]
    fn verify_accepts_good_and_names_each_fault() {
        let n = 22 * 2 + 2 + 2 * 7 + 7;
        let good = small((0..n).map(|i| i as f32 * 0.01).collect());
        assert_eq!(good.verify(), Ok(()));

        let mut bad = good.clone();
        bad.params[5] += 1.0;
        assert!(matches!(
            bad.verify(),
            Err(WeightsError::ChecksumMismatch { .. })
        ));

        let short = small(vec![0.0; n - 1]);
        assert_eq!(
            short.verify(),
            Err(WeightsError::ParamCount {
                layer_sizes: vec![22, 2, 7],
                expected: n,
                got: n - 1
            })
        );

        let mut p = vec![0.0; n];
        p[9] = f32::NAN;
        match small(p).verify() {
            Err(WeightsError::NonFinite { index: 9, value }) => assert!(value.is_nan()),
            other => panic!("{other:?}"),
        }

        let mut wrong_head = good.clone();
        wrong_head.arch.head = HeadKind::SquashedGaussian;
        assert!(matches!(
            wrong_head.verify(),
            Err(WeightsError::OutputWidth {
                expected: 14,
                got: 7,
                ..
            })
        ));
        let mut huge = good;
        huge.arch.layer_sizes = vec![22, u32::MAX, u32::MAX, u32::MAX, 7];
        assert!(huge.verify().is_err());
    }

    #[test]
    fn checksum_is_crc32_of_le_bytes() {
        let p = [1.0f32, -2.5, 3.25];
        let mut bytes = Vec::new();
        for x in p {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        assert_eq!(ActorWeights::compute_checksum(&p), crc32fast::hash(&bytes));
    }
}
