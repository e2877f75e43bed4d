//! Adam (Kingma & Ba 2015, arXiv:1412.6980), written out on flat tensors so that its moments
//! are plain tensors a checkpoint can hold, and one step is five operations per network.
//!
//! Same update as `torch.optim.Adam` (no weight decay, no AMSGrad):
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `θ ← θ − (η / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`.

use serde::{Deserialize, Serialize};
use tch::Tensor;

/// β₁ (PyTorch's default).
pub const BETA1: f64 = 0.9;
/// β₂ (PyTorch's default).
pub const BETA2: f64 = 0.999;
/// ε (PyTorch's default).
pub const EPS: f64 = 1e-8;

/// Adam state for one flat parameter tensor.
#[derive(Debug)]
pub struct Adam {
    /// First moment, same shape as the parameters.
    pub m: Tensor,
    /// Second moment.
    pub v: Tensor,
    /// Steps taken.
    pub t: u64,
    /// Learning rate η.
    pub lr: f64,
}

impl Adam {
    /// Zero moments shaped like `params`.
    pub fn new(params: &Tensor, lr: f64) -> Self {
        Self {
            m: params.zeros_like(),
            v: params.zeros_like(),
            t: 0,
            lr,
        }
    }

    /// One step on `params` (modified in place) with gradient `grad`.
    pub fn step(&mut self, params: &mut Tensor, grad: &Tensor) {
        self.t += 1;
        let bc1 = 1.0 - BETA1.powi(self.t.min(i32::MAX as u64) as i32);
        let bc2 = 1.0 - BETA2.powi(self.t.min(i32::MAX as u64) as i32);
        tch::no_grad(|| {
            let _ = self.m.lerp_(grad, 1.0 - BETA1);
            let _ = self.v.lerp_(&grad.square(), 1.0 - BETA2);
            // θ += m / d with d = −(√v/√bc2 + ε)·bc1/η, i.e. θ −= (η/bc1)·m/(√v/√bc2 + ε).
            let mut d = self.v.sqrt();
            let _ = d
                .g_div_scalar_(bc2.sqrt())
                .g_add_scalar_(EPS)
                .g_mul_scalar_(-bc1 / self.lr);
            let _ = params.addcdiv_(&self.m, &d);
        });
    }
}

/// Adam on one f64 scalar (the temperature's log α); its state is three numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScalarAdam {
    /// First moment.
    pub m: f64,
    /// Second moment.
    pub v: f64,
    /// Steps taken.
    pub t: u64,
    /// Learning rate η.
    pub lr: f64,
}

impl ScalarAdam {
    /// Zero moments.
    pub fn new(lr: f64) -> Self {
        Self {
            m: 0.0,
            v: 0.0,
            t: 0,
            lr,
        }
    }

    /// Returns `x` after one step with gradient `g`.
    pub fn step(&mut self, x: f64, g: f64) -> f64 {
        self.t += 1;
        let t = self.t.min(i32::MAX as u64) as i32;
        self.m = BETA1 * self.m + (1.0 - BETA1) * g;
        self.v = BETA2 * self.v + (1.0 - BETA2) * g * g;
        let denom = (self.v.sqrt() / (1.0 - BETA2.powi(t)).sqrt()) + EPS;
        x - self.lr / (1.0 - BETA1.powi(t)) * self.m / denom
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_moves_by_lr_times_sign() {
        // Step 1: m = 0.1g, v = 0.001g², m̂ = g, v̂ = g² → Δ = −η g/(|g| + ε) ≈ −η sign(g).
        let mut p = Tensor::from_slice(&[1.0f32, -2.0]);
        let g = Tensor::from_slice(&[0.5f32, -4.0]);
        let mut opt = Adam::new(&p, 0.1);
        opt.step(&mut p, &g);
        let v = Vec::<f32>::try_from(&p).unwrap();
        assert!(
            (v[0] - 0.9).abs() < 1e-6 && (v[1] + 1.9).abs() < 1e-6,
            "{v:?}"
        );
        let mut s = ScalarAdam::new(0.1);
        assert!((s.step(1.0, 0.5) - 0.9).abs() < 1e-7);
    }

    #[test]
    fn second_step_matches_hand_values() {
        // g₁ = 1, g₂ = 0 (η = 1): m = 0.09, v = 0.000999; bc1 = 0.19, bc2 = 0.001999;
        // m̂ = 0.473684, √v̂ = √(0.000999/0.001999) = 0.706930 → Δ₂ = −0.670054.
        let mut s = ScalarAdam::new(1.0);
        let x = s.step(0.0, 1.0);
        let x2 = s.step(x, 0.0);
        assert!((x2 - x + 0.670_054).abs() < 1e-5, "{}", x2 - x);
        let mut p = Tensor::from_slice(&[0.0f32]);
        let mut opt = Adam::new(&p, 1.0);
        opt.step(&mut p, &Tensor::from_slice(&[1.0f32]));
        opt.step(&mut p, &Tensor::from_slice(&[0.0f32]));
        let v = Vec::<f32>::try_from(&p).unwrap()[0] as f64;
        assert!((v - x2).abs() < 1e-5, "{v} vs {x2}");
    }
}
