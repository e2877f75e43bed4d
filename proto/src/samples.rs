//! Deterministic example instances of every message, for tests, benches, fuzz seeds and
//! the peer example. Not meant for production code paths.

use crate::messages::*;

/// A transition whose values all derive from `i`.
pub fn transition(actor_id: u32, episode_id: u64, i: u32) -> Transition {
    let f = i as f32;
    let mut obs = [0.0f32; OBS_DIM];
    let mut next_obs = [0.0f32; OBS_DIM];
    for k in 0..OBS_DIM {
        obs[k] = (k as f32 + f) * 0.01;
        next_obs[k] = (k as f32 + f + 1.0) * 0.01;
    }
    let mut action = [0.0f32; ACT_DIM];
    for (k, a) in action.iter_mut().enumerate() {
        *a = (k as f32 * 0.25 - 0.75).clamp(-1.0, 1.0);
    }
    Transition {
        actor_id,
        episode_id,
        step: i,
        policy_version: 3,
        obs,
        action,
        log_prob: Some(-1.5),
        reward: RewardParts {
            nav: 0.5,
            visit: 0.0,
            ee: 0.25,
            spd: 0.75,
            pen_rate: 0.125,
            pen_sens: 1.0,
            term: 0.0,
            total: 12.5,
        },
        next_obs,
        terminated: false,
        truncated: false,
        outcome: Outcome::Running,
        policy_run: sample_run().id,
    }
}

/// The learner run of the samples: resumed once.
pub fn sample_run() -> RunIdentity {
    RunIdentity {
        id: 0x00C0_FFEE_0000_0001,
        epoch: 1,
    }
}

/// A batch of two transitions starting at stream index 40.
pub fn transition_batch() -> TransitionBatch {
    let mut last = transition(1, 9, 1);
    last.terminated = true;
    last.outcome = Outcome::Success;
    last.log_prob = None;
    TransitionBatch {
        first_index: 40,
        items: vec![transition(1, 9, 0), last],
    }
}

/// A task with the final curriculum values.
pub fn task() -> TaskConfig {
    TaskConfig {
        task_id: 5,
        actor: None,
        curriculum_episode: 3000,
        curriculum: Curriculum::FINAL,
        enforce_energy: true,
        e_max_j: 212_000.0,
        sensing_scale: 1.0,
        preset: Preset::Paper,
        ablation: Ablation::NoEe,
        interference: Interference::Paper,
        scenario_seed: 0xDEAD_BEEF,
        exploration: ExplorationMode::MeanPlusNoise { sigma: 0.1 },
        episode_step_limit: 0,
    }
}

/// Small deterministic-head weights (22 → 1 → 7, 37 parameters).
pub fn weights_small() -> ActorWeights {
    let arch = ActorArch {
        layer_sizes: vec![22, 1, 7],
        activation: Activation::Relu,
        head: HeadKind::Deterministic,
    };
    let n = arch.param_count().expect("small");
    ActorWeights::new(7, 700, arch, (0..n).map(|i| i as f32 * 0.5 - 4.0).collect())
        .with_run(sample_run())
}

/// Paper-sized weights (75 278 parameters), values derived from `version`.
pub fn weights_paper(version: u64) -> ActorWeights {
    let arch = ActorArch::paper();
    let n = arch.param_count().expect("paper");
    let v = version as f32;
    let params = (0..n)
        .map(|i| ((i % 1000) as f32 - 500.0) * 1e-3 + v * 1e-6)
        .collect();
    ActorWeights::new(version, version * 100, arch, params)
}

/// A finished episode.
pub fn summary() -> EpisodeSummary {
    EpisodeSummary {
        episode_id: 9,
        actor_id: 1,
        task_id: 5,
        policy_versions: PolicyVersions { first: 2, last: 3 },
        outcome: Outcome::Success,
        steps: 3,
        served: 6,
        served_mask: [true; NODES],
        bits: 1.5e9,
        energy_j: 2.0e3,
        ee_mbit_per_j: 0.75,
        mean_speed_mps: 22.5,
        episode_return: 512.25,
        speeds_mps: vec![20.0, 24.5, 23.0],
        arrivals: vec![
            Arrival {
                node: 0,
                value: Some(3.0e7),
                met: true,
                step: 1,
            },
            Arrival {
                node: 4,
                value: None,
                met: false,
                step: 2,
            },
        ],
        curriculum: Curriculum::FINAL,
        stream: StreamCounters {
            sent: 300,
            dropped: 2,
        },
    }
}

/// A telemetry report.
pub fn telemetry() -> Telemetry {
    Telemetry {
        actor_id: 1,
        uptime_ms: 60_000,
        weights_version: 3,
        inference_us: LatencyUs {
            p50: 40.0,
            p99: 55.5,
            p999: 80.0,
            max: 120.0,
        },
        deadline_misses: 0,
        weight_swaps: 2,
        last_swap_us: 250.0,
        weights_rejected: 1,
        link: LinkCounters {
            transitions_sent: 1000,
            transitions_dropped: 2,
            transitions_unacked_at_peer_loss: 0,
            frames_sent: 1100,
            frames_dropped: 2,
            frames_received: 90,
            frames_rejected: 0,
            frames_lost: 0,
            peer_losses: 0,
            transport_errors: 1,
        },
        refused_task: Some(crate::TaskRefusal::new(
            4,
            "task: `d_th_m` must be a finite number > 0, got -5",
        )),
        weights_run: sample_run(),
    }
}

/// A server heartbeat acknowledging one stream.
pub fn heartbeat() -> Control {
    Control::Heartbeat(Heartbeat {
        role: Role::Server,
        actor_id: None,
        incarnation: 0x0123_4567_89AB_CDEF,
        uptime_ms: 1500,
        acks: vec![StreamAck {
            stream_id: 77,
            next_index: 42,
        }],
    })
}

/// Every command variant.
pub fn commands() -> Vec<Control> {
    vec![
        heartbeat(),
        Control::Start { actor: None },
        Control::Stop { actor: Some(1) },
        Control::Shutdown { actor: None },
    ]
}
