//! Choosing the actor honestly: during training the current actor flies the validation
//! scenario set ([`ScenarioSet::Validation`], disjoint from the test set) with its mean
//! action under the final curriculum values and full episodes, exactly as `onboard fly`
//! judges the exported actor on the test set. The run keeps the best validated actor
//! (TD7's checkpoint idea: fly the best evaluated policy, not the last, against the
//! oscillation of off-policy learners) and the test set stays untouched until the end.
//!
//! All scenarios step in lockstep so that the actor runs as one batched forward per step.

use shared::{
    Ablation, Action, EpisodeMetrics, EvalSummary, Observation, Scenario, ScenarioSet, Task,
    UavIsacEnv, WorldConfig,
};
use tch::{Device, Kind, Tensor};

use crate::frontier::{FrontierPoint, PLANNER_HOVER_STEPS, PlanePoint, frontier_ee};
use crate::learner::ActorParams;

/// Why a validation run could not fly.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// The world refused the configuration or a step.
    #[error("world model: {0}")]
    World(String),
    /// The parameters do not form the `[22, U, U, 14]` actor.
    #[error("actor parameters: {0}")]
    Params(String),
}

/// The actor's layers as tensors: per layer the transposed weight `[in, out]` and bias.
pub(crate) struct BatchedActor {
    layers: Vec<(Tensor, Tensor)>,
}

impl BatchedActor {
    pub(crate) fn new(p: &ActorParams) -> Result<Self, ValidationError> {
        let sizes = &p.layer_sizes;
        let mut layers = Vec::new();
        let mut at = 0usize;
        for w in sizes.windows(2) {
            let (i, o) = (w[0] as usize, w[1] as usize);
            let end = at + i * o + o;
            if end > p.params.len() {
                return Err(ValidationError::Params(format!(
                    "{} values for layer sizes {sizes:?}",
                    p.params.len()
                )));
            }
            let weight = Tensor::from_slice(&p.params[at..at + i * o])
                .view([o as i64, i as i64])
                .tr()
                .contiguous();
            let bias = Tensor::from_slice(&p.params[at + i * o..end]);
            layers.push((weight, bias));
            at = end;
        }
        if at != p.params.len() || sizes.first() != Some(&(shared::OBS_DIM as u32)) {
            return Err(ValidationError::Params(format!(
                "{} values do not match layer sizes {sizes:?}",
                p.params.len()
            )));
        }
        let want = p.head.out_dim() as u32;
        if sizes.last() != Some(&want) {
            return Err(ValidationError::Params(format!(
                "head of {:?} outputs, want {want} for a {} head",
                sizes.last(),
                p.head.as_str()
            )));
        }
        Ok(Self { layers })
    }

    /// `tanh(μ(s))` for a batch of observations `[B, 22]` → `[B, 7]`.
    pub(crate) fn mean_action(&self, obs: &[f32], batch: usize) -> Vec<f32> {
        tch::no_grad(|| {
            let mut x = Tensor::from_slice(obs).view([batch as i64, shared::OBS_DIM as i64]);
            let last = self.layers.len() - 1;
            for (k, (w, b)) in self.layers.iter().enumerate() {
                x = b.addmm(&x, w);
                if k < last {
                    x = x.relu();
                }
            }
            let mean = x.narrow(1, 0, shared::ACT_DIM as i64).tanh().contiguous();
            Vec::<f32>::try_from(&mean.view([-1]).to_kind(Kind::Float).to_device(Device::Cpu))
                .expect("a float tensor converts")
        })
    }
}

/// Flies the first `scenarios` validation scenarios with the mean action of `params` in
/// `world` (its task defaults apply), final curriculum values, full episodes.
pub fn evaluate(
    params: &ActorParams,
    world: &WorldConfig,
    ablation: Ablation,
    scenarios: usize,
) -> Result<EvalSummary, ValidationError> {
    let actor = BatchedActor::new(params)?;
    let mut flat = Vec::with_capacity(scenarios * shared::OBS_DIM);
    fly(world, ablation, scenarios, |flying| {
        flat.clear();
        for (_, obs) in flying {
            flat.extend_from_slice(*obs);
        }
        let a = actor.mean_action(&flat, flying.len());
        (0..flying.len())
            .map(|k| std::array::from_fn(|d| f64::from(a[k * shared::ACT_DIM + d])))
            .collect()
    })
}

/// The project's mission planner ([`shared::planner::MissionPlanner`], no hover: the
/// frontier's fastest point) on the same scenarios: the level a learned actor must beat,
/// drawn beside its curves.
pub fn evaluate_planner(
    world: &WorldConfig,
    ablation: Ablation,
    scenarios: usize,
    hover_steps: u32,
) -> Result<EvalSummary, ValidationError> {
    shared::planner::fly_planner(
        world,
        ablation,
        ScenarioSet::Validation,
        scenarios as u64,
        hover_steps,
    )
    .map_err(|e| ValidationError::World(e.to_string()))
}

/// Steps every validation episode in lockstep; `policy` maps the flying episodes (world and
/// observation) to their actions, in order.
fn fly(
    world: &WorldConfig,
    ablation: Ablation,
    scenarios: usize,
    mut policy: impl FnMut(&[(&UavIsacEnv, &Observation)]) -> Vec<Action>,
) -> Result<EvalSummary, ValidationError> {
    let world_err = |e: &dyn std::fmt::Display| ValidationError::World(e.to_string());
    let task = Task::final_for(world);
    let mut envs = Vec::with_capacity(scenarios);
    let mut obs = Vec::with_capacity(scenarios);
    for i in 0..scenarios {
        let mut env = UavIsacEnv::new(world.clone(), ablation).map_err(|e| world_err(&e))?;
        let scenario = Scenario::from_set(
            ScenarioSet::Validation,
            i as u64,
            &world.area,
            &world.scenario,
        );
        obs.push(env.reset_with(scenario, task).map_err(|e| world_err(&e))?);
        let metrics = EpisodeMetrics::new(world.kinematics.dt_s, world.kinematics.n_max);
        envs.push((env, metrics));
    }
    // Indices of the episodes still flying.
    let mut active: Vec<usize> = (0..scenarios).collect();
    let mut reports = vec![None; scenarios];
    while !active.is_empty() {
        let flying: Vec<_> = active.iter().map(|&i| (&envs[i].0, &obs[i])).collect();
        let actions = policy(&flying);
        let mut still = Vec::with_capacity(active.len());
        for (&i, a) in active.iter().zip(&actions) {
            let (env, metrics) = &mut envs[i];
            let step = env.step(a).map_err(|e| world_err(&e))?;
            metrics.observe(&step);
            obs[i] = step.obs;
            if step.terminated {
                reports[i] = Some(metrics.report());
            } else {
                still.push(i);
            }
        }
        active = still;
    }
    let reports: Vec<_> = reports.into_iter().flatten().collect();
    Ok(EvalSummary::from_reports(
        &reports,
        task.r_min_bps,
        task.gamma_sens,
    ))
}

/// How validations rank, best first (which validated actor the run exports); see
/// [`score`].
#[derive(Debug, Clone, PartialEq)]
pub enum Ranking {
    /// More completed missions, then the higher mission energy efficiency (the paper's
    /// objective; on completed missions when there are any), then fewer steps.
    Ee,
    /// Completion up to `min_completion` (every validation at or above it ties there), then
    /// the step limit, then the margin over the planner frontier flown on the same
    /// validation scenarios, at the actor's own mean steps (issue 13's measure: EE can be
    /// bought with time, so EE alone rewards slower actors), then completion. The step limit
    /// comes after the completion floor: an actor that completes 99 % of the missions in 108
    /// steps ranks above one that completes 5 % of them in 98. The service bars
    /// (`min_sensing`, `min_rate`: shares of the target and CU arrivals that meet Γ and
    /// R_min; 0 for none) rank like the step limit: a validation under one ranks below every
    /// one that meets them at the same completion floor, because issue 13 asks the margin of
    /// an actor that also senses and serves, and a margin bought with sensing power is none.
    FrontierMargin {
        frontier: Vec<FrontierPoint>,
        min_completion: f64,
        min_sensing: f64,
        min_rate: f64,
    },
    /// As [`Ranking::FrontierMargin`] (completion up to `min_completion`, then the step limit
    /// and the service bars), but then EE on completed missions instead of the margin, then
    /// completion: the paper's figure is EE at a length (0.72 Mbit/J at ≤ 107.6 steps, issue
    /// 13's second goal), and under a step limit the margin, flat in the steps, picks any
    /// length under it, where this picks the most efficient, so the longest, within it.
    /// Where no validation keeps to the limit, the one nearest to it ranks first, then those
    /// under a bar.
    PaperPoint {
        min_completion: f64,
        min_sensing: f64,
        min_rate: f64,
    },
}

/// The planner frontier on the first `scenarios` validation scenarios: the mission planner
/// at every hover setting of [`PLANNER_HOVER_STEPS`] (the list `deploy/run.sh` flies on the
/// test set).
pub fn planner_frontier(
    world: &WorldConfig,
    ablation: Ablation,
    scenarios: usize,
) -> Result<Vec<FrontierPoint>, ValidationError> {
    let mut out = Vec::with_capacity(PLANNER_HOVER_STEPS.len());
    for hover_steps in PLANNER_HOVER_STEPS {
        let s = evaluate_planner(world, ablation, scenarios, hover_steps)?;
        if let (Some(steps), Some(ee)) = (s.mean_steps_completed, s.mean_ee_completed_mbit_per_j) {
            out.push(FrontierPoint {
                hover_steps,
                point: PlanePoint {
                    steps,
                    ee_mbit_per_j: ee,
                    completion: s.completion_rate,
                },
            });
        }
    }
    if out.is_empty() {
        return Err(ValidationError::World(format!(
            "the planner completed none of {scenarios} validation scenarios at any hover setting: no frontier to rank against"
        )));
    }
    Ok(out)
}

/// The yardstick on the first `scenarios` validation scenarios: the upper envelope of the
/// declared planner grid ([`shared::planner::grid::PlannerGrid`], every knob), as the grid's
/// Pareto points in (steps, EE on completed missions); [`frontier_ee`] joins them linearly,
/// as `server frontier` does on the test set.
pub fn planner_envelope(
    world: &WorldConfig,
    ablation: Ablation,
    scenarios: usize,
) -> Result<Vec<FrontierPoint>, ValidationError> {
    let grid = shared::planner::grid::PlannerGrid::declared();
    let mut flown = Vec::with_capacity(grid.points().len());
    for g in grid.points() {
        let s = shared::planner::fly_mission_planner(
            world,
            ablation,
            ScenarioSet::Validation,
            scenarios as u64,
            g.planner(),
        )
        .map_err(|e| ValidationError::World(e.to_string()))?;
        if let (Some(steps), Some(ee)) = (s.mean_steps_completed, s.mean_ee_completed_mbit_per_j) {
            let point = PlanePoint {
                steps,
                ee_mbit_per_j: ee,
                completion: s.completion_rate,
            };
            flown.push(FrontierPoint {
                hover_steps: g.settings().hover_steps,
                point,
            });
        }
    }
    let plane: Vec<(f64, f64)> = flown
        .iter()
        .map(|f| (f.point.steps, f.point.ee_mbit_per_j))
        .collect();
    let envelope: Vec<FrontierPoint> = shared::planner::grid::pareto_front(&plane)
        .into_iter()
        .map(|i| flown[i])
        .collect();
    if envelope.is_empty() {
        return Err(ValidationError::World(format!(
            "the planner grid completed none of {scenarios} validation scenarios: no envelope to rank against"
        )));
    }
    Ok(envelope)
}

/// The margin of a validation over `frontier`: EE on completed missions minus the
/// frontier's EE at their mean steps; `None` without a completed mission, or past the
/// frontier's last point (it then ranks as a validation without a margin).
pub fn frontier_margin(s: &EvalSummary, frontier: &[FrontierPoint]) -> Option<f64> {
    let ee = s.mean_ee_completed_mbit_per_j?;
    let steps = s.mean_steps_completed?;
    // No margin past the yardstick's last point: no planner setting flew that long, and a
    // flat extension would pay missions for their length (a clone that hovers on ranks high).
    let last = frontier
        .iter()
        .map(|f| f.point.steps)
        .fold(f64::NEG_INFINITY, f64::max);
    if steps > last {
        return None;
    }
    Some(ee - frontier_ee(frontier, steps)?)
}

/// What a margin is lowered by over the step limit: more than any two margins can differ
/// (mission EE is a few Mbit/J at most), less than the missing margin's −1e9.
pub const OVER_THE_STEP_LIMIT: f64 = 1e3;

/// A validation's rank under `ranking`, best first; compare with `>` (lexicographic); kept
/// in checkpoints. With a step limit (`max_steps` > 0) a validation whose mean steps on
/// completed missions exceed it (or that completes none) ranks below every one within it
/// (under [`Ranking::FrontierMargin`] and [`Ranking::PaperPoint`]: every one within it at
/// the same completion floor): its first component is lowered by 2, below any completion
/// rate (under those two its margin or EE by [`OVER_THE_STEP_LIMIT`]; under
/// [`Ranking::PaperPoint`] the steps it is over the limit by take the EE's place, and one
/// under a service bar is lowered by that once more).
pub fn score(s: &EvalSummary, max_steps: f64, ranking: &Ranking) -> [f64; 3] {
    let over = max_steps > 0.0 && s.mean_steps_completed.is_none_or(|n| n > max_steps);
    let lowered = if over { 2.0 } else { 0.0 };
    match ranking {
        Ranking::Ee => [
            s.completion_rate - lowered,
            s.mean_ee_completed_mbit_per_j
                .unwrap_or(s.mean_ee_mbit_per_j),
            // Finite, so that the score survives JSON (checkpoints).
            -s.mean_steps_completed.unwrap_or(1e9),
        ],
        Ranking::FrontierMargin {
            frontier,
            min_completion,
            min_sensing,
            min_rate,
        } => [
            s.completion_rate.min(*min_completion),
            // Finite (JSON): below any margin an EE in Mbit/J can have.
            frontier_margin(s, frontier).unwrap_or(-1e9)
                - if over || !serves(s, *min_sensing, *min_rate) {
                    OVER_THE_STEP_LIMIT
                } else {
                    0.0
                },
            s.completion_rate,
        ],
        Ranking::PaperPoint {
            min_completion,
            min_sensing,
            min_rate,
        } => [
            s.completion_rate.min(*min_completion),
            match (s.mean_ee_completed_mbit_per_j, s.mean_steps_completed) {
                (Some(ee), Some(steps)) => {
                    // Over the limit, the EE of a longer mission is not the paper's figure:
                    // the nearest to the limit first (the EE picked the longest of them).
                    let within = if over { max_steps - steps } else { ee };
                    within
                        - if over { OVER_THE_STEP_LIMIT } else { 0.0 }
                        - if serves(s, *min_sensing, *min_rate) {
                            0.0
                        } else {
                            OVER_THE_STEP_LIMIT
                        }
                }
                _ => -1e9,
            },
            s.completion_rate,
        ],
    }
}

/// Whether a validation meets the service bars (shares of the target and CU arrivals that
/// meet Γ and R_min). A bar of 0 holds also where nothing was measured (no arrival of that
/// kind).
fn serves(s: &EvalSummary, min_sensing: f64, min_rate: f64) -> bool {
    let meets = |share: Option<f64>, bar: f64| bar <= 0.0 || share.is_some_and(|v| v >= bar);
    meets(s.sensing_satisfaction, min_sensing) && meets(s.rate_satisfaction, min_rate)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{DeviceSpec, LearnerConfig};
    use crate::core::LearnerCore;

    fn untrained() -> ActorParams {
        let cfg = LearnerConfig {
            hidden: 32,
            device: DeviceSpec::Cpu,
            threads: 1,
            ..LearnerConfig::default()
        };
        LearnerCore::build(cfg).learner().actor_params().unwrap()
    }

    #[test]
    fn flies_every_scenario_to_its_end_and_is_deterministic() {
        let world = shared::Preset::Guided.world();
        let p = untrained();
        let a = evaluate(&p, &world, Ablation::None, 6).unwrap();
        assert_eq!(a.episodes, 6);
        assert_eq!(a.outcomes.iter().sum::<usize>(), 6);
        let b = evaluate(&p, &world, Ablation::None, 6).unwrap();
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }

    #[test]
    fn the_planner_completes_validation_missions_and_hover_costs_steps() {
        let world = shared::Preset::Guided.world();
        let s = evaluate_planner(&world, Ablation::None, 5, 0).unwrap();
        assert_eq!(s.episodes, 5);
        assert_eq!(s.completion_rate, 1.0, "{s:?}");
        let h = evaluate_planner(&world, Ablation::None, 5, 10).unwrap();
        assert!(h.mean_steps_completed > s.mean_steps_completed, "{h:?}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = untrained();
        p.params.pop();
        let e = evaluate(&p, &shared::Preset::Guided.world(), Ablation::None, 1)
            .err()
            .unwrap();
        assert!(e.to_string().contains("layer sizes"), "{e}");
    }

    #[test]
    fn completion_ranks_first() {
        let mut a = EvalSummary::from_reports(&[], 25e6, 1e10);
        a.mean_ee_mbit_per_j = 0.1;
        let mut b = a.clone();
        a.completion_rate = 0.6;
        b.completion_rate = 0.4;
        b.mean_ee_mbit_per_j = 9.0;
        assert!(
            score(&a, 0.0, &Ranking::Ee) > score(&b, 0.0, &Ranking::Ee)
                && score(&b, 0.0, &Ranking::Ee) <= score(&a, 0.0, &Ranking::Ee)
        );
        b.completion_rate = 0.6;
        assert!(score(&b, 0.0, &Ranking::Ee) > score(&a, 0.0, &Ranking::Ee));
    }

    #[test]
    fn a_step_limit_ranks_every_validation_within_it_first() {
        let mut within = EvalSummary::from_reports(&[], 25e6, 1e10);
        within.completion_rate = 0.9;
        within.mean_ee_completed_mbit_per_j = Some(0.6);
        within.mean_steps_completed = Some(105.0);
        let mut over = within.clone();
        over.completion_rate = 1.0;
        over.mean_ee_completed_mbit_per_j = Some(0.7);
        over.mean_steps_completed = Some(112.0);
        // Without a limit the longer, more efficient one wins; with one the other does.
        assert!(score(&over, 0.0, &Ranking::Ee) > score(&within, 0.0, &Ranking::Ee));
        assert!(score(&within, 110.0, &Ranking::Ee) > score(&over, 110.0, &Ranking::Ee));
        assert!(score(&over, 112.0, &Ranking::Ee) > score(&within, 112.0, &Ranking::Ee));
        // No completed mission: no length to judge, so not within the limit.
        let mut none = within.clone();
        none.mean_steps_completed = None;
        assert!(score(&none, 110.0, &Ranking::Ee) < score(&within, 110.0, &Ranking::Ee));
        assert!(score(&none, 110.0, &Ranking::Ee)[0] < 0.0);
    }

    fn summary(completion: f64, ee: f64, steps: f64) -> EvalSummary {
        let mut s = EvalSummary::from_reports(&[], 25e6, 1e10);
        s.completion_rate = completion;
        s.mean_ee_completed_mbit_per_j = Some(ee);
        s.mean_steps_completed = Some(steps);
        s
    }

    /// The paper's point ranks EE under the limit and the bars: the longer, more efficient
    /// validation within the limit wins where the margin would pick the shorter one; one
    /// over the limit or under a bar ranks below every one within them at the floor.
    #[test]
    fn the_paper_point_ranks_efficiency_within_the_limit_and_the_bars() {
        let frontier = vec![
            FrontierPoint {
                hover_steps: 0,
                point: PlanePoint {
                    steps: 100.0,
                    ee_mbit_per_j: 0.70,
                    completion: 1.0,
                },
            },
            FrontierPoint {
                hover_steps: 10,
                point: PlanePoint {
                    steps: 110.0,
                    ee_mbit_per_j: 0.76,
                    completion: 1.0,
                },
            },
        ];
        let margin = Ranking::FrontierMargin {
            frontier,
            min_completion: 0.95,
            min_sensing: 0.95,
            min_rate: 0.0,
        };
        let paper = Ranking::PaperPoint {
            min_completion: 0.95,
            min_sensing: 0.95,
            min_rate: 0.0,
        };
        let served = |completion, ee, steps| {
            let mut s = summary(completion, ee, steps);
            s.sensing_satisfaction = Some(1.0);
            s
        };
        // +0.02 at 105 steps (the frontier there is 0.73) against +0.01 at 107 (0.742).
        let short = served(1.0, 0.75, 105.0);
        let long = served(1.0, 0.752, 107.0);
        assert!(score(&short, 108.0, &margin) > score(&long, 108.0, &margin));
        assert!(score(&long, 108.0, &paper) > score(&short, 108.0, &paper));
        // Over the limit: below the shorter one whatever its EE; among those over it, the
        // nearest to it first, whatever their EE.
        let over = served(1.0, 0.80, 109.0);
        assert!(score(&short, 108.0, &paper) > score(&over, 108.0, &paper));
        let further = served(1.0, 0.85, 111.0);
        assert!(score(&over, 108.0, &paper) > score(&further, 108.0, &paper));
        let mut unsensed_over = served(1.0, 0.80, 108.5);
        unsensed_over.sensing_satisfaction = Some(0.9);
        assert!(score(&further, 108.0, &paper) > score(&unsensed_over, 108.0, &paper));
        // Under the sensing bar: the same.
        let mut unsensed = served(1.0, 0.80, 106.0);
        unsensed.sensing_satisfaction = Some(0.9);
        assert!(score(&short, 108.0, &paper) > score(&unsensed, 108.0, &paper));
        // Completion counts up to the floor, then EE decides; under it completion wins.
        let fewer = served(0.96, 0.76, 106.0);
        assert!(score(&fewer, 108.0, &paper) > score(&long, 108.0, &paper));
        let far_fewer = served(0.90, 0.79, 106.0);
        assert!(score(&long, 108.0, &paper) > score(&far_fewer, 108.0, &paper));
        // No completed mission: below every one that completes some.
        let mut none = served(0.96, 0.0, 0.0);
        none.mean_ee_completed_mbit_per_j = None;
        none.mean_steps_completed = None;
        assert!(score(&long, 0.0, &paper) > score(&none, 0.0, &paper));
    }

    #[test]
    fn the_frontier_margin_ranks_efficiency_at_the_actors_own_steps() {
        let point = |hover_steps, steps, ee| FrontierPoint {
            hover_steps,
            point: PlanePoint {
                steps,
                ee_mbit_per_j: ee,
                completion: 1.0,
            },
        };
        let ranking = Ranking::FrontierMargin {
            frontier: vec![point(0, 80.0, 0.5), point(10, 100.0, 0.7)],
            min_completion: 0.95,
            min_sensing: 0.0,
            min_rate: 0.0,
        };
        // 0.62 at 90 steps is 0.02 above the frontier (0.60 there); 0.68 at 100 is 0.02
        // under it (0.70): EE alone ranks them the other way round.
        let fast = summary(1.0, 0.62, 90.0);
        let slow = summary(1.0, 0.68, 100.0);
        assert!(score(&slow, 0.0, &Ranking::Ee) > score(&fast, 0.0, &Ranking::Ee));
        assert!(score(&fast, 0.0, &ranking) > score(&slow, 0.0, &ranking));
        let m = frontier_margin(
            &fast,
            match &ranking {
                Ranking::FrontierMargin { frontier, .. } => frontier,
                Ranking::Ee | Ranking::PaperPoint { .. } => unreachable!(),
            },
        )
        .unwrap();
        assert!((m - 0.02).abs() < 1e-12, "{m}");
        // Past the frontier's last point there is no margin: a mission that buys EE with
        // length ranks below every one within the frontier, however efficient.
        let past = summary(1.0, 0.95, 140.0);
        let frontier = match &ranking {
            Ranking::FrontierMargin { frontier, .. } => frontier,
            Ranking::Ee | Ranking::PaperPoint { .. } => unreachable!(),
        };
        assert_eq!(frontier_margin(&past, frontier), None);
        assert!(score(&slow, 0.0, &ranking) > score(&past, 0.0, &ranking));
        // Completion counts up to the floor: 96 % and 100 % tie on it and the margin decides;
        // under the floor more completion wins whatever the margin.
        let fewer = summary(0.96, 0.66, 90.0);
        assert!(score(&fewer, 0.0, &ranking) > score(&fast, 0.0, &ranking));
        let short = summary(0.90, 0.80, 90.0);
        assert!(score(&fast, 0.0, &ranking) > score(&short, 0.0, &ranking));
        // The step limit ranks within the completion floor: over it, a better margin loses
        // to a worse one within it, but not to an actor that completes fewer missions.
        assert!(score(&fast, 95.0, &ranking) > score(&slow, 95.0, &ranking));
        assert!(score(&fast, 0.0, &ranking) > score(&slow, 0.0, &ranking));
        let better_but_over = summary(1.0, 0.75, 100.0);
        assert!(score(&better_but_over, 0.0, &ranking) > score(&fast, 0.0, &ranking));
        assert!(score(&fast, 95.0, &ranking) > score(&better_but_over, 95.0, &ranking));
        let early = summary(0.05, 0.60, 80.0);
        assert!(score(&slow, 95.0, &ranking) > score(&early, 95.0, &ranking));
        assert!(score(&slow, 95.0, &ranking).iter().all(|x| x.is_finite()));
        // No completed mission: no margin, below every one with a margin, finite.
        let mut none = fast.clone();
        none.mean_ee_completed_mbit_per_j = None;
        none.mean_steps_completed = None;
        assert!(score(&none, 0.0, &ranking) < score(&slow, 0.0, &ranking));
        assert!(score(&none, 0.0, &ranking).iter().all(|x| x.is_finite()));
    }

    #[test]
    fn a_validation_under_a_service_bar_ranks_below_every_one_that_meets_it() {
        let frontier = vec![FrontierPoint {
            hover_steps: 0,
            point: PlanePoint {
                steps: 100.0,
                ee_mbit_per_j: 0.6,
                completion: 1.0,
            },
        }];
        let ranking = Ranking::FrontierMargin {
            frontier: frontier.clone(),
            min_completion: 0.95,
            min_sensing: 0.95,
            min_rate: 0.99,
        };
        let served = |sensing, rate| {
            let mut s = summary(1.0, 0.60, 100.0);
            s.sensing_satisfaction = sensing;
            s.rate_satisfaction = rate;
            s
        };
        // A better margin that senses 80 % of the targets loses to a worse one that senses
        // 96 %; the same for the rate bar; without bars the margin decides.
        let mut sloppy = served(Some(0.80), Some(1.0));
        sloppy.mean_ee_completed_mbit_per_j = Some(0.65);
        let careful = served(Some(0.96), Some(1.0));
        assert!(score(&careful, 105.0, &ranking) > score(&sloppy, 105.0, &ranking));
        let mut slow_rate = served(Some(1.0), Some(0.98));
        slow_rate.mean_ee_completed_mbit_per_j = Some(0.65);
        assert!(score(&careful, 105.0, &ranking) > score(&slow_rate, 105.0, &ranking));
        let no_bars = Ranking::FrontierMargin {
            frontier,
            min_completion: 0.95,
            min_sensing: 0.0,
            min_rate: 0.0,
        };
        assert!(score(&sloppy, 105.0, &no_bars) > score(&careful, 105.0, &no_bars));
        // Exactly at the bar meets it; nothing measured does not meet a bar above 0.
        assert_eq!(
            score(&served(Some(0.95), Some(0.99)), 105.0, &ranking),
            score(&careful, 105.0, &ranking)
        );
        assert!(
            score(&served(None, Some(1.0)), 105.0, &ranking) < score(&careful, 105.0, &ranking)
        );
        assert_eq!(
            score(&served(None, None), 105.0, &no_bars),
            score(&careful, 105.0, &no_bars)
        );
        // The bars rank within the completion floor: an actor that meets them but completes
        // 60 % of the missions still loses.
        let mut short = careful.clone();
        short.completion_rate = 0.6;
        assert!(score(&sloppy, 105.0, &ranking) > score(&short, 105.0, &ranking));
        assert!(
            score(&sloppy, 105.0, &ranking)
                .iter()
                .all(|x| x.is_finite())
        );
    }

    #[test]
    fn the_validation_envelope_is_the_grid_points_nothing_beats() {
        let world = shared::Preset::EfficientTimePricedNext.world();
        let env = planner_envelope(&world, Ablation::None, 3).unwrap();
        assert!(env.len() >= 2 && env.len() <= 192, "{}", env.len());
        for w in env.windows(2) {
            assert!(w[0].point.steps < w[1].point.steps, "{w:?}");
            assert!(w[0].point.ee_mbit_per_j < w[1].point.ee_mbit_per_j, "{w:?}");
        }
        // The hover-only points in the grid's range (hover 6 … 16) are under it.
        let range = env[0].point.steps..=env[env.len() - 1].point.steps;
        for h in planner_frontier(&world, Ablation::None, 3).unwrap() {
            if (6..=16).contains(&h.hover_steps) && range.contains(&h.point.steps) {
                let e = frontier_ee(&env, h.point.steps).unwrap();
                assert!(e >= h.point.ee_mbit_per_j - 1e-12, "{h:?} over {e}");
            }
        }
    }

    #[test]
    fn the_validation_frontier_is_the_planner_at_every_hover_setting_of_the_main_job() {
        let world = shared::Preset::Guided.world();
        let f = planner_frontier(&world, Ablation::None, 4).unwrap();
        assert_eq!(
            f.iter().map(|p| p.hover_steps).collect::<Vec<_>>(),
            PLANNER_HOVER_STEPS
        );
        // Hover buys EE with steps.
        assert!(
            f.windows(2).all(|w| w[1].point.steps > w[0].point.steps),
            "{f:?}"
        );
        assert!(f[2].point.ee_mbit_per_j > f[0].point.ee_mbit_per_j, "{f:?}");
        // deploy/run.sh flies the same list on the test set (the frontier the issue judges).
        let run_sh = include_str!("../../deploy/run.sh");
        let list = PLANNER_HOVER_STEPS.map(|k| k.to_string()).join(" ");
        assert!(
            run_sh.contains(&format!("planner_hovers=\"{list}\"")),
            "deploy/run.sh's planner_hovers is not {list}"
        );
        // So does the evaluation suite (its report's frontier).
        let evaluate_sh = include_str!("../../deploy/evaluate.sh");
        assert!(
            evaluate_sh.contains(&format!("for hover in {list}; do")),
            "deploy/evaluate.sh does not fly the planner at {list}"
        );
    }
}
