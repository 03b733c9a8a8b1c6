//! [`Bus`]: one publish/subscribe API over the local (iceoryx2) and the network (Zenoh)
//! transport, so where a node runs is a matter of configuration.

use merlin_interfaces::{Reliability, Topic};

use crate::gaps::Gaps;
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

/// Receives one kind of message on one topic. On the local bus a reliable topic's sequence
/// numbers are followed per publisher ([`Gaps`]): a loss comes out among the errors of
/// [`Sub::latest`], [`Sub::drain`] and the view readers, naming the topic (what `lost`).
pub struct Sub<M: Message> {
    inner: SubInner<M>,
    gaps: Option<Gaps>,
    topic: Topic,
}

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
        let inner = match self {
            Bus::Local(b) => SubInner::Local(M::local_subscriber(b, topic)?),
            Bus::Zenoh(z) => SubInner::Zenoh(z.subscriber(topic)?),
        };
        let followed = matches!(self, Bus::Local(_)) && topic.qos.reliability == Reliability::Reliable;
        Ok(Sub { inner, gaps: followed.then(Gaps::default), topic: *topic })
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
        match &mut self.inner {
            SubInner::Local(s) => Ok(s.receive()?.map(|(m, publisher)| {
                if let Some(g) = self.gaps.as_mut() {
                    g.see(publisher, m.header().seq);
                }
                m
            })),
            SubInner::Zenoh(s) => s.receive(),
        }
    }

    /// Messages of this topic lost so far (reliable topics on the local bus; 0 elsewhere).
    pub fn lost(&self) -> u64 {
        self.gaps.as_ref().map_or(0, Gaps::lost)
    }

    /// The losses since the last report, as an error naming the topic.
    fn losses(&mut self) -> Option<BusError> {
        let said = self.gaps.as_mut()?.report(self.topic.qos.buffer.max(self.topic.qos.history).max(1))?;
        Some(BusError { topic: self.topic.name.to_string(), what: "lost", detail: said })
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
        errors.extend(self.losses());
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
        errors.extend(self.losses());
        (all, errors)
    }

    /// Reads the newest waiting message in place with `read` (on the local bus nothing is
    /// copied; on Zenoh the decoded message is read), skipping older ones.
    pub fn latest_view<R>(&mut self, read: impl FnOnce(M::View<'_>) -> R) -> (Option<R>, Vec<BusError>) {
        let mut read = Some(read);
        let mut out = None;
        let mut errors = self.views(true, &mut |v| out = read.take().map(|f| f(v)));
        errors.extend(self.losses());
        (out, errors)
    }

    /// Reads every waiting message (at most 1024) in place with `read`, in order.
    pub fn drain_view(&mut self, mut read: impl FnMut(M::View<'_>)) -> Vec<BusError> {
        let mut errors = self.views(false, &mut read);
        errors.extend(self.losses());
        errors
    }

    fn views(&mut self, newest_only: bool, read: &mut dyn FnMut(M::View<'_>)) -> Vec<BusError> {
        match &mut self.inner {
            SubInner::Local(s) => {
                let gaps = &mut self.gaps;
                let mut seen = |publisher: u128, h: merlin_interfaces::Header| {
                    if let Some(g) = gaps.as_mut() {
                        g.see(publisher, h.seq);
                    }
                };
                s.views(newest_only, &mut seen, read)
            }
            SubInner::Zenoh(_) => {
                if newest_only {
                    let (m, errors) = self.latest();
                    if let Some(m) = &m {
                        read(m.view());
                    }
                    errors
                } else {
                    let (all, errors) = self.drain();
                    all.iter().for_each(|m| read(m.view()));
                    errors
                }
            }
        }
    }
}
