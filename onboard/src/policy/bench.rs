//! Single-sample forward latency of each kernel, for the `actor_forward`
//! bench and the `onboard bench` command (one table, same code).
//!
//! Each path runs [`ActorPolicy::mean_action`]'s work (forward + tanh) on the
//! paper's `22 → 256 → 256 → 14` actor with PyTorch-like random weights,
//! cycling over 64 observations, timed call by call with `Instant` into an
//! HDR histogram (3 significant digits). Timer overhead (~20–40 ns) is
//! included. The weights stay hot in L1/L2 across calls; a control loop
//! stepping at tens of Hz will usually see them colder (the `cold` row
//! evicts the caches before each call to bound that case).

use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;

use super::{ActorPolicy, KernelKind};
use proto::actor::{HeadKind, PAPER_LAYER_SIZES};
use shared::{ACT_DIM, OBS_DIM};

/// Latency summary of one forward path.
#[derive(Debug, Clone, PartialEq)]
pub struct PathTiming {
    /// Row label, e.g. `avx2+fma` or `nalgebra SMatrix`.
    pub name: String,
    /// Kernel behind the row, when it is one of ours.
    pub kernel: Option<KernelKind>,
    /// Whether `ActorPolicy` auto-selects this kernel on this CPU.
    pub auto_selected: bool,
    /// Timed calls.
    pub iters: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
    /// Mean, µs.
    pub mean_us: f64,
    /// Largest |Δ| of this path's actions against the auto-selected kernel's
    /// on the same observations (sanity check that the row computes the same
    /// function).
    pub max_abs_diff: f32,
}

/// Random weights for the paper's actor (U(±1/√in), PyTorch's default init),
/// deterministic in `seed`.
pub fn paper_params(seed: u64) -> Vec<f32> {
    proto::actor::init_params(&PAPER_LAYER_SIZES, seed)
}

/// 64 deterministic observations in `[-3, 3]`.
pub fn bench_observations() -> Vec<[f32; OBS_DIM]> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    (0..64)
        .map(|_| {
            std::array::from_fn(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 6.0 - 3.0
            })
        })
        .collect()
}

/// Times `f` over `iters` calls after `iters / 10` (at least 1000) warm-up
/// calls. `reference` holds the auto kernel's actions on
/// [`bench_observations`], for [`PathTiming::max_abs_diff`].
pub fn time_path(
    name: &str,
    kernel: Option<KernelKind>,
    iters: u64,
    reference: &[[f32; ACT_DIM]],
    mut f: impl FnMut(&[f32; OBS_DIM]) -> [f32; ACT_DIM],
) -> PathTiming {
    time_path_with(name, kernel, iters, reference, &mut f, &mut || {})
}

fn time_path_with(
    name: &str,
    kernel: Option<KernelKind>,
    iters: u64,
    reference: &[[f32; ACT_DIM]],
    f: &mut dyn FnMut(&[f32; OBS_DIM]) -> [f32; ACT_DIM],
    before_each: &mut dyn FnMut(),
) -> PathTiming {
    let obs = bench_observations();
    let mut max_abs_diff = 0.0f32;
    for (o, r) in obs.iter().zip(reference) {
        let a = f(o);
        for (x, y) in a.iter().zip(r) {
            max_abs_diff = max_abs_diff.max((x - y).abs());
        }
    }
    for k in 0..(iters / 10).max(1000) {
        black_box(f(black_box(&obs[k as usize % obs.len()])));
    }
    let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .expect("static histogram bounds are valid");
    for k in 0..iters {
        before_each();
        let o = black_box(&obs[k as usize % obs.len()]);
        let t0 = Instant::now();
        let a = f(o);
        let dt = t0.elapsed();
        black_box(a);
        hist.saturating_record(dt.as_nanos().max(1) as u64);
    }
    let us = |ns: u64| ns as f64 / 1000.0;
    PathTiming {
        name: name.to_owned(),
        kernel,
        auto_selected: kernel == Some(KernelKind::detect()),
        iters,
        p50_us: us(hist.value_at_quantile(0.50)),
        p99_us: us(hist.value_at_quantile(0.99)),
        p999_us: us(hist.value_at_quantile(0.999)),
        max_us: us(hist.max()),
        mean_us: hist.mean() / 1000.0,
        max_abs_diff,
    }
}

/// The paper actor's policy (version 1) and the auto kernel's actions on
/// [`bench_observations`].
pub fn bench_policy() -> (ActorPolicy, Vec<[f32; ACT_DIM]>) {
    let params = paper_params(0x5eed);
    let mut pol =
        ActorPolicy::from_parts(&PAPER_LAYER_SIZES, HeadKind::SquashedGaussian, &params, 1)
            .expect("paper architecture is valid");
    let reference = bench_observations()
        .iter()
        .map(|o| pol.mean_action(o))
        .collect();
    (pol, reference)
}

/// Times every kernel this CPU supports (`iters` calls each) plus a
/// cache-cold row for the auto-selected kernel (`iters / 100` calls, at
/// least 200, each after streaming 32 MiB through the caches).
pub fn bench_forward_paths(iters: u64) -> Vec<PathTiming> {
    let (mut pol, reference) = bench_policy();
    let mut rows = Vec::new();
    for kind in KernelKind::available().into_iter().rev() {
        // Rev: portable first, fastest last — the table reads as a ladder.
        rows.push(time_path(
            kind.as_str(),
            Some(kind),
            iters,
            &reference,
            |o| pol.mean_action_with(kind, o).unwrap_or([0.0; ACT_DIM]),
        ));
    }
    let auto = KernelKind::detect();
    let mut evict = vec![0u64; 32 << 17]; // 32 MiB
    let mut salt = 0u64;
    let mut row = time_path_with(
        &format!("{auto} (cold caches)"),
        Some(auto),
        (iters / 100).max(200),
        &reference,
        &mut |o| pol.mean_action(o),
        &mut || {
            salt = salt.wrapping_add(1);
            for (k, v) in evict.iter_mut().enumerate().step_by(8) {
                *v = v.wrapping_add(salt ^ k as u64);
            }
            black_box(&evict);
        },
    );
    row.auto_selected = false;
    rows.push(row);
    rows
}

/// CPU features relevant to the kernels, as detected at runtime.
pub fn detected_cpu_features() -> Vec<&'static str> {
    #[allow(unused_mut)]
    let mut v = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! probe {
            ($($f:tt),*) => {$(
                if std::arch::is_x86_feature_detected!($f) { v.push($f); }
            )*};
        }
        probe!(
            "sse2", "sse4.2", "avx", "avx2", "fma", "avx512f", "avx512vl"
        );
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") {
            v.push("neon");
        }
        if std::arch::is_aarch64_feature_detected!("sve") {
            v.push("sve");
        }
    }
    v
}

/// Renders the one table: header lines (CPU features, auto kernel), then a
/// row per path.
pub fn render_table(rows: &[PathTiming]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "actor forward, single sample, {} (mean_action: forward + tanh)",
        PAPER_LAYER_SIZES
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join("→")
    );
    let _ = writeln!(
        s,
        "arch {}; detected CPU features: {}",
        std::env::consts::ARCH,
        detected_cpu_features().join(" ")
    );
    let _ = writeln!(s, "ActorPolicy auto-selects: {}", KernelKind::detect());
    let w = rows.iter().map(|r| r.name.len()).max().unwrap_or(4).max(4) + 2;
    let _ = writeln!(
        s,
        "{:<w$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
        "path", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "mean µs", "calls", "max|Δa|"
    );
    for r in rows {
        let label = if r.auto_selected {
            format!("{} *", r.name)
        } else {
            r.name.clone()
        };
        let _ = writeln!(
            s,
            "{:<w$} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9} {:>10.1e}",
            label, r.p50_us, r.p99_us, r.p999_us, r.max_us, r.mean_us, r.iters, r.max_abs_diff
        );
    }
    let _ = writeln!(s, "* = kernel ActorPolicy selects on this CPU");
    s
}

/// Convenience for a CLI: `bench_forward_paths` + `render_table`, with the
/// wall time it took.
pub fn run_and_render(iters: u64) -> (String, Duration) {
    let t0 = Instant::now();
    let rows = bench_forward_paths(iters);
    (render_table(&rows), t0.elapsed())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_runs_and_renders() {
        let rows = bench_forward_paths(2000);
        assert_eq!(rows.len(), KernelKind::available().len() + 1);
        assert_eq!(rows.iter().filter(|r| r.auto_selected).count(), 1);
        for r in &rows {
            assert!(r.p50_us > 0.0 && r.p50_us <= r.p99_us && r.p99_us <= r.max_us);
            assert!(
                r.max_abs_diff < 1e-5,
                "{} differs by {}",
                r.name,
                r.max_abs_diff
            );
        }
        let t = render_table(&rows);
        assert!(t.contains("auto-selects"));
        assert!(t.contains("portable"));
    }
}
