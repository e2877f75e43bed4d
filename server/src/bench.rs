//! `server bench`: SAC learner updates per second (paper sizes: 22 → 256 → 256 → 14 actor,
//! twin 29 → 256 → 256 → 1 critics; `--hidden` adds this learner's rows at other widths U) at
//! batch 512 and 256, for
//!
//! * `tch (this learner)`: [`crate::learner::Sac`] — flat parameter buffers, twin critics as
//!   one flat buffer, no critic gradients in the actor step, one actor forward per batch
//!   half, Adam / soft update as a few operations on one buffer per network;
//! * `tch bf16`: the same with bf16 matrix products (fp32 master weights), if asked;
//! * `tch straight port`: the idiomatic port ([`StraightSac`]: `nn::Linear`, two critic
//!   modules, `nn::Adam`, `backward()`), the code a line-by-line translation of CleanRL gives;
//! * `pytorch (python)`: `server/bench/sac_update.py`, the same update in eager PyTorch, run
//!   in a venv with `torch==2.15.0` created on first use under
//!   `${UAV_ISAC_CACHE:-${XDG_CACHE_HOME:-~/.cache}/uav-isac}/torch-venv` (≈ 5 GB; never in
//!   tests or CI).
//!
//! Every variant samples its batch from a 100 000-transition replay inside the timed loop.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use crate::config::LearnerConfig;
use crate::learner::{Learner, Sac};
use crate::nets::{ACT_DIM, OBS_DIM, squash};
use crate::replay::{Batch, Replay};
use crate::rng::Rng;

/// The Python script, relative to the `server` crate.
pub const PY_SCRIPT: &str = "bench/sac_update.py";
/// The torch wheel the venv gets (the libtorch the server links).
pub const TORCH_REQUIREMENT: &str = "torch==2.15.0";
const REPLAY: usize = 100_000;
/// The paper's hidden width (the straight port's and the Python reference's).
pub const PAPER_HIDDEN: usize = 256;

/// Bench settings.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Batch sizes, first one is the headline (512).
    pub batches: Vec<usize>,
    /// Untimed updates first.
    pub warmup: usize,
    /// Timed updates per row.
    pub iters: usize,
    /// libtorch intra-op threads (also given to Python).
    pub threads: usize,
    /// Also time the bf16 variant.
    pub bf16: bool,
    /// Also time the straight port.
    pub straight: bool,
    /// Run the PyTorch-from-Python reference.
    pub python: bool,
    /// Device for the tch variants.
    pub device: Device,
    /// Rounds over all variants; each row reports its best round.
    pub repeat: usize,
    /// Hidden widths U of this learner's rows (actor and critics); the straight port and
    /// PyTorch run the paper's 256 only. First one is the headline.
    pub hidden: Vec<usize>,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            batches: vec![512, 256],
            warmup: 20,
            iters: 200,
            threads: 2,
            bf16: true,
            straight: true,
            python: true,
            device: Device::Cpu,
            repeat: 3,
            hidden: vec![PAPER_HIDDEN],
        }
    }
}

/// One measured row.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchRow {
    /// Variant name.
    pub variant: String,
    /// Batch size.
    pub batch: usize,
    /// Hidden width U of actor and critics.
    pub hidden: usize,
    /// Updates per second (`None`: not available, see `note`).
    pub updates_per_s: Option<f64>,
    /// Why a figure is missing, or extra facts.
    pub note: String,
}

/// The whole run.
#[derive(Debug, Clone)]
pub struct BenchReport {
    /// Rows in run order.
    pub rows: Vec<BenchRow>,
    /// Thread setting used.
    pub threads: usize,
    /// Rounds (best of).
    pub repeat: usize,
    /// Headline batch.
    pub batch: usize,
    /// Headline hidden width.
    pub hidden: usize,
}

fn random_replay(seed: u64, n: usize) -> Replay {
    let mut r = Replay::new(n);
    let mut rng = Rng::new(seed);
    let (mut o, mut a, mut o2) = ([0.0f32; 22], [0.0f32; 7], [0.0f32; 22]);
    for i in 0..n {
        rng.fill_normal(&mut o);
        rng.fill_uniform(&mut a, -1.0, 1.0);
        rng.fill_normal(&mut o2);
        let rew = rng.uniform() as f32 - 0.5;
        // Finite by construction.
        let _ = r.push(&o, &a, rew, &o2, i % 50 == 49, 0);
    }
    r
}

/// Times `update` (warm-up, then `iters`), returns updates per second.
fn time_updates(
    replay: &Replay,
    batch: usize,
    warmup: usize,
    iters: usize,
    device: Device,
    mut update: impl FnMut(&Batch) -> Result<(), String>,
) -> Result<f64, String> {
    let mut rng = Rng::new(7);
    let mut buf = Vec::new();
    for _ in 0..warmup {
        update(&replay.sample(&mut rng, batch, device, &mut buf))?;
    }
    let t0 = Instant::now();
    for _ in 0..iters {
        update(&replay.sample(&mut rng, batch, device, &mut buf))?;
    }
    Ok(iters as f64 / t0.elapsed().as_secs_f64())
}

/// The straight tch port of the CleanRL-style update (reference for the optimisations).
#[derive(Debug)]
pub struct StraightSac {
    vs_actor: nn::VarStore,
    fc1: nn::Linear,
    fc2: nn::Linear,
    head: nn::Linear,
    vs_q: nn::VarStore,
    q1: nn::Sequential,
    q2: nn::Sequential,
    vs_target: nn::VarStore,
    t1: nn::Sequential,
    t2: nn::Sequential,
    actor_opt: nn::Optimizer,
    q_opt: nn::Optimizer,
    log_alpha: Tensor,
    alpha_opt: nn::Optimizer,
    gamma: f64,
    tau: f64,
}

fn q_net(p: nn::Path, h: i64) -> nn::Sequential {
    nn::seq()
        .add(nn::linear(
            &p / "0",
            OBS_DIM + ACT_DIM,
            h,
            Default::default(),
        ))
        .add_fn(|x| x.relu())
        .add(nn::linear(&p / "2", h, h, Default::default()))
        .add_fn(|x| x.relu())
        .add(nn::linear(&p / "4", h, 1, Default::default()))
}

impl StraightSac {
    /// Paper-sized networks on `device`.
    pub fn new(device: Device, lr: f64) -> Result<Self, tch::TchError> {
        let h = PAPER_HIDDEN as i64;
        let vs_actor = nn::VarStore::new(device);
        let r = vs_actor.root();
        let fc1 = nn::linear(&r / "fc1", OBS_DIM, h, Default::default());
        let fc2 = nn::linear(&r / "fc2", h, h, Default::default());
        let head = nn::linear(&r / "head", h, 2 * ACT_DIM, Default::default());
        let vs_q = nn::VarStore::new(device);
        let q1 = q_net(vs_q.root() / "q1", h);
        let q2 = q_net(vs_q.root() / "q2", h);
        let mut vs_target = nn::VarStore::new(device);
        let t1 = q_net(vs_target.root() / "q1", h);
        let t2 = q_net(vs_target.root() / "q2", h);
        vs_target.copy(&vs_q)?;
        let vs_alpha = nn::VarStore::new(device);
        let log_alpha = vs_alpha
            .root()
            .var_copy("log_alpha", &Tensor::from_slice(&[0.2f32.ln()]));
        Ok(Self {
            actor_opt: nn::Adam::default().build(&vs_actor, lr)?,
            q_opt: nn::Adam::default().build(&vs_q, lr)?,
            alpha_opt: nn::Adam::default().build(&vs_alpha, lr)?,
            vs_actor,
            fc1,
            fc2,
            head,
            vs_q,
            q1,
            q2,
            vs_target,
            t1,
            t2,
            log_alpha,
            gamma: 0.99,
            tau: 0.005,
        })
    }

    fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let out = obs
            .apply(&self.fc1)
            .relu()
            .apply(&self.fc2)
            .relu()
            .apply(&self.head);
        let mean = out.narrow(1, 0, ACT_DIM);
        let log_std = out.narrow(1, ACT_DIM, ACT_DIM).clamp(-20.0, 2.0);
        let eps = Tensor::randn([obs.size()[0], ACT_DIM], (Kind::Float, obs.device()));
        let s = squash(&mean, &log_std, &eps);
        (s.action, s.log_prob)
    }

    /// One update, the CleanRL way.
    pub fn update(&mut self, b: &Batch) {
        let alpha = self.log_alpha.exp().double_value(&[0]);
        let (obs, next_obs) = (b.obs(), b.next_obs());
        let y = tch::no_grad(|| {
            let (a2, lp2) = self.sample(&next_obs);
            let sa2 = Tensor::cat(&[&next_obs, &a2], 1);
            let q = self.t1.forward(&sa2).minimum(&self.t2.forward(&sa2)) - lp2 * alpha;
            b.reward() + (1.0 - b.done()) * q * self.gamma
        });
        let sa = b.obs_action();
        let l1 = (self.q1.forward(&sa) - &y).square().mean(Kind::Float) * 0.5;
        let l2 = (self.q2.forward(&sa) - &y).square().mean(Kind::Float) * 0.5;
        self.q_opt.backward_step(&(l1 + l2));
        let (pi, lp) = self.sample(&obs);
        let sa_pi = Tensor::cat(&[&obs, &pi], 1);
        let q_pi = self.q1.forward(&sa_pi).minimum(&self.q2.forward(&sa_pi));
        let actor_loss = (&lp * alpha - q_pi).mean(Kind::Float);
        self.actor_opt.backward_step(&actor_loss);
        let alpha_loss = (-&self.log_alpha * (lp.detach() - 7.0)).mean(Kind::Float);
        self.alpha_opt.backward_step(&alpha_loss);
        tch::no_grad(|| {
            let _ = self.log_alpha.clamp_min_(0.05f64.ln());
            let src = self.vs_q.variables();
            for (name, mut t) in self.vs_target.variables() {
                if let Some(p) = src.get(&name) {
                    let _ = t.g_mul_scalar_(1.0 - self.tau).g_add_(&(p * self.tau));
                }
            }
        });
        let _ = &self.vs_actor;
    }
}

/// The venv folder of the Python reference.
pub fn venv_dir() -> PathBuf {
    let cache = std::env::var_os("UAV_ISAC_CACHE")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("XDG_CACHE_HOME").map(|x| PathBuf::from(x).join("uav-isac")))
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/uav-isac")))
        .unwrap_or_else(|| PathBuf::from(".cache/uav-isac"));
    cache.join("torch-venv")
}

const VENV_MARKER: &str = ".uav-isac-complete";

/// Creates the venv with `torch==2.15.0` unless a complete one exists; returns its python.
pub fn ensure_venv(log: &mut dyn FnMut(&str)) -> Result<PathBuf, String> {
    let dir = venv_dir();
    let python = dir.join("bin/python");
    if dir.join(VENV_MARKER).exists() && python.exists() {
        return Ok(python);
    }
    log(&format!(
        "creating {} with {TORCH_REQUIREMENT} (first use; several GB)",
        dir.display()
    ));
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| format!("removing {}: {e}", dir.display()))?;
    }
    let run = |cmd: &mut Command, what: &str| -> Result<(), String> {
        let out = cmd.output().map_err(|e| format!("{what}: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: String = err.lines().rev().take(5).collect::<Vec<_>>().join(" | ");
            Err(format!("{what} failed ({}): {tail}", out.status))
        }
    };
    run(
        Command::new("python3").args(["-m", "venv"]).arg(&dir),
        "python3 -m venv",
    )?;
    run(
        Command::new(&python).args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            TORCH_REQUIREMENT,
        ]),
        "pip install torch==2.15.0",
    )?;
    std::fs::write(dir.join(VENV_MARKER), TORCH_REQUIREMENT)
        .map_err(|e| format!("writing the venv marker: {e}"))?;
    Ok(python)
}

/// Runs the Python reference and parses its `updates_per_s=` line.
pub fn python_updates_per_s(
    python: &Path,
    script: &Path,
    batch: usize,
    cfg: &BenchConfig,
) -> Result<f64, String> {
    let out = Command::new(python)
        .arg(script)
        .args(["--batch", &batch.to_string()])
        .args(["--iters", &cfg.iters.to_string()])
        .args(["--warmup", &cfg.warmup.to_string()])
        .args(["--threads", &cfg.threads.to_string()])
        .output()
        .map_err(|e| format!("running {}: {e}", script.display()))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        return Err(format!(
            "{} exited {}: {}",
            script.display(),
            out.status,
            err.lines().last().unwrap_or("")
        ));
    }
    stdout
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("updates_per_s=")?.trim().parse().ok())
        .ok_or_else(|| format!("no updates_per_s= line in: {stdout}"))
}

/// Runs every variant; `log` gets progress lines.
pub fn run(cfg: &BenchConfig, log: &mut dyn FnMut(&str)) -> BenchReport {
    if cfg.threads > 0 {
        tch::set_num_threads(cfg.threads as i32);
    }
    let replay = random_replay(1, REPLAY);
    let mut rows = Vec::new();
    let python = if cfg.python {
        ensure_venv(log)
    } else {
        Err("--no-python".to_owned())
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join(PY_SCRIPT);
    // Rounds over all variants; each row keeps its best round (the machine is shared, so
    // interference only ever slows a round down).
    for round in 0..cfg.repeat.max(1) {
        for &batch in &cfg.batches {
            let mut variants: Vec<(&str, bool, usize)> = Vec::new();
            for &hidden in &cfg.hidden {
                variants.push(("tch (this learner)", false, hidden));
                if cfg.bf16 {
                    variants.push(("tch bf16 matmul", true, hidden));
                }
            }
            let mut measured = Vec::new();
            for (name, bf16, hidden) in variants {
                let lc = LearnerConfig {
                    batch_size: batch,
                    bf16_matmul: bf16,
                    hidden,
                    ..LearnerConfig::default()
                };
                // A bad width or batch is a row that names the problem, not a panic.
                let r = lc.validate().map_err(|e| e.to_string()).and_then(|()| {
                    let mut sac = Sac::new(&lc, cfg.device);
                    sac.set_alpha_floor(0.05);
                    time_updates(&replay, batch, cfg.warmup, cfg.iters, cfg.device, |b| {
                        sac.update(b).map(|_| ()).map_err(|e| e.to_string())
                    })
                });
                measured.push((name, hidden, r));
            }
            if cfg.straight {
                let r = StraightSac::new(cfg.device, 3e-4)
                    .map_err(|e| e.to_string())
                    .and_then(|mut s| {
                        time_updates(&replay, batch, cfg.warmup, cfg.iters, cfg.device, |b| {
                            s.update(b);
                            Ok(())
                        })
                    });
                measured.push(("tch straight port", PAPER_HIDDEN, r));
            }
            let r = python
                .clone()
                .and_then(|py| python_updates_per_s(&py, &script, batch, cfg));
            measured.push(("pytorch (python)", PAPER_HIDDEN, r));
            for (name, hidden, r) in measured {
                log(&format!(
                    "round {round} {name} batch {batch} hidden {hidden}: {r:?}"
                ));
                keep_best(&mut rows, row(name, batch, hidden, r));
            }
        }
    }
    BenchReport {
        rows,
        threads: cfg.threads,
        repeat: cfg.repeat.max(1),
        batch: cfg.batches.first().copied().unwrap_or(512),
        hidden: cfg.hidden.first().copied().unwrap_or(PAPER_HIDDEN),
    }
}

fn keep_best(rows: &mut Vec<BenchRow>, new: BenchRow) {
    match rows
        .iter_mut()
        .find(|r| r.variant == new.variant && r.batch == new.batch && r.hidden == new.hidden)
    {
        Some(old) => {
            if new.updates_per_s.unwrap_or(0.0) > old.updates_per_s.unwrap_or(0.0) {
                *old = new;
            }
        }
        None => rows.push(new),
    }
}

fn row(variant: &str, batch: usize, hidden: usize, r: Result<f64, String>) -> BenchRow {
    let (updates_per_s, note) = match r {
        Ok(v) => (Some(v), String::new()),
        Err(e) => (None, e),
    };
    BenchRow {
        variant: variant.to_owned(),
        batch,
        hidden,
        updates_per_s,
        note,
    }
}

impl BenchReport {
    fn get(&self, variant: &str, batch: usize, hidden: usize) -> Option<f64> {
        self.rows
            .iter()
            .find(|r| r.variant == variant && r.batch == batch && r.hidden == hidden)
            .and_then(|r| r.updates_per_s)
    }

    /// The table, then the machine-readable last line
    /// `updates_per_s=… pytorch_updates_per_s=… ratio=…` (headline batch).
    pub fn render(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "SAC learner update, actor 22-U-U-14, twin critics 29-U-U-1 (paper: U = 256), \
             libtorch threads = {} (interop default), device = {}, best of {} rounds",
            self.threads,
            if tch::Cuda::is_available() {
                "cuda available"
            } else {
                "cpu"
            },
            self.repeat
        );
        let _ = writeln!(
            s,
            "{:<22} {:>6} {:>6} {:>12} {:>10} {:>9}  note",
            "variant", "batch", "U", "updates/s", "ms/update", "vs torch"
        );
        for r in &self.rows {
            // Against PyTorch at the same batch and the paper's width: what a width buys.
            let py = self.get("pytorch (python)", r.batch, PAPER_HIDDEN);
            let (ups, ms, ratio) = match r.updates_per_s {
                Some(v) => (
                    format!("{v:.1}"),
                    format!("{:.2}", 1000.0 / v),
                    py.map_or("n/a".into(), |p| format!("{:.2}x", v / p)),
                ),
                None => ("n/a".into(), "n/a".into(), "n/a".into()),
            };
            let _ = writeln!(
                s,
                "{:<22} {:>6} {:>6} {:>12} {:>10} {:>9}  {}",
                r.variant, r.batch, r.hidden, ups, ms, ratio, r.note
            );
        }
        let ours = self.get("tch (this learner)", self.batch, self.hidden);
        let py = self.get("pytorch (python)", self.batch, PAPER_HIDDEN);
        let fmt = |v: Option<f64>| v.map_or("n/a".to_owned(), |v| format!("{v:.1}"));
        let ratio = match (ours, py) {
            (Some(a), Some(b)) => format!("{:.2}", a / b),
            _ => "n/a".to_owned(),
        };
        let _ = write!(
            s,
            "updates_per_s={} pytorch_updates_per_s={} ratio={}",
            fmt(ours),
            fmt(py),
            ratio
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_port_runs_and_render_has_the_last_line() {
        let replay = random_replay(2, 64);
        let mut s = StraightSac::new(Device::Cpu, 3e-4).unwrap();
        let mut buf = Vec::new();
        let b = replay.sample(&mut Rng::new(1), 32, Device::Cpu, &mut buf);
        s.update(&b);
        let report = BenchReport {
            rows: vec![
                row("tch (this learner)", 512, 256, Ok(100.0)),
                row("pytorch (python)", 512, 256, Err("pip failed".into())),
            ],
            threads: 2,
            repeat: 1,
            batch: 512,
            hidden: 256,
        };
        let text = report.render();
        assert!(
            text.ends_with("updates_per_s=100.0 pytorch_updates_per_s=n/a ratio=n/a"),
            "{text}"
        );
        assert!(text.contains("pip failed"));
    }
}
