//! In-process link tests (both ends in one process; the cross-process tests are in
//! `tests/it/link.rs`).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::*;
use crate::samples;
use crate::{Control, EpisodeSummary, StreamCounters};

fn cfg(name: &str) -> LinkConfig {
    let fleet = Fleet::new(format!("ut-{name}-{}", std::process::id())).unwrap();
    let mut c = LinkConfig::new(fleet);
    c.heartbeat_period = Duration::from_millis(20);
    c.peer_deadline = Duration::from_millis(200);
    c.weights_refresh = Duration::from_millis(20);
    c
}

struct Teardown(Fleet);
impl Drop for Teardown {
    fn drop(&mut self) {
        remove_fleet_files(&self.0);
    }
}

fn until(deadline: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + deadline;
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

#[test]
fn in_process_round_trip_of_every_kind() {
    let c = cfg("rt").with_actor(1);
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap();
    let mut onboard = OnboardLink::open(&c).unwrap();
    let got = Arc::new(Mutex::new(Vec::new()));
    let g2 = got.clone();
    let wt = spawn_weights_receiver(&c, move |w, _| g2.lock().unwrap().push(w.version)).unwrap();

    assert!(until(Duration::from_secs(2), || server.any_onboard_alive()
        && onboard.server_alive()));

    let ts: Vec<_> = (0..100).map(|i| samples::transition(1, 0, i)).collect();
    let rep = onboard.send_transitions(&ts).unwrap();
    assert_eq!(
        rep,
        SendReport {
            delivered: 100,
            dropped: 0
        }
    );
    assert!(server.wait(Duration::from_secs(1)));
    let mut out = Vec::new();
    assert!(until(Duration::from_secs(1), || {
        server.drain_transitions(&mut out).unwrap();
        out.len() == 100
    }));
    assert_eq!(out, ts);

    assert_eq!(
        onboard.stream_counters(),
        StreamCounters {
            sent: 100,
            dropped: 0
        }
    );
    let summary = EpisodeSummary {
        stream: onboard.stream_counters(),
        ..samples::summary()
    };
    assert_eq!(onboard.send_summary(&summary).unwrap(), Delivery::Delivered);
    assert_eq!(
        onboard.send_telemetry(&samples::telemetry()).unwrap(),
        Delivery::Delivered
    );
    assert_eq!(server.try_recv_summary().unwrap(), Some(summary));
    assert_eq!(
        server.try_recv_telemetry().unwrap(),
        Some(samples::telemetry())
    );

    server.publish_task(samples::task());
    assert!(onboard.wait(Duration::from_secs(1)));
    assert_eq!(onboard.try_recv_task().unwrap(), Some(samples::task()));
    server
        .send_command(&Control::Start { actor: Some(1) })
        .unwrap();
    server
        .send_command(&Control::Stop { actor: Some(2) })
        .unwrap();
    server
        .send_command(&Control::Shutdown { actor: None })
        .unwrap();
    assert!(onboard.wait(Duration::from_secs(1)));
    assert_eq!(
        onboard.try_recv_command().unwrap(),
        Some(Control::Start { actor: Some(1) })
    );
    assert_eq!(
        onboard.try_recv_command().unwrap(),
        Some(Control::Shutdown { actor: None })
    );

    server.publish_weights(samples::weights_paper(11));
    assert!(until(Duration::from_secs(2), || got
        .lock()
        .unwrap()
        .contains(&11)));
    assert_eq!(wt.rejected(), 0);

    // acks reach the onboard
    assert!(until(Duration::from_secs(2), || onboard
        .transitions_unacked()
        == 0));
    let sc = server.counters();
    assert_eq!(
        (
            sc.transitions_received,
            sc.transitions_lost,
            sc.frames_rejected
        ),
        (100, 0, 0)
    );
    let oc = onboard.counters();
    assert_eq!((oc.transitions_sent, oc.transitions_dropped), (100, 0));
}

#[test]
fn late_joining_weights_receiver_gets_current_weights() {
    let c = cfg("late");
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap();
    server.publish_weights(samples::weights_paper(5));
    std::thread::sleep(Duration::from_millis(50));
    let t0 = Instant::now();
    let mut rx = WeightsReceiver::open(&c).unwrap();
    let w = rx
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("weights within the refresh period");
    assert_eq!(w.version, 5);
    assert!(
        t0.elapsed() < Duration::from_millis(500),
        "{:?}",
        t0.elapsed()
    );
}

#[test]
fn full_transition_buffer_drops_and_counts_within_the_timeout() {
    let mut c = cfg("full").with_actor(3);
    c.send_timeout = Duration::from_millis(2);
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap(); // never drains
    let mut onboard = OnboardLink::open(&c).unwrap();
    let ts: Vec<_> = (0..32).map(|i| samples::transition(3, 0, i)).collect();
    let t0 = Instant::now();
    let mut rep = SendReport::default();
    for _ in 0..300 {
        let r = onboard.send_transitions(&ts).unwrap();
        rep.delivered += r.delivered;
        rep.dropped += r.dropped;
    }
    // the buffer holds 256 frames; the rest are dropped, one timeout at most in total
    assert_eq!(rep.delivered, 256 * 32);
    assert_eq!(rep.dropped, 44 * 32);
    assert!(
        t0.elapsed() < Duration::from_millis(500),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(onboard.counters().transitions_dropped, 44 * 32);
    // the server sees every delivered frame; once it drains, new frames go through and the
    // gap is counted as lost on its side too
    let mut out = Vec::new();
    server.drain_transitions(&mut out).unwrap();
    assert_eq!(out.len(), 256 * 32);
    assert_eq!(onboard.send_transitions(&ts).unwrap().delivered, 32);
    assert!(until(Duration::from_secs(1), || {
        server.drain_transitions(&mut out).unwrap();
        out.len() == 257 * 32
    }));
    assert_eq!(server.counters().transitions_lost, 44 * 32);
}

#[test]
fn foreign_schema_and_garbage_are_refused_with_named_errors() {
    let c = cfg("raw");
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap();
    let mut inj = RawInjector::open(&c, "transitions").unwrap();
    let mut f = crate::wire::encode(&samples::transition_batch(), 0, 9).unwrap();
    let foreign = crate::SCHEMA_VERSION + 1;
    f[4..6].copy_from_slice(&foreign.to_le_bytes());
    inj.send(&f).unwrap();
    inj.send(b"not a frame at all").unwrap();
    let e = server.try_recv_transitions().unwrap_err();
    assert!(
        e.to_string().contains(&format!(
            "peer sends schema version {foreign}, this build speaks version {}",
            crate::SCHEMA_VERSION
        )),
        "{e}"
    );
    let e = server.try_recv_transitions().unwrap_err();
    assert!(
        matches!(
            e,
            LinkError::Rejected {
                source: crate::DecodeError::BadMagic { .. },
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(server.try_recv_transitions().unwrap(), None);
    assert_eq!(server.counters().frames_rejected, 2);
}

#[test]
fn fleets_are_isolated() {
    let a = cfg("iso-a").with_actor(1);
    let b = cfg("iso-b").with_actor(1);
    let _ta = Teardown(a.fleet.clone());
    let _tb = Teardown(b.fleet.clone());
    let mut sa = ServerLink::open(&a).unwrap();
    let mut ob = OnboardLink::open(&b).unwrap();
    assert_eq!(
        ob.send_transition(&samples::transition(1, 0, 0)).unwrap(),
        Delivery::NoReceiver
    );
    assert_eq!(sa.try_recv_transitions().unwrap(), None);
    assert_eq!(ob.counters().transitions_dropped, 1);
}

/// What a sender reports in its summaries counts as lost when it never arrived: the tail
/// after the last frame the server saw, and at least what the sender says it dropped.
#[test]
fn summaries_make_losses_after_the_last_frame_visible() {
    let c = cfg("tail").with_actor(2);
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap();
    let mut onboard = OnboardLink::open(&c).unwrap();
    let ts: Vec<_> = (0..64).map(|i| samples::transition(2, 0, i)).collect();
    assert_eq!(onboard.send_transitions(&ts).unwrap().delivered, 64);
    let mut out = Vec::new();
    assert!(until(Duration::from_secs(1), || {
        server.drain_transitions(&mut out).unwrap();
        out.len() == 64
    }));
    assert_eq!(server.counters().transitions_lost, 0);
    // The sender says it sent 100 (36 never came) and could not deliver 10 of them.
    let s = EpisodeSummary {
        actor_id: 2,
        stream: StreamCounters {
            sent: 100,
            dropped: 10,
        },
        ..samples::summary()
    };
    onboard.send_summary(&s).unwrap();
    assert!(until(Duration::from_secs(1), || server
        .try_recv_summary()
        .unwrap()
        .is_some()));
    let sc = server.counters();
    assert_eq!(
        (sc.transitions_lost, sc.transitions_dropped_onboard),
        (36, 10)
    );
    // A sender's own count is a floor even when the server saw no gap.
    let s = EpisodeSummary {
        stream: StreamCounters {
            sent: 64,
            dropped: 50,
        },
        ..s
    };
    onboard.send_summary(&s).unwrap();
    assert!(until(Duration::from_secs(1), || server
        .try_recv_summary()
        .unwrap()
        .is_some()));
    assert_eq!(server.counters().transitions_lost, 50);
}

/// The send window: a live server that acknowledges nothing holds the sender before its
/// receive buffer could overflow; acks release it.
#[test]
fn send_window_fills_without_acks_and_empties_with_them() {
    let c = cfg("window").with_actor(4);
    let _t = Teardown(c.fleet.clone());
    let mut server = ServerLink::open(&c).unwrap();
    let mut onboard = OnboardLink::open(&c).unwrap();
    assert!(until(Duration::from_secs(2), || onboard.server_alive()));
    let ts: Vec<_> = (0..32).map(|i| samples::transition(4, 0, i)).collect();
    let mut sent = 0u64;
    while !onboard.send_window_full() {
        assert_eq!(onboard.send_transitions(&ts).unwrap().dropped, 0);
        sent += 32;
        assert!(sent <= SEND_WINDOW, "window never filled");
    }
    assert_eq!(sent, SEND_WINDOW);
    let mut out = Vec::new();
    assert!(until(Duration::from_secs(2), || {
        server.drain_transitions(&mut out).unwrap();
        !onboard.send_window_full()
    }));
    assert_eq!(out.len() as u64, SEND_WINDOW);
}
