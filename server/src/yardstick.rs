//! The yardstick a learner is measured against (issue 37), as pure functions of flights
//! already flown (no I/O): the upper envelope of the mission planner over its knob grid in
//! the plane of (mean steps on completed missions, mean EE on completed missions), and a
//! learner's margin over it with a paired bootstrap 95 % interval over the scenarios.
//!
//! * The envelope is the grid's Pareto points (fewer steps and more EE are both better),
//!   joined linearly, flat beyond its ends ([`Line::envelope`]); the hover-only line joins
//!   every point it is given in order of steps ([`Line::through`]).
//! * margin = the actor's EE − the line's EE at the actor's steps.
//! * The interval: [`RESAMPLES`] resamples of the scenario indices with replacement, drawn
//!   from seed [`SEED`]; each resample takes the same indices for the actor and for every
//!   planner point (paired), recomputes every one's means on its completed missions among
//!   them, the line through those, and the actor's margin; the interval is the 2.5 % and
//!   97.5 % quantiles of those margins.

use shared::planner::grid::pareto_front;

use crate::rng::Rng;

/// Bootstrap resamples of an interval.
pub const RESAMPLES: usize = 1000;

/// Seed of the resampled indices (the issue's number): the same file gives the same interval.
pub const SEED: u64 = 37;

/// One policy's flights on a scenario set, in scenario order (index i of every policy
/// flown on the same set is the same scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct Flights {
    /// What flew (a grid point's name, a file), for errors.
    pub name: String,
    /// Per scenario: the mission completed (outcome `success`).
    pub completed: Vec<bool>,
    pub steps: Vec<f64>,
    pub ee_mbit_per_j: Vec<f64>,
}

impl Flights {
    pub fn len(&self) -> usize {
        self.completed.len()
    }

    pub fn is_empty(&self) -> bool {
        self.completed.is_empty()
    }

    /// (mean steps, mean EE) over its completed missions, each scenario counted `weight[i]`
    /// times (`None`: once each); `None` without a completed mission among them.
    pub fn plane_point(&self, weight: Option<&[u32]>) -> Option<(f64, f64)> {
        let (mut n, mut steps, mut ee) = (0.0, 0.0, 0.0);
        for i in 0..self.len() {
            let w = weight.map_or(1.0, |w| f64::from(w[i]));
            if self.completed[i] && w > 0.0 {
                n += w;
                steps += w * self.steps[i];
                ee += w * self.ee_mbit_per_j[i];
            }
        }
        (n > 0.0).then(|| (steps / n, ee / n))
    }
}

/// A piecewise-linear line in the (steps, EE) plane, flat beyond its ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Its knots in order of steps.
    points: Vec<(f64, f64)>,
}

impl Line {
    /// The upper envelope of `points`: their Pareto points (fewer steps and more EE both
    /// better), in order of steps; `None` without a finite point.
    pub fn envelope(points: &[(f64, f64)]) -> Option<Self> {
        let keep = pareto_front(points);
        (!keep.is_empty()).then(|| Self {
            points: keep.into_iter().map(|i| points[i]).collect(),
        })
    }

    /// The line through every finite point of `points` in order of steps (the hover-only
    /// line); `None` without one.
    pub fn through(points: &[(f64, f64)]) -> Option<Self> {
        let mut p: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0));
        (!p.is_empty()).then_some(Self { points: p })
    }

    pub fn points(&self) -> &[(f64, f64)] {
        &self.points
    }

    /// Its EE at `steps`: linear between knots, the end knot's EE beyond either end (a
    /// learner faster than the fastest point is held to that point's EE).
    pub fn ee_at(&self, steps: f64) -> f64 {
        let p = &self.points;
        let (first, last) = (p[0], p[p.len() - 1]);
        if steps <= first.0 {
            return first.1;
        }
        if steps >= last.0 {
            return last.1;
        }
        p.windows(2)
            .find(|w| steps >= w[0].0 && steps <= w[1].0)
            .map_or(last.1, |w| {
                let span = w[1].0 - w[0].0;
                let f = if span > 0.0 {
                    (steps - w[0].0) / span
                } else {
                    0.0
                };
                w[0].1 + f * (w[1].1 - w[0].1)
            })
    }
}

/// Which line the planner points make.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineKind {
    /// [`Line::envelope`]: the grid's Pareto points.
    Envelope,
    /// [`Line::through`]: every point (the hover-only line).
    Through,
}

impl LineKind {
    fn line(self, points: &[(f64, f64)]) -> Option<Line> {
        match self {
            LineKind::Envelope => Line::envelope(points),
            LineKind::Through => Line::through(points),
        }
    }
}

/// An actor's margin over a line of planner points, with its paired bootstrap interval.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedMargin {
    /// The actor's (mean steps, mean EE) on its completed missions.
    pub actor: (f64, f64),
    /// The line on every scenario.
    pub line: Line,
    /// The line's EE at the actor's steps.
    pub line_ee: f64,
    /// actor EE − `line_ee`.
    pub margin: f64,
    /// 2.5 % and 97.5 % quantiles of the resampled margins.
    pub lo: f64,
    pub hi: f64,
    /// Resamples with a margin (a resample whose actor or planner completed nothing has none).
    pub resamples: usize,
    pub scenarios: usize,
    /// Planner points given.
    pub points: usize,
}

/// Why no margin.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum YardstickError {
    #[error(
        "`{name}` holds {got} scenarios, `{reference}` {expected}: not the same scenario set, so the flights do not pair"
    )]
    Mismatch {
        name: String,
        got: usize,
        reference: String,
        expected: usize,
    },
    #[error("`{0}`: its per-scenario arrays differ in length")]
    Ragged(String),
    #[error("`{0}` holds no scenarios")]
    NoScenarios(String),
    #[error("no planner point completed a mission: no line to measure against")]
    NoLine,
    #[error("`{0}` completed no mission: no margin")]
    NoCompleted(String),
}

/// Checks that every one of `planner` flew as many scenarios as `actor`, with whole arrays.
fn check(actor: &Flights, planner: &[Flights]) -> Result<usize, YardstickError> {
    let n = actor.len();
    if n == 0 {
        return Err(YardstickError::NoScenarios(actor.name.clone()));
    }
    for f in std::iter::once(actor).chain(planner) {
        if f.steps.len() != f.len() || f.ee_mbit_per_j.len() != f.len() {
            return Err(YardstickError::Ragged(f.name.clone()));
        }
        if f.len() != n {
            return Err(YardstickError::Mismatch {
                name: f.name.clone(),
                got: f.len(),
                reference: actor.name.clone(),
                expected: n,
            });
        }
    }
    Ok(n)
}

/// The margin of `actor` on a line through `planner`'s points and, when `weight` is given,
/// its scenarios counted that often: `None` where the actor or every point completed none.
fn margin_on(
    actor: &Flights,
    planner: &[Flights],
    kind: LineKind,
    weight: Option<&[u32]>,
) -> Option<((f64, f64), Line, f64)> {
    let a = actor.plane_point(weight)?;
    let pts: Vec<(f64, f64)> = planner
        .iter()
        .map(|f| f.plane_point(weight).unwrap_or((f64::NAN, f64::NAN)))
        .collect();
    let line = kind.line(&pts)?;
    let ee = line.ee_at(a.0);
    Some((a, line, ee))
}

/// The `q` quantile of sorted `v` (linear between order statistics).
fn quantile(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < v.len() {
        v[i] + f * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

/// `actor`'s margin over the line (`kind`) of `planner`'s points, all flown on the same
/// scenarios, with a paired bootstrap 95 % interval over `resamples` resamples from `seed`.
pub fn paired_margin(
    actor: &Flights,
    planner: &[Flights],
    kind: LineKind,
    resamples: usize,
    seed: u64,
) -> Result<PairedMargin, YardstickError> {
    let n = check(actor, planner)?;
    let (a, line, line_ee) = match margin_on(actor, planner, kind, None) {
        Some(m) => m,
        None if actor.plane_point(None).is_none() => {
            return Err(YardstickError::NoCompleted(actor.name.clone()));
        }
        None => return Err(YardstickError::NoLine),
    };
    let mut rng = Rng::new(seed);
    let mut weight = vec![0u32; n];
    let mut margins = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        weight.iter_mut().for_each(|w| *w = 0);
        for _ in 0..n {
            weight[rng.below(n as u64) as usize] += 1;
        }
        if let Some((a, _, ee)) = margin_on(actor, planner, kind, Some(&weight)) {
            margins.push(a.1 - ee);
        }
    }
    margins.sort_by(f64::total_cmp);
    let (lo, hi) = if margins.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (quantile(&margins, 0.025), quantile(&margins, 0.975))
    };
    Ok(PairedMargin {
        actor: a,
        line,
        line_ee,
        margin: a.1 - line_ee,
        lo,
        hi,
        resamples: margins.len(),
        scenarios: n,
        points: planner.len(),
    })
}

/// [`paired_margin`] over the envelope of the grid's points with [`RESAMPLES`] and [`SEED`].
pub fn margin_over_envelope(
    actor: &Flights,
    grid: &[Flights],
) -> Result<PairedMargin, YardstickError> {
    paired_margin(actor, grid, LineKind::Envelope, RESAMPLES, SEED)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flights of `name` that complete every scenario with these steps and EE.
    fn flights(name: &str, steps: &[f64], ee: &[f64]) -> Flights {
        Flights {
            name: name.into(),
            completed: vec![true; steps.len()],
            steps: steps.to_vec(),
            ee_mbit_per_j: ee.to_vec(),
        }
    }

    /// Scenario-by-scenario variation shared by every policy (some scenarios are easy).
    fn wobble(n: usize, base: f64, amp: f64) -> Vec<f64> {
        (0..n)
            .map(|i| base + amp * (((i * 7919) % 101) as f64 / 100.0 - 0.5))
            .collect()
    }

    #[test]
    fn the_envelope_keeps_the_pareto_points_and_interpolates_between_them() {
        // (100, 0.6) dominates (110, 0.55): fewer steps and more EE.
        let e =
            Line::envelope(&[(110.0, 0.55), (100.0, 0.6), (120.0, 0.8), (f64::NAN, 1.0)]).unwrap();
        assert_eq!(e.points(), &[(100.0, 0.6), (120.0, 0.8)]);
        assert!((e.ee_at(110.0) - 0.7).abs() < 1e-12);
        assert!((e.ee_at(105.0) - 0.65).abs() < 1e-12);
        // Flat beyond its ends.
        assert_eq!(e.ee_at(90.0), 0.6);
        assert_eq!(e.ee_at(150.0), 0.8);
        // The hover-only line keeps every point, dominated or not.
        let t = Line::through(&[(110.0, 0.55), (100.0, 0.6), (120.0, 0.8)]).unwrap();
        assert_eq!(t.points().len(), 3);
        assert!((t.ee_at(115.0) - 0.675).abs() < 1e-12);
        assert_eq!(Line::envelope(&[]), None);
        assert_eq!(Line::envelope(&[(f64::NAN, f64::NAN)]), None);
    }

    #[test]
    fn a_point_that_dominates_sets_the_yardstick() {
        let n = 40;
        let steps = vec![105.0; n];
        let actor = flights("actor", &steps, &wobble(n, 0.70, 0.02));
        let weak = flights("weak", &vec![110.0; n], &wobble(n, 0.68, 0.02));
        let strong = flights("strong", &vec![100.0; n], &wobble(n, 0.72, 0.02));
        let m = margin_over_envelope(&actor, &[weak.clone(), strong.clone()]).unwrap();
        assert_eq!(m.line.points().len(), 1, "{:?}", m.line);
        assert_eq!(m.line_ee, strong.plane_point(None).unwrap().1);
        assert!((m.margin + 0.02).abs() < 1e-9, "{}", m.margin);
        // Every policy shares the scenarios' wobble: paired, the interval is tight.
        assert!(m.lo <= m.margin && m.margin <= m.hi, "{m:?}");
        assert!(m.hi - m.lo < 1e-9, "{m:?}");
        assert_eq!((m.scenarios, m.points, m.resamples), (n, 2, RESAMPLES));
        // Without the strong point, the weak one alone (flat at its EE).
        let m = margin_over_envelope(&actor, &[weak]).unwrap();
        assert!((m.margin - 0.02).abs() < 1e-9, "{}", m.margin);
    }

    #[test]
    fn margins_interpolate_between_envelope_points_and_intervals_contain_the_estimate() {
        let n = 60;
        // Actor at 105 steps, halfway between planner points at 100 and 110 steps.
        let mut actor = flights("actor", &vec![105.0; n], &wobble(n, 0.715, 0.05));
        // Independent noise on the actor: the interval has width.
        for (i, e) in actor.ee_mbit_per_j.iter_mut().enumerate() {
            *e += 0.01 * ((i * 31 % 17) as f64 / 16.0 - 0.5);
        }
        let m = margin_over_envelope(&actor, &m_points(n)).unwrap();
        let want_line = 0.71;
        assert!((m.line_ee - want_line).abs() < 1e-3, "{}", m.line_ee);
        assert!((m.margin - (m.actor.1 - m.line_ee)).abs() < 1e-15);
        assert!(m.lo < m.margin && m.margin < m.hi, "{m:?}");
        assert!(m.hi - m.lo > 1e-4 && m.hi - m.lo < 0.02, "{m:?}");
        // The same seed gives the same interval, another seed nearly the same one.
        let pts = m_points(n);
        let again = margin_over_envelope(&actor, &pts).unwrap();
        assert_eq!((again.lo, again.hi), (m.lo, m.hi));
        let other = paired_margin(&actor, &pts, LineKind::Envelope, RESAMPLES, 38).unwrap();
        assert_ne!((other.lo, other.hi), (m.lo, m.hi));
        assert!(
            (other.hi - other.lo) / (m.hi - m.lo) > 0.8,
            "{other:?} {m:?}"
        );
        assert_eq!(other.margin, m.margin);
    }

    fn m_points(n: usize) -> Vec<Flights> {
        vec![
            flights("a", &vec![100.0; n], &wobble(n, 0.70, 0.05)),
            flights("b", &vec![110.0; n], &wobble(n, 0.72, 0.05)),
        ]
    }

    #[test]
    fn an_actor_identical_to_a_planner_point_has_margin_zero_and_a_tight_interval() {
        let n = 50;
        let steps: Vec<f64> = (0..n).map(|i| 100.0 + (i % 9) as f64).collect();
        let mut p = flights("h10", &steps, &wobble(n, 0.72, 0.06));
        p.completed[3] = false;
        let mut actor = p.clone();
        actor.name = "actor".into();
        let m = margin_over_envelope(&actor, std::slice::from_ref(&p)).unwrap();
        assert_eq!(m.margin, 0.0);
        assert_eq!((m.lo, m.hi), (0.0, 0.0));
        // Beside a slower, better point: still on the envelope between them, margin 0 at
        // the identical point's steps.
        let slow = flights("h16", &vec![130.0; n], &wobble(n, 0.80, 0.06));
        let m = margin_over_envelope(&actor, &[p, slow]).unwrap();
        assert!(m.margin.abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn scenario_sets_that_do_not_match_are_refused_by_name() {
        let actor = flights("eval-trained.jsonl", &[100.0; 5], &[0.7; 5]);
        let short = flights("h10-c31-p074-m15-d07", &[100.0; 4], &[0.7; 4]);
        let e = margin_over_envelope(&actor, &[short]).unwrap_err();
        assert_eq!(
            e,
            YardstickError::Mismatch {
                name: "h10-c31-p074-m15-d07".into(),
                got: 4,
                reference: "eval-trained.jsonl".into(),
                expected: 5
            }
        );
        assert!(e.to_string().contains("h10-c31-p074-m15-d07"), "{e}");
        let mut ragged = flights("r", &[100.0; 5], &[0.7; 5]);
        ragged.steps.pop();
        assert_eq!(
            margin_over_envelope(&actor, &[ragged]).unwrap_err(),
            YardstickError::Ragged("r".into())
        );
        let mut none = actor.clone();
        none.completed = vec![false; 5];
        assert_eq!(
            margin_over_envelope(&none, std::slice::from_ref(&actor)).unwrap_err(),
            YardstickError::NoCompleted("eval-trained.jsonl".into())
        );
        assert_eq!(
            margin_over_envelope(&actor, &[none]).unwrap_err(),
            YardstickError::NoLine
        );
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.025), 2.5);
        assert_eq!(quantile(&v, 0.975), 97.5);
        assert_eq!(quantile(&[3.0], 0.5), 3.0);
    }
}
