//! Learner settings (`[learner]` table of the server's TOML). Defaults are the paper's
//! Table "Simulation parameters of the UAV-ISAC system and the SAC algorithm" where it gives
//! a value; every other default is marked **[choice]** with its reason.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Where the learner's tensors live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceSpec {
    /// CUDA device 0 when libtorch sees one, else the CPU.
    #[default]
    Auto,
    /// The CPU.
    Cpu,
    /// CUDA device `n`.
    Cuda(usize),
}

impl DeviceSpec {
    /// The tch device this resolves to now.
    /// The device, checked against the libtorch this binary runs on: `cuda` with a CPU-only
    /// libtorch (what `deploy/setup-libtorch.sh` installs) or a GPU index past the last is an
    /// error naming what was found, instead of a panic inside tch at the first tensor.
    pub fn available(self) -> Result<tch::Device, ConfigError> {
        if let DeviceSpec::Cuda(n) = self {
            let found = if tch::Cuda::is_available() {
                tch::Cuda::device_count() as usize
            } else {
                0
            };
            if n >= found {
                return Err(ConfigError::Invalid {
                    field: "device",
                    reason: format!(
                        "is cuda:{n}, but the libtorch this server runs on (build {}) sees {found} CUDA device(s); use cpu or auto",
                        env!("LIBTORCH_BUILD_VERSION")
                    ),
                });
            }
        }
        Ok(self.resolve())
    }

    pub fn resolve(self) -> tch::Device {
        match self {
            DeviceSpec::Auto => tch::Device::cuda_if_available(),
            DeviceSpec::Cpu => tch::Device::Cpu,
            DeviceSpec::Cuda(n) => tch::Device::Cuda(n),
        }
    }
}

impl FromStr for DeviceSpec {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ConfigError::Invalid {
            field: "device",
            reason: format!("{s:?} is not one of auto, cpu, cuda, cuda:N"),
        };
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda(0)),
            _ => s
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(Self::Cuda)
                .ok_or_else(bad),
        }
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceSpec::Auto => f.write_str("auto"),
            DeviceSpec::Cpu => f.write_str("cpu"),
            DeviceSpec::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl Serialize for DeviceSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for DeviceSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// A setting that cannot be used, naming the field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A field is out of range.
    #[error("learner config: `{field}` {reason}")]
    Invalid {
        /// The TOML key.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The TOML did not parse (unknown keys included).
    #[error("learner config: {0}")]
    Parse(#[from] toml::de::Error),
}

/// Which learner updates the networks (paper §VI-A's baselines beside CG-SAC).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// SAC with automatic temperature; CG-SAC with `use_alpha_floor` and the curriculum.
    #[default]
    Sac,
    /// TD3 (Fujimoto et al. 2018): twin critics, delayed policy updates, target smoothing.
    Td3,
    /// DDPG (Lillicrap et al. 2016) as TD3's paper runs it: one critic, no delay, no smoothing.
    Ddpg,
    /// PPO (Schulman et al. 2017): clipped objective, GAE, on-policy rollouts.
    Ppo,
}

impl Algorithm {
    /// The profile's and the checkpoint's name (`sac`, `td3`, `ddpg`).
    pub const fn as_str(self) -> &'static str {
        match self {
            Algorithm::Sac => "sac",
            Algorithm::Td3 => "td3",
            Algorithm::Ddpg => "ddpg",
            Algorithm::Ppo => "ppo",
        }
    }
}

/// SAC's critics as one value (`off`) or as an immediate-reward head plus the rest of the
/// return: `Q_c(s, a) = R_c(s, a) + F_c(s, a)`, `R_c` regressed on the step's reward `r`
/// itself, `F_c` on `y − R_c` (no gradient into `R_c` from the TD error). The radio actions
/// (a3 … a6: the comm/sensing split and the user allocation) change the next state only
/// through service events, so most of their effect on Q is in `r`; a bootstrapped critic
/// learns that dependence through its noisy TD target, `R_c` learns it by plain regression.
/// Measured through the main job (docs/research/reward-head.md): neither variant is
/// kept. Under `myopic_radio` the actors starved the sensing at service instants on two
/// seeds of three (likely: a service is worth more through the rest of the mission, which
/// only `F` sees, than through its step), and its second critic pass costs a fifth to a
/// quarter of the updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardHead {
    /// One output per critic: Q (Haarnoja et al.).
    #[default]
    Off,
    /// `Q = R + F` in the critics and in the actor's objective (the same objective as `off`,
    /// the immediate part learned without bootstrapping).
    Shared,
    /// As `shared`, and the actor's gradient on the radio actions comes from `R` alone
    /// (`F` sees them with the gradient stopped): the radio steered as a per-step bandit
    /// on the reward, the flight by the whole return.
    MyopicRadio,
}

impl RewardHead {
    /// The profile's name.
    pub const fn as_str(self) -> &'static str {
        match self {
            RewardHead::Off => "off",
            RewardHead::Shared => "shared",
            RewardHead::MyopicRadio => "myopic_radio",
        }
    }

    /// Parses the profile's name (`learn_mission`'s `LM_RHEAD`).
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Off, Self::Shared, Self::MyopicRadio]
            .into_iter()
            .find(|h| h.as_str() == s)
    }
}

/// Learner settings: SAC / CG-SAC, and the TD3 / DDPG baselines (`algorithm`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerConfig {
    /// `sac` (CG-SAC and vanilla SAC), `td3` or `ddpg`.
    pub algorithm: Algorithm,
    /// TD3: actor and target updates once per this many critic updates (Fujimoto et al.: 2;
    /// DDPG ignores it and updates every time).
    pub policy_delay: u32,
    /// TD3's target policy smoothing: σ̃ of the Gaussian added to the target action (0.2).
    pub target_noise: f64,
    /// TD3: the smoothing noise is clipped to ±c (0.5).
    pub target_noise_clip: f64,
    /// TD3 / DDPG: σ of the Gaussian exploration noise the daemons add to μ(s), in action
    /// units, before clipping to [−1, 1] (0.1).
    pub exploration_noise: f64,
    /// PPO: transitions of the current policy per optimisation round (CleanRL: 2048).
    pub ppo_rollout: usize,
    /// PPO: passes over each rollout (10).
    pub ppo_epochs: u32,
    /// PPO: the clip ε of the probability ratio (0.2).
    pub ppo_clip: f64,
    /// PPO: GAE's λ (0.95).
    pub gae_lambda: f64,
    /// PPO: gradients are scaled to at most this norm (0.5).
    pub max_grad_norm: f64,
    /// SAC only: the critics' immediate-reward head (`off`, `shared`, `myopic_radio`; see
    /// [`RewardHead`]). **[choice]**, not in the paper (which uses `off`).
    pub reward_head: RewardHead,
    /// Width U of the two hidden layers of the actor and of each critic (paper: 256).
    pub hidden: usize,
    /// Adam learning rate η of actor, critics and temperature (paper: 3e-4).
    pub lr: f64,
    /// **[choice]** the actor's and critics' learning rate at the end of the run: it falls
    /// geometrically from `lr` to this over the run's budget (the largest used fraction of
    /// its `episodes`, `env_steps` and `time_budget_s`; [`LearnerConfig::lr_at`]), so that
    /// the last updates refine the policy instead of moving it by as much as the first.
    /// The temperature keeps `lr`. Unset (the paper): constant. A resumed run's time budget
    /// starts again, and so does its schedule.
    pub lr_final: Option<f64>,
    /// **[choice]** Polyak averaging of the actor (Polyak & Juditsky 1992): with a weight
    /// τ_a, every update moves an exponential moving average of the actor's parameters
    /// τ_a of the way to the actor, and the validations fly that average, the exported
    /// `actor.safetensors` and `actor-last.safetensors` are that average and `server export`
    /// writes it. The live actor still acts (the daemon's weights) and learns. Why: at lr =
    /// 1e-3 validations 30 s apart differ by up to 0.05 Mbit/J, so the best of them is the
    /// luckiest moment of a moving policy; 1 / τ_a updates is the window averaged. Unset
    /// (the paper): the live actor everywhere.
    pub actor_average_tau: Option<f64>,
    /// Discount γ (paper: 0.99).
    pub gamma: f64,
    /// Soft target-update coefficient τ (paper: 0.005).
    pub tau: f64,
    /// The learner's rewards are the world's times this (1: the paper). It changes no
    /// optimal policy, only the size of the values the critics must reach: with the world's
    /// rewards of tens per step and terminal penalties in the thousands, Adam's bounded step
    /// needs tens of thousands of updates just to reach the scale (`learn_mission`).
    pub reward_scale: f64,
    /// Mini-batch size (paper: 512).
    pub batch_size: usize,
    /// Target entropy H̄ of the automatic temperature (−|A| = −7, Haarnoja et al. 2018).
    pub target_entropy: f64,
    /// **[choice]** α at update 0: 0.2, the temperature of Haarnoja et al.'s first SAC paper.
    /// The paper's reward terms are normalised to [−1, 1]; with CleanRL's α = 1 the entropy
    /// bonus drowns them for the first ~10⁴ updates (measured with `learn_one_node`: no
    /// learning in 13 000 updates). The automatic tuning takes it from there, and the floor
    /// keeps it ≥ α_min(e) in CG-SAC.
    pub initial_alpha: f64,
    /// Apply the curriculum-synchronised floor α ≥ α_min(e) (CG-SAC: true; vanilla SAC: false).
    pub use_alpha_floor: bool,
    /// **[choice]** replay capacity in transitions; the paper does not give one (its
    /// "B_size" is the batch). 10⁶ = 1250 full 800-step episodes, SB3's and CleanRL's default.
    pub replay_capacity: usize,
    /// **[choice]** transitions collected with uniform random actions before the first update
    /// (CleanRL's `learning_starts`); also the replay's minimum size to sample.
    pub warmup_steps: u64,
    /// Update-to-data ratio: learner updates per inserted transition after warm-up
    /// (Algorithm 1 updates once per environment step: 1.0). Samples per insert (Reverb's
    /// `SampleToInsertRatio`) is this times `batch_size`.
    pub updates_per_insert: f64,
    /// **[choice]** how many updates the learner may run ahead of (or fall behind) the ratio
    /// before it waits (or the inserters are told to back off): Reverb's `error_buffer`,
    /// in updates.
    pub rate_tolerance_updates: f64,
    /// **[choice]** publish the actor's weights to the onboard daemons every K updates.
    pub weights_publish_every: u64,
    /// **[choice]** write a checkpoint every N finished episodes (counts episodes; 0: off).
    /// A checkpoint is also written at the end of a run and on Ctrl-C.
    pub checkpoint_every_episodes: u64,
    /// **[choice]** write a checkpoint every this many seconds of wall time (0: off). With
    /// free-running actors episodes come by the hundred per minute, and a checkpoint with
    /// its replay is tens of megabytes: time is what a checkpoint cadence means there.
    pub checkpoint_every_s: u64,
    /// Include the replay contents in checkpoints (so a resume continues exactly); without
    /// it a resumed run warms up again.
    pub checkpoint_replay: bool,
    /// `auto` (CUDA if libtorch sees a GPU, else CPU), `cpu`, `cuda` or `cuda:N`.
    pub device: DeviceSpec,
    /// libtorch intra-op threads (0: libtorch's default).
    pub threads: usize,
    /// Seed of network initialisation, replay sampling and policy noise.
    pub seed: u64,
    /// Matrix products in bfloat16 with fp32 master weights (CPU AMX / GPU tensor cores);
    /// off by default: the reference mathematics is fp32.
    pub bf16_matmul: bool,
    /// **[choice]**, not in the paper: the share of each mini-batch drawn from the
    /// demonstrations (missions flown by the mission planner, the profile's
    /// `[demonstrations]`), the rest from the replay; 0 (the paper): none. The critics learn
    /// from both; the actor's behaviour-cloning term (`bc_weight`) sees the demonstration rows.
    pub demo_fraction: f64,
    /// **[choice]** SAC only: weight β of the behaviour-cloning term on the demonstration rows
    /// of a batch, `β · mean|Q| · mean(m · ‖tanh μ(s) − a_demo‖² / 7)` added to `J_π` (Nair et
    /// al., "Overcoming Exploration in RL with Demonstrations", 2018; the `mean|Q|` scale is
    /// TD3+BC's, Fujimoto & Gu 2021, so that β does not depend on the reward's size). 0: none.
    pub bc_weight: f64,
    /// **[choice]** β on the radio dimensions (a3 … a6: the comm/sensing split and the user
    /// allocation) instead of `bc_weight`, which then weighs the flight (a0 … a2) only. The
    /// planner's radio is a function of where the UAV is, easy to clone; its flight follows a
    /// tour and a hover count the observation does not hold (`clone_planner`). Unset: `bc_weight`.
    pub bc_radio_weight: Option<f64>,
    /// With `bc_weight`: clone a demonstration only where the critics rate its action above
    /// the policy's, `m = [min_c Q_c(s, a_demo) > min_c Q_c(s, ã)]` (Nair et al.'s Q-filter),
    /// so the actor can leave the planner where it has learned better; false: `m = 1`.
    pub bc_q_filter: bool,
    /// **[choice]** the weight of the RL term of the actor's loss beside the cloning term
    /// (sac, td3, ddpg): `J_π = w · J_RL + J_BC`, with `J_RL` SAC's `mean(α log π − min Q)`
    /// (the entropy term with the Q term) or TD3's and DDPG's `−mean Q1`. 1 (the default):
    /// as without the key, bit for bit. 0: the cloning-only control, the actor learns from
    /// the cloning term alone (no improvement step; a batch without demonstration rows
    /// leaves it where it is) while the critics and α learn as before. In [0, 1]; a value
    /// other than 1 needs a cloning term (`bc_weight` or `bc_radio_weight` > 0).
    pub actor_rl_weight: f64,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::Sac,
            policy_delay: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            exploration_noise: 0.1,
            ppo_rollout: 2048,
            ppo_epochs: 10,
            ppo_clip: 0.2,
            gae_lambda: 0.95,
            max_grad_norm: 0.5,
            reward_head: RewardHead::Off,
            hidden: 256,
            lr: 3e-4,
            lr_final: None,
            actor_average_tau: None,
            gamma: 0.99,
            tau: 0.005,
            reward_scale: 1.0,
            batch_size: 512,
            target_entropy: -(shared::ACT_DIM as f64),
            initial_alpha: 0.2,
            use_alpha_floor: true,
            replay_capacity: 1_000_000,
            warmup_steps: 5_000,
            updates_per_insert: 1.0,
            rate_tolerance_updates: 100.0,
            weights_publish_every: 100,
            checkpoint_every_episodes: 100,
            checkpoint_every_s: 0,
            checkpoint_replay: true,
            device: DeviceSpec::Auto,
            threads: 2,
            seed: 1,
            bf16_matmul: false,
            demo_fraction: 0.0,
            bc_weight: 0.0,
            bc_radio_weight: None,
            bc_q_filter: true,
            actor_rl_weight: 1.0,
        }
    }
}

impl LearnerConfig {
    /// Vanilla SAC (the paper's baseline): same learner, no α floor.
    pub fn vanilla_sac() -> Self {
        Self {
            use_alpha_floor: false,
            ..Self::default()
        }
    }

    /// Parses a TOML table (unknown keys are errors) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Whether the actor has a behaviour-cloning term (`bc_weight` or `bc_radio_weight` > 0).
    pub fn behaviour_cloning(&self) -> bool {
        self.bc_weight > 0.0 || self.bc_radio_weight.is_some_and(|w| w > 0.0)
    }

    /// The actor's and critics' learning rate at run fraction `fraction` (0 at the start, 1
    /// at the end of the budget; clamped to [0, 1]): `lr · (lr_final / lr)^fraction`, or `lr`
    /// without `lr_final`.
    pub fn lr_at(&self, fraction: f64) -> f64 {
        match self.lr_final {
            None => self.lr,
            Some(end) => {
                let f = if fraction.is_finite() {
                    fraction.clamp(0.0, 1.0)
                } else {
                    0.0
                };
                self.lr * (end / self.lr).powf(f)
            }
        }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn bad(field: &'static str, reason: impl Into<String>) -> Result<(), ConfigError> {
            Err(ConfigError::Invalid {
                field,
                reason: reason.into(),
            })
        }
        let positive = |x: f64| x.is_finite() && x > 0.0;
        if self.hidden == 0 || self.hidden > 65_536 {
            return bad(
                "hidden",
                format!("must be in 1..=65536, got {}", self.hidden),
            );
        }
        if !positive(self.lr) {
            return bad("lr", format!("must be finite and > 0, got {}", self.lr));
        }
        if let Some(end) = self.lr_final
            && !positive(end)
        {
            return bad("lr_final", format!("must be finite and > 0, got {end}"));
        }
        if let Some(t) = self.actor_average_tau
            && !(t.is_finite() && t > 0.0 && t <= 1.0)
        {
            return bad("actor_average_tau", format!("must be in (0, 1], got {t}"));
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            return bad("gamma", format!("must be in [0, 1], got {}", self.gamma));
        }
        if !(self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", format!("must be in (0, 1], got {}", self.tau));
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return bad(
                "reward_scale",
                format!("must be finite and > 0, got {}", self.reward_scale),
            );
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be at least 1");
        }
        if !self.target_entropy.is_finite() {
            return bad("target_entropy", "must be finite");
        }
        if self.policy_delay == 0 {
            return bad("policy_delay", "must be at least 1");
        }
        if self.reward_head != RewardHead::Off && self.algorithm != Algorithm::Sac {
            return bad(
                "reward_head",
                format!(
                    "`{}` is a SAC option; algorithm `{}` takes only `off`",
                    self.reward_head.as_str(),
                    self.algorithm.as_str()
                ),
            );
        }
        if self.ppo_rollout == 0 || self.ppo_epochs == 0 {
            return bad(
                "ppo_rollout",
                "`ppo_rollout` and `ppo_epochs` must be at least 1",
            );
        }
        for (field, x) in [("ppo_clip", self.ppo_clip), ("gae_lambda", self.gae_lambda)] {
            if !(x.is_finite() && (0.0..=1.0).contains(&x)) {
                return bad(field, format!("must be in [0, 1], got {x}"));
            }
        }
        if !(self.max_grad_norm.is_finite() && self.max_grad_norm > 0.0) {
            return bad(
                "max_grad_norm",
                format!("must be finite and > 0, got {}", self.max_grad_norm),
            );
        }
        for (field, x) in [
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
            ("exploration_noise", self.exploration_noise),
        ] {
            if !(x.is_finite() && (0.0..=2.0).contains(&x)) {
                return bad(field, format!("must be in [0, 2] (action units), got {x}"));
            }
        }
        if !positive(self.initial_alpha) {
            return bad(
                "initial_alpha",
                format!("must be finite and > 0, got {}", self.initial_alpha),
            );
        }
        if self.replay_capacity < self.batch_size {
            return bad(
                "replay_capacity",
                format!(
                    "must hold at least one batch ({}), got {}",
                    self.batch_size, self.replay_capacity
                ),
            );
        }
        if (self.warmup_steps as u128) > self.replay_capacity as u128 {
            return bad(
                "warmup_steps",
                format!(
                    "must not exceed replay_capacity ({}), got {}",
                    self.replay_capacity, self.warmup_steps
                ),
            );
        }
        if !positive(self.updates_per_insert) {
            return bad(
                "updates_per_insert",
                format!("must be finite and > 0, got {}", self.updates_per_insert),
            );
        }
        if !(self.rate_tolerance_updates.is_finite() && self.rate_tolerance_updates >= 1.0) {
            return bad(
                "rate_tolerance_updates",
                format!(
                    "must be finite and >= 1 (one update), got {}",
                    self.rate_tolerance_updates
                ),
            );
        }
        if self.weights_publish_every == 0 {
            return bad("weights_publish_every", "must be at least 1");
        }
        if self.checkpoint_every_episodes == 0 && self.checkpoint_every_s == 0 {
            return bad(
                "checkpoint_every_episodes",
                "and `checkpoint_every_s` are both 0: set at least one, or nothing is saved until the run ends",
            );
        }
        if self.threads > 1024 {
            return bad(
                "threads",
                format!("must be at most 1024, got {}", self.threads),
            );
        }
        if !(self.demo_fraction.is_finite() && (0.0..1.0).contains(&self.demo_fraction)) {
            return bad(
                "demo_fraction",
                format!(
                    "must be a share of the batch in [0, 1) (0: no demonstrations), got {}",
                    self.demo_fraction
                ),
            );
        }
        if !(self.bc_weight.is_finite() && self.bc_weight >= 0.0) {
            return bad(
                "bc_weight",
                format!("must be finite and >= 0 (0: off), got {}", self.bc_weight),
            );
        }
        if let Some(w) = self.bc_radio_weight
            && !(w.is_finite() && w >= 0.0)
        {
            return bad(
                "bc_radio_weight",
                format!("must be finite and >= 0 (0: no cloning of the radio), got {w}"),
            );
        }
        // Errors about the cloning term name the weight the profile set.
        let bc_field = if self.bc_weight > 0.0 {
            "bc_weight"
        } else {
            "bc_radio_weight"
        };
        if self.behaviour_cloning() && self.algorithm == Algorithm::Ppo {
            return bad(
                bc_field,
                "the behaviour-cloning term is an off-policy option (sac, td3, ddpg); \
                 algorithm `ppo` takes only 0",
            );
        }
        if self.behaviour_cloning() && self.demo_fraction == 0.0 {
            return bad(
                bc_field,
                "clones demonstrations, but `demo_fraction` is 0: no batch holds any",
            );
        }
        let w = self.actor_rl_weight;
        if !(w.is_finite() && (0.0..=1.0).contains(&w)) {
            return bad(
                "actor_rl_weight",
                format!("must be finite and in [0, 1] (1: the RL actor loss as is), got {w}"),
            );
        }
        if w != 1.0 && self.algorithm == Algorithm::Ppo {
            return bad(
                "actor_rl_weight",
                format!(
                    "weighs the RL term against the behaviour-cloning term, which `ppo` has \
                     none of; algorithm `ppo` takes only 1, got {w}"
                ),
            );
        }
        if w != 1.0 && !self.behaviour_cloning() {
            return bad(
                "actor_rl_weight",
                format!(
                    "weighs the RL term against the behaviour-cloning term, but `bc_weight` \
                     and `bc_radio_weight` are 0: set one, or leave this at 1; got {w}"
                ),
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_device_libtorch_does_not_see_is_an_error_naming_what_it_found() {
        let e = DeviceSpec::Cuda(10_000)
            .available()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cuda:10000") && e.contains("CUDA device(s)"),
            "{e}"
        );
        assert_eq!(DeviceSpec::Cpu.available().unwrap(), tch::Device::Cpu);
        if !tch::Cuda::is_available() {
            assert!(DeviceSpec::Cuda(0).available().is_err());
        }
    }

    #[test]
    fn defaults_are_the_paper_values_and_valid() {
        let c = LearnerConfig::default();
        c.validate().unwrap();
        assert_eq!((c.hidden, c.batch_size), (256, 512));
        assert_eq!((c.lr, c.gamma, c.tau), (3e-4, 0.99, 0.005));
        assert_eq!(c.target_entropy, -7.0);
        assert!(c.use_alpha_floor && !LearnerConfig::vanilla_sac().use_alpha_floor);
    }

    #[test]
    fn toml_round_trip_and_unknown_keys() {
        let c = LearnerConfig::default();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(LearnerConfig::from_toml(&text).unwrap(), c);
        let err = LearnerConfig::from_toml("batch_sise = 3").unwrap_err();
        assert!(err.to_string().contains("batch_sise"), "{err}");
        let c = LearnerConfig::from_toml("device = \"cuda:1\"\nbatch_size = 256").unwrap();
        assert_eq!((c.device, c.batch_size), (DeviceSpec::Cuda(1), 256));
    }

    #[test]
    fn the_learning_rate_falls_geometrically_to_lr_final_and_stays_without_it() {
        let c = LearnerConfig::from_toml("lr = 1e-3\nlr_final = 1e-4").unwrap();
        assert_eq!(c.lr_final, Some(1e-4));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-12);
        assert!(close(c.lr_at(0.0), 1e-3));
        assert!(
            close(c.lr_at(0.5), 1e-3 * 0.1f64.sqrt()),
            "{}",
            c.lr_at(0.5)
        );
        assert!(close(c.lr_at(1.0), 1e-4));
        // Past the budget (the last episodes finish after it) and before it: clamped.
        assert!(close(c.lr_at(1.7), 1e-4));
        assert!(close(c.lr_at(-0.2), 1e-3));
        assert!(close(c.lr_at(f64::NAN), 1e-3));
        let constant = LearnerConfig::from_toml("lr = 1e-3").unwrap();
        assert_eq!(constant.lr_final, None);
        assert_eq!(constant.lr_at(0.9), 1e-3);
    }

    #[test]
    fn validate_names_the_field() {
        for (text, field) in [
            ("tau = 0.0", "tau"),
            ("gamma = 1.5", "gamma"),
            ("batch_size = 0", "batch_size"),
            ("replay_capacity = 10", "replay_capacity"),
            ("warmup_steps = 2000000", "warmup_steps"),
            ("updates_per_insert = -1.0", "updates_per_insert"),
            ("device = \"tpu\"", "device"),
            ("lr = nan", "lr"),
            ("lr_final = 0.0", "lr_final"),
            ("lr_final = inf", "lr_final"),
            ("actor_average_tau = 0.0", "actor_average_tau"),
            ("actor_average_tau = 1.5", "actor_average_tau"),
            ("actor_average_tau = nan", "actor_average_tau"),
            ("reward_head = \"q\"", "reward_head"),
            (
                "algorithm = \"td3\"\nreward_head = \"shared\"",
                "reward_head",
            ),
            ("demo_fraction = 1.0", "demo_fraction"),
            ("demo_fraction = -0.1", "demo_fraction"),
            ("bc_weight = -1.0", "bc_weight"),
            ("bc_weight = 1.0", "bc_weight"),
            ("bc_radio_weight = 2.0", "bc_radio_weight"),
            (
                "algorithm = \"ppo\"\ndemo_fraction = 0.25\nbc_radio_weight = 1.0",
                "bc_radio_weight",
            ),
            (
                "demo_fraction = 0.25\nbc_radio_weight = -2.0",
                "bc_radio_weight",
            ),
            (
                "algorithm = \"ppo\"\ndemo_fraction = 0.25\nbc_weight = 1.0",
                "bc_weight",
            ),
        ] {
            let err = LearnerConfig::from_toml(text).unwrap_err().to_string();
            assert!(err.contains(field), "{text}: {err}");
        }
    }

    #[test]
    fn actor_rl_weight_is_a_share_in_0_1_beside_a_cloning_term_and_not_for_ppo() {
        let c = LearnerConfig::default();
        assert_eq!(c.actor_rl_weight, 1.0);
        let bc = "demo_fraction = 0.25\nbc_weight = 1.0\n";
        for w in ["0.0", "0.5", "1.0"] {
            let c = LearnerConfig::from_toml(&format!("{bc}actor_rl_weight = {w}")).unwrap();
            assert_eq!(c.actor_rl_weight, w.parse::<f64>().unwrap());
            for algorithm in ["td3", "ddpg"] {
                let text = format!("{bc}algorithm = \"{algorithm}\"\nactor_rl_weight = {w}");
                LearnerConfig::from_toml(&text).unwrap();
            }
        }
        for text in [
            format!("{bc}actor_rl_weight = -0.1"),
            format!("{bc}actor_rl_weight = 1.5"),
            format!("{bc}actor_rl_weight = nan"),
            format!("{bc}actor_rl_weight = inf"),
            "algorithm = \"ppo\"\nactor_rl_weight = 0.0".to_string(),
            "algorithm = \"ppo\"\nactor_rl_weight = 0.5".to_string(),
            "actor_rl_weight = 0.0".to_string(),
            "demo_fraction = 0.25\nactor_rl_weight = 0.0".to_string(),
        ] {
            let err = LearnerConfig::from_toml(&text).unwrap_err().to_string();
            assert!(err.contains("actor_rl_weight"), "{text}: {err}");
        }
        let err = LearnerConfig::from_toml("algorithm = \"ppo\"\nactor_rl_weight = 0.0")
            .unwrap_err()
            .to_string();
        assert!(err.contains("ppo"), "{err}");
        LearnerConfig::from_toml("algorithm = \"ppo\"\nactor_rl_weight = 1.0").unwrap();
    }
}
