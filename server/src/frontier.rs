//! `server frontier --run DIR…`: the trained actors against the planner frontier in the
//! EE–steps plane. Energy efficiency can be bought with time (hovering over a user raises
//! the mission average), so a learner's EE means something only beside its steps: the
//! frontier is the mission planner over its hover knob (`onboard fly --policy planner
//! --hover K`, flown on the same test scenarios by `deploy/run.sh`), and a learner's margin
//! is its EE on completed missions minus the frontier's EE at the learner's own step count.
//! Prints a table and `frontier:` lines, draws `ee-plane.png`.
//!
//! The yardstick (issue 37): where the run folder holds `planner-grid.jsonl` (`onboard fly
//! --policy planner --planner-grid --json` on the same test scenarios), the margin is over
//! the upper envelope of the planner over every knob (`yardstick=envelope`, see
//! [`crate::yardstick`]), with a paired bootstrap 95 % interval over the scenarios; the
//! hover-only line stays beside it, labelled. Without that file, the hover-only line is the
//! yardstick (`yardstick=hover`), as before.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use crate::curves::{CurvesError, draw_legend, read_jsonl, register_font};
use crate::yardstick::{Flights, LineKind, PairedMargin, RESAMPLES, SEED, paired_margin};

/// The grid flights a run folder may hold (`onboard fly --policy planner --planner-grid
/// --json`).
pub const GRID_FILE: &str = "planner-grid.jsonl";

/// The paper's headline (steps, EE on completed missions), drawn as a quoted reference.
const PAPER_POINT: (f64, f64) = (107.6, 0.72);

/// The planner's hover settings whose points make the frontier: `deploy/run.sh` flies them
/// on the test set (`planner_hovers`), validation on the validation set. Every second hover
/// step up to 16, where learners fly: the planner's EE–steps curve is concave, so the chord
/// between sparser knots lies under it and flatters a learner between them (with knots
/// 0, 5, 10, 20, 30 the planner itself stood 0.006 Mbit/J above the chord at hover 3 and
/// 0.002 at hover 8, on the validation scenarios of `efficient_time_priced`).
pub const PLANNER_HOVER_STEPS: [u32; 12] = [0, 2, 4, 6, 8, 10, 12, 14, 16, 20, 25, 30];

/// One point of the plane: mean steps and mean EE over completed missions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanePoint {
    pub steps: f64,
    pub ee_mbit_per_j: f64,
    pub completion: f64,
}

/// A planner point, with its hover knob.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierPoint {
    pub hover_steps: u32,
    pub point: PlanePoint,
}

/// The frontier's EE at `steps`: linear between the planner's points (sorted by steps),
/// flat beyond its ends, so a learner faster than the fastest planner point is held to that
/// point's EE (the planner has no faster setting to compare with).
pub fn frontier_ee(points: &[FrontierPoint], steps: f64) -> Option<f64> {
    let mut p: Vec<PlanePoint> = points.iter().map(|f| f.point).collect();
    p.sort_by(|a, b| a.steps.total_cmp(&b.steps));
    let (first, last) = (p.first()?, p.last()?);
    if steps <= first.steps {
        return Some(first.ee_mbit_per_j);
    }
    if steps >= last.steps {
        return Some(last.ee_mbit_per_j);
    }
    p.windows(2).find_map(|w| {
        (steps >= w[0].steps && steps <= w[1].steps).then(|| {
            let span = w[1].steps - w[0].steps;
            let f = if span > 0.0 {
                (steps - w[0].steps) / span
            } else {
                0.0
            };
            w[0].ee_mbit_per_j + f * (w[1].ee_mbit_per_j - w[0].ee_mbit_per_j)
        })
    })
}

/// The summary object of an `onboard fly --json` file (its last `{"summary": …}` line).
pub(crate) fn fly_summary(path: &Path) -> Result<Value, CurvesError> {
    read_jsonl(path)?
        .into_iter()
        .rev()
        .find_map(|l| l.get("summary").cloned())
        .ok_or_else(|| CurvesError::Missing {
            path: path.display().to_string(),
            what: "`{\"summary\": …}` line (is it an `onboard fly --json` output?)",
        })
}

fn plane_point(s: &Value) -> Option<PlanePoint> {
    Some(PlanePoint {
        steps: s["mean_steps_completed"].as_f64()?,
        ee_mbit_per_j: s["mean_ee_completed_mbit_per_j"].as_f64()?,
        completion: s["completion_rate"].as_f64()?,
    })
}

/// The planner points a run folder holds (`planner-hover<K>.jsonl`).
pub fn read_frontier(run: &Path) -> Result<Vec<FrontierPoint>, CurvesError> {
    let dir = std::fs::read_dir(run).map_err(|source| CurvesError::Read {
        path: run.display().to_string(),
        source,
    })?;
    let mut out = Vec::new();
    for entry in dir.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(k) = name
            .strip_prefix("planner-hover")
            .and_then(|r| r.strip_suffix(".jsonl"))
            .and_then(|k| k.parse::<u32>().ok())
        else {
            continue;
        };
        if let Some(point) = plane_point(&fly_summary(&entry.path())?) {
            out.push(FrontierPoint {
                hover_steps: k,
                point,
            });
        }
    }
    out.sort_by_key(|f| f.hover_steps);
    if out.is_empty() {
        return Err(CurvesError::Missing {
            path: format!("{}/planner-hover*.jsonl", run.display()),
            what: "planner points (deploy/run.sh writes them with `onboard fly --policy planner`)",
        });
    }
    Ok(out)
}

fn parse_err(path: &Path, line: usize, reason: impl Into<String>) -> CurvesError {
    CurvesError::Parse {
        path: path.display().to_string(),
        line,
        reason: reason.into(),
    }
}

/// The per-scenario flights of an `onboard fly --json` file (its episode lines, which must
/// run 0, 1, 2, … so that index i is scenario i), named by the file.
pub fn read_flights(path: &Path) -> Result<Flights, CurvesError> {
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into(),
    );
    let mut f = Flights {
        name,
        completed: Vec::new(),
        steps: Vec::new(),
        ee_mbit_per_j: Vec::new(),
    };
    for (i, l) in read_jsonl(path)?.iter().enumerate() {
        let Some(episode) = l.get("episode") else {
            continue;
        };
        let line = i + 1;
        if episode.as_u64() != Some(f.len() as u64) {
            return Err(parse_err(
                path,
                line,
                format!(
                    "episode {episode} where {} was due: the flights do not pair by scenario",
                    f.len()
                ),
            ));
        }
        let (Some(outcome), Some(steps), Some(ee)) = (
            l["outcome"].as_str(),
            l["steps"].as_f64(),
            l["ee_mbit_per_j"].as_f64(),
        ) else {
            return Err(parse_err(
                path,
                line,
                "an episode line without outcome, steps and ee_mbit_per_j",
            ));
        };
        f.completed.push(outcome == "success");
        f.steps.push(steps);
        f.ee_mbit_per_j.push(ee);
    }
    if f.is_empty() {
        return Err(CurvesError::Missing {
            path: path.display().to_string(),
            what: "episode lines (is it an `onboard fly --json` output?)",
        });
    }
    Ok(f)
}

/// The grid points' flights of a run folder's [`GRID_FILE`], named by their grid point;
/// `None` where the folder holds no such file.
pub fn read_grid(run: &Path) -> Result<Option<Vec<Flights>>, CurvesError> {
    let path = run.join(GRID_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let mut points = Vec::new();
    let mut declared = None;
    for (i, l) in read_jsonl(&path)?.iter().enumerate() {
        if let Some(g) = l.get("grid") {
            declared = g["scenarios"].as_u64();
            continue;
        }
        let Some(name) = l["grid_point"].as_str() else {
            continue;
        };
        let arr = |k: &str| l[k].as_array().cloned().unwrap_or_default();
        let f = Flights {
            name: name.to_string(),
            completed: arr("completed").iter().filter_map(Value::as_bool).collect(),
            steps: arr("steps").iter().filter_map(Value::as_f64).collect(),
            ee_mbit_per_j: arr("ee_mbit_per_j")
                .iter()
                .filter_map(Value::as_f64)
                .collect(),
        };
        let n = arr("completed").len();
        if f.len() != n || f.steps.len() != n || f.ee_mbit_per_j.len() != n || n == 0 {
            return Err(parse_err(
                &path,
                i + 1,
                format!(
                    "grid point {name}: `completed`, `steps` and `ee_mbit_per_j` are not arrays of one length > 0"
                ),
            ));
        }
        points.push(f);
    }
    if points.is_empty() {
        return Err(CurvesError::Missing {
            path: path.display().to_string(),
            what: "grid point lines (`onboard fly --policy planner --planner-grid --json` writes them)",
        });
    }
    if let Some(n) = declared
        && let Some(p) = points.iter().find(|p| p.len() as u64 != n)
    {
        return Err(parse_err(
            &path,
            0,
            format!(
                "grid point {} flew {} scenarios, the grid line says {n}",
                p.name,
                p.len()
            ),
        ));
    }
    Ok(Some(points))
}

/// A grid point on the envelope, by name.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeKnot {
    pub name: String,
    pub point: PlanePoint,
}

/// A run's margin over the envelope of the planner grid, and over the hover-only line, each
/// with its paired bootstrap interval over the scenarios.
#[derive(Debug, Clone)]
pub struct EnvelopeMargin {
    pub envelope: PairedMargin,
    /// Over the hover-only line, paired on the same scenarios (where the hover files hold
    /// episode lines on them).
    pub hover: Option<PairedMargin>,
    /// The envelope's grid points in order of steps.
    pub knots: Vec<EnvelopeKnot>,
}

/// One trained actor against the frontier.
#[derive(Debug, Clone)]
pub struct Margin {
    pub run: PathBuf,
    pub learner: Option<PlanePoint>,
    /// The yardstick's EE at the learner's steps: the envelope's with a planner grid, else
    /// the hover-only line's.
    pub frontier_ee: Option<f64>,
    /// The hover-only line's EE at the learner's steps.
    pub hover_ee: Option<f64>,
    /// With `planner-grid.jsonl`: the margins over the envelope and their intervals.
    pub envelope: Option<EnvelopeMargin>,
}

impl Margin {
    /// Over the yardstick (the envelope where there is one).
    pub fn margin(&self) -> Option<f64> {
        Some(self.learner?.ee_mbit_per_j - self.frontier_ee?)
    }

    /// Over the hover-only line.
    pub fn hover_margin(&self) -> Option<f64> {
        Some(self.learner?.ee_mbit_per_j - self.hover_ee?)
    }

    /// Whether the learner's steps lie within the envelope's knots: past its last point the
    /// margin is read off a flat extension no planner setting flew (false without an
    /// envelope or a learner).
    pub fn within_envelope(&self) -> bool {
        match (&self.envelope, self.learner) {
            (Some(e), Some(l)) => match (e.knots.first(), e.knots.last()) {
                (Some(a), Some(b)) => l.steps >= a.point.steps && l.steps <= b.point.steps,
                _ => false,
            },
            _ => false,
        }
    }

    /// `envelope` or `hover`.
    pub fn yardstick(&self) -> &'static str {
        if self.envelope.is_some() {
            "envelope"
        } else {
            "hover"
        }
    }
}

/// The margins of the learner of `run` (flights `actor`) over the envelope of `grid` and
/// over the hover-only line, paired on the scenarios.
fn envelope_margin(
    run: &Path,
    actor: &Flights,
    grid: &[Flights],
) -> Result<EnvelopeMargin, CurvesError> {
    let refuse = |e: crate::yardstick::YardstickError| CurvesError::Parse {
        path: run.display().to_string(),
        line: 0,
        reason: e.to_string(),
    };
    let envelope =
        paired_margin(actor, grid, LineKind::Envelope, RESAMPLES, SEED).map_err(refuse)?;
    let plane: Vec<(f64, f64)> = grid
        .iter()
        .map(|f| f.plane_point(None).unwrap_or((f64::NAN, f64::NAN)))
        .collect();
    let knots = shared::planner::grid::pareto_front(&plane)
        .into_iter()
        .map(|i| EnvelopeKnot {
            name: grid[i].name.clone(),
            point: PlanePoint {
                steps: plane[i].0,
                ee_mbit_per_j: plane[i].1,
                completion: grid[i].completed.iter().filter(|&&c| c).count() as f64
                    / grid[i].len() as f64,
            },
        })
        .collect();
    let mut hover_files: Vec<(u32, PathBuf)> = std::fs::read_dir(run)
        .map_err(|source| CurvesError::Read {
            path: run.display().to_string(),
            source,
        })?
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let k = name
                .strip_prefix("planner-hover")?
                .strip_suffix(".jsonl")?
                .parse()
                .ok()?;
            Some((k, e.path()))
        })
        .collect();
    hover_files.sort();
    let hover_flights = hover_files
        .iter()
        .map(|(_, p)| read_flights(p))
        .collect::<Result<Vec<_>, _>>();
    let hover = match hover_flights {
        Ok(h) if !h.is_empty() => {
            Some(paired_margin(actor, &h, LineKind::Through, RESAMPLES, SEED).map_err(refuse)?)
        }
        _ => None,
    };
    Ok(EnvelopeMargin {
        envelope,
        hover,
        knots,
    })
}

/// Reads every run's trained-actor evaluation and planner points, draws the plane to `out`
/// and returns the margins (and the first run's frontier).
pub fn compare(
    runs: &[PathBuf],
    out: &Path,
) -> Result<(Vec<FrontierPoint>, Vec<Margin>), CurvesError> {
    let mut margins = Vec::new();
    let mut frontier = Vec::new();
    for run in runs {
        let grid = read_grid(run)?;
        // With a grid, the hover-only line is a second line: a run may lack it.
        let f = match read_frontier(run) {
            Err(_) if grid.is_some() => Vec::new(),
            f => f?,
        };
        let eval = run.join("eval-trained.jsonl");
        let learner = plane_point(&fly_summary(&eval)?);
        let envelope = match (&grid, learner) {
            (Some(g), Some(_)) => Some(envelope_margin(run, &read_flights(&eval)?, g)?),
            _ => None,
        };
        let hover_ee = learner.and_then(|l| frontier_ee(&f, l.steps));
        margins.push(Margin {
            run: run.clone(),
            learner,
            frontier_ee: match &envelope {
                Some(e) => Some(e.envelope.line_ee),
                None => hover_ee,
            },
            hover_ee,
            envelope,
        });
        if frontier.is_empty() {
            frontier = f;
        }
    }
    draw(&frontier, &margins, out)?;
    Ok((frontier, margins))
}

/// A learner's cross with its label `(dx, dy)` pixels off (see `label_offsets`), and a thin
/// line from the cross to a label that had to move away from it. (A macro: the composed
/// element's type names the backend and every part.)
macro_rules! labelled_cross {
    ($at:expr, $label:expr, $offset:expr, $colour:expr) => {{
        let (dx, dy): (i32, i32) = $offset;
        let leader = if (dx, dy) == LABEL_LEVEL {
            vec![]
        } else {
            vec![(0, 0), (9 + dx, dy + 6)]
        };
        EmptyElement::at($at)
            + Cross::new((0, 0), 6, $colour.stroke_width(2))
            + PathElement::new(leader, RGBColor(150, 150, 150).stroke_width(1))
            + Text::new($label, (10 + dx, dy), ("sans-serif", 12))
    }};
}

fn draw(frontier: &[FrontierPoint], margins: &[Margin], out: &Path) -> Result<(), CurvesError> {
    register_font()?;
    let err = |reason: String| CurvesError::Draw {
        path: out.display().to_string(),
        reason,
    };
    let envelope = margins.iter().find_map(|m| m.envelope.as_ref());
    let pts: Vec<PlanePoint> = frontier
        .iter()
        .map(|f| f.point)
        .chain(
            envelope
                .iter()
                .flat_map(|e| e.knots.iter().map(|k| k.point)),
        )
        .chain(margins.iter().filter_map(|m| m.learner))
        .collect();
    let x_max = pts.iter().map(|p| p.steps).fold(1.0, f64::max) * 1.1;
    let x_min = pts.iter().map(|p| p.steps).fold(f64::INFINITY, f64::min) * 0.9;
    let y_max = pts
        .iter()
        .map(|p| p.ee_mbit_per_j)
        .fold(PAPER_POINT.1, f64::max)
        * 1.15;
    let root = BitMapBackend::new(out, (1000, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    // The plane on top; below it the margins, which at the plane's scale are a few pixels.
    let (upper, lower) = root.split_vertically(700);
    let mut chart = ChartBuilder::on(&upper)
        .caption(
            "EE against steps, completed missions (test set, mean action)",
            ("sans-serif", 22),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x_min.min(x_max - 1.0)..x_max, 0.0..y_max)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("steps (mean over completed missions)")
        .y_desc("EE (Mbit/J, mean over completed missions)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let line: Vec<(f64, f64)> = frontier
        .iter()
        .map(|f| (f.point.steps, f.point.ee_mbit_per_j))
        .collect();
    chart
        .draw_series(LineSeries::new(line.clone(), BLACK.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label(if envelope.is_some() {
            "mission planner over its hover knob alone (V_eco, margin 1.1)"
        } else {
            "mission planner over its hover knob (the frontier)"
        })
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.stroke_width(2)));
    let blue = RGBColor(31, 119, 180);
    if let Some(e) = envelope {
        let knots: Vec<(f64, f64)> = e
            .knots
            .iter()
            .map(|k| (k.point.steps, k.point.ee_mbit_per_j))
            .collect();
        chart
            .draw_series(LineSeries::new(knots.clone(), blue.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(format!(
                "upper envelope of the planner over {} settings of every knob (the yardstick)",
                e.envelope.points
            ))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], blue.stroke_width(2)));
        chart
            .draw_series(knots.iter().map(|&p| Circle::new(p, 3, blue.filled())))
            .map_err(|e| err(e.to_string()))?;
    }
    // Every point drawn, every tenth hover setting named: the dense knots' labels overlap.
    chart
        .draw_series(frontier.iter().map(|f| {
            let label = if f.hover_steps % 10 == 0 {
                format!("hover {}", f.hover_steps)
            } else {
                String::new()
            };
            EmptyElement::at((f.point.steps, f.point.ee_mbit_per_j))
                + Circle::new((0, 0), 3, BLACK.filled())
                + Text::new(label, (6, 6), ("sans-serif", 13))
        }))
        .map_err(|e| err(e.to_string()))?;
    let red = RGBColor(214, 39, 40);
    let learners: Vec<(usize, PlanePoint)> = margins
        .iter()
        .enumerate()
        .filter_map(|(i, m)| Some((i, m.learner?)))
        .collect();
    let pixels: Vec<(i32, i32)> = learners
        .iter()
        .map(|(_, l)| chart.backend_coord(&(l.steps, l.ee_mbit_per_j)))
        .collect();
    let labels: Vec<String> = learners
        .iter()
        .map(|(i, l)| format!("#{} ({:.1} %)", i + 1, 100.0 * l.completion))
        .collect();
    let offsets = place_labels(
        &pixels,
        &labels,
        chart.plotting_area().get_pixel_range().1.end,
    );
    chart
        .draw_series(learners.iter().zip(labels).zip(&offsets).map(
            |((&(_, l), label), &offset)| {
                labelled_cross!((l.steps, l.ee_mbit_per_j), label, offset, red)
            },
        ))
        .map_err(|e| err(e.to_string()))?
        .label("trained actor of run #k (its completion), see the table")
        .legend(move |(x, y)| Cross::new((x + 9, y), 5, red.stroke_width(2)));
    let grey = RGBColor(120, 120, 120);
    chart
        .draw_series(std::iter::once(
            EmptyElement::at(PAPER_POINT)
                + TriangleMarker::new((0, 0), 6, grey.filled())
                + Text::new("paper (quoted)", (8, -6), ("sans-serif", 12)),
        ))
        .map_err(|e| err(e.to_string()))?
        .label("the paper's CG-SAC, 0.72 Mbit/J at 107.6 steps (quoted, not ours)")
        .legend(move |(x, y)| TriangleMarker::new((x + 9, y), 5, grey.filled()));
    draw_legend(&mut chart).map_err(err)?;
    draw_margins(&lower, frontier, margins).map_err(err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Vertical distance between two labels of clustered points, in pixels (12 px text).
const LABEL_GAP_PX: i32 = 14;

/// Height of a label's text, in pixels.
const LABEL_HEIGHT_PX: i32 = 12;

/// A label level with its point: the text's top-left 6 px above it, the 12 px text centred.
const LABEL_LEVEL: (i32, i32) = (0, -6);

/// A generous width for the longest of `labels` in the 12 px sans-serif face (≈ 6.5 px a
/// character), so that a second column of labels starts clear of the first.
fn label_width_px(labels: &[String]) -> i32 {
    labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as i32 * 7
}

/// `label_offsets` for these labels at the plots' gap, above the plotting area's foot `bottom`.
fn place_labels(pixels: &[(i32, i32)], labels: &[String], bottom: i32) -> Vec<(i32, i32)> {
    label_offsets(pixels, LABEL_GAP_PX, label_width_px(labels), bottom)
}

/// Where each point's label goes, as a pixel offset `(dx, dy)` from the point to the text's
/// top-left (the text sits 10 px right of the point, `dx` further): level with the point
/// (`LABEL_LEVEL`) unless a label above it is nearer than `gap`, then just below that one.
/// A stack that would run past `bottom` (the plotting area's lower edge; eighteen seeds of one
/// cluster did) goes on in a new column right of the stack's labels, `width` pixels each.
/// Top to bottom on the picture; points whose labels would collide are usually one cluster of
/// seeds, whose crosses overlap too.
fn label_offsets(pixels: &[(i32, i32)], gap: i32, width: i32, bottom: i32) -> Vec<(i32, i32)> {
    /// One column of the current stack: where its labels' text starts (column 0: beside
    /// each label's own point), the top of its last label, and its right edge.
    struct Column {
        left: Option<i32>,
        last: i32,
        right: i32,
    }
    let mut order: Vec<usize> = (0..pixels.len()).collect();
    order.sort_by_key(|&i| (pixels[i].1, pixels[i].0));
    let mut offsets = vec![LABEL_LEVEL; pixels.len()];
    let mut stack: Vec<Column> = Vec::new();
    for i in order {
        let (x, y) = pixels[i];
        let want = y + LABEL_LEVEL.1;
        let own_left = x + 10;
        if stack.iter().all(|c| want >= c.last + gap) {
            // Clear of every label above it: a new stack, level with its point.
            stack = vec![Column {
                left: None,
                last: want,
                right: own_left + width,
            }];
            continue;
        }
        // A column that ran past the bottom once stays full (its last label only moves
        // down), so column 0's labels, which keep to their own x, never meet column 1's.
        let slot = stack
            .iter()
            .position(|c| want.max(c.last + gap) + LABEL_HEIGHT_PX <= bottom);
        let (c, top) = match slot {
            Some(c) => (c, want.max(stack[c].last + gap)),
            None => {
                let left = stack.last().map_or(own_left, |c| c.right + 8);
                stack.push(Column {
                    left: Some(left),
                    last: want,
                    right: left + width,
                });
                (stack.len() - 1, want.min(bottom - LABEL_HEIGHT_PX))
            }
        };
        let column = &mut stack[c];
        let left = column.left.unwrap_or(own_left);
        column.last = top;
        column.right = column.right.max(left + width);
        offsets[i] = (left - own_left, top - y);
    }
    offsets
}

/// The margins themselves (EE minus the frontier's at the same steps) against steps, on a
/// scale where hundredths of a Mbit/J show: the learners, the frontier as the zero line, and
/// the paper's quoted point measured against the same frontier.
fn draw_margins(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    frontier: &[FrontierPoint],
    margins: &[Margin],
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let envelope = margins.iter().find_map(|m| m.envelope.as_ref());
    let yardstick_ee = |steps: f64| match envelope {
        Some(e) => Some(e.envelope.line.ee_at(steps)),
        None => frontier_ee(frontier, steps),
    };
    let paper = yardstick_ee(PAPER_POINT.0).map(|f| PAPER_POINT.1 - f);
    // The learners' 95 % intervals, where there are.
    let intervals: Vec<(f64, f64, f64)> = margins
        .iter()
        .filter_map(|m| {
            let e = m.envelope.as_ref()?;
            Some((m.learner?.steps, e.envelope.lo, e.envelope.hi))
        })
        .collect();
    let learners: Vec<(usize, f64, f64)> = margins
        .iter()
        .enumerate()
        .filter_map(|(i, m)| Some((i, m.learner?.steps, m.margin()?)))
        .collect();
    let steps = learners
        .iter()
        .map(|l| l.1)
        .chain(paper.map(|_| PAPER_POINT.0));
    let (x_lo, x_hi) = steps.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    let (x_lo, x_hi) = if x_lo.is_finite() {
        (x_lo - 3.0, x_hi + 3.0)
    } else {
        (80.0, 120.0)
    };
    let ys = learners
        .iter()
        .map(|l| l.2)
        .chain(paper)
        .chain([0.0])
        .chain(intervals.iter().flat_map(|i| [i.1, i.2]));
    let (y_lo, y_hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    let pad = ((y_hi - y_lo) * 0.2).max(0.005);
    // Room under the lowest point for the legend box (lower right), which hid a run's
    // cross where the points reached the panel's foot.
    let pad_lo = ((y_hi - y_lo) * 0.8).max(0.01);
    let mut chart = ChartBuilder::on(area)
        .caption(
            if envelope.is_some() {
                "margin over the planner's envelope at the actor's own steps (95 % paired bootstrap)"
            } else {
                "margin over the frontier at the actor's own steps"
            },
            ("sans-serif", 18),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x_lo..x_hi, (y_lo - pad_lo)..(y_hi + pad))
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("steps (mean over completed missions)")
        .y_desc("margin (Mbit/J)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new(
            [(x_lo, 0.0), (x_hi, 0.0)],
            BLACK.stroke_width(2),
        ))
        .map_err(|x| e(&x))?
        .label(if envelope.is_some() {
            "the planner's upper envelope (margin 0)"
        } else {
            "the planner frontier (margin 0)"
        })
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.stroke_width(2)));
    let red = RGBColor(214, 39, 40);
    chart
        .draw_series(intervals.iter().map(|&(steps, lo, hi)| {
            PathElement::new([(steps, lo), (steps, hi)], red.stroke_width(1))
        }))
        .map_err(|x| e(&x))?;
    let pixels: Vec<(i32, i32)> = learners
        .iter()
        .map(|&(_, steps, m)| chart.backend_coord(&(steps, m)))
        .collect();
    let labels: Vec<String> = learners
        .iter()
        .map(|&(i, _, m)| format!("#{} {m:+.3}", i + 1))
        .collect();
    let offsets = place_labels(
        &pixels,
        &labels,
        chart.plotting_area().get_pixel_range().1.end,
    );
    chart
        .draw_series(learners.iter().zip(labels).zip(&offsets).map(
            |((&(_, steps, m), label), &offset)| labelled_cross!((steps, m), label, offset, red),
        ))
        .map_err(|x| e(&x))?
        .label("trained actor of run #k and its margin")
        .legend(move |(x, y)| Cross::new((x + 9, y), 5, red.stroke_width(2)));
    if let Some(m) = paper {
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((PAPER_POINT.0, m))
                    + TriangleMarker::new((0, 0), 6, grey.filled())
                    + Text::new(
                        format!("paper (quoted) {m:+.3}"),
                        (8, -6),
                        ("sans-serif", 12),
                    ),
            ))
            .map_err(|x| e(&x))?
            .label("the paper's point against this frontier (quoted, not ours)")
            .legend(move |(x, y)| TriangleMarker::new((x + 9, y), 5, grey.filled()));
    }
    draw_legend(&mut chart)
}

/// The terminal report: planner points, one row per run, `frontier:` key=value lines.
pub fn render(frontier: &[FrontierPoint], margins: &[Margin]) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    let mut t = String::new();
    let first_envelope = margins.iter().find_map(|m| m.envelope.as_ref());
    // With a grid, "frontier EE" and "margin" are the envelope's; the hover-only line's
    // margin and the interval follow.
    t.push_str(&format!(
        "{:<44} {:>10} {:>8} {:>13} {:>12} {:>8}",
        "policy",
        "completion",
        "steps",
        "EE completed",
        if first_envelope.is_some() {
            "envelope EE"
        } else {
            "frontier EE"
        },
        "margin"
    ));
    if first_envelope.is_some() {
        t.push_str(&format!(" {:>19} {:>12}", "95 % interval", "hover margin"));
    }
    t.push('\n');
    for p in frontier {
        t.push_str(&format!(
            "{:<44} {:>9.1}% {:>8.1} {:>13.3} {:>12} {:>8}\n",
            format!("planner, hover {}", p.hover_steps),
            100.0 * p.point.completion,
            p.point.steps,
            p.point.ee_mbit_per_j,
            "",
            ""
        ));
    }
    if let Some(e) = first_envelope {
        for k in &e.knots {
            t.push_str(&format!(
                "{:<44} {:>9.1}% {:>8.1} {:>13.3} {:>12} {:>8}\n",
                format!("planner envelope, {}", k.name),
                100.0 * k.point.completion,
                k.point.steps,
                k.point.ee_mbit_per_j,
                "",
                ""
            ));
        }
    }
    for (i, m) in margins.iter().enumerate() {
        let name = format!("#{} {}", i + 1, m.run.display());
        t.push_str(&format!(
            "{:<44} {:>9}% {:>8} {:>13} {:>12} {:>8}",
            name,
            f(m.learner.map(|l| 100.0 * l.completion), 1),
            f(m.learner.map(|l| l.steps), 1),
            f(m.learner.map(|l| l.ee_mbit_per_j), 3),
            f(m.frontier_ee, 3),
            f(m.margin(), 3)
        ));
        if let Some(e) = &m.envelope {
            t.push_str(&format!(
                " {:>19} {:>12}",
                format!("[{:+.4}, {:+.4}]", e.envelope.lo, e.envelope.hi),
                f(m.hover_margin(), 3)
            ));
        }
        t.push('\n');
    }
    for m in margins {
        t.push_str(&format!(
            "frontier: run={} completion={} steps={} ee_completed={} frontier_ee={} margin={} yardstick={}",
            m.run.display(),
            f(m.learner.map(|l| l.completion), 3),
            f(m.learner.map(|l| l.steps), 1),
            f(m.learner.map(|l| l.ee_mbit_per_j), 3),
            f(m.frontier_ee, 3),
            f(m.margin(), 3),
            m.yardstick()
        ));
        if let Some(e) = &m.envelope {
            let h = e.hover.as_ref();
            t.push_str(&format!(
                " envelope_ee={:.4} hover_ee={} hover_margin={} margin_lo={:.4} margin_hi={:.4} hover_margin_lo={} hover_margin_hi={} scenarios={} grid_points={} envelope_points={} resamples={} within_envelope={}",
                e.envelope.line_ee,
                f(m.hover_ee, 4),
                f(m.hover_margin(), 4),
                e.envelope.lo,
                e.envelope.hi,
                f(h.map(|h| h.lo), 4),
                f(h.map(|h| h.hi), 4),
                e.envelope.scenarios,
                e.envelope.points,
                e.knots.len(),
                e.envelope.resamples,
                m.within_envelope()
            ));
        }
        t.push('\n');
    }
    let ms: Vec<f64> = margins.iter().filter_map(Margin::margin).collect();
    let mean_min = |v: &[f64]| {
        (
            v.iter().sum::<f64>() / v.len() as f64,
            v.iter().copied().fold(f64::INFINITY, f64::min),
        )
    };
    if !ms.is_empty() {
        let (mean, min) = mean_min(&ms);
        t.push_str(&format!(
            "frontier_seeds: n={} margin_mean={mean:.3} margin_min={min:.3}",
            ms.len(),
        ));
        let with: Vec<&Margin> = margins.iter().filter(|m| m.envelope.is_some()).collect();
        let yardstick = match with.len() {
            0 => "hover",
            k if k == margins.len() => "envelope",
            _ => "mixed",
        };
        t.push_str(&format!(" yardstick={yardstick}"));
        let env: Vec<f64> = with.iter().filter_map(|m| m.margin()).collect();
        let hover: Vec<f64> = with.iter().filter_map(|m| m.hover_margin()).collect();
        let lo: Vec<f64> = with
            .iter()
            .filter_map(|m| m.envelope.as_ref())
            .map(|e| e.envelope.lo)
            .collect();
        if !env.is_empty() {
            let (mean, min) = mean_min(&env);
            t.push_str(&format!(
                " envelope_n={} envelope_margin_mean={mean:.4} envelope_margin_min={min:.4} envelope_margin_lo_min={:.4}",
                env.len(),
                mean_min(&lo).1
            ));
        }
        if !hover.is_empty() {
            let (mean, min) = mean_min(&hover);
            t.push_str(&format!(
                " hover_margin_mean={mean:.4} hover_margin_min={min:.4}"
            ));
        }
        t.push('\n');
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(hover: u32, steps: f64, ee: f64) -> FrontierPoint {
        FrontierPoint {
            hover_steps: hover,
            point: PlanePoint {
                steps,
                ee_mbit_per_j: ee,
                completion: 1.0,
            },
        }
    }

    #[test]
    fn labels_of_clustered_points_stack_apart_and_lone_ones_stay_level() {
        // Three seeds within a few pixels of each other, one far away.
        let px = [(500, 300), (503, 296), (498, 301), (200, 100)];
        let off = label_offsets(&px, 14, 80, 1000);
        assert_eq!(off[3], LABEL_LEVEL, "a lone point's label is level with it");
        let mut tops: Vec<i32> = (0..3).map(|i| px[i].1 + off[i].1).collect();
        tops.sort();
        assert!(tops.windows(2).all(|w| w[1] - w[0] >= 14), "{tops:?}");
        // The topmost of the cluster keeps its place; the others move down, not up, and
        // with room below stay in one column.
        assert_eq!(off[1], LABEL_LEVEL);
        assert!((0..3).all(|i| off[i].1 >= -6 && off[i].0 == 0), "{off:?}");
        assert!(label_offsets(&[], 14, 80, 1000).is_empty());
    }

    #[test]
    fn a_stack_that_would_run_past_the_bottom_goes_on_in_columns_that_do_not_overlap() {
        // Eighteen seeds within 40 px of each other, 80 px above the plotting area's foot
        // (the margin panel of step 22's eighteen `reference` runs), and one lone point.
        let mut px: Vec<(i32, i32)> = (0..18).map(|k| (400 + 7 * k, 850 + (k * 5) % 11)).collect();
        px.push((100, 300));
        let (gap, width, bottom) = (14, 80, 930);
        let off = label_offsets(&px, gap, width, bottom);
        assert_eq!(off[18], LABEL_LEVEL);
        let rects: Vec<(i32, i32)> = px
            .iter()
            .zip(&off)
            .map(|(&(x, y), &(dx, dy))| (x + 10 + dx, y + dy))
            .collect();
        for (i, &(left, top)) in rects.iter().enumerate() {
            assert!(
                top + LABEL_HEIGHT_PX <= bottom,
                "label {i} runs past the foot: {top}"
            );
            for (j, &(l2, t2)) in rects.iter().enumerate().skip(i + 1) {
                let apart =
                    (top - t2).abs() >= LABEL_HEIGHT_PX || left + width <= l2 || l2 + width <= left;
                assert!(
                    apart,
                    "labels {i} at {:?} and {j} at {:?} overlap",
                    rects[i], rects[j]
                );
            }
        }
        assert!(
            off[..18].iter().any(|&(dx, _)| dx > 0),
            "one column of 18 does not fit in 80 px, a second was needed: {off:?}"
        );
    }

    #[test]
    fn frontier_interpolates_and_is_flat_beyond_its_ends() {
        let f = [pt(10, 110.0, 0.6), pt(0, 85.0, 0.4), pt(30, 160.0, 0.8)];
        assert_eq!(frontier_ee(&f, 85.0), Some(0.4));
        assert!((frontier_ee(&f, 97.5).unwrap() - 0.5).abs() < 1e-12);
        assert!((frontier_ee(&f, 135.0).unwrap() - 0.7).abs() < 1e-12);
        assert_eq!(frontier_ee(&f, 60.0), Some(0.4));
        assert_eq!(frontier_ee(&f, 400.0), Some(0.8));
        assert_eq!(frontier_ee(&[], 100.0), None);
    }

    #[test]
    fn compare_reads_runs_draws_and_reports_margins() {
        if register_font().is_err() {
            eprintln!("no font on this machine: drawing not tested");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run-a");
        std::fs::create_dir(&run).unwrap();
        let summary = |steps: f64, ee: f64, c: f64| {
            format!(
                "{{\"episode\": 0}}\n{{\"summary\": {{\"mean_steps_completed\": {steps}, \
                 \"mean_ee_completed_mbit_per_j\": {ee}, \"completion_rate\": {c}}}}}\n"
            )
        };
        std::fs::write(run.join("planner-hover0.jsonl"), summary(85.0, 0.5, 1.0)).unwrap();
        std::fs::write(run.join("planner-hover10.jsonl"), summary(107.0, 0.7, 1.0)).unwrap();
        std::fs::write(run.join("eval-trained.jsonl"), summary(96.0, 0.55, 0.97)).unwrap();
        let out = dir.path().join("plane.png");
        let (f, m) = compare(std::slice::from_ref(&run), &out).unwrap();
        assert_eq!(f.len(), 2);
        assert!((m[0].margin().unwrap() - (0.55 - 0.6)).abs() < 1e-12);
        assert!(std::fs::metadata(&out).unwrap().len() > 1000);
        // The plane and, below it, the margin panel: a 1000 × 1000 PNG (IHDR width, height).
        let png = std::fs::read(&out).unwrap();
        let be = |i: usize| u32::from_be_bytes(png[i..i + 4].try_into().unwrap());
        assert_eq!((be(16), be(20)), (1000, 1000));
        let text = render(&f, &m);
        assert!(text.contains("margin=-0.050"), "{text}");
        assert!(
            text.contains("frontier_seeds: n=1 margin_mean=-0.050"),
            "{text}"
        );
        // A run without planner points is an error that names the files.
        std::fs::remove_file(run.join("planner-hover0.jsonl")).unwrap();
        std::fs::remove_file(run.join("planner-hover10.jsonl")).unwrap();
        let e = compare(&[run], &out).unwrap_err().to_string();
        assert!(e.contains("planner-hover"), "{e}");
    }

    /// A `fly --json` file: one episode line per (completed, steps, EE), then a summary of
    /// the completed ones.
    fn fly_file(episodes: &[(bool, f64, f64)]) -> String {
        let mut t = String::new();
        for (i, &(c, steps, ee)) in episodes.iter().enumerate() {
            let outcome = if c { "success" } else { "timeout" };
            t.push_str(&format!(
                "{{\"episode\": {i}, \"outcome\": \"{outcome}\", \"steps\": {steps}, \"ee_mbit_per_j\": {ee}}}\n"
            ));
        }
        let done: Vec<_> = episodes.iter().filter(|e| e.0).collect();
        let mean = |f: fn(&(bool, f64, f64)) -> f64| {
            done.iter().map(|e| f(e)).sum::<f64>() / done.len() as f64
        };
        t.push_str(&format!(
            "{{\"summary\": {{\"mean_steps_completed\": {}, \"mean_ee_completed_mbit_per_j\": {}, \"completion_rate\": {}}}}}\n",
            mean(|e| e.1),
            mean(|e| e.2),
            done.len() as f64 / episodes.len() as f64
        ));
        t
    }

    /// A `fly --planner-grid --json` line.
    fn grid_line(name: &str, episodes: &[(bool, f64, f64)]) -> String {
        serde_json::json!({
            "grid_point": name,
            "settings": {},
            "summary": {},
            "completed": episodes.iter().map(|e| e.0).collect::<Vec<_>>(),
            "steps": episodes.iter().map(|e| e.1).collect::<Vec<_>>(),
            "ee_mbit_per_j": episodes.iter().map(|e| e.2).collect::<Vec<_>>(),
        })
        .to_string()
    }

    #[test]
    fn with_a_planner_grid_the_margin_is_over_its_envelope_with_an_interval() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path().join("run-g");
        std::fs::create_dir(&run).unwrap();
        let n = 30;
        // Every policy shares the scenarios' wobble; the actor also has its own.
        let wob = |i: usize| 0.02 * (((i * 7919) % 101) as f64 / 100.0 - 0.5);
        let own = |i: usize| 0.004 * (((i * 31) % 17) as f64 / 16.0 - 0.5);
        let eps = |steps: f64, ee: f64, own_noise: bool| -> Vec<(bool, f64, f64)> {
            (0..n)
                .map(|i| {
                    let noise = if own_noise { own(i) } else { 0.0 };
                    (true, steps, ee + wob(i) + noise)
                })
                .collect()
        };
        std::fs::write(
            run.join("planner-hover0.jsonl"),
            fly_file(&eps(90.0, 0.60, false)),
        )
        .unwrap();
        std::fs::write(
            run.join("planner-hover10.jsonl"),
            fly_file(&eps(110.0, 0.70, false)),
        )
        .unwrap();
        let actor = eps(105.0, 0.70, true);
        std::fs::write(run.join("eval-trained.jsonl"), fly_file(&actor)).unwrap();
        // The grid: two envelope points, 0.72 at 100 and 0.74 at 110, and a dominated one.
        let grid = [
            grid_line("a", &eps(100.0, 0.72, false)),
            grid_line("b", &eps(110.0, 0.74, false)),
            grid_line("dominated", &eps(112.0, 0.71, false)),
            format!("{{\"grid\": {{\"points\": 3, \"scenarios\": {n}}}}}"),
        ];
        std::fs::write(run.join(GRID_FILE), grid.join("\n")).unwrap();
        let drawn = register_font().is_ok();
        let out = dir.path().join("plane.png");
        let (f, m) = if drawn {
            compare(std::slice::from_ref(&run), &out).unwrap()
        } else {
            eprintln!("no font on this machine: drawing not tested");
            let f = read_frontier(&run).unwrap();
            let g = read_grid(&run).unwrap().unwrap();
            let flights = read_flights(&run.join("eval-trained.jsonl")).unwrap();
            let e = envelope_margin(&run, &flights, &g).unwrap();
            let learner = plane_point(&fly_summary(&run.join("eval-trained.jsonl")).unwrap());
            let hover_ee = frontier_ee(&f, 105.0);
            (
                f,
                vec![Margin {
                    run: run.clone(),
                    learner,
                    frontier_ee: Some(e.envelope.line_ee),
                    hover_ee,
                    envelope: Some(e),
                }],
            )
        };
        let e = m[0].envelope.as_ref().unwrap();
        assert_eq!(m[0].yardstick(), "envelope");
        let names: Vec<&str> = e.knots.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        // Envelope 0.73 at 105 steps; hover-only line 0.675 there.
        let mean_own = (0..n).map(own).sum::<f64>() / n as f64;
        assert!(
            (e.envelope.line_ee - (0.73 + (0..n).map(wob).sum::<f64>() / n as f64)).abs() < 1e-9
        );
        assert!(
            (m[0].margin().unwrap() - (-0.03 + mean_own)).abs() < 1e-9,
            "{:?}",
            m[0].margin()
        );
        assert!((m[0].hover_margin().unwrap() - (0.025 + mean_own)).abs() < 1e-9);
        assert!(e.envelope.lo < m[0].margin().unwrap() && m[0].margin().unwrap() < e.envelope.hi);
        let h = e.hover.as_ref().unwrap();
        assert!(h.lo < h.margin && h.margin < h.hi, "{h:?}");
        assert_eq!((e.envelope.scenarios, e.envelope.points), (n, 3));
        let text = render(&f, &m);
        for key in [
            "margin=-0.0",
            "yardstick=envelope",
            "envelope_ee=0.7",
            "hover_ee=0.6",
            "hover_margin=0.02",
            "margin_lo=-0.0",
            "margin_hi=-0.0",
            "scenarios=30",
            "grid_points=3",
            "envelope_points=2",
            "frontier_seeds: n=1 margin_mean=-0.0",
            "envelope_margin_mean=-0.0",
            "envelope_margin_min=-0.0",
            "planner envelope, a",
            "planner, hover 10",
        ] {
            assert!(text.contains(key), "{key}: {text}");
        }
        if drawn {
            assert!(std::fs::metadata(&out).unwrap().len() > 1000);
        }
        // A grid on other scenarios (fewer of them) is refused, naming the point.
        let short = [
            grid_line("a", &eps(100.0, 0.72, false)[..n - 1]),
            grid_line("b", &eps(110.0, 0.74, false)[..n - 1]),
        ];
        std::fs::write(run.join(GRID_FILE), short.join("\n")).unwrap();
        let flights = read_flights(&run.join("eval-trained.jsonl")).unwrap();
        let g = read_grid(&run).unwrap().unwrap();
        let err = envelope_margin(&run, &flights, &g).unwrap_err().to_string();
        assert!(
            err.contains("`a`") && err.contains("not the same scenario set"),
            "{err}"
        );
        // Episode lines out of order do not pair.
        std::fs::write(
            run.join("eval-trained.jsonl"),
            "{\"episode\": 1, \"outcome\": \"success\", \"steps\": 100, \"ee_mbit_per_j\": 0.7}\n",
        )
        .unwrap();
        let err = read_flights(&run.join("eval-trained.jsonl"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("do not pair"), "{err}");
    }

    #[test]
    fn without_a_grid_the_hover_line_is_the_yardstick() {
        let m = Margin {
            run: PathBuf::from("r"),
            learner: Some(PlanePoint {
                steps: 100.0,
                ee_mbit_per_j: 0.7,
                completion: 1.0,
            }),
            frontier_ee: Some(0.68),
            hover_ee: Some(0.68),
            envelope: None,
        };
        let text = render(&[pt(10, 100.0, 0.68)], &[m]);
        assert!(
            text.contains("frontier_ee=0.680 margin=0.020 yardstick=hover\n"),
            "{text}"
        );
        assert!(!text.contains("envelope"), "{text}");
        assert!(
            text.contains(
                "frontier_seeds: n=1 margin_mean=0.020 margin_min=0.020 yardstick=hover\n"
            ),
            "{text}"
        );
    }
}
