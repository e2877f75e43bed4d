//! Dense-layer kernels and the packed weight layout they share.
//!
//! # Layout
//! A layer `y = W x + b` (`W` is `[out, in]`) is stored **transposed and
//! panelled**: the outputs are split into panels of up to
//! [`PANEL_BLOCKS`]` × `[`LANES`]` = 64` lanes, and each panel stores, for
//! every input `i`, the 64 weights `W[o, i]` of its outputs contiguously
//! (`[panel][in][lanes]`). The inner loop is then a broadcast of `x[i]`
//! multiplied into 4–16 vector accumulators that stay in registers for the
//! whole panel (a register tile), streaming the weights strictly
//! sequentially. Outputs are padded with zero weights and bias to a multiple
//! of 16 lanes; padding stays zero through ReLU and is never read as input
//! (each layer reads only its first `in_dim` inputs). Blocks are 64-byte
//! aligned so every vector load is aligned.
//!
//! Narrow panels (the 14-wide head) would serialise on one accumulator's FMA
//! latency; the SIMD kernels split the input range into `S` interleaved
//! partial sums there (always ~8 independent accumulator chains), then add.
//!
//! # Safety model
//! [`PackedLayer`]'s fields are private and only [`PackedLayer::pack`] builds
//! one, so `weights.len() == in_dim · blocks` and `bias.len() == blocks`
//! always hold. The SIMD kernels additionally check `x.len() >= in_dim` and
//! `y.len() >= blocks` once per layer and then use unchecked pointer
//! arithmetic inside those bounds. The `unsafe` target-feature functions are
//! only reached through [`run_layer`] with a [`KernelKind`] that passed
//! [`KernelKind::is_supported`] (enforced by `ActorPolicy`'s private field).

use std::fmt;

/// f32 lanes per block (one AVX-512 register, one cache line).
pub(crate) const LANES: usize = 16;
/// Blocks per output panel (64 outputs).
pub(crate) const PANEL_BLOCKS: usize = 4;

/// 16 f32 lanes, 64-byte aligned.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Block(pub(crate) [f32; LANES]);

const _: () = assert!(std::mem::size_of::<Block>() == 4 * LANES);
const _: () = assert!(std::mem::align_of::<Block>() == 64);

impl Block {
    pub(crate) const ZERO: Block = Block([0.0; LANES]);
}

/// Views blocks as their f32 lanes.
#[inline(always)]
pub(crate) fn as_f32(b: &[Block]) -> &[f32] {
    // SAFETY: `Block` is `repr(C)` around `[f32; LANES]` with no padding
    // (size asserted above), so `len` blocks are `len * LANES` contiguous,
    // initialised, suitably aligned f32 values borrowed for the same lifetime.
    unsafe { std::slice::from_raw_parts(b.as_ptr().cast::<f32>(), b.len() * LANES) }
}

/// One dense layer in the panelled, transposed layout (module docs).
#[derive(Clone, Debug)]
pub(crate) struct PackedLayer {
    in_dim: usize,
    blocks: usize,
    weights: Box<[Block]>,
    bias: Box<[Block]>,
}

impl PackedLayer {
    /// Packs `w` (`[out, in]` row-major) and `b` (`[out]`). Callers pass
    /// slices of exactly `out·in` and `out` values (validated upstream);
    /// missing values would read as zero rather than panic.
    pub(crate) fn pack(in_dim: usize, out_dim: usize, w: &[f32], b: &[f32]) -> Self {
        let blocks = out_dim.div_ceil(LANES);
        let mut weights = vec![Block::ZERO; blocks * in_dim];
        let mut bias = vec![Block::ZERO; blocks];
        for (o, v) in b.iter().take(out_dim).enumerate() {
            bias[o / LANES].0[o % LANES] = *v;
        }
        let mut base = 0; // first block of the current panel in `weights`
        let mut b0 = 0;
        while b0 < blocks {
            let wb = PANEL_BLOCKS.min(blocks - b0);
            for i in 0..in_dim {
                for bb in 0..wb {
                    let blk = &mut weights[base + i * wb + bb];
                    for (l, lane) in blk.0.iter_mut().enumerate() {
                        let o = (b0 + bb) * LANES + l;
                        if o < out_dim {
                            *lane = w.get(o * in_dim + i).copied().unwrap_or(0.0);
                        }
                    }
                }
            }
            base += wb * in_dim;
            b0 += wb;
        }
        Self {
            in_dim,
            blocks,
            weights: weights.into_boxed_slice(),
            bias: bias.into_boxed_slice(),
        }
    }

    /// Output blocks (`ceil(out / 16)`).
    pub(crate) fn blocks(&self) -> usize {
        self.blocks
    }
}

/// Which forward kernel runs. Selected once, at construction, by
/// [`KernelKind::detect`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KernelKind {
    /// Plain Rust loops over fixed-size tiles, compiled for the target's
    /// baseline (SSE2 on x86_64) and auto-vectorised. Runs everywhere.
    Portable,
    /// x86_64 AVX2 + FMA intrinsics, 8-lane broadcast-FMA register tiles.
    Avx2Fma,
    /// x86_64 AVX-512F intrinsics, 16-lane register tiles.
    Avx512,
    /// aarch64 NEON intrinsics, 4-lane register tiles (NEON is mandatory on
    /// aarch64, so this is always available there).
    Neon,
}

impl KernelKind {
    /// Every kind, fastest first (the order [`KernelKind::detect`] tries).
    pub const ALL: [KernelKind; 4] = [
        KernelKind::Avx512,
        KernelKind::Avx2Fma,
        KernelKind::Neon,
        KernelKind::Portable,
    ];

    /// Stable name.
    pub const fn as_str(self) -> &'static str {
        match self {
            KernelKind::Portable => "portable",
            KernelKind::Avx2Fma => "avx2+fma",
            KernelKind::Avx512 => "avx512f",
            KernelKind::Neon => "neon",
        }
    }

    /// Whether this CPU can run the kernel (runtime detection on x86_64).
    pub fn is_supported(self) -> bool {
        match self {
            KernelKind::Portable => true,
            #[cfg(target_arch = "x86_64")]
            KernelKind::Avx2Fma => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            KernelKind::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
            KernelKind::Neon => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The fastest supported kernel. AVX-512 is preferred over AVX2 where
    /// both exist: measured faster on the development machine (see the
    /// `actor_forward` bench); on a CPU where it is not, force AVX2 with
    /// `ActorPolicy::set_kernel`.
    pub fn detect() -> KernelKind {
        Self::ALL
            .into_iter()
            .find(|k| k.is_supported())
            .unwrap_or(KernelKind::Portable)
    }

    /// All kinds this CPU supports, fastest first.
    pub fn available() -> Vec<KernelKind> {
        Self::ALL.into_iter().filter(|k| k.is_supported()).collect()
    }
}

impl fmt::Display for KernelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Runs one layer with the given kernel: `y[..blocks] = act(W x[..in] + b)`.
///
/// `kind` must have passed [`KernelKind::is_supported`] (upheld by
/// `ActorPolicy`, whose kernel field is private); an unsupported kind on this
/// architecture falls back to the portable kernel.
#[inline]
pub(crate) fn run_layer(kind: KernelKind, l: &PackedLayer, x: &[f32], y: &mut [Block], relu: bool) {
    match kind {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `kind` was checked with `is_supported` (avx2 + fma present).
        KernelKind::Avx2Fma => unsafe { x86::layer_avx2(l, x, y, relu) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `kind` was checked with `is_supported` (avx512f present).
        KernelKind::Avx512 => unsafe { x86::layer_avx512(l, x, y, relu) },
        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
        KernelKind::Neon => neon::layer_neon(l, x, y, relu),
        _ => portable::layer(l, x, y, relu),
    }
}

/// Splits the packed weights into per-panel slices and calls `f(panel_index
/// in blocks, panel weights, bias blocks, output blocks)`. Shared by every
/// kernel so the panel bookkeeping exists once.
#[inline(always)]
fn for_each_panel(
    l: &PackedLayer,
    y: &mut [Block],
    mut f: impl FnMut(&[Block], &[Block], &mut [Block]),
) {
    let Some(y) = y.get_mut(..l.blocks) else {
        return;
    };
    let mut rest: &[Block] = &l.weights;
    for (yp, bp) in y.chunks_mut(PANEL_BLOCKS).zip(l.bias.chunks(PANEL_BLOCKS)) {
        let Some((panel, tail)) = rest.split_at_checked(yp.len() * l.in_dim) else {
            return;
        };
        rest = tail;
        f(panel, bp, yp);
    }
}

mod portable {
    use super::{Block, LANES, PackedLayer, for_each_panel};

    pub(super) fn layer(l: &PackedLayer, x: &[f32], y: &mut [Block], relu: bool) {
        let Some(x) = x.get(..l.in_dim) else {
            return;
        };
        for_each_panel(l, y, |panel, bias, out| match out.len() {
            4 => panel_tile::<4>(x, panel, bias, out, relu),
            3 => panel_tile::<3>(x, panel, bias, out, relu),
            2 => panel_tile::<2>(x, panel, bias, out, relu),
            _ => panel_tile::<1>(x, panel, bias, out, relu),
        });
    }

    /// One panel of `WB` blocks: accumulators are a fixed-size array the
    /// compiler keeps in vector registers; every index is a constant bound,
    /// so there are no bounds checks (and no panics) in the loop.
    #[inline(always)]
    fn panel_tile<const WB: usize>(
        x: &[f32],
        panel: &[Block],
        bias: &[Block],
        out: &mut [Block],
        relu: bool,
    ) {
        let (rows, _) = panel.as_chunks::<WB>();
        let mut acc = [[0.0f32; LANES]; WB];
        for (a, b) in acc.iter_mut().zip(bias) {
            *a = b.0;
        }
        for (&xi, row) in x.iter().zip(rows) {
            for (a, w) in acc.iter_mut().zip(row) {
                for (a, w) in a.iter_mut().zip(&w.0) {
                    *a += xi * *w;
                }
            }
        }
        for (o, a) in out.iter_mut().zip(acc) {
            o.0 = if relu { a.map(|v| v.max(0.0)) } else { a };
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Block, LANES, PackedLayer, for_each_panel};
    use std::arch::x86_64::*;

    /// AVX2 + FMA layer.
    ///
    /// # Safety
    /// The CPU must support `avx2` and `fma`.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn layer_avx2(l: &PackedLayer, x: &[f32], y: &mut [Block], relu: bool) {
        let Some(x) = x.get(..l.in_dim) else {
            return;
        };
        for_each_panel(l, y, |panel, bias, out| {
            // SAFETY: features are enabled in this function; `panel` holds
            // `in_dim * out.len()` blocks, `bias` and `out` `out.len()` blocks
            // (PackedLayer invariant + for_each_panel's split).
            unsafe {
                match out.len() {
                    4 => tile_avx2::<8, 1>(x, panel, bias, out, relu),
                    3 => tile_avx2::<6, 1>(x, panel, bias, out, relu),
                    2 => tile_avx2::<4, 2>(x, panel, bias, out, relu),
                    _ => tile_avx2::<2, 4>(x, panel, bias, out, relu),
                }
            }
        });
    }

    /// `NV` 8-lane accumulators per partial sum, `S` interleaved partial sums
    /// over the inputs.
    ///
    /// # Safety
    /// avx2+fma available; `panel.len() >= x.len() * NV / 2`,
    /// `bias.len()` and `out.len() >= NV / 2`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile_avx2<const NV: usize, const S: usize>(
        x: &[f32],
        panel: &[Block],
        bias: &[Block],
        out: &mut [Block],
        relu: bool,
    ) {
        const W: usize = 8;
        let stride = NV * W; // floats per input row of this panel
        let wp = panel.as_ptr().cast::<f32>();
        let n = x.len();
        let mut acc = [[_mm256_setzero_ps(); NV]; S];
        let mut i = 0;
        // SAFETY (whole block): row `i` spans floats `[i*stride, (i+1)*stride)`
        // of `panel`, which holds `n * stride` floats; `i < n` in every
        // access; rows are 64-byte aligned because `stride * 4` is a multiple
        // of 64 and the panel starts on a `Block`.
        unsafe {
            while i + S <= n {
                for (s, acc_s) in acc.iter_mut().enumerate() {
                    let xv = _mm256_set1_ps(*x.get_unchecked(i + s));
                    let row = wp.add((i + s) * stride);
                    for (v, a) in acc_s.iter_mut().enumerate() {
                        *a = _mm256_fmadd_ps(xv, _mm256_load_ps(row.add(v * W)), *a);
                    }
                }
                i += S;
            }
            while i < n {
                let xv = _mm256_set1_ps(*x.get_unchecked(i));
                let row = wp.add(i * stride);
                for (v, a) in acc[0].iter_mut().enumerate() {
                    *a = _mm256_fmadd_ps(xv, _mm256_load_ps(row.add(v * W)), *a);
                }
                i += 1;
            }
            let bp = bias.as_ptr().cast::<f32>();
            let yp = out.as_mut_ptr().cast::<f32>();
            let zero = _mm256_setzero_ps();
            for v in 0..NV {
                let mut r = _mm256_load_ps(bp.add(v * W));
                for acc_s in &acc {
                    r = _mm256_add_ps(r, acc_s[v]);
                }
                if relu {
                    r = _mm256_max_ps(r, zero);
                }
                _mm256_store_ps(yp.add(v * W), r);
            }
        }
        debug_assert!(panel.len() * LANES >= n * stride);
    }

    /// AVX-512F layer.
    ///
    /// # Safety
    /// The CPU must support `avx512f`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn layer_avx512(l: &PackedLayer, x: &[f32], y: &mut [Block], relu: bool) {
        let Some(x) = x.get(..l.in_dim) else {
            return;
        };
        for_each_panel(l, y, |panel, bias, out| {
            // SAFETY: as in `layer_avx2`.
            unsafe {
                match out.len() {
                    4 => tile_avx512::<4, 2>(x, panel, bias, out, relu),
                    3 => tile_avx512::<3, 2>(x, panel, bias, out, relu),
                    2 => tile_avx512::<2, 4>(x, panel, bias, out, relu),
                    _ => tile_avx512::<1, 8>(x, panel, bias, out, relu),
                }
            }
        });
    }

    /// `NV` 16-lane accumulators per partial sum, `S` partial sums.
    ///
    /// # Safety
    /// avx512f available; `panel.len() >= x.len() * NV`, `bias.len()` and
    /// `out.len() >= NV`.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile_avx512<const NV: usize, const S: usize>(
        x: &[f32],
        panel: &[Block],
        bias: &[Block],
        out: &mut [Block],
        relu: bool,
    ) {
        const W: usize = 16;
        let stride = NV * W;
        let wp = panel.as_ptr().cast::<f32>();
        let n = x.len();
        let mut acc = [[_mm512_setzero_ps(); NV]; S];
        let mut i = 0;
        // SAFETY: as in `tile_avx2`; every row is one or more whole Blocks.
        unsafe {
            while i + S <= n {
                for (s, acc_s) in acc.iter_mut().enumerate() {
                    let xv = _mm512_set1_ps(*x.get_unchecked(i + s));
                    let row = wp.add((i + s) * stride);
                    for (v, a) in acc_s.iter_mut().enumerate() {
                        *a = _mm512_fmadd_ps(xv, _mm512_load_ps(row.add(v * W)), *a);
                    }
                }
                i += S;
            }
            while i < n {
                let xv = _mm512_set1_ps(*x.get_unchecked(i));
                let row = wp.add(i * stride);
                for (v, a) in acc[0].iter_mut().enumerate() {
                    *a = _mm512_fmadd_ps(xv, _mm512_load_ps(row.add(v * W)), *a);
                }
                i += 1;
            }
            let bp = bias.as_ptr().cast::<f32>();
            let yp = out.as_mut_ptr().cast::<f32>();
            let zero = _mm512_setzero_ps();
            for v in 0..NV {
                let mut r = _mm512_load_ps(bp.add(v * W));
                for acc_s in &acc {
                    r = _mm512_add_ps(r, acc_s[v]);
                }
                if relu {
                    r = _mm512_max_ps(r, zero);
                }
                _mm512_store_ps(yp.add(v * W), r);
            }
        }
        debug_assert!(panel.len() * LANES >= n * stride);
    }
}

#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
mod neon {
    use super::{Block, PackedLayer, for_each_panel};
    use std::arch::aarch64::*;

    /// NEON layer (NEON is part of the aarch64 baseline, so this is safe to
    /// call on any aarch64 CPU).
    pub(super) fn layer_neon(l: &PackedLayer, x: &[f32], y: &mut [Block], relu: bool) {
        let Some(x) = x.get(..l.in_dim) else {
            return;
        };
        for_each_panel(l, y, |panel, bias, out| match out.len() {
            4 => tile_neon::<16, 1>(x, panel, bias, out, relu),
            3 => tile_neon::<12, 1>(x, panel, bias, out, relu),
            2 => tile_neon::<8, 2>(x, panel, bias, out, relu),
            _ => tile_neon::<4, 4>(x, panel, bias, out, relu),
        });
    }

    /// `NV` 4-lane accumulators per partial sum (32 vector registers on
    /// aarch64), `S` partial sums.
    #[inline(always)]
    fn tile_neon<const NV: usize, const S: usize>(
        x: &[f32],
        panel: &[Block],
        bias: &[Block],
        out: &mut [Block],
        relu: bool,
    ) {
        const W: usize = 4;
        let stride = NV * W;
        let n = x.len();
        if panel.len() * super::LANES < n * stride || out.len() * super::LANES < stride {
            return;
        }
        let wp = panel.as_ptr().cast::<f32>();
        // SAFETY: bounds checked just above; NEON is baseline on aarch64.
        unsafe {
            let mut acc = [[vdupq_n_f32(0.0); NV]; S];
            let mut i = 0;
            while i + S <= n {
                for (s, acc_s) in acc.iter_mut().enumerate() {
                    let xv = vdupq_n_f32(*x.get_unchecked(i + s));
                    let row = wp.add((i + s) * stride);
                    for (v, a) in acc_s.iter_mut().enumerate() {
                        *a = vfmaq_f32(*a, xv, vld1q_f32(row.add(v * W)));
                    }
                }
                i += S;
            }
            while i < n {
                let xv = vdupq_n_f32(*x.get_unchecked(i));
                let row = wp.add(i * stride);
                for (v, a) in acc[0].iter_mut().enumerate() {
                    *a = vfmaq_f32(*a, xv, vld1q_f32(row.add(v * W)));
                }
                i += 1;
            }
            let bp = bias.as_ptr().cast::<f32>();
            let yp = out.as_mut_ptr().cast::<f32>();
            let zero = vdupq_n_f32(0.0);
            for v in 0..NV {
                let mut r = vld1q_f32(bp.add(v * W));
                for acc_s in &acc {
                    r = vaddq_f32(r, acc_s[v]);
                }
                if relu {
                    r = vmaxq_f32(r, zero);
                }
                vst1q_f32(yp.add(v * W), r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pack_places_weights_in_panels() {
        // out = 70 → 5 blocks → panels of 4 and 1 blocks.
        let (inp, out) = (3usize, 70usize);
        let w: Vec<f32> = (0..out * inp).map(|k| k as f32).collect();
        let b: Vec<f32> = (0..out).map(|k| -(k as f32)).collect();
        let l = PackedLayer::pack(inp, out, &w, &b);
        assert_eq!(l.blocks, 5);
        assert_eq!(l.weights.len(), 5 * inp);
        let f = as_f32(&l.weights);
        // panel 0: row i, lane o → W[o, i]
        for i in 0..inp {
            for o in 0..64 {
                assert_eq!(f[i * 64 + o], w[o * inp + i]);
            }
        }
        // panel 1 (outputs 64..70, padded to 80)
        let p1 = &f[64 * inp..];
        for i in 0..inp {
            for lane in 0..16 {
                let o = 64 + lane;
                let want = if o < out { w[o * inp + i] } else { 0.0 };
                assert_eq!(p1[i * 16 + lane], want);
            }
        }
        assert_eq!(as_f32(&l.bias)[69], -69.0);
        assert_eq!(as_f32(&l.bias)[70], 0.0);
    }

    #[test]
    fn short_buffers_do_not_panic() {
        let l = PackedLayer::pack(4, 20, &[1.0; 80], &[0.5; 20]);
        for kind in KernelKind::available() {
            let mut y = [Block::ZERO; 1]; // needs 2
            run_layer(kind, &l, &[1.0; 4], &mut y, true);
            let mut y = [Block::ZERO; 2];
            run_layer(kind, &l, &[1.0; 3], &mut y, true); // x too short: no-op
            assert_eq!(y, [Block::ZERO; 2]);
            run_layer(kind, &l, &[1.0; 4], &mut y, true);
            assert_eq!(as_f32(&y)[19], 4.5);
            assert_eq!(as_f32(&y)[20], 0.0);
        }
    }
}

/// [`super::ActorPolicy::set_kernel`] asked for a kernel this CPU lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("kernel {0} is not supported on this CPU")]
pub struct KernelUnsupported(pub KernelKind);
