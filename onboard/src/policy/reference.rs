//! Straightforward f64 forward pass over the plain layout — the oracle every
//! kernel is tested against (and a cross-check for the server's exporter).

use proto::actor::{ActorError, HeadKind, validate_parts};

/// Forward pass in f64 directly on the plain `[out, in]` layout; returns the
/// raw head outputs (pre-tanh means, then raw log-stds for a
/// squashed-Gaussian head). Allocates; not for the control path.
pub fn reference_forward_f64(
    layer_sizes: &[u32],
    params: &[f32],
    obs: &[f32],
) -> Result<Vec<f64>, ActorError> {
    let head = layer_sizes
        .last()
        .and_then(|&o| HeadKind::from_out_dim(o as usize))
        .unwrap_or(HeadKind::SquashedGaussian);
    validate_parts(layer_sizes, head, params)?;
    let mut x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
    let mut off = 0;
    let n = layer_sizes.len() - 1;
    for (k, pair) in layer_sizes.windows(2).enumerate() {
        let (inp, out) = (pair[0] as usize, pair[1] as usize);
        let w = &params[off..off + out * inp];
        off += out * inp;
        let b = &params[off..off + out];
        off += out;
        let mut y = vec![0.0f64; out];
        for o in 0..out {
            let mut s = b[o] as f64;
            for i in 0..inp {
                s += w[o * inp + i] as f64 * x[i];
            }
            y[o] = if k + 1 < n { s.max(0.0) } else { s };
        }
        x = y;
    }
    Ok(x)
}
