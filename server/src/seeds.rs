//! `server seeds`: runs of several seeds side by side (what `deploy/run.sh --seeds K` prints
//! at the end): each trained actor's test flights, then their mean and worst.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::curves::CurvesError;
use crate::frontier::fly_summary;

/// One run's trained actor on its test scenarios (`RUN/eval-trained.jsonl`'s summary).
#[derive(Debug, Clone, PartialEq)]
pub struct SeedRow {
    pub run: PathBuf,
    pub completion: f64,
    pub ee_completed: Option<f64>,
    pub steps_completed: Option<f64>,
}

pub fn read_row(run: &Path) -> Result<SeedRow, CurvesError> {
    let path = run.join("eval-trained.jsonl");
    let s = fly_summary(&path)?;
    let completion = s["completion_rate"].as_f64().ok_or(CurvesError::Missing {
        path: path.display().to_string(),
        what: "`completion_rate` in its summary",
    })?;
    Ok(SeedRow {
        run: run.to_path_buf(),
        completion,
        ee_completed: s["mean_ee_completed_mbit_per_j"].as_f64(),
        steps_completed: s["mean_steps_completed"].as_f64(),
    })
}

/// The table and the `seeds: n=… completion_mean=… …` line of the runs' folders.
pub fn table(runs: &[PathBuf]) -> Result<String, CurvesError> {
    let rows = runs
        .iter()
        .map(|r| read_row(r))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(render(&rows))
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// Mean and the worst (`pick` chooses between two) of the values that are there.
fn stats(
    vals: impl Iterator<Item = Option<f64>>,
    pick: fn(f64, f64) -> f64,
) -> (Option<f64>, Option<f64>) {
    let vals: Vec<f64> = vals.flatten().collect();
    if vals.is_empty() {
        return (None, None);
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    (Some(mean), vals.into_iter().reduce(pick))
}

pub fn render(rows: &[SeedRow]) -> String {
    let mut out = format!(
        "{:<48} {:>10} {:>13} {:>16}\n",
        "run", "completion", "EE completed", "steps completed"
    );
    for r in rows {
        let _ = writeln!(
            out,
            "{:<48} {:>9.1}% {:>13} {:>16}",
            r.run.display(),
            100.0 * r.completion,
            fmt(r.ee_completed, 3),
            fmt(r.steps_completed, 1)
        );
    }
    let (c_mean, c_min) = stats(rows.iter().map(|r| Some(r.completion)), f64::min);
    let (ee_mean, ee_min) = stats(rows.iter().map(|r| r.ee_completed), f64::min);
    let (st_mean, st_max) = stats(rows.iter().map(|r| r.steps_completed), f64::max);
    let _ = writeln!(
        out,
        "seeds: n={} completion_mean={} completion_min={} ee_completed_mean={} ee_completed_min={} steps_completed_mean={} steps_completed_max={}",
        rows.len(),
        fmt(c_mean, 3),
        fmt(c_min, 3),
        fmt(ee_mean, 3),
        fmt(ee_min, 3),
        fmt(st_mean, 1),
        fmt(st_max, 1)
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seeds_line_has_the_mean_and_the_worst() {
        let dir = tempfile::tempdir().unwrap();
        let mut runs = Vec::new();
        for (i, (c, ee, st)) in [(1.0, 0.70, 110.0), (0.98, 0.66, 114.0)]
            .into_iter()
            .enumerate()
        {
            let run = dir.path().join(format!("r{i}"));
            std::fs::create_dir(&run).unwrap();
            std::fs::write(
                run.join("eval-trained.jsonl"),
                format!(
                    "{{\"episode\": 0}}\n{{\"summary\": {{\"completion_rate\": {c}, \
                     \"mean_ee_completed_mbit_per_j\": {ee}, \"mean_steps_completed\": {st}}}}}\n"
                ),
            )
            .unwrap();
            runs.push(run);
        }
        let text = table(&runs).unwrap();
        let last = text.lines().last().unwrap();
        assert_eq!(
            last,
            "seeds: n=2 completion_mean=0.990 completion_min=0.980 ee_completed_mean=0.680 \
             ee_completed_min=0.660 steps_completed_mean=112.0 steps_completed_max=114.0"
        );
        assert!(text.contains(" 98.0%"), "{text}");
        // A run folder without flights is an error naming the file.
        let e = table(&[dir.path().to_path_buf()]).unwrap_err();
        assert!(e.to_string().contains("eval-trained.jsonl"), "{e}");
    }
}
