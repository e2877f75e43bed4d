//! The training profile (`deploy/profiles/*.toml`): its schema, defaults and validation.

use serde::{Deserialize, Serialize};
use shared::config::TaskDefaults;
use shared::{CurriculumConfig, Preset};
use std::path::Path;

use super::TrainError;
use crate::config::LearnerConfig;
use crate::demos::DemonstrationConfig;

/// Run-level settings of a training profile. A run ends at the first budget it reaches:
/// `episodes` counts finished episodes, `env_steps` environment steps (transitions taken in),
/// `time_budget_s` wall seconds; 0 switches a budget off, and at least one must be on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Training episodes E (counts episodes; paper: 5000; 0: no episode budget).
    pub episodes: u64,
    /// Environment steps taken in (counts transitions; 0: no step budget).
    pub env_steps: u64,
    /// Stop after this wall time (counts seconds; 0: no limit).
    pub time_budget_s: u64,
    /// World preset the onboard daemons simulate.
    pub preset: Preset,
    /// Reward ablation during training.
    pub ablation: shared::Ablation,
    /// Held-out test scenarios the main job flies after training.
    pub eval_scenarios: usize,
    /// Show progress: an indicatif bar on a terminal, else a `progress:` line every 30 s.
    pub progress_bar: bool,
    /// Training episodes are cut (truncated, bootstrapped) after this many steps; 0: they
    /// run until the world ends them (N_max = 800). More, shorter episodes give the learner
    /// more starts and scenarios in a short budget; evaluation always flies full episodes.
    pub episode_step_limit: u32,
    /// Fly the current actor on the validation scenario set every this many seconds of
    /// wall time after warm-up (0: never; the last actor is then exported). The best
    /// validated actor becomes `actor.safetensors`, the last `actor-last.safetensors`.
    pub validation_every_s: u64,
    /// Scenarios of the validation set each validation flies (disjoint from the test set).
    pub validation_scenarios: usize,
    /// Choose the exported actor under a mission-length limit: a validation whose mean
    /// steps on completed missions exceed this ranks below every one that keeps to it
    /// (under `frontier_margin` and `paper_point`: every one at the same completion floor; 0: no limit). EE can be bought with time, so "the most efficient actor" means
    /// little without a length; this is the length the run is asked to keep (issue 9's
    /// `reference`: ≤ 110 steps), judged on the validation set only.
    pub validation_max_steps: f64,
    /// How validations rank: `ee` (completion, then EE on completed missions, then fewer
    /// steps) or `frontier_margin` (completion up to `validation_min_completion`, then the
    /// margin over the planner grid's envelope flown on the same validation scenarios at the
    /// actor's own steps: issue 13's measure, judged on the validation set only) or
    /// `paper_point` (as `frontier_margin`, then EE on completed missions instead of the
    /// margin: the paper's EE at a length, issue 13's second goal; over the limit the
    /// nearest to it first).
    pub validation_rank: ValidationRank,
    /// With `validation_rank = "frontier_margin"` or `"paper_point"`: the completion rate (a fraction) at which
    /// validations tie on completion and the margin decides (issue 13 asks ≥ 95 %).
    pub validation_min_completion: f64,
    /// With `validation_rank = "frontier_margin"` or `"paper_point"`: the sensing satisfaction (a fraction of
    /// the target arrivals with ε ≤ Γ) a validation must reach on the validation scenarios to
    /// rank by its margin; one under it ranks below every one that reaches it at the same
    /// completion floor, as over the step limit (0: no bar). Issue 13 asks ≥ 90 % on the test
    /// set, and a margin can be bought by sensing less.
    pub validation_min_sensing: f64,
    /// The same for the rate satisfaction (a fraction of the CU arrivals with R ≥ R_min; 0:
    /// no bar).
    pub validation_min_rate: f64,
}

/// How validations rank (which validated actor the run exports).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValidationRank {
    /// Completion, then EE on completed missions, then fewer steps.
    #[default]
    Ee,
    /// Completion up to `validation_min_completion`, then the margin over the planner grid's
    /// envelope at the actor's own steps, then completion.
    FrontierMargin,
    /// As `frontier_margin` (the completion floor, the step limit, the service bars), then
    /// EE on completed missions: the paper's point is EE at a length, and the margin, flat
    /// in the steps, picks any length under the limit where this picks the longest.
    PaperPoint,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            episodes: 5000,
            env_steps: 0,
            time_budget_s: 0,
            preset: Preset::Paper,
            ablation: shared::Ablation::None,
            eval_scenarios: 200,
            progress_bar: true,
            episode_step_limit: 0,
            validation_every_s: 60,
            validation_scenarios: 50,
            validation_max_steps: 0.0,
            validation_rank: ValidationRank::Ee,
            validation_min_completion: 0.95,
            validation_min_sensing: 0.0,
            validation_min_rate: 0.0,
        }
    }
}

/// A training profile (`deploy/profiles/*.toml`): `[run]`, `[learner]`, `[curriculum]`,
/// `[task]`, `[demonstrations]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainProfile {
    pub run: RunConfig,
    pub learner: LearnerConfig,
    pub curriculum: CurriculumConfig,
    pub task: TaskDefaults,
    /// Planner missions a share of every batch comes from (none by default: the paper).
    pub demonstrations: DemonstrationConfig,
}

impl TrainProfile {
    pub fn from_toml(text: &str) -> Result<Self, TrainError> {
        let p: TrainProfile = toml::from_str(text).map_err(|e| TrainError::Profile {
            path: "<text>".into(),
            source: Box::new(e),
        })?;
        p.validate()?;
        Ok(p)
    }

    /// A profile file with its `extends` chain resolved (see [`super::ResolvedProfile`]).
    pub fn from_file(path: &Path) -> Result<Self, TrainError> {
        super::ResolvedProfile::resolve(path, &[]).map(|r| r.profile)
    }

    pub fn validate(&self) -> Result<(), TrainError> {
        self.learner.validate()?;
        let bad = |field: &'static str, reason: String| TrainError::Profile {
            path: "<profile>".into(),
            source: format!("`{field}`: {reason}").into(),
        };
        self.curriculum
            .validate()
            .map_err(|e| bad("curriculum", e.to_string()))?;
        if self.run.episodes == 0 && self.run.env_steps == 0 && self.run.time_budget_s == 0 {
            return Err(bad(
                "run.episodes",
                "`episodes`, `env_steps` and `time_budget_s` are all 0: the run would never end"
                    .into(),
            ));
        }
        let max_steps = self.run.validation_max_steps;
        if !(max_steps.is_finite() && max_steps >= 0.0) {
            return Err(bad(
                "run.validation_max_steps",
                format!("must be a finite number of steps >= 0 (0: no limit), got {max_steps}"),
            ));
        }
        let floor = self.run.validation_min_completion;
        if !(floor.is_finite() && (0.0..=1.0).contains(&floor)) {
            return Err(bad(
                "run.validation_min_completion",
                format!("must be a completion rate in [0, 1], got {floor}"),
            ));
        }
        for (field, bar) in [
            (
                "run.validation_min_sensing",
                self.run.validation_min_sensing,
            ),
            ("run.validation_min_rate", self.run.validation_min_rate),
        ] {
            if !(bar.is_finite() && (0.0..=1.0).contains(&bar)) {
                return Err(bad(
                    field,
                    format!("must be a share of arrivals in [0, 1] (0: no bar), got {bar}"),
                ));
            }
            // The `ee` ranking has no place for a bar: refuse it rather than ignore it.
            if bar > 0.0 && self.run.validation_rank == ValidationRank::Ee {
                return Err(bad(
                    field,
                    format!(
                        "a service bar ({bar}) ranks validations only with validation_rank = \"frontier_margin\" or \"paper_point\""
                    ),
                ));
            }
        }
        let mut world = self.run.preset.world();
        world.task = self.task.clone();
        world.validate().map_err(|e| bad("task", e.to_string()))?;
        let demos = &self.demonstrations;
        // Every field by its own name (the section in front).
        demos
            .validate()
            .map_err(|(field, reason)| TrainError::Profile {
                path: "<profile>".into(),
                source: format!("`demonstrations.{field}`: {reason}").into(),
            })?;
        let flown = demos.episodes + demos.radio_relabel_episodes + demos.recovery_episodes;
        if self.learner.demo_fraction > 0.0 && flown == 0 {
            return Err(bad(
                "demonstrations.episodes",
                format!(
                    "is 0, but `learner.demo_fraction` asks {} of every batch from demonstrations",
                    self.learner.demo_fraction
                ),
            ));
        }
        if flown > 0 && self.learner.demo_fraction == 0.0 {
            return Err(bad(
                "learner.demo_fraction",
                format!(
                    "is 0: the {flown} demonstration missions would be flown and never learned from"
                ),
            ));
        }
        let radio_beta = self
            .learner
            .bc_radio_weight
            .unwrap_or(self.learner.bc_weight);
        if demos.radio_relabel_episodes > 0 && radio_beta <= 0.0 {
            return Err(bad(
                "learner.bc_radio_weight",
                format!(
                    "is 0 (or unset with `bc_weight` 0): the {} radio-relabelled missions would never be cloned",
                    demos.radio_relabel_episodes
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_defaults_are_the_paper() {
        let p = TrainProfile::default();
        assert_eq!(p.run.episodes, 5000);
        assert_eq!(p.curriculum.horizon_episodes, 3000);
        assert_eq!(p.learner.batch_size, 512);
        p.validate().unwrap();
    }

    #[test]
    fn bad_validation_limits_and_bars_are_refused_by_name() {
        let refused = |text: &str| {
            format!(
                "{:#}",
                anyhow::Error::from(TrainProfile::from_toml(text).unwrap_err())
            )
        };
        for (text, field) in [
            (
                "[run]\nvalidation_min_completion = 95.0\n",
                "run.validation_min_completion",
            ),
            (
                "[run]\nvalidation_min_completion = nan\n",
                "run.validation_min_completion",
            ),
            ("[run]\nvalidation_rank = \"margin\"\n", "validation_rank"),
            (
                "[run]\nvalidation_rank = \"frontier_margin\"\nvalidation_min_sensing = 90.0\n",
                "run.validation_min_sensing",
            ),
            (
                "[run]\nvalidation_rank = \"frontier_margin\"\nvalidation_min_sensing = -0.1\n",
                "run.validation_min_sensing",
            ),
            // A bar has no place in the `ee` ranking (the default).
            (
                "[run]\nvalidation_min_sensing = 0.9\n",
                "run.validation_min_sensing",
            ),
            (
                "[run]\nvalidation_min_rate = nan\n",
                "run.validation_min_rate",
            ),
            (
                "[run]\nvalidation_max_steps = -1.0\n",
                "run.validation_max_steps",
            ),
        ] {
            let msg = refused(text);
            assert!(msg.contains(field), "{text}: {msg}");
        }
        let p = TrainProfile::from_toml("[run]\nvalidation_rank = \"frontier_margin\"\n").unwrap();
        assert_eq!(p.run.validation_rank, ValidationRank::FrontierMargin);
        let p = TrainProfile::from_toml(
            "[run]\nvalidation_rank = \"paper_point\"\nvalidation_min_sensing = 0.95\n",
        )
        .unwrap();
        assert_eq!(p.run.validation_rank, ValidationRank::PaperPoint);
        let p = TrainProfile::from_toml(
            "[run]\nvalidation_rank = \"frontier_margin\"\nvalidation_min_sensing = 0.95\nvalidation_min_rate = 0.99\n",
        )
        .unwrap();
        assert_eq!(
            (p.run.validation_min_sensing, p.run.validation_min_rate),
            (0.95, 0.99)
        );
    }

    #[test]
    fn profile_errors_name_the_field() {
        let e = TrainProfile::from_toml("[run]\nepisodes = 0\n").unwrap_err();
        assert!(format!("{:#}", anyhow::Error::from(e)).contains("run.episodes"));
        let e = TrainProfile::from_toml("[run]\npreset = \"nope\"\n").unwrap_err();
        // the parser names the line, the value and the presets there are
        let msg = format!("{:#}", anyhow::Error::from(e));
        assert!(
            msg.contains("preset = \"nope\"") && msg.contains("efficient_radio"),
            "{msg}"
        );
        let p =
            TrainProfile::from_toml("[run]\npreset = \"guided\"\nablation = \"full\"\n").unwrap();
        assert_eq!(
            (p.run.preset, p.run.ablation),
            (Preset::Guided, shared::Ablation::None)
        );
        let e = TrainProfile::from_toml("[runn]\n").unwrap_err();
        assert!(format!("{:#}", anyhow::Error::from(e)).contains("runn"));
    }

    #[test]
    fn demonstrations_and_their_batch_share_come_together() {
        for (text, field) in [
            (
                "[learner]\ndemo_fraction = 0.25\n",
                "demonstrations.episodes",
            ),
            ("[demonstrations]\nepisodes = 10\n", "learner.demo_fraction"),
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nepisodes = 10\ncruise_mps = -3.0\n",
                "demonstrations.cruise_mps",
            ),
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nepisodes = 10\nrefresh_progress = 2.0\n",
                "demonstrations.refresh_progress",
            ),
            ("[demonstrations]\nepisode = 10\n", "episode"),
            (
                "[demonstrations]\nradio_relabel_episodes = 10\n",
                "learner.demo_fraction",
            ),
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nradio_relabel_episodes = 10\n",
                "learner.bc_radio_weight",
            ),
            (
                "[learner]\ndemo_fraction = 0.25\nbc_weight = 1.0\n[demonstrations]\nradio_relabel_episodes = 10\nradio_relabel_every_s = -1.0\n",
                "demonstrations.radio_relabel_every_s",
            ),
            (
                "[demonstrations]\nrecovery_episodes = 10\n",
                "learner.demo_fraction",
            ),
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nrecovery_episodes = 10\nrecovery_every_s = 0.0\n",
                "demonstrations.recovery_every_s",
            ),
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nrecovery_episodes = 200000\n",
                "demonstrations.recovery_episodes",
            ),
            // Every field by its own name, not the section's first.
            (
                "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nepisodes = 10\nsensing_margin = 0.5\n",
                "demonstrations.sensing_margin",
            ),
        ] {
            let e = TrainProfile::from_toml(text).unwrap_err();
            let msg = format!("{:#}", anyhow::Error::from(e));
            assert!(msg.contains(field), "{text}: {msg}");
        }
        let p = TrainProfile::from_toml(
            "[learner]\ndemo_fraction = 0.25\nbc_weight = 1.0\n[demonstrations]\nepisodes = 10\ncruise_mps = 31.0\n",
        )
        .unwrap();
        assert_eq!(
            (p.demonstrations.episodes, p.demonstrations.hover_steps),
            (10, 10)
        );
        // Recovery demonstrations alone are demonstrations enough for the batch share.
        let p = TrainProfile::from_toml(
            "[learner]\ndemo_fraction = 0.25\n[demonstrations]\nrecovery_episodes = 10\nrecovery_switch_max_step = 50\n",
        )
        .unwrap();
        assert_eq!(
            (
                p.demonstrations.recovery_episodes,
                p.demonstrations.recovery_switch_max_step
            ),
            (10, 50)
        );
        // Radio labels alone are demonstrations enough for the batch share.
        let p = TrainProfile::from_toml(
            "[learner]\ndemo_fraction = 0.25\nbc_radio_weight = 4.0\n[demonstrations]\nradio_relabel_episodes = 10\n",
        )
        .unwrap();
        assert_eq!(p.demonstrations.radio_relabel_episodes, 10);
    }
}

#[cfg(test)]
mod deploy_files {
    use super::super::ResolvedProfile;

    /// Every profile under deploy/profiles resolves and validates, so none can drift; the
    /// folder stays small: at most 16 files, names that fit a command line, overlays short.
    #[test]
    fn every_profile_under_deploy_resolves_and_the_folder_stays_small() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/profiles");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_stem().unwrap().to_string_lossy().to_string();
            assert_eq!(
                path.extension().and_then(|e| e.to_str()),
                Some("toml"),
                "{name}"
            );
            let r = ResolvedProfile::resolve(&path, &[])
                .unwrap_or_else(|e| panic!("{}: {:#}", path.display(), anyhow::Error::from(e)));
            assert!(
                name.len() <= 24,
                "profile name `{name}` is over 24 characters"
            );
            let text = std::fs::read_to_string(&path).unwrap();
            if r.chain.len() > 1 {
                let lines = text.lines().count();
                assert!(
                    lines <= 15,
                    "overlay `{name}` has {lines} lines (at most 15)"
                );
            }
            names.push(name);
        }
        names.sort();
        assert!(
            names.len() <= 16,
            "{} profiles (at most 16): {names:?}",
            names.len()
        );
        for needed in ["default", "reference", "paper", "smoke"] {
            assert!(
                names.iter().any(|n| n == needed),
                "no `{needed}` profile in {names:?}"
            );
        }
    }

    /// The evaluation suite's rows are `reference` with one change each.
    #[test]
    fn the_suite_overlays_extend_reference() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/profiles");
        for name in [
            "reference_sac",
            "reference_td3",
            "reference_ddpg",
            "reference_no_nav",
            "reference_no_rate",
            "reference_no_sens",
            "reference_no_ee",
        ] {
            let r = ResolvedProfile::resolve(&dir.join(format!("{name}.toml")), &[]).unwrap();
            assert_eq!(r.chain, [name, "reference"]);
        }
    }
}
