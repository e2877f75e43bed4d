//! `server curves --run DIR`: the learning-curve picture of a training run,
//! `DIR/curves.png`. Validation completion, energy efficiency and steps (from
//! `validation.jsonl`) against wall time, completion also against environment steps, the
//! training window's completion (from `metrics.jsonl`) beside it, and the project's mission
//! planner (no hover) on the same validation scenarios as a dashed line.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde_json::Value;

use crate::train::TrainProfile;

/// Why the picture could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum CurvesError {
    /// A run file is missing or unreadable.
    #[error("cannot read `{path}`")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A line of a run file is not JSON.
    #[error("`{path}` line {line}: {reason}")]
    Parse {
        path: String,
        line: usize,
        reason: String,
    },
    /// Nothing to draw.
    #[error("`{path}` holds no validation: was the run trained with `validation_every_s` > 0?")]
    Empty { path: String },
    /// A file or set of files lacks what a picture needs.
    #[error("`{path}` holds no {what}")]
    Missing { path: String, what: &'static str },
    /// No font for the labels.
    #[error(
        "no TrueType font for the labels: none of {tried} exists (set UAV_ISAC_FONT to a .ttf file)"
    )]
    NoFont { tried: String },
    /// plotters failed.
    #[error("drawing `{path}`: {reason}")]
    Draw { path: String, reason: String },
}

const FONTS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

pub(crate) fn register_font() -> Result<(), CurvesError> {
    let candidates: Vec<PathBuf> = std::env::var_os("UAV_ISAC_FONT")
        .map(PathBuf::from)
        .into_iter()
        .chain(FONTS.iter().map(PathBuf::from))
        .collect();
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            // plotters keeps fonts for the process's lifetime.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
        }
    }
    Err(CurvesError::NoFont {
        tried: candidates
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

pub(crate) fn read_jsonl(path: &Path) -> Result<Vec<Value>, CurvesError> {
    let text = std::fs::read_to_string(path).map_err(|source| CurvesError::Read {
        path: path.display().to_string(),
        source,
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| CurvesError::Parse {
                path: path.display().to_string(),
                line: i + 1,
                reason: e.to_string(),
            })
        })
        .collect()
}

/// One curve: (x, y) points.
type Series = Vec<(f64, f64)>;

fn series(lines: &[Value], x: &str, y: &str, x_scale: f64) -> Series {
    lines
        .iter()
        .filter_map(|l| Some((l[x].as_f64()? * x_scale, l[y].as_f64()?)))
        .collect()
}

struct Panel<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    curves: Vec<(&'a str, Series, RGBColor)>,
    planner: Option<f64>,
    /// A share in [0, 1]: the axis ends at 1.
    share: bool,
}

fn draw_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    p: &Panel,
) -> Result<(), String> {
    let pts = p.curves.iter().flat_map(|c| c.1.iter());
    let x_max = pts.clone().map(|q| q.0).fold(1e-9, f64::max);
    let mut y_max = pts.map(|q| q.1).fold(p.planner.unwrap_or(0.0), f64::max);
    y_max = if p.share { 1.0 } else { y_max * 1.1 + 1e-9 };
    let mut chart = ChartBuilder::on(area)
        .caption(p.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(p.x_label)
        .y_desc(p.y_label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| e.to_string())?;
    for (name, pts, color) in &p.curves {
        let c = *color;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    if let Some(level) = p.planner {
        let dashes = (0..40).map(|k| {
            let a = x_max * k as f64 / 40.0;
            PathElement::new(
                [(a, level), (a + x_max / 80.0, level)],
                BLACK.stroke_width(1),
            )
        });
        chart
            .draw_series(dashes)
            .map_err(|e| e.to_string())?
            .label("mission planner, no hover")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.stroke_width(1)));
    }
    draw_legend(&mut chart)
}

/// The project's legend box (lower right, on a translucent white ground), for every plot.
pub(crate) fn draw_legend<'a, 'b>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
) -> Result<(), String>
where
    'b: 'a,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| e.to_string())
}

/// Draws `run/curves.png` from the run's logs; returns its path.
pub fn draw(run: &Path) -> Result<PathBuf, CurvesError> {
    let val_path = run.join("validation.jsonl");
    let validation = read_jsonl(&val_path)?;
    if validation.is_empty() {
        return Err(CurvesError::Empty {
            path: val_path.display().to_string(),
        });
    }
    let training = read_jsonl(&run.join("metrics.jsonl"))?;
    // The planner flies the validation scenarios of the run's world (its profile copy).
    let planner = TrainProfile::from_file(&run.join("profile.toml"))
        .ok()
        .and_then(|p| {
            let (preset, ablation) = (p.run.preset, p.run.ablation);
            let mut world = preset.world();
            world.task = p.task.clone();
            let n = validation[0]["validation/scenarios"].as_u64()? as usize;
            crate::validation::evaluate_planner(&world, ablation, n, 0).ok()
        });
    register_font()?;
    let out = run.join("curves.png");
    let draw_err = |reason: String| CurvesError::Draw {
        path: out.display().to_string(),
        reason,
    };
    let root = BitMapBackend::new(&out, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(e.to_string()))?;
    let (title, body) = root.split_vertically(40);
    title
        .titled(
            &format!("Learning curves: {}", run.display()),
            ("sans-serif", 22),
        )
        .map_err(|e| draw_err(e.to_string()))?;
    let cells = body.split_evenly((2, 2));
    let min = 1.0 / 60.0;
    let blue = RGBColor(31, 119, 180);
    let orange = RGBColor(255, 127, 14);
    let panels = [
        Panel {
            title: "completion (final curriculum, mean action)",
            x_label: "wall time (min)",
            y_label: "completion (share of missions)",
            curves: vec![
                (
                    "validation",
                    series(&validation, "wall_s", "validation/completion", min),
                    blue,
                ),
                (
                    "training, last 100 episodes",
                    series(&training, "wall_s", "charts/completion_100", min),
                    orange,
                ),
            ],
            planner: planner.as_ref().map(|s| s.completion_rate),
            share: true,
        },
        Panel {
            title: "energy efficiency, completed missions",
            x_label: "wall time (min)",
            y_label: "EE (Mbit/J)",
            curves: vec![(
                "validation",
                series(
                    &validation,
                    "wall_s",
                    "validation/ee_completed_mbit_per_j",
                    min,
                ),
                blue,
            )],
            planner: planner
                .as_ref()
                .and_then(|s| s.mean_ee_completed_mbit_per_j),
            share: false,
        },
        Panel {
            title: "steps, completed missions",
            x_label: "wall time (min)",
            y_label: "steps",
            curves: vec![(
                "validation",
                series(&validation, "wall_s", "validation/steps_completed", min),
                blue,
            )],
            planner: planner.as_ref().and_then(|s| s.mean_steps_completed),
            share: false,
        },
        Panel {
            title: "completion against data",
            x_label: "environment steps (millions)",
            y_label: "completion (share of missions)",
            curves: vec![(
                "validation",
                series(
                    &validation,
                    "learner/env_steps",
                    "validation/completion",
                    1e-6,
                ),
                blue,
            )],
            planner: planner.as_ref().map(|s| s.completion_rate),
            share: true,
        },
    ];
    for (cell, p) in cells.iter().zip(&panels) {
        draw_panel(cell, p).map_err(draw_err)?;
    }
    root.present().map_err(|e| draw_err(e.to_string()))?;
    Ok(run.join("curves.png"))
}
