//! Where a policy's energy efficiency goes: an exported actor (mean action) beside the mission
//! planner on the same test scenarios, step by step: the sensing power far from and near a
//! target (a service needs ≈ 1 W and only within d_th), the share of the communication power
//! that reaches the CU with the best channel, speed, altitude and hover time. A third row
//! flies the actor's motion with the planner's radio decision (`with_planner_radio`): what
//! the actor's path would be worth with a perfect power split, which separates the EE the
//! actor loses on its radio from what it loses on its path (longer, no hover). Two more rows
//! take one part of the planner's radio each (the sensing split a3, or the user allocation
//! a4 … a6) and leave the rest of the actor's action as it is: which part of the radio costs.
//! A last table splits the best-CU share by whether the best CU changes during the step (one
//! CU's channel overtakes another's between q_t and q_{t+1}, where the rates are computed).
//!
//! `cargo run --release -p onboard --example ee_breakdown -- ACTOR.safetensors [N] [PRESET]`
//! (N test scenarios, 200; PRESET: the one the file records, else `paper`). `EE_SET=validation`
//! flies the validation set instead, for design choices (the test set is for reported figures).

mod cli_args;

use anyhow::Context;
use onboard::policy::ActorPolicy;
use proto::actor::read_safetensors_file;
use shared::config::EeForm;
use shared::planner::{MissionPlanner, best_index, with_planner_radio};
use shared::{Ablation, NUM_NODES, Outcome, Preset, Scenario, ScenarioSet, Task, UavIsacEnv};

#[derive(Default)]
struct Acc {
    episodes: f64,
    completed: f64,
    steps: f64,
    bits: f64,
    energy_j: f64,
    far_steps: f64,
    far_p_sens_w: f64,
    near_steps: f64,
    near_p_sens_w: f64,
    best_cu_share: f64,
    speed_mps: f64,
    altitude_m: f64,
    slow_steps: f64,
    /// Steps on which the CU with the best channel at q_{t+1} (where the rates are
    /// computed) is not the best at q_t (one CU's channel overtakes another's during the
    /// step), the best-CU share summed over them, and the communication power (W) not given
    /// to the best CU, summed over those steps and over all steps.
    overtaken_steps: f64,
    overtaken_best_share: f64,
    overtaken_lost_comm_w: f64,
    lost_comm_w: f64,
    /// Σ over episodes of the return discounted at γ = 0.95 from the start (the training
    /// reward of the preset, final curriculum).
    discounted_return: f64,
    /// Σ over steps of the training reward, undiscounted.
    reward_sum: f64,
    /// The same sum split by term (weighted as in the total): progress, visit bonuses, the
    /// rate and sensing penalties, the terminal settlement, and the rest (the EE term and
    /// the speed term, which the parts do not carry weighted).
    part_nav: f64,
    part_visit: f64,
    part_penalties: f64,
    part_terminal: f64,
    part_ee_speed: f64,
    /// Σ over steps of w_pen · pen_sens: what the sensing penalty charged.
    sensing_penalty: f64,
    /// The `bits_minus_energy` term split into what it pays and charges, weighted as in the
    /// total (λ_EE / scale): every bit, the bits beyond the CUs' service windows (which it
    /// does not pay and the metric counts), energy at η*, the idle-sensing price and the
    /// time price. Zero where the preset's EE term is not `bits_minus_energy`.
    ee_bits: f64,
    ee_unpaid_bits: f64,
    ee_energy: f64,
    ee_idle_sensing: f64,
    ee_time: f64,
}

/// The default profile's discount, for the return column (`EE_GAMMA` sets another).
const GAMMA: f64 = 0.95;

enum Pilot {
    Actor(Box<ActorPolicy>),
    /// The actor's velocity command, the planner's radio.
    ActorPathPlannerRadio(Box<ActorPolicy>),
    /// The actor's action with the planner's sensing split (a3) only.
    PlannerSensing(Box<ActorPolicy>),
    /// The actor's action with the planner's user allocation (a4 … a6) only.
    PlannerAllocation(Box<ActorPolicy>),
    Planner(MissionPlanner),
}

fn fly(
    pilot: &mut Pilot,
    preset: Preset,
    set: ScenarioSet,
    n: u64,
    gamma: f64,
) -> anyhow::Result<Acc> {
    let cfg = preset.world();
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None)?;
    let task = Task::final_for(&cfg);
    let mut acc = Acc::default();
    for i in 0..n {
        let sc = Scenario::from_set(set, i, &cfg.area, &cfg.scenario);
        let mut obs = env.reset_with(sc, task)?;
        acc.episodes += 1.0;
        let mut discount = 1.0;
        loop {
            let a: [f64; 7] = match pilot {
                Pilot::Actor(p) => p.mean_action(&obs).map(f64::from),
                Pilot::ActorPathPlannerRadio(p) => {
                    let own = env.decode_action(&p.mean_action(&obs).map(f64::from));
                    env.action_from_world(&with_planner_radio(&env, own.v_cmd_mps))
                }
                Pilot::PlannerSensing(p) | Pilot::PlannerAllocation(p) => {
                    let mut own = p.mean_action(&obs).map(f64::from);
                    let dec = env.decode_action(&own);
                    let radio = env.action_from_world(&with_planner_radio(&env, dec.v_cmd_mps));
                    // The planner's radio under the actor's own velocity command; one part
                    // of it replaces the actor's, the rest stays the actor's.
                    let slots = if matches!(pilot, Pilot::PlannerSensing(_)) {
                        3..4
                    } else {
                        4..7
                    };
                    for i in slots {
                        own[i] = radio[i];
                    }
                    own
                }
                Pilot::Planner(p) => p.act(&env),
            };
            let dec = env.decode_action(&a);
            let best_before = best_index(&env.channel_gains_at(env.state().position_m));
            let s = env.step(&a)?;
            let q = s.position_m;
            // Best channel at the new position (where the rates are computed).
            let best = best_index(&env.channel_gains_at(q));
            acc.best_cu_share += dec.beta[best];
            let lost_w = (1.0 - dec.beta[best]) * dec.p_comm_w;
            acc.lost_comm_w += lost_w;
            if best != best_before {
                acc.overtaken_steps += 1.0;
                acc.overtaken_best_share += dec.beta[best];
                acc.overtaken_lost_comm_w += lost_w;
            }
            // 3-D distance to the tracked target (∞ without one).
            let target_m = s.tracked.map_or(f64::INFINITY, |k| {
                let t = sc.targets[k as usize];
                ((q[0] - t[0]).powi(2) + (q[1] - t[1]).powi(2) + q[2] * q[2]).sqrt()
            });
            let near = target_m <= task.d_th_m;
            if near {
                acc.near_steps += 1.0;
                acc.near_p_sens_w += dec.p_sens_w;
            } else {
                acc.far_steps += 1.0;
                acc.far_p_sens_w += dec.p_sens_w;
            }
            acc.discounted_return += discount * s.reward.total;
            acc.reward_sum += s.reward.total;
            let r = &s.reward;
            let nav = cfg.reward.lambda_nav * r.nav;
            let visit = cfg.reward.lambda_visit * r.visit;
            let penalties = -task.w_pen * (r.pen_rate + r.pen_sens);
            acc.part_nav += nav;
            acc.part_visit += visit;
            acc.part_penalties += penalties;
            acc.part_terminal += r.term;
            acc.part_ee_speed += r.total - nav - visit - penalties - r.term;
            if cfg.reward.ee_form == EeForm::BitsMinusEnergy {
                let rw = &cfg.reward;
                let w = cfg.reward.lambda_ee / rw.ee_bits_scale_bps;
                // k* within d_th + margin: the env's scope where sensing is not idle.
                let near_service = target_m <= task.d_th_m + rw.pen_sens_margin_m;
                acc.ee_bits += w * s.rates_bps.iter().sum::<f64>();
                acc.ee_energy -= w * rw.ee_price_bit_per_j * s.p_total_w;
                if !near_service {
                    acc.ee_idle_sensing -= w * rw.idle_sensing_price_bit_per_j * dec.p_sens_w;
                }
                acc.ee_time -= w * rw.ee_time_price_bps;
                if s.terminated && rw.cu_window_bit > 0.0 && rw.cu_window_caps_pay {
                    // A window pays min(used, W) of the bits it counted, so what it left
                    // unpaid over the episode is what its use ran past W.
                    let unpaid: f64 = env
                        .state()
                        .window_bits
                        .iter()
                        .map(|&used| (used - rw.cu_window_bit).max(0.0))
                        .sum();
                    acc.ee_unpaid_bits -= w * unpaid / cfg.kinematics.dt_s;
                }
            }
            discount *= gamma;
            acc.sensing_penalty += task.w_pen * s.reward.pen_sens;
            acc.speed_mps += s.speed_xy_mps;
            acc.altitude_m += q[2];
            if s.speed_xy_mps < 3.0 {
                acc.slow_steps += 1.0;
            }
            acc.steps += 1.0;
            acc.bits += s.rates_bps.iter().sum::<f64>() * cfg.kinematics.dt_s;
            acc.energy_j += s.p_total_w * cfg.kinematics.dt_s;
            obs = s.obs;
            if s.terminated {
                if s.outcome == Outcome::Success
                    && s.served.iter().filter(|&&b| b).count() == NUM_NODES
                {
                    acc.completed += 1.0;
                }
                break;
            }
        }
    }
    Ok(acc)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .context("usage: ee_breakdown ACTOR.safetensors [N] [PRESET]")?;
    let n = cli_args::scenario_count(args.get(2))?;
    let file = read_safetensors_file(path).with_context(|| format!("reading {path}"))?;
    let preset = match args.get(3) {
        Some(p) => Preset::parse(p)?,
        None => file.preset.unwrap_or_default(),
    };
    let (set, set_name) = match std::env::var("EE_SET").as_deref() {
        Ok("validation") => (ScenarioSet::Validation, "validation"),
        Ok("test") | Err(_) => (ScenarioSet::Test, "test"),
        Ok(other) => anyhow::bail!("EE_SET must be `test` or `validation`, got `{other}`"),
    };
    let gamma = match std::env::var("EE_GAMMA") {
        Ok(g) => match g.parse::<f64>() {
            Ok(g) if (0.0..=1.0).contains(&g) => g,
            _ => anyhow::bail!("EE_GAMMA must be a discount in [0, 1], got `{g}`"),
        },
        Err(_) => GAMMA,
    };
    let policy = ActorPolicy::from_file(file.clone(), None)?;
    let path_policy = ActorPolicy::from_file(file.clone(), None)?;
    let sensing_policy = ActorPolicy::from_file(file.clone(), None)?;
    let allocation_policy = ActorPolicy::from_file(file, None)?;
    println!(
        "{n} {set_name} scenarios, {} preset, all steps of all episodes",
        preset.name()
    );
    println!(
        "{:<26} {:>7} {:>7} {:>9} {:>10} {:>10} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9}",
        "policy",
        "done",
        "steps",
        "EE pooled",
        "P_sens far",
        "P_sens near",
        "near/ep",
        "best CU",
        "speed",
        "alt",
        "hover",
        "return",
        "reward/ep",
        "sens pen"
    );
    let mut parts = Vec::new();
    let mut overtaken = Vec::new();
    for (name, mut pilot) in [
        ("actor", Pilot::Actor(Box::new(policy))),
        (
            "actor path, planner radio",
            Pilot::ActorPathPlannerRadio(Box::new(path_policy)),
        ),
        (
            "actor, planner sensing",
            Pilot::PlannerSensing(Box::new(sensing_policy)),
        ),
        (
            "actor, planner allocation",
            Pilot::PlannerAllocation(Box::new(allocation_policy)),
        ),
        ("planner, hover 0", Pilot::Planner(MissionPlanner::new(0))),
        // The frontier's point at about the learners' mission length (≈ 106 steps).
        ("planner, hover 10", Pilot::Planner(MissionPlanner::new(10))),
        // The demonstrations' planner of `reference` (31 m/s, sensing margin 2), and the same
        // with 5 steps of hover (docs/research/time-pricing.md, step 19): what the reward pays
        // for flights above the frontier.
        (
            "31 m/s, hover 10, margin 2",
            Pilot::Planner(
                MissionPlanner::new(10)
                    .with_cruise_speed(31.0)
                    .with_sensing_margin(2.0),
            ),
        ),
        (
            "31 m/s, hover 5, margin 2",
            Pilot::Planner(
                MissionPlanner::new(5)
                    .with_cruise_speed(31.0)
                    .with_sensing_margin(2.0),
            ),
        ),
    ] {
        let a = fly(&mut pilot, preset, set, n, gamma)?;
        overtaken.push((
            name,
            [
                100.0 * a.overtaken_steps / a.steps,
                100.0 * a.overtaken_best_share / a.overtaken_steps.max(1.0),
                100.0 * (a.best_cu_share - a.overtaken_best_share)
                    / (a.steps - a.overtaken_steps).max(1.0),
                // Undefined where next to nothing is lost (a mean under 1 mW a step).
                if a.lost_comm_w / a.steps < 1e-3 {
                    f64::NAN
                } else {
                    100.0 * a.overtaken_lost_comm_w / a.lost_comm_w
                },
            ],
        ));
        parts.push((
            name,
            [
                a.part_nav,
                a.part_visit,
                a.part_ee_speed,
                a.part_penalties,
                a.part_terminal,
                a.reward_sum,
                a.ee_bits,
                a.ee_unpaid_bits,
                a.ee_energy,
                a.ee_idle_sensing,
                a.ee_time,
                a.bits / 1e6,
                a.energy_j / 1e3,
            ]
            .map(|v| v / a.episodes),
        ));
        println!(
            "{:<26} {:>6.1}% {:>7.1} {:>9.3} {:>8.2} W {:>8.2} W {:>8.1} {:>8.1}% {:>8.1} {:>8.1} {:>7.1}% {:>8.1} {:>9.1} {:>9.1}",
            name,
            100.0 * a.completed / a.episodes,
            a.steps / a.episodes,
            a.bits / a.energy_j / 1e6,
            a.far_p_sens_w / a.far_steps.max(1.0),
            a.near_p_sens_w / a.near_steps.max(1.0),
            a.near_steps / a.episodes,
            100.0 * a.best_cu_share / a.steps,
            a.speed_mps / a.steps,
            a.altitude_m / a.steps,
            100.0 * a.slow_steps / a.steps,
            a.discounted_return / a.episodes,
            a.reward_sum / a.episodes,
            a.sensing_penalty / a.episodes
        );
    }
    println!(
        "P_sens far/near: mean sensing power away from / within d_th of the tracked target; near/ep: steps within d_th of it per episode; best CU: \
         mean share of the communication power given to the CU with the best channel; speed: mean \
         horizontal m/s; alt: mean altitude m; hover: steps below 3 m/s; return: the preset's \
         training reward discounted at γ (EE_GAMMA, default 0.95) from the start, per episode \
         (what the learner is paid); reward/ep: the same undiscounted; sens pen: w_pen · pen_sens summed per episode"
    );
    // Which terms make a return: the undiscounted reward per episode, term by term.
    println!();
    println!(
        "{:<26} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "reward per episode", "progress", "visits", "EE+speed", "penalties", "terminal", "total"
    );
    for (name, p) in &parts {
        println!(
            "{:<26} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            name, p[0], p[1], p[2], p[3], p[4], p[5]
        );
    }
    // What the EE term pays and charges (`bits_minus_energy` presets): its parts add up to
    // the EE+speed column less the speed term.
    println!();
    println!(
        "{:<26} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "EE term per episode",
        "bits",
        "unpaid",
        "energy",
        "idle sens",
        "time",
        "EE term",
        "speed",
        "Mbit/ep",
        "kJ/ep"
    );
    for (name, p) in &parts {
        let ee_term = p[6] + p[7] + p[8] + p[9] + p[10];
        println!(
            "{:<26} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.2}",
            name,
            p[6],
            p[7],
            p[8],
            p[9],
            p[10],
            ee_term,
            p[2] - ee_term,
            p[11],
            p[12]
        );
    }
    println!(
        "bits: every bit, weighted λ_EE / scale; unpaid: the bits beyond the CUs' service \
         windows (counted by the metric, not paid); energy: η* · E; idle sens: the price on \
         sensing power where no service can happen; time: μ per step; speed: EE+speed less \
         the EE term (λ_spd · R_spd); Mbit/ep, kJ/ep: bits and energy per episode"
    );
    // Where the allocation misses: the steps on which the best CU changes during the step.
    println!();
    println!(
        "{:<26} {:>9} {:>11} {:>11} {:>11}",
        "best CU overtaken", "steps", "best there", "elsewhere", "lost there"
    );
    for (name, o) in &overtaken {
        let lost = if o[3].is_nan() {
            "-".to_string()
        } else {
            format!("{:.1}%", o[3])
        };
        println!(
            "{:<26} {:>8.1}% {:>10.1}% {:>10.1}% {:>11}",
            name, o[0], o[1], o[2], lost
        );
    }
    println!(
        "steps: share of the steps on which the CU with the best channel at q_{{t+1}} (where the \
         rates are computed) is not the best at q_t; best there / elsewhere: the best-CU share \
         on those steps / on the others; lost there: their share of all the communication power \
         not given to the best CU (-: under 1 mW a step lost in all)"
    );
    Ok(())
}
