//! Why a policy misses target arrivals: every target arrival (the step whose end first lies
//! within d_th of an unserved target, spec §3 step 7) of an exported actor's mean action, with
//! the sensing power it gave at that step against the power that just meets Γ there, the power
//! it gave a step before and a step after, the distance to the target before and after the
//! step, and the horizontal speed. A miss whose power rises by the next step is a switch
//! learned late; one whose power stays short is a clone that gives too little where it is.
//!
//! `cargo run --release -p onboard --example sensing_arrivals -- ACTOR.safetensors [N] [SET]`
//! (N scenarios, 200; SET `validation` (default) or `test`; the preset the file records).

mod cli_args;

use anyhow::Context;
use onboard::policy::ActorPolicy;
use proto::actor::read_safetensors_file;
use shared::{Ablation, NUM_CUS, Scenario, ScenarioSet, Task, UavIsacEnv};

/// One target arrival.
#[derive(Clone, Copy)]
struct Arrival {
    met: bool,
    /// P_sens at the arrival step over the power that just meets Γ at its end.
    power_share: f64,
    /// P_sens a step before / after the arrival step over P_sens at it (NaN where none).
    before_ratio: f64,
    after_ratio: f64,
    /// 3-D distance to the target at the start and at the end of the arrival step, m.
    from_m: f64,
    to_m: f64,
    speed_mps: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: sensing_arrivals ACTOR.safetensors [N] [validation|test]";
    let path = args.get(1).context(usage)?;
    let n = cli_args::scenario_count(args.get(2))?;
    let set = cli_args::scenario_set(args.get(3).map(String::as_str))?;
    let file = read_safetensors_file(path).with_context(|| format!("reading {path}"))?;
    let preset = file.preset.unwrap_or_default();
    let mut policy = ActorPolicy::from_file(file, None)?;
    let cfg = preset.world();
    let mut env = UavIsacEnv::new(cfg.clone(), Ablation::None)?;
    let task = Task::final_for(&cfg);
    let p_need_at = |d: f64, env: &UavIsacEnv| {
        cfg.sensing.error_scale * d.powi(4)
            / (task.sensing_scale * env.derived().radar_snr_coeff * task.gamma_sens)
    };
    let mut arrivals = Vec::new();
    for i in 0..n {
        let sc = Scenario::from_set(set, i, &cfg.area, &cfg.scenario);
        let mut obs = env.reset_with(sc, task)?;
        let mut powers = Vec::new();
        // (index into `arrivals`, step index of the arrival) waiting for the next step's power.
        let mut pending: Vec<(usize, usize)> = Vec::new();
        loop {
            let a = policy.mean_action(&obs).map(f64::from);
            let p_sens = env.decode_action(&a).p_sens_w;
            let before = env.state().position_m;
            let s = env.step(&a)?;
            let t = powers.len();
            powers.push(p_sens);
            for (k, at) in pending.drain(..) {
                arrivals[k] = Arrival {
                    after_ratio: powers[at + 1] / powers[at],
                    ..arrivals[k]
                };
            }
            let q = s.position_m;
            for arr in s.arrivals.as_slice().iter().filter(|a| !a.is_cu()) {
                let tg = sc.targets[arr.node as usize - NUM_CUS];
                let dist = |p: [f64; 3]| {
                    ((p[0] - tg[0]).powi(2) + (p[1] - tg[1]).powi(2) + p[2] * p[2]).sqrt()
                };
                arrivals.push(Arrival {
                    met: arr.met,
                    power_share: p_sens / p_need_at(dist(q), &env),
                    before_ratio: if t > 0 {
                        powers[t - 1] / p_sens
                    } else {
                        f64::NAN
                    },
                    after_ratio: f64::NAN,
                    from_m: dist(before),
                    to_m: dist(q),
                    speed_mps: s.speed_xy_mps,
                });
                pending.push((arrivals.len() - 1, t));
            }
            obs = s.obs;
            if s.terminated {
                break;
            }
        }
    }
    println!(
        "{n} {} scenarios, {} preset, d_th {} m: target arrivals of {path}",
        if set == ScenarioSet::Test {
            "test"
        } else {
            "validation"
        },
        preset.name(),
        task.d_th_m
    );
    println!(
        "{:<8} {:>6} {:>12} {:>12} {:>12} {:>9} {:>9} {:>9} {:>12}",
        "arrivals",
        "count",
        "P / P_need",
        "P_prev / P",
        "P_next / P",
        "from m",
        "to m",
        "speed",
        "rising next"
    );
    for (name, met) in [("met", true), ("missed", false)] {
        let g: Vec<&Arrival> = arrivals.iter().filter(|a| a.met == met).collect();
        let col = |f: fn(&Arrival) -> f64| median(g.iter().map(|a| f(a)).collect());
        let rising = g.iter().filter(|a| a.after_ratio > 1.5).count();
        println!(
            "{:<8} {:>6} {:>12.2} {:>12.2} {:>12.2} {:>9.1} {:>9.1} {:>9.1} {:>11.0}%",
            name,
            g.len(),
            col(|a| a.power_share),
            col(|a| a.before_ratio),
            col(|a| a.after_ratio),
            col(|a| a.from_m),
            col(|a| a.to_m),
            col(|a| a.speed_mps),
            100.0 * rising as f64 / g.len().max(1) as f64
        );
    }
    println!("(medians; `rising next`: the power a step later is over 1.5 times that at arrival)");
    Ok(())
}
