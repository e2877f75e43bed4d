//! The messages server and onboard exchange: plain data, serde + postcard.
//!
//! Every type here is part of the wire contract pinned by the golden-bytes tests in
//! [`crate::wire`]: adding, removing or reordering a field (or an enum variant) changes
//! the bytes, so it must come with a bump of [`crate::SCHEMA_VERSION`].
//!
//! The world model's enums (`shared`) are used as they are; where the wire form of a
//! struct deliberately differs from the model's (f32 instead of f64, `None` for an infinite
//! ε, counters only the link knows), the mapping is in [`crate::convert`].

use serde::{Deserialize, Serialize};

pub use crate::weights::{Activation, ActorArch, ActorWeights, HeadKind, WeightsError};

/// Observation and action lengths, and the number of nodes (3 communication users then 3
/// sensing targets), from the world model.
pub use shared::{ACT_DIM, NUM_NODES as NODES, OBS_DIM};

/// The world model's enums travel as they are: postcard encodes a variant by its index, so
/// their order in `shared` is part of this contract (the golden-bytes tests pin it).
pub use shared::{Ablation, Interference, Outcome, Preset};

/// How the onboard actor turns its network output into an action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum ExplorationMode {
    /// Sample the squashed Gaussian (SAC, PPO); the transition carries its log-probability.
    #[default]
    Stochastic,
    /// Deterministic output plus Gaussian noise of this standard deviation, then clipped to
    /// [−1, 1] (TD3, DDPG).
    MeanPlusNoise {
        /// Noise standard deviation in action units.
        sigma: f32,
    },
    /// The mean action, no noise (evaluation, spec §4).
    Mean,
    /// Uniform random actions in [−1, 1]^7, ignoring the network (the learner's warm-up).
    Uniform,
}

/// Curriculum values of one episode (spec §1, "Curriculum").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Curriculum {
    /// Rate requirement `R_min` in bit/s.
    pub r_min_bps: f64,
    /// Sensing requirement `Γ` (dimensionless error bound).
    pub gamma_sens: f64,
    /// Service distance `d_th` in m.
    pub d_th_m: f64,
    /// Penalty weight `w_pen`.
    pub w_pen: f64,
}

impl Curriculum {
    /// Final values (c = 1): 25 Mbps, 1e10, 60 m, 5.0.
    pub const FINAL: Curriculum = Curriculum {
        r_min_bps: 25.0e6,
        gamma_sens: 1.0e10,
        d_th_m: 60.0,
        w_pen: 5.0,
    };
}

/// Reward parts of one step (spec §3.8), each before weighting, plus the weighted total.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct RewardParts {
    /// Navigation progress.
    pub nav: f32,
    /// Visit bonus of nodes newly served.
    pub visit: f32,
    /// Normalised energy efficiency.
    pub ee: f32,
    /// Economic-speed shaping.
    pub spd: f32,
    /// Rate penalty.
    pub pen_rate: f32,
    /// Sensing penalty.
    pub pen_sens: f32,
    /// Terminal term (0 on non-final steps).
    pub term: f32,
    /// Weighted sum `r`.
    pub total: f32,
}

/// One environment step as the learner needs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// UAV (actor) that produced it.
    pub actor_id: u32,
    /// Episode id (unique per actor).
    pub episode_id: u64,
    /// Step index `t` of the observation (0 at reset).
    pub step: u32,
    /// Version of the [`ActorWeights`] that chose the action.
    pub policy_version: u64,
    /// Observation `s_t`.
    pub obs: [f32; OBS_DIM],
    /// Action `a_t` in [−1, 1]^7 (after tanh).
    pub action: [f32; ACT_DIM],
    /// Log-probability of `action` under the behaviour policy (stochastic mode only).
    pub log_prob: Option<f32>,
    /// Reward parts and total.
    pub reward: RewardParts,
    /// Observation `s_{t+1}`.
    pub next_obs: [f32; OBS_DIM],
    /// The MDP ended here (every outcome other than `Running`, spec §3.9): do not bootstrap.
    pub terminated: bool,
    /// The episode was cut for a reason outside the MDP (stop command): bootstrap.
    pub truncated: bool,
    /// Outcome after this step.
    pub outcome: Outcome,
    /// [`RunIdentity::id`] of the weights that chose the action (0: weights of no run, an
    /// actor file or the untrained placeholder; schema 7). With `policy_version` it says
    /// whose policy acted, so policy lag is counted against the right run.
    pub policy_run: u64,
}

/// Which learner run published a set of weights. A run keeps its `id` across resumes (it is
/// in its checkpoints); each resume is a new `epoch`. Versions compare only within one
/// (id, epoch): a daemon takes any version of a new run or of a later epoch of its run
/// (a resumed server may count again from an older checkpoint's version), and refuses an
/// earlier epoch's as stale (schema 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct RunIdentity {
    /// Drawn when the run starts fresh; never 0 for a run (0: no run).
    pub id: u64,
    /// 0 at the fresh start, one more with each resume.
    pub epoch: u32,
}

impl RunIdentity {
    /// Weights of no run: an actor file, the untrained placeholder.
    pub const NONE: RunIdentity = RunIdentity { id: 0, epoch: 0 };

    /// A new run: a random non-zero id, epoch 0.
    pub fn fresh() -> Self {
        RunIdentity {
            id: crate::link::random_run_id(),
            epoch: 0,
        }
    }

    /// The same run resumed: the next epoch.
    pub fn resumed(self) -> Self {
        RunIdentity {
            id: self.id,
            epoch: self.epoch.saturating_add(1),
        }
    }
}

impl std::fmt::Display for RunIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#018x}.{}", self.id, self.epoch)
    }
}

/// A run of transitions from one actor, as one wire frame.
///
/// `first_index` counts transitions of the sending link (stream) from 0, so the receiver can
/// tell exactly how many transitions a gap lost and acknowledge what it consumed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionBatch {
    /// Stream index of `items[0]`.
    pub first_index: u64,
    /// The transitions, in step order.
    pub items: Vec<Transition>,
}

/// Borrowed form of [`TransitionBatch`] (same bytes), so sending needs no copy.
#[derive(Debug, Serialize)]
pub(crate) struct TransitionBatchRef<'a> {
    pub first_index: u64,
    pub items: &'a [Transition],
}

/// What the onboard world needs for its next episode(s). The latest one wins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskConfig {
    /// Increases with every new task the server publishes.
    pub task_id: u64,
    /// Actor it is meant for; `None` for every actor of the fleet.
    pub actor: Option<u32>,
    /// Curriculum episode index `e` the values were computed for.
    pub curriculum_episode: u64,
    /// Curriculum values.
    pub curriculum: Curriculum,
    /// End the episode when the energy exceeds `e_max_j`.
    pub enforce_energy: bool,
    /// Energy budget `E_max` in J.
    pub e_max_j: f64,
    /// Sensing-channel scale `s_sens`.
    pub sensing_scale: f64,
    /// Constant set.
    pub preset: Preset,
    /// Reward ablation.
    pub ablation: Ablation,
    /// SINR formula.
    pub interference: Interference,
    /// Seed of the next episode's scenario; further episodes on the same task derive their
    /// seeds from it and the episode id (onboard's rule).
    pub scenario_seed: u64,
    /// How actions are chosen.
    pub exploration: ExplorationMode,
    /// Training episodes end after this many steps, as a truncation (bootstrapped, not a
    /// terminal state; the step cap N_max of the world stays terminal); 0: no limit
    /// (schema 3).
    pub episode_step_limit: u32,
}

/// One arrival record (spec §3.7), as the world model's metrics keep it.
pub use shared::Arrival;

/// Policy versions that acted during an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct PolicyVersions {
    /// Version at the first step.
    pub first: u64,
    /// Version at the last step.
    pub last: u64,
}

/// Metrics of one finished episode (spec §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Episode id.
    pub episode_id: u64,
    /// Actor that flew it.
    pub actor_id: u32,
    /// Task the episode ran under.
    pub task_id: u64,
    /// Policy versions used.
    pub policy_versions: PolicyVersions,
    /// Final outcome.
    pub outcome: Outcome,
    /// Steps taken.
    pub steps: u32,
    /// Number of nodes served.
    pub served: u8,
    /// Served flags in node order.
    pub served_mask: [bool; NODES],
    /// Σ_t Σ_m R_m·δt in bit.
    pub bits: f64,
    /// Σ_t P_total·δt in J.
    pub energy_j: f64,
    /// bits / energy in Mbit/J.
    pub ee_mbit_per_j: f64,
    /// Mean horizontal speed in m/s.
    pub mean_speed_mps: f64,
    /// Undiscounted return Σ_t r_t.
    pub episode_return: f64,
    /// Horizontal speed of every step in m/s.
    pub speeds_mps: Vec<f32>,
    /// Arrival records.
    pub arrivals: Vec<Arrival>,
    /// Curriculum values the episode ran with.
    pub curriculum: Curriculum,
    /// The sender's transition stream when this summary was sent (schema 4), so the server
    /// can count what never reached it, before its first frame and after its last included.
    pub stream: StreamCounters,
}

/// One onboard link's transition stream, counted by its sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct StreamCounters {
    /// Transitions handed to the link since it opened: the stream index after the last one.
    pub sent: u64,
    /// Of those, transitions not delivered (no receiver, or its buffer stayed full).
    pub dropped: u64,
}

/// Latency percentiles in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct LatencyUs {
    /// Median.
    pub p50: f32,
    /// 99th percentile.
    pub p99: f32,
    /// 99.9th percentile.
    pub p999: f32,
    /// Maximum.
    pub max: f32,
}

/// Counters of one side of the link (see [`crate::link`] for their exact meaning).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct LinkCounters {
    /// Transitions handed to the link.
    pub transitions_sent: u64,
    /// Transitions not delivered (no server connected, or its buffer stayed full past the
    /// send timeout); every one is counted here.
    pub transitions_dropped: u64,
    /// Transitions delivered to a server that then died before acknowledging them.
    pub transitions_unacked_at_peer_loss: u64,
    /// Frames (messages of any topic) sent.
    pub frames_sent: u64,
    /// Frames of any reliable topic not delivered (transitions, summaries, commands).
    pub frames_dropped: u64,
    /// Frames received and decoded.
    pub frames_received: u64,
    /// Frames received but rejected (bad header, schema, checksum, decode).
    pub frames_rejected: u64,
    /// Frames the receiver never saw inside a sender's stream (sequence gaps).
    pub frames_lost: u64,
    /// Times the peer was declared dead.
    pub peer_losses: u64,
    /// Loans, sends and receives that iceoryx2 itself failed (not refused frames): each
    /// counted, logged once per operation; the frame is dropped (sends, also counted in
    /// `frames_dropped`) or read as nothing waiting (receives), and the process goes on
    /// (schema 7).
    pub transport_errors: u64,
}

/// Periodic health report of an onboard actor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Telemetry {
    /// Actor id.
    pub actor_id: u32,
    /// Time since the onboard started, in ms.
    pub uptime_ms: u64,
    /// Weights version flying now.
    pub weights_version: u64,
    /// Actor inference latency.
    pub inference_us: LatencyUs,
    /// Control steps that missed their deadline.
    pub deadline_misses: u64,
    /// Weight swaps done.
    pub weight_swaps: u64,
    /// Duration of the last swap (decode, verify, install) in µs.
    pub last_swap_us: f32,
    /// Weight updates rejected (checksum, shape, non-finite, older version).
    pub weights_rejected: u64,
    /// Link counters of the onboard side.
    pub link: LinkCounters,
    /// The last task this daemon refused as unflyable, and why (schema 6).
    pub refused_task: Option<TaskRefusal>,
    /// The run of the newest weights this daemon took ([`RunIdentity::NONE`] before any;
    /// schema 7).
    pub weights_run: RunIdentity,
}

/// A task the daemon cannot fly, and why (the world model's words).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRefusal {
    /// The task's id.
    pub task_id: u64,
    /// Why, cut to [`TaskRefusal::MAX_REASON`] bytes so telemetry stays one small frame.
    pub reason: String,
}

impl TaskRefusal {
    /// Longest reason carried.
    pub const MAX_REASON: usize = 256;

    /// A refusal of `task_id` for `reason`, cut at a character boundary.
    pub fn new(task_id: u64, reason: &str) -> Self {
        let mut end = reason.len().min(Self::MAX_REASON);
        while !reason.is_char_boundary(end) {
            end -= 1;
        }
        TaskRefusal {
            task_id,
            reason: reason[..end].to_string(),
        }
    }
}

/// Which side of the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    /// Edge server (learner).
    Server,
    /// Onboard daemon (actor).
    Onboard,
}

/// Acknowledgement of a transition stream, carried in the server's heartbeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamAck {
    /// Stream (onboard link incarnation) acknowledged.
    pub stream_id: u64,
    /// Every transition below this index was consumed or counted lost by the server.
    pub next_index: u64,
}

/// Liveness beacon, sent both ways every heartbeat period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    /// Sender's role.
    pub role: Role,
    /// Sender's actor id (onboard only).
    pub actor_id: Option<u32>,
    /// Random id of the sending process's link; a new value means the peer restarted.
    pub incarnation: u64,
    /// Milliseconds since that link opened.
    pub uptime_ms: u64,
    /// Transition streams acknowledged (server only).
    pub acks: Vec<StreamAck>,
}

/// Commands and liveness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// Liveness beacon.
    Heartbeat(Heartbeat),
    /// Start (or resume) flying episodes; `actor: None` addresses every actor.
    Start {
        /// Addressee.
        actor: Option<u32>,
    },
    /// Hold after the current step until `Start` (the server's flow control while its
    /// learner catches up); the simulated episode resumes where it was held.
    Stop {
        /// Addressee.
        actor: Option<u32>,
    },
    /// Stop and exit the process.
    Shutdown {
        /// Addressee.
        actor: Option<u32>,
    },
}

impl Control {
    /// Whether a command addressed like this concerns `actor_id`.
    pub fn is_for(&self, actor_id: u32) -> bool {
        match self {
            Control::Heartbeat(_) => true,
            Control::Start { actor } | Control::Stop { actor } | Control::Shutdown { actor } => {
                actor.is_none_or(|a| a == actor_id)
            }
        }
    }
}

#[cfg(test)]
mod wire_order {
    //! The types this crate takes from `shared` encode by variant index and field order, so
    //! their order in `shared` is part of the contract. The golden frames pin one value of
    //! each message; these pin every variant and the field order, so a reordering in `shared`
    //! fails here by name.
    use super::*;
    use crate::actor::HeadKind;
    use crate::weights::Activation;

    fn bytes<T: Serialize>(v: &T) -> Vec<u8> {
        postcard::to_allocvec(v).unwrap()
    }

    #[test]
    fn every_variant_keeps_its_index() {
        let presets = [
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
        let outcomes = [
            Outcome::Running,
            Outcome::Success,
            Outcome::OutOfArea,
            Outcome::Energy,
            Outcome::Timeout,
        ];
        let ablations = [
            Ablation::None,
            Ablation::NoNav,
            Ablation::NoRate,
            Ablation::NoSens,
            Ablation::NoEe,
        ];
        for (i, p) in presets.iter().enumerate() {
            assert_eq!(bytes(p), [i as u8], "{p:?}");
        }
        for (i, o) in outcomes.iter().enumerate() {
            assert_eq!(bytes(o), [i as u8], "{o:?}");
        }
        for (i, a) in ablations.iter().enumerate() {
            assert_eq!(bytes(a), [i as u8], "{a:?}");
        }
        assert_eq!(bytes(&Interference::Paper), [0]);
        assert_eq!(bytes(&Interference::Broadcast), [1]);
        assert_eq!(bytes(&HeadKind::SquashedGaussian), [0]);
        assert_eq!(bytes(&HeadKind::Deterministic), [1]);
        assert_eq!(bytes(&Activation::Relu), [0]);
        assert_eq!(bytes(&ExplorationMode::Stochastic), [0]);
        assert_eq!(
            bytes(&ExplorationMode::MeanPlusNoise { sigma: 0.0 }),
            [1, 0, 0, 0, 0]
        );
        assert_eq!(bytes(&ExplorationMode::Mean), [2]);
        assert_eq!(bytes(&ExplorationMode::Uniform), [3]);
    }

    #[test]
    fn arrival_records_keep_their_field_order() {
        let a = Arrival {
            node: 3,
            value: Some(2.0),
            met: true,
            step: 5,
        };
        let mut want = vec![3, 1];
        want.extend_from_slice(&2.0f64.to_le_bytes());
        want.extend_from_slice(&[1, 5]);
        assert_eq!(bytes(&a), want);
    }
}
