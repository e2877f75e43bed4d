//! Conversions between the world model's types (`shared`) and the wire types (`proto`).
//! `proto` mirrors `shared` without depending on it; this is the one place that maps them
//! (the server uses it too).

use crate::actor_loop::{Exploration, StepRecord};
use crate::policy::HeadKind;
use crate::weight_slot::ActorUpdate;
use shared::metrics::EpisodeReport;
use shared::{Ablation, Interference, Outcome, Preset, RewardParts, Task};

pub fn outcome_to_wire(o: Outcome) -> proto::Outcome {
    match o {
        Outcome::Running => proto::Outcome::Running,
        Outcome::Success => proto::Outcome::Success,
        Outcome::OutOfArea => proto::Outcome::OutOfArea,
        Outcome::Energy => proto::Outcome::Energy,
        Outcome::Timeout => proto::Outcome::Timeout,
    }
}

pub fn outcome_from_wire(o: proto::Outcome) -> Outcome {
    match o {
        proto::Outcome::Running => Outcome::Running,
        proto::Outcome::Success => Outcome::Success,
        proto::Outcome::OutOfArea => Outcome::OutOfArea,
        proto::Outcome::Energy => Outcome::Energy,
        proto::Outcome::Timeout => Outcome::Timeout,
    }
}

pub fn preset_from_wire(p: proto::Preset) -> Preset {
    match p {
        proto::Preset::Paper => Preset::Paper,
        proto::Preset::Finish => Preset::Finish,
        proto::Preset::FinishTracked => Preset::FinishTracked,
        proto::Preset::Efficient => Preset::Efficient,
        proto::Preset::EfficientRadio => Preset::EfficientRadio,
        proto::Preset::Guided => Preset::Guided,
    }
}

pub fn preset_to_wire(p: Preset) -> proto::Preset {
    match p {
        Preset::Paper => proto::Preset::Paper,
        Preset::Finish => proto::Preset::Finish,
        Preset::FinishTracked => proto::Preset::FinishTracked,
        Preset::Efficient => proto::Preset::Efficient,
        Preset::EfficientRadio => proto::Preset::EfficientRadio,
        Preset::Guided => proto::Preset::Guided,
    }
}

pub fn ablation_from_wire(a: proto::Ablation) -> Ablation {
    match a {
        proto::Ablation::None => Ablation::None,
        proto::Ablation::NoNav => Ablation::NoNav,
        proto::Ablation::NoRate => Ablation::NoRate,
        proto::Ablation::NoSens => Ablation::NoSens,
        proto::Ablation::NoEe => Ablation::NoEe,
    }
}

pub fn ablation_to_wire(a: Ablation) -> proto::Ablation {
    match a {
        Ablation::None => proto::Ablation::None,
        Ablation::NoNav => proto::Ablation::NoNav,
        Ablation::NoRate => proto::Ablation::NoRate,
        Ablation::NoSens => proto::Ablation::NoSens,
        Ablation::NoEe => proto::Ablation::NoEe,
    }
}

pub fn interference_from_wire(i: proto::Interference) -> Interference {
    match i {
        proto::Interference::Paper => Interference::Paper,
        proto::Interference::Broadcast => Interference::Broadcast,
    }
}

pub fn interference_to_wire(i: Interference) -> proto::Interference {
    match i {
        Interference::Paper => proto::Interference::Paper,
        Interference::Broadcast => proto::Interference::Broadcast,
    }
}

pub fn exploration_from_wire(e: proto::ExplorationMode) -> Exploration {
    match e {
        proto::ExplorationMode::Stochastic => Exploration::Stochastic,
        proto::ExplorationMode::MeanPlusNoise { sigma } => Exploration::MeanPlusNoise { sigma },
        proto::ExplorationMode::Mean => Exploration::Mean,
        proto::ExplorationMode::Uniform => Exploration::Uniform,
    }
}

pub fn exploration_to_wire(e: Exploration) -> proto::ExplorationMode {
    match e {
        Exploration::Stochastic => proto::ExplorationMode::Stochastic,
        Exploration::MeanPlusNoise { sigma } => proto::ExplorationMode::MeanPlusNoise { sigma },
        Exploration::Mean => proto::ExplorationMode::Mean,
        Exploration::Uniform => proto::ExplorationMode::Uniform,
    }
}

/// The world task a `TaskConfig` asks for.
pub fn task_from_wire(t: &proto::TaskConfig) -> Task {
    Task {
        r_min_bps: t.curriculum.r_min_bps,
        gamma_sens: t.curriculum.gamma_sens,
        d_th_m: t.curriculum.d_th_m,
        w_pen: t.curriculum.w_pen,
        enforce_energy: t.enforce_energy,
        e_max_j: t.e_max_j,
        sensing_scale: t.sensing_scale,
    }
}

pub fn curriculum_to_wire(t: &Task) -> proto::Curriculum {
    proto::Curriculum {
        r_min_bps: t.r_min_bps,
        gamma_sens: t.gamma_sens,
        d_th_m: t.d_th_m,
        w_pen: t.w_pen,
    }
}

pub fn reward_to_wire(r: &RewardParts) -> proto::RewardParts {
    proto::RewardParts {
        nav: r.nav as f32,
        visit: r.visit as f32,
        ee: r.ee as f32,
        spd: r.spd as f32,
        pen_rate: r.pen_rate as f32,
        pen_sens: r.pen_sens as f32,
        term: r.term as f32,
        total: r.total as f32,
    }
}

/// A control step as a wire transition. `step` on the wire is the index of the
/// observation (0 at reset), i.e. the record's step − 1.
pub fn transition_to_wire(
    rec: &StepRecord,
    actor_id: u32,
    episode_id: u64,
    policy_version: u64,
    stochastic: bool,
    truncated: bool,
) -> proto::Transition {
    proto::Transition {
        actor_id,
        episode_id,
        step: rec.step.saturating_sub(1),
        policy_version,
        obs: rec.obs,
        action: rec.action,
        log_prob: stochastic.then_some(rec.log_prob),
        reward: reward_to_wire(&rec.reward),
        next_obs: rec.next_obs,
        terminated: rec.terminated,
        truncated,
        outcome: outcome_to_wire(rec.outcome),
    }
}

/// An episode report as a wire summary.
pub fn summary_to_wire(
    r: &EpisodeReport,
    actor_id: u32,
    episode_id: u64,
    task_id: u64,
    versions: proto::PolicyVersions,
    task: &Task,
    stream: proto::StreamCounters,
) -> proto::EpisodeSummary {
    proto::EpisodeSummary {
        episode_id,
        actor_id,
        task_id,
        policy_versions: versions,
        outcome: outcome_to_wire(r.outcome),
        steps: r.steps,
        served: r.served as u8,
        served_mask: r.served_mask,
        bits: r.bits,
        energy_j: r.energy_j,
        ee_mbit_per_j: r.ee_mbit_per_j,
        mean_speed_mps: r.mean_speed_mps,
        episode_return: r.episode_return,
        speeds_mps: r.speeds_mps.iter().map(|&v| v as f32).collect(),
        arrivals: r
            .arrivals
            .iter()
            .map(|a| proto::Arrival {
                node: a.node,
                value: a.value,
                met: a.met,
                step: a.step,
            })
            .collect(),
        curriculum: curriculum_to_wire(task),
        stream,
    }
}

/// The weight-slot update of a verified wire message.
pub fn update_from_wire(w: &proto::ActorWeights) -> ActorUpdate<'_> {
    let head = match w.arch.head {
        proto::HeadKind::SquashedGaussian => HeadKind::SquashedGaussian,
        proto::HeadKind::Deterministic => HeadKind::Deterministic,
    };
    // proto verified the checksum already; checking it once more here costs ~30 µs off the
    // control thread and guards against a transport that did not.
    ActorUpdate::Parts {
        layer_sizes: &w.arch.layer_sizes,
        head,
        params: &w.params,
        version: w.version,
        crc32: Some(w.checksum),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_round_trip() {
        for o in Outcome::ALL {
            assert_eq!(outcome_from_wire(outcome_to_wire(o)), o);
        }
        for a in Ablation::ALL {
            assert_eq!(ablation_from_wire(ablation_to_wire(a)), a);
        }
        for i in [Interference::Paper, Interference::Broadcast] {
            assert_eq!(interference_from_wire(interference_to_wire(i)), i);
        }
        for e in [
            Exploration::Stochastic,
            Exploration::Mean,
            Exploration::Uniform,
            Exploration::MeanPlusNoise { sigma: 0.2 },
        ] {
            assert_eq!(exploration_from_wire(exploration_to_wire(e)), e);
        }
        assert_eq!(
            preset_from_wire(preset_to_wire(Preset::Paper)),
            Preset::Paper
        );
    }
}
