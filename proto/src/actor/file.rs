//! The actor weights file: safetensors, written by the server, read by the onboard daemon.
//!
//! # Tensors
//! Names follow tch's `VarStore` path convention for `nn::linear(p / "fc1",
//! …)`, so a server that builds its actor as
//! `fc1 → relu → fc2 → relu → head` under the store's root can save with
//! `VarStore::save("actor.safetensors")` and this reader accepts the file:
//!
//! | tensor        | shape          | dtype |
//! |---------------|----------------|-------|
//! | `fc1.weight`  | `[256, 22]`    | F32   |
//! | `fc1.bias`    | `[256]`        | F32   |
//! | `fc2.weight`  | `[256, 256]`   | F32   |
//! | `fc2.bias`    | `[256]`        | F32   |
//! | `head.weight` | `[14, 256]`    | F32   |
//! | `head.bias`   | `[14]`         | F32   |
//!
//! Weights are `[out, in]` row-major; the head's rows are the 7 means then
//! the 7 log-stds (7 rows only for a deterministic head). Hidden layers are
//! `fc1 … fcK` (any `K ≥ 0`, found by probing); other tensors in the file
//! (critics, `log_alpha`) are ignored. If the actor lives under a sub-path
//! of a larger store, read with [`read_safetensors_prefixed`] (`"actor."`).
//!
//! # Header metadata (`__metadata__`, all values strings)
//! See [`meta_keys`]. tch's `VarStore::save` writes **no** metadata: such a
//! file still reads (head kind inferred from `head.weight`'s rows) but has no
//! version, so whoever flies it must supply one.
//! [`write_safetensors`] always writes every key.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::{ActorError, HeadKind, params_crc32, validate_parts};
use crate::{ACT_DIM, OBS_DIM};

/// Prefix of the hidden layers: `fc1`, `fc2`, … (1-based).
pub const HIDDEN_TENSOR_PREFIX: &str = "fc";
/// Name of the output layer.
pub const HEAD_TENSOR: &str = "head";
/// Suffix of a layer's weight `[out, in]`.
pub const WEIGHT_SUFFIX: &str = ".weight";
/// Suffix of a layer's bias `[out]`.
pub const BIAS_SUFFIX: &str = ".bias";
/// Tensor names of the paper's actor (two hidden layers), in parameter order.
pub const TENSOR_NAMES: [&str; 6] = [
    "fc1.weight",
    "fc1.bias",
    "fc2.weight",
    "fc2.bias",
    "head.weight",
    "head.bias",
];
/// Value of [`meta_keys::FORMAT`].
pub const FORMAT_TAG: &str = "cg-sac-actor/1";

/// Keys of the safetensors header metadata. All values are strings; numbers
/// are decimal.
pub mod meta_keys {
    /// Format tag, [`super::FORMAT_TAG`]. Optional on read; if present must match.
    pub const FORMAT: &str = "format";
    /// Weights version (u64, strictly increasing per export). Required to
    /// build a policy without an explicit version.
    pub const VERSION: &str = "version";
    /// Learner gradient step at export (u64). Informational.
    pub const LEARNER_STEP: &str = "learner_step";
    /// `squashed_gaussian` or `deterministic` (`HeadKind::as_str`).
    pub const HEAD_KIND: &str = "head_kind";
    /// Observation size, must be 22.
    pub const OBS_DIM: &str = "obs_dim";
    /// Action size, must be 7.
    pub const ACT_DIM: &str = "act_dim";
    /// Hidden activation, must be `relu`.
    pub const ACTIVATION: &str = "activation";
    /// CRC32 (decimal u32) of the plain parameter layout's little-endian
    /// bytes (`params_crc32`); verified when present.
    pub const PARAMS_CRC32: &str = "params_crc32";
    /// World preset the actor was trained in (`shared::Preset::name`), optional: its
    /// observation and action frame are part of what the weights mean, so `onboard fly`
    /// flies that preset unless told otherwise.
    pub const PRESET: &str = "preset";
}

/// Header metadata the writer records beyond what the tensors imply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ActorMeta {
    /// Weights version.
    pub version: u64,
    /// Learner step at export.
    pub learner_step: u64,
    /// World preset of the training run, when known.
    pub preset: Option<shared::Preset>,
}

/// A decoded weights file, in the plain layout.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorFile {
    /// `[22, hidden…, out]`.
    pub layer_sizes: Vec<u32>,
    /// Head kind (from metadata, or inferred from the head's width).
    pub head: HeadKind,
    /// Plain layout: per layer, weight `[out, in]` then bias.
    pub params: Vec<f32>,
    /// `version` metadata, if the file has it.
    pub version: Option<u64>,
    /// `learner_step` metadata, if the file has it.
    pub learner_step: Option<u64>,
    /// `preset` metadata, if the file has it.
    pub preset: Option<shared::Preset>,
    /// CRC32 of `params` (computed; equal to the file's when it had one).
    pub params_crc32: u32,
}

/// Tensor names, in parameter order, for an actor with `num_layers` linear
/// layers (`num_layers - 1` hidden + head).
pub fn tensor_names(num_layers: usize) -> Vec<String> {
    let mut v = Vec::with_capacity(2 * num_layers);
    for layer in 0..num_layers {
        v.push(super::layer_tensor_name(layer, num_layers, false));
        v.push(super::layer_tensor_name(layer, num_layers, true));
    }
    v
}

/// Decodes an actor from safetensors bytes with the canonical names.
pub fn read_safetensors(bytes: &[u8]) -> Result<ActorFile, ActorError> {
    read_safetensors_prefixed(bytes, "")
}

/// Reads [`read_safetensors`] from a file.
pub fn read_safetensors_file(path: impl AsRef<Path>) -> Result<ActorFile, ActorError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| ActorError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_safetensors(&bytes)
}

/// A tensor's shape and its f32 values.
type TensorData = (Vec<usize>, Vec<f32>);

/// One linear layer as read from the file: name stem, weight, bias.
struct LayerTensors {
    base: String,
    weight: TensorData,
    bias: TensorData,
}

fn tensor_f32(st: &SafeTensors<'_>, name: &str) -> Result<Option<TensorData>, ActorError> {
    let view = match st.tensor(name) {
        Ok(v) => v,
        Err(safetensors::SafeTensorError::TensorNotFound(_)) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    if view.dtype() != Dtype::F32 {
        return Err(ActorError::WrongDtype {
            name: name.to_owned(),
            dtype: format!("{:?}", view.dtype()),
        });
    }
    // safetensors stores little-endian; the container validated the length.
    let data = view
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(Some((view.shape().to_vec(), data)))
}

fn parse_u64(meta: &HashMap<String, String>, key: &'static str) -> Result<Option<u64>, ActorError> {
    meta.get(key)
        .map(|v| {
            v.trim()
                .parse::<u64>()
                .map_err(|_| ActorError::BadMetadata {
                    key,
                    value: v.clone(),
                })
        })
        .transpose()
}

/// Decodes an actor whose tensors are named `{prefix}fc1.weight`, …
/// (`prefix` is e.g. `"actor."`, or `""`).
///
/// Validates the container, dtypes, every shape against its neighbours,
/// [`OBS_DIM`] and the head, finiteness (via [`validate_parts`]), the
/// metadata's dims/head/activation when present, and the checksum when
/// present.
pub fn read_safetensors_prefixed(bytes: &[u8], prefix: &str) -> Result<ActorFile, ActorError> {
    let (_, header) = SafeTensors::read_metadata(bytes)?;
    let meta = header.metadata().clone().unwrap_or_default();
    let st = SafeTensors::deserialize(bytes)?;

    // Collect layers: fc1..fcK (probed until absent) then head.
    let read_layer = |base: String, required: bool| -> Result<Option<LayerTensors>, ActorError> {
        let wname = format!("{base}{WEIGHT_SUFFIX}");
        let weight = match tensor_f32(&st, &wname)? {
            Some(w) => w,
            None if required => return Err(ActorError::MissingTensor { name: wname }),
            None => return Ok(None),
        };
        let bname = format!("{base}{BIAS_SUFFIX}");
        let bias = tensor_f32(&st, &bname)?.ok_or(ActorError::MissingTensor { name: bname })?;
        Ok(Some(LayerTensors { base, weight, bias }))
    };
    let mut layers: Vec<LayerTensors> = Vec::new();
    while let Some(l) = read_layer(
        format!("{prefix}{HIDDEN_TENSOR_PREFIX}{}", layers.len() + 1),
        false,
    )? {
        layers.push(l);
    }
    if let Some(head) = read_layer(format!("{prefix}{HEAD_TENSOR}"), true)? {
        layers.push(head);
    }

    // Shapes: weight [out, in] with in == previous out, bias [out].
    let mut layer_sizes: Vec<u32> = Vec::with_capacity(layers.len() + 1);
    let mut params = Vec::new();
    for (idx, l) in layers.iter().enumerate() {
        let LayerTensors {
            base,
            weight: (ws, w),
            bias: (bs, b),
        } = l;
        let [out, inp] = ws.as_slice() else {
            let prev = layer_sizes.last().map_or(OBS_DIM, |&p| p as usize);
            return Err(ActorError::TensorShape {
                tensor: format!("{base}{WEIGHT_SUFFIX}"),
                expected: vec![bs.first().copied().unwrap_or(0), prev],
                got: ws.clone(),
            });
        };
        let (out, inp) = (*out, *inp);
        match layer_sizes.last() {
            None if inp != OBS_DIM => {
                return Err(ActorError::ObsDimMismatch {
                    expected: OBS_DIM,
                    got: inp,
                });
            }
            Some(&prev) if prev as usize != inp => {
                return Err(ActorError::ShapeMismatch {
                    layer: idx,
                    expected: prev as usize,
                    got: inp,
                });
            }
            None => layer_sizes.push(inp as u32),
            Some(_) => {}
        }
        if bs.as_slice() != [out] {
            return Err(ActorError::TensorShape {
                tensor: format!("{base}{BIAS_SUFFIX}"),
                expected: vec![out],
                got: bs.clone(),
            });
        }
        let out32 = u32::try_from(out).map_err(|_| ActorError::TooLarge { layer: idx })?;
        layer_sizes.push(out32);
        params.extend_from_slice(w);
        params.extend_from_slice(b);
    }

    let out = *layer_sizes.last().unwrap_or(&0) as usize;
    let head = match meta.get(meta_keys::HEAD_KIND) {
        Some(v) => HeadKind::parse(v).ok_or_else(|| ActorError::BadMetadata {
            key: meta_keys::HEAD_KIND,
            value: v.clone(),
        })?,
        None => HeadKind::from_out_dim(out).ok_or(ActorError::HeadDimMismatch {
            head: HeadKind::SquashedGaussian,
            expected: HeadKind::SquashedGaussian.out_dim(),
            got: out,
        })?,
    };
    if let Some(v) = meta.get(meta_keys::FORMAT)
        && v != FORMAT_TAG
    {
        return Err(ActorError::BadMetadata {
            key: meta_keys::FORMAT,
            value: v.clone(),
        });
    }
    if let Some(v) = meta.get(meta_keys::ACTIVATION)
        && v != "relu"
    {
        return Err(ActorError::BadMetadata {
            key: meta_keys::ACTIVATION,
            value: v.clone(),
        });
    }
    for (key, want) in [(meta_keys::OBS_DIM, OBS_DIM), (meta_keys::ACT_DIM, ACT_DIM)] {
        if let Some(got) = parse_u64(&meta, key)?
            && got != want as u64
        {
            return Err(ActorError::BadMetadata {
                key,
                value: got.to_string(),
            });
        }
    }
    validate_parts(&layer_sizes, head, &params)?;
    let crc = params_crc32(&params);
    if let Some(v) = meta.get(meta_keys::PARAMS_CRC32) {
        let expected = v
            .trim()
            .parse::<u32>()
            .map_err(|_| ActorError::BadMetadata {
                key: meta_keys::PARAMS_CRC32,
                value: v.clone(),
            })?;
        if expected != crc {
            return Err(ActorError::ChecksumMismatch { expected, got: crc });
        }
    }
    Ok(ActorFile {
        layer_sizes,
        head,
        params,
        version: parse_u64(&meta, meta_keys::VERSION)?,
        learner_step: parse_u64(&meta, meta_keys::LEARNER_STEP)?,
        preset: meta
            .get(meta_keys::PRESET)
            .map(|v| {
                shared::Preset::parse(v).map_err(|_| ActorError::BadMetadata {
                    key: meta_keys::PRESET,
                    value: v.clone(),
                })
            })
            .transpose()?,
        params_crc32: crc,
    })
}

/// Encodes an actor (plain layout, validated with [`validate_parts`]) as
/// safetensors bytes with the canonical names and every [`meta_keys`] entry.
/// Pure Rust; the server may use it instead of `VarStore::save` to get the
/// metadata in.
pub fn write_safetensors(
    layer_sizes: &[u32],
    head: HeadKind,
    params: &[f32],
    meta: &ActorMeta,
) -> Result<Vec<u8>, ActorError> {
    validate_parts(layer_sizes, head, params)?;
    let num_layers = layer_sizes.len() - 1;
    let names = tensor_names(num_layers);
    // LE bytes per tensor, in parameter order.
    let mut blobs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::with_capacity(2 * num_layers);
    let mut off = 0;
    for (layer, pair) in layer_sizes.windows(2).enumerate() {
        let (inp, out) = (pair[0] as usize, pair[1] as usize);
        for (j, (shape, n)) in [(vec![out, inp], out * inp), (vec![out], out)]
            .into_iter()
            .enumerate()
        {
            let bytes = params[off..off + n]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            off += n;
            blobs.push((names[2 * layer + j].clone(), shape, bytes));
        }
    }
    let views = blobs
        .iter()
        .map(|(name, shape, bytes)| {
            TensorView::new(Dtype::F32, shape.clone(), bytes).map(|v| (name.as_str(), v))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut info: HashMap<String, String> = [
        (meta_keys::FORMAT, FORMAT_TAG.to_owned()),
        (meta_keys::VERSION, meta.version.to_string()),
        (meta_keys::LEARNER_STEP, meta.learner_step.to_string()),
        (meta_keys::HEAD_KIND, head.as_str().to_owned()),
        (meta_keys::OBS_DIM, OBS_DIM.to_string()),
        (meta_keys::ACT_DIM, ACT_DIM.to_string()),
        (meta_keys::ACTIVATION, "relu".to_owned()),
        (meta_keys::PARAMS_CRC32, params_crc32(params).to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    if let Some(p) = meta.preset {
        info.insert(meta_keys::PRESET.to_owned(), p.name().to_owned());
    }
    Ok(safetensors::tensor::serialize(views, Some(info))?)
}

/// [`write_safetensors`] to a file (written whole, then renamed into place so
/// a reader never sees a partial file).
pub fn write_safetensors_file(
    path: impl AsRef<Path>,
    layer_sizes: &[u32],
    head: HeadKind,
    params: &[f32],
    meta: &ActorMeta,
) -> Result<(), ActorError> {
    let path = path.as_ref();
    let bytes = write_safetensors(layer_sizes, head, params, meta)?;
    let io = |source| ActorError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::super::init_params as random_params;
    use super::super::{PAPER_LAYER_SIZES, RejectReason};
    use super::*;

    fn paper_file(version: u64) -> (Vec<f32>, Vec<u8>) {
        let p = random_params(&PAPER_LAYER_SIZES, 42);
        let bytes = write_safetensors(
            &PAPER_LAYER_SIZES,
            HeadKind::SquashedGaussian,
            &p,
            &ActorMeta {
                version,
                learner_step: 1234,
                preset: None,
            },
        )
        .unwrap();
        (p, bytes)
    }

    #[test]
    fn preset_metadata_round_trips_and_an_unknown_one_is_named() {
        let p = random_params(&PAPER_LAYER_SIZES, 42);
        let meta = ActorMeta {
            version: 3,
            learner_step: 0,
            preset: Some(shared::Preset::Guided),
        };
        let bytes =
            write_safetensors(&PAPER_LAYER_SIZES, HeadKind::SquashedGaussian, &p, &meta).unwrap();
        assert_eq!(
            read_safetensors(&bytes).unwrap().preset,
            Some(shared::Preset::Guided)
        );
        assert_eq!(read_safetensors(&paper_file(1).1).unwrap().preset, None);
        // same length, so the header stays valid: only the value is unknown
        let at = bytes.windows(8).position(|w| w == b"\"guided\"").unwrap();
        let mut bad = bytes.clone();
        bad[at + 1..at + 7].copy_from_slice(b"gaided");
        let err = read_safetensors(&bad).unwrap_err();
        assert!(
            matches!(&err, ActorError::BadMetadata { key: "preset", value } if value == "gaided"),
            "{err}"
        );
    }

    #[test]
    fn round_trip_with_metadata() {
        let (p, bytes) = paper_file(9);
        let f = read_safetensors(&bytes).unwrap();
        assert_eq!(f.layer_sizes, PAPER_LAYER_SIZES);
        assert_eq!(f.head, HeadKind::SquashedGaussian);
        assert_eq!(f.params, p);
        assert_eq!(f.version, Some(9));
        assert_eq!(f.learner_step, Some(1234));
        assert_eq!(f.params_crc32, params_crc32(&p));
    }

    #[test]
    fn names_match_the_constants() {
        let (_, bytes) = paper_file(1);
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let mut names = st.names();
        names.sort();
        let mut want = TENSOR_NAMES.to_vec();
        want.sort();
        assert_eq!(names, want);
        assert_eq!(tensor_names(3), TENSOR_NAMES);
        assert_eq!(st.tensor("fc1.weight").unwrap().shape(), [256, 22]);
        assert_eq!(st.tensor("head.weight").unwrap().shape(), [14, 256]);
    }

    /// What tch's `VarStore::save("….safetensors")` produces: the same
    /// tensors, in arbitrary order, no metadata, possibly with extra tensors.
    fn tch_like(prefix: &str, p: &[f32], extra: bool) -> Vec<u8> {
        let sizes = PAPER_LAYER_SIZES;
        let mut blobs = Vec::new();
        let mut off = 0;
        for (layer, pair) in sizes.windows(2).enumerate() {
            let (i, o) = (pair[0] as usize, pair[1] as usize);
            let names = tensor_names(3);
            for (j, (shape, n)) in [(vec![o, i], o * i), (vec![o], o)].into_iter().enumerate() {
                let bytes: Vec<u8> = p[off..off + n]
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect();
                off += n;
                blobs.push((format!("{prefix}{}", names[2 * layer + j]), shape, bytes));
            }
        }
        if extra {
            blobs.push(("log_alpha".into(), vec![1], 0.5f32.to_le_bytes().to_vec()));
        }
        blobs.reverse();
        let views: Vec<_> = blobs
            .iter()
            .map(|(n, s, b)| {
                (
                    n.clone(),
                    TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
                )
            })
            .collect();
        safetensors::tensor::serialize(views, None).unwrap()
    }

    #[test]
    fn reads_metadata_less_file_like_tch_writes() {
        let p = random_params(&PAPER_LAYER_SIZES, 5);
        let bytes = tch_like("", &p, true);
        let f = read_safetensors(&bytes).unwrap();
        assert_eq!(f.head, HeadKind::SquashedGaussian);
        assert_eq!(f.params, p);
        assert_eq!(f.version, None);
        let bytes = tch_like("actor.", &p, false);
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::MissingTensor { .. })
        ));
        assert_eq!(
            read_safetensors_prefixed(&bytes, "actor.").unwrap().params,
            p
        );
    }

    #[test]
    fn rejects_bad_files() {
        let (mut p, bytes) = paper_file(3);
        // Truncated container.
        let e = read_safetensors(&bytes[..bytes.len() - 4]).unwrap_err();
        assert!(matches!(e, ActorError::Safetensors(_)));
        assert_eq!(e.reject_reason(), RejectReason::BadShape);
        // Corrupt one weight byte: checksum mismatch.
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 100] ^= 0x01;
        let e = read_safetensors(&bad).unwrap_err();
        assert!(matches!(e, ActorError::ChecksumMismatch { .. }), "{e}");
        assert_eq!(e.reject_reason(), RejectReason::BadChecksum);
        // NaN without checksum (tch-like file).
        p[256 * 22 + 3] = f32::NAN; // fc1.bias[3]
        let e = read_safetensors(&tch_like("", &p, false)).unwrap_err();
        assert!(
            matches!(e, ActorError::NonFinite { ref tensor, index: 3, .. } if tensor == "fc1.bias"),
            "{e}"
        );
        // Writer refuses NaN too.
        assert!(
            write_safetensors(
                &PAPER_LAYER_SIZES,
                HeadKind::SquashedGaussian,
                &p,
                &ActorMeta::default()
            )
            .is_err()
        );
    }

    #[test]
    fn rejects_wrong_shapes() {
        // fc2 takes 128 inputs but fc1 emits 256.
        let mk = |shapes: &[(&str, Vec<usize>)], dtype: Dtype| {
            let blobs: Vec<(String, Vec<usize>, Vec<u8>)> = shapes
                .iter()
                .map(|(n, s)| {
                    let len: usize = s.iter().product();
                    (
                        n.to_string(),
                        s.clone(),
                        vec![0u8; len * dtype.bitsize() / 8],
                    )
                })
                .collect();
            let views: Vec<_> = blobs
                .iter()
                .map(|(n, s, b)| (n.clone(), TensorView::new(dtype, s.clone(), b).unwrap()))
                .collect();
            safetensors::tensor::serialize(views, None).unwrap()
        };
        let bytes = mk(
            &[
                ("fc1.weight", vec![256, 22]),
                ("fc1.bias", vec![256]),
                ("fc2.weight", vec![256, 128]),
                ("fc2.bias", vec![256]),
                ("head.weight", vec![14, 256]),
                ("head.bias", vec![14]),
            ],
            Dtype::F32,
        );
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::ShapeMismatch {
                layer: 1,
                expected: 256,
                got: 128
            })
        ));
        let bytes = mk(
            &[
                ("fc1.weight", vec![64, 21]),
                ("fc1.bias", vec![64]),
                ("head.weight", vec![14, 64]),
                ("head.bias", vec![14]),
            ],
            Dtype::F32,
        );
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::ObsDimMismatch { got: 21, .. })
        ));
        let bytes = mk(
            &[
                ("fc1.weight", vec![64, 22]),
                ("fc1.bias", vec![64]),
                ("head.weight", vec![12, 64]),
                ("head.bias", vec![12]),
            ],
            Dtype::F32,
        );
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::HeadDimMismatch { got: 12, .. })
        ));
        let bytes = mk(
            &[("head.weight", vec![14, 22]), ("head.bias", vec![14])],
            Dtype::F16,
        );
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::WrongDtype { .. })
        ));
        let bytes = mk(
            &[("fc1.weight", vec![64, 22]), ("head.bias", vec![14])],
            Dtype::F32,
        );
        assert!(matches!(
            read_safetensors(&bytes),
            Err(ActorError::MissingTensor { ref name }) if name == "fc1.bias"
        ));
    }

    #[test]
    fn file_round_trip() {
        let dir = std::env::temp_dir().join(format!("proto-actor-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("actor.safetensors");
        let p = random_params(&[22, 32, 7], 8);
        write_safetensors_file(
            &path,
            &[22, 32, 7],
            HeadKind::Deterministic,
            &p,
            &ActorMeta {
                version: 4,
                learner_step: 10,
                preset: None,
            },
        )
        .unwrap();
        let f = read_safetensors_file(&path).unwrap();
        assert_eq!(f.head, HeadKind::Deterministic);
        assert_eq!((f.version, f.params), (Some(4), p));
        assert!(matches!(
            read_safetensors_file(dir.join("missing.safetensors")),
            Err(ActorError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
