//! Checkpoints: everything to continue a run exactly — networks, targets, Adam moments, α,
//! counters, RNG states, curriculum position — and optionally the replay contents.
//!
//! A checkpoint is a directory with
//! * `learner.safetensors`: the learner's tensors (`learner/<name>`) and, in the header
//!   metadata under `checkpoint`, the JSON [`CheckpointMeta`] (scalars, counters, config);
//! * `replay-<inserted>.safetensors` (optional): `rows [len, ROW]` f32 and `versions [len]`
//!   u64, with `capacity`, `next`, `inserted` in the metadata.
//!
//! Every file is written to `<name>.tmp`, synced, then renamed into place (atomic on POSIX),
//! and the directory is synced. The replay file is written first and is named by its insert
//! count; `learner.safetensors` names the replay file it belongs to, so the learner file is
//! the commit point: a crash between the two leaves the previous, consistent pair. Replay
//! files no longer named are removed after the commit.

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::config::LearnerConfig;
use crate::learner::LearnerState;
use crate::replay::{ROW, ReplayState};

/// The learner file's name inside a checkpoint directory.
pub const LEARNER_FILE: &str = "learner.safetensors";
/// Value of the `format` field of [`CheckpointMeta`].
pub const FORMAT: &str = "cg-sac-checkpoint/1";
const META_KEY: &str = "checkpoint";
const TENSOR_PREFIX: &str = "learner/";

/// Checkpoint failures; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading, writing or renaming failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a checkpoint this version can read.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Training progress kept by the loop (the curriculum position is `episodes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Progress {
    /// Episodes finished (the curriculum index e of the next one).
    pub episodes: u64,
    /// Transitions received.
    pub env_steps: u64,
}

/// The scalars of a checkpoint, stored as JSON in the learner file's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`FORMAT`].
    pub format: String,
    /// `Learner::name` of the learner that wrote it.
    pub learner: String,
    /// The learner's own scalars (`LearnerState::meta`).
    pub learner_meta: serde_json::Value,
    /// Episodes and steps.
    pub progress: Progress,
    /// Last published weights version.
    pub weights_version: u64,
    /// Update count at the last publication.
    pub last_published_update: u64,
    /// State of the replay-sampling generator.
    pub sample_rng: u64,
    /// Rate limiter `(inserts, samples)`.
    pub limiter: (u64, u64),
    /// Rate limiter minimum size (the warm-up, possibly moved by `rebase_warmup`).
    #[serde(default)]
    pub limiter_min_size: Option<u64>,
    /// The replay file of this checkpoint, if it has one.
    pub replay_file: Option<String>,
    /// The learner configuration of the run.
    pub config: LearnerConfig,
    /// The run's identity (absent in checkpoints written before it existed).
    #[serde(default)]
    pub run: Option<proto::RunIdentity>,
    /// Free-form state of the training loop (task ids, curriculum schedule, …).
    pub extra: serde_json::Value,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_owned(),
        source,
    }
}

fn format_err(path: &Path, reason: impl Into<String>) -> CheckpointError {
    CheckpointError::Format {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Writes safetensors `tensors` + `meta` to `path` atomically (tmp, fsync, rename).
fn write_file(
    path: &Path,
    tensors: &[(String, Dtype, Vec<usize>, Vec<u8>)],
    meta: HashMap<String, String>,
) -> Result<(), CheckpointError> {
    let views = tensors
        .iter()
        .map(|(name, dtype, shape, bytes)| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|v| (name.as_str(), v))
                .map_err(|e| format_err(path, format!("tensor {name}: {e}")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    safetensors::tensor::serialize_to_file(views, Some(meta), &tmp)
        .map_err(|e| format_err(&tmp, e.to_string()))?;
    fs::File::open(&tmp)
        .and_then(|f| f.sync_all())
        .map_err(io(&tmp))?;
    fs::rename(&tmp, path).map_err(io(path))?;
    Ok(())
}

fn sync_dir(dir: &Path) -> Result<(), CheckpointError> {
    fs::File::open(dir)
        .and_then(|f| f.sync_all())
        .map_err(io(dir))
}

/// Writes a checkpoint into `dir` (created if needed).
pub fn save(
    dir: &Path,
    meta: &CheckpointMeta,
    learner: &LearnerState,
    replay: Option<&ReplayState>,
) -> Result<(), CheckpointError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let mut meta = meta.clone();
    meta.format = FORMAT.to_owned();
    meta.replay_file = None;
    if let Some(r) = replay {
        let name = format!("replay-{}.safetensors", r.inserted);
        let path = dir.join(&name);
        let len = r.versions.len();
        let tensors = vec![
            (
                "rows".to_owned(),
                Dtype::F32,
                vec![len, ROW],
                f32_bytes(&r.rows),
            ),
            (
                "versions".to_owned(),
                Dtype::U64,
                vec![len],
                r.versions.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
        ];
        let info = [
            ("capacity", r.capacity as u64),
            ("next", r.next as u64),
            ("inserted", r.inserted),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v.to_string()))
        .collect();
        write_file(&path, &tensors, info)?;
        meta.replay_file = Some(name);
    }

    let mut tensors = Vec::with_capacity(learner.tensors.len());
    for (name, t) in &learner.tensors {
        let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
        let host = t
            .to_device(tch::Device::Cpu)
            .to_kind(Kind::Float)
            .contiguous()
            .reshape([-1]);
        let v = Vec::<f32>::try_from(&host)
            .map_err(|e| format_err(&dir.join(LEARNER_FILE), format!("tensor {name}: {e}")))?;
        tensors.push((
            format!("{TENSOR_PREFIX}{name}"),
            Dtype::F32,
            shape,
            f32_bytes(&v),
        ));
    }
    meta.learner_meta = learner.meta.clone();
    let json = serde_json::to_string(&meta)
        .map_err(|e| format_err(&dir.join(LEARNER_FILE), format!("encoding metadata: {e}")))?;
    write_file(
        &dir.join(LEARNER_FILE),
        &tensors,
        HashMap::from([(META_KEY.to_owned(), json)]),
    )?;
    sync_dir(dir)?;

    // The commit is done: drop replay files this checkpoint does not name.
    if let Ok(entries) = fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let stale = name.starts_with("replay-")
                && name.ends_with(".safetensors")
                && meta.replay_file.as_deref() != Some(name.as_str());
            if stale {
                let _ = fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}

fn read(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    fs::read(path).map_err(io(path))
}

fn metadata(path: &Path, bytes: &[u8]) -> Result<HashMap<String, String>, CheckpointError> {
    let (_, m) = SafeTensors::read_metadata(bytes).map_err(|e| format_err(path, e.to_string()))?;
    m.metadata()
        .clone()
        .ok_or_else(|| format_err(path, "no header metadata (not a checkpoint file)"))
}

fn le_chunks<const N: usize>(data: &[u8]) -> impl Iterator<Item = [u8; N]> + '_ {
    data.chunks_exact(N).map(|c| {
        let mut a = [0u8; N];
        a.copy_from_slice(c);
        a
    })
}

/// Reads a checkpoint written by [`save`]: the scalars, the learner state, and (when
/// `with_replay` and the checkpoint has them) the replay contents.
pub fn load(
    dir: &Path,
    with_replay: bool,
) -> Result<(CheckpointMeta, LearnerState, Option<ReplayState>), CheckpointError> {
    let path = dir.join(LEARNER_FILE);
    let bytes = read(&path)?;
    let info = metadata(&path, &bytes)?;
    let json = info
        .get(META_KEY)
        .ok_or_else(|| format_err(&path, format!("header metadata has no {META_KEY:?} key")))?;
    let meta: CheckpointMeta = serde_json::from_str(json)
        .map_err(|e| format_err(&path, format!("checkpoint metadata: {e}")))?;
    if meta.format != FORMAT {
        return Err(format_err(
            &path,
            format!("format {:?}, this server reads {FORMAT:?}", meta.format),
        ));
    }
    let st = SafeTensors::deserialize(&bytes).map_err(|e| format_err(&path, e.to_string()))?;
    let mut tensors = BTreeMap::new();
    for (name, view) in st.iter() {
        let Some(short) = name.strip_prefix(TENSOR_PREFIX) else {
            continue;
        };
        if view.dtype() != Dtype::F32 {
            return Err(format_err(
                &path,
                format!("tensor {name} is {:?}, expected F32", view.dtype()),
            ));
        }
        let v: Vec<f32> = le_chunks::<4>(view.data())
            .map(f32::from_le_bytes)
            .collect();
        let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
        tensors.insert(
            short.to_owned(),
            Tensor::from_slice(&v).view(shape.as_slice()),
        );
    }
    let learner = LearnerState {
        tensors,
        meta: meta.learner_meta.clone(),
    };

    let replay = match &meta.replay_file {
        Some(_) if !with_replay => None,
        None => None,
        Some(name) => {
            if name.contains('/') || name.contains("..") {
                return Err(format_err(&path, format!("bad replay file name {name:?}")));
            }
            Some(load_replay(&dir.join(name))?)
        }
    };
    Ok((meta, learner, replay))
}

fn load_replay(path: &Path) -> Result<ReplayState, CheckpointError> {
    let bytes = read(path)?;
    let info = metadata(path, &bytes)?;
    let num = |k: &str| -> Result<u64, CheckpointError> {
        info.get(k)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format_err(path, format!("metadata {k:?} missing or not a number")))
    };
    let (capacity, next, inserted) = (num("capacity")?, num("next")?, num("inserted")?);
    let st = SafeTensors::deserialize(&bytes).map_err(|e| format_err(path, e.to_string()))?;
    let rows = st
        .tensor("rows")
        .map_err(|e| format_err(path, format!("tensor rows: {e}")))?;
    let versions = st
        .tensor("versions")
        .map_err(|e| format_err(path, format!("tensor versions: {e}")))?;
    if rows.dtype() != Dtype::F32 || versions.dtype() != Dtype::U64 {
        return Err(format_err(path, "rows must be F32 and versions U64"));
    }
    Ok(ReplayState {
        capacity: capacity as usize,
        rows: le_chunks::<4>(rows.data())
            .map(f32::from_le_bytes)
            .collect(),
        versions: le_chunks::<8>(versions.data())
            .map(u64::from_le_bytes)
            .collect(),
        next: next as usize,
        inserted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> CheckpointMeta {
        CheckpointMeta {
            format: String::new(),
            learner: "sac".into(),
            learner_meta: serde_json::json!({"x": 1}),
            progress: Progress {
                episodes: 3,
                env_steps: 40,
            },
            weights_version: 2,
            last_published_update: 10,
            sample_rng: 77,
            limiter: (40, 512),
            limiter_min_size: Some(20),
            replay_file: None,
            config: LearnerConfig::default(),
            run: None,
            extra: serde_json::Value::Null,
        }
    }

    #[test]
    fn round_trip_with_replay_and_stale_file_removal() {
        let dir = tempfile::tempdir().unwrap();
        let mut st = LearnerState::default();
        st.tensors.insert(
            "w".into(),
            Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0]).view([2, 2]),
        );
        st.meta = serde_json::json!({"log_alpha": -1.5});
        let mut replay = ReplayState {
            capacity: 4,
            rows: (0..2 * ROW).map(|i| i as f32).collect(),
            versions: vec![5, 6],
            next: 2,
            inserted: 2,
        };
        save(dir.path(), &meta(), &st, Some(&replay)).unwrap();
        replay.inserted = 3;
        save(dir.path(), &meta(), &st, Some(&replay)).unwrap();
        assert!(!dir.path().join("replay-2.safetensors").exists());
        let (m, l, r) = load(dir.path(), true).unwrap();
        assert_eq!(m.progress, meta().progress);
        assert_eq!(m.replay_file.as_deref(), Some("replay-3.safetensors"));
        assert_eq!(l.meta, st.meta);
        assert_eq!(
            Vec::<f32>::try_from(&l.tensors["w"].reshape([-1])).unwrap(),
            [1.0, 2.0, 3.0, 4.0]
        );
        assert_eq!(l.tensors["w"].size(), [2, 2]);
        assert_eq!(r.unwrap(), replay);
        assert!(
            fs::read_dir(dir.path()).unwrap().all(|e| !e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".tmp"))
        );
    }

    #[test]
    fn bad_directories_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let err = load(dir.path(), true).unwrap_err().to_string();
        assert!(err.contains(LEARNER_FILE), "{err}");
        fs::write(dir.path().join(LEARNER_FILE), b"garbage").unwrap();
        let err = load(dir.path(), true).unwrap_err().to_string();
        assert!(err.contains(LEARNER_FILE), "{err}");
        // A valid file that names a missing replay file.
        let mut m = meta();
        m.format = FORMAT.into();
        m.replay_file = Some("replay-9.safetensors".into());
        let json = serde_json::to_string(&m).unwrap();
        write_file(
            &dir.path().join(LEARNER_FILE),
            &[],
            HashMap::from([(META_KEY.to_owned(), json)]),
        )
        .unwrap();
        let err = load(dir.path(), true).unwrap_err().to_string();
        assert!(err.contains("replay-9.safetensors"), "{err}");
    }
}
