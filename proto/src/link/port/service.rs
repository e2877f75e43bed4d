//! Node and service set-up: the fleet's iceoryx2 config, nodes, and opening (or creating)
//! a topic's publish-subscribe or event service.

#[allow(unused_imports)]
use super::*;

/// The iceoryx2 config of a fleet: defaults, with the fleet's file prefix.
pub(crate) fn iox_config(fleet: &Fleet) -> Result<Config, LinkError> {
    let mut c = Config::default();
    c.global.prefix =
        FileName::new(fleet.file_prefix().as_bytes()).map_err(|e| LinkError::BadFleet {
            name: fleet.to_string(),
            reason: if matches!(e, SemanticStringError::ExceedsMaximumLength) {
                "too long for an iceoryx2 file prefix"
            } else {
                "not a valid iceoryx2 file prefix"
            },
        })?;
    Ok(c)
}

/// Creates a node of the fleet. Signal handling stays with the application (iceoryx2 would
/// otherwise take over SIGINT/SIGTERM at the first wait). Creation removes the resources
/// of dead nodes of the fleet.
pub(crate) fn create_node(fleet: &Fleet, name: &str) -> Result<IoxNode, LinkError> {
    let config = iox_config(fleet)?;
    let err = |reason: String| LinkError::Node {
        node: name.to_string(),
        fleet: fleet.to_string(),
        reason,
    };
    let node_name = NodeName::new(name).map_err(|e| err(format!("{e:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| err(format!("{e:?}")))
}

pub(super) fn service_name(fleet: &Fleet, topic: &str) -> Result<(String, ServiceName), LinkError> {
    let full = fleet.service_name(topic);
    let name = ServiceName::new(&full).map_err(|e| LinkError::Service {
        service: full.clone(),
        pattern: "publish-subscribe",
        reason: "invalid service name".into(),
        detail: format!("{e:?}"),
    })?;
    Ok((full, name))
}

pub(super) fn explain_ps(e: &PsErr) -> String {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as O;
    let open = match e {
        PsErr::PublishSubscribeOpenError(o) => Some(*o),
        _ => None,
    };
    match open {
        Some(O::IncompatibleTypes) => "the existing service carries another payload type (iceoryx2 matches type name, size and alignment; ours is [u8] without user header): the peer is not built from this proto".into(),
        Some(O::IncompatibleMessagingPattern) => "a service of another messaging pattern has this name".into(),
        Some(O::IncompatibleOverflowBehavior) => "the existing service has another overflow setting: the peer is built from another proto".into(),
        Some(
            O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::DoesNotSupportRequestedAmountOfNodes,
        ) => "the existing service was created with smaller limits (buffer, history, ports or nodes): the peer is built from another proto".into(),
        Some(O::ExceedsMaxNumberOfNodes) => "the service already has its maximum number of nodes attached".into(),
        Some(O::VersionMismatch) => "the service was created by another iceoryx2 version".into(),
        Some(O::InsufficientPermissions) => "insufficient permissions for the service files".into(),
        Some(O::HangsInCreation | O::IsMarkedForDestruction | O::ServiceInCorruptedState) => {
            "the service is being created, removed or is corrupted (a crashed run?); retry after dead-node cleanup".into()
        }
        _ => "iceoryx2 refused to open or create it".into(),
    }
}

/// Opens or creates the publish-subscribe service of a topic (retrying briefly while a
/// crashed or concurrent peer leaves it in transition).
pub(crate) fn open_topic(
    node: &IoxNode,
    fleet: &Fleet,
    t: &Topic,
) -> Result<(String, Frames), LinkError> {
    let (full, name) = service_name(fleet, t.name)?;
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let r = node
            .service_builder(&name)
            .publish_subscribe::<[u8]>()
            .enable_safe_overflow(!t.reliable)
            .subscriber_max_buffer_size(t.buffer)
            .history_size(t.history)
            .subscriber_max_borrowed_samples(2)
            .max_publishers(t.max_publishers)
            .max_subscribers(t.max_subscribers)
            .max_nodes(MAX_NODES)
            .open_or_create();
        match r {
            Ok(f) => return Ok((full, f)),
            Err(e) => {
                let transient = matches!(
                    e,
                    PsErr::SystemInFlux
                        | PsErr::PublishSubscribeOpenError(
                            iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IsMarkedForDestruction
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::HangsInCreation
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::DoesNotExist
                        )
                        | PsErr::PublishSubscribeCreateError(
                            iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                                | iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError::AlreadyExists
                        )
                );
                if transient && Instant::now() < deadline {
                    node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                return Err(LinkError::Service {
                    service: full,
                    pattern: "publish-subscribe",
                    reason: explain_ps(&e),
                    detail: format!("{e:?}"),
                });
            }
        }
    }
}

pub(super) fn open_event(
    node: &IoxNode,
    fleet: &Fleet,
    topic: &str,
) -> Result<
    (
        String,
        iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    ),
    LinkError,
> {
    let full = fleet.service_name(topic);
    let name = ServiceName::new(&full).map_err(|e| LinkError::Service {
        service: full.clone(),
        pattern: "event",
        reason: "invalid service name".into(),
        detail: format!("{e:?}"),
    })?;
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        match node
            .service_builder(&name)
            .event()
            .max_notifiers(64)
            .max_listeners(64)
            .max_nodes(MAX_NODES)
            .event_id_max_value(15)
            .open_or_create()
        {
            Ok(f) => return Ok((full, f)),
            Err(e) => {
                if Instant::now() < deadline {
                    node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                return Err(LinkError::Service {
                    service: full,
                    pattern: "event",
                    reason: "iceoryx2 refused to open or create the doorbell".into(),
                    detail: format!("{e:?}"),
                });
            }
        }
    }
}
