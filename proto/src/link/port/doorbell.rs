//! Doorbells: a sender rings the receiving side, which blocks on its listener instead of
//! polling.

#[allow(unused_imports)]
use super::*;

/// Rings the doorbell of a receiving side.
#[derive(Debug)]
pub(crate) struct Ringer {
    notifier: Notifier<Ipc>,
}

impl Ringer {
    pub fn open(node: &IoxNode, fleet: &Fleet, bell: Bell) -> Result<Rc<Ringer>, LinkError> {
        let (full, f) = open_event(node, fleet, bell.topic())?;
        let notifier = f.notifier_builder().create().map_err(|e| LinkError::Port {
            service: full,
            port: "notifier",
            detail: format!("{e:?}"),
        })?;
        Ok(Rc::new(Ringer { notifier }))
    }

    pub fn ring(&self, kind: MessageKind) {
        if let Err(e) = self
            .notifier
            .notify_with_custom_event_id(EventId::new(kind as usize))
        {
            tracing::debug!(error = ?e, "doorbell notify failed");
        }
    }
}

/// Waits on the doorbell of this side.
#[derive(Debug)]
pub(crate) struct Doorbell {
    listener: Listener<Ipc>,
}

impl Doorbell {
    pub fn open(node: &IoxNode, fleet: &Fleet, bell: Bell) -> Result<Doorbell, LinkError> {
        let (full, f) = open_event(node, fleet, bell.topic())?;
        let listener = f.listener_builder().create().map_err(|e| LinkError::Port {
            service: full,
            port: "listener",
            detail: format!("{e:?}"),
        })?;
        Ok(Doorbell { listener })
    }

    /// Blocks until rung or `timeout`; true if rung.
    pub fn wait(&self, timeout: Duration) -> bool {
        if timeout.is_zero() {
            return self.listener.try_wait(|_| {}).is_ok_and(|n| n > 0);
        }
        // iceoryx2 0.10 turns the timeout into a socket SO_RCVTIMEO by truncating it to whole
        // microseconds, and a zero timeval means "block forever": never hand it less than 1 µs.
        let timeout = timeout.max(Duration::from_micros(1));
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(n) => n > 0,
            Err(e) => {
                tracing::debug!(error = ?e, "doorbell wait failed");
                false
            }
        }
    }

    /// Consumes pending rings without blocking.
    pub fn clear(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}
