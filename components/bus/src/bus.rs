//! [`Bus`]: one publish/subscribe API over the local (iceoryx2) and the network (Zenoh)
//! transport, so where a node runs is a matter of configuration.

use merlin_interfaces::Topic;

use crate::message::{LocalReceive, LocalSend};
use crate::remote::{ZenohPublisher, ZenohSubscriber};
use crate::{BusError, LocalBus, Message, ZenohBus};

/// The transport a node talks on.
pub enum Bus {
    /// iceoryx2 shared memory, for processes on the robot.
    Local(LocalBus),
    /// Zenoh, for a node on another machine.
    Zenoh(ZenohBus),
}

/// Publishes one kind of message on one topic.
pub struct Pub<M: Message>(PubInner<M>);

enum PubInner<M: Message> {
    Local(Box<dyn LocalSend<M>>),
    Zenoh(ZenohPublisher<M>),
}

/// Receives one kind of message on one topic.
pub struct Sub<M: Message>(SubInner<M>);

enum SubInner<M: Message> {
    Local(Box<dyn LocalReceive<M>>),
    Zenoh(ZenohSubscriber<M>),
}

impl Bus {
    /// A publisher of `M` on `topic`.
    pub fn publisher<M: Message>(&self, topic: &Topic) -> Result<Pub<M>, BusError> {
        Ok(Pub(match self {
            Bus::Local(b) => PubInner::Local(M::local_publisher(b, topic)?),
            Bus::Zenoh(z) => PubInner::Zenoh(z.publisher(topic)?),
        }))
    }

    /// A subscriber of `M` on `topic`.
    pub fn subscriber<M: Message>(&self, topic: &Topic) -> Result<Sub<M>, BusError> {
        Ok(Sub(match self {
            Bus::Local(b) => SubInner::Local(M::local_subscriber(b, topic)?),
            Bus::Zenoh(z) => SubInner::Zenoh(z.subscriber(topic)?),
        }))
    }

    /// Which transport, for messages: `local` or `zenoh`.
    pub fn kind(&self) -> &'static str {
        match self {
            Bus::Local(_) => "local",
            Bus::Zenoh(_) => "zenoh",
        }
    }
}

impl<M: Message> Pub<M> {
    /// Publishes `m`.
    pub fn publish(&self, m: &M) -> Result<(), BusError> {
        match &self.0 {
            PubInner::Local(p) => p.send(m),
            PubInner::Zenoh(p) => p.publish(m),
        }
    }

    /// Hands subscribers that joined late the topic's history (the local transport delivers it
    /// only when asked); call once per loop on publishers of topics with history.
    pub fn serve(&self) -> Result<(), BusError> {
        match &self.0 {
            PubInner::Local(p) => p.serve(),
            PubInner::Zenoh(_) => Ok(()),
        }
    }
}

impl<M: Message> Sub<M> {
    /// The next message, if one waits.
    pub fn receive(&mut self) -> Result<Option<M>, BusError> {
        match &mut self.0 {
            SubInner::Local(s) => s.receive(),
            SubInner::Zenoh(s) => s.receive(),
        }
    }

    /// The newest of the waiting messages (older ones are skipped), and the errors met on the
    /// way (each names the topic), so a bad message is reported and the good ones still arrive.
    pub fn latest(&mut self) -> (Option<M>, Vec<BusError>) {
        let (mut newest, mut errors) = (None, Vec::new());
        for _ in 0..1024 {
            match self.receive() {
                Ok(Some(m)) => newest = Some(m),
                Ok(None) => break,
                Err(e) => errors.push(e),
            }
        }
        (newest, errors)
    }

    /// Every waiting message (at most 1024 per call), and the errors met on the way.
    pub fn drain(&mut self) -> (Vec<M>, Vec<BusError>) {
        let (mut all, mut errors) = (Vec::new(), Vec::new());
        for _ in 0..1024 {
            match self.receive() {
                Ok(Some(m)) => all.push(m),
                Ok(None) => break,
                Err(e) => errors.push(e),
            }
        }
        (all, errors)
    }
}
