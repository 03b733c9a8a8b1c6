//! The local transport: iceoryx2 shared memory between processes of one machine. A subscriber
//! reads the publisher's sample in place; fixed-size messages go as they are, variable-size ones
//! as a fixed-size user header with a slice of elements, loaned from shared memory and written in
//! place. Service names follow the topic registry (`<prefix>/<robot_id>/<topic>`).

use std::fmt::Debug;

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use merlin_interfaces::Topic;

use crate::{BusError, copied, err};

/// Publishers per service: the graph's own, the tools (`merlin goal`, `merlin-topic`), and the
/// slots of a crashed process until its resources are reclaimed.
pub const MAX_PUBLISHERS: usize = 16;
/// Subscribers per service: every node, the gateway, the recorder, the viewer, the tools.
pub const MAX_SUBSCRIBERS: usize = 32;
/// Nodes per service.
pub const MAX_NODES: usize = 48;

/// Reclaims the shared-memory resources of dead iceoryx2 nodes (a process that was killed
/// cannot release its ports itself), so a restarted process finds its slots free.
pub fn remove_dead_nodes() -> usize {
    let mut removed = 0;
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
        CallbackProgression::Continue
    });
    removed
}

type FixedService<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type SliceService<H, E> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [E], H>;

/// One process's access to the local bus (an iceoryx2 node).
pub struct LocalBus {
    node: Node<ipc::Service>,
    prefix: String,
    robot_id: String,
}

impl LocalBus {
    /// Joins the bus of graph `prefix` for robot `robot_id`, as node `node_name`.
    pub fn new(prefix: &str, robot_id: &str, node_name: &str) -> Result<Self, BusError> {
        let topic =
            Topic { name: "<node>", producer: "*", payload: "", initial_slice_len: 0, qos: merlin_interfaces::topics::HEARTBEAT.qos };
        set_log_level_from_env_or(LogLevel::Error);
        let name = NodeName::new(node_name).map_err(|e| err(&topic, "node name", e))?;
        merlin_interfaces::check_robot_id(robot_id).map_err(|e| err(&topic, "robot id", e))?;
        remove_dead_nodes();
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(&topic, "create node", e))?;
        Ok(Self { node, prefix: prefix.to_string(), robot_id: robot_id.to_string() })
    }

    fn service_name(&self, topic: &Topic) -> Result<ServiceName, BusError> {
        ServiceName::new(&topic.service_name(&self.prefix, &self.robot_id)).map_err(|e| err(topic, "service name", e))
    }

    fn fixed_service<T: ZeroCopySend + Debug + Copy + 'static>(&self, topic: &Topic) -> Result<FixedService<T>, BusError> {
        self.node
            .service_builder(&self.service_name(topic)?)
            .publish_subscribe::<T>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .history_size(topic.qos.history)
            .subscriber_max_buffer_size(topic.qos.buffer.max(topic.qos.history).max(1))
            .open_or_create()
            .map_err(|e| err(topic, "open service", e))
    }

    fn slice_service<H, E>(&self, topic: &Topic) -> Result<SliceService<H, E>, BusError>
    where
        H: ZeroCopySend + Debug + Copy + Default + 'static,
        E: ZeroCopySend + Debug + Copy + 'static,
    {
        self.node
            .service_builder(&self.service_name(topic)?)
            .publish_subscribe::<[E]>()
            .user_header::<H>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .history_size(topic.qos.history)
            .subscriber_max_buffer_size(topic.qos.buffer.max(topic.qos.history).max(1))
            .open_or_create()
            .map_err(|e| err(topic, "open service", e))
    }

    /// The names of the bus nodes subscribed to fixed-size topic `topic` now, sorted: who reads
    /// it, from iceoryx2's own record of the service's ports (a node that subscribes is listed
    /// whatever it does with the messages).
    pub fn subscriber_nodes<T: ZeroCopySend + Debug + Copy + 'static>(&self, topic: &Topic) -> Result<Vec<String>, BusError> {
        use iceoryx2::node::NodeView as _;
        use iceoryx2::service::port_factory::PortFactory as _;
        let service = self.fixed_service::<T>(topic)?;
        let mut ids = Vec::new();
        service.dynamic_config().list_subscribers(|d| {
            ids.push(d.node_id);
            CallbackProgression::Continue
        });
        let mut names = Vec::new();
        Node::<ipc::Service>::list(Config::global_config(), |state| {
            if let NodeState::<ipc::Service>::Alive(view) = state
                && ids.contains(view.id())
            {
                names.push(view.details().as_ref().map_or_else(|| "(unnamed)".to_string(), |d| d.name().as_str().to_string()));
            }
            CallbackProgression::Continue
        })
        .map_err(|e| err(topic, "list nodes", e))?;
        names.sort();
        Ok(names)
    }

    /// A publisher of fixed-size messages `T` on `topic`.
    pub fn publisher<T: ZeroCopySend + Debug + Copy + 'static>(&self, topic: &Topic) -> Result<Publisher<T>, BusError> {
        let inner = self.fixed_service::<T>(topic)?.publisher_builder().create().map_err(|e| err(topic, "create publisher", e))?;
        Ok(Publisher { inner, topic: *topic })
    }

    /// A subscriber of fixed-size messages `T` on `topic`.
    pub fn subscriber<T: ZeroCopySend + Debug + Copy + 'static>(&self, topic: &Topic) -> Result<Subscriber<T>, BusError> {
        let inner = self.fixed_service::<T>(topic)?.subscriber_builder().create().map_err(|e| err(topic, "create subscriber", e))?;
        Ok(Subscriber { inner, topic: *topic })
    }

    /// A publisher of header `H` plus a slice of `E` on `topic`.
    pub fn slice_publisher<H, E>(&self, topic: &Topic) -> Result<SlicePublisher<H, E>, BusError>
    where
        H: ZeroCopySend + Debug + Copy + Default + 'static,
        E: ZeroCopySend + Debug + Copy + 'static,
    {
        let inner = self
            .slice_service::<H, E>(topic)?
            .publisher_builder()
            .initial_max_slice_len(topic.initial_slice_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| err(topic, "create publisher", e))?;
        Ok(SlicePublisher { inner, topic: *topic })
    }

    /// A subscriber of header `H` plus a slice of `E` on `topic`.
    pub fn slice_subscriber<H, E>(&self, topic: &Topic) -> Result<SliceSubscriber<H, E>, BusError>
    where
        H: ZeroCopySend + Debug + Copy + Default + 'static,
        E: ZeroCopySend + Debug + Copy + 'static,
    {
        let inner = self.slice_service::<H, E>(topic)?.subscriber_builder().create().map_err(|e| err(topic, "create subscriber", e))?;
        Ok(SliceSubscriber { inner, topic: *topic })
    }

    /// Waits up to `timeout` while serving the node (`false` once the node cannot go on).
    pub fn wait(&self, timeout: std::time::Duration) -> bool {
        self.node.wait(timeout).is_ok()
    }

    /// The graph's service prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
}

/// Publishes fixed-size messages.
pub struct Publisher<T: ZeroCopySend + Debug + Copy + 'static> {
    inner: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    topic: Topic,
}

impl<T: ZeroCopySend + Debug + Copy + 'static> Publisher<T> {
    /// Sends `msg`: one copy of it into the loaned shared memory (counted).
    pub fn publish(&self, msg: T) -> Result<(), BusError> {
        let sample = self.inner.loan_uninit().map_err(|e| err(&self.topic, "loan", e))?;
        copied(std::mem::size_of::<T>());
        sample.write_payload(msg).send().map_err(|e| err(&self.topic, "send", e))?;
        Ok(())
    }

    /// Connects subscribers that joined since the last send and hands them the history (iceoryx2
    /// does this only when asked, or on the next send): call once per loop on topics with history.
    pub fn serve(&self) -> Result<(), BusError> {
        self.inner.update_connections().map_err(|e| err(&self.topic, "update connections", e))
    }
}

/// Receives fixed-size messages.
pub struct Subscriber<T: ZeroCopySend + Debug + Copy + 'static> {
    inner: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    topic: Topic,
}

impl<T: ZeroCopySend + Debug + Copy + 'static> Subscriber<T> {
    /// The next message, if one is waiting: a copy out of shared memory (counted).
    pub fn receive(&self) -> Result<Option<T>, BusError> {
        Ok(self.receive_from()?.map(|(m, _)| m))
    }

    /// The same, with the id of the publisher that sent it.
    pub fn receive_from(&self) -> Result<Option<(T, u128)>, BusError> {
        let Some(s) = self.inner.receive().map_err(|e| err(&self.topic, "receive", e))? else { return Ok(None) };
        copied(std::mem::size_of::<T>());
        Ok(Some((*s.payload(), s.header().publisher_id().value())))
    }

    /// Calls `read(publisher, message)` on the next message, read in place, if one is waiting.
    pub fn receive_in_place<R>(&self, read: impl FnOnce(u128, &T) -> R) -> Result<Option<R>, BusError> {
        let Some(s) = self.inner.receive().map_err(|e| err(&self.topic, "receive", e))? else { return Ok(None) };
        Ok(Some(read(s.header().publisher_id().value(), s.payload())))
    }
}

/// Publishes a header plus a slice, written in place in shared memory.
pub struct SlicePublisher<H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> {
    inner: iceoryx2::port::publisher::Publisher<ipc::Service, [E], H>,
    topic: Topic,
}

impl<H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> SlicePublisher<H, E> {
    /// Sends `header` with `len` elements, element `i` written by `fill(i)` directly into the
    /// loaned shared memory.
    pub fn publish_with(&self, header: H, len: usize, fill: impl FnMut(usize) -> E) -> Result<(), BusError> {
        let mut sample = self.inner.loan_slice_uninit(len).map_err(|e| err(&self.topic, "loan", e))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(fill);
        sample.send().map_err(|e| err(&self.topic, "send", e))?;
        Ok(())
    }

    /// Loans `len` elements of shared memory with `header`, for a producer that writes its
    /// message in place (a sensor driver filling a scan, a mapper updating cells): nothing is
    /// copied before or after, so the latency does not grow with the size.
    pub fn loan(&self, header: H, len: usize) -> Result<SliceLoan<'_, H, E>, BusError> {
        let mut sample = self.inner.loan_slice_uninit(len).map_err(|e| err(&self.topic, "loan", e))?;
        *sample.user_header_mut() = header;
        Ok(SliceLoan { sample, topic: &self.topic })
    }

    /// Sends `header` with a copy of `items`: one copy (a `memcpy`) from the caller's memory into
    /// the loaned shared memory (counted), none after.
    pub fn publish_slice(&self, header: H, items: &[E]) -> Result<(), BusError> {
        let mut sample = self.inner.loan_slice_uninit(items.len()).map_err(|e| err(&self.topic, "loan", e))?;
        copied(std::mem::size_of::<H>() + std::mem::size_of_val(items));
        *sample.user_header_mut() = header;
        sample.write_from_slice(items).send().map_err(|e| err(&self.topic, "send", e))?;
        Ok(())
    }

    /// Connects subscribers that joined since the last send and hands them the history: call once
    /// per loop on topics with history (the map, the trajectory), so a late joiner gets them.
    pub fn serve(&self) -> Result<(), BusError> {
        self.inner.update_connections().map_err(|e| err(&self.topic, "update connections", e))
    }
}

/// Shared memory loaned for one message, written in place, then sent.
pub struct SliceLoan<'a, H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> {
    sample: iceoryx2::sample_mut_uninit::SampleMutUninit<ipc::Service, [std::mem::MaybeUninit<E>], H>,
    topic: &'a Topic,
}

impl<H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> SliceLoan<'_, H, E> {
    /// The elements, in shared memory, to write.
    pub fn elements(&mut self) -> &mut [std::mem::MaybeUninit<E>] {
        self.sample.payload_mut()
    }

    /// Sends the message.
    ///
    /// # Safety
    /// Every element must have been written, or `E` must be valid for any bit pattern and the
    /// receivers content with whatever the memory held (for a benchmark, or a producer that
    /// knows which cells it changed in a chunk it wrote before).
    pub unsafe fn send(self) -> Result<(), BusError> {
        let topic = self.topic;
        // SAFETY: the caller's promise above.
        unsafe { self.sample.assume_init() }.send().map_err(|e| err(topic, "send", e))?;
        Ok(())
    }
}

/// Receives a header plus a slice, read in place.
pub struct SliceSubscriber<H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> {
    inner: iceoryx2::port::subscriber::Subscriber<ipc::Service, [E], H>,
    topic: Topic,
}

impl<H: ZeroCopySend + Debug + Copy + Default + 'static, E: ZeroCopySend + Debug + Copy + 'static> SliceSubscriber<H, E> {
    /// Calls `read(header, elements)` on the next sample, if one is waiting, with the elements
    /// still in shared memory; returns what `read` returned.
    pub fn receive_with<R>(&self, read: impl FnOnce(&H, &[E]) -> R) -> Result<Option<R>, BusError> {
        self.receive_from_with(|_, h, items| read(h, items))
    }

    /// The same, `read` also given the id of the publisher that sent it.
    pub fn receive_from_with<R>(&self, read: impl FnOnce(u128, &H, &[E]) -> R) -> Result<Option<R>, BusError> {
        let Some(sample) = self.inner.receive().map_err(|e| err(&self.topic, "receive", e))? else { return Ok(None) };
        Ok(Some(read(sample.header().publisher_id().value(), sample.user_header(), sample.payload())))
    }

    /// Reads every waiting sample (at most 1024) in place: `seen(publisher, header)` for each,
    /// `read(header, elements)` for each or, with `newest_only`, for the newest alone (the older
    /// ones are released unread). Returns the errors met.
    pub fn views(&self, newest_only: bool, seen: &mut dyn FnMut(u128, &H), read: &mut dyn FnMut(&H, &[E])) -> Vec<BusError> {
        let mut errors = Vec::new();
        let mut newest = None;
        for _ in 0..1024 {
            match self.inner.receive() {
                Ok(Some(s)) => {
                    seen(s.header().publisher_id().value(), s.user_header());
                    if newest_only {
                        newest = Some(s);
                    } else {
                        read(s.user_header(), s.payload());
                    }
                }
                Ok(None) => break,
                Err(e) => errors.push(err(&self.topic, "receive", e)),
            }
        }
        if let Some(s) = newest {
            read(s.user_header(), s.payload());
        }
        errors
    }
}
