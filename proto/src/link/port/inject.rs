//! Raw frame injection for tests (corrupted bytes, foreign frames). Not for production.

#[allow(unused_imports)]
use super::*;

/// Raw frame injection for tests (corrupted bytes, foreign frames). Not for production.
#[doc(hidden)]
#[derive(Debug)]
pub struct RawInjector {
    port: IoxPublisher<Ipc, [u8], ()>,
    _factory: PsFactory<Ipc, [u8], ()>,
    ringer: Option<Rc<Ringer>>,
    _node: IoxNode,
}

impl RawInjector {
    /// Opens a publisher on `topic` (`"transitions"`, `"weights"`, …) of the fleet.
    pub fn open(cfg: &LinkConfig, topic: &str) -> Result<Self, LinkError> {
        let all = [
            &TRANSITIONS,
            &SUMMARIES,
            &TELEMETRY,
            &TASK,
            &COMMANDS,
            &WEIGHTS,
            &HEARTBEAT_TO_SERVER,
            &HEARTBEAT_TO_ONBOARD,
        ];
        let t = all
            .into_iter()
            .find(|t| t.name == topic)
            .ok_or_else(|| LinkError::Service {
                service: topic.to_string(),
                pattern: "publish-subscribe",
                reason: "no such topic".into(),
                detail: String::new(),
            })?;
        let node = create_node(&cfg.fleet, "uav-isac-injector")?;
        let (service, factory) = open_topic(&node, &cfg.fleet, t)?;
        let bell = match t.kind {
            MessageKind::Transitions | MessageKind::Summary | MessageKind::Telemetry => {
                Bell::Server
            }
            MessageKind::Weights => Bell::Weights,
            _ => Bell::Onboard,
        };
        let ringer = Some(Ringer::open(&node, &cfg.fleet, bell)?);
        let max = if t.kind == MessageKind::Weights {
            cfg.max_weights_bytes
        } else {
            t.max_frame
        };
        let port = factory
            .publisher_builder()
            .initial_max_slice_len(max)
            .create()
            .map_err(|e| LinkError::Port {
                service,
                port: "publisher",
                detail: format!("{e:?}"),
            })?;
        Ok(RawInjector {
            port,
            _factory: factory,
            ringer,
            _node: node,
        })
    }

    /// Sends raw bytes as one frame; returns the number of receivers.
    pub fn send(&mut self, bytes: &[u8]) -> Result<usize, LinkError> {
        let err = |op, e: String| LinkError::Transport {
            service: "raw".into(),
            op,
            detail: e,
        };
        let s = self
            .port
            .loan_slice_uninit(bytes.len())
            .map_err(|e| err("loan", format!("{e:?}")))?;
        let n = s
            .write_from_slice(bytes)
            .send()
            .map_err(|e| err("send", format!("{e:?}")))?;
        if let Some(r) = &self.ringer {
            r.ring(MessageKind::Transitions);
        }
        Ok(n)
    }
}
