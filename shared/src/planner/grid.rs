//! The mission planner's knobs as `onboard fly --policy planner` takes them
//! ([`PlannerKnobs`], checked once here for the flags and the grid alike), and the declared
//! grid over every knob ([`PlannerGrid`]): the yardstick a learner is measured against is the
//! upper envelope of the planner over this grid, flown on the same scenarios in the same
//! world (issue 37). A knob added to the planner later joins the grid here.

use serde::Serialize;

use super::{
    EeSpeedLaw, MAX_EE_PRICE_MBIT_PER_J, MAX_SENSING_LEAD_M, MAX_SENSING_MARGIN, MissionPlanner,
    PlannerSettings, SENSING_MARGIN,
};

/// The slowest the EE-priced planner flies between nodes unless `--ee-floor` says otherwise
/// (m/s; `[demonstrations] ee_floor_mps` has the same default).
pub const DEFAULT_EE_FLOOR_MPS: f64 = 4.0;

/// The planner's knobs as `onboard fly`'s flags give them (`None`: the flag left out):
/// `--hover`, `--cruise-mps`, `--sensing-margin`, `--ee-price`, `--ee-floor`,
/// `--target-radius-share`, `--sensing-lead-m`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlannerKnobs {
    pub hover: Option<u32>,
    pub cruise_mps: Option<f64>,
    pub sensing_margin: Option<f64>,
    pub ee_price_mbit_per_j: Option<f64>,
    pub ee_floor_mps: Option<f64>,
    pub target_radius_share: Option<f64>,
    pub sensing_lead_m: Option<f64>,
}

/// A knob's value that no planner takes, named by its `onboard fly` flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{flag} {value}: {reason}")]
pub struct KnobError {
    pub flag: &'static str,
    pub value: f64,
    pub reason: String,
}

impl PlannerKnobs {
    /// The settings these knobs describe, the defaults where a knob is left out; the first
    /// knob out of range is named (in the order `onboard fly --help` lists them).
    pub fn settings(&self) -> Result<PlannerSettings, KnobError> {
        let bad = |flag, value, reason: String| {
            Err(KnobError {
                flag,
                value,
                reason,
            })
        };
        if let Some(v) = self.cruise_mps
            && !(v.is_finite() && v > 0.0)
        {
            return bad(
                "--cruise-mps",
                v,
                "the cruise speed must be a finite number > 0 m/s".into(),
            );
        }
        let sensing_margin = self.sensing_margin.unwrap_or(SENSING_MARGIN);
        if !(sensing_margin.is_finite() && (1.0..=MAX_SENSING_MARGIN).contains(&sensing_margin)) {
            return bad(
                "--sensing-margin",
                sensing_margin,
                format!(
                    "the margin must be a factor in [1, {MAX_SENSING_MARGIN}] on the sensing power that just meets Γ"
                ),
            );
        }
        let ee_speed_law = match self.ee_price_mbit_per_j {
            None => None,
            Some(eta) if !(eta.is_finite() && eta > 0.0 && eta <= MAX_EE_PRICE_MBIT_PER_J) => {
                return bad(
                    "--ee-price",
                    eta,
                    format!(
                        "the EE price must be a number in (0, {MAX_EE_PRICE_MBIT_PER_J}] Mbit/J"
                    ),
                );
            }
            Some(eta) => {
                let floor = self.ee_floor_mps.unwrap_or(DEFAULT_EE_FLOOR_MPS);
                if !(floor.is_finite() && floor > 0.0) {
                    return bad(
                        "--ee-floor",
                        floor,
                        "the floor speed must be a finite number > 0 m/s".into(),
                    );
                }
                Some(EeSpeedLaw {
                    ee_price_bit_per_j: eta * 1e6,
                    floor_mps: floor,
                })
            }
        };
        if let Some(t) = self.target_radius_share
            && !(t > 0.0 && t < 1.0)
        {
            return bad(
                "--target-radius-share",
                t,
                "the share of a target's service radius must lie in (0, 1)".into(),
            );
        }
        let sensing_lead_m = self.sensing_lead_m.unwrap_or(0.0);
        if !(0.0..=MAX_SENSING_LEAD_M).contains(&sensing_lead_m) {
            return bad(
                "--sensing-lead-m",
                sensing_lead_m,
                format!(
                    "the lead must be a distance in [0, {MAX_SENSING_LEAD_M}] m before the service sphere"
                ),
            );
        }
        Ok(PlannerSettings {
            hover_steps: self.hover.unwrap_or(0),
            cruise_mps: self.cruise_mps,
            sensing_margin,
            ee_speed_law,
            target_radius_share: self.target_radius_share,
            sensing_lead_m,
        })
    }
}

/// One setting of every knob: a point of [`PlannerGrid`]. Serialised as the `settings` of an
/// `onboard fly --planner-grid --json` line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridPoint {
    /// Steps it hovers over each CU after serving it.
    pub hover_steps: u32,
    /// Cruise speed between nodes, m/s; `None`: V_eco.
    pub cruise_mps: Option<f64>,
    /// EE price of its transit speed, Mbit/J (floor [`DEFAULT_EE_FLOOR_MPS`]); `None`: a
    /// constant cruise.
    pub ee_price_mbit_per_j: Option<f64>,
    /// Factor on the sensing power that just meets Γ.
    pub sensing_margin: f64,
    /// Share of a target's service radius it aims at; `None`: the target itself.
    pub target_radius_share: Option<f64>,
    /// How far before a target's service sphere it switches the sensing power on, m.
    pub sensing_lead_m: f64,
}

impl GridPoint {
    /// Its stable short name, such as `h10-c31-p074-m15-d07`: hover steps, cruise (`ceco`:
    /// V_eco), EE price in hundredths of a Mbit/J (`pnone`: none), sensing margin in tenths,
    /// target discs (`d07`: share 0.7 with its sensing lead; `doff`: none).
    pub fn name(&self) -> String {
        let cruise = self
            .cruise_mps
            .map_or_else(|| "eco".to_string(), |v| format!("{v:.0}"));
        let price = self
            .ee_price_mbit_per_j
            .map_or_else(|| "none".to_string(), |p| format!("{:03.0}", p * 100.0));
        let disc = self
            .target_radius_share
            .map_or_else(|| "off".to_string(), |s| format!("{:02.0}", s * 10.0));
        format!(
            "h{}-c{cruise}-p{price}-m{:.0}-d{disc}",
            self.hover_steps,
            self.sensing_margin * 10.0
        )
    }

    /// The knobs `onboard fly` would be given for this point ([`GridPoint::fly_flags`]).
    pub fn knobs(&self) -> PlannerKnobs {
        PlannerKnobs {
            hover: Some(self.hover_steps),
            cruise_mps: self.cruise_mps,
            sensing_margin: Some(self.sensing_margin),
            ee_price_mbit_per_j: self.ee_price_mbit_per_j,
            ee_floor_mps: None,
            target_radius_share: self.target_radius_share,
            sensing_lead_m: (self.sensing_lead_m > 0.0).then_some(self.sensing_lead_m),
        }
    }

    /// Its settings, through the same check the flags go through.
    pub fn settings(&self) -> PlannerSettings {
        self.knobs()
            .settings()
            .expect("every declared grid point is a valid planner")
    }

    /// The planner `onboard fly --policy planner` builds from [`GridPoint::fly_flags`].
    pub fn planner(&self) -> MissionPlanner {
        self.settings().planner()
    }

    /// The `onboard fly --policy planner` flags that fly this point alone.
    pub fn fly_flags(&self) -> Vec<String> {
        let mut f = vec!["--hover".to_string(), self.hover_steps.to_string()];
        let mut push = |flag: &str, v: f64| {
            f.push(flag.to_string());
            f.push(v.to_string());
        };
        if let Some(v) = self.cruise_mps {
            push("--cruise-mps", v);
        }
        if let Some(v) = self.ee_price_mbit_per_j {
            push("--ee-price", v);
        }
        push("--sensing-margin", self.sensing_margin);
        if let Some(v) = self.target_radius_share {
            push("--target-radius-share", v);
        }
        if self.sensing_lead_m > 0.0 {
            push("--sensing-lead-m", self.sensing_lead_m);
        }
        f
    }
}

/// The declared grid over every planner knob: hover × cruise × EE price × sensing margin ×
/// target discs, 6 × 2 × 4 × 2 × 2 = 192 settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerGrid {
    points: Vec<GridPoint>,
}

impl PlannerGrid {
    /// Hover steps per CU.
    pub const HOVER_STEPS: [u32; 6] = [6, 8, 10, 12, 14, 16];
    /// Cruise speed: V_eco, or 31 m/s (the demonstrations' planner).
    pub const CRUISE_MPS: [Option<f64>; 2] = [None, Some(31.0)];
    /// EE price of the transit speed, Mbit/J: none (a constant cruise), 0.70, 0.74, 0.78.
    pub const EE_PRICES_MBIT_PER_J: [Option<f64>; 4] = [None, Some(0.70), Some(0.74), Some(0.78)];
    /// Factor on the sensing power that just meets Γ.
    pub const SENSING_MARGINS: [f64; 2] = [1.1, 1.5];
    /// Target discs: off, or (radius share 0.7, sensing lead 5 m).
    pub const TARGET_DISCS: [Option<(f64, f64)>; 2] = [None, Some((0.7, 5.0))];

    /// Every combination of the declared values, hover outermost, target discs innermost.
    pub fn declared() -> Self {
        let mut points = Vec::new();
        for hover_steps in Self::HOVER_STEPS {
            for cruise_mps in Self::CRUISE_MPS {
                for ee_price_mbit_per_j in Self::EE_PRICES_MBIT_PER_J {
                    for sensing_margin in Self::SENSING_MARGINS {
                        for disc in Self::TARGET_DISCS {
                            points.push(GridPoint {
                                hover_steps,
                                cruise_mps,
                                ee_price_mbit_per_j,
                                sensing_margin,
                                target_radius_share: disc.map(|d| d.0),
                                sensing_lead_m: disc.map_or(0.0, |d| d.1),
                            });
                        }
                    }
                }
            }
        }
        Self { points }
    }

    /// A grid of these points (a part of the declared one, say, for a test).
    pub fn from_points(points: Vec<GridPoint>) -> Self {
        Self { points }
    }

    pub fn points(&self) -> &[GridPoint] {
        &self.points
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The point of this name.
    pub fn find(&self, name: &str) -> Option<GridPoint> {
        self.points.iter().copied().find(|p| p.name() == name)
    }
}

/// The Pareto points of `(steps, ee)` pairs, where fewer steps and more EE are both better:
/// the indices of the points that no other point matches or beats on both (of equal pairs,
/// the first), in order of increasing steps (and so of increasing EE). Pairs with a
/// non-finite coordinate are left out.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    // By steps, then the most EE first, then the first given: a sweep keeps a point only
    // where it beats every point at fewer or equal steps on EE.
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[b].1.total_cmp(&points[a].1))
            .then(a.cmp(&b))
    });
    let mut best = f64::NEG_INFINITY;
    order
        .into_iter()
        .filter(|&i| {
            let keep = points[i].1 > best;
            best = best.max(points[i].1);
            keep
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_declared_grid_has_192_distinctly_named_points() {
        let g = PlannerGrid::declared();
        assert_eq!(g.len(), 192);
        let names: std::collections::BTreeSet<String> =
            g.points().iter().map(GridPoint::name).collect();
        assert_eq!(names.len(), 192);
        assert!(names.contains("h10-c31-p074-m15-d07"), "{names:?}");
        assert!(names.contains("h6-ceco-pnone-m11-doff"), "{names:?}");
        assert!(names.contains("h16-c31-p070-m11-doff"), "{names:?}");
        let p = g.find("h10-c31-p074-m15-d07").unwrap();
        assert_eq!(
            p,
            GridPoint {
                hover_steps: 10,
                cruise_mps: Some(31.0),
                ee_price_mbit_per_j: Some(0.74),
                sensing_margin: 1.5,
                target_radius_share: Some(0.7),
                sensing_lead_m: 5.0,
            }
        );
        assert_eq!(g.find("nope"), None);
    }

    #[test]
    fn a_points_planner_is_the_one_its_flags_build() {
        // `reference`'s demonstrator, as `onboard fly --policy planner --hover 10
        // --cruise-mps 31 --sensing-margin 1.5 --ee-price 0.74 --target-radius-share 0.7
        // --sensing-lead-m 5` builds it.
        let p = PlannerGrid::declared()
            .find("h10-c31-p074-m15-d07")
            .unwrap();
        let by_flags = PlannerKnobs {
            hover: Some(10),
            cruise_mps: Some(31.0),
            sensing_margin: Some(1.5),
            ee_price_mbit_per_j: Some(0.74),
            ee_floor_mps: None,
            target_radius_share: Some(0.7),
            sensing_lead_m: Some(5.0),
        }
        .settings()
        .unwrap();
        let built = MissionPlanner::new(10)
            .with_cruise_speed(31.0)
            .with_sensing_margin(1.5)
            .with_ee_speed_law(0.74e6, DEFAULT_EE_FLOOR_MPS)
            .with_target_waypoints(0.7)
            .with_sensing_lead(5.0);
        assert_eq!(p.settings(), by_flags);
        assert_eq!(p.planner().settings(), built.settings());
        assert_eq!(
            p.fly_flags().join(" "),
            "--hover 10 --cruise-mps 31 --ee-price 0.74 --sensing-margin 1.5 --target-radius-share 0.7 --sensing-lead-m 5"
        );
        // The plain corner: V_eco, no price, no discs.
        let plain = PlannerGrid::declared()
            .find("h6-ceco-pnone-m11-doff")
            .unwrap();
        assert_eq!(plain.settings(), PlannerSettings::new(6));
        assert_eq!(
            plain.fly_flags().join(" "),
            "--hover 6 --sensing-margin 1.1"
        );
        for p in PlannerGrid::declared().points() {
            assert_eq!(p.planner().settings(), p.knobs().settings().unwrap());
        }
    }

    #[test]
    fn knobs_out_of_range_are_named_by_their_flag() {
        let k = |f: fn(&mut PlannerKnobs)| {
            let mut k = PlannerKnobs::default();
            f(&mut k);
            k.settings().unwrap_err().flag
        };
        assert_eq!(k(|k| k.cruise_mps = Some(0.0)), "--cruise-mps");
        assert_eq!(k(|k| k.sensing_margin = Some(0.5)), "--sensing-margin");
        assert_eq!(k(|k| k.ee_price_mbit_per_j = Some(-1.0)), "--ee-price");
        assert_eq!(
            k(|k| {
                k.ee_price_mbit_per_j = Some(0.7);
                k.ee_floor_mps = Some(0.0)
            }),
            "--ee-floor"
        );
        assert_eq!(
            k(|k| k.target_radius_share = Some(1.0)),
            "--target-radius-share"
        );
        assert_eq!(k(|k| k.sensing_lead_m = Some(f64::NAN)), "--sensing-lead-m");
        assert_eq!(
            PlannerKnobs::default().settings().unwrap(),
            PlannerSettings::new(0)
        );
    }

    #[test]
    fn the_pareto_front_keeps_what_nothing_beats() {
        let pts = [
            (110.0, 0.70), // 0: beaten by 3 (fewer steps, more EE)
            (100.0, 0.60), // 1: on the front
            (120.0, 0.80), // 2: on the front
            (105.0, 0.72), // 3: on the front
            (105.0, 0.71), // 4: same steps as 3, less EE
            (100.0, 0.60), // 5: equal to 1: the first kept
            (f64::NAN, 0.9),
        ];
        assert_eq!(pareto_front(&pts), vec![1, 3, 2]);
        assert!(pareto_front(&[]).is_empty());
    }
}
