//! How long a policy holds each CU's service window, and what ends the hold: for an exported
//! actor's mean action and for the mission planner that demonstrates `reference` (EE-priced
//! speed at EE_PRICE Mbit/J, waypoints at 0.7 of the radius, a 5 m sensing lead, margin 2,
//! HOVER steps over each CU), every CU service on N scenarios: the steps from the service to the
//! last step that still added bits to the window (`UavState::window_bits`), the window's use
//! then over `reward.cu_window_bit`, and the share of windows used to at least 99 %. Under a
//! preset whose tracked order holds a CU while its window is open, a hold that ends with the
//! window full is the observation's doing; one that ends short is the policy's.
//!
//! `cargo run --release -p onboard --example window_use -- ACTOR.safetensors [N] [SET] [HOVER]
//! [EE_PRICE]` (N scenarios, 200; SET `validation` (default) or `test`; HOVER 10; EE_PRICE
//! 0.73, `reference`'s since step 25; the preset the file records).

mod cli_args;

use anyhow::Context;
use onboard::policy::ActorPolicy;
use proto::actor::read_safetensors_file;
use shared::planner::{EeSpeedLaw, PlannerSettings};
use shared::{Ablation, NUM_CUS, Scenario, ScenarioSet, Task, UavIsacEnv};

/// Per CU window: steps from service to its last growing step, and the bits it then held.
#[derive(Default)]
struct Holds {
    steps: Vec<f64>,
    use_share: Vec<f64>,
    mission_steps: Vec<f64>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn fly(
    env: &mut UavIsacEnv,
    sc: Scenario,
    task: Task,
    holds: &mut Holds,
    mut act: impl FnMut(&UavIsacEnv, &shared::Observation) -> [f64; 7],
) -> anyhow::Result<()> {
    let window = env.config().reward.cu_window_bit;
    let mut obs = env.reset_with(sc, task)?;
    let mut served_at = [None; NUM_CUS];
    let mut last_growth = [0u32; NUM_CUS];
    loop {
        let before = env.state().window_bits;
        let a = act(env, &obs);
        let s = env.step(&a)?;
        let st = env.state();
        for m in 0..NUM_CUS {
            if st.served[m] && served_at[m].is_none() {
                served_at[m] = Some(st.t);
                last_growth[m] = st.t;
            }
            if st.window_bits[m] > before[m] {
                last_growth[m] = st.t;
            }
        }
        obs = s.obs;
        if s.terminated {
            break;
        }
    }
    let st = env.state();
    for m in 0..NUM_CUS {
        if let Some(t0) = served_at[m] {
            holds.steps.push(f64::from(last_growth[m] - t0));
            holds.use_share.push(st.window_bits[m] / window);
        }
    }
    holds.mission_steps.push(f64::from(st.t));
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: window_use ACTOR.safetensors [N] [validation|test] [HOVER] [EE_PRICE]";
    let path = args.get(1).context(usage)?;
    let n = cli_args::scenario_count(args.get(2))?;
    let set = cli_args::scenario_set(args.get(3).map(String::as_str))?;
    let hover: u32 = match args.get(4) {
        None => 10,
        Some(s) => s
            .parse()
            .with_context(|| format!("HOVER must be a whole number of steps, got `{s}`"))?,
    };
    let ee_price: f64 = match args.get(5) {
        None => 0.73,
        Some(s) => s
            .parse()
            .ok()
            .filter(|&p: &f64| p > 0.0 && p.is_finite())
            .with_context(|| format!("EE_PRICE (Mbit/J) must be a positive number, got `{s}`"))?,
    };
    let file = read_safetensors_file(path).with_context(|| format!("reading {path}"))?;
    let preset = file.preset.unwrap_or_default();
    let mut policy = ActorPolicy::from_file(file, None)?;
    let cfg = preset.world();
    anyhow::ensure!(
        cfg.reward.cu_window_bit > 0.0,
        "preset `{}` has no service window (reward.cu_window_bit = 0)",
        preset.name()
    );
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None)?;
    let task = Task::final_for(&cfg);
    let settings = PlannerSettings {
        cruise_mps: Some(31.0),
        sensing_margin: 2.0,
        ee_speed_law: Some(EeSpeedLaw {
            ee_price_bit_per_j: ee_price * 1e6,
            floor_mps: 4.0,
        }),
        target_radius_share: Some(0.7),
        sensing_lead_m: 5.0,
        ..PlannerSettings::new(hover)
    };
    let (mut actor, mut planner) = (Holds::default(), Holds::default());
    for i in 0..n {
        let sc = Scenario::from_set(set, i, &cfg.area, &cfg.scenario);
        fly(&mut env, sc, task, &mut actor, |_, obs| {
            policy.mean_action(obs).map(f64::from)
        })?;
        let mut p = settings.planner();
        fly(&mut env, sc, task, &mut planner, |env, _| p.act(env))?;
    }
    println!(
        "{n} {} scenarios, {} preset, window {:.2} Gbit: CU windows of {path}",
        if set == ScenarioSet::Test {
            "test"
        } else {
            "validation"
        },
        preset.name(),
        cfg.reward.cu_window_bit / 1e9
    );
    println!(
        "{:<26} {:>8} {:>14} {:>12} {:>11} {:>9}",
        "policy", "windows", "steps held", "use / W", "used ≥ 99%", "steps"
    );
    for (name, h) in [
        ("actor".to_string(), &actor),
        (format!("planner, hover {hover}, η {ee_price}"), &planner),
    ] {
        let full = h.use_share.iter().filter(|&&u| u >= 0.99).count();
        println!(
            "{:<26} {:>8} {:>14.2} {:>12.3} {:>10.1}% {:>9.1}",
            name,
            h.steps.len(),
            mean(&h.steps),
            mean(&h.use_share),
            100.0 * full as f64 / h.steps.len().max(1) as f64,
            mean(&h.mission_steps)
        );
    }
    println!(
        "(steps held: from a CU's service to the last step that added bits to its window; \
         steps: mission steps, all episodes)"
    );
    Ok(())
}
