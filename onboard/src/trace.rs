//! `onboard trace` (spec §5): read one scenario with an action list, step the world model,
//! write one JSON line per step. The numbers written are the model's own (the
//! [`StepResult`] of [`shared::UavIsacEnv::step`]), never a re-computation.

use serde::{Deserialize, Serialize};
use shared::{
    ACT_DIM, Ablation, ConfigError, Interference, NUM_CUS, NUM_NODES, NUM_TARGETS, OBS_DIM,
    Outcome, Preset, RewardParts, Scenario, StepResult, Task, UavIsacEnv,
};
use std::io::Write;

/// Why a trace input was refused. Every variant names the offending part.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error("cannot read scenario file `{path}`")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario is not valid JSON for the trace input")]
    Json(#[from] serde_json::Error),
    #[error("scenario field `{field}`: {reason}")]
    Field { field: String, reason: String },
    #[error("scenario rejected by the world model")]
    Config(#[from] ConfigError),
    #[error("writing the trace failed")]
    Write(#[source] std::io::Error),
}

fn field_err(field: impl Into<String>, reason: impl Into<String>) -> TraceError {
    TraceError::Field {
        field: field.into(),
        reason: reason.into(),
    }
}

/// The trace input object of spec §5. Every key but `cus`, `targets` and `actions` may
/// be left out. Unknown keys are refused, so a misspelt key is never silently ignored.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceInput {
    pub cus: Vec<Vec<f64>>,
    pub targets: Vec<Vec<f64>>,
    #[serde(default)]
    pub start: Option<Vec<f64>>,
    #[serde(default)]
    pub task: Option<Task>,
    #[serde(default)]
    pub preset: Option<String>,
    #[serde(default)]
    pub ablation: Option<String>,
    #[serde(default)]
    pub interference: Option<String>,
    pub actions: Vec<Vec<f64>>,
}

/// A validated scenario description (also the per-line format of `fly --scenario-file`,
/// which is the trace input without `actions`).
#[derive(Debug, Clone)]
pub struct ScenarioSpec {
    pub scenario: Scenario,
    pub task: Task,
    pub preset: Preset,
    pub ablation: Ablation,
    pub interference: Interference,
}

fn finite_points<const N: usize>(
    name: &str,
    pts: &[Vec<f64>],
    want: usize,
) -> Result<[[f64; N]; 3], TraceError> {
    if pts.len() != want {
        return Err(field_err(
            name,
            format!("must hold {want} points, got {}", pts.len()),
        ));
    }
    let mut out = [[0.0; N]; 3];
    for (i, p) in pts.iter().enumerate() {
        if p.len() != N {
            return Err(field_err(
                format!("{name}[{i}]"),
                format!("must have {N} coordinates, got {}", p.len()),
            ));
        }
        for (c, &v) in p.iter().enumerate() {
            if !v.is_finite() {
                return Err(field_err(
                    format!("{name}[{i}][{c}]"),
                    format!("must be finite, got {v}"),
                ));
            }
            out[i][c] = v;
        }
    }
    Ok(out)
}

/// Parse the parts common to trace and fly inputs.
pub fn scenario_spec(
    cus: &[Vec<f64>],
    targets: &[Vec<f64>],
    start: Option<&[f64]>,
    task: Option<Task>,
    preset: Option<&str>,
    ablation: Option<&str>,
    interference: Option<&str>,
) -> Result<ScenarioSpec, TraceError> {
    let preset = match preset {
        Some(p) => Preset::parse(p)?,
        None => Preset::Paper,
    };
    let world = preset.world();
    let ablation = match ablation {
        Some(a) => Ablation::parse(a)?,
        None => Ablation::None,
    };
    let interference = match interference {
        Some(i) => Interference::parse(i)?,
        None => world.channel.interference,
    };
    let cus: [[f64; 2]; NUM_CUS] = finite_points("cus", cus, NUM_CUS)?;
    let targets: [[f64; 2]; NUM_TARGETS] = finite_points("targets", targets, NUM_TARGETS)?;
    let start = match start {
        None => world.area.start_m,
        Some(s) => {
            if s.len() != 3 {
                return Err(field_err(
                    "start",
                    format!("must be [x, y, z], got {} numbers", s.len()),
                ));
            }
            if !s.iter().all(|v| v.is_finite()) {
                return Err(field_err("start", "must be finite"));
            }
            let (lo, hi) = (world.area.altitude_min_m, world.area.altitude_max_m);
            if !(lo..=hi).contains(&s[2]) {
                return Err(field_err(
                    "start[2]",
                    format!("altitude {} is outside [{lo}, {hi}]", s[2]),
                ));
            }
            [s[0], s[1], s[2]]
        }
    };
    let task = task.unwrap_or_else(|| Task::final_for(&world));
    task.validate()?;
    Ok(ScenarioSpec {
        scenario: Scenario {
            cus,
            targets,
            start,
        },
        task,
        preset,
        ablation,
        interference,
    })
}

impl TraceInput {
    pub fn parse(text: &str) -> Result<(ScenarioSpec, Vec<[f64; ACT_DIM]>), TraceError> {
        let input: TraceInput = serde_json::from_str(text)?;
        let spec = scenario_spec(
            &input.cus,
            &input.targets,
            input.start.as_deref(),
            input.task,
            input.preset.as_deref(),
            input.ablation.as_deref(),
            input.interference.as_deref(),
        )?;
        let mut actions = Vec::with_capacity(input.actions.len());
        for (i, a) in input.actions.iter().enumerate() {
            if a.len() != ACT_DIM {
                return Err(field_err(
                    format!("actions[{i}]"),
                    format!("must have {ACT_DIM} components, got {}", a.len()),
                ));
            }
            let mut out = [0.0; ACT_DIM];
            for (c, &v) in a.iter().enumerate() {
                if !v.is_finite() || !(-1.0..=1.0).contains(&v) {
                    return Err(field_err(
                        format!("actions[{i}][{c}]"),
                        format!("{v} is outside [-1, 1]"),
                    ));
                }
                out[c] = v;
            }
            actions.push(out);
        }
        Ok((spec, actions))
    }
}

/// One output line of spec §5.
#[derive(Debug, Serialize)]
pub struct TraceLine {
    pub t: u32,
    pub q: [f64; 3],
    pub v: [f64; 3],
    pub rates_bps: [f64; NUM_CUS],
    pub p_total_w: f64,
    pub energy_j: f64,
    pub eps_sens: [Option<f64>; NUM_TARGETS],
    pub tracked: Option<u8>,
    pub served: [bool; NUM_NODES],
    pub arrivals: Vec<TraceArrival>,
    /// Every part before weighting and the total: the world model's own struct.
    pub reward: RewardParts,
    pub obs: [f32; OBS_DIM],
    pub outcome: Outcome,
}

#[derive(Debug, Serialize)]
pub struct TraceArrival {
    pub node: u8,
    pub value: Option<f64>,
    pub met: bool,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl From<&StepResult> for TraceLine {
    fn from(s: &StepResult) -> Self {
        TraceLine {
            t: s.t,
            q: s.position_m,
            v: s.velocity_mps,
            rates_bps: s.rates_bps,
            p_total_w: s.p_total_w,
            energy_j: s.energy_j,
            eps_sens: s.eps_sens.map(finite),
            tracked: s.tracked,
            served: s.served,
            arrivals: s
                .arrivals
                .as_slice()
                .iter()
                .map(|a| TraceArrival {
                    node: a.node,
                    value: a.value,
                    met: a.met,
                })
                .collect(),
            reward: s.reward,
            obs: s.obs,
            outcome: s.outcome,
        }
    }
}

/// Run a trace over `text` (the input JSON), writing JSON lines to `out`. Returns the
/// number of steps written.
pub fn run_trace(text: &str, out: &mut impl Write) -> Result<usize, TraceError> {
    let (spec, actions) = TraceInput::parse(text)?;
    let mut world = spec.preset.world();
    world.channel.interference = spec.interference;
    let mut env = UavIsacEnv::new(world, spec.ablation)?;
    env.reset_with(spec.scenario, spec.task)?;
    let mut n = 0;
    for a in &actions {
        // The episode cannot have ended here: the loop stops at the terminal step.
        let Ok(step) = env.step(a) else { break };
        serde_json::to_writer(&mut *out, &TraceLine::from(&step))
            .map_err(|e| TraceError::Write(e.into()))?;
        out.write_all(b"\n").map_err(TraceError::Write)?;
        n += 1;
        if step.terminated {
            break;
        }
    }
    out.flush().map_err(TraceError::Write)?;
    Ok(n)
}

/// `onboard trace --scenario FILE`.
pub fn trace_file(path: &std::path::Path, out: &mut impl Write) -> Result<usize, TraceError> {
    let text = std::fs::read_to_string(path).map_err(|source| TraceError::Read {
        path: path.display().to_string(),
        source,
    })?;
    run_trace(&text, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"{"cus": [[500, 600], [700, 500], [200, 200]],
        "targets": [[800, 800], [300, 700], [900, 100]],
        "actions": [[0, 0, 0, 1, 0, 0, 0], [0.5, 1, -0.4, 0.2, 1, -1, 0.3]]}"#;

    #[test]
    fn minimal_input_traces_every_action() {
        let mut out = Vec::new();
        assert_eq!(run_trace(MINIMAL, &mut out).unwrap(), 2);
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2);
        let l0 = &lines[0];
        assert_eq!(l0["t"], 1);
        assert_eq!(l0["p_total_w"], 95.0);
        assert_eq!(l0["tracked"], 1);
        assert!(
            l0["eps_sens"]
                .as_array()
                .unwrap()
                .iter()
                .all(|e| e.is_null())
        );
        assert_eq!(l0["outcome"], "running");
        assert_eq!(l0["obs"].as_array().unwrap().len(), 22);
        for key in [
            "nav", "visit", "ee", "spd", "pen_rate", "pen_sens", "term", "total",
        ] {
            assert!(l0["reward"][key].is_number(), "{key}");
        }
        assert!(lines[1]["eps_sens"][1].is_number());
    }

    fn err_of(text: &str) -> String {
        format!(
            "{:#}",
            anyhow::Error::from(run_trace(text, &mut Vec::new()).unwrap_err())
        )
    }

    #[test]
    fn bad_inputs_name_the_problem() {
        let base: serde_json::Value = serde_json::from_str(MINIMAL).unwrap();
        let with = |k: &str, v: serde_json::Value| {
            let mut o = base.clone();
            o[k] = v;
            o.to_string()
        };
        assert!(err_of("{not json").contains("not valid JSON"));
        assert!(err_of(&with("cus", serde_json::json!([[1, 2], [3, 4]]))).contains("`cus`"));
        assert!(
            err_of(&with("targets", serde_json::json!([[1, 2], [3, 4], [5]])))
                .contains("targets[2]")
        );
        assert!(
            err_of(&with("actions", serde_json::json!([[0, 0, 0, 0, 0, 0]])))
                .contains("actions[0]")
        );
        assert!(
            err_of(&with(
                "actions",
                serde_json::json!([[0, 0, 0, 1.5, 0, 0, 0]])
            ))
            .contains("actions[0][3]")
        );
        assert!(
            err_of(&with("preset", serde_json::json!("papr"))).contains("unknown preset `papr`")
        );
        assert!(
            err_of(&with("ablation", serde_json::json!("no_speed"))).contains("unknown ablation")
        );
        assert!(err_of(&with("interference", serde_json::json!("nope"))).contains("interference"));
        assert!(err_of(&with("start", serde_json::json!([1, 2, 3]))).contains("start[2]"));
        assert!(err_of(&with("task", serde_json::json!({"d_th_m": -1.0}))).contains("task.d_th_m"));
        assert!(err_of(&with("task", serde_json::json!({"dth": 1.0}))).contains("dth"));
        assert!(err_of(&with("colour", serde_json::json!(1))).contains("colour"));
        // JSON has no NaN; an overflowing literal is refused by the parser.
        assert!(err_of(&MINIMAL.replace("[500, 600]", "[1e999, 600]")).contains("not valid JSON"));
    }

    #[test]
    fn trace_stops_at_the_terminal_step() {
        let mut o: serde_json::Value = serde_json::from_str(MINIMAL).unwrap();
        o["actions"] = serde_json::json!(vec![[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]; 300]);
        let mut out = Vec::new();
        let n = run_trace(&o.to_string(), &mut out).unwrap();
        assert!(n < 300);
        let last: serde_json::Value =
            serde_json::from_str(String::from_utf8(out).unwrap().lines().last().unwrap()).unwrap();
        assert_eq!(last["outcome"], "out_of_area");
    }
}
