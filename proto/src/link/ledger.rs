//! The onboard side's account of its transition stream: what was delivered, what the server
//! acknowledged, what was dropped. Pure bookkeeping (no I/O), shared by the sender and the
//! liveness thread behind one mutex.
//!
//! Why ranges: a frame dropped between two delivered ones (a full receive buffer) lies
//! inside the delivered span. Counting the span as "unacknowledged" when the server dies
//! would count that frame twice, once as dropped and once as lost with the server.

use std::collections::VecDeque;

/// Stream indices `[accounted_end, delivered_end)` are delivered but not acknowledged, less
/// the dropped ranges inside them.
#[derive(Debug, Default, Clone, PartialEq)]
pub(crate) struct SendLedger {
    /// Index after the last delivered transition.
    delivered_end: u64,
    /// Every transition below this is acknowledged or counted lost.
    accounted_end: u64,
    /// Dropped index ranges `[first, end)` at or above `accounted_end`, ascending, merged
    /// where adjacent (so a long outage is one range).
    dropped: VecDeque<(u64, u64)>,
    /// Transitions delivered to a server that died before acknowledging them.
    unacked_lost: u64,
    /// The last such loss, as the index range it covered (drops inside it excluded from the
    /// count, not from the range).
    last_loss: Option<(u64, u64)>,
    /// A server was declared dead and none has been heard since.
    server_lost: bool,
}

impl SendLedger {
    /// Transitions `[first, end)` reached the server's receive buffer.
    pub fn delivered(&mut self, end: u64) {
        self.delivered_end = self.delivered_end.max(end);
    }

    /// Transitions `[first, first + n)` were dropped (and are counted as such elsewhere).
    pub fn dropped(&mut self, first: u64, n: u64) {
        if n == 0 || first + n <= self.accounted_end {
            return;
        }
        let first = first.max(self.accounted_end);
        match self.dropped.back_mut() {
            Some(last) if last.1 == first => last.1 = first + n,
            _ => self.dropped.push_back((first, first + n)),
        }
    }

    /// The server consumed the stream up to `next_index`.
    pub fn acknowledged(&mut self, next_index: u64) {
        if next_index > self.accounted_end {
            self.accounted_end = next_index;
            self.prune();
        }
    }

    /// Delivered transitions not yet acknowledged (drops excluded).
    pub fn unacked(&self) -> u64 {
        let span = self.delivered_end.saturating_sub(self.accounted_end);
        span - self.dropped_within(self.accounted_end, self.delivered_end)
    }

    /// The server died: what it had not acknowledged is lost with it. Returns how many.
    pub fn peer_lost(&mut self) -> u64 {
        let n = self.unacked();
        if self.delivered_end > self.accounted_end {
            self.last_loss = Some((self.accounted_end, self.delivered_end));
            self.accounted_end = self.delivered_end;
            self.prune();
        }
        self.unacked_lost += n;
        self.server_lost = true;
        n
    }

    /// Whether the last server was declared dead and none has been heard since: sends then
    /// go nowhere a live server would read them.
    pub fn server_lost(&self) -> bool {
        self.server_lost
    }

    /// A live server's heartbeat arrived.
    pub fn server_heard(&mut self) {
        self.server_lost = false;
    }

    /// Total counted as lost with dead servers.
    pub fn unacked_lost(&self) -> u64 {
        self.unacked_lost
    }

    /// Index range of the last loss to a dead server.
    pub fn last_loss(&self) -> Option<(u64, u64)> {
        self.last_loss
    }

    fn dropped_within(&self, lo: u64, hi: u64) -> u64 {
        self.dropped
            .iter()
            .map(|&(a, b)| b.min(hi).saturating_sub(a.max(lo)))
            .sum()
    }

    fn prune(&mut self) {
        while let Some(front) = self.dropped.front_mut() {
            if front.1 <= self.accounted_end {
                self.dropped.pop_front();
            } else {
                front.0 = front.0.max(self.accounted_end);
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_drop_between_deliveries_is_not_also_lost_with_the_server() {
        let mut l = SendLedger::default();
        l.delivered(32);
        l.dropped(32, 32); // receive buffer full
        l.delivered(96);
        l.acknowledged(16);
        assert_eq!(l.unacked(), 96 - 16 - 32);
        assert_eq!(l.peer_lost(), 48);
        assert_eq!(l.last_loss(), Some((16, 96)));
        assert_eq!(l.unacked(), 0);
        // after the loss, drops while no server runs, then a new server acks
        l.dropped(96, 64);
        l.delivered(192);
        assert_eq!(l.unacked(), 32);
        l.acknowledged(192);
        assert_eq!(l.unacked(), 0);
        assert_eq!(l.unacked_lost(), 48);
    }

    #[test]
    fn a_long_outage_stays_one_range() {
        let mut l = SendLedger::default();
        for i in 0..10_000u64 {
            l.dropped(i * 32, 32);
        }
        assert_eq!(l.dropped.len(), 1);
    }

    #[derive(Clone, Copy, PartialEq)]
    enum Fate {
        Unacked,
        Dropped,
        Acked,
        Lost,
    }

    proptest! {
        /// Against a per-transition model: every transition is exactly one of unacknowledged,
        /// dropped, acknowledged or lost with a dead server, and the ledger's counts agree.
        #[test]
        fn every_transition_is_counted_once(ops in proptest::collection::vec((0u8..4, 1u64..64), 1..200)) {
            let mut l = SendLedger::default();
            let mut fate = Vec::<Fate>::new();
            let mut lost = 0u64;
            for (op, n) in ops {
                let next = fate.len() as u64;
                match op {
                    0 => {
                        l.delivered(next + n);
                        fate.extend(std::iter::repeat_n(Fate::Unacked, n as usize));
                    }
                    1 => {
                        l.dropped(next, n);
                        fate.extend(std::iter::repeat_n(Fate::Dropped, n as usize));
                    }
                    2 => {
                        // a server acknowledges some prefix of what was sent
                        let a = (l.accounted_end + n).min(next);
                        l.acknowledged(a);
                        for f in &mut fate[..a as usize] {
                            if *f == Fate::Unacked {
                                *f = Fate::Acked;
                            }
                        }
                    }
                    _ => {
                        let mut k = 0;
                        for f in &mut fate {
                            if *f == Fate::Unacked {
                                *f = Fate::Lost;
                                k += 1;
                            }
                        }
                        prop_assert_eq!(l.peer_lost(), k);
                        lost += k;
                    }
                }
                let unacked = fate.iter().filter(|f| **f == Fate::Unacked).count() as u64;
                prop_assert_eq!(l.unacked(), unacked);
                prop_assert_eq!(l.unacked_lost(), lost);
            }
        }
    }
}
