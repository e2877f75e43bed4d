//! Curriculum schedule (spec §1 "Curriculum"; paper Algorithm 1, lines 4–7): pure
//! functions of the episode index.

use crate::config::{ConfigError, Task, TaskDefaults};
use serde::{Deserialize, Serialize};

/// One step of the entropy-floor schedule: α_min = `alpha_min` while c < `below_progress`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlphaFloorStep {
    pub below_progress: f64,
    pub alpha_min: f64,
}

/// The curriculum of CG-SAC. Defaults are the paper's Table of parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CurriculumConfig {
    /// E_c, episodes until the constraints reach their final values (counts episodes; used
    /// when `horizon_env_steps` is 0).
    pub horizon_episodes: u64,
    /// **[choice]** the same horizon counted in environment steps (0: count episodes, the
    /// paper's E_c). The paper sized E_c for one slow actor; with free-running actors an
    /// episode count says little about how much the learner has seen, steps do.
    pub horizon_env_steps: u64,
    /// R_min⁰ (the clip floor), bit/s.
    pub r_min_start_bps: f64,
    /// R_min*, bit/s.
    pub r_min_final_bps: f64,
    /// g₀ in Γ = 10^(g₀ − c(g₀ − g₁)).
    pub gamma_log10_start: f64,
    /// g₁.
    pub gamma_log10_final: f64,
    /// d_th⁰.
    pub d_th_start_m: f64,
    /// d_th*.
    pub d_th_final_m: f64,
    /// w_pen⁰.
    pub w_pen_start: f64,
    /// w_pen*.
    pub w_pen_final: f64,
    /// **[choice]** the stepwise entropy floor, in increasing `below_progress`.
    pub alpha_floor: Vec<AlphaFloorStep>,
    /// α_min once c reaches 1 (and past the last step).
    pub alpha_min_final: f64,
}

impl Default for CurriculumConfig {
    fn default() -> Self {
        Self {
            horizon_episodes: 3000,
            horizon_env_steps: 0,
            r_min_start_bps: 5e6,
            r_min_final_bps: 25e6,
            gamma_log10_start: 12.0,
            gamma_log10_final: 10.0,
            d_th_start_m: 80.0,
            d_th_final_m: 60.0,
            w_pen_start: 0.5,
            w_pen_final: 5.0,
            alpha_floor: vec![
                AlphaFloorStep {
                    below_progress: 0.25,
                    alpha_min: 0.05,
                },
                AlphaFloorStep {
                    below_progress: 0.5,
                    alpha_min: 0.03,
                },
                AlphaFloorStep {
                    below_progress: 1.0,
                    alpha_min: 0.02,
                },
            ],
            alpha_min_final: 0.01,
        }
    }
}

/// The curriculum values of one episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurriculumValues {
    /// c(e) in [0, 1].
    pub curriculum_progress: f64,
    pub r_min_bps: f64,
    pub gamma_sens: f64,
    pub d_th_m: f64,
    pub w_pen: f64,
    pub alpha_min: f64,
}

impl CurriculumConfig {
    /// c(e) = min(e / E_c, 1). A zero horizon means "final values from episode 0"
    /// (vanilla SAC's fixed final constraints).
    pub fn progress(&self, episode: u64) -> f64 {
        if self.horizon_episodes == 0 {
            return 1.0;
        }
        (episode as f64 / self.horizon_episodes as f64).min(1.0)
    }

    /// c after `episode` episodes and `env_steps` environment steps: counted in steps when
    /// `horizon_env_steps > 0`, else [`CurriculumConfig::progress`] of the episode.
    pub fn progress_at(&self, episode: u64, env_steps: u64) -> f64 {
        if self.horizon_env_steps > 0 {
            (env_steps as f64 / self.horizon_env_steps as f64).min(1.0)
        } else {
            self.progress(episode)
        }
    }

    /// R_min(c) = clip(c · R_min*, R_min⁰, R_min*).
    pub fn r_min_bps(&self, c: f64) -> f64 {
        (c * self.r_min_final_bps).clamp(self.r_min_start_bps, self.r_min_final_bps)
    }

    /// Γ(c) = 10^(g₀ − c(g₀ − g₁)).
    pub fn gamma_sens(&self, c: f64) -> f64 {
        10f64.powf(self.gamma_log10_start - c * (self.gamma_log10_start - self.gamma_log10_final))
    }

    /// d_th(c) = d_th⁰ − c(d_th⁰ − d_th*).
    pub fn d_th_m(&self, c: f64) -> f64 {
        self.d_th_start_m - c * (self.d_th_start_m - self.d_th_final_m)
    }

    /// w_pen(c) = w_pen⁰ + c(w_pen* − w_pen⁰).
    pub fn w_pen(&self, c: f64) -> f64 {
        self.w_pen_start + c * (self.w_pen_final - self.w_pen_start)
    }

    /// α_min(c): stepwise, 0.05 → 0.03 → 0.02 → 0.01 in the paper preset.
    pub fn alpha_min(&self, c: f64) -> f64 {
        if c >= 1.0 {
            return self.alpha_min_final;
        }
        self.alpha_floor
            .iter()
            .find(|s| c < s.below_progress)
            .map_or(self.alpha_min_final, |s| s.alpha_min)
    }

    pub fn values_at_progress(&self, c: f64) -> CurriculumValues {
        CurriculumValues {
            curriculum_progress: c,
            r_min_bps: self.r_min_bps(c),
            gamma_sens: self.gamma_sens(c),
            d_th_m: self.d_th_m(c),
            w_pen: self.w_pen(c),
            alpha_min: self.alpha_min(c),
        }
    }

    pub fn values(&self, episode: u64) -> CurriculumValues {
        self.values_at_progress(self.progress(episode))
    }

    /// The world task of an episode at progress c.
    pub fn task_at_progress(&self, c: f64, defaults: &TaskDefaults) -> Task {
        let v = self.values_at_progress(c);
        Task {
            r_min_bps: v.r_min_bps,
            gamma_sens: v.gamma_sens,
            d_th_m: v.d_th_m,
            w_pen: v.w_pen,
            enforce_energy: defaults.enforce_energy,
            e_max_j: defaults.e_max_j,
            sensing_scale: defaults.sensing_scale,
        }
    }

    pub fn task(&self, episode: u64, defaults: &TaskDefaults) -> Task {
        self.task_at_progress(self.progress(episode), defaults)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &'static str, reason: String| ConfigError::Invalid { field, reason };
        if !(self.r_min_start_bps > 0.0 && self.r_min_start_bps <= self.r_min_final_bps) {
            return Err(bad(
                "curriculum.r_min_start_bps",
                format!(
                    "need 0 < R_min⁰ ({}) <= R_min* ({})",
                    self.r_min_start_bps, self.r_min_final_bps
                ),
            ));
        }
        for (field, v) in [
            ("curriculum.gamma_log10_start", self.gamma_log10_start),
            ("curriculum.gamma_log10_final", self.gamma_log10_final),
        ] {
            if !v.is_finite() {
                return Err(bad(field, format!("must be finite, got {v}")));
            }
        }
        for (field, v) in [
            ("curriculum.d_th_start_m", self.d_th_start_m),
            ("curriculum.d_th_final_m", self.d_th_final_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("must be > 0, got {v}")));
            }
        }
        for (field, v) in [
            ("curriculum.w_pen_start", self.w_pen_start),
            ("curriculum.w_pen_final", self.w_pen_final),
            ("curriculum.alpha_min_final", self.alpha_min_final),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, format!("must be >= 0, got {v}")));
            }
        }
        let mut last = 0.0;
        for s in &self.alpha_floor {
            // Written as one positive test so that a NaN anywhere fails it.
            let ok = s.below_progress > last && s.below_progress <= 1.0 && s.alpha_min >= 0.0;
            if !ok {
                return Err(bad(
                    "curriculum.alpha_floor",
                    format!(
                        "steps must have increasing below_progress in (0, 1] and alpha_min >= 0, got {s:?}"
                    ),
                ));
            }
            last = s.below_progress;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_schedule() {
        let c = CurriculumConfig::default();
        // e = 0: c = 0, R_min clipped up to 5 Mbps, Γ = 1e12, d_th = 80, w_pen = 0.5, α_min = 0.05
        let v0 = c.values(0);
        assert_eq!(v0.curriculum_progress, 0.0);
        assert_eq!(v0.r_min_bps, 5e6);
        assert!((v0.gamma_sens - 1e12).abs() < 1.0);
        assert_eq!(v0.d_th_m, 80.0);
        assert_eq!(v0.w_pen, 0.5);
        assert_eq!(v0.alpha_min, 0.05);
        // e = 1500: c = 0.5 → R_min 12.5 Mbps, Γ = 1e11, d_th 70, w_pen 2.75, α_min 0.02
        let v = c.values(1500);
        assert_eq!(v.curriculum_progress, 0.5);
        assert_eq!(v.r_min_bps, 12.5e6);
        assert!((v.gamma_sens / 1e11 - 1.0).abs() < 1e-12);
        assert_eq!(v.d_th_m, 70.0);
        assert_eq!(v.w_pen, 2.75);
        assert_eq!(v.alpha_min, 0.02);
        // e = 600: c = 0.2 → R_min = 5 Mbps (0.2·25 = 5), α_min 0.05
        assert_eq!(c.values(600).r_min_bps, 5e6);
        assert_eq!(c.values(600).alpha_min, 0.05);
        assert_eq!(c.values(900).alpha_min, 0.03);
        // e >= E_c: final values
        for e in [3000, 4999, 1_000_000] {
            let v = c.values(e);
            assert_eq!(v.curriculum_progress, 1.0);
            assert_eq!(v.r_min_bps, 25e6);
            assert!((v.gamma_sens / 1e10 - 1.0).abs() < 1e-12);
            assert_eq!(v.d_th_m, 60.0);
            assert_eq!(v.w_pen, 5.0);
            assert_eq!(v.alpha_min, 0.01);
        }
    }

    #[test]
    fn zero_horizon_is_final() {
        let c = CurriculumConfig {
            horizon_episodes: 0,
            ..Default::default()
        };
        assert_eq!(c.progress(0), 1.0);
        assert_eq!(c.values(0).d_th_m, 60.0);
    }

    #[test]
    fn horizon_in_env_steps_ignores_episodes() {
        let c = CurriculumConfig {
            horizon_env_steps: 1000,
            ..Default::default()
        };
        assert_eq!(c.progress_at(5000, 0), 0.0);
        assert_eq!(c.progress_at(0, 250), 0.25);
        assert_eq!(c.progress_at(0, 10_000), 1.0);
        let episodes = CurriculumConfig::default();
        assert_eq!(episodes.progress_at(1500, 123), 0.5);
    }

    #[test]
    fn validate_rejects_bad_floor() {
        let mut c = CurriculumConfig::default();
        c.alpha_floor[1].below_progress = 0.1;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("curriculum.alpha_floor")
        );
        assert!(CurriculumConfig::default().validate().is_ok());
    }
}
