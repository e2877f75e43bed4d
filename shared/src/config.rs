//! World-model configuration (spec §1). One struct per concern; the defaults are the
//! `paper` preset. Every **[choice]** of the spec is a field here.
//!
//! Config files are TOML with `deny_unknown_fields`, so a misspelt key is an error that
//! names the key instead of a silently ignored setting.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Number of communication users (CUs), M. Fixed: the observation layout (22 values)
/// depends on it.
pub const NUM_CUS: usize = 3;
/// Number of sensing targets, K. Fixed for the same reason as [`NUM_CUS`].
pub const NUM_TARGETS: usize = 3;
/// All nodes, in node order: CU 1..M, then target 1..K.
pub const NUM_NODES: usize = NUM_CUS + NUM_TARGETS;
/// Observation size (spec §3.10).
pub const OBS_DIM: usize = 22;
/// Action size (spec §3.1).
pub const ACT_DIM: usize = 7;

/// A configuration value that cannot describe a physical world.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("config field `{field}` is invalid: {reason}")]
    Invalid { field: &'static str, reason: String },
    #[error("config is not valid TOML for the world model: {0}")]
    Toml(String),
    #[error(
        "unknown preset `{0}` (known: paper, finish, finish_tracked, guided, efficient, efficient_radio, efficient_tour, efficient_hover, efficient_ranked, efficient_ranked_tour, efficient_ranked_hover, efficient_near_sensing, efficient_lean_sensing, efficient_lean_radio, efficient_time_priced, efficient_margin_priced, efficient_time_priced_next)"
    )]
    UnknownPreset(String),
    #[error("unknown ablation `{0}` (known: none, no_nav, no_rate, no_sens, no_ee)")]
    UnknownAblation(String),
    #[error("unknown interference model `{0}` (known: paper, broadcast)")]
    UnknownInterference(String),
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be a finite number >= 0, got {v}"),
        ))
    }
}

/// Named parameter sets. `paper` is spec §1 exactly; the others are the project's named,
/// measured changes for learning. One line each here (`onboard fly --help` shows them); what
/// each changes, why, and what was measured: `docs/presets.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(
    feature = "cli",
    derive(clap::ValueEnum),
    value(rename_all = "snake_case")
)]
pub enum Preset {
    /// The paper's world and reward, spec §1 exactly.
    #[default]
    Paper,
    /// paper with every step costing (R_spd − 1, η̂ − 1) and ζ_bnd = 6000.
    Finish,
    /// finish with the tracked node's offset and kind in the elevation slots.
    FinishTracked,
    /// finish in the tracked node's frame, with λ_nav = 40.
    Guided,
    /// guided with EE as bits minus priced energy (η* = 0.9 Mbit/J).
    Efficient,
    /// efficient with log-scale sensing power and κ_β = 10.
    EfficientRadio,
    /// efficient_radio tracking the shortest tour, not the nearest node.
    EfficientTour,
    /// efficient_tour paying a hover over each CU (2 Gbit windows).
    EfficientHover,
    /// efficient_radio with the user allocation in channel-rank order.
    EfficientRanked,
    /// efficient_ranked with the tour order.
    EfficientRankedTour,
    /// efficient_ranked_tour with paid hover, the window's CU kept tracked.
    EfficientRankedHover,
    /// efficient_ranked_hover, sensing penalty only near a service.
    EfficientNearSensing,
    /// efficient_near_sensing paying the sensing requirement, idle sensing priced.
    EfficientLeanSensing,
    /// efficient_lean_sensing split at d_th, with κ_β = 30.
    EfficientLeanRadio,
    /// efficient_lean_sensing with time priced (η* = 0.7 Mbit/J, μ = 60 Mbit/s).
    EfficientTimePriced,
    /// efficient_time_priced paying every bit, μ = 85 Mbit/s.
    EfficientMarginPriced,
    /// efficient_time_priced with the allocation ranked at q_{t+1}.
    EfficientTimePricedNext,
}

impl Preset {
    pub const ALL: [Preset; 17] = [
        Preset::Paper,
        Preset::Finish,
        Preset::FinishTracked,
        Preset::Guided,
        Preset::Efficient,
        Preset::EfficientRadio,
        Preset::EfficientTour,
        Preset::EfficientHover,
        Preset::EfficientRanked,
        Preset::EfficientRankedTour,
        Preset::EfficientRankedHover,
        Preset::EfficientNearSensing,
        Preset::EfficientLeanSensing,
        Preset::EfficientLeanRadio,
        Preset::EfficientTimePriced,
        Preset::EfficientMarginPriced,
        Preset::EfficientTimePricedNext,
    ];

    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "paper" => Ok(Preset::Paper),
            "finish" => Ok(Preset::Finish),
            "finish_tracked" => Ok(Preset::FinishTracked),
            "guided" => Ok(Preset::Guided),
            "efficient" => Ok(Preset::Efficient),
            "efficient_radio" => Ok(Preset::EfficientRadio),
            "efficient_tour" => Ok(Preset::EfficientTour),
            "efficient_hover" => Ok(Preset::EfficientHover),
            "efficient_ranked" => Ok(Preset::EfficientRanked),
            "efficient_ranked_tour" => Ok(Preset::EfficientRankedTour),
            "efficient_ranked_hover" => Ok(Preset::EfficientRankedHover),
            "efficient_near_sensing" => Ok(Preset::EfficientNearSensing),
            "efficient_lean_sensing" => Ok(Preset::EfficientLeanSensing),
            "efficient_lean_radio" => Ok(Preset::EfficientLeanRadio),
            "efficient_time_priced" => Ok(Preset::EfficientTimePriced),
            "efficient_margin_priced" => Ok(Preset::EfficientMarginPriced),
            "efficient_time_priced_next" => Ok(Preset::EfficientTimePricedNext),
            other => Err(ConfigError::UnknownPreset(other.to_string())),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Finish => "finish",
            Preset::FinishTracked => "finish_tracked",
            Preset::Guided => "guided",
            Preset::Efficient => "efficient",
            Preset::EfficientRadio => "efficient_radio",
            Preset::EfficientTour => "efficient_tour",
            Preset::EfficientHover => "efficient_hover",
            Preset::EfficientRanked => "efficient_ranked",
            Preset::EfficientRankedTour => "efficient_ranked_tour",
            Preset::EfficientRankedHover => "efficient_ranked_hover",
            Preset::EfficientNearSensing => "efficient_near_sensing",
            Preset::EfficientLeanSensing => "efficient_lean_sensing",
            Preset::EfficientLeanRadio => "efficient_lean_radio",
            Preset::EfficientTimePriced => "efficient_time_priced",
            Preset::EfficientMarginPriced => "efficient_margin_priced",
            Preset::EfficientTimePricedNext => "efficient_time_priced_next",
        }
    }

    pub fn world(self) -> WorldConfig {
        let mut w = WorldConfig::default();
        if matches!(
            self,
            Preset::Finish
                | Preset::FinishTracked
                | Preset::Guided
                | Preset::Efficient
                | Preset::EfficientRadio
                | Preset::EfficientTour
                | Preset::EfficientHover
                | Preset::EfficientRanked
                | Preset::EfficientRankedTour
                | Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.spd_baseline = 1.0;
            w.reward.ee_baseline = 1.0;
            // With every step costing up to c ≈ λ_spd·0.62 + λ_EE + 2·w_pen* ≈ 61, leaving the
            // area must cost more than the whole discounted future, c / (1 − γ) ≈ 6100;
            // ζ_bnd = 300 made flying out the best policy (examples/reward_analysis.rs).
            w.reward.zeta_bnd = 6000.0;
        }
        if self == Preset::FinishTracked {
            w.observation = ObservationMode::TrackedNode;
        }
        if matches!(
            self,
            Preset::Guided
                | Preset::Efficient
                | Preset::EfficientRadio
                | Preset::EfficientTour
                | Preset::EfficientHover
                | Preset::EfficientRanked
                | Preset::EfficientRankedTour
                | Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.observation = ObservationMode::TrackedFrame;
            w.reward.lambda_nav = 40.0;
        }
        if matches!(
            self,
            Preset::Efficient
                | Preset::EfficientRadio
                | Preset::EfficientTour
                | Preset::EfficientHover
                | Preset::EfficientRanked
                | Preset::EfficientRankedTour
                | Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.ee_form = EeForm::BitsMinusEnergy;
            w.reward.ee_price_bit_per_j = 0.9e6;
            w.reward.ee_bits_scale_bps = 1.0e8;
            w.reward.lambda_ee = 40.0;
        }
        if matches!(
            self,
            Preset::EfficientRadio
                | Preset::EfficientTour
                | Preset::EfficientHover
                | Preset::EfficientRanked
                | Preset::EfficientRankedTour
                | Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.power.sensing_split = SensingSplit::Logarithmic;
            w.power.sensing_split_decades = 3.0;
            w.power.beta_softmax_sharpness = 10.0;
        }
        if matches!(
            self,
            Preset::EfficientRanked
                | Preset::EfficientRankedTour
                | Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.power.allocation_order = AllocationOrder::ChannelRank;
        }
        if matches!(
            self,
            Preset::EfficientTour | Preset::EfficientHover | Preset::EfficientRankedTour
        ) {
            w.tracked_order = TrackedOrder::Tour;
        }
        if self == Preset::EfficientHover {
            w.reward.spd_form = SpeedForm::SymmetricOutsideWindows;
            w.reward.cu_window_bit = 2.0e9;
        }
        if matches!(
            self,
            Preset::EfficientRankedHover
                | Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.spd_form = SpeedForm::SymmetricOutsideWindows;
            // ≈ 10 steps at the ≈ 145 Mbps of a hover over the CU, part of it spent on the
            // way through d_th (sized with examples/reward_analysis.rs).
            w.reward.cu_window_bit = 1.5e9;
            w.tracked_order = TrackedOrder::TourHoldingWindows;
        }
        if matches!(
            self,
            Preset::EfficientNearSensing
                | Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.pen_sens_scope = PenSensScope::NearService;
            // `efficient_ranked_hover`'s 1.5 Gbit flew 111.7 steps with 30 minutes of
            // training (issue 9 asks for ≤ 110): about two hover steps fewer per CU.
            w.reward.cu_window_bit = 1.3e9;
        }
        if matches!(
            self,
            Preset::EfficientLeanSensing
                | Preset::EfficientLeanRadio
                | Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.sensing_visit = SensingVisit::Requirement;
            // 1 W where no service can happen costs λ_EE · 1e7 / 1e8 = 4 a step on top of the
            // ≈ 1 a step its communication share is worth there.
            w.reward.idle_sensing_price_bit_per_j = 1.0e7;
        }
        if self == Preset::EfficientLeanRadio {
            w.reward.pen_sens_margin_m = 0.0;
            w.power.beta_softmax_sharpness = 30.0;
        }
        if matches!(
            self,
            Preset::EfficientTimePriced
                | Preset::EfficientMarginPriced
                | Preset::EfficientTimePricedNext
        ) {
            w.reward.ee_price_bit_per_j = 0.7e6;
            w.reward.ee_time_price_bps = 6.0e7;
            w.reward.lambda_spd = 0.0;
            // Progress paid at what the time it saves is worth at ≈ 32 m/s (≈ 72 a step,
            // 2.25 a metre): with λ_nav = 40 the myopic optimum speed was ≈ 21 m/s.
            w.reward.lambda_nav = 90.0;
            // ≈ 12 steps over a CU at ≈ 145 Mbps (sized with examples/reward_analysis.rs:
            // the planner at 31 m/s with 10 steps of hover then earns the most).
            w.reward.cu_window_bit = 1.8e9;
        }
        if self == Preset::EfficientTimePricedNext {
            w.power.allocation_order = AllocationOrder::ChannelRankNext;
        }
        if self == Preset::EfficientMarginPriced {
            // Every bit paid, as the metric counts it: the windows left 1.0 Gbit an episode
            // unpaid on step 18's actors against the planner's 0.5 (`ee_breakdown`;
            // docs/research/time-pricing.md). The
            // window stays as the guide it also is (tracked CU, observed use).
            w.reward.cu_window_caps_pay = false;
            // A hover step adds ≈ 148 Mbit and ≈ 92 J (the V_eco planner at hover 10 against
            // hover 0, 200 validation scenarios): 148 − 0.7 · 92 ≈ 84 Mbit over η*, so at
            // μ = 85 Mbit/s a hover pays nothing either way, without end or cap, and
            // B − η*·E − μ·T is level along the frontier.
            w.reward.ee_time_price_bps = 8.5e7;
        }
        w
    }
}

/// What slots 12–14 of the observation hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObservationMode {
    /// Spec §3.10: θ_m / 90 for the three CUs.
    #[default]
    Paper,
    /// (n_x − x)/D, (n_y − y)/D of the nearest unserved node (3-D distance) and its kind
    /// (+1 CU, −1 target, 0 when all are served).
    TrackedNode,
    /// The frame of the tracked node (nearest unserved node by 3-D distance): its horizontal
    /// bearing u is the forward axis, u rotated by +90° the left axis. Slots 3–4 hold the
    /// horizontal velocity as (forward, left) / V_max, slot 12 min(r / 100 m, 1), slot 13
    /// r / D (r: horizontal distance to the node), slot 14 its kind (+1 CU, −1 target, 0 when
    /// all are served: then the frame is the world's). The action's (a0, a1) are read in the
    /// same frame (spec §3.1 then applies to the rotated pair), so "towards the node" is one
    /// constant action wherever the node lies.
    TrackedFrame,
}

/// Reward ablations of the paper's Table (spec §3.8): each sets one weight to zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(
    feature = "cli",
    derive(clap::ValueEnum),
    value(rename_all = "snake_case")
)]
pub enum Ablation {
    /// The full reward.
    #[default]
    #[serde(alias = "full")]
    #[cfg_attr(feature = "cli", value(alias = "full"))]
    None,
    /// λ_nav = 0.
    NoNav,
    /// Rate penalty removed.
    NoRate,
    /// Sensing penalty removed.
    NoSens,
    /// λ_EE = 0.
    NoEe,
}

impl Ablation {
    pub const ALL: [Ablation; 5] = [
        Ablation::None,
        Ablation::NoNav,
        Ablation::NoRate,
        Ablation::NoSens,
        Ablation::NoEe,
    ];

    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "none" | "full" => Ok(Ablation::None),
            "no_nav" => Ok(Ablation::NoNav),
            "no_rate" => Ok(Ablation::NoRate),
            "no_sens" => Ok(Ablation::NoSens),
            "no_ee" => Ok(Ablation::NoEe),
            other => Err(ConfigError::UnknownAblation(other.to_string())),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Ablation::None => "none",
            Ablation::NoNav => "no_nav",
            Ablation::NoRate => "no_rate",
            Ablation::NoSens => "no_sens",
            Ablation::NoEe => "no_ee",
        }
    }
}

/// How co-channel interference enters the SINR (spec §3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(
    feature = "cli",
    derive(clap::ValueEnum),
    value(rename_all = "snake_case")
)]
pub enum Interference {
    /// SINR_m = p_m g_m / (Σ_{j≠m} p_j g_j + σ²), the paper's formula as printed.
    #[default]
    Paper,
    /// SINR_m = p_m g_m / (g_m Σ_{j≠m} p_j + σ²): all streams reach user m over its own channel.
    Broadcast,
}

impl Interference {
    pub fn parse(name: &str) -> Result<Self, ConfigError> {
        match name {
            "paper" => Ok(Interference::Paper),
            "broadcast" => Ok(Interference::Broadcast),
            other => Err(ConfigError::UnknownInterference(other.to_string())),
        }
    }
}

/// Mission area and start (spec §1, §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AreaConfig {
    /// Side D of the square area; x, y in [0, D].
    pub side_m: f64,
    /// H_min.
    pub altitude_min_m: f64,
    /// H_max.
    pub altitude_max_m: f64,
    /// UAV start position (velocity starts at 0).
    pub start_m: [f64; 3],
}

impl Default for AreaConfig {
    fn default() -> Self {
        Self {
            side_m: 1000.0,
            altitude_min_m: 50.0,
            altitude_max_m: 150.0,
            start_m: [500.0, 500.0, 100.0],
        }
    }
}

/// Kinematics and time (spec §1, §3.1–3.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KinematicsConfig {
    /// V_max, max horizontal speed.
    pub v_max_mps: f64,
    /// V_zmax, max vertical speed.
    pub v_z_max_mps: f64,
    /// a_max **[choice]**: norm of the 3-D velocity change per second.
    pub a_max_mps2: f64,
    /// δt, slot length.
    pub dt_s: f64,
    /// N_max, step cap per episode.
    pub n_max: u32,
}

impl Default for KinematicsConfig {
    fn default() -> Self {
        Self {
            v_max_mps: 40.0,
            v_z_max_mps: 20.0,
            a_max_mps2: 5.0,
            dt_s: 1.0,
            n_max: 800,
        }
    }
}

/// Propulsion and power budget (spec §1, §3.4; paper eq. (pfly), (ptotal)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PowerConfig {
    /// P_hover.
    pub p_hover_w: f64,
    /// P_full, propulsion power at V_max (calibrates κ).
    pub p_full_w: f64,
    /// κ_z, climb power per m/s of climb.
    pub kappa_z_w_per_mps: f64,
    /// P_max, RF budget (always counted in full in P_total).
    pub p_max_w: f64,
    /// P_elec, circuit power.
    pub p_elec_w: f64,
    /// κ_β **[choice]**: softmax sharpness of the per-user power allocation.
    pub beta_softmax_sharpness: f64,
    /// How a3 sets the sensing share (spec §3.1: linear).
    pub sensing_split: SensingSplit,
    /// Decades of sensing power that a3 spans under `sensing_split = "logarithmic"`.
    pub sensing_split_decades: f64,
    /// Which CU each of a4 … a6 allocates to (spec §3.1: CU 1, 2, 3).
    pub allocation_order: AllocationOrder,
}

/// Which CU each allocation logit a4 … a6 belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AllocationOrder {
    /// Spec §3.1: a4, a5, a6 are the logits of CU 1, 2, 3.
    #[default]
    Users,
    /// a4 is the logit of the CU with the best channel gain at q_t (the position the
    /// observation s_t describes), a5 of the second best, a6 of the third (ties to the lower
    /// index). Which CU is best changes with the position, so under `users` "all to the best
    /// CU" is a sharp function of the state that the critics must resolve; here it is one
    /// constant action, as the tracked frame made "towards the node" one.
    ChannelRank,
    /// As [`AllocationOrder::ChannelRank`], with the rank taken at q_{t+1}, where this
    /// step's action puts the UAV and where the rates are computed (spec §3 steps 2–6), not
    /// at q_t. Under `channel_rank` "all to the best CU" is constant only while the best CU
    /// at q_t is also the best at q_{t+1}: on the 2.6 % of the steps where it is not (one
    /// CU's channel overtakes another's during the step), the planner's label is the second
    /// slot, and step 26's clones gave the right CU 27 % of the power there and 99.6 %
    /// elsewhere (`ee_breakdown`, 200 validation scenarios, 2026-12-24;
    /// docs/research/radio-split.md): 83 % of the
    /// communication power they lost. Here the label is a4 on every step.
    ChannelRankNext,
}

/// How the action's a3 splits P_max between communication and sensing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensingSplit {
    /// Spec §3.1: ω = (a3 + 1)/2, P_sens = (1 − ω) P_max.
    #[default]
    Linear,
    /// P_sens = P_max · 10^(−decades · (a3 + 1)/2), ω = 1 − P_sens / P_max: a3 = −1 gives all
    /// the power to sensing as in the spec, a3 = +1 leaves it P_max · 10^−decades. Sensing
    /// needs about 0.5–1.2 W of the 5 W, and only within d_th of a target; on the linear
    /// scale a policy whose a3 sits near 0 spends half the budget on it everywhere.
    Logarithmic,
}

impl Default for PowerConfig {
    fn default() -> Self {
        Self {
            p_hover_w: 80.0,
            p_full_w: 250.0,
            kappa_z_w_per_mps: 12.0,
            p_max_w: 5.0,
            p_elec_w: 10.0,
            beta_softmax_sharpness: 3.0,
            sensing_split: SensingSplit::Linear,
            sensing_split_decades: 3.0,
            allocation_order: AllocationOrder::Users,
        }
    }
}

/// Air-to-ground channel (spec §1, §3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelConfig {
    /// B.
    pub bandwidth_hz: f64,
    /// σ², receiver noise of a CU.
    pub noise_w: f64,
    /// f_c **[choice]**.
    pub carrier_hz: f64,
    /// c.
    pub speed_of_light_mps: f64,
    /// α_L **[choice]** (sigmoid LoS, angle in degrees).
    pub los_alpha: f64,
    /// β_L **[choice]**.
    pub los_beta: f64,
    /// η_LoS **[choice]**, excess loss over free space.
    pub eta_los_db: f64,
    /// η_NLoS **[choice]**.
    pub eta_nlos_db: f64,
    /// Interference model of the SINR.
    pub interference: Interference,
}

impl Default for ChannelConfig {
    fn default() -> Self {
        Self {
            bandwidth_hz: 10e6,
            noise_w: 1e-11,
            carrier_hz: 2e9,
            speed_of_light_mps: 3e8,
            los_alpha: 9.61,
            los_beta: 0.16,
            eta_los_db: 1.0,
            eta_nlos_db: 20.0,
            interference: Interference::Paper,
        }
    }
}

/// Radar sensing (spec §1, §3.6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensingConfig {
    /// G_t **[choice]**.
    pub gain_tx: f64,
    /// G_r **[choice]**.
    pub gain_rx: f64,
    /// σ_k **[choice]**, radar cross section of a trapped target.
    pub rcs_m2: f64,
    /// σ_n² **[choice]**, radar receiver noise.
    pub radar_noise_w: f64,
    /// ξ_k **[choice]**, sensing-error scale.
    pub error_scale: f64,
}

impl Default for SensingConfig {
    fn default() -> Self {
        Self {
            gain_tx: 1.0,
            gain_rx: 1.0,
            rcs_m2: 0.1,
            radar_noise_w: 1e-11,
            error_scale: 1e8,
        }
    }
}

/// Reward weights (paper Table "Weights of the composite reward components"; spec §3.8–3.9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    pub lambda_nav: f64,
    pub lambda_visit: f64,
    pub lambda_ee: f64,
    pub lambda_spd: f64,
    /// r_done, mission-completion bonus.
    pub r_done: f64,
    /// λ_term, terminal EE bonus weight.
    pub lambda_term: f64,
    /// ζ_bnd, out-of-area penalty.
    pub zeta_bnd: f64,
    /// ζ_unv, penalty per unserved node at a failed end.
    pub zeta_unv: f64,
    /// L_sens, decades that saturate the sensing penalty.
    pub l_sens: f64,
    /// η_ref, EE normaliser in bit/J (the paper prints "2.0 bits/J"; its figures are Mbit/J).
    pub eta_ref_bit_per_j: f64,
    /// Subtracted from R_spd in the total (0 in the paper; 1 in `finish`).
    pub spd_baseline: f64,
    /// Subtracted from η̂ in the total (0 in the paper; 1 in `finish`). Used by
    /// `ee_form = "normalised"` only.
    pub ee_baseline: f64,
    /// How the EE term enters the total (the reported part `ee` is η̂ either way).
    pub ee_form: EeForm,
    /// η*, the price of energy in bit/J for `ee_form = "bits_minus_energy"`: a step pays
    /// only where its own efficiency Σ R_m / P_total beats η*.
    pub ee_price_bit_per_j: f64,
    /// Bit rate that counts as one unit of the `bits_minus_energy` term.
    pub ee_bits_scale_bps: f64,
    /// How the speed term reads the horizontal speed (spec: `symmetric`).
    pub spd_form: SpeedForm,
    /// A served CU's service window, in bits: what a CU receives after it is served while
    /// the UAV is within d_th of it is paid by the `bits_minus_energy` term up to this many
    /// bits per CU, beyond that not at all (0: no window, every bit paid, the spec's count).
    /// Hovering over a served CU is the most efficient thing the UAV can do (≈ 145 Mbps at
    /// 95 W, 1.5 Mbit/J, above any η*), so with every bit paid a hover pays without end and
    /// a policy that hovers until the step cap beats one that finishes; a window pays a
    /// finite hover over each CU, the planner's hover knob, and the observation shows each
    /// window's use (the CU's served slot: 0.5 at service, 1 when used up). The metrics
    /// count every bit either way.
    pub cu_window_bit: f64,
    /// Whether the service window caps what the EE term pays (true, the window's first use);
    /// false keeps the window as a guide only (the tracked CU held and its use observed)
    /// and pays every bit, as the metric counts them, for presets whose time price keeps a
    /// hover from paying without end.
    pub cu_window_caps_pay: bool,
    /// Where pen_sens is charged (spec: wherever a tracked target k* exists).
    pub pen_sens_scope: PenSensScope,
    /// With `pen_sens_scope = "near_service"`: how far beyond d_th of k* the sensing penalty
    /// is still charged, in metres (one step at V_max is 30 m: the step before an arrival).
    pub pen_sens_margin_m: f64,
    /// What a target's visit bonus ρ pays for (spec: `margin`, ρ = clip(½Γ/ε, 0, 1)).
    pub sensing_visit: SensingVisit,
    /// With `ee_form = "bits_minus_energy"`: an extra price, in bit/J, on the sensing power
    /// spent where no service can happen (no tracked target k*, or k* beyond d_th +
    /// `pen_sens_margin_m`); 0 (the spec) prices it like all other power, at η*.
    pub idle_sensing_price_bit_per_j: f64,
    /// With `ee_form = "bits_minus_energy"`: a price on time, in bit/s, charged every step
    /// (μ in Σ R − η*·P − μ); 0 (the spec) charges time only through the power it takes.
    /// EE can be bought with time, so a measure of EE at a step count (issue 13's margin over
    /// the planner frontier) trades the two at the frontier's slope.
    pub ee_time_price_bps: f64,
}

/// What a target's visit bonus ρ pays for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensingVisit {
    /// Spec §3.7: ρ = clip(½Γ/ε, 0, 1), full only at twice the required accuracy (ε ≤ Γ/2),
    /// so a service pays λ_visit/2 more for doubling the sensing power at that instant.
    #[default]
    Margin,
    /// ρ = 1 for a target served (ε ≤ Γ while tracked within d_th): the requirement is what
    /// the mission asks for, and power beyond it only lowers the mission's EE.
    Requirement,
}

/// Where the sensing penalty pen_sens is charged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PenSensScope {
    /// Spec §3.8: on every step with a tracked target k*, however far it is.
    #[default]
    Everywhere,
    /// Only while k* is within d_th + `pen_sens_margin_m` (3-D): where a service can happen.
    /// Measured on `efficient_ranked`'s actors (`onboard --example ee_breakdown`): the spec's
    /// penalty pays the actor for sensing 1 W on the approach to a target, where ε falls
    /// with more power long before any service (L_sens = 2 decades saturate only beyond
    /// ≈ 180 m at 1 W), so its own sensing split earned more return than the planner's
    /// just-enough-within-d_th one and cost 0.02–0.04 Mbit/J.
    NearService,
}

/// How R_spd reads the horizontal speed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedForm {
    /// Spec §3.8: R_spd = 1 − |‖v_xy‖ − V_eco| / V_max; hovering costs as much as flying
    /// V_eco too fast.
    #[default]
    Symmetric,
    /// R_spd = 1 − max(0, ‖v_xy‖ − V_eco) / V_max: only speed above V_eco costs. Slower
    /// flight and hover are priced by the energy they use (with `bits_minus_energy`) and
    /// by the steps they take, not by this term.
    OverOnly,
    /// The spec's symmetric term, except within a served CU's open service window
    /// (`reward.cu_window_bit`: within d_th of it, window not used up), where R_spd = 1:
    /// the term prices transit, and a hover that serves is not transit.
    SymmetricOutsideWindows,
}

/// How the per-step EE term enters the reward total.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EeForm {
    /// Spec §3.8: λ_EE · (η̂ − ee_baseline), η̂ = clip(Σ R_m / P_total / η_ref, 0, 1).
    #[default]
    Normalised,
    /// λ_EE · (Σ R_m − η* · P_total) / ee_bits_scale: the mission's bits minus the priced
    /// energy, summed over the steps (Dinkelbach's linearisation of a ratio objective).
    /// The mission EE is bits / energy, a ratio of sums, so what raises it is any step
    /// whose own ratio beats η*; η̂ (a per-step ratio, clipped and averaged) moves by a
    /// tenth of a unit for the full power split and is blind to the energy of speed.
    BitsMinusEnergy,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            lambda_nav: 2.0,
            lambda_visit: 150.0,
            lambda_ee: 20.0,
            lambda_spd: 50.0,
            r_done: 500.0,
            lambda_term: 300.0,
            zeta_bnd: 300.0,
            zeta_unv: 80.0,
            l_sens: 2.0,
            eta_ref_bit_per_j: 2.0e6,
            spd_baseline: 0.0,
            ee_baseline: 0.0,
            ee_form: EeForm::Normalised,
            ee_price_bit_per_j: 0.9e6,
            ee_bits_scale_bps: 1.0e8,
            spd_form: SpeedForm::Symmetric,
            cu_window_bit: 0.0,
            cu_window_caps_pay: true,
            pen_sens_scope: PenSensScope::Everywhere,
            pen_sens_margin_m: 30.0,
            sensing_visit: SensingVisit::Margin,
            idle_sensing_price_bit_per_j: 0.0,
            ee_time_price_bps: 0.0,
        }
    }
}

/// Scenario generation (spec §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Nodes are drawn in [margin, D − margin]².
    pub node_margin_m: f64,
    /// **[choice]** every pair of nodes at least this far apart horizontally.
    pub min_node_separation_m: f64,
    /// **[choice]** every node at least this far from the start's horizontal position.
    pub min_start_distance_m: f64,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            node_margin_m: 50.0,
            min_node_separation_m: 100.0,
            min_start_distance_m: 100.0,
        }
    }
}

/// Task-level settings that are not curriculum values (spec §2: "E_max enforcement on/off
/// and s_sens").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskDefaults {
    /// E_max, energy budget (265 W × 800 s).
    pub e_max_j: f64,
    /// End the episode with `energy` once E_max is exceeded. The paper enforces it only in
    /// its energy-budget sweep; the spec's trace example has it off.
    pub enforce_energy: bool,
    /// s_sens: multiplies the echo SNR (the paper's ζ_sens sweep).
    pub sensing_scale: f64,
}

impl Default for TaskDefaults {
    fn default() -> Self {
        Self {
            e_max_j: 212_000.0,
            enforce_energy: false,
            sensing_scale: 1.0,
        }
    }
}

/// The whole world model's constants. `WorldConfig::default()` is the `paper` preset.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    pub area: AreaConfig,
    pub kinematics: KinematicsConfig,
    pub power: PowerConfig,
    pub channel: ChannelConfig,
    pub sensing: SensingConfig,
    pub reward: RewardConfig,
    pub scenario: ScenarioConfig,
    pub task: TaskDefaults,
    pub observation: ObservationMode,
    /// Which unserved node the tracked-node observations (and, under `tour`, the nav term)
    /// refer to.
    pub tracked_order: TrackedOrder,
}

/// Which unserved node is "tracked": the one slots 12–14 of the tracked observation modes
/// describe and the tracked frame is aligned with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackedOrder {
    /// The unserved node nearest in 3-D (the nav term's node in spec §3.8): a greedy
    /// visiting order, 106.6 steps a mission for the planner that follows it against 83.5 on
    /// the shortest of the 720 orders.
    #[default]
    Nearest,
    /// The first node of the shortest horizontal path from the UAV's position through every
    /// unserved node (all orders of the remaining nodes), and the nav term pays progress
    /// towards that node instead of the nearest. A pure function of the state: while the UAV
    /// flies straight at that node the same path stays the shortest (its length falls by
    /// the distance flown; no other path's can fall faster), so the tracked node does not
    /// flicker.
    Tour,
    /// [`TrackedOrder::Tour`], except that while the UAV is within d_th of a served CU whose
    /// service window (`reward.cu_window_bit`) is not used up, that CU is tracked (the nearest
    /// such CU if several): the frame points at it, slot 14 reads 0.5, and the nav term pays
    /// closing on it and charges leaving it. A pure function of the state too (the window's
    /// use is state); needs `reward.cu_window_bit` > 0.
    TourHoldingWindows,
}

impl WorldConfig {
    /// Parse a TOML document (missing keys take the paper's values) and validate it.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: WorldConfig =
            toml::from_str(text).map_err(|e| ConfigError::Toml(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("world config always serialises")
    }

    /// κ = (P_full − P_hover) / V_max³ (paper, below eq. (pfly)).
    pub fn kappa(&self) -> f64 {
        (self.power.p_full_w - self.power.p_hover_w) / self.kinematics.v_max_mps.powi(3)
    }

    /// V_eco = (P_hover / (2κ))^(1/3) (paper eq. (veco)).
    pub fn v_eco_mps(&self) -> f64 {
        (self.power.p_hover_w / (2.0 * self.kappa())).cbrt()
    }

    /// λ = c / f_c.
    pub fn wavelength_m(&self) -> f64 {
        self.channel.speed_of_light_mps / self.channel.carrier_hz
    }

    /// P_total at V_max in level flight (paper: "≈ 265 W").
    pub fn p_total_at_v_max_w(&self) -> f64 {
        self.power.p_full_w + self.power.p_max_w + self.power.p_elec_w
    }

    /// Reject values that cannot describe a world; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let a = &self.area;
        positive("area.side_m", a.side_m)?;
        positive("area.altitude_min_m", a.altitude_min_m)?;
        positive("area.altitude_max_m", a.altitude_max_m)?;
        if a.altitude_min_m >= a.altitude_max_m {
            return Err(invalid(
                "area.altitude_min_m",
                format!(
                    "H_min ({}) must be below H_max ({})",
                    a.altitude_min_m, a.altitude_max_m
                ),
            ));
        }
        if !a.start_m.iter().all(|v| v.is_finite())
            || !(0.0..=a.side_m).contains(&a.start_m[0])
            || !(0.0..=a.side_m).contains(&a.start_m[1])
            || !(a.altitude_min_m..=a.altitude_max_m).contains(&a.start_m[2])
        {
            return Err(invalid(
                "area.start_m",
                format!("start {:?} must lie in [0, D]² × [H_min, H_max]", a.start_m),
            ));
        }
        let k = &self.kinematics;
        positive("kinematics.v_max_mps", k.v_max_mps)?;
        positive("kinematics.v_z_max_mps", k.v_z_max_mps)?;
        positive("kinematics.a_max_mps2", k.a_max_mps2)?;
        positive("kinematics.dt_s", k.dt_s)?;
        if k.n_max == 0 {
            return Err(invalid("kinematics.n_max", "must be at least 1"));
        }
        let p = &self.power;
        non_negative("power.p_hover_w", p.p_hover_w)?;
        positive("power.p_full_w", p.p_full_w)?;
        if p.p_full_w <= p.p_hover_w {
            return Err(invalid(
                "power.p_full_w",
                format!(
                    "P_full ({}) must exceed P_hover ({}) so that κ > 0",
                    p.p_full_w, p.p_hover_w
                ),
            ));
        }
        non_negative("power.kappa_z_w_per_mps", p.kappa_z_w_per_mps)?;
        positive("power.p_max_w", p.p_max_w)?;
        non_negative("power.p_elec_w", p.p_elec_w)?;
        non_negative("power.beta_softmax_sharpness", p.beta_softmax_sharpness)?;
        positive("power.sensing_split_decades", p.sensing_split_decades)?;
        let c = &self.channel;
        positive("channel.bandwidth_hz", c.bandwidth_hz)?;
        positive("channel.noise_w", c.noise_w)?;
        positive("channel.carrier_hz", c.carrier_hz)?;
        positive("channel.speed_of_light_mps", c.speed_of_light_mps)?;
        positive("channel.los_alpha", c.los_alpha)?;
        positive("channel.los_beta", c.los_beta)?;
        non_negative("channel.eta_los_db", c.eta_los_db)?;
        non_negative("channel.eta_nlos_db", c.eta_nlos_db)?;
        let s = &self.sensing;
        positive("sensing.gain_tx", s.gain_tx)?;
        positive("sensing.gain_rx", s.gain_rx)?;
        positive("sensing.rcs_m2", s.rcs_m2)?;
        positive("sensing.radar_noise_w", s.radar_noise_w)?;
        positive("sensing.error_scale", s.error_scale)?;
        let r = &self.reward;
        for (field, v) in [
            ("reward.lambda_nav", r.lambda_nav),
            ("reward.lambda_visit", r.lambda_visit),
            ("reward.lambda_ee", r.lambda_ee),
            ("reward.lambda_spd", r.lambda_spd),
            ("reward.r_done", r.r_done),
            ("reward.lambda_term", r.lambda_term),
            ("reward.zeta_bnd", r.zeta_bnd),
            ("reward.zeta_unv", r.zeta_unv),
        ] {
            non_negative(field, v)?;
        }
        positive("reward.l_sens", r.l_sens)?;
        non_negative("reward.spd_baseline", r.spd_baseline)?;
        non_negative("reward.ee_baseline", r.ee_baseline)?;
        positive("reward.eta_ref_bit_per_j", r.eta_ref_bit_per_j)?;
        non_negative("reward.ee_price_bit_per_j", r.ee_price_bit_per_j)?;
        positive("reward.ee_bits_scale_bps", r.ee_bits_scale_bps)?;
        non_negative("reward.cu_window_bit", r.cu_window_bit)?;
        non_negative("reward.pen_sens_margin_m", r.pen_sens_margin_m)?;
        non_negative(
            "reward.idle_sensing_price_bit_per_j",
            r.idle_sensing_price_bit_per_j,
        )?;
        if r.idle_sensing_price_bit_per_j > 0.0 && r.ee_form != EeForm::BitsMinusEnergy {
            return Err(invalid(
                "reward.idle_sensing_price_bit_per_j",
                "prices power inside the `bits_minus_energy` EE term, so it needs \
                 reward.ee_form = \"bits_minus_energy\"",
            ));
        }
        non_negative("reward.ee_time_price_bps", r.ee_time_price_bps)?;
        if r.ee_time_price_bps > 0.0 && r.ee_form != EeForm::BitsMinusEnergy {
            return Err(invalid(
                "reward.ee_time_price_bps",
                "prices time inside the `bits_minus_energy` EE term, so it needs \
                 reward.ee_form = \"bits_minus_energy\"",
            ));
        }
        if !r.cu_window_caps_pay && r.cu_window_bit <= 0.0 {
            return Err(invalid(
                "reward.cu_window_caps_pay",
                "`false` lifts a service window's cap on pay, so it needs a window \
                 (reward.cu_window_bit > 0); without one every bit is paid already",
            ));
        }
        if self.tracked_order == TrackedOrder::TourHoldingWindows && r.cu_window_bit <= 0.0 {
            return Err(invalid(
                "tracked_order",
                "`tour_holding_windows` holds a served CU while its service window is open, \
                 so it needs reward.cu_window_bit > 0",
            ));
        }
        let sc = &self.scenario;
        non_negative("scenario.node_margin_m", sc.node_margin_m)?;
        non_negative("scenario.min_node_separation_m", sc.min_node_separation_m)?;
        non_negative("scenario.min_start_distance_m", sc.min_start_distance_m)?;
        if 2.0 * sc.node_margin_m >= a.side_m {
            return Err(invalid(
                "scenario.node_margin_m",
                format!(
                    "margin {} leaves no room in an area of side {}",
                    sc.node_margin_m, a.side_m
                ),
            ));
        }
        // Rough packing bound: six discs of radius sep/2 must fit in the node square.
        let free = a.side_m - 2.0 * sc.node_margin_m;
        if sc.min_node_separation_m > free * 0.5 {
            return Err(invalid(
                "scenario.min_node_separation_m",
                format!(
                    "{} m cannot separate {NUM_NODES} nodes in a {free} m square",
                    sc.min_node_separation_m
                ),
            ));
        }
        let t = &self.task;
        positive("task.e_max_j", t.e_max_j)?;
        non_negative("task.sensing_scale", t.sensing_scale)?;
        Ok(())
    }
}

/// The per-episode task: curriculum values plus energy enforcement and s_sens (spec §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Task {
    /// R_min in bit/s.
    pub r_min_bps: f64,
    /// Γ, sensing threshold on ε.
    pub gamma_sens: f64,
    /// d_th, service radius (3-D distance).
    pub d_th_m: f64,
    /// w_pen, penalty weight.
    pub w_pen: f64,
    pub enforce_energy: bool,
    pub e_max_j: f64,
    /// s_sens.
    pub sensing_scale: f64,
}

impl Default for Task {
    /// The final curriculum values (c = 1) with the paper's task defaults.
    fn default() -> Self {
        Self::final_for(&WorldConfig::default())
    }
}

impl Task {
    /// Final curriculum values (c = 1), used by evaluation unless a sweep says otherwise.
    pub fn final_for(cfg: &WorldConfig) -> Self {
        let cur = crate::curriculum::CurriculumConfig::default();
        cur.task_at_progress(1.0, &cfg.task)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("task.r_min_bps", self.r_min_bps)?;
        positive("task.gamma_sens", self.gamma_sens)?;
        positive("task.d_th_m", self.d_th_m)?;
        non_negative("task.w_pen", self.w_pen)?;
        positive("task.e_max_j", self.e_max_j)?;
        non_negative("task.sensing_scale", self.sensing_scale)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_closed_forms() {
        let cfg = WorldConfig::default();
        // κ = (250 − 80) / 40³ = 170 / 64000 = 0.00265625
        assert!((cfg.kappa() - 0.002_656_25).abs() < 1e-15);
        // V_eco = (80 / (2 · 0.00265625))^(1/3) = 15058.82^(1/3) = 24.694 m/s
        assert!(
            (cfg.v_eco_mps() - 24.694).abs() < 5e-4,
            "{}",
            cfg.v_eco_mps()
        );
        // P_total at V_max = 80 + κ·40³ + 5 + 10 = 265 W
        let p = cfg.power.p_hover_w + cfg.kappa() * 40f64.powi(3) + 5.0 + 10.0;
        assert!((p - 265.0).abs() < 1e-9);
        assert!((cfg.p_total_at_v_max_w() - 265.0).abs() < 1e-12);
        // E_max = 265 W × 800 s = 212 kJ
        assert!(
            (cfg.p_total_at_v_max_w() * f64::from(cfg.kinematics.n_max) - cfg.task.e_max_j).abs()
                < 1e-9
        );
        assert_eq!(cfg.task.e_max_j, 212_000.0);
        assert!((cfg.wavelength_m() - 0.15).abs() < 1e-15);
    }

    #[test]
    fn toml_roundtrip_and_unknown_fields() {
        let cfg = WorldConfig::default();
        let text = cfg.to_toml_string();
        assert_eq!(WorldConfig::from_toml_str(&text).unwrap(), cfg);
        let err = WorldConfig::from_toml_str("[area]\nsidee_m = 3.0\n").unwrap_err();
        assert!(err.to_string().contains("sidee_m"), "{err}");
        let partial = WorldConfig::from_toml_str("[kinematics]\na_max_mps2 = 3.0\n").unwrap();
        assert_eq!(partial.kinematics.a_max_mps2, 3.0);
        assert_eq!(partial.kinematics.v_max_mps, 40.0);
    }

    #[test]
    fn every_preset_round_trips_through_toml_and_the_new_forms_parse() {
        for p in Preset::ALL {
            let w = p.world();
            assert_eq!(
                WorldConfig::from_toml_str(&w.to_toml_string()).unwrap(),
                w,
                "{p:?}"
            );
            assert_eq!(Preset::parse(p.name()).unwrap(), p);
            w.validate().unwrap();
        }
        let w = WorldConfig::from_toml_str(
            "[reward]\nee_form = \"bits_minus_energy\"\n[power]\nsensing_split = \"logarithmic\"\n",
        )
        .unwrap();
        assert_eq!(w.reward.ee_form, EeForm::BitsMinusEnergy);
        assert_eq!(w.power.sensing_split, SensingSplit::Logarithmic);
        let err = WorldConfig::from_toml_str("[reward]\nee_form = \"ratio\"\n").unwrap_err();
        assert!(err.to_string().contains("ratio"), "{err}");
        let mut bad = WorldConfig::default();
        bad.power.sensing_split_decades = 0.0;
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("sensing_split_decades")
        );
    }

    #[test]
    fn validate_names_the_field() {
        let mut cfg = WorldConfig::default();
        cfg.area.altitude_min_m = 150.0;
        let err = cfg.validate().unwrap_err();
        assert!(err.to_string().contains("area.altitude_min_m"), "{err}");

        let mut cfg = WorldConfig::default();
        cfg.power.p_max_w = -1.0;
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("power.p_max_w")
        );

        let mut cfg = WorldConfig::default();
        cfg.kinematics.n_max = 0;
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("kinematics.n_max")
        );

        let mut cfg = WorldConfig::default();
        cfg.channel.bandwidth_hz = f64::NAN;
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("channel.bandwidth_hz")
        );

        let mut cfg = WorldConfig::default();
        cfg.area.start_m = [500.0, 500.0, 10.0];
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("area.start_m")
        );

        // The time price lives in the `bits_minus_energy` term: the spec's form refuses it,
        // and it must be a price (≥ 0).
        let mut cfg = WorldConfig::default();
        cfg.reward.ee_time_price_bps = 6.0e7;
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.contains("reward.ee_time_price_bps") && err.contains("bits_minus_energy"),
            "{err}"
        );
        let mut cfg = Preset::EfficientTimePriced.world();
        cfg.reward.ee_time_price_bps = -1.0;
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("reward.ee_time_price_bps")
        );

        let task = Task {
            d_th_m: 0.0,
            ..Task::default()
        };
        assert!(
            task.validate()
                .unwrap_err()
                .to_string()
                .contains("task.d_th_m")
        );
    }

    #[test]
    fn names_parse() {
        assert_eq!(Preset::parse("paper").unwrap(), Preset::Paper);
        assert!(matches!(
            Preset::parse("papr"),
            Err(ConfigError::UnknownPreset(_))
        ));
        for a in Ablation::ALL {
            assert_eq!(Ablation::parse(a.name()).unwrap(), a);
        }
        assert!(Ablation::parse("no_speed").is_err());
        assert_eq!(
            Interference::parse("broadcast").unwrap(),
            Interference::Broadcast
        );
    }
}
