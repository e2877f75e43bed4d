//! Scenario generation (spec §2), seeded and machine-independent.
//!
//! The generator is SplitMix64 with 53-bit uniform doubles, written out here instead of
//! taken from a crate, so that "test scenario i of seed s" is the same on every machine
//! and with every future dependency version.

use crate::config::{AreaConfig, NUM_CUS, NUM_TARGETS, ScenarioConfig};
use serde::{Deserialize, Serialize};

/// Base seed of the 2000-scenario test set. Disjoint from training seeds by construction:
/// every scenario seed is `mix(base, index)` and the bases differ.
// why: the digit groups spell the set's name in hex-speak, not byte boundaries.
#[allow(clippy::unusual_byte_groupings)]
pub const TEST_SET_SEED: u64 = 0x7E57_5E7_2000;
/// Base seed of the 100-scenario ablation set.
// why: the digit groups spell the set's name in hex-speak, not byte boundaries.
#[allow(clippy::unusual_byte_groupings)]
pub const ABLATION_SET_SEED: u64 = 0xAB1A_7E_0100;
/// Base seed of the validation set: the scenarios a training run evaluates its actor on to
/// choose which one to keep (never the test set, which is only for the final table).
pub const VALIDATION_SET_SEED: u64 = 0x7A11_DA7E_0300;
/// Base seed of training scenarios.
// why: the digit groups spell the set's name in hex-speak, not byte boundaries.
#[allow(clippy::unusual_byte_groupings)]
pub const TRAIN_SET_SEED: u64 = 0x7_2A1_0000;
/// Size of the paper's test set.
pub const TEST_SET_SIZE: usize = 2000;
/// Size of the paper's ablation set.
pub const ABLATION_SET_SIZE: usize = 100;

/// Which family of scenarios a seed belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(
    feature = "cli",
    derive(clap::ValueEnum),
    value(rename_all = "snake_case")
)]
pub enum ScenarioSet {
    Train,
    Test,
    Ablation,
    Validation,
}

impl ScenarioSet {
    pub fn base_seed(self) -> u64 {
        match self {
            ScenarioSet::Train => TRAIN_SET_SEED,
            ScenarioSet::Test => TEST_SET_SEED,
            ScenarioSet::Ablation => ABLATION_SET_SEED,
            ScenarioSet::Validation => VALIDATION_SET_SEED,
        }
    }

    /// How many scenarios the paper's set holds (test 2000, ablation 100); `None` for the
    /// project's own sets, which have no fixed size.
    pub fn size(self) -> Option<usize> {
        match self {
            ScenarioSet::Test => Some(TEST_SET_SIZE),
            ScenarioSet::Ablation => Some(ABLATION_SET_SIZE),
            ScenarioSet::Train | ScenarioSet::Validation => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ScenarioSet::Train => "train",
            ScenarioSet::Test => "test",
            ScenarioSet::Ablation => "ablation",
            ScenarioSet::Validation => "validation",
        }
    }

    /// The seed of scenario `index` of this set.
    pub fn seed(self, index: u64) -> u64 {
        mix_seed(self.base_seed(), index)
    }
}

/// Combine a base seed and an index into one scenario seed (SplitMix64 finaliser of both).
pub fn mix_seed(base: u64, index: u64) -> u64 {
    splitmix64_finalise(splitmix64_finalise(base) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

fn splitmix64_finalise(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, fast, fully specified.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        splitmix64_finalise(self.state)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Standard normal by Box–Muller (used by callers that need exploration noise).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64(); // (0, 1]
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Node positions and start of one mission. Nodes lie at z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub cus: [[f64; 2]; NUM_CUS],
    pub targets: [[f64; 2]; NUM_TARGETS],
    pub start: [f64; 3],
}

impl Scenario {
    /// Horizontal position of node j in node order (CUs, then targets).
    pub fn node_xy(&self, j: usize) -> [f64; 2] {
        if j < NUM_CUS {
            self.cus[j]
        } else {
            self.targets[j - NUM_CUS]
        }
    }

    /// Draw a scenario per spec §2: nodes uniform in [margin, D − margin]², redrawn until
    /// all pairs are ≥ `min_node_separation_m` apart and all are ≥ `min_start_distance_m`
    /// from the start (horizontally). Each node is redrawn on its own (rejection per node),
    /// which gives the same distribution as redrawing the whole layout.
    pub fn generate(seed: u64, area: &AreaConfig, cfg: &ScenarioConfig) -> Self {
        let mut rng = SplitMix64::new(seed);
        let lo = cfg.node_margin_m;
        let hi = area.side_m - cfg.node_margin_m;
        let start = area.start_m;
        let mut nodes: [[f64; 2]; NUM_CUS + NUM_TARGETS] = [[0.0; 2]; NUM_CUS + NUM_TARGETS];
        let sep2 = cfg.min_node_separation_m * cfg.min_node_separation_m;
        let start2 = cfg.min_start_distance_m * cfg.min_start_distance_m;
        'layout: loop {
            for j in 0..nodes.len() {
                let mut placed = false;
                // Bounded retries per node; if a layout paints itself into a corner,
                // restart the whole layout (validate() ensures one exists).
                for _ in 0..10_000 {
                    let p = [rng.uniform(lo, hi), rng.uniform(lo, hi)];
                    let ds = (p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2);
                    if ds < start2 {
                        continue;
                    }
                    if nodes[..j]
                        .iter()
                        .any(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) < sep2)
                    {
                        continue;
                    }
                    nodes[j] = p;
                    placed = true;
                    break;
                }
                if !placed {
                    continue 'layout;
                }
            }
            break;
        }
        let mut cus = [[0.0; 2]; NUM_CUS];
        let mut targets = [[0.0; 2]; NUM_TARGETS];
        cus.copy_from_slice(&nodes[..NUM_CUS]);
        targets.copy_from_slice(&nodes[NUM_CUS..]);
        Scenario {
            cus,
            targets,
            start,
        }
    }

    /// Scenario `index` of a named set.
    pub fn from_set(set: ScenarioSet, index: u64, area: &AreaConfig, cfg: &ScenarioConfig) -> Self {
        Self::generate(set.seed(index), area, cfg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generator_is_pinned() {
        // Golden values: these must never change, or published test sets move.
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let s = Scenario::from_set(
            ScenarioSet::Test,
            0,
            &AreaConfig::default(),
            &ScenarioConfig::default(),
        );
        let again = Scenario::from_set(
            ScenarioSet::Test,
            0,
            &AreaConfig::default(),
            &ScenarioConfig::default(),
        );
        assert_eq!(s, again);
    }

    #[test]
    fn constraints_hold_over_many_seeds() {
        let area = AreaConfig::default();
        let cfg = ScenarioConfig::default();
        for i in 0..2000 {
            let s = Scenario::from_set(ScenarioSet::Test, i, &area, &cfg);
            for j in 0..6 {
                let p = s.node_xy(j);
                assert!((50.0..=950.0).contains(&p[0]) && (50.0..=950.0).contains(&p[1]));
                assert!(((p[0] - 500.0).powi(2) + (p[1] - 500.0).powi(2)).sqrt() >= 100.0);
                for k in 0..j {
                    let q = s.node_xy(k);
                    assert!(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt() >= 100.0);
                }
            }
        }
    }

    #[test]
    fn sets_are_disjoint() {
        use std::collections::HashSet;
        let test: HashSet<u64> = (0..2000).map(|i| ScenarioSet::Test.seed(i)).collect();
        let abl: HashSet<u64> = (0..100).map(|i| ScenarioSet::Ablation.seed(i)).collect();
        let train: HashSet<u64> = (0..100_000).map(|i| ScenarioSet::Train.seed(i)).collect();
        let val: HashSet<u64> = (0..1000).map(|i| ScenarioSet::Validation.seed(i)).collect();
        assert_eq!(test.len(), 2000);
        assert_eq!(val.len(), 1000);
        assert!(test.is_disjoint(&abl));
        assert!(test.is_disjoint(&train));
        assert!(abl.is_disjoint(&train));
        for other in [&test, &abl, &train] {
            assert!(val.is_disjoint(other));
        }
    }
}
