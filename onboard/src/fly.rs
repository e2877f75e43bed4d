//! `onboard fly`: evaluation episodes with the deterministic mean action (spec §4), on
//! the seeded test set or on scenarios from a file, with no server present; or the same
//! episodes flown by the non-learned mission planner (`--policy planner --hover K`), the
//! yardstick a learner must beat, through the same loop and metrics.

use crate::actor_loop::EpisodeRunner;
use crate::latency::LatencyRecorder;
use crate::policy::ActorPolicy;
use crate::trace::{ScenarioSpec, TraceError, scenario_spec};
use proto::ExplorationMode;
use proto::actor::ActorError;
use serde::{Deserialize, Serialize};
use shared::planner::grid::PlannerKnobs;
use shared::planner::rollout::{RolloutPlanner, RolloutSettings};
use shared::planner::{MissionPlanner, PlannerSettings};
use shared::{
    Ablation, Arrival, ConfigError, EpisodeReport, EvalSummary, Interference, Outcome, Preset,
    Scenario, ScenarioSet, Task,
};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    #[error("cannot load actor weights from `{path}`")]
    Weights {
        path: String,
        #[source]
        source: ActorError,
    },
    #[error("cannot read scenario file `{path}`")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario file `{path}` line {line}")]
    Line {
        path: String,
        line: usize,
        #[source]
        source: TraceError,
    },
    #[error("scenario file `{0}` holds no scenarios")]
    Empty(String),
    #[error("world model refused the settings")]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Usage(&'static str),
    #[error("{flag} {value}: {reason}")]
    PlannerSetting {
        flag: &'static str,
        value: f64,
        reason: String,
    },
    #[error("--scenarios {asked}: the {set} set holds {size} scenarios")]
    SetTooSmall {
        set: &'static str,
        size: usize,
        asked: usize,
    },
    #[error("writing results failed")]
    Write(#[from] std::io::Error),
}

/// Where the evaluation scenarios come from.
#[derive(Debug, Clone)]
pub enum ScenarioSource {
    /// The first `count` scenarios of a seeded set (the test set by default).
    Set { set: ScenarioSet, count: usize },
    /// One JSON object per line, the `onboard trace` input without `actions`.
    File(PathBuf),
}

/// Task overrides for the paper's sweeps (energy budget, sensing channel).
#[derive(Debug, Clone, Default)]
pub struct TaskOverrides {
    pub enforce_energy: Option<bool>,
    pub e_max_j: Option<f64>,
    pub sensing_scale: Option<f64>,
}

/// The slowest the EE-priced planner flies between nodes unless `--ee-floor` says otherwise
/// (m/s; `[demonstrations] ee_floor_mps` has the same default).
pub const DEFAULT_EE_FLOOR_MPS: f64 = shared::planner::grid::DEFAULT_EE_FLOOR_MPS;

/// Who flies.
#[derive(Debug, Clone, PartialEq)]
pub enum FlyPolicy {
    /// An exported actor, with its mean action.
    Actor { weights: PathBuf },
    /// [`shared::planner::MissionPlanner`] with these settings (the same ones a profile's
    /// `[demonstrations]` describes).
    Planner(PlannerSettings),
    /// That planner improved by one step of rollout in the world model
    /// ([`shared::planner::rollout`]): the server-side teacher, flown here to measure it.
    Rollout(PlannerSettings, RolloutSettings),
}

impl FlyPolicy {
    /// The evaluation suite's planner: V_eco cruise, [`shared::planner::SENSING_MARGIN`].
    pub fn planner(hover_steps: u32) -> Self {
        FlyPolicy::Planner(PlannerSettings::new(hover_steps))
    }
}

#[derive(Debug, Clone)]
pub struct FlyOptions {
    pub policy: FlyPolicy,
    pub source: ScenarioSource,
    /// World preset; `None`: the one recorded in the weights file, else `paper`.
    pub preset: Option<Preset>,
    pub ablation: Ablation,
    pub overrides: TaskOverrides,
    /// One JSON line per episode, then a summary line.
    pub json: bool,
    /// Episode lines carry every step's horizontal speed (`speeds_mps`).
    pub step_speeds: bool,
    /// Rate threshold for the satisfaction share (25 Mbps in the paper).
    pub rate_threshold_bps: f64,
    /// Sensing threshold for the satisfaction share (1e10 in the paper).
    pub sensing_threshold: f64,
}

impl FlyOptions {
    /// The options `onboard fly`'s flags describe; flags that do not go together are named.
    pub fn from_args(a: crate::cli::FlyArgs) -> Result<Self, FlyError> {
        use crate::cli::PolicyArg;
        let planner_flags = a.hover.is_some()
            || a.cruise_mps.is_some()
            || a.sensing_margin.is_some()
            || a.ee_price.is_some()
            || a.target_radius_share.is_some()
            || a.sensing_lead_m.is_some()
            || a.rollout;
        let policy = match (a.policy, a.weights, planner_flags) {
            (PolicyArg::Actor, Some(weights), false) => FlyPolicy::Actor { weights },
            (PolicyArg::Actor, None, _) => {
                return Err(FlyError::Usage(
                    "--weights FILE is required with --policy actor (the default)",
                ));
            }
            (PolicyArg::Actor, Some(_), true) => {
                return Err(FlyError::Usage(
                    "--hover, --cruise-mps, --sensing-margin, --ee-price, --target-radius-share, --sensing-lead-m and --rollout apply to --policy planner only",
                ));
            }
            (PolicyArg::Planner, None, _) => {
                // The one check the planner grid's points go through too.
                let knobs = PlannerKnobs {
                    hover: a.hover,
                    cruise_mps: a.cruise_mps,
                    sensing_margin: a.sensing_margin,
                    ee_price_mbit_per_j: a.ee_price,
                    ee_floor_mps: a.ee_floor,
                    target_radius_share: a.target_radius_share,
                    sensing_lead_m: a.sensing_lead_m,
                };
                let settings = knobs.settings().map_err(|e| FlyError::PlannerSetting {
                    flag: e.flag,
                    value: e.value,
                    reason: e.reason,
                })?;
                if a.rollout {
                    let mut rollout = RolloutSettings::default();
                    if let Some(price) = a.rollout_step_price {
                        rollout.step_price_mbit_per_j = price;
                    }
                    rollout
                        .validate()
                        .map_err(|(_, reason)| FlyError::PlannerSetting {
                            flag: "--rollout-step-price",
                            value: rollout.step_price_mbit_per_j,
                            reason,
                        })?;
                    FlyPolicy::Rollout(settings, rollout)
                } else {
                    FlyPolicy::Planner(settings)
                }
            }
            (PolicyArg::Planner, Some(_), _) => {
                return Err(FlyError::Usage("--weights applies to --policy actor only"));
            }
        };
        let set = a.set;
        if let Some(size) = set.size()
            && a.scenario_file.is_none()
            && a.scenarios > size
        {
            return Err(FlyError::SetTooSmall {
                set: set.name(),
                size,
                asked: a.scenarios,
            });
        }
        Ok(FlyOptions {
            policy,
            source: match a.scenario_file {
                Some(f) => ScenarioSource::File(f),
                None => ScenarioSource::Set {
                    set,
                    count: a.scenarios,
                },
            },
            preset: a.preset,
            ablation: a.ablation,
            overrides: TaskOverrides {
                enforce_energy: a.enforce_energy.then_some(true),
                e_max_j: a.e_max_j,
                sensing_scale: a.sensing_scale,
            },
            json: a.json,
            step_speeds: a.step_speeds,
            rate_threshold_bps: a.rate_threshold_bps,
            sensing_threshold: a.sensing_threshold,
        })
    }
}

/// One line of `fly --scenario-file`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioLine {
    cus: Vec<Vec<f64>>,
    targets: Vec<Vec<f64>>,
    #[serde(default)]
    start: Option<Vec<f64>>,
    #[serde(default)]
    task: Option<Task>,
    #[serde(default)]
    preset: Option<String>,
    #[serde(default)]
    ablation: Option<String>,
    #[serde(default)]
    interference: Option<String>,
}

/// One line of a scenario file: the scenario, and the world fields the line names itself
/// (`None` where it leaves them to the flags and the weights file).
#[derive(Debug, Clone)]
pub struct FileScenario {
    pub spec: ScenarioSpec,
    pub preset: Option<Preset>,
    pub interference: Option<Interference>,
}

/// Read a scenario file: one JSON object per line (blank lines skipped).
pub fn read_scenario_file(path: &Path) -> Result<Vec<FileScenario>, FlyError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| FlyError::Read {
        path: p.clone(),
        source,
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let err = |source| FlyError::Line {
            path: p.clone(),
            line: i + 1,
            source,
        };
        let l: ScenarioLine = serde_json::from_str(line).map_err(|e| err(TraceError::Json(e)))?;
        let spec = scenario_spec(
            &l.cus,
            &l.targets,
            l.start.as_deref(),
            l.task,
            l.preset.as_deref(),
            l.ablation.as_deref(),
            l.interference.as_deref(),
        )
        .map_err(err)?;
        out.push(FileScenario {
            preset: l.preset.is_some().then_some(spec.preset),
            interference: l.interference.is_some().then_some(spec.interference),
            spec,
        });
    }
    if out.is_empty() {
        return Err(FlyError::Empty(p));
    }
    Ok(out)
}

/// One episode line of `fly --json`.
#[derive(Debug, Serialize)]
pub struct EpisodeLine<'a> {
    pub episode: usize,
    pub outcome: Outcome,
    pub steps: u32,
    pub served: u32,
    pub bits: f64,
    pub energy_j: f64,
    pub ee_mbit_per_j: f64,
    pub mean_speed_mps: f64,
    pub episode_return: f64,
    pub arrivals: &'a [Arrival],
    /// ‖v_xy‖ of every step (`--step-speeds` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speeds_mps: Option<&'a [f64]>,
}

/// The summary line of `fly --json`.
#[derive(Debug, Serialize)]
pub struct FlySummary {
    #[serde(flatten)]
    pub eval: EvalSummary,
    /// `actor` or `planner`.
    pub policy: &'static str,
    /// The planner's hover knob (absent for an actor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hover_steps: Option<u32>,
    /// The planner's cruise speed, m/s (absent for an actor and for V_eco).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cruise_mps: Option<f64>,
    /// The planner's factor on the sensing power that just meets Γ (absent for an actor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensing_margin: Option<f64>,
    /// The planner's EE price for its transit speed, Mbit/J (absent for an actor and for a
    /// constant cruise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ee_price_mbit_per_j: Option<f64>,
    /// The slowest that law flies between nodes, m/s (absent with it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ee_floor_mps: Option<f64>,
    /// The planner's share of a target's service radius it aims at (absent for an actor and
    /// for a planner that aims at the targets).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_radius_share: Option<f64>,
    /// How far before a target's service sphere the planner switches its sensing power on,
    /// m (absent for an actor and for a planner without a lead).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensing_lead_m: Option<f64>,
    /// With `policy = "planner_rollout"`: the rollout's step price, Mbit/J per step.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rollout_step_price_mbit_per_j: Option<f64>,
    pub weights_version: u64,
    pub kernel: &'static str,
    pub forward_p50_us: f64,
    pub forward_p99_us: f64,
    pub forward_max_us: f64,
}

/// Results of a fly run (also returned to callers such as the training job).
#[derive(Debug)]
pub struct FlyResult {
    pub reports: Vec<EpisodeReport>,
    pub summary: FlySummary,
}

/// One episode to fly: its scenario and task, and the world it is flown in.
struct Planned {
    scenario: Scenario,
    task: Task,
    ablation: Ablation,
    preset: Preset,
    interference: Interference,
}

/// Build the list of episodes to fly. A scenario file's line may name its own preset and
/// interference; those win over the flags for that line.
fn plan(opts: &FlyOptions) -> Result<Vec<Planned>, FlyError> {
    let preset = opts.preset.unwrap_or_default();
    let world = preset.world();
    let apply = |mut t: Task| {
        if let Some(v) = opts.overrides.enforce_energy {
            t.enforce_energy = v;
        }
        if let Some(v) = opts.overrides.e_max_j {
            t.e_max_j = v;
        }
        if let Some(v) = opts.overrides.sensing_scale {
            t.sensing_scale = v;
        }
        t.validate().map(|()| t)
    };
    match &opts.source {
        ScenarioSource::Set { set, count } => {
            let task = apply(Task::final_for(&world))?;
            Ok((0..*count as u64)
                .map(|i| Planned {
                    scenario: Scenario::from_set(*set, i, &world.area, &world.scenario),
                    task,
                    ablation: opts.ablation,
                    preset,
                    interference: world.channel.interference,
                })
                .collect())
        }
        ScenarioSource::File(path) => read_scenario_file(path)?
            .into_iter()
            .map(|s| {
                let preset = s.preset.unwrap_or(preset);
                Ok(Planned {
                    task: apply(s.spec.task)?,
                    scenario: s.spec.scenario,
                    ablation: s.spec.ablation,
                    preset,
                    interference: s
                        .interference
                        .unwrap_or(preset.world().channel.interference),
                })
            })
            .collect(),
    }
}

/// Who decides each step: the actor's mean action, or the planner on the world state.
enum Pilot<'a> {
    Actor(&'a mut ActorPolicy),
    Planner(MissionPlanner),
    Rollout(Box<RolloutPlanner>),
}

/// Fly `policy` over the planned scenarios with the mean action.
pub fn fly_policy(
    policy: &mut ActorPolicy,
    opts: &FlyOptions,
    out: impl Write,
) -> Result<FlyResult, FlyError> {
    fly_with(Pilot::Actor(policy), opts, out)
}

/// Fly the mission planner over the planned scenarios.
pub fn fly_planner(
    planner: MissionPlanner,
    opts: &FlyOptions,
    out: impl Write,
) -> Result<FlyResult, FlyError> {
    fly_with(Pilot::Planner(planner), opts, out)
}

fn fly_with(
    mut pilot: Pilot,
    opts: &FlyOptions,
    mut out: impl Write,
) -> Result<FlyResult, FlyError> {
    let plan = plan(opts)?;
    let mut latency = LatencyRecorder::new();
    let mut reports = Vec::with_capacity(plan.len());
    let mut runner: Option<(Preset, Interference, EpisodeRunner)> = None;
    for (i, p) in plan.into_iter().enumerate() {
        // (Re)build the world where a line asks for another preset or interference.
        if runner
            .as_ref()
            .is_none_or(|(pr, int, _)| (*pr, *int) != (p.preset, p.interference))
        {
            let mut world = p.preset.world();
            world.channel.interference = p.interference;
            runner = Some((
                p.preset,
                p.interference,
                EpisodeRunner::new(world, p.ablation, 0)?,
            ));
        }
        let (_, _, runner) = runner.as_mut().expect("built above");
        runner.set_ablation(p.ablation);
        runner.begin(p.scenario, p.task, ExplorationMode::Mean)?;
        while runner.is_running() {
            let t0 = Instant::now();
            let (a, lp) = match &mut pilot {
                Pilot::Actor(policy) => runner.act(policy),
                Pilot::Planner(planner) => (planner.act(runner.env()).map(|x| x as f32), 0.0),
                Pilot::Rollout(rollout) => (rollout.act(runner.env()).map(|x| x as f32), 0.0),
            };
            latency.record(t0.elapsed());
            runner.apply(a, lp);
        }
        let r = runner.report();
        if opts.json {
            let line = EpisodeLine {
                episode: i,
                outcome: r.outcome,
                steps: r.steps,
                served: r.served,
                bits: r.bits,
                energy_j: r.energy_j,
                ee_mbit_per_j: r.ee_mbit_per_j,
                mean_speed_mps: r.mean_speed_mps,
                episode_return: r.episode_return,
                arrivals: &r.arrivals,
                speeds_mps: opts.step_speeds.then_some(r.speeds_mps.as_slice()),
            };
            serde_json::to_writer(&mut out, &line).map_err(std::io::Error::from)?;
            out.write_all(b"\n")?;
        }
        reports.push(r);
    }
    let eval = EvalSummary::from_reports(&reports, opts.rate_threshold_bps, opts.sensing_threshold);
    let lat = latency.summary();
    let (policy, weights_version, kernel, planner) = match &pilot {
        Pilot::Actor(p) => ("actor", p.version(), p.kernel().as_str(), None),
        Pilot::Planner(p) => ("planner", 0, "planner", Some(p.settings())),
        Pilot::Rollout(r) => ("planner_rollout", 0, "planner", Some(r.base().settings())),
    };
    let ee_speed_law = planner.and_then(|p| p.ee_speed_law);
    let summary = FlySummary {
        eval,
        policy,
        hover_steps: planner.map(|p| p.hover_steps),
        cruise_mps: planner.and_then(|p| p.cruise_mps),
        sensing_margin: planner.map(|p| p.sensing_margin),
        ee_price_mbit_per_j: ee_speed_law.map(|l| l.ee_price_bit_per_j / 1e6),
        ee_floor_mps: ee_speed_law.map(|l| l.floor_mps),
        target_radius_share: planner.and_then(|p| p.target_radius_share),
        sensing_lead_m: planner.map(|p| p.sensing_lead_m).filter(|&l| l > 0.0),
        rollout_step_price_mbit_per_j: match &pilot {
            Pilot::Rollout(r) => Some(r.settings().step_price_mbit_per_j),
            _ => None,
        },
        weights_version,
        kernel,
        forward_p50_us: lat.p50_us,
        forward_p99_us: lat.p99_us,
        forward_max_us: lat.max_us,
    };
    if opts.json {
        serde_json::to_writer(&mut out, &serde_json::json!({ "summary": &summary }))
            .map_err(std::io::Error::from)?;
        out.write_all(b"\n")?;
    } else {
        out.write_all(render_summary(&summary).as_bytes())?;
    }
    out.flush()?;
    Ok(FlyResult { reports, summary })
}

/// `onboard fly --weights FILE …` or `onboard fly --policy planner --hover K`.
/// The actor flies the world its file says it was trained in unless `--preset` says
/// otherwise (a different one is flown, with a warning: its frames may not match). The
/// planner thinks in world axes, so it flies the same missions under every preset.
pub fn fly(opts: &FlyOptions, out: impl Write) -> Result<FlyResult, FlyError> {
    let weights = match &opts.policy {
        FlyPolicy::Planner(settings) => return fly_planner(settings.planner(), opts, out),
        FlyPolicy::Rollout(settings, rollout) => {
            let pilot = RolloutPlanner::new(settings.planner(), rollout.clone());
            return fly_with(Pilot::Rollout(Box::new(pilot)), opts, out);
        }
        FlyPolicy::Actor { weights } => weights,
    };
    let err = |source| FlyError::Weights {
        path: weights.display().to_string(),
        source,
    };
    let file = proto::actor::read_safetensors_file(weights).map_err(err)?;
    let trained_in = file.preset;
    let mut policy = ActorPolicy::from_file(file, None).map_err(err)?;
    let mut opts = opts.clone();
    match (opts.preset, trained_in) {
        (None, p) => opts.preset = Some(p.unwrap_or_default()),
        (Some(asked), Some(trained)) if asked != trained => tracing::warn!(
            asked = asked.name(),
            trained = trained.name(),
            "flying an actor in another preset than it was trained in"
        ),
        _ => {}
    }
    fly_policy(&mut policy, &opts, out)
}

fn opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or_else(
        || "n/a".to_string(),
        |x| format!("{:.*}", digits, x * scale),
    )
}

/// The terminal table of a fly run.
pub fn render_summary(s: &FlySummary) -> String {
    let e = &s.eval;
    let mut policy = match s.hover_steps {
        Some(h) => format!("{} (hover {h} steps per CU)", s.policy),
        None => s.policy.to_string(),
    };
    // Only what differs from the evaluation suite's planner, so its tables read as before.
    if let Some(v) = s.cruise_mps {
        policy.push_str(&format!(", cruise {v} m/s"));
    }
    if let Some(m) = s.sensing_margin
        && m != shared::planner::SENSING_MARGIN
    {
        policy.push_str(&format!(", sensing margin {m}"));
    }
    if let (Some(eta), Some(floor)) = (s.ee_price_mbit_per_j, s.ee_floor_mps) {
        policy.push_str(&format!(
            ", EE-priced speed at {eta} Mbit/J (floor {floor} m/s)"
        ));
    }
    if let Some(t) = s.target_radius_share {
        policy.push_str(&format!(", target waypoints at {t} of the service radius"));
    }
    if let Some(l) = s.sensing_lead_m {
        policy.push_str(&format!(
            ", sensing power on {l} m before the service sphere"
        ));
    }
    let rows = [
        ("policy", policy),
        ("episodes", e.episodes.to_string()),
        ("completion", format!("{:.1} %", 100.0 * e.completion_rate)),
        (
            "EE, all episodes (Mbit/J)",
            format!("{:.3}", e.mean_ee_mbit_per_j),
        ),
        (
            "EE, completed (Mbit/J)",
            opt(e.mean_ee_completed_mbit_per_j, 1.0, 3),
        ),
        ("steps, completed", opt(e.mean_steps_completed, 1.0, 1)),
        (
            "rate satisfaction",
            format!(
                "{} % (>= {:.0} Mbps)",
                opt(e.rate_satisfaction, 100.0, 1),
                e.rate_threshold_bps / 1e6
            ),
        ),
        (
            "sensing satisfaction",
            format!(
                "{} % (eps <= {:.0e})",
                opt(e.sensing_satisfaction, 100.0, 1),
                e.sensing_threshold
            ),
        ),
        ("served nodes / episode", format!("{:.2}", e.mean_served)),
        ("mean speed (m/s)", format!("{:.2}", e.mean_speed_mps)),
        (
            "outcomes (success/out/energy/timeout)",
            format!(
                "{}/{}/{}/{}",
                e.outcomes[1], e.outcomes[2], e.outcomes[3], e.outcomes[4]
            ),
        ),
        ("weights version", s.weights_version.to_string()),
        (
            "inference p50 / p99 (us)",
            format!(
                "{:.2} / {:.2} ({})",
                s.forward_p50_us, s.forward_p99_us, s.kernel
            ),
        ),
    ];
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    let mut t = String::new();
    for (k, v) in rows {
        t.push_str(&format!("{k:<w$}  {v}\n"));
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::actor::{ActorMeta, HeadKind, PAPER_LAYER_SIZES, write_safetensors_file};
    use shared::planner::EeSpeedLaw;

    fn weights_file(dir: &Path) -> PathBuf {
        let n: usize = PAPER_LAYER_SIZES
            .windows(2)
            .map(|w| (w[0] * w[1] + w[1]) as usize)
            .sum();
        // small deterministic weights: a policy that drifts, not a trivial zero one
        let params: Vec<f32> = (0..n)
            .map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * 0.05)
            .collect();
        let path = dir.join("actor.safetensors");
        write_safetensors_file(
            &path,
            &PAPER_LAYER_SIZES,
            HeadKind::SquashedGaussian,
            &params,
            &ActorMeta {
                version: 3,
                learner_step: 10,
                preset: None,
            },
        )
        .unwrap();
        path
    }

    #[test]
    fn a_scenario_lines_own_preset_and_interference_are_flown() {
        let dir = tempfile::tempdir().unwrap();
        let w = weights_file(dir.path());
        let base =
            r#""cus":[[100,100],[300,400],[700,200]],"targets":[[200,700],[600,600],[800,800]]"#;
        let fly_lines = |lines: &[String]| {
            let f = dir.path().join("s.jsonl");
            std::fs::write(&f, lines.join("\n")).unwrap();
            fly(&opts(w.clone(), ScenarioSource::File(f)), Vec::new())
                .unwrap()
                .reports
        };
        let plain = format!("{{{base}}}");
        let guided = format!(r#"{{{base},"preset":"guided"}}"#);
        let broadcast = format!(r#"{{{base},"interference":"broadcast"}}"#);
        let r = fly_lines(&[plain.clone(), guided.clone(), plain.clone(), broadcast]);
        // the same scenario under --preset paper, then in guided's world (another frame and
        // reward), back in paper's, then under the broadcast SINR
        assert_eq!(r[0], r[2]);
        assert_ne!(r[0].episode_return, r[1].episode_return);
        assert_ne!(r[0].bits, r[3].bits);
        // a line's preset is the same world `--preset` gives
        let mut o = opts(w.clone(), ScenarioSource::File(dir.path().join("s.jsonl")));
        std::fs::write(dir.path().join("s.jsonl"), &plain).unwrap();
        o.preset = Some(Preset::Guided);
        let by_flag = fly(&o, Vec::new()).unwrap().reports;
        assert_eq!(by_flag[0], fly_lines(&[guided])[0]);
    }

    fn opts(weights: PathBuf, source: ScenarioSource) -> FlyOptions {
        FlyOptions {
            policy: FlyPolicy::Actor { weights },
            source,
            preset: Some(Preset::Paper),
            ablation: Ablation::None,
            overrides: TaskOverrides::default(),
            json: true,
            step_speeds: false,
            rate_threshold_bps: 25e6,
            sensing_threshold: 1e10,
        }
    }

    #[test]
    fn step_speeds_add_one_speed_per_step_only_when_asked() {
        let dir = tempfile::tempdir().unwrap();
        let w = weights_file(dir.path());
        let mut o = opts(
            w,
            ScenarioSource::Set {
                set: ScenarioSet::Test,
                count: 2,
            },
        );
        for on in [false, true] {
            o.step_speeds = on;
            let mut buf = Vec::new();
            fly(&o, &mut buf).unwrap();
            let text = String::from_utf8(buf).unwrap();
            let first: serde_json::Value =
                serde_json::from_str(text.lines().next().unwrap()).unwrap();
            match first["speeds_mps"].as_array() {
                Some(v) => {
                    assert!(on);
                    assert_eq!(v.len() as u64, first["steps"].as_u64().unwrap());
                    let mean = v.iter().map(|x| x.as_f64().unwrap()).sum::<f64>() / v.len() as f64;
                    assert!((mean - first["mean_speed_mps"].as_f64().unwrap()).abs() < 1e-9);
                }
                None => assert!(!on, "{first}"),
            }
        }
        // `--step-speeds` needs `--json`.
        use clap::Parser as _;
        let e = crate::cli::Cli::try_parse_from([
            "onboard",
            "fly",
            "--step-speeds",
            "--scenarios",
            "1",
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("--json"), "{e}");
    }

    #[test]
    fn json_lines_then_summary() {
        let dir = tempfile::tempdir().unwrap();
        let w = weights_file(dir.path());
        let mut out = Vec::new();
        let res = fly(
            &opts(
                w,
                ScenarioSource::Set {
                    set: ScenarioSet::Test,
                    count: 3,
                },
            ),
            &mut out,
        )
        .unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 4);
        for l in &lines[..3] {
            for k in [
                "outcome",
                "steps",
                "served",
                "bits",
                "energy_j",
                "ee_mbit_per_j",
                "mean_speed_mps",
                "arrivals",
            ] {
                assert!(l.get(k).is_some(), "{k}");
            }
        }
        let s = &lines[3]["summary"];
        assert_eq!(s["episodes"], 3);
        assert_eq!(s["weights_version"], 3);
        assert_eq!(s["policy"], "actor");
        assert!(s.get("hover_steps").is_none());
        assert!(s["forward_p50_us"].as_f64().unwrap() > 0.0);
        assert_eq!(res.reports.len(), 3);
        // deterministic: flying again gives the same episodes
        let again = fly(
            &opts(
                dir.path().join("actor.safetensors"),
                ScenarioSource::Set {
                    set: ScenarioSet::Test,
                    count: 3,
                },
            ),
            Vec::new(),
        )
        .unwrap();
        assert_eq!(again.reports, res.reports);
    }

    #[test]
    fn flags_that_do_not_go_together_are_named() {
        use clap::Parser;
        let parse = |args: &[&str]| {
            let cli =
                crate::cli::Cli::try_parse_from(["onboard", "fly"].iter().chain(args).copied())
                    .unwrap();
            let crate::cli::Command::Fly(a) = cli.command else {
                panic!("not fly")
            };
            FlyOptions::from_args(a)
        };
        let err = |args: &[&str]| parse(args).unwrap_err().to_string();
        assert!(err(&[]).contains("--weights FILE is required"));
        assert!(err(&["--weights", "a", "--hover", "3"]).contains("--hover, --cruise-mps"));
        assert!(err(&["--weights", "a", "--cruise-mps", "31"]).contains("--policy planner only"));
        assert!(
            err(&["--weights", "a", "--sensing-margin", "2"]).contains("--policy planner only")
        );
        assert!(
            err(&["--weights", "a", "--sensing-lead-m", "10"]).contains("--policy planner only")
        );
        for (flag, bad) in [
            ("--cruise-mps", "0"),
            ("--cruise-mps", "nan"),
            ("--sensing-margin", "0.5"),
            ("--sensing-margin", "110"),
            ("--ee-price", "0"),
            ("--ee-price", "700000"),
            ("--target-radius-share", "1"),
            ("--target-radius-share", "0"),
            ("--sensing-lead-m", "inf"),
            ("--sensing-lead-m", "nan"),
            ("--sensing-lead-m", "5000"),
        ] {
            let e = err(&["--policy", "planner", flag, bad]);
            assert!(e.starts_with(flag), "{e}");
        }
        let e = err(&[
            "--policy",
            "planner",
            "--ee-price",
            "0.7",
            "--ee-floor",
            "0",
        ]);
        assert!(e.starts_with("--ee-floor"), "{e}");
        assert!(err(&["--weights", "a", "--ee-price", "0.7"]).contains("--policy planner only"));
        // --ee-floor means nothing without a price: the parser says so.
        let e = crate::cli::Cli::try_parse_from([
            "onboard",
            "fly",
            "--policy",
            "planner",
            "--ee-floor",
            "3",
        ])
        .unwrap_err()
        .to_string();
        assert!(e.contains("--ee-price"), "{e}");
        let o = parse(&[
            "--policy",
            "planner",
            "--hover",
            "10",
            "--cruise-mps",
            "31",
            "--sensing-margin",
            "2",
        ])
        .unwrap();
        assert_eq!(
            o.policy,
            FlyPolicy::Planner(PlannerSettings {
                hover_steps: 10,
                cruise_mps: Some(31.0),
                sensing_margin: 2.0,
                ee_speed_law: None,
                target_radius_share: None,
                sensing_lead_m: 0.0,
            })
        );
        let o = parse(&["--policy", "planner", "--ee-price", "0.7"]).unwrap();
        let FlyPolicy::Planner(PlannerSettings { ee_speed_law, .. }) = o.policy else {
            panic!("a planner")
        };
        assert_eq!(
            ee_speed_law,
            Some(EeSpeedLaw {
                ee_price_bit_per_j: 0.7e6,
                floor_mps: DEFAULT_EE_FLOOR_MPS
            })
        );
        assert!(err(&["--policy", "planner", "--weights", "a"]).contains("--weights applies"));
        // an unknown preset is refused by the parser, which lists the known ones
        let e = crate::cli::Cli::try_parse_from(["onboard", "fly", "--preset", "nope"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope") && e.contains("efficient_radio"), "{e}");
        // the paper's sets have a size
        assert_eq!(
            err(&["--policy", "planner", "--scenarios", "2001"]),
            "--scenarios 2001: the test set holds 2000 scenarios"
        );
        assert!(parse(&["--policy", "planner", "--scenarios", "2000"]).is_ok());
        assert!(
            err(&[
                "--policy",
                "planner",
                "--set",
                "ablation",
                "--scenarios",
                "101"
            ])
            .contains("100")
        );
        let o = parse(&["--policy", "planner", "--hover", "5", "--scenarios", "7"]).unwrap();
        assert_eq!(o.policy, FlyPolicy::planner(5));
        let o = parse(&["--weights", "w.safetensors"]).unwrap();
        assert_eq!(
            o.policy,
            FlyPolicy::Actor {
                weights: PathBuf::from("w.safetensors")
            }
        );
    }

    /// `policy` (a planner) over the first four test scenarios with `--json`: the result and
    /// its summary line.
    fn fly_json_on_four(policy: FlyPolicy) -> (FlyResult, serde_json::Value) {
        let mut o = opts(
            PathBuf::from("unused"),
            ScenarioSource::Set {
                set: ScenarioSet::Test,
                count: 4,
            },
        );
        o.policy = policy;
        let mut out = Vec::new();
        let res = fly(&o, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        (res, last["summary"].clone())
    }

    #[test]
    fn planner_flies_the_same_loop_without_weights() {
        let (none, s0) = fly_json_on_four(FlyPolicy::planner(0));
        let (hover, s10) = fly_json_on_four(FlyPolicy::planner(10));
        assert_eq!(s0["policy"], "planner");
        assert_eq!(s0["hover_steps"], 0);
        assert_eq!(s10["hover_steps"], 10);
        assert_eq!(s0["kernel"], "planner");
        for r in none.reports.iter().chain(&hover.reports) {
            assert_eq!(r.outcome, Outcome::Success);
        }
        assert!(
            hover.summary.eval.mean_steps_completed.unwrap()
                > none.summary.eval.mean_steps_completed.unwrap() + 20.0
        );
        assert!(render_summary(&hover.summary).contains("planner (hover 10 steps per CU)"));
    }

    #[test]
    fn the_planners_cruise_and_sensing_margin_are_flown_and_reported() {
        let fly_as = fly_json_on_four;
        let planner = |cruise_mps, sensing_margin| {
            FlyPolicy::Planner(PlannerSettings {
                hover_steps: 10,
                cruise_mps,
                sensing_margin,
                ee_speed_law: None,
                target_radius_share: None,
                sensing_lead_m: 0.0,
            })
        };
        let (v_eco, s_eco) = fly_as(FlyPolicy::planner(10));
        let (fast, s_fast) = fly_as(planner(Some(31.0), shared::planner::SENSING_MARGIN));
        let (careful, s_careful) = fly_as(planner(None, 2.0));
        for r in [&v_eco, &fast, &careful].iter().flat_map(|f| &f.reports) {
            assert_eq!(r.outcome, Outcome::Success);
        }
        let steps = |f: &FlyResult| f.summary.eval.mean_steps_completed.unwrap();
        let ee = |f: &FlyResult| f.summary.eval.mean_ee_completed_mbit_per_j.unwrap();
        // Faster than V_eco (24.7 m/s) between the nodes: shorter missions.
        assert!(
            steps(&fast) < steps(&v_eco) - 2.0,
            "{} {}",
            steps(&fast),
            steps(&v_eco)
        );
        // More sensing power near the targets: the same path, less EE, every target sensed.
        assert_eq!(steps(&careful), steps(&v_eco));
        assert!(ee(&careful) < ee(&v_eco), "{} {}", ee(&careful), ee(&v_eco));
        assert_eq!(careful.summary.eval.sensing_satisfaction, Some(1.0));
        // The summary line says what flew; the default planner's line reads as before.
        assert!(s_eco.get("cruise_mps").is_none());
        assert_eq!(s_eco["sensing_margin"], shared::planner::SENSING_MARGIN);
        assert_eq!(s_fast["cruise_mps"], 31.0);
        assert_eq!(s_careful["sensing_margin"], 2.0);
        let plain = render_summary(&v_eco.summary);
        assert!(
            !plain.contains("cruise") && !plain.contains("sensing margin"),
            "{plain}"
        );
        assert!(render_summary(&fast.summary).contains("hover 10 steps per CU), cruise 31 m/s"));
        assert!(render_summary(&careful.summary).contains("sensing margin 2"));
        // The EE-priced speed: a higher EE than the 31 m/s cruise with the same hover,
        // and the summary says so.
        let (priced, s_priced) = fly_as(FlyPolicy::Planner(PlannerSettings {
            hover_steps: 10,
            cruise_mps: Some(31.0),
            sensing_margin: shared::planner::SENSING_MARGIN,
            ee_speed_law: Some(EeSpeedLaw {
                ee_price_bit_per_j: 0.7e6,
                floor_mps: 4.0,
            }),
            target_radius_share: None,
            sensing_lead_m: 0.0,
        }));
        assert!(ee(&priced) > ee(&fast), "{} {}", ee(&priced), ee(&fast));
        assert_eq!(s_priced["ee_price_mbit_per_j"], 0.7);
        assert_eq!(s_priced["ee_floor_mps"], 4.0);
        assert!(s_fast.get("ee_price_mbit_per_j").is_none());
        assert!(render_summary(&priced.summary).contains("EE-priced speed at 0.7 Mbit/J"));
        // Target waypoints on top: higher again, every target still sensed.
        let cut_settings = PlannerSettings {
            hover_steps: 10,
            cruise_mps: Some(31.0),
            sensing_margin: shared::planner::SENSING_MARGIN,
            ee_speed_law: Some(EeSpeedLaw {
                ee_price_bit_per_j: 0.7e6,
                floor_mps: 4.0,
            }),
            target_radius_share: Some(0.9),
            sensing_lead_m: 0.0,
        };
        let (cut, s_cut) = fly_as(FlyPolicy::Planner(cut_settings));
        assert!(ee(&cut) > ee(&priced), "{} {}", ee(&cut), ee(&priced));
        assert_eq!(cut.summary.eval.sensing_satisfaction, Some(1.0));
        assert_eq!(s_cut["target_radius_share"], 0.9);
        assert!(s_priced.get("target_radius_share").is_none());
        assert!(render_summary(&cut.summary).contains("target waypoints at 0.9"));
        // A sensing lead: the same path, a little less EE, every target sensed.
        let (led, s_led) = fly_as(FlyPolicy::Planner(PlannerSettings {
            sensing_lead_m: 10.0,
            ..cut_settings
        }));
        assert_eq!(steps(&led), steps(&cut));
        assert!(ee(&led) < ee(&cut), "{} {}", ee(&led), ee(&cut));
        assert_eq!(led.summary.eval.sensing_satisfaction, Some(1.0));
        assert_eq!(s_led["sensing_lead_m"], 10.0);
        assert!(s_cut.get("sensing_lead_m").is_none());
        assert!(render_summary(&led.summary).contains("sensing power on 10 m before"));
    }

    #[test]
    fn scenario_file_and_its_errors() {
        let dir = tempfile::tempdir().unwrap();
        let w = weights_file(dir.path());
        let f = dir.path().join("sc.jsonl");
        std::fs::write(
            &f,
            "{\"cus\": [[500, 600], [700, 500], [200, 200]], \"targets\": [[800, 800], [300, 700], [900, 100]]}\n\n\
             {\"cus\": [[100, 600], [700, 500], [200, 200]], \"targets\": [[800, 800], [300, 700], [900, 100]], \"task\": {\"enforce_energy\": true, \"e_max_j\": 5000}}\n",
        )
        .unwrap();
        let res = fly(
            &opts(w.clone(), ScenarioSource::File(f.clone())),
            Vec::new(),
        )
        .unwrap();
        assert_eq!(res.reports.len(), 2);
        assert_eq!(res.reports[1].outcome, Outcome::Energy);
        std::fs::write(&f, "{\"cus\": [[1, 2]], \"targets\": []}\n").unwrap();
        let err = format!(
            "{:#}",
            anyhow::Error::from(
                fly(
                    &opts(w.clone(), ScenarioSource::File(f.clone())),
                    Vec::new()
                )
                .unwrap_err()
            )
        );
        assert!(err.contains("line 1") && err.contains("cus"), "{err}");
        let err = format!(
            "{:#}",
            anyhow::Error::from(
                fly(
                    &opts(dir.path().join("none"), ScenarioSource::File(f)),
                    Vec::new()
                )
                .unwrap_err()
            )
        );
        assert!(err.contains("cannot load actor weights"), "{err}");
    }
}
