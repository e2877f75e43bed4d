//! Experience replay `D` of Algorithm 1 (paper §IV-B: "the finite FIFO buffer reduces the
//! persistence of transitions generated under substantially earlier curriculum conditions")
//! and the rate limiter that decides when the learner may sample from it.
//!
//! * [`Replay`]: a FIFO ring preallocated at its capacity, one row of `f32` per transition
//!   (`[s (22) | a (7) | r | s' (22) | terminated]`), uniform sampling with the caller's
//!   seeded [`Rng`], fed by any number of actors (the row keeps the policy version for lag
//!   statistics). Transitions are stored as they arrive, without retroactive reward
//!   recomputation (paper §IV-B).
//! * [`RateLimiter`]: Reverb's `SampleToInsertRatio` (Cassirer et al. 2021, arXiv:2102.04736).

use tch::{Device, Tensor};

use crate::rng::Rng;

/// Floats per stored transition.
pub const ROW: usize = 2 * shared::OBS_DIM + shared::ACT_DIM + 2;
const OBS: usize = shared::OBS_DIM;
const ACT: usize = shared::ACT_DIM;
/// Column of the reward.
pub const COL_REWARD: usize = OBS + ACT;
/// First column of `s'`.
pub const COL_NEXT_OBS: usize = OBS + ACT + 1;
/// Column of the terminated flag (1.0: do not bootstrap).
pub const COL_DONE: usize = 2 * OBS + ACT + 1;

/// The FIFO ring.
#[derive(Debug)]
pub struct Replay {
    capacity: usize,
    rows: Vec<f32>,
    versions: Vec<u64>,
    len: usize,
    next: usize,
    inserted: u64,
}

/// A sampled mini-batch on the learner's device: `[B, ROW]` plus views of its columns.
#[derive(Debug)]
pub struct Batch {
    /// All columns, `[B, ROW]`.
    pub data: Tensor,
    /// Oldest and newest policy version in the batch (for lag statistics).
    pub versions: (u64, u64),
    /// The last this many rows are demonstrations (the mission planner's), not the actors'
    /// experience: what a behaviour-cloning term learns from. 0 in a plain replay batch.
    pub demos: i64,
    /// Of those, the last this many are radio labels on the actor's own path: their flight
    /// is the actor's, so only their radio (a3 … a6) is cloned.
    pub radio_only: i64,
}

impl Batch {
    /// Builds a batch from rows laid out as in [`Replay`] (`rows.len() = B · ROW`).
    pub fn from_rows(rows: &[f32], device: Device) -> Self {
        let b = (rows.len() / ROW) as i64;
        Self {
            data: Tensor::from_slice(rows)
                .view([b, ROW as i64])
                .to_device(device),
            versions: (0, 0),
            demos: 0,
            radio_only: 0,
        }
    }
    /// Batch size B.
    pub fn len(&self) -> i64 {
        self.data.size()[0]
    }
    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `s`, `[B, 22]`.
    pub fn obs(&self) -> Tensor {
        self.data.narrow(1, 0, OBS as i64)
    }
    /// `[s, a]`, `[B, 29]` (the critics' input, adjacent columns: no copy).
    pub fn obs_action(&self) -> Tensor {
        self.data.narrow(1, 0, (OBS + ACT) as i64)
    }
    /// `a`, `[B, 7]`.
    pub fn action(&self) -> Tensor {
        self.data.narrow(1, OBS as i64, ACT as i64)
    }
    /// `r`, `[B, 1]`.
    pub fn reward(&self) -> Tensor {
        self.data.narrow(1, COL_REWARD as i64, 1)
    }
    /// `s'`, `[B, 22]`.
    pub fn next_obs(&self) -> Tensor {
        self.data.narrow(1, COL_NEXT_OBS as i64, OBS as i64)
    }
    /// Terminated flag, `[B, 1]`.
    pub fn done(&self) -> Tensor {
        self.data.narrow(1, COL_DONE as i64, 1)
    }
}

/// Contents of a [`Replay`] for checkpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayState {
    /// Ring capacity.
    pub capacity: usize,
    /// Filled rows (`len · ROW` floats, ring order as stored).
    pub rows: Vec<f32>,
    /// Policy versions of the filled rows.
    pub versions: Vec<u64>,
    /// Write position.
    pub next: usize,
    /// Transitions inserted since the start of the run.
    pub inserted: u64,
}

/// Why a replay state or transition was refused.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A restored state does not fit this ring.
    #[error("replay state does not fit: {0}")]
    BadState(String),
    /// A transition holds NaN or ±∞ (it is not stored).
    #[error("transition with a non-finite value in column {column}")]
    NonFinite {
        /// Row column of the first bad value.
        column: usize,
    },
}

impl Replay {
    /// A ring of `capacity` transitions, allocated now.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            rows: vec![0.0; capacity * ROW],
            versions: vec![0; capacity],
            len: 0,
            next: 0,
            inserted: 0,
        }
    }

    /// Capacity in transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    /// Stored transitions (≤ capacity).
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Transitions inserted since the start of the run (including overwritten ones).
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Stores one transition, overwriting the oldest when full. `terminated` is the MDP end
    /// (no bootstrap); a truncation (time limit, stop command) must be passed as `false`.
    pub fn push(
        &mut self,
        obs: &[f32; OBS],
        action: &[f32; ACT],
        reward: f32,
        next_obs: &[f32; OBS],
        terminated: bool,
        policy_version: u64,
    ) -> Result<(), ReplayError> {
        let mut row = [0.0f32; ROW];
        row[..OBS].copy_from_slice(obs);
        row[OBS..OBS + ACT].copy_from_slice(action);
        row[COL_REWARD] = reward;
        row[COL_NEXT_OBS..COL_NEXT_OBS + OBS].copy_from_slice(next_obs);
        row[COL_DONE] = if terminated { 1.0 } else { 0.0 };
        if let Some(column) = row.iter().position(|v| !v.is_finite()) {
            return Err(ReplayError::NonFinite { column });
        }
        self.rows[self.next * ROW..(self.next + 1) * ROW].copy_from_slice(&row);
        self.versions[self.next] = policy_version;
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.inserted += 1;
        Ok(())
    }

    /// Stores a wire transition (reward = `reward.total`; bootstraps through truncations).
    pub fn push_transition(&mut self, t: &proto::Transition) -> Result<(), ReplayError> {
        self.push(
            &t.obs,
            &t.action,
            t.reward.total,
            &t.next_obs,
            t.terminated,
            t.policy_version,
        )
    }

    /// Draws `n` rows uniformly with replacement into `out` (resized to `n · ROW`), returns
    /// the oldest and newest policy version drawn. Empty replay: `out` is left empty.
    pub fn sample_rows(&self, rng: &mut Rng, n: usize, out: &mut Vec<f32>) -> (u64, u64) {
        out.clear();
        if self.len == 0 {
            return (0, 0);
        }
        out.reserve(n * ROW);
        let (mut lo, mut hi) = (u64::MAX, 0);
        for _ in 0..n {
            let i = rng.below(self.len as u64) as usize;
            out.extend_from_slice(&self.rows[i * ROW..(i + 1) * ROW]);
            lo = lo.min(self.versions[i]);
            hi = hi.max(self.versions[i]);
        }
        (lo, hi)
    }

    /// [`Replay::sample_rows`] as a [`Batch`] on `device`.
    pub fn sample(&self, rng: &mut Rng, n: usize, device: Device, buf: &mut Vec<f32>) -> Batch {
        let versions = self.sample_rows(rng, n, buf);
        let mut b = Batch::from_rows(buf, device);
        b.versions = versions;
        b
    }

    /// A copy of the contents, for checkpoints.
    pub fn state(&self) -> ReplayState {
        ReplayState {
            capacity: self.capacity,
            rows: self.rows[..self.len * ROW].to_vec(),
            versions: self.versions[..self.len].to_vec(),
            next: self.next,
            inserted: self.inserted,
        }
    }

    /// Restores a [`Replay::state`] into this (same capacity) ring.
    pub fn restore(&mut self, s: &ReplayState) -> Result<(), ReplayError> {
        let len = s.versions.len();
        if s.capacity != self.capacity {
            return Err(ReplayError::BadState(format!(
                "checkpoint capacity {} but replay_capacity is {}",
                s.capacity, self.capacity
            )));
        }
        if s.rows.len() != len * ROW || len > self.capacity || s.next >= self.capacity.max(1) {
            return Err(ReplayError::BadState(format!(
                "{} floats and {len} versions (row of {ROW}), next = {}",
                s.rows.len(),
                s.next
            )));
        }
        if (len < self.capacity && s.next != len) || (s.inserted as u128) < len as u128 {
            return Err(ReplayError::BadState(format!(
                "len {len}, next {}, inserted {} are inconsistent",
                s.next, s.inserted
            )));
        }
        self.rows[..len * ROW].copy_from_slice(&s.rows);
        self.versions[..len].copy_from_slice(&s.versions);
        self.len = len;
        self.next = s.next;
        self.inserted = s.inserted;
        Ok(())
    }
}

/// Reverb's `SampleToInsertRatio` limiter, counted in transitions.
///
/// With `spi` samples per insert, `min_size` inserts before any sampling, and an error
/// buffer `e`: sampling `n` is allowed iff `inserts ≥ min_size` and
/// `samples + n ≤ (inserts − min_size)·spi + e`; inserting `n` is allowed iff
/// `inserts + n ≤ min_size`, or `(inserts + n − min_size)·spi − samples ≤ e`, or the learner
/// cannot sample one batch now. So the learner waits instead of over-training on a slow
/// actor, and a learner that falls more than `e` behind tells the transport to hold back its
/// actors ([`RateLimiter::can_insert`] is advisory: UAVs are not blocked, but the lag is
/// visible and bounded by policy).
///
/// The last clause is what keeps the two sides from refusing each other: without it a
/// message of `n` transitions with `n·spi > 2e − batch` (380 transitions at UTD 0.05, batch
/// 256 and a tolerance of 10 batches) could never be inserted while the learner waited for
/// data. Reverb avoids the same dead zone by requiring a wide enough error buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimiter {
    samples_per_insert: f64,
    min_size: u64,
    error_buffer: f64,
    /// Samples of one learner update (the batch): an insert is never refused while the
    /// learner cannot draw this many.
    sample_size: u64,
    inserts: u64,
    samples: u64,
}

impl RateLimiter {
    /// A limiter with Reverb's three parameters (`samples_per_insert > 0`,
    /// `error_buffer ≥ 0`) and the learner's batch (`sample_size`).
    pub fn new(
        samples_per_insert: f64,
        min_size: u64,
        error_buffer: f64,
        sample_size: u64,
    ) -> Self {
        Self {
            samples_per_insert,
            min_size,
            error_buffer,
            sample_size,
            inserts: 0,
            samples: 0,
        }
    }

    /// The learner's limiter: `updates_per_insert · batch` samples per insert, warm-up as the
    /// minimum size, a tolerance of `tolerance_updates` batches.
    pub fn for_learner(cfg: &crate::config::LearnerConfig) -> Self {
        let b = cfg.batch_size as f64;
        Self::new(
            cfg.updates_per_insert * b,
            cfg.warmup_steps.max(cfg.batch_size as u64),
            cfg.rate_tolerance_updates * b,
            cfg.batch_size as u64,
        )
    }

    /// Records `n` inserted transitions.
    pub fn on_insert(&mut self, n: u64) {
        self.inserts += n;
    }
    /// Records `n` sampled transitions.
    pub fn on_sample(&mut self, n: u64) {
        self.samples += n;
    }
    /// Whether `n` more samples stay within the ratio.
    pub fn can_sample(&self, n: u64) -> bool {
        self.inserts >= self.min_size
            && (self.samples + n) as f64
                <= (self.inserts - self.min_size) as f64 * self.samples_per_insert
                    + self.error_buffer
    }
    /// Whether `n` more inserts stay within the ratio, or are needed because the learner
    /// cannot sample a batch now (advisory, see the type docs).
    pub fn can_insert(&self, n: u64) -> bool {
        let after = self.inserts.saturating_add(n);
        after <= self.min_size
            || (after - self.min_size) as f64 * self.samples_per_insert - self.samples as f64
                <= self.error_buffer
            || !self.can_sample(self.sample_size)
    }
    /// Ends the warm-up at `inserts` transitions: the ratio counts only data inserted from
    /// now on. A free-running actor overshoots the warm-up size while the first update
    /// runs; without this the overshoot would be a debt of updates that holds the actors
    /// back for minutes.
    pub fn rebase_warmup(&mut self, inserts: u64) {
        self.min_size = self.min_size.max(inserts);
    }
    /// Whether the minimum size has not been reached yet (actors act uniformly at random).
    pub fn in_warmup(&self) -> bool {
        self.inserts < self.min_size
    }
    /// Inserts needed before the first sample (the warm-up, after any rebase).
    pub fn min_size(&self) -> u64 {
        self.min_size
    }
    /// `(inserts, samples)` so far.
    pub fn counters(&self) -> (u64, u64) {
        (self.inserts, self.samples)
    }
    /// Restores counters from a checkpoint.
    pub fn set_counters(&mut self, inserts: u64, samples: u64) {
        self.inserts = inserts;
        self.samples = samples;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push(r: &mut Replay, x: f32, version: u64) {
        r.push(&[x; OBS], &[x; ACT], x, &[x; OBS], false, version)
            .unwrap();
    }

    #[test]
    fn ring_is_fifo_and_keeps_capacity() {
        let mut r = Replay::new(3);
        for i in 0..5 {
            push(&mut r, i as f32, i);
        }
        assert_eq!((r.len(), r.inserted()), (3, 5));
        // Slots: [3, 4, 2]; 0 and 1 were overwritten first.
        let mut firsts: Vec<f32> = (0..3).map(|i| r.rows[i * ROW]).collect();
        firsts.sort_by(f32::total_cmp);
        assert_eq!(firsts, [2.0, 3.0, 4.0]);
    }

    #[test]
    fn sampling_is_uniform_and_seeded() {
        let mut r = Replay::new(4);
        for i in 0..4 {
            push(&mut r, i as f32, 10 + i);
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        r.sample_rows(&mut Rng::new(1), 8000, &mut a);
        let v = r.sample_rows(&mut Rng::new(1), 8000, &mut b);
        assert_eq!(a, b);
        assert_eq!(v, (10, 13));
        let mut counts = [0usize; 4];
        for row in a.chunks(ROW) {
            counts[row[0] as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (1800..2200).contains(&c)),
            "{counts:?}"
        );
    }

    #[test]
    fn batch_columns_are_the_right_slices() {
        let mut r = Replay::new(2);
        r.push(&[1.0; OBS], &[2.0; ACT], 3.0, &[4.0; OBS], true, 0)
            .unwrap();
        let mut buf = Vec::new();
        let b = r.sample(&mut Rng::new(0), 1, Device::Cpu, &mut buf);
        let get = |t: Tensor| Vec::<f32>::try_from(&t.contiguous().view([-1])).unwrap();
        assert_eq!(get(b.obs()), vec![1.0; OBS]);
        assert_eq!(get(b.action()), vec![2.0; ACT]);
        assert_eq!(get(b.reward()), vec![3.0]);
        assert_eq!(get(b.next_obs()), vec![4.0; OBS]);
        assert_eq!(get(b.done()), vec![1.0]);
        assert_eq!(b.obs_action().size(), [1, 29]);
    }

    #[test]
    fn non_finite_transitions_are_refused() {
        let mut r = Replay::new(2);
        let err = r.push(&[0.0; OBS], &[0.0; ACT], f32::NAN, &[0.0; OBS], false, 0);
        assert!(matches!(
            err,
            Err(ReplayError::NonFinite { column: COL_REWARD })
        ));
        assert_eq!(r.len(), 0);
    }

    #[test]
    fn state_round_trip_and_refusals() {
        let mut r = Replay::new(3);
        for i in 0..4 {
            push(&mut r, i as f32, i);
        }
        let s = r.state();
        let mut r2 = Replay::new(3);
        r2.restore(&s).unwrap();
        assert_eq!(r2.state(), s);
        assert!(Replay::new(4).restore(&s).is_err());
        let mut bad = s.clone();
        bad.rows.pop();
        assert!(r2.restore(&bad).is_err());
    }

    #[test]
    fn rate_limiter_keeps_the_ratio_within_tolerance() {
        // 1 update of 4 samples per insert, min size 10, tolerance 2 updates (8 samples).
        let mut l = RateLimiter::new(4.0, 10, 8.0, 4);
        l.on_insert(9);
        assert!(l.in_warmup() && !l.can_sample(4));
        l.on_insert(1);
        // inserts − min = 0 → allowed samples ≤ 0·4 + 8: two updates ahead of data.
        assert!(l.can_sample(4));
        l.on_sample(8);
        assert!(!l.can_sample(4), "a slow actor must not be over-trained on");
        l.on_insert(1);
        assert!(l.can_sample(4));
        l.on_sample(4);
        assert!(!l.can_sample(4));
        // A fast actor: 3 more inserts without samples → (14 − 10)·4 − 12 = 4 ≤ 8: fine;
        // 2 more → 6·4 − 12 = 12 > 8: the learner is behind, inserts are over the limit.
        l.on_insert(3);
        assert!(l.can_insert(0) && !l.can_insert(2));
        // Over a long run the sample/insert ratio converges to 4.
        let mut l = RateLimiter::new(4.0, 10, 8.0, 4);
        for _ in 0..10_000 {
            l.on_insert(1);
            while l.can_sample(4) {
                l.on_sample(4);
            }
        }
        let (i, s) = l.counters();
        let ratio = s as f64 / (i - 10) as f64;
        assert!((ratio - 4.0).abs() < 1e-3, "{ratio}");
    }

    proptest::proptest! {
        /// Whatever the ratio, batch, tolerance and message size, the limiter never refuses
        /// both sides at once: either the actors may insert the next message or the learner
        /// may sample (the stall of issue 14: a UTD-0.05 learner waited for data that its
        /// limiter would not let in).
        #[test]
        fn inserts_and_samples_are_never_both_refused(
            updates_per_insert in 0.001f64..4.0,
            batch in 1u64..1024,
            tolerance_updates in 1.0f64..200.0,
            min_size in 0u64..10_000,
            message in 0u64..100_000,
            inserts in 0u64..10_000_000,
            sample_batches in 0u64..1_000_000,
        ) {
            let b = batch as f64;
            let mut l = RateLimiter::new(updates_per_insert * b, min_size, tolerance_updates * b, batch);
            l.set_counters(inserts, sample_batches * batch);
            proptest::prop_assert!(l.can_insert(message) || l.can_sample(batch));
        }
    }
}
