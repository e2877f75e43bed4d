//! Where a wire struct deliberately differs from the world model's (`shared`), the mapping
//! lives here, once, for both processes.
//!
//! The world model's enums need none: they travel as they are (see [`crate::messages`]).
//! The structs that differ do so for the wire's sake: [`RewardParts`] in f32 (a transition
//! is sent every control step), [`Curriculum`] as the part of `shared::Task` the curriculum moves, and
//! [`EpisodeSummary`] with what only the link knows (ids, policy versions, stream counters).

use shared::Task;
use shared::metrics::EpisodeReport;

use crate::{Curriculum, EpisodeSummary, PolicyVersions, RewardParts, StreamCounters, TaskConfig};

impl From<&shared::RewardParts> for RewardParts {
    fn from(r: &shared::RewardParts) -> Self {
        RewardParts {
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
}

impl From<&Task> for Curriculum {
    fn from(t: &Task) -> Self {
        Curriculum {
            r_min_bps: t.r_min_bps,
            gamma_sens: t.gamma_sens,
            d_th_m: t.d_th_m,
            w_pen: t.w_pen,
        }
    }
}

impl TaskConfig {
    /// The world task this configuration asks for.
    pub fn world_task(&self) -> Task {
        Task {
            r_min_bps: self.curriculum.r_min_bps,
            gamma_sens: self.curriculum.gamma_sens,
            d_th_m: self.curriculum.d_th_m,
            w_pen: self.curriculum.w_pen,
            enforce_energy: self.enforce_energy,
            e_max_j: self.e_max_j,
            sensing_scale: self.sensing_scale,
        }
    }
}

/// Who flew an episode, under what, and the sender's stream at its end: what an
/// [`EpisodeSummary`] carries beyond the world model's [`EpisodeReport`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SummaryContext<'a> {
    /// Actor that flew it.
    pub actor_id: u32,
    /// Episode id.
    pub episode_id: u64,
    /// Task the episode ran under.
    pub task_id: u64,
    /// Policy versions used.
    pub policy_versions: PolicyVersions,
    /// The task's world settings.
    pub task: &'a Task,
    /// The sender's transition stream when the summary is sent.
    pub stream: StreamCounters,
}

impl EpisodeSummary {
    /// An episode report as a wire summary.
    pub fn from_report(r: &EpisodeReport, cx: SummaryContext<'_>) -> Self {
        EpisodeSummary {
            episode_id: cx.episode_id,
            actor_id: cx.actor_id,
            task_id: cx.task_id,
            policy_versions: cx.policy_versions,
            outcome: r.outcome,
            steps: r.steps,
            served: r.served as u8,
            served_mask: r.served_mask,
            bits: r.bits,
            energy_j: r.energy_j,
            ee_mbit_per_j: r.ee_mbit_per_j,
            mean_speed_mps: r.mean_speed_mps,
            episode_return: r.episode_return,
            speeds_mps: r.speeds_mps.iter().map(|&v| v as f32).collect(),
            arrivals: r.arrivals.clone(),
            curriculum: Curriculum::from(cx.task),
            stream: cx.stream,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distinct values in every field, so a swap of two fields cannot pass.
    #[test]
    fn reward_parts_map_field_by_field() {
        let r = shared::RewardParts {
            nav: 1.0,
            visit: 2.0,
            ee: 3.0,
            spd: 4.0,
            pen_rate: 5.0,
            pen_sens: 6.0,
            term: 7.0,
            total: 8.0,
        };
        let w = RewardParts::from(&r);
        assert_eq!(
            [
                w.nav, w.visit, w.ee, w.spd, w.pen_rate, w.pen_sens, w.term, w.total
            ],
            [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
        );
    }

    #[test]
    fn task_round_trips_through_a_task_config() {
        let task = Task {
            r_min_bps: 1.0,
            gamma_sens: 2.0,
            d_th_m: 3.0,
            w_pen: 4.0,
            enforce_energy: true,
            e_max_j: 5.0,
            sensing_scale: 6.0,
        };
        let mut tc = crate::samples::task();
        tc.curriculum = Curriculum::from(&task);
        tc.enforce_energy = task.enforce_energy;
        tc.e_max_j = task.e_max_j;
        tc.sensing_scale = task.sensing_scale;
        assert_eq!(tc.world_task(), task);
    }
}
