//! Gateway streams: one publish-subscribe service per topic carrying many subjects, each
//! sample a slice of the topic's wire type (every element names its subject), with one
//! event notification per slice. A gateway host with a thousand suits then costs one
//! system call per slice instead of one per frame and topic, and its receivers hold one
//! port per topic instead of one per subject.

use std::fmt::Debug;

use ergostream_proto::Topic;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use super::{
    event_service, service_name, IpcFrameError, IpcSetupError, Origin, DEAD_EVENT, MAX_NODES, SAMPLE_EVENT,
};

/// Longest slice a gateway publisher sends, elements; longer batches go out as several.
pub const GATEWAY_MAX_SLICE: usize = 128;
/// Slices a gateway subscriber buffers: at 1 000 slices/s (1 000 subjects in slices of
/// 100 at 100 Hz) a reader may stall 0.5 s before the oldest are overwritten.
pub const GATEWAY_BUFFER_SLICES: usize = 512;
/// Publishers per gateway service: the service's workers, and several generators.
pub const GATEWAY_MAX_PUBLISHERS: usize = 16;
pub const GATEWAY_MAX_SUBSCRIBERS: usize = 8;

fn gateway_service<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [T], ()>,
    IpcSetupError,
> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<[T]>()
        .history_size(0)
        .subscriber_max_buffer_size(GATEWAY_BUFFER_SLICES)
        .max_publishers(GATEWAY_MAX_PUBLISHERS)
        .max_subscribers(GATEWAY_MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|source| IpcSetupError::OpenStream {
            service: name.into(),
            source,
        })
}

/// Publishes one topic of a gateway.
pub struct GatewayPublisher<T: Debug + ZeroCopySend + Copy + 'static> {
    service: String,
    publisher: Publisher<ipc::Service, [T], ()>,
    notifier: Notifier<ipc::Service>,
}

/// Publishers alive on a gateway's `topic` (the workers of a `run` that serves it).
pub fn gateway_publishers<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: Topic,
    gateway: &str,
) -> Result<usize, IpcSetupError> {
    Ok(gateway_service::<T>(node, &topic.gateway_service_name(gateway))?
        .dynamic_config()
        .number_of_publishers())
}

impl<T: Debug + ZeroCopySend + Copy + 'static> GatewayPublisher<T> {
    pub fn new(node: &Node<ipc::Service>, topic: Topic, gateway: &str) -> Result<Self, IpcSetupError> {
        let service = topic.gateway_service_name(gateway);
        let publisher = gateway_service::<T>(node, &service)?
            .publisher_builder()
            .initial_max_slice_len(GATEWAY_MAX_SLICE)
            .create()
            .map_err(|source| IpcSetupError::Publisher {
                service: service.clone(),
                source,
            })?;
        let notifier = event_service(
            node,
            &topic.gateway_event_service_name(gateway),
            GATEWAY_MAX_PUBLISHERS,
            GATEWAY_MAX_SUBSCRIBERS,
        )?
        .notifier_builder()
        .default_event_id(EventId::new(SAMPLE_EVENT))
        .create()
        .map_err(|source| IpcSetupError::Notifier {
            service: service.clone(),
            source,
        })?;
        Ok(GatewayPublisher {
            service,
            publisher,
            notifier,
        })
    }

    /// Sends `values` in slices of at most [`GATEWAY_MAX_SLICE`] (nothing when empty),
    /// copied once into shared memory, and notifies once per slice.
    pub fn send(&self, values: &[T]) -> Result<(), IpcFrameError> {
        for chunk in values.chunks(GATEWAY_MAX_SLICE) {
            let sample =
                self.publisher
                    .loan_slice_uninit(chunk.len())
                    .map_err(|source| IpcFrameError::Loan {
                        service: self.service.clone(),
                        source,
                    })?;
            sample
                .write_from_slice(chunk)
                .send()
                .map_err(|source| IpcFrameError::Send {
                    service: self.service.clone(),
                    source,
                })?;
            self.notifier.notify().map_err(|source| IpcFrameError::Notify {
                service: self.service.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

/// Receives one topic of a gateway.
pub struct GatewaySubscriber<T: Debug + ZeroCopySend + Copy + 'static> {
    pub service: String,
    subscriber: Subscriber<ipc::Service, [T], ()>,
    pub listener: Listener<ipc::Service>,
}

/// One received slice (held in shared memory until dropped) and its publisher.
pub struct Slice<T: Debug + ZeroCopySend + Copy + 'static> {
    sample: Sample<ipc::Service, [T], ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Slice<T> {
    pub fn values(&self) -> &[T] {
        self.sample.payload()
    }

    pub fn origin(&self) -> Origin {
        Origin::of(self.sample.header())
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> GatewaySubscriber<T> {
    pub fn new(node: &Node<ipc::Service>, topic: Topic, gateway: &str) -> Result<Self, IpcSetupError> {
        let service = topic.gateway_service_name(gateway);
        let subscriber = gateway_service::<T>(node, &service)?
            .subscriber_builder()
            .buffer_size(GATEWAY_BUFFER_SLICES)
            .create()
            .map_err(|source| IpcSetupError::Subscriber {
                service: service.clone(),
                source,
            })?;
        let listener = event_service(
            node,
            &topic.gateway_event_service_name(gateway),
            GATEWAY_MAX_PUBLISHERS,
            GATEWAY_MAX_SUBSCRIBERS,
        )?
        .listener_builder()
        .create()
        .map_err(|source| IpcSetupError::Listener {
            service: service.clone(),
            source,
        })?;
        Ok(GatewaySubscriber {
            service,
            subscriber,
            listener,
        })
    }

    /// Drains pending events without blocking; true when a publisher's process died.
    pub fn drain_events(&self) -> bool {
        let mut died = false;
        let _ = self.listener.try_wait(|activation| {
            died |= activation.id == EventId::new(DEAD_EVENT);
        });
        died
    }

    /// The next slice, zero-copy.
    pub fn receive(&self) -> Result<Option<Slice<T>>, IpcFrameError> {
        self.subscriber
            .receive()
            .map(|s| s.map(|sample| Slice { sample }))
            .map_err(|source| IpcFrameError::Receive {
                service: self.service.clone(),
                source,
            })
    }
}
