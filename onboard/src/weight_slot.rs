//! Hot swap of the actor's weights between two control steps.
//!
//! The paper's edge-assisted deployment (§III, §IV-B) has the ground server
//! train and periodically push new actor weights; the UAV keeps flying on the
//! weights it has until a validated newer set is ready. This module is the
//! hand-off between the **decoder thread** (receives, validates, builds an
//! [`ActorPolicy`] — allocating, slow, allowed to block) and the **control
//! thread** (steps the policy; must not block, allocate or free).
//!
//! ```text
//!  decoder thread                         control thread
//!  ──────────────                         ──────────────
//!  bytes ─► validate_update ─► ActorPolicy      loop {
//!            │ reject: log + count               if let Some(rec) = slot.take_if_newer(&mut policy, at_boundary) { … }
//!            ▼                                   a = policy.mean_action(&obs)
//!  slot.offer(policy, arrived_at) ─► [pending] ──►  (swap by value, old → [retired])
//!  slot.reclaim() ◄──────────────── [retired]   }
//!    (old weights freed here)
//! ```
//!
//! * The control side only ever `try_lock`s the slot's mutex (never waits)
//!   after a lock-free `pending` flag check, swaps two `ActorPolicy` values
//!   with `mem::swap` (a few pointer-sized moves) and parks the old policy in
//!   the slot's `retired` cell. It never drops a policy, so it never frees.
//! * The decoder side frees the retired policy on its next [`WeightSlot::offer`]
//!   (or [`WeightSlot::reclaim`]) and drops any superseded pending policy.
//! * Only newer versions pass: an offer whose version is `<=` the flying or
//!   pending one is rejected ([`RejectReason::StaleVersion`]); a newer offer
//!   replaces a pending one that has not flown yet (latest wins).
//! * Versions compare within one weights source (one server run): a new source starts a
//!   new epoch ([`WeightSlot::begin_epoch`]), whose versions count as newer than every
//!   version of the epochs before, so a restarted server's version 1 replaces the 133
//!   its predecessor published.
//! * Every rejection is counted ([`RejectCounts`]) and logged with its reason
//!   by [`WeightSlot::submit`]; a rejected update never reaches the flying
//!   policy.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, TryLockError};
use std::time::{Duration, Instant};

use crate::policy::ActorPolicy;
use proto::actor::{ActorError, HeadKind, RejectReason, params_crc32, read_safetensors};

/// When the control loop may switch weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum SwapPolicy {
    /// Between any two steps.
    #[default]
    AnyStep,
    /// Only between episodes (`take_if_newer(…, at_episode_boundary = true)`),
    /// so one episode never mixes two policies.
    EpisodeBoundary,
}

/// An update as the decoder thread received it.
#[derive(Debug, Clone, Copy)]
pub enum ActorUpdate<'a> {
    /// The plain layout of `proto::ActorWeights`.
    Parts {
        /// `[22, hidden…, out]`.
        layer_sizes: &'a [u32],
        /// Head kind.
        head: HeadKind,
        /// Per layer: weight `[out, in]` row-major, then bias.
        params: &'a [f32],
        /// Weights version.
        version: u64,
        /// Declared CRC32 of `params`' LE bytes, to verify here; `None` when
        /// the transport (proto) already verified it.
        crc32: Option<u32>,
    },
    /// A safetensors weights file (must carry the `version` metadata).
    Safetensors(&'a [u8]),
}

impl<'a> ActorUpdate<'a> {
    /// The update a verified wire message carries.
    pub fn from_wire(w: &'a proto::ActorWeights) -> Self {
        // proto verified the checksum already; checking it once more here costs ~30 µs off
        // the control thread and guards against a transport that did not.
        ActorUpdate::Parts {
            layer_sizes: &w.arch.layer_sizes,
            head: w.arch.head,
            params: &w.params,
            version: w.version,
            crc32: Some(w.checksum),
        }
    }
}

/// Why an update was refused.
#[derive(Debug, thiserror::Error)]
pub enum UpdateRejected {
    /// Not newer than what is flying or pending.
    #[error("stale weights version {offered}: version {newest} is already flying or pending")]
    Stale {
        /// Version offered.
        offered: u64,
        /// Newest version the slot knows (flying or pending).
        newest: u64,
    },
    /// Failed validation.
    #[error("invalid actor weights (version {version:?}): {source}")]
    Invalid {
        /// Version, if it could be read.
        version: Option<u64>,
        /// What was wrong.
        source: ActorError,
    },
}

impl UpdateRejected {
    /// Telemetry bucket.
    pub fn reason(&self) -> RejectReason {
        match self {
            UpdateRejected::Stale { .. } => RejectReason::StaleVersion,
            UpdateRejected::Invalid { source, .. } => source.reject_reason(),
        }
    }
}

/// Validates an update and builds its policy, without touching any slot:
/// version must be `> newest_version`, then checksum (if declared),
/// architecture, sizes and finiteness. Runs on the decoder thread.
pub fn validate_update(
    update: &ActorUpdate<'_>,
    newest_version: u64,
) -> Result<ActorPolicy, UpdateRejected> {
    let stale = |offered| {
        (offered <= newest_version).then_some(UpdateRejected::Stale {
            offered,
            newest: newest_version,
        })
    };
    match *update {
        ActorUpdate::Parts {
            layer_sizes,
            head,
            params,
            version,
            crc32,
        } => {
            if let Some(e) = stale(version) {
                return Err(e);
            }
            let invalid = |source| UpdateRejected::Invalid {
                version: Some(version),
                source,
            };
            if let Some(expected) = crc32 {
                let got = params_crc32(params);
                if got != expected {
                    return Err(invalid(ActorError::ChecksumMismatch { expected, got }));
                }
            }
            ActorPolicy::from_parts(layer_sizes, head, params, version).map_err(invalid)
        }
        ActorUpdate::Safetensors(bytes) => {
            let file = read_safetensors(bytes).map_err(|source| UpdateRejected::Invalid {
                version: None,
                source,
            })?;
            let version = file.version;
            if let Some(e) = version.and_then(stale) {
                return Err(e);
            }
            ActorPolicy::from_file(file, None)
                .map_err(|source| UpdateRejected::Invalid { version, source })
        }
    }
}

/// Rejected-update counters (a snapshot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectCounts {
    /// Architecture / sizes / container.
    pub bad_shape: u64,
    /// NaN or infinity.
    pub non_finite: u64,
    /// Checksum mismatch.
    pub bad_checksum: u64,
    /// Not newer than flying/pending.
    pub stale_version: u64,
}

impl RejectCounts {
    /// Sum of all buckets.
    pub fn total(&self) -> u64 {
        self.bad_shape + self.non_finite + self.bad_checksum + self.stale_version
    }
}

/// One completed swap, returned to the control loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwapRecord {
    /// Version that flew before.
    pub from_version: u64,
    /// Version flying now.
    pub to_version: u64,
    /// When the update's message arrived (as given to `offer`).
    pub arrived_at: Instant,
    /// When the control loop took it.
    pub taken_at: Instant,
}

impl SwapRecord {
    /// Message arrival → taken by the control loop. For arrival → first step
    /// on the new weights, take `arrived_at.elapsed()` after that step.
    pub fn arrival_to_take(&self) -> Duration {
        self.taken_at.saturating_duration_since(self.arrived_at)
    }
}

/// Swap counters (a snapshot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SwapStats {
    /// Swaps performed.
    pub swaps: u64,
    /// Arrival → take of the last swap.
    pub last_latency: Duration,
    /// Largest arrival → take so far.
    pub max_latency: Duration,
}

/// Accepted offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Offered {
    /// Version now pending.
    pub version: u64,
    /// A pending version it replaced before it flew, if any.
    pub replaced: Option<u64>,
}

#[derive(Debug)]
struct Pending {
    policy: ActorPolicy,
    arrived_at: Instant,
    /// Epoch the policy was offered in.
    epoch: u64,
}

#[derive(Debug)]
struct SlotState {
    /// Current epoch (bumped by `begin_epoch`): offers are compared as (epoch, version).
    epoch: u64,
    /// Epoch of the flying policy.
    flying_epoch: u64,
    flying_version: u64,
    pending: Option<Pending>,
    /// The policy the control loop swapped out, waiting to be freed by the
    /// decoder side. Invariant: `pending.is_some()` implies `retired.is_none()`
    /// (offer clears `retired` before it sets `pending`; take sets `retired`
    /// only while emptying `pending`).
    retired: Option<ActorPolicy>,
}

/// The single-producer / single-consumer hand-off cell (module docs).
#[derive(Debug)]
pub struct WeightSlot {
    swap_policy: SwapPolicy,
    state: Mutex<SlotState>,
    has_pending: AtomicBool,
    newest_version: AtomicU64,
    flying_version: AtomicU64,
    rejects: [AtomicU64; 4],
    swaps: AtomicU64,
    last_latency_ns: AtomicU64,
    max_latency_ns: AtomicU64,
}

fn reason_index(r: RejectReason) -> usize {
    match r {
        RejectReason::BadShape => 0,
        RejectReason::NonFinite => 1,
        RejectReason::BadChecksum => 2,
        RejectReason::StaleVersion => 3,
    }
}

impl WeightSlot {
    /// A slot for a control loop currently flying `flying_version`.
    pub fn new(flying_version: u64, swap_policy: SwapPolicy) -> Self {
        Self {
            swap_policy,
            state: Mutex::new(SlotState {
                epoch: 0,
                flying_epoch: 0,
                flying_version,
                pending: None,
                retired: None,
            }),
            has_pending: AtomicBool::new(false),
            newest_version: AtomicU64::new(flying_version),
            flying_version: AtomicU64::new(flying_version),
            rejects: Default::default(),
            swaps: AtomicU64::new(0),
            last_latency_ns: AtomicU64::new(0),
            max_latency_ns: AtomicU64::new(0),
        }
    }

    /// Configured swap policy.
    pub fn swap_policy(&self) -> SwapPolicy {
        self.swap_policy
    }

    /// Decoder side, blocking: locks even if the lock is poisoned (nothing
    /// in this module panics while holding it, and the state stays coherent).
    fn lock(&self) -> MutexGuard<'_, SlotState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    // ───────────────────────── decoder side ─────────────────────────

    /// Validates, builds and offers an update in one go; a rejection is
    /// counted and logged (`tracing::warn!`) with its reason and the flying
    /// policy is untouched. Decoder thread.
    pub fn submit(
        &self,
        update: &ActorUpdate<'_>,
        arrived_at: Instant,
    ) -> Result<Offered, UpdateRejected> {
        self.submit_from_run(update, arrived_at, 0)
    }

    /// [`WeightSlot::submit`] for weights that learner run `run_id` published: the policy
    /// carries the id, so what it acts can be attributed to its run. Decoder thread.
    pub fn submit_from_run(
        &self,
        update: &ActorUpdate<'_>,
        arrived_at: Instant,
        run_id: u64,
    ) -> Result<Offered, UpdateRejected> {
        match validate_update(update, self.newest_version()) {
            // `offer` counts and logs its own (stale) rejections.
            Ok(policy) => self.offer(policy.with_run_id(run_id), arrived_at),
            Err(e) => {
                self.reject(&e);
                Err(e)
            }
        }
    }

    fn reject(&self, e: &UpdateRejected) {
        self.record_reject(e.reason());
        tracing::warn!(
            reason = %e.reason(),
            error = %e,
            "actor update rejected; keeping the flying weights"
        );
    }

    /// A new weights source (a restarted or different server run): its versions start
    /// over and count as newer than any of the epochs before. Decoder thread.
    pub fn begin_epoch(&self) {
        let mut st = self.lock();
        st.epoch += 1;
        // what `submit`'s early staleness check compares against, within the new epoch
        self.newest_version.store(0, Ordering::Release);
    }

    /// Offers a built policy to the control loop. Rejected (and counted) if
    /// its (epoch, version) is not newer than both the flying and the pending one.
    /// Frees the previously retired policy and any superseded pending one —
    /// on this (the caller's) thread. Decoder thread; may block briefly.
    pub fn offer(
        &self,
        policy: ActorPolicy,
        arrived_at: Instant,
    ) -> Result<Offered, UpdateRejected> {
        let version = policy.version();
        let (retired, superseded, outcome) = {
            let mut st = self.lock();
            let flying = (st.flying_epoch, st.flying_version);
            let newest_key = st
                .pending
                .as_ref()
                .map_or(flying, |p| (p.epoch, p.policy.version()))
                .max(flying);
            let newest = if newest_key.0 == st.epoch {
                newest_key.1
            } else {
                0
            };
            if (st.epoch, version) <= newest_key {
                drop(st);
                // `policy` is dropped here, off the control thread.
                let e = UpdateRejected::Stale {
                    offered: version,
                    newest,
                };
                self.reject(&e);
                return Err(e);
            }
            let retired = st.retired.take();
            let epoch = st.epoch;
            let superseded = st.pending.replace(Pending {
                policy,
                arrived_at,
                epoch,
            });
            self.newest_version.store(version, Ordering::Release);
            self.has_pending.store(true, Ordering::Release);
            let outcome = Offered {
                version,
                replaced: superseded.as_ref().map(|p| p.policy.version()),
            };
            (retired, superseded, outcome)
        };
        // Freed outside the lock so the control loop's try_lock never misses
        // a step because of a deallocation.
        drop(retired);
        drop(superseded);
        Ok(outcome)
    }

    /// Frees the policy the control loop swapped out, if any (returns it so
    /// the caller decides where it drops). Decoder thread.
    pub fn reclaim(&self) -> Option<ActorPolicy> {
        self.lock().retired.take()
    }

    /// Counts a rejection detected outside this slot (e.g. proto's message
    /// checksum).
    pub fn record_reject(&self, reason: RejectReason) {
        self.rejects[reason_index(reason)].fetch_add(1, Ordering::Relaxed);
    }

    /// Rejection counters.
    pub fn reject_counts(&self) -> RejectCounts {
        let g = |r| self.rejects[reason_index(r)].load(Ordering::Relaxed);
        RejectCounts {
            bad_shape: g(RejectReason::BadShape),
            non_finite: g(RejectReason::NonFinite),
            bad_checksum: g(RejectReason::BadChecksum),
            stale_version: g(RejectReason::StaleVersion),
        }
    }

    /// Newest version flying or pending (what an offer must exceed).
    pub fn newest_version(&self) -> u64 {
        self.newest_version.load(Ordering::Acquire)
    }

    /// Version the control loop flies (as of its last swap).
    pub fn flying_version(&self) -> u64 {
        self.flying_version.load(Ordering::Acquire)
    }

    /// Swap counters.
    pub fn swap_stats(&self) -> SwapStats {
        SwapStats {
            swaps: self.swaps.load(Ordering::Relaxed),
            last_latency: Duration::from_nanos(self.last_latency_ns.load(Ordering::Relaxed)),
            max_latency: Duration::from_nanos(self.max_latency_ns.load(Ordering::Relaxed)),
        }
    }

    // ───────────────────────── control side ─────────────────────────

    /// Between two steps: if a newer policy is pending (and the swap policy
    /// allows it at this point), swaps it into `flying` and returns the
    /// record. Never blocks (a contended lock means "try next step"), never
    /// allocates, never frees (the old policy is parked for the decoder to
    /// free), never panics. Control thread.
    #[inline]
    pub fn take_if_newer(
        &self,
        flying: &mut ActorPolicy,
        at_episode_boundary: bool,
    ) -> Option<SwapRecord> {
        if self.swap_policy == SwapPolicy::EpisodeBoundary && !at_episode_boundary {
            return None;
        }
        if !self.has_pending.load(Ordering::Acquire) {
            return None;
        }
        let mut st = match self.state.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(p)) => p.into_inner(),
            Err(TryLockError::WouldBlock) => return None,
        };
        if st.retired.is_some() {
            // Cannot happen by the invariant; refuse rather than free here.
            return None;
        }
        let pending = st.pending.take();
        self.has_pending.store(false, Ordering::Release);
        let pending = pending?;
        let from_version = flying.version();
        if (pending.epoch, pending.policy.version()) <= (st.flying_epoch, from_version) {
            // Defensive: the caller flies something newer than the slot knew.
            st.retired = Some(pending.policy);
            return None;
        }
        let taken_at = Instant::now();
        let mut incoming = pending.policy;
        std::mem::swap(flying, &mut incoming);
        st.retired = Some(incoming);
        st.flying_version = flying.version();
        st.flying_epoch = pending.epoch;
        drop(st);
        self.flying_version
            .store(flying.version(), Ordering::Release);
        let rec = SwapRecord {
            from_version,
            to_version: flying.version(),
            arrived_at: pending.arrived_at,
            taken_at,
        };
        let ns = u64::try_from(rec.arrival_to_take().as_nanos()).unwrap_or(u64::MAX);
        self.swaps.fetch_add(1, Ordering::Relaxed);
        self.last_latency_ns.store(ns, Ordering::Relaxed);
        self.max_latency_ns.fetch_max(ns, Ordering::Relaxed);
        Some(rec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proto::actor::{ActorMeta, write_safetensors};
    use shared::OBS_DIM;
    use std::sync::Arc;

    const SIZES: [u32; 3] = [22, 8, 14];

    /// Params whose head bias encodes the version, so a torn or mixed policy
    /// would show up in the actions.
    fn params_for(version: u64) -> Vec<f32> {
        let n = 8 * 22 + 8 + 14 * 8 + 14;
        let mut p = vec![0.0f32; n];
        let head_bias = n - 14;
        p[head_bias] = (version % 1000) as f32 / 1000.0;
        p
    }

    fn policy(version: u64) -> ActorPolicy {
        ActorPolicy::from_parts(
            &SIZES,
            HeadKind::SquashedGaussian,
            &params_for(version),
            version,
        )
        .unwrap()
    }

    fn parts(params: &[f32], version: u64) -> ActorUpdate<'_> {
        ActorUpdate::Parts {
            layer_sizes: &SIZES,
            head: HeadKind::SquashedGaussian,
            params,
            version,
            crc32: Some(params_crc32(params)),
        }
    }

    fn action0(p: &mut ActorPolicy) -> f32 {
        p.mean_action(&[0.0; OBS_DIM])[0]
    }

    #[test]
    fn accepted_update_swaps_at_next_step() {
        let slot = WeightSlot::new(1, SwapPolicy::AnyStep);
        let mut flying = policy(1);
        assert!(slot.take_if_newer(&mut flying, false).is_none());
        let t0 = Instant::now();
        let p2 = params_for(2);
        let off = slot.submit(&parts(&p2, 2), t0).unwrap();
        assert_eq!(
            off,
            Offered {
                version: 2,
                replaced: None
            }
        );
        assert_eq!(slot.newest_version(), 2);
        assert_eq!(slot.flying_version(), 1);
        let rec = slot.take_if_newer(&mut flying, false).unwrap();
        assert_eq!((rec.from_version, rec.to_version), (1, 2));
        assert_eq!(rec.arrived_at, t0);
        assert!(rec.taken_at >= t0);
        assert_eq!(flying.version(), 2);
        assert!((action0(&mut flying) - 0.002f32.tanh()).abs() < 1e-7);
        assert_eq!(slot.flying_version(), 2);
        assert_eq!(slot.swap_stats().swaps, 1);
        assert!(slot.take_if_newer(&mut flying, false).is_none());
        // The old policy waits for the decoder to free it.
        assert_eq!(slot.reclaim().map(|p| p.version()), Some(1));
        assert!(slot.reclaim().is_none());
    }

    #[test]
    fn a_new_epoch_accepts_a_restarted_servers_versions() {
        let slot = WeightSlot::new(133, SwapPolicy::AnyStep);
        let mut flying = policy(133);
        let t = Instant::now();
        let e = slot.submit(&parts(&params_for(1), 1), t).unwrap_err();
        assert_eq!(e.reason(), RejectReason::StaleVersion);
        slot.begin_epoch();
        slot.submit(&parts(&params_for(1), 1), t).unwrap();
        let rec = slot.take_if_newer(&mut flying, true).unwrap();
        assert_eq!((rec.from_version, rec.to_version), (133, 1));
        assert_eq!(flying.version(), 1);
        // within the new epoch, versions compare as before
        let e = slot.submit(&parts(&params_for(1), 1), t).unwrap_err();
        assert_eq!(e.reason(), RejectReason::StaleVersion);
        slot.submit(&parts(&params_for(2), 2), t).unwrap();
        assert_eq!(slot.take_if_newer(&mut flying, true).unwrap().to_version, 2);
        // an epoch begun while an old-epoch update is pending: the new one replaces it
        slot.submit(&parts(&params_for(9), 9), t).unwrap();
        slot.begin_epoch();
        let o = slot.submit(&parts(&params_for(3), 3), t).unwrap();
        assert_eq!(o.replaced, Some(9));
        assert_eq!(slot.take_if_newer(&mut flying, true).unwrap().to_version, 3);
    }

    #[test]
    fn rejected_updates_leave_flying_policy_untouched() {
        let slot = WeightSlot::new(5, SwapPolicy::AnyStep);
        let mut flying = policy(5);
        let before = action0(&mut flying);
        let t = Instant::now();

        // Bad shape: wrong obs dim / wrong param count.
        let good = params_for(6);
        let bad_sizes = [21u32, 8, 14];
        let e = slot
            .submit(
                &ActorUpdate::Parts {
                    layer_sizes: &bad_sizes,
                    head: HeadKind::SquashedGaussian,
                    params: &good,
                    version: 6,
                    crc32: None,
                },
                t,
            )
            .unwrap_err();
        assert_eq!(e.reason(), RejectReason::BadShape);
        let e = slot.submit(&parts(&good[1..], 6), t).unwrap_err();
        assert_eq!(e.reason(), RejectReason::BadShape);
        // NaN.
        let mut nan = params_for(6);
        nan[3] = f32::NAN;
        let e = slot.submit(&parts(&nan, 6), t).unwrap_err();
        assert_eq!(e.reason(), RejectReason::NonFinite);
        // Checksum.
        let e = slot
            .submit(
                &ActorUpdate::Parts {
                    layer_sizes: &SIZES,
                    head: HeadKind::SquashedGaussian,
                    params: &good,
                    version: 6,
                    crc32: Some(params_crc32(&good) ^ 1),
                },
                t,
            )
            .unwrap_err();
        assert_eq!(e.reason(), RejectReason::BadChecksum);
        // Older and equal versions, through submit and through offer.
        let old = params_for(4);
        assert_eq!(
            slot.submit(&parts(&old, 4), t).unwrap_err().reason(),
            RejectReason::StaleVersion
        );
        assert_eq!(
            slot.offer(policy(5), t).unwrap_err().reason(),
            RejectReason::StaleVersion
        );
        // Garbage safetensors bytes.
        let e = slot
            .submit(&ActorUpdate::Safetensors(b"not a file"), t)
            .unwrap_err();
        assert_eq!(e.reason(), RejectReason::BadShape);

        assert_eq!(
            slot.reject_counts(),
            RejectCounts {
                bad_shape: 3,
                non_finite: 1,
                bad_checksum: 1,
                stale_version: 2
            }
        );
        assert_eq!(slot.reject_counts().total(), 7);
        assert!(slot.take_if_newer(&mut flying, true).is_none());
        assert_eq!(flying.version(), 5);
        assert_eq!(action0(&mut flying), before);
        assert_eq!(slot.newest_version(), 5);
        assert_eq!(slot.swap_stats().swaps, 0);
    }

    #[test]
    fn pending_is_replaced_by_newer_and_guards_against_older() {
        let slot = WeightSlot::new(1, SwapPolicy::AnyStep);
        let t = Instant::now();
        slot.offer(policy(3), t).unwrap();
        // Older than pending (though newer than flying) is stale.
        assert_eq!(
            slot.offer(policy(2), t).unwrap_err().reason(),
            RejectReason::StaleVersion
        );
        assert_eq!(
            slot.offer(policy(4), t).unwrap(),
            Offered {
                version: 4,
                replaced: Some(3)
            }
        );
        let mut flying = policy(1);
        let rec = slot.take_if_newer(&mut flying, false).unwrap();
        assert_eq!(rec.to_version, 4);
    }

    #[test]
    fn episode_boundary_policy_waits_for_boundary() {
        let slot = WeightSlot::new(1, SwapPolicy::EpisodeBoundary);
        let mut flying = policy(1);
        slot.offer(policy(2), Instant::now()).unwrap();
        assert!(slot.take_if_newer(&mut flying, false).is_none());
        assert_eq!(flying.version(), 1);
        assert!(slot.take_if_newer(&mut flying, true).is_some());
        assert_eq!(flying.version(), 2);
    }

    #[test]
    fn take_does_not_block_while_decoder_holds_lock() {
        let slot = WeightSlot::new(1, SwapPolicy::AnyStep);
        slot.offer(policy(2), Instant::now()).unwrap();
        let mut flying = policy(1);
        let guard = slot.lock();
        assert!(slot.take_if_newer(&mut flying, false).is_none());
        drop(guard);
        assert!(slot.take_if_newer(&mut flying, false).is_some());
    }

    #[test]
    fn safetensors_update_through_submit() {
        let p = params_for(9);
        let bytes = write_safetensors(
            &SIZES,
            HeadKind::SquashedGaussian,
            &p,
            &ActorMeta {
                version: 9,
                learner_step: 1,
                preset: None,
            },
        )
        .unwrap();
        let slot = WeightSlot::new(3, SwapPolicy::AnyStep);
        slot.submit(&ActorUpdate::Safetensors(&bytes), Instant::now())
            .unwrap();
        let mut flying = policy(3);
        assert_eq!(
            slot.take_if_newer(&mut flying, false).unwrap().to_version,
            9
        );
        // Same file again is stale now.
        assert_eq!(
            slot.submit(&ActorUpdate::Safetensors(&bytes), Instant::now())
                .unwrap_err()
                .reason(),
            RejectReason::StaleVersion
        );
    }

    /// Counts heap operations made by the current thread, so the control
    /// path's "no allocation, no free" claim is checked, not just stated.
    mod counting_alloc {
        use std::alloc::{GlobalAlloc, Layout, System};
        use std::cell::Cell;

        thread_local! {
            static OPS: Cell<u64> = const { Cell::new(0) };
        }

        pub struct Counting;

        fn bump() {
            // `try_with`: TLS may be gone during thread teardown.
            let _ = OPS.try_with(|c| c.set(c.get() + 1));
        }

        // SAFETY: forwards to `System`, only adding a thread-local counter.
        unsafe impl GlobalAlloc for Counting {
            unsafe fn alloc(&self, l: Layout) -> *mut u8 {
                bump();
                // SAFETY: same contract as the caller's.
                unsafe { System.alloc(l) }
            }
            unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
                bump();
                // SAFETY: same contract as the caller's.
                unsafe { System.dealloc(p, l) }
            }
            unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
                bump();
                // SAFETY: same contract as the caller's.
                unsafe { System.alloc_zeroed(l) }
            }
            unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
                bump();
                // SAFETY: same contract as the caller's.
                unsafe { System.realloc(p, l, n) }
            }
        }

        #[global_allocator]
        static GLOBAL: Counting = Counting;

        pub fn ops() -> u64 {
            OPS.with(|c| c.get())
        }
    }

    #[test]
    fn control_path_neither_allocates_nor_frees() {
        use crate::policy::KernelKind;
        use proto::actor::PAPER_LAYER_SIZES;
        use shared::ACT_DIM;
        let params = crate::policy::bench::paper_params(3);
        let mk = |v| {
            ActorPolicy::from_parts(&PAPER_LAYER_SIZES, HeadKind::SquashedGaussian, &params, v)
                .unwrap()
        };
        let slot = WeightSlot::new(1, SwapPolicy::AnyStep);
        let mut flying = mk(1);
        let next = mk(2);
        slot.offer(next, Instant::now()).unwrap();
        let obs = [0.25f32; OBS_DIM];
        let noise = [0.5f32; ACT_DIM];
        let (mut m, mut ls) = ([0.0; ACT_DIM], [0.0; ACT_DIM]);
        let kernels = KernelKind::available();
        let before = counting_alloc::ops();
        let mut sink = 0.0f32;
        for step in 0..100 {
            if let Some(rec) = slot.take_if_newer(&mut flying, step % 10 == 0) {
                sink += rec.to_version as f32;
            }
            for &k in &kernels {
                sink += flying.mean_action_with(k, &obs).map_or(0.0, |a| a[0]);
            }
            sink += flying.mean_action(&obs)[0];
            sink += flying.sample_action(&obs, &noise).1;
            flying.forward_raw(&obs, &mut m, &mut ls);
        }
        let after = counting_alloc::ops();
        assert_eq!(after - before, 0, "control path touched the heap");
        // The counter does see this thread's heap traffic.
        drop(std::hint::black_box(vec![1u8; 16]));
        assert!(counting_alloc::ops() >= after + 2);
        assert_eq!(flying.version(), 2);
        assert!(sink.is_finite());
        // The swapped-out policy is freed on the decoder side.
        assert_eq!(slot.reclaim().map(|p| p.version()), Some(1));
    }

    /// Decoder offers versions 2..=N as fast as it can (building each
    /// policy), the control thread steps and swaps. Versions flown must be
    /// strictly increasing, every action must match its version's weights
    /// (no torn policy), the last version must arrive, and every offer must
    /// be accounted for as taken or replaced.
    #[test]
    fn concurrent_offer_take_stress() {
        const N: u64 = 3000;
        let slot = Arc::new(WeightSlot::new(1, SwapPolicy::AnyStep));
        let decoder = {
            let slot = Arc::clone(&slot);
            std::thread::spawn(move || {
                let mut replaced = 0u64;
                for v in 2..=N {
                    let p = params_for(v);
                    let off = slot.submit(&parts(&p, v), Instant::now()).unwrap();
                    replaced += u64::from(off.replaced.is_some());
                    if v % 7 == 0 {
                        drop(slot.reclaim());
                    }
                    if v % 100 == 0 {
                        std::thread::yield_now();
                    }
                }
                replaced
            })
        };
        let mut flying = policy(1);
        let mut taken = 0u64;
        let mut last = 1u64;
        let deadline = Instant::now() + Duration::from_secs(60);
        while flying.version() != N {
            assert!(Instant::now() < deadline, "last version never arrived");
            if let Some(rec) = slot.take_if_newer(&mut flying, false) {
                assert_eq!(rec.from_version, last);
                assert!(rec.to_version > last);
                last = rec.to_version;
                taken += 1;
            }
            let want = ((flying.version() % 1000) as f32 / 1000.0).tanh();
            assert_eq!(
                action0(&mut flying),
                want,
                "torn policy at v{}",
                flying.version()
            );
        }
        let replaced = decoder.join().unwrap();
        assert_eq!(taken + replaced, N - 1, "every offer taken or superseded");
        assert_eq!(slot.swap_stats().swaps, taken);
        assert_eq!(slot.reject_counts().total(), 0);
        assert_eq!(slot.flying_version(), N);
    }
}
