//! iceoryx2 nodes, topics and the typed port wrappers over `[u8]` frames, one concern a file:
//! [`topics`] (the QoS table), [`service`] (nodes and services), [`doorbell`], [`publisher`],
//! [`subscriber`], and [`inject`] (raw frames, for tests).

use std::collections::HashMap;
use std::marker::PhantomData;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::node::NodeBuilder;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError as PsErr;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PsFactory;
use serde::Serialize;

use super::{Fleet, LinkConfig, LinkError};
use crate::wire::{self, DecodeError, Message, MessageKind, WireHeader};

pub(crate) type Ipc = ipc::Service;
pub(crate) type IoxNode = Node<Ipc>;
/// Port factory of a `[u8]` publish-subscribe service.
pub(crate) type Frames = PsFactory<Ipc, [u8], ()>;

mod doorbell;
mod inject;
mod publisher;
mod service;
mod subscriber;
mod topics;

pub(crate) use doorbell::*;
pub use inject::RawInjector;
pub(crate) use publisher::Publisher;
pub use publisher::{Delivery, SendReport};
pub(crate) use service::*;
pub(crate) use subscriber::*;
pub(crate) use topics::*;

/// A random 64-bit id (process id, time and std's random hasher keys).
pub(crate) fn random_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0),
    );
    h.finish() | 1
}
