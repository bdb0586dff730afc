//! A process's attachment to one run's services: its iceoryx2 node, and the one place where
//! publishers and subscribers are made, so that every process opens a service the same way.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use iceoryx2::prelude::*;

use super::channel::Channel;
use super::error::IpcError;
use super::frame::run_tag;
use super::publisher::FramePublisher;
use super::subscriber::FrameSubscriber;

/// A payload element: `f32` for data and parameters, `u8` for bincode messages.
pub trait Element: ZeroCopySend + Copy + std::fmt::Debug + 'static {
    /// The checksum of a payload of such elements.
    fn checksum(values: &[Self]) -> u64;
}

impl Element for f32 {
    fn checksum(values: &[Self]) -> u64 {
        crate::checksum::checksum(values)
    }
}

impl Element for u8 {
    fn checksum(values: &[Self]) -> u64 {
        crate::checksum::fnv1a(values)
    }
}

/// What fixes the services' settings of a run: every process of the run passes the same.
#[derive(Debug, Clone)]
pub struct Topology {
    /// The run id: service names carry it, so runs on one machine stay apart.
    pub run_id: String,
    /// The number of actors.
    pub actors: usize,
    /// How many iterations a consumer may lag behind a producer (0 in `sync` mode).
    pub max_staleness: usize,
    /// How long a publisher waits for a full subscriber and a subscriber for a frame before
    /// the peer is declared dead.
    pub deadline: Duration,
    /// The prefix of the run's shared-memory files; tests set their own so they never meet
    /// a real run's (`None`: iceoryx2's default, `iox2_`).
    pub shm_prefix: Option<String>,
}

/// One process's node in a run.
pub struct Endpoint {
    node: Node<ipc::Service>,
    topology: Topology,
    run: u64,
    stop: Arc<AtomicBool>,
}

impl Endpoint {
    /// Joins the run of `topology` as `role` (the node's name). Waits are cut short when
    /// `stop` is set.
    ///
    /// # Errors
    /// If the run id or prefix is not a valid iceoryx2 name, or the node cannot be created.
    pub fn new(role: &str, topology: Topology, stop: Arc<AtomicBool>) -> Result<Self, IpcError> {
        set_log_level_from_env_or(LogLevel::Error);
        let mut config = Config::default();
        if let Some(prefix) = &topology.shm_prefix {
            config.global.prefix = FileName::new(prefix.as_bytes())
                .map_err(|e| IpcError::iceoryx(prefix, "use as a shared-memory prefix", e))?;
        }
        let name = NodeName::new(role).map_err(|e| IpcError::iceoryx(role, "name a node", e))?;
        // The process installs its own SIGINT/SIGTERM handling (it sets `stop`).
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::iceoryx(role, "create the node", e))?;
        let run = run_tag(&topology.run_id);
        Ok(Self { node, topology, run, stop })
    }

    /// The run's topology.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// A publisher on `channel` for payloads of at most `max_len` elements, as producer
    /// `producer` (the actor id on `real`, which opens that actor's service, else 0).
    ///
    /// # Errors
    /// If the service exists with other settings or has all its publishers.
    pub fn publisher<T: Element>(
        &self,
        channel: Channel,
        max_len: usize,
        producer: u32,
    ) -> Result<FramePublisher<T>, IpcError> {
        let (pubsub, event, service) = self.open::<T>(channel, producer)?;
        FramePublisher::new(
            &pubsub,
            &event,
            service,
            channel,
            self.run,
            producer,
            max_len,
            self.topology.deadline,
        )
    }

    /// A subscriber on `channel`, which has one service for all its producers.
    ///
    /// # Errors
    /// If the service exists with other settings or has all its subscribers.
    pub fn subscriber<T: Element>(&self, channel: Channel) -> Result<FrameSubscriber<T>, IpcError> {
        debug_assert!(!channel.per_producer(), "{channel:?} needs subscriber_of");
        self.subscriber_of(channel, 0)
    }

    /// A subscriber on producer `producer`'s service of `channel` (on `real`: one actor's).
    ///
    /// # Errors
    /// As [`Endpoint::subscriber`].
    pub fn subscriber_of<T: Element>(
        &self,
        channel: Channel,
        producer: u32,
    ) -> Result<FrameSubscriber<T>, IpcError> {
        let (pubsub, event, service) = self.open::<T>(channel, producer)?;
        FrameSubscriber::new(
            &pubsub,
            &event,
            service,
            channel,
            self.run,
            self.topology.deadline,
            self.stop.clone(),
        )
    }

    /// Opens (or creates) the publish–subscribe and event services of `channel` (of
    /// `producer`'s, where it has one per producer).
    #[allow(clippy::type_complexity)]
    fn open<T: Element>(
        &self,
        channel: Channel,
        producer: u32,
    ) -> Result<(PubSubFactory<T>, EventFactory, String), IpcError> {
        let service = channel.service_name(&self.topology.run_id, producer);
        let name = ServiceName::new(&service)
            .map_err(|e| IpcError::iceoryx(&service, "name the service", e))?;
        let qos = channel.qos(self.topology.actors, self.topology.max_staleness);
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<[T]>()
            .user_header::<super::frame::FrameHeader>()
            .history_size(qos.history)
            .subscriber_max_buffer_size(qos.buffer)
            .enable_safe_overflow(qos.overwrite_oldest)
            .max_publishers(qos.publishers)
            .max_subscribers(qos.subscribers)
            .max_nodes(qos.subscribers + qos.publishers)
            .open_or_create()
            .map_err(|e| IpcError::iceoryx(&service, "open the publish-subscribe service", e))?;
        let endpoints = qos.subscribers + qos.publishers;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(endpoints)
            .max_listeners(endpoints)
            .max_nodes(endpoints)
            .open_or_create()
            .map_err(|e| IpcError::iceoryx(&service, "open the event service", e))?;
        Ok((pubsub, event, service))
    }
}

/// The port factory of a channel's publish–subscribe service.
pub(super) type PubSubFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    ipc::Service,
    [T],
    super::frame::FrameHeader,
>;
/// The port factory of a channel's event service.
pub(super) type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
