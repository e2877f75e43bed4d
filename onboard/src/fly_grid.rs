//! `onboard fly --policy planner --planner-grid`: the mission planner at every point of
//! [`PlannerGrid`] (192 settings of all its knobs) on the same scenarios, in one process,
//! one point per thread at a time. Each point is flown exactly as `onboard fly --policy
//! planner` with that point's flags flies it ([`GridPoint::fly_flags`]; the same loop, the
//! same summary). With `--json`, one line per point, with per-scenario arrays in scenario
//! order so that its flights pair by index with any other `fly --json` file on the same
//! scenarios (an actor's episode lines carry `episode`, `outcome`, `steps`,
//! `ee_mbit_per_j`), then one `{"grid": …}` line. `server frontier` reads it
//! (`planner-grid.jsonl` in a run folder) as the yardstick: the upper envelope of these
//! points in the EE–steps plane, with paired bootstrap intervals over the scenarios.

use std::io::Write;

use serde::Serialize;
use shared::Outcome;
use shared::planner::grid::{GridPoint, PlannerGrid, pareto_front};

use crate::cli::{FlyArgs, PolicyArg};
use crate::fly::{FlyError, FlyOptions, FlyPolicy, FlySummary, fly_planner};

/// One grid point's flights.
#[derive(Debug)]
pub struct GridRow {
    pub point: GridPoint,
    /// The summary `onboard fly --policy planner` with the point's flags writes.
    pub summary: FlySummary,
    /// Per scenario, in scenario order: completed (outcome `success`), steps, EE.
    pub completed: Vec<bool>,
    pub steps: Vec<u32>,
    pub ee_mbit_per_j: Vec<f64>,
}

/// One line of `fly --planner-grid --json`.
#[derive(Serialize)]
struct GridLine<'a> {
    grid_point: String,
    settings: &'a GridPoint,
    summary: &'a FlySummary,
    completed: &'a [bool],
    steps: &'a [u32],
    ee_mbit_per_j: &'a [f64],
}

/// The options of `onboard fly --planner-grid …`: those of `fly --policy planner` without
/// knob flags (clap refuses them beside `--planner-grid`).
pub fn options_from_args(a: FlyArgs) -> Result<FlyOptions, FlyError> {
    if a.policy != PolicyArg::Planner {
        return Err(FlyError::Usage(
            "--planner-grid applies to --policy planner only",
        ));
    }
    FlyOptions::from_args(a)
}

/// Fly every point of `grid` over `opts`' scenarios (its policy is ignored), on `threads`
/// threads (at least one); rows in grid order.
pub fn fly_grid(
    grid: &PlannerGrid,
    opts: &FlyOptions,
    threads: usize,
) -> Result<Vec<GridRow>, FlyError> {
    let mut quiet = opts.clone();
    quiet.json = false;
    quiet.step_speeds = false;
    let points = grid.points();
    let threads = threads.clamp(1, points.len().max(1));
    let fly_point = |point: GridPoint| -> Result<GridRow, FlyError> {
        let mut o = quiet.clone();
        o.policy = FlyPolicy::Planner(point.settings());
        let r = fly_planner(point.planner(), &o, std::io::sink())?;
        Ok(GridRow {
            point,
            completed: r
                .reports
                .iter()
                .map(|e| e.outcome == Outcome::Success)
                .collect(),
            steps: r.reports.iter().map(|e| e.steps).collect(),
            ee_mbit_per_j: r.reports.iter().map(|e| e.ee_mbit_per_j).collect(),
            summary: r.summary,
        })
    };
    let mut rows: Vec<(usize, Result<GridRow, FlyError>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let fly_point = &fly_point;
                s.spawn(move || {
                    (k..points.len())
                        .step_by(threads)
                        .map(|i| (i, fly_point(points[i])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a grid thread panicked"))
            .collect()
    });
    rows.sort_by_key(|r| r.0);
    rows.into_iter().map(|r| r.1).collect()
}

/// The `--json` lines of `rows`: one per point, then `{"grid": {"points", "scenarios",
/// "preset"}}`.
pub fn write_json(
    rows: &[GridRow],
    opts: &FlyOptions,
    mut out: impl Write,
) -> Result<(), FlyError> {
    for r in rows {
        let line = GridLine {
            grid_point: r.point.name(),
            settings: &r.point,
            summary: &r.summary,
            completed: &r.completed,
            steps: &r.steps,
            ee_mbit_per_j: &r.ee_mbit_per_j,
        };
        serde_json::to_writer(&mut out, &line).map_err(std::io::Error::from)?;
        out.write_all(b"\n")?;
    }
    let scenarios = rows.first().map_or(0, |r| r.completed.len());
    let last = serde_json::json!({ "grid": {
        "points": rows.len(),
        "scenarios": scenarios,
        "preset": opts.preset.unwrap_or_default().name(),
    }});
    serde_json::to_writer(&mut out, &last).map_err(std::io::Error::from)?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}

/// The envelope's points of `rows` (its Pareto points in (steps, EE) on completed missions),
/// in order of increasing steps.
pub fn envelope(rows: &[GridRow]) -> Vec<&GridRow> {
    let plane: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r.summary.eval.mean_steps_completed.unwrap_or(f64::NAN),
                r.summary
                    .eval
                    .mean_ee_completed_mbit_per_j
                    .unwrap_or(f64::NAN),
            )
        })
        .collect();
    pareto_front(&plane).into_iter().map(|i| &rows[i]).collect()
}

/// The terminal table: the envelope's points, then a count line.
pub fn render(rows: &[GridRow]) -> String {
    let env = envelope(rows);
    let mut t = format!(
        "{:<24} {:>10} {:>8} {:>13}  flags\n",
        "envelope point", "completion", "steps", "EE completed"
    );
    for r in &env {
        let e = &r.summary.eval;
        t.push_str(&format!(
            "{:<24} {:>9.1}% {:>8.2} {:>13.4}  {}\n",
            r.point.name(),
            100.0 * e.completion_rate,
            e.mean_steps_completed.unwrap_or(f64::NAN),
            e.mean_ee_completed_mbit_per_j.unwrap_or(f64::NAN),
            r.point.fly_flags().join(" ")
        ));
    }
    t.push_str(&format!(
        "planner grid: {} points on {} scenarios, {} on the envelope (fewer steps and more EE on completed missions are both better)\n",
        rows.len(),
        rows.first().map_or(0, |r| r.completed.len()),
        env.len()
    ));
    t
}

/// `onboard fly --policy planner --planner-grid …`: the declared grid on as many threads as
/// the machine has cores, written as `--json` lines or a table.
pub fn run(opts: &FlyOptions, mut out: impl Write) -> Result<Vec<GridRow>, FlyError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows = fly_grid(&PlannerGrid::declared(), opts, threads)?;
    if opts.json {
        write_json(&rows, opts, &mut out)?;
    } else {
        out.write_all(render(&rows).as_bytes())?;
        out.flush()?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fly::{ScenarioSource, TaskOverrides, fly};
    use clap::Parser as _;
    use shared::{Ablation, Preset, ScenarioSet};

    fn parse(args: &[&str]) -> Result<FlyOptions, String> {
        let cli = crate::cli::Cli::try_parse_from(["onboard", "fly"].iter().chain(args).copied())
            .map_err(|e| e.to_string())?;
        let crate::cli::Command::Fly(a) = cli.command else {
            panic!("not fly")
        };
        if a.planner_grid {
            options_from_args(a)
        } else {
            FlyOptions::from_args(a)
        }
        .map_err(|e| e.to_string())
    }

    #[test]
    fn every_grid_point_is_the_planner_its_fly_flags_build() {
        for p in PlannerGrid::declared().points() {
            let flags = p.fly_flags();
            let mut args = vec!["--policy", "planner"];
            args.extend(flags.iter().map(String::as_str));
            let o = parse(&args).unwrap();
            assert_eq!(o.policy, FlyPolicy::Planner(p.settings()), "{}", p.name());
            assert_eq!(p.planner().settings(), p.settings());
        }
    }

    #[test]
    fn the_grid_flag_goes_with_the_planner_alone() {
        assert!(parse(&["--policy", "planner", "--planner-grid"]).is_ok());
        let e = parse(&["--planner-grid"]).unwrap_err();
        assert!(e.contains("--policy planner only"), "{e}");
        for knob in [
            ["--hover", "3"],
            ["--cruise-mps", "31"],
            ["--ee-price", "0.7"],
            ["--sensing-margin", "2"],
            ["--target-radius-share", "0.5"],
            ["--sensing-lead-m", "5"],
            ["--rollout", "--json"],
            ["--weights", "a"],
        ] {
            let mut args = vec!["--policy", "planner", "--planner-grid"];
            args.extend(knob);
            let e = parse(&args).unwrap_err();
            assert!(e.contains("cannot be used with"), "{knob:?}: {e}");
        }
    }

    fn opts(count: usize, json: bool) -> FlyOptions {
        FlyOptions {
            policy: FlyPolicy::planner(0),
            source: ScenarioSource::Set {
                set: ScenarioSet::Test,
                count,
            },
            preset: Some(Preset::Paper),
            ablation: Ablation::None,
            overrides: TaskOverrides::default(),
            json,
            step_speeds: false,
            rate_threshold_bps: 25e6,
            sensing_threshold: 1e10,
        }
    }

    /// A small grid: two of the declared points, the demonstrator among them.
    fn small_grid() -> PlannerGrid {
        let g = PlannerGrid::declared();
        let pick = ["h6-ceco-pnone-m11-doff", "h10-c31-p074-m15-d07"];
        let pts: Vec<GridPoint> = pick.iter().map(|n| g.find(n).unwrap()).collect();
        PlannerGrid::from_points(pts)
    }

    #[test]
    fn grid_rows_are_the_flights_of_plain_fly_and_pair_by_scenario() {
        let grid = small_grid();
        let o = opts(3, true);
        let one = fly_grid(&grid, &o, 1).unwrap();
        let two = fly_grid(&grid, &o, 2).unwrap();
        assert_eq!(one.len(), 2);
        for (r, p) in one.iter().zip(grid.points()) {
            assert_eq!(r.point, *p);
            // The same episodes as `onboard fly --policy planner` with its flags.
            let mut alone = o.clone();
            alone.policy = FlyPolicy::Planner(p.settings());
            let f = fly(&alone, Vec::new()).unwrap();
            assert_eq!(
                r.steps,
                f.reports.iter().map(|e| e.steps).collect::<Vec<_>>()
            );
            assert_eq!(
                r.ee_mbit_per_j,
                f.reports
                    .iter()
                    .map(|e| e.ee_mbit_per_j)
                    .collect::<Vec<_>>()
            );
            assert_eq!(r.summary.eval, f.summary.eval);
            assert_eq!(r.summary.hover_steps, Some(p.hover_steps));
        }
        // Threads change nothing but the order they finish in.
        for (a, b) in one.iter().zip(&two) {
            assert_eq!(
                (a.point, &a.steps, &a.completed),
                (b.point, &b.steps, &b.completed)
            );
        }
        let mut buf = Vec::new();
        write_json(&one, &o, &mut buf).unwrap();
        let lines: Vec<serde_json::Value> = String::from_utf8(buf)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[1]["grid_point"], "h10-c31-p074-m15-d07");
        assert_eq!(lines[1]["settings"]["ee_price_mbit_per_j"], 0.74);
        assert_eq!(lines[0]["settings"]["cruise_mps"], serde_json::Value::Null);
        assert_eq!(lines[1]["summary"]["policy"], "planner");
        assert_eq!(lines[1]["summary"]["sensing_lead_m"], 5.0);
        assert_eq!(lines[1]["steps"].as_array().unwrap().len(), 3);
        assert_eq!(lines[1]["completed"][0], true);
        assert_eq!(lines[2]["grid"]["points"], 2);
        assert_eq!(lines[2]["grid"]["scenarios"], 3);
        assert_eq!(lines[2]["grid"]["preset"], "paper");
        // The table names the envelope's points.
        let t = render(&one);
        assert!(t.contains("2 points on 3 scenarios"), "{t}");
        assert!(!envelope(&one).is_empty());
    }
}
