//! `server report --eval DIR`: the paper's Section VI, regenerated from the flights that
//! `deploy/evaluate.sh` wrote with `onboard fly --json` (mean action, final curriculum values,
//! full episodes). One folder per policy under `DIR`, named `LABEL` (a learner's seeds as
//! `NAME-s1`, `NAME-s2`, …: one row per name, mean and minimum over its seeds; the planner's
//! hover points as `planner-hoverK`):
//!
//! | file | flights |
//! |---|---|
//! | `test.jsonl` | the held-out test set (2000 scenarios; `--quick`: 100) |
//! | `ablation.jsonl` | the 100-scenario ablation set (the paper's Table 4) |
//! | `energy-<P>.jsonl` | the ablation set with E_max = P % of 212 kJ, enforced |
//! | `sensing-<S>.jsonl` | the ablation set with ζ_sens scaled by S |
//! | `metrics.jsonl` | the training run's episodes (the training curves), if it had one |
//! | `server.txt` | the training run's summary line (its budget: episodes, updates, wall time) |
//! | `source.txt` | `key=value` lines: run folder, profile, commit, seed, machine |
//!
//! Writes `DIR/report.md` (every table, the paper's figure beside ours, each row's budget)
//! and the pictures beside it; prints the tables and one `report:` line per policy.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use crate::curves::{CurvesError, draw_legend, read_jsonl, register_font};

/// The energy budget E_max of the paper (J); the sweep's levels are shares of it.
pub const E_MAX_J: f64 = 212_000.0;
/// The rate thresholds of the paper's rate sweep (Mbps, Fig. 7c).
pub const RATE_SWEEP_MBPS: [f64; 6] = [10.0, 25.0, 40.0, 55.0, 70.0, 85.0];
/// The pictures a full report draws, in `DIR`.
pub const PICTURES: [&str; 10] = [
    "ee-box.png",
    "rate-cdf.png",
    "sensing-cdf.png",
    "rate-sweep.png",
    "energy-sweep.png",
    "sensing-sweep.png",
    "ee-plane.png",
    "training-curves.png",
    "speed-box.png",
    "speed-cdf.png",
];

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading or drawing failed.
    #[error(transparent)]
    Curves(#[from] CurvesError),
    /// A flight file lacks what the report needs.
    #[error("`{path}`: {reason}")]
    Bad { path: String, reason: String },
    /// The report could not be written.
    #[error("cannot write `{path}`")]
    Write {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Nothing to report on.
    #[error("`{dir}` holds no policy folder with a test.jsonl (run deploy/evaluate.sh first)")]
    Empty { dir: String },
}

/// One episode of `onboard fly --json`.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    pub success: bool,
    pub steps: f64,
    pub ee_mbit_per_j: f64,
    pub mean_speed_mps: f64,
    /// R_m (bit/s) at each CU arrival.
    pub cu_rates_bps: Vec<f64>,
    /// ε at each target arrival; `None` where it is infinite (not illuminated).
    pub sensing_errors: Vec<Option<f64>>,
    /// ‖v_xy‖ of every step, where the file has them (`onboard fly --step-speeds`).
    pub speeds_mps: Vec<f64>,
}

/// The episodes of one flight file and the thresholds it was flown with.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightSet {
    pub flights: Vec<Flight>,
    pub sensing_threshold: f64,
}

fn bad(path: &Path, reason: impl Into<String>) -> ReportError {
    ReportError::Bad {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

/// Reads a `fly --json` file: its episode lines and the sensing threshold of its summary.
pub fn read_flights(path: &Path) -> Result<FlightSet, ReportError> {
    let lines = read_jsonl(path)?;
    let mut flights = Vec::new();
    let mut sensing_threshold = None;
    for (i, l) in lines.iter().enumerate() {
        if let Some(s) = l.get("summary") {
            sensing_threshold = s["sensing_threshold"].as_f64();
            continue;
        }
        let num = |k: &str| {
            l[k].as_f64()
                .ok_or_else(|| bad(path, format!("episode line {}: no number `{k}`", i + 1)))
        };
        let (mut cu, mut sens) = (Vec::new(), Vec::new());
        for a in l["arrivals"].as_array().into_iter().flatten() {
            let node = a["node"]
                .as_u64()
                .ok_or_else(|| bad(path, format!("line {}: an arrival without `node`", i + 1)))?;
            if (node as usize) < shared::NUM_CUS {
                cu.push(a["value"].as_f64().unwrap_or(0.0));
            } else {
                sens.push(a["value"].as_f64());
            }
        }
        flights.push(Flight {
            success: l["outcome"].as_str() == Some("success"),
            steps: num("steps")?,
            ee_mbit_per_j: num("ee_mbit_per_j")?,
            mean_speed_mps: num("mean_speed_mps")?,
            cu_rates_bps: cu,
            sensing_errors: sens,
            speeds_mps: l["speeds_mps"]
                .as_array()
                .map(|v| v.iter().filter_map(Value::as_f64).collect())
                .unwrap_or_default(),
        });
    }
    if flights.is_empty() {
        return Err(bad(path, "no episode lines"));
    }
    Ok(FlightSet {
        flights,
        sensing_threshold: sensing_threshold
            .ok_or_else(|| bad(path, "no summary line with `sensing_threshold`"))?,
    })
}

fn mean(xs: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

/// Mean and the half-width of its normal 95 % confidence interval (1.96 s / √n).
pub fn mean_ci95(xs: &[f64]) -> Option<(f64, f64)> {
    let m = mean(xs.iter().copied())?;
    if xs.len() < 2 {
        return Some((m, 0.0));
    }
    let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64;
    Some((m, 1.96 * (var / xs.len() as f64).sqrt()))
}

/// Wilson's 95 % score interval of a share k / n (stays inside [0, 1] at 0 % and 100 %).
pub fn wilson95(k: usize, n: usize) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let (z, n_f) = (1.96f64, n as f64);
    let p = k as f64 / n_f;
    let d = 1.0 + z * z / n_f;
    let c = (p + z * z / (2.0 * n_f)) / d;
    let h = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / d;
    Some(((c - h).max(0.0), (c + h).min(1.0)))
}

/// A two-sided Mann-Whitney U test (normal approximation with tie correction and continuity
/// correction: the asymptotic method of `scipy.stats.mannwhitneyu`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitney {
    /// U of the first sample.
    pub u: f64,
    pub z: f64,
    pub p_two_sided: f64,
    pub n1: usize,
    pub n2: usize,
}

/// [`MannWhitney`] of `x` against `y` (`None` if either is empty or all values tie).
pub fn mann_whitney(x: &[f64], y: &[f64]) -> Option<MannWhitney> {
    use statrs::distribution::{ContinuousCDF, Normal};
    let (n1, n2) = (x.len(), y.len());
    if n1 == 0 || n2 == 0 {
        return None;
    }
    let mut pooled: Vec<(f64, bool)> = x
        .iter()
        .map(|&v| (v, true))
        .chain(y.iter().map(|&v| (v, false)))
        .collect();
    pooled.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = pooled.len();
    // Average ranks (1-based) over ties; Σ (t³ − t) for the variance.
    let (mut r1, mut ties) = (0.0f64, 0.0f64);
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && pooled[j].0 == pooled[i].0 {
            j += 1;
        }
        let rank = (i + j + 1) as f64 / 2.0;
        let t = (j - i) as f64;
        ties += t * t * t - t;
        r1 += rank * pooled[i..j].iter().filter(|p| p.1).count() as f64;
        i = j;
    }
    let (a, b) = (n1 as f64, n2 as f64);
    let u = r1 - a * (a + 1.0) / 2.0;
    let mu = a * b / 2.0;
    let nn = n as f64;
    let var = a * b / 12.0 * ((nn + 1.0) - ties / (nn * (nn - 1.0)));
    // A NaN variance has no test either.
    if var.is_nan() || var <= 0.0 {
        return None;
    }
    let z = ((u - mu).abs() - 0.5).max(0.0) / var.sqrt() * (u - mu).signum();
    let normal = Normal::standard();
    Some(MannWhitney {
        u,
        z,
        // The survival function keeps the far tail (1 − Φ would round to 0 past z ≈ 8).
        p_two_sided: (2.0 * normal.sf(z.abs())).min(1.0),
        n1,
        n2,
    })
}

impl FlightSet {
    pub fn completion(&self) -> f64 {
        self.flights.iter().filter(|f| f.success).count() as f64 / self.flights.len() as f64
    }
    pub fn ee_all(&self) -> f64 {
        mean(self.flights.iter().map(|f| f.ee_mbit_per_j)).unwrap_or(0.0)
    }
    fn completed(&self) -> impl Iterator<Item = &Flight> {
        self.flights.iter().filter(|f| f.success)
    }
    pub fn ee_completed(&self) -> Option<f64> {
        mean(self.completed().map(|f| f.ee_mbit_per_j))
    }
    pub fn steps_completed(&self) -> Option<f64> {
        mean(self.completed().map(|f| f.steps))
    }
    pub fn mean_speed(&self) -> f64 {
        mean(self.flights.iter().map(|f| f.mean_speed_mps)).unwrap_or(0.0)
    }
    /// Share of CU arrivals at ≥ `threshold_bps` (the paper's rate satisfaction at service
    /// instants; the 10–85 Mbps sweep re-reads the recorded rates).
    pub fn rate_satisfaction(&self, threshold_bps: f64) -> Option<f64> {
        let rates: Vec<f64> = self
            .flights
            .iter()
            .flat_map(|f| f.cu_rates_bps.iter().copied())
            .collect();
        (!rates.is_empty()).then(|| {
            rates.iter().filter(|&&r| r >= threshold_bps).count() as f64 / rates.len() as f64
        })
    }
    /// Share of target arrivals with ε ≤ the file's sensing threshold.
    pub fn sensing_satisfaction(&self) -> Option<f64> {
        let e: Vec<Option<f64>> = self
            .flights
            .iter()
            .flat_map(|f| f.sensing_errors.iter().copied())
            .collect();
        let thr = self.sensing_threshold;
        (!e.is_empty()).then(|| {
            e.iter().filter(|x| x.is_some_and(|v| v <= thr)).count() as f64 / e.len() as f64
        })
    }
}

/// One policy folder.
#[derive(Debug)]
pub struct PolicyRun {
    pub label: String,
    pub dir: PathBuf,
    /// `source.txt`'s `key=value` lines.
    pub source: BTreeMap<String, String>,
    /// The `key=value` pairs of `server.txt`'s summary line.
    pub server: BTreeMap<String, String>,
    pub test: FlightSet,
    pub ablation: Option<FlightSet>,
    /// (share of E_max in %, flights), ascending.
    pub energy: Vec<(u32, FlightSet)>,
    /// (ζ_sens scale, flights), ascending.
    pub sensing: Vec<(f64, FlightSet)>,
    pub metrics: Vec<Value>,
}

/// The row a label belongs to: `td3-s2` → `td3`; anything else is its own row.
pub fn group_of(label: &str) -> &str {
    match label.rsplit_once("-s") {
        Some((g, seed))
            if !g.is_empty() && !seed.is_empty() && seed.bytes().all(|b| b.is_ascii_digit()) =>
        {
            g
        }
        _ => label,
    }
}

/// The planner's hover knob from a `planner-hoverK` label.
fn planner_hover(label: &str) -> Option<u32> {
    label.strip_prefix("planner-hover")?.parse().ok()
}

fn key_values(text: &str) -> BTreeMap<String, String> {
    text.split_whitespace()
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect()
}

/// Reads every policy folder of `dir` (sorted by name).
pub fn read_eval_dir(dir: &Path) -> Result<Vec<PolicyRun>, ReportError> {
    let entries = std::fs::read_dir(dir).map_err(|source| CurvesError::Read {
        path: dir.display().to_string(),
        source,
    })?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("test.jsonl").is_file())
        .collect();
    dirs.sort();
    let mut runs = Vec::new();
    for d in dirs {
        let label = d
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut energy = Vec::new();
        let mut sensing = Vec::new();
        let files = std::fs::read_dir(&d).map_err(|source| CurvesError::Read {
            path: d.display().to_string(),
            source,
        })?;
        for f in files.filter_map(|e| e.ok().map(|e| e.path())) {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let Some(stem) = name.strip_suffix(".jsonl") else {
                continue;
            };
            if let Some(p) = stem.strip_prefix("energy-") {
                let pct = p
                    .parse()
                    .map_err(|_| bad(&f, "energy-<P>: P is not a whole percent"))?;
                energy.push((pct, read_flights(&f)?));
            } else if let Some(s) = stem.strip_prefix("sensing-") {
                let scale: f64 = s
                    .parse()
                    .map_err(|_| bad(&f, "sensing-<S>: S is not a number"))?;
                sensing.push((scale, read_flights(&f)?));
            }
        }
        energy.sort_by_key(|e| e.0);
        sensing.sort_by(|a, b| a.0.total_cmp(&b.0));
        let opt = |name: &str| -> Result<Option<FlightSet>, ReportError> {
            let p = d.join(name);
            if p.is_file() {
                read_flights(&p).map(Some)
            } else {
                Ok(None)
            }
        };
        let text = |name: &str| std::fs::read_to_string(d.join(name)).unwrap_or_default();
        let server_line = text("server.txt");
        let metrics_path = d.join("metrics.jsonl");
        runs.push(PolicyRun {
            test: read_flights(&d.join("test.jsonl"))?,
            ablation: opt("ablation.jsonl")?,
            energy,
            sensing,
            metrics: if metrics_path.is_file() {
                read_jsonl(&metrics_path)?
            } else {
                Vec::new()
            },
            source: text("source.txt")
                .lines()
                .filter_map(|l| l.split_once('='))
                .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
                .collect(),
            server: key_values(
                server_line
                    .lines()
                    .find(|l| l.contains("updates="))
                    .unwrap_or(""),
            ),
            label,
            dir: d,
        });
    }
    if runs.is_empty() {
        return Err(ReportError::Empty {
            dir: dir.display().to_string(),
        });
    }
    Ok(runs)
}

/// The policies of one row (a learner's seeds, or one planner point).
#[derive(Debug)]
pub struct Group<'a> {
    pub name: String,
    pub runs: Vec<&'a PolicyRun>,
}

impl<'a> Group<'a> {
    fn is_planner(&self) -> bool {
        planner_hover(&self.name).is_some()
    }
    /// Per-seed values of `f` on the test set, then their mean and minimum.
    fn over_seeds(&self, f: impl Fn(&FlightSet) -> Option<f64>) -> Option<(f64, f64)> {
        let v: Vec<f64> = self.runs.iter().filter_map(|r| f(&r.test)).collect();
        let m = mean(v.iter().copied())?;
        Some((m, v.iter().copied().fold(f64::INFINITY, f64::min)))
    }
    /// `of` every test flight of every seed, pooled and sorted.
    fn test_values(&self, of: impl Fn(&Flight) -> Vec<f64>) -> Vec<f64> {
        let mut v: Vec<f64> = self
            .runs
            .iter()
            .flat_map(|r| r.test.flights.iter().flat_map(&of))
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }
    /// Every seed's flights of one kind pooled (the sweeps' confidence intervals).
    fn pooled(&self, pick: impl Fn(&'a PolicyRun) -> Option<&'a FlightSet>) -> Option<FlightSet> {
        let sets: Vec<&FlightSet> = self.runs.iter().filter_map(|r| pick(r)).collect();
        let first = sets.first()?;
        Some(FlightSet {
            flights: sets
                .iter()
                .flat_map(|s| s.flights.iter().cloned())
                .collect(),
            sensing_threshold: first.sensing_threshold,
        })
    }
}

/// Rows in first-seen order of the sorted folders, the planner's points last.
pub fn groups(runs: &[PolicyRun]) -> Vec<Group<'_>> {
    let mut out: Vec<Group> = Vec::new();
    for r in runs {
        let g = group_of(&r.label);
        match out.iter_mut().find(|x| x.name == g) {
            Some(x) => x.runs.push(r),
            None => out.push(Group {
                name: g.to_owned(),
                runs: vec![r],
            }),
        }
    }
    out.sort_by_key(|g| (g.is_planner(), planner_hover(&g.name)));
    out
}

/// The paper's figures for a row (quoted from the paper, not ours), by the row's name.
fn paper_main(name: &str) -> &'static str {
    match name {
        "cg-sac" | "default" => "0.72 Mbit/J at 107.6 steps, rate sat. 99.6 %",
        "td3" => "0.21 Mbit/J, > 500 steps, rate sat. 66.4 %",
        "ddpg" => "> 500 steps, rate sat. 41.4 %",
        "ppo" => "319.1 steps, rate sat. 56.4 %",
        "sac" => "completion too low: N/A",
        _ => "",
    }
}

/// Table 4 of the paper (100 scenarios): completion, rate sat., sensing sat., steps, EE.
fn paper_ablation(name: &str) -> &'static str {
    match name {
        "cg-sac" | "default" | "full" => "91.0 % · 99.7 % · 89.9 % · 97.4 · 0.739",
        "no_rate" => "95.0 % · 99.3 % · 93.3 % · 39.1 · 0.613",
        "no_sens" => "14.0 % · 97.8 % · 59.8 % · 597.8 · 0.664",
        "no_ee" => "91.0 % · 99.3 % · 93.5 % · 77.8 · 0.628",
        "no_nav" => "0.0 % · 98.3 % · 86.2 % · 647.4 · 0.675",
        _ => "",
    }
}

fn pct(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{:.1} %", 100.0 * v))
}
fn num(x: Option<f64>, d: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.d$}"))
}
fn mean_min(x: Option<(f64, f64)>, d: usize, percent: bool) -> String {
    match x {
        None => "-".into(),
        Some((m, lo)) if percent => format!("{:.1} % ({:.1})", 100.0 * m, 100.0 * lo),
        Some((m, lo)) => format!("{m:.d$} ({lo:.d$})"),
    }
}

/// The tables, as Markdown (`report.md`) and for the terminal.
pub fn render(groups: &[Group]) -> String {
    let mut t = String::new();
    let n_test = groups.first().map_or(0, |g| g.runs[0].test.flights.len());
    let _ = writeln!(
        t,
        "## Main comparison: {n_test} held-out test scenarios\n\nMean over seeds, the minimum in \
         parentheses; EE and steps over completed missions unless said; satisfaction at the \
         service instants (R_m ≥ 25 Mbps, ε ≤ the sensing threshold). The paper's column is \
         quoted from the paper, not ours.\n"
    );
    let _ = writeln!(
        t,
        "| policy | seeds | completion | EE, all (Mbit/J) | EE, completed | steps, completed | rate sat. | sensing sat. | mean speed (m/s) | paper (quoted) |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|---|");
    for g in groups {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            g.name,
            g.runs.len(),
            mean_min(g.over_seeds(|s| Some(s.completion())), 1, true),
            mean_min(g.over_seeds(|s| Some(s.ee_all())), 3, false),
            mean_min(g.over_seeds(FlightSet::ee_completed), 3, false),
            num(g.over_seeds(FlightSet::steps_completed).map(|x| x.0), 1),
            pct(g.over_seeds(|s| s.rate_satisfaction(25e6)).map(|x| x.0)),
            pct(g.over_seeds(FlightSet::sensing_satisfaction).map(|x| x.0)),
            num(g.over_seeds(|s| Some(s.mean_speed())).map(|x| x.0), 1),
            paper_main(&g.name),
        );
    }

    let _ = writeln!(
        t,
        "\n## Budgets: what each row got\n\n| policy | seed | profile | commit | episodes | updates | wall (s) | machine | run |\n|---|---|---|---|---|---|---|---|---|"
    );
    for g in groups.iter().filter(|g| !g.is_planner()) {
        for r in &g.runs {
            let s = |k: &str| r.source.get(k).map_or("-", String::as_str);
            let v = |k: &str| r.server.get(k).map_or("-", String::as_str);
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.label,
                s("seed"),
                s("profile"),
                s("commit"),
                v("episodes"),
                v("updates"),
                v("wall_s"),
                s("machine"),
                s("run"),
            );
        }
    }

    let with_ablation: Vec<&Group> = groups
        .iter()
        .filter(|g| g.runs.iter().any(|r| r.ablation.is_some()))
        .collect();
    if !with_ablation.is_empty() {
        let n = with_ablation[0]
            .runs
            .iter()
            .find_map(|r| r.ablation.as_ref())
            .map_or(0, |a| a.flights.len());
        let _ = writeln!(
            t,
            "\n## Ablation set ({n} scenarios; the paper's Table 4 columns, seeds pooled)\n\n| policy | completion | rate sat. | sensing sat. | steps, completed | EE, completed | mean speed | paper: completion · rate · sensing · steps · EE (quoted) |\n|---|---|---|---|---|---|---|---|"
        );
        for g in with_ablation {
            let Some(a) = g.pooled(|r| r.ablation.as_ref()) else {
                continue;
            };
            let _ = writeln!(
                t,
                "| {} | {} | {} | {} | {} | {} | {:.1} | {} |",
                g.name,
                pct(Some(a.completion())),
                pct(a.rate_satisfaction(25e6)),
                pct(a.sensing_satisfaction()),
                num(a.steps_completed(), 1),
                num(a.ee_completed(), 3),
                a.mean_speed(),
                paper_ablation(&g.name),
            );
        }
    }

    render_speeds(&mut t, groups);
    let _ = writeln!(
        t,
        "\n## Rate-threshold sweep: share of CU arrivals at or above the threshold (test set)\n"
    );
    let _ = write!(t, "| policy |");
    for m in RATE_SWEEP_MBPS {
        let _ = write!(t, " {m} Mbps |");
    }
    let _ = writeln!(t, "\n|---|{}", "---|".repeat(RATE_SWEEP_MBPS.len()));
    for g in groups {
        let _ = write!(t, "| {} |", g.name);
        for m in RATE_SWEEP_MBPS {
            let _ = write!(
                t,
                " {} |",
                pct(g.over_seeds(|s| s.rate_satisfaction(m * 1e6)).map(|x| x.0))
            );
        }
        let _ = writeln!(t);
    }

    let energy: Vec<&Group> = groups
        .iter()
        .filter(|g| g.runs.iter().any(|r| !r.energy.is_empty()))
        .collect();
    if !energy.is_empty() {
        let _ = writeln!(
            t,
            "\n## Energy-budget sweep (E_max enforced; ablation set, seeds pooled; 95 % intervals: Wilson for completion, normal for the means)\n\n| policy | E_max | completion | EE, all (Mbit/J) | mean speed (m/s) |\n|---|---|---|---|---|"
        );
        for g in energy {
            for (p, set) in energy_levels(g) {
                let n = set.flights.len();
                let k = set.flights.iter().filter(|f| f.success).count();
                let ci = wilson95(k, n).map_or("-".into(), |(lo, hi)| {
                    format!(
                        "{:.1} % [{:.1}, {:.1}]",
                        100.0 * k as f64 / n as f64,
                        100.0 * lo,
                        100.0 * hi
                    )
                });
                let ee: Vec<f64> = set.flights.iter().map(|f| f.ee_mbit_per_j).collect();
                let sp: Vec<f64> = set.flights.iter().map(|f| f.mean_speed_mps).collect();
                let pm = |x: Option<(f64, f64)>, d: usize| {
                    x.map_or("-".into(), |(m, h)| format!("{m:.d$} ± {h:.d$}"))
                };
                let _ = writeln!(
                    t,
                    "| {} | {p} % ({:.0} kJ) | {ci} | {} | {} |",
                    g.name,
                    E_MAX_J * f64::from(p) / 100e3,
                    pm(mean_ci95(&ee), 3),
                    pm(mean_ci95(&sp), 1),
                );
            }
        }
    }

    let sensing: Vec<&Group> = groups
        .iter()
        .filter(|g| g.runs.iter().any(|r| !r.sensing.is_empty()))
        .collect();
    if !sensing.is_empty() {
        let _ = writeln!(
            t,
            "\n## Sensing-channel sweep: sensing satisfaction (completion) per ζ_sens scale (ablation set, seeds pooled)\n"
        );
        let scales: Vec<f64> = sensing[0].runs[0].sensing.iter().map(|s| s.0).collect();
        let _ = write!(t, "| policy |");
        for s in &scales {
            let _ = write!(t, " {s}× |");
        }
        let _ = writeln!(t, "\n|---|{}", "---|".repeat(scales.len()));
        for g in sensing {
            let _ = write!(t, "| {} |", g.name);
            for (_, set) in sensing_levels(g) {
                let _ = write!(
                    t,
                    " {} ({}) |",
                    pct(set.sensing_satisfaction()),
                    pct(Some(set.completion()))
                );
            }
            let _ = writeln!(t);
        }
    }
    t
}

/// The rows' per-step speeds, and a Mann-Whitney U test of each against the full CG-SAC row
/// (the paper tests full against `no_rate`).
fn render_speeds(t: &mut String, groups: &[Group]) {
    let speeds = |g: &Group| g.test_values(|f| f.speeds_mps.clone());
    let reference = groups
        .iter()
        .find(|g| matches!(g.name.as_str(), "cg-sac" | "default" | "full"));
    let ref_speeds = reference.map(speeds);
    let ref_name = reference.map_or("cg-sac (absent)", |g| g.name.as_str());
    let _ = writeln!(
        t,
        "\n## Per-step horizontal speed (test set, every step of every episode, seeds pooled)\n\nMann-Whitney U against the `{ref_name}` row: two-sided, normal approximation with tie and continuity correction.\n\n| policy | steps | median (m/s) | quartiles | mean | U test against {ref_name} |\n|---|---|---|---|---|---|"
    );
    for g in groups {
        let v = speeds(g);
        if v.is_empty() {
            let _ = writeln!(
                t,
                "| {} | 0 | - | - | - | no per-step speeds (fly with --step-speeds) |",
                g.name
            );
            continue;
        }
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        let test = match (&ref_speeds, reference) {
            (Some(r), Some(rg)) if rg.name != g.name => {
                mann_whitney(&v, r).map_or("-".into(), |m| {
                    let p = if m.p_two_sided > 0.0 {
                        format!("{:.2e}", m.p_two_sided)
                    } else {
                        "< 1e-300".to_owned()
                    };
                    format!("z = {:.2}, p = {p} (n = {} / {})", m.z, m.n1, m.n2)
                })
            }
            _ => "-".into(),
        };
        let _ = writeln!(
            t,
            "| {} | {} | {:.1} | {:.1}–{:.1} | {:.1} | {test} |",
            g.name,
            v.len(),
            q(0.5),
            q(0.25),
            q(0.75),
            v.iter().sum::<f64>() / v.len() as f64,
        );
    }
}

fn energy_levels(g: &Group) -> Vec<(u32, FlightSet)> {
    let levels: Vec<u32> = g.runs[0].energy.iter().map(|e| e.0).collect();
    levels
        .into_iter()
        .filter_map(|p| {
            Some((
                p,
                g.pooled(|r| r.energy.iter().find(|e| e.0 == p).map(|e| &e.1))?,
            ))
        })
        .collect()
}

fn sensing_levels(g: &Group) -> Vec<(f64, FlightSet)> {
    let levels: Vec<f64> = g.runs[0].sensing.iter().map(|e| e.0).collect();
    levels
        .into_iter()
        .filter_map(|s| {
            Some((
                s,
                g.pooled(|r| r.sensing.iter().find(|e| e.0 == s).map(|e| &e.1))?,
            ))
        })
        .collect()
}

/// The `report:` lines, one per row.
pub fn key_value_lines(groups: &[Group]) -> String {
    let mut t = String::new();
    for g in groups {
        let mm = |x: Option<(f64, f64)>| {
            x.map_or(("-".to_string(), "-".to_string()), |(m, lo)| {
                (format!("{m:.3}"), format!("{lo:.3}"))
            })
        };
        let (c, cmin) = mm(g.over_seeds(|s| Some(s.completion())));
        let (e, emin) = mm(g.over_seeds(FlightSet::ee_completed));
        let _ = writeln!(
            t,
            "report: policy={} seeds={} completion_mean={c} completion_min={cmin} ee_completed_mean={e} ee_completed_min={emin} steps_completed_mean={} rate_satisfaction={} sensing_satisfaction={}",
            g.name,
            g.runs.len(),
            num(g.over_seeds(FlightSet::steps_completed).map(|x| x.0), 1),
            num(g.over_seeds(|s| s.rate_satisfaction(25e6)).map(|x| x.0), 3),
            num(
                g.over_seeds(FlightSet::sensing_satisfaction).map(|x| x.0),
                3
            ),
        );
    }
    t
}

// ---------------------------------------------------------------------------------------
// Pictures.

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// One curve: points (x, y) with optional intervals (x, lo, y, hi) drawn as error bars.
struct Curve {
    name: String,
    pts: Vec<(f64, f64)>,
    bars: Vec<(f64, f64, f64, f64)>,
    color: RGBColor,
    /// A dashed reference (the planner) rather than a learner.
    dashed: bool,
}

struct Lines<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    curves: Vec<Curve>,
    /// A share: the y axis runs 0..1.
    share: bool,
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

fn draw_lines(area: &Area, p: &Lines) -> Result<(), String> {
    let all = p.curves.iter().flat_map(|c| {
        c.pts
            .iter()
            .copied()
            .chain(c.bars.iter().flat_map(|b| [(b.0, b.1), (b.0, b.3)]))
    });
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in all {
        if x.is_finite() && y.is_finite() {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-9 {
        x1 = x0 + 1.0;
    }
    // A margin, so that points and bars at the ends are not cut.
    let x_pad = (x1 - x0) * 0.03;
    let (x0, x1) = (x0 - x_pad, x1 + x_pad);
    let (y0, y1) = if p.share {
        (0.0, 1.02)
    } else {
        // From 0 for the non-negative quantities drawn here (EE, steps, speed).
        let pad = (y1 - y0).max(1e-9) * 0.08;
        (if y0 >= 0.0 { 0.0 } else { y0 - pad }, y1 + pad)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(p.x_label)
        .y_desc(p.y_label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| e.to_string())?;
    for c in &p.curves {
        let col = c.color;
        let style = col.stroke_width(if c.dashed { 1 } else { 2 });
        let s = if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(c.pts.iter().copied(), 6, 4, style))
                .map_err(|e| e.to_string())?
        } else {
            chart
                .draw_series(LineSeries::new(c.pts.iter().copied(), style))
                .map_err(|e| e.to_string())?
        };
        s.label(c.name.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], col.stroke_width(2)));
        // Markers for the few points of a sweep, not for the hundreds of a CDF or a curve.
        if c.pts.len() <= 30 {
            chart
                .draw_series(
                    c.pts
                        .iter()
                        .map(|&(x, y)| Circle::new((x, y), 3, col.filled())),
                )
                .map_err(|e| e.to_string())?;
        }
        chart
            .draw_series(c.bars.iter().map(|&(x, lo, y, hi)| {
                ErrorBar::new_vertical(x, lo, y, hi, col.stroke_width(1), 8)
            }))
            .map_err(|e| e.to_string())?;
    }
    draw_legend(&mut chart)
}

fn picture(
    out: &Path,
    size: (u32, u32),
    title: &str,
    panels: &[Lines],
    grid: (usize, usize),
) -> Result<(), ReportError> {
    let err = |reason: String| CurvesError::Draw {
        path: out.display().to_string(),
        reason,
    };
    let root = BitMapBackend::new(out, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (head, body) = root.split_vertically(36);
    head.titled(title, ("sans-serif", 20))
        .map_err(|e| err(e.to_string()))?;
    for (cell, p) in body.split_evenly(grid).iter().zip(panels) {
        draw_lines(cell, p).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Empirical CDF points of `xs` (sorted copy), at most ~400 points.
fn cdf(xs: &[f64]) -> Vec<(f64, f64)> {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = xs.len().max(1) as f64;
    let stride = (v.len() / 400).max(1);
    v.iter()
        .enumerate()
        .filter(|(i, _)| i % stride == 0 || *i + 1 == v.len())
        .map(|(i, &x)| (x, (i + 1) as f64 / n))
        .collect()
}

fn learners<'a, 'b>(groups: &'a [Group<'b>]) -> impl Iterator<Item = (usize, &'a Group<'b>)> {
    groups.iter().filter(|g| !g.is_planner()).enumerate()
}

/// The reference planner row drawn beside the learners in the distribution plots: the
/// planner point with the most hover steps at or below 10 (the frontier's short-hover point).
fn reference_planner<'a, 'b>(groups: &'a [Group<'b>]) -> Option<&'a Group<'b>> {
    groups
        .iter()
        .filter(|g| planner_hover(&g.name).is_some_and(|k| k <= 10))
        .max_by_key(|g| planner_hover(&g.name))
}

fn distribution_rows<'a, 'b>(
    groups: &'a [Group<'b>],
) -> Vec<(String, RGBColor, bool, &'a Group<'b>)> {
    let mut rows: Vec<_> = learners(groups)
        .map(|(i, g)| (g.name.clone(), color(i), false, g))
        .collect();
    if let Some(p) = reference_planner(groups) {
        rows.push((p.name.clone(), BLACK, true, p));
    }
    rows
}

/// EE of every completed test mission per row, as a box plot.
fn draw_ee_box(groups: &[Group], out: &Path) -> Result<(), ReportError> {
    draw_box(
        groups,
        out,
        "EE of completed test missions (box: quartiles, whiskers: 5th-95th percentile; n completed)",
        "EE (Mbit/J)",
        |f| {
            if f.success {
                vec![f.ee_mbit_per_j]
            } else {
                vec![]
            }
        },
    )
}

/// Every row's test-set values `of` each flight, pooled over seeds, as a box plot
/// (quartiles, whiskers at the 5th and 95th percentiles).
fn draw_box(
    groups: &[Group],
    out: &Path,
    caption: &str,
    y_label: &str,
    of: impl Fn(&Flight) -> Vec<f64>,
) -> Result<(), ReportError> {
    let err = |reason: String| CurvesError::Draw {
        path: out.display().to_string(),
        reason,
    };
    let rows = distribution_rows(groups);
    let data: Vec<(String, Vec<f64>)> = rows
        .iter()
        .map(|(name, _, _, g)| (name.clone(), g.test_values(&of)))
        .collect();
    let q = |v: &[f64], p: f64| -> f64 {
        if v.is_empty() {
            return 0.0;
        }
        let r = p * (v.len() - 1) as f64;
        let (i, f) = (r.floor() as usize, r - r.floor());
        v[i] + (v[(i + 1).min(v.len() - 1)] - v[i]) * f
    };
    let y_max = data
        .iter()
        .filter_map(|d| d.1.last().copied())
        .fold(0.1, f64::max)
        * 1.1;
    let n = data.len().max(1);
    let root = BitMapBackend::new(out, (200 + 140 * n as u32, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let names: Vec<String> = data
        .iter()
        .map(|d| format!("{} ({})", d.0, d.1.len()))
        .collect();
    let fmt = |x: &f64| -> String {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
            names[i as usize].clone()
        } else {
            String::new()
        }
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 16))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.6..(n as f64 - 0.4), 0.0..y_max)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_labels(n + 1)
        .x_label_formatter(&fmt)
        .disable_x_mesh()
        .y_desc(y_label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (i, ((_, c, _, _), (_, v))) in rows.iter().zip(&data).enumerate() {
        if v.is_empty() {
            continue;
        }
        let x = i as f64;
        let (lo, q1, med, q3, hi) = (q(v, 0.05), q(v, 0.25), q(v, 0.5), q(v, 0.75), q(v, 0.95));
        let col = *c;
        chart
            .draw_series([
                Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], col.mix(0.35).filled()),
                Rectangle::new([(x - 0.3, q1), (x + 0.3, q3)], col.stroke_width(2)),
            ])
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series([
                PathElement::new([(x - 0.3, med), (x + 0.3, med)], col.stroke_width(3)),
                PathElement::new([(x, q3), (x, hi)], col.stroke_width(1)),
                PathElement::new([(x, q1), (x, lo)], col.stroke_width(1)),
                PathElement::new([(x - 0.15, hi), (x + 0.15, hi)], col.stroke_width(1)),
                PathElement::new([(x - 0.15, lo), (x + 0.15, lo)], col.stroke_width(1)),
            ])
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Every row's test-set values `of` each flight as an empirical CDF in one picture.
fn draw_cdf(
    groups: &[Group],
    out: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    of: impl Fn(&Flight) -> Vec<f64>,
) -> Result<(), ReportError> {
    let curves = distribution_rows(groups)
        .into_iter()
        .map(|(name, color, dashed, g)| Curve {
            name,
            pts: cdf(&g.test_values(&of)),
            bars: vec![],
            color,
            dashed,
        })
        .collect();
    let lines = Lines {
        title: "",
        x_label,
        y_label,
        curves,
        share: true,
    };
    picture(out, (1000, 650), title, &[lines], (1, 1))
}

fn draw_cdfs(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    draw_cdf(
        groups,
        &dir.join("rate-cdf.png"),
        "Served rate at CU arrivals (test set), CDF",
        "R_m at arrival (Mbps)",
        "share of CU arrivals",
        |f| f.cu_rates_bps.iter().map(|x| x / 1e6).collect(),
    )?;
    // log10 ε; an infinite ε (target not illuminated) counts in the denominator only.
    draw_cdf(
        groups,
        &dir.join("sensing-cdf.png"),
        "Sensing-error surrogate at target arrivals (test set), CDF",
        "log10 ε at arrival",
        "share of target arrivals",
        |f| {
            f.sensing_errors
                .iter()
                .map(|x| x.map_or(f64::INFINITY, f64::log10))
                .collect()
        },
    )
}

fn draw_rate_sweep(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    let curves = distribution_rows(groups)
        .into_iter()
        .map(|(name, c, dashed, g)| Curve {
            name,
            pts: RATE_SWEEP_MBPS
                .iter()
                .filter_map(|&m| Some((m, g.over_seeds(|s| s.rate_satisfaction(m * 1e6))?.0)))
                .collect(),
            bars: vec![],
            color: c,
            dashed,
        })
        .collect();
    picture(
        &dir.join("rate-sweep.png"),
        (1000, 650),
        "Communication satisfaction against the rate threshold (recorded arrival rates, test set)",
        &[Lines {
            title: "",
            x_label: "rate threshold (Mbps)",
            y_label: "share of CU arrivals at or above it",
            curves,
            share: true,
        }],
        (1, 1),
    )
}

fn draw_energy_sweep(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    let rows: Vec<(usize, &Group)> = learners(groups)
        .filter(|(_, g)| g.runs.iter().any(|r| !r.energy.is_empty()))
        .collect();
    let mut panels: Vec<Lines> = Vec::new();
    for (title, y_label, share) in [
        ("completion (Wilson 95 %)", "completion", true),
        ("EE, all missions (95 % CI)", "EE (Mbit/J)", false),
        ("mean speed (95 % CI)", "speed (m/s)", false),
    ] {
        let curves = rows
            .iter()
            .map(|(i, g)| {
                let lv = energy_levels(g);
                let mut pts = Vec::new();
                let mut bars = Vec::new();
                for (p, set) in &lv {
                    let x = f64::from(*p);
                    let (y, lo, hi) = if share {
                        let k = set.flights.iter().filter(|f| f.success).count();
                        let (lo, hi) = wilson95(k, set.flights.len()).unwrap_or((0.0, 0.0));
                        (set.completion(), lo, hi)
                    } else {
                        let xs: Vec<f64> = set
                            .flights
                            .iter()
                            .map(|f| {
                                if title.starts_with("EE") {
                                    f.ee_mbit_per_j
                                } else {
                                    f.mean_speed_mps
                                }
                            })
                            .collect();
                        let (m, h) = mean_ci95(&xs).unwrap_or((0.0, 0.0));
                        (m, m - h, m + h)
                    };
                    pts.push((x, y));
                    bars.push((x, lo, y, hi));
                }
                Curve {
                    name: g.name.clone(),
                    pts,
                    bars,
                    color: color(*i),
                    dashed: false,
                }
            })
            .collect();
        panels.push(Lines {
            title,
            x_label: "E_max (% of 212 kJ)",
            y_label,
            curves,
            share,
        });
    }
    picture(
        &dir.join("energy-sweep.png"),
        (1500, 520),
        "Energy-budget sweep (E_max enforced, ablation set)",
        &panels,
        (1, 3),
    )
}

fn draw_sensing_sweep(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    let curves = learners(groups)
        .filter(|(_, g)| g.runs.iter().any(|r| !r.sensing.is_empty()))
        .map(|(i, g)| Curve {
            name: g.name.clone(),
            pts: sensing_levels(g)
                .iter()
                .filter_map(|(s, set)| Some((*s, set.sensing_satisfaction()?)))
                .collect(),
            bars: vec![],
            color: color(i),
            dashed: false,
        })
        .collect();
    picture(
        &dir.join("sensing-sweep.png"),
        (1000, 650),
        "Sensing satisfaction against the sensing-channel scale (ablation set)",
        &[Lines {
            title: "",
            x_label: "ζ_sens scale",
            y_label: "share of target arrivals with ε ≤ Γ",
            curves,
            share: true,
        }],
        (1, 1),
    )
}

/// Per-step horizontal speeds of every row (test set, every step of every episode): a box
/// plot and a CDF.
fn draw_speeds(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    draw_box(
        groups,
        &dir.join("speed-box.png"),
        "Per-step horizontal speed, test set (box: quartiles, whiskers: 5th-95th percentile; n steps)",
        "speed (m/s)",
        |f| f.speeds_mps.clone(),
    )?;
    draw_cdf(
        groups,
        &dir.join("speed-cdf.png"),
        "Per-step horizontal speed, test set, CDF (V_eco = 24.7 m/s)",
        "speed (m/s)",
        "share of steps",
        |f| f.speeds_mps.clone(),
    )
}

/// Each row's (steps, EE) on completed test missions, mean over seeds with the seeds' range
/// as bars, against the planner's hover points (the frontier); the paper's point, quoted.
fn draw_plane(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    let mut frontier: Vec<(f64, f64)> = groups
        .iter()
        .filter(|g| g.is_planner())
        .filter_map(|g| {
            Some((
                g.over_seeds(FlightSet::steps_completed)?.0,
                g.over_seeds(FlightSet::ee_completed)?.0,
            ))
        })
        .collect();
    frontier.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut curves = vec![Curve {
        name: "mission planner over its hover knob (the frontier)".into(),
        pts: frontier,
        bars: vec![],
        color: BLACK,
        dashed: true,
    }];
    for (i, g) in learners(groups) {
        let per: Vec<(f64, f64)> = g
            .runs
            .iter()
            .filter_map(|r| Some((r.test.steps_completed()?, r.test.ee_completed()?)))
            .collect();
        let (Some(sx), Some(sy)) = (mean(per.iter().map(|p| p.0)), mean(per.iter().map(|p| p.1)))
        else {
            continue;
        };
        let lo = per.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let hi = per.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        curves.push(Curve {
            name: format!("{} ({} seeds; bar: their EE range)", g.name, per.len()),
            pts: vec![(sx, sy)],
            bars: vec![(sx, lo, sy, hi)],
            color: color(i),
            dashed: false,
        });
    }
    curves.push(Curve {
        name: "the paper's CG-SAC, 0.72 Mbit/J at 107.6 steps (quoted, not ours)".into(),
        pts: vec![(107.6, 0.72)],
        bars: vec![],
        color: RGBColor(120, 120, 120),
        dashed: false,
    });
    picture(
        &dir.join("ee-plane.png"),
        (1000, 700),
        "EE against steps, completed test missions",
        &[Lines {
            title: "",
            x_label: "steps (mean over completed missions)",
            y_label: "EE (Mbit/J)",
            curves,
            share: false,
        }],
        (1, 1),
    )
}

/// A trailing mean over `window` episodes of `key`, at most ~300 points.
fn smoothed(lines: &[Value], key: &str, window: usize) -> Vec<(f64, f64)> {
    // x: the line's `episode` (a thinned log keeps its episode numbers), else its index.
    let v: Vec<(f64, f64)> = lines
        .iter()
        .enumerate()
        .filter_map(|(i, l)| Some((l["episode"].as_f64().unwrap_or(i as f64), l[key].as_f64()?)))
        .collect();
    let stride = (v.len() / 300).max(1);
    let mut out = Vec::new();
    let mut sum = 0.0;
    for (i, (episode, x)) in v.iter().enumerate() {
        sum += x;
        if i >= window {
            sum -= v[i - window].1;
        }
        if i % stride == 0 || i + 1 == v.len() {
            out.push((*episode, sum / (i + 1).min(window) as f64));
        }
    }
    out
}

/// The paper's Fig. 5: served nodes, EE, steps and speed against the training episode, every
/// learner on one chart (each row's first seed; trailing mean over 100 logged episodes).
fn draw_training(groups: &[Group], dir: &Path) -> Result<(), ReportError> {
    let rows: Vec<(usize, &PolicyRun, &str)> = learners(groups)
        .filter_map(|(i, g)| {
            g.runs
                .iter()
                .find(|r| !r.metrics.is_empty())
                .map(|r| (i, *r, g.name.as_str()))
        })
        .collect();
    let panel = |title: &'static str, key: &str, y_label: &'static str| Lines {
        title,
        x_label: "training episode",
        y_label,
        curves: rows
            .iter()
            .map(|(i, r, name)| Curve {
                name: (*name).to_owned(),
                pts: smoothed(&r.metrics, key, 100),
                bars: vec![],
                color: color(*i),
                dashed: false,
            })
            .collect(),
        share: false,
    };
    picture(
        &dir.join("training-curves.png"),
        (1400, 900),
        "Training curves (trailing mean over 100 logged episodes; training episodes are cut at the profile's step limit)",
        &[
            panel("served nodes per episode", "served", "served nodes"),
            panel("energy efficiency", "ee_mbit_per_j", "EE (Mbit/J)"),
            panel("steps per episode", "steps", "steps"),
            panel("mean horizontal speed", "mean_speed_mps", "speed (m/s)"),
        ],
        (2, 2),
    )
}

/// What `server report` wrote.
#[derive(Debug)]
pub struct Report {
    pub markdown: PathBuf,
    pub pictures: Vec<PathBuf>,
    /// The tables and `report:` lines, for the terminal.
    pub text: String,
}

/// Reads `dir`, writes `dir/report.md` and the pictures.
pub fn report(dir: &Path, command: &str) -> Result<Report, ReportError> {
    let runs = read_eval_dir(dir)?;
    let groups = groups(&runs);
    let tables = render(&groups);
    let kv = key_value_lines(&groups);
    register_font()?;
    draw_ee_box(&groups, &dir.join("ee-box.png"))?;
    draw_cdfs(&groups, dir)?;
    draw_rate_sweep(&groups, dir)?;
    draw_energy_sweep(&groups, dir)?;
    draw_sensing_sweep(&groups, dir)?;
    draw_plane(&groups, dir)?;
    draw_training(&groups, dir)?;
    draw_speeds(&groups, dir)?;
    let pictures: Vec<PathBuf> = PICTURES.iter().map(|p| dir.join(p)).collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Evaluation report\n\nRegenerate: `{command}`. Flights: `onboard fly --json`, mean action, final curriculum values, full 800-step episodes; the learners' budgets are in the Budgets table, and every figure of the paper is quoted, not ours.\n"
    );
    md.push_str(&tables);
    let _ = writeln!(md, "\n## Pictures\n");
    for p in PICTURES {
        let _ = writeln!(md, "![{p}]({p})");
    }
    let _ = writeln!(md, "\n## Summary lines\n\n```\n{kv}```");
    let markdown = dir.join("report.md");
    std::fs::write(&markdown, md).map_err(|source| ReportError::Write {
        path: markdown.display().to_string(),
        source,
    })?;
    Ok(Report {
        markdown,
        pictures,
        text: format!("{tables}\n{kv}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_group_and_planners_do_not() {
        assert_eq!(group_of("td3-s2"), "td3");
        assert_eq!(group_of("cg-sac-s10"), "cg-sac");
        assert_eq!(group_of("planner-hover10"), "planner-hover10");
        assert_eq!(group_of("no_sens"), "no_sens");
        assert_eq!(group_of("-s1"), "-s1");
        assert_eq!(planner_hover("planner-hover30"), Some(30));
    }

    #[test]
    fn intervals_by_hand() {
        // Wilson at 0 of 10: [0, 0.2775] (z = 1.96).
        let (lo, hi) = wilson95(0, 10).unwrap();
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 1e-3, "{hi}");
        // 50 of 100: 0.5 ± 0.0962 → [0.4038, 0.5962].
        let (lo, hi) = wilson95(50, 100).unwrap();
        assert!((lo - 0.4038).abs() < 1e-3 && (hi - 0.5962).abs() < 1e-3);
        // Mean of 1..=4 = 2.5, s = 1.2910, half-width 1.96 · s / 2 = 1.2652.
        let (m, h) = mean_ci95(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((m - 2.5).abs() < 1e-12 && (h - 1.2652).abs() < 1e-3, "{h}");
        assert_eq!(wilson95(0, 0), None);
    }

    #[test]
    fn mann_whitney_by_hand() {
        // [1, 2, 3] against [4, 5, 6]: U = 0, μ = 4.5, σ² = 9/12 · 7 = 5.25,
        // z = (4.5 − 0.5) / 2.2913 = 1.7457, p = 2 (1 − Φ(z)) = 0.0809.
        let m = mann_whitney(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]).unwrap();
        assert_eq!(m.u, 0.0);
        assert!((m.p_two_sided - 0.0809).abs() < 1e-3, "{m:?}");
        // Ties: [1, 2, 2, 3] against [2, 3, 3, 4]: ranks 1, 3, 3, 6 → R1 = 13, U = 3;
        // μ = 8, Σ(t³ − t) = 48, σ² = 16/12 · (9 − 48/56) = 10.857, z = 4.5 / 3.2950 = 1.3657,
        // p = 0.1720.
        let m = mann_whitney(&[1.0, 2.0, 2.0, 3.0], &[2.0, 3.0, 3.0, 4.0]).unwrap();
        assert_eq!(m.u, 3.0);
        assert!((m.p_two_sided - 0.1720).abs() < 1e-3, "{m:?}");
        assert!(mann_whitney(&[], &[1.0]).is_none() && mann_whitney(&[1.0], &[1.0]).is_none());
    }

    fn write_set(dir: &Path, name: &str, successes: usize, n: usize, rate: f64) {
        let mut s = String::new();
        for i in 0..n {
            let ok = i < successes;
            let _ = writeln!(
                s,
                r#"{{"episode":{i},"outcome":"{}","steps":{},"served":6,"bits":1.0,"energy_j":1.0,"ee_mbit_per_j":{},"mean_speed_mps":20.0,"speeds_mps":[18.0,20.0,{}.5],"episode_return":0.0,"arrivals":[{{"node":0,"value":{rate},"met":true,"step":3}},{{"node":4,"value":5e9,"met":true,"step":9}},{{"node":5,"value":null,"met":false,"step":12}}]}}"#,
                if ok { "success" } else { "timeout" },
                80 + i,
                0.3 + 0.01 * i as f64,
                20 + i
            );
        }
        let _ = writeln!(
            s,
            r#"{{"summary":{{"sensing_threshold":1e10,"episodes":{n}}}}}"#
        );
        std::fs::create_dir_all(dir).unwrap();
        std::fs::write(dir.join(name), s).unwrap();
    }

    #[test]
    fn tables_figures_and_pictures_from_flight_files() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        for (label, k) in [("td3-s1", 3), ("td3-s2", 1)] {
            let p = d.join(label);
            write_set(&p, "test.jsonl", k, 4, 30e6);
            write_set(&p, "ablation.jsonl", k, 4, 30e6);
            for pct in [100, 56] {
                write_set(&p, &format!("energy-{pct}.jsonl"), k, 4, 30e6);
            }
            for s in ["0.3", "3.0"] {
                write_set(&p, &format!("sensing-{s}.jsonl"), k, 4, 30e6);
            }
            std::fs::write(
                p.join("server.txt"),
                "episodes=10 env_steps=5 updates=77 wall_s=1.0\n",
            )
            .unwrap();
            std::fs::write(p.join("source.txt"), "profile=td3\nseed=1\n").unwrap();
            std::fs::write(
                p.join("metrics.jsonl"),
                r#"{"served":2,"ee_mbit_per_j":0.2,"steps":100,"mean_speed_mps":20.0}
{"served":4,"ee_mbit_per_j":0.3,"steps":90,"mean_speed_mps":21.0}
"#,
            )
            .unwrap();
        }
        for k in [0, 10] {
            write_set(
                &d.join(format!("planner-hover{k}")),
                "test.jsonl",
                4,
                4,
                90e6,
            );
        }
        let r = report(d, "test").unwrap();
        // td3: completion 75 % and 25 % → mean 50 %, min 25 %.
        assert!(r.text.contains("| td3 | 2 | 50.0 % (25.0) |"), "{}", r.text);
        assert!(
            r.text
                .contains("report: policy=td3 seeds=2 completion_mean=0.500 completion_min=0.250"),
            "{}",
            r.text
        );
        // Sensing satisfaction: one of the two target arrivals meets ε ≤ 1e10 (the other is
        // infinite); rate satisfaction at 25 Mbps: all, at 40 Mbps none.
        assert!(r.text.contains("sensing_satisfaction=0.500"), "{}", r.text);
        assert!(
            r.text.contains("| td3 | 100.0 % | 100.0 % | 0.0 % |"),
            "{}",
            r.text
        );
        assert!(r.text.contains("| td3-s1 | 1 | td3 |"), "{}", r.text);
        assert!(r.text.contains("| 77 |"), "{}", r.text);
        // Per-step speeds: 2 seeds × 4 episodes × 3 steps; no CG-SAC row to test against.
        assert!(r.text.contains("| td3 | 24 | 20.0 |"), "{}", r.text);
        assert!(
            r.text.contains("U test against cg-sac (absent)"),
            "{}",
            r.text
        );
        // The planner rows come last, and every picture is a non-empty PNG.
        let main = r.text.split("## Budgets").next().unwrap();
        assert!(main.find("planner-hover0").unwrap() > main.find("| td3 |").unwrap());
        for p in &r.pictures {
            let bytes = std::fs::read(p).unwrap();
            assert!(
                bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"),
                "{}",
                p.display()
            );
        }
        assert!(
            std::fs::read_to_string(&r.markdown)
                .unwrap()
                .contains("![ee-plane.png]")
        );
        // Bad input names the file.
        std::fs::write(d.join("td3-s1/energy-x.jsonl"), "").unwrap();
        let e = report(d, "test").unwrap_err().to_string();
        assert!(e.contains("energy-x.jsonl"), "{e}");
    }
}
