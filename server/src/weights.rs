//! The one place where the learner's actor becomes plain parameters: from its `VarStore`
//! (by the actor file's tensor names, `proto::actor`) to [`ActorParams`], to the wire message
//! `proto::weights::ActorWeights`, and to the safetensors file `onboard fly --weights` reads
//! (written by `proto::actor::write_safetensors_file`, so both sides share one format).

use std::path::Path;

use tch::Device;
use tch::nn::VarStore;

use crate::learner::ActorParams;

/// Export failures.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The actor's VarStore lacks a tensor the onboard format needs.
    #[error("actor VarStore has no tensor {0:?}")]
    MissingTensor(String),
    /// A tensor has an unexpected shape.
    #[error("actor tensor {name:?} has shape {got:?}, expected {expected:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// Its shape.
        got: Vec<i64>,
        /// The shape the layer sizes imply.
        expected: Vec<i64>,
    },
    /// libtorch failed copying to the host.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// The actor-file writer (`proto::actor`) refused the parameters or could not write.
    #[error("writing the actor file: {0}")]
    ActorFile(#[from] proto::actor::ActorError),
}

/// Reads the actor from its VarStore in the plain layout: for each layer (names
/// `proto::actor::tensor_names`), weight `[out, in]` row-major, then bias.
pub fn actor_params_from_varstore(
    vs: &VarStore,
    layer_sizes: &[u32],
    head: proto::actor::HeadKind,
) -> Result<ActorParams, WeightsError> {
    let vars = vs.variables();
    let names = proto::actor::tensor_names(layer_sizes.len().saturating_sub(1));
    let mut params = Vec::new();
    for (i, pair) in layer_sizes.windows(2).enumerate() {
        let (inp, out) = (pair[0] as i64, pair[1] as i64);
        for (name, shape) in [
            (&names[2 * i], vec![out, inp]),
            (&names[2 * i + 1], vec![out]),
        ] {
            let t = vars
                .get(name.as_str())
                .ok_or_else(|| WeightsError::MissingTensor(name.clone()))?;
            if t.size() != shape {
                return Err(WeightsError::Shape {
                    name: name.clone(),
                    got: t.size(),
                    expected: shape,
                });
            }
            let host = t.detach().to_device(Device::Cpu).contiguous().reshape([-1]);
            params.extend(Vec::<f32>::try_from(&host)?);
        }
    }
    Ok(ActorParams {
        layer_sizes: layer_sizes.to_vec(),
        head,
        params,
    })
}

/// The wire message for publishing `p` as weights `version` after `learner_step` updates.
pub fn to_actor_weights(
    p: &ActorParams,
    version: u64,
    learner_step: u64,
) -> proto::weights::ActorWeights {
    let head = match p.head {
        proto::actor::HeadKind::SquashedGaussian => proto::weights::HeadKind::SquashedGaussian,
        proto::actor::HeadKind::Deterministic => proto::weights::HeadKind::Deterministic,
    };
    let arch = proto::weights::ActorArch {
        layer_sizes: p.layer_sizes.clone(),
        activation: proto::weights::Activation::Relu,
        head,
    };
    proto::weights::ActorWeights::new(version, learner_step, arch, p.params.clone())
}

/// Writes `p` as the onboard safetensors file (atomically: temporary file, then rename).
pub fn export_safetensors(
    path: &Path,
    p: &ActorParams,
    version: u64,
    learner_step: u64,
    preset: Option<shared::Preset>,
) -> Result<(), WeightsError> {
    let meta = proto::actor::ActorMeta {
        version,
        learner_step,
        preset,
    };
    proto::actor::write_safetensors_file(path, &p.layer_sizes, p.head, &p.params, &meta)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::LearnerConfig;
    use crate::learner::{Learner, Sac};
    use crate::rng::Rng;
    use tch::Tensor;

    #[test]
    fn exported_file_flies_the_same_mean_action() {
        let sac = Sac::new(&LearnerConfig::default(), Device::Cpu);
        let p = sac.actor_params().unwrap();
        assert_eq!(p.layer_sizes, proto::actor::PAPER_LAYER_SIZES);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("actor.safetensors");
        export_safetensors(&path, &p, 7, 123, Some(shared::Preset::Guided)).unwrap();
        let mut policy = onboard::policy::ActorPolicy::from_safetensors_file(&path).unwrap();
        assert_eq!(policy.version(), 7);

        let mut rng = Rng::new(42);
        let mut obs = vec![0.0f32; 16 * 22];
        rng.fill_normal(&mut obs);
        let want = sac
            .actor()
            .mean_action(&Tensor::from_slice(&obs).view([16, 22]));
        let want = Vec::<f32>::try_from(&want.reshape([-1])).unwrap();
        for (i, o) in obs.chunks(22).enumerate() {
            let got = policy.mean_action(o.try_into().unwrap());
            for j in 0..7 {
                let d = (got[j] - want[i * 7 + j]).abs();
                assert!(
                    d < 1e-5,
                    "obs {i} dim {j}: {} vs {}",
                    got[j],
                    want[i * 7 + j]
                );
            }
        }
    }

    #[test]
    fn varstore_path_equals_flat_buffer_and_wire_message_checks() {
        let sac = Sac::new(&LearnerConfig::default(), Device::Cpu);
        let p = sac.actor_params().unwrap();
        let flat = sac.actor().params_vec().unwrap();
        assert_eq!(p.params, flat);
        let w = to_actor_weights(&p, 3, 9);
        assert_eq!(w.arch, proto::weights::ActorArch::paper());
        w.verify().unwrap();
        assert_eq!((w.version, w.learner_step), (3, 9));
    }

    #[test]
    fn missing_tensor_is_named() {
        let vs = VarStore::new(Device::Cpu);
        let err = actor_params_from_varstore(
            &vs,
            &proto::actor::PAPER_LAYER_SIZES,
            proto::actor::HeadKind::SquashedGaussian,
        )
        .unwrap_err();
        assert!(err.to_string().contains("fc1.weight"), "{err}");
    }
}
