//! Single-sample actor forward latency: every shipped kernel (from
//! `onboard::policy::bench`, the same code `onboard bench` prints) plus
//! nalgebra `SMatrix` / `DMatrix` baselines that exist only here.
//!
//! `cargo bench -p onboard --bench actor_forward [-- ITERS]`
//! (default 200 000 timed calls per path; env `ACTOR_BENCH_ITERS` also works).

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use onboard::policy::bench::{
    bench_forward_paths, bench_policy, paper_params, render_table, time_path,
};
use proto::actor::PAPER_HIDDEN as H;
use shared::{ACT_DIM, OBS_DIM};

type W1 = SMatrix<f32, H, OBS_DIM>;
type W2 = SMatrix<f32, H, H>;
type W3 = SMatrix<f32, { 2 * ACT_DIM }, H>;

/// Paper actor with statically sized nalgebra matrices (`[out, in]`).
struct NalgebraStatic {
    w1: Box<W1>,
    b1: SVector<f32, H>,
    w2: Box<W2>,
    b2: SVector<f32, H>,
    w3: Box<W3>,
    b3: SVector<f32, { 2 * ACT_DIM }>,
}

/// The same with heap matrices and preallocated vectors (`gemv`).
struct NalgebraDynamic {
    w: [DMatrix<f32>; 3],
    b: [DVector<f32>; 3],
    x: DVector<f32>,
    h1: DVector<f32>,
    h2: DVector<f32>,
    out: DVector<f32>,
}

fn split(params: &[f32]) -> Vec<(&[f32], &[f32])> {
    let sizes = [OBS_DIM, H, H, 2 * ACT_DIM];
    let mut off = 0;
    sizes
        .windows(2)
        .map(|p| {
            let (i, o) = (p[0], p[1]);
            let w = &params[off..off + o * i];
            off += o * i;
            let b = &params[off..off + o];
            off += o;
            (w, b)
        })
        .collect()
}

impl NalgebraStatic {
    fn new(params: &[f32]) -> Self {
        let l = split(params);
        Self {
            w1: Box::new(W1::from_row_slice(l[0].0)),
            b1: SVector::from_column_slice(l[0].1),
            w2: Box::new(W2::from_row_slice(l[1].0)),
            b2: SVector::from_column_slice(l[1].1),
            w3: Box::new(W3::from_row_slice(l[2].0)),
            b3: SVector::from_column_slice(l[2].1),
        }
    }

    fn mean_action(&self, obs: &[f32; OBS_DIM]) -> [f32; ACT_DIM] {
        let x = SVector::<f32, OBS_DIM>::from_column_slice(obs);
        let (w1, w2, w3): (&W1, &W2, &W3) = (&self.w1, &self.w2, &self.w3);
        let h1 = (w1 * x + self.b1).map(|v| v.max(0.0));
        let h2 = (w2 * h1 + self.b2).map(|v| v.max(0.0));
        let out = w3 * h2 + self.b3;
        std::array::from_fn(|i| out[i].tanh())
    }
}

impl NalgebraDynamic {
    fn new(params: &[f32]) -> Self {
        let sizes = [OBS_DIM, H, H, 2 * ACT_DIM];
        let l = split(params);
        let w = std::array::from_fn(|k| DMatrix::from_row_slice(sizes[k + 1], sizes[k], l[k].0));
        let b = std::array::from_fn(|k| DVector::from_column_slice(l[k].1));
        Self {
            w,
            b,
            x: DVector::zeros(OBS_DIM),
            h1: DVector::zeros(H),
            h2: DVector::zeros(H),
            out: DVector::zeros(2 * ACT_DIM),
        }
    }

    fn mean_action(&mut self, obs: &[f32; OBS_DIM]) -> [f32; ACT_DIM] {
        self.x.copy_from_slice(obs);
        self.h1.copy_from(&self.b[0]);
        self.h1.gemv(1.0, &self.w[0], &self.x, 1.0);
        self.h1.apply(|v| *v = v.max(0.0));
        self.h2.copy_from(&self.b[1]);
        self.h2.gemv(1.0, &self.w[1], &self.h1, 1.0);
        self.h2.apply(|v| *v = v.max(0.0));
        self.out.copy_from(&self.b[2]);
        self.out.gemv(1.0, &self.w[2], &self.h2, 1.0);
        std::array::from_fn(|i| self.out[i].tanh())
    }
}

fn main() {
    let iters: u64 = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .find_map(|a| a.parse().ok())
        .or_else(|| std::env::var("ACTOR_BENCH_ITERS").ok()?.parse().ok())
        .unwrap_or(200_000);

    let mut rows = bench_forward_paths(iters);

    // Same weights as `bench_policy`, so max|Δa| compares like with like.
    let params = paper_params(0x5eed);
    let (_, reference) = bench_policy();
    let st = NalgebraStatic::new(&params);
    rows.insert(
        0,
        time_path("nalgebra SMatrix", None, iters, &reference, |o| {
            st.mean_action(o)
        }),
    );
    let mut dy = NalgebraDynamic::new(&params);
    rows.insert(
        1,
        time_path("nalgebra DMatrix gemv", None, iters, &reference, |o| {
            dy.mean_action(o)
        }),
    );

    print!("{}", render_table(&rows));
}
