//! [`Message`]: what a type needs to travel on both transports. Fixed-size messages go through
//! iceoryx2 as they are; the variable-size ones ([`Grid`], [`Trajectory`], [`Scan`]) as their
//! header plus a slice written straight into the loaned shared memory. A subscriber either takes
//! an owned message (a copy out of shared memory, counted in [`crate::COPIED_BYTES`]) or reads a
//! [`Message::View`] in place: a reference to a fixed-size message, the header and the elements
//! of a variable-size one, still in shared memory.

use std::fmt::Debug;

use merlin_interfaces::{
    ClearRequest, DriveCommand, EStop, Goal, Grid, GridHeader, Header, Heartbeat, Particle, ParticleCloud, ParticlesHeader, PlanTree,
    PlanTreeHeader, PoseEstimate, ReplanRequest, Scan, ScanHeader, Status, Topic, TrackingState, Trajectory, TrajectoryHeader,
    TrajectoryPoint, TreeEdge, VehicleState,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::local::{LocalBus, Publisher, SlicePublisher, SliceSubscriber, Subscriber};
use crate::{BusError, copied};

/// Sends one kind of message on the local bus.
pub trait LocalSend<M> {
    /// Publishes `m`.
    fn send(&self, m: &M) -> Result<(), BusError>;
    /// Hands late subscribers the history.
    fn serve(&self) -> Result<(), BusError>;
}

/// Receives one kind of message on the local bus.
pub trait LocalReceive<M: Message> {
    /// The next message and the id of the publisher that sent it, if one waits (a copy).
    fn receive(&self) -> Result<Option<(M, u128)>, BusError>;
    /// Every waiting message (at most 1024) read in place: `seen(publisher, header)` for each,
    /// `read(view)` for each or, with `newest_only`, for the newest alone. The errors met.
    fn views(&self, newest_only: bool, seen: &mut dyn FnMut(u128, Header), read: &mut dyn FnMut(M::View<'_>)) -> Vec<BusError>;
}

/// A message of merlin's graph: serde for the network and recordings, and a way onto iceoryx2.
pub trait Message: Serialize + DeserializeOwned + Clone + Debug + 'static {
    /// The message read in place: a reference for a fixed-size message, the header and the
    /// elements for a variable-size one.
    type View<'a>;
    /// An owned message's view (what a subscriber on Zenoh hands to a reader of views).
    fn view(&self) -> Self::View<'_>;
    /// The network encoding (CBOR) of a view, byte for byte that of the owned message: a
    /// forwarder encodes what it reads in place without copying it out first.
    fn encode_view(v: Self::View<'_>) -> Vec<u8>;
    /// A local publisher of this message on `topic`.
    fn local_publisher(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalSend<Self>>, BusError>;
    /// A local subscriber of this message on `topic`.
    fn local_subscriber(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalReceive<Self>>, BusError>;
    /// The message's header (stamp, sequence number, frame).
    fn header(&self) -> Header;
}

macro_rules! fixed_message {
    ($($t:ty),*) => {$(
        impl LocalSend<$t> for Publisher<$t> {
            fn send(&self, m: &$t) -> Result<(), BusError> {
                self.publish(*m)
            }
            fn serve(&self) -> Result<(), BusError> {
                Publisher::serve(self)
            }
        }
        impl LocalReceive<$t> for Subscriber<$t> {
            fn receive(&self) -> Result<Option<($t, u128)>, BusError> {
                Subscriber::receive_from(self)
            }
            fn views(
                &self,
                newest_only: bool,
                seen: &mut dyn FnMut(u128, Header),
                read: &mut dyn FnMut(<$t as Message>::View<'_>),
            ) -> Vec<BusError> {
                let (mut errors, mut newest) = (Vec::new(), None);
                for _ in 0..1024 {
                    let got = self.receive_in_place(|id, m| {
                        seen(id, m.header);
                        if newest_only {
                            copied(std::mem::size_of::<$t>());
                            newest = Some(*m);
                        } else {
                            read(m);
                        }
                    });
                    match got {
                        Ok(Some(())) => {}
                        Ok(None) => break,
                        Err(e) => errors.push(e),
                    }
                }
                if let Some(m) = &newest {
                    read(m);
                }
                errors
            }
        }
        impl Message for $t {
            type View<'a> = &'a $t;
            fn view(&self) -> &$t {
                self
            }
            fn encode_view(v: &$t) -> Vec<u8> {
                crate::remote::encode_value(v)
            }
            fn local_publisher(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalSend<Self>>, BusError> {
                Ok(Box::new(bus.publisher::<$t>(topic)?))
            }
            fn local_subscriber(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalReceive<Self>>, BusError> {
                Ok(Box::new(bus.subscriber::<$t>(topic)?))
            }
            fn header(&self) -> Header {
                self.header
            }
        }
    )*};
}

fixed_message!(VehicleState, PoseEstimate, Goal, DriveCommand, EStop, ReplanRequest, ClearRequest, TrackingState, Status, Heartbeat);

macro_rules! slice_message {
    ($t:ty, $r:ident, $h:ty, $e:ty, $info:ident, $items:ident) => {
        impl LocalSend<$t> for SlicePublisher<$h, $e> {
            fn send(&self, m: &$t) -> Result<(), BusError> {
                self.publish_slice(m.$info, &m.$items)
            }
            fn serve(&self) -> Result<(), BusError> {
                SlicePublisher::serve(self)
            }
        }
        impl LocalReceive<$t> for SliceSubscriber<$h, $e> {
            fn receive(&self) -> Result<Option<($t, u128)>, BusError> {
                self.receive_from_with(|id, h, items| {
                    copied(std::mem::size_of::<$h>() + std::mem::size_of_val(items));
                    (<$t>::from_parts(*h, items.to_vec()), id)
                })
            }
            fn views(
                &self,
                newest_only: bool,
                seen: &mut dyn FnMut(u128, Header),
                read: &mut dyn FnMut(<$t as Message>::View<'_>),
            ) -> Vec<BusError> {
                SliceSubscriber::views(self, newest_only, &mut |id, h: &$h| seen(id, h.header), &mut |h, items| read((h, items)))
            }
        }
        impl Message for $t {
            type View<'a> = (&'a $h, &'a [$e]);
            fn view(&self) -> Self::View<'_> {
                (&self.$info, &self.$items)
            }
            fn encode_view((info, items): Self::View<'_>) -> Vec<u8> {
                crate::remote::encode_value(&merlin_interfaces::$r { $info: info, $items: items })
            }
            fn local_publisher(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalSend<Self>>, BusError> {
                Ok(Box::new(bus.slice_publisher::<$h, $e>(topic)?))
            }
            fn local_subscriber(bus: &LocalBus, topic: &Topic) -> Result<Box<dyn LocalReceive<Self>>, BusError> {
                Ok(Box::new(bus.slice_subscriber::<$h, $e>(topic)?))
            }
            fn header(&self) -> Header {
                self.$info.header
            }
        }
    };
}

/// Builds an owned message from its header and elements.
trait FromParts<H, E> {
    fn from_parts(h: H, items: Vec<E>) -> Self;
}

impl FromParts<GridHeader, i8> for Grid {
    fn from_parts(info: GridHeader, cells: Vec<i8>) -> Self {
        Grid { info, cells }
    }
}

impl FromParts<TrajectoryHeader, TrajectoryPoint> for Trajectory {
    fn from_parts(info: TrajectoryHeader, points: Vec<TrajectoryPoint>) -> Self {
        Trajectory { info, points }
    }
}

impl FromParts<ScanHeader, f32> for Scan {
    fn from_parts(info: ScanHeader, ranges: Vec<f32>) -> Self {
        Scan { info, ranges }
    }
}

impl FromParts<PlanTreeHeader, TreeEdge> for PlanTree {
    fn from_parts(info: PlanTreeHeader, edges: Vec<TreeEdge>) -> Self {
        PlanTree { info, edges }
    }
}

impl FromParts<ParticlesHeader, Particle> for ParticleCloud {
    fn from_parts(info: ParticlesHeader, particles: Vec<Particle>) -> Self {
        ParticleCloud { info, particles }
    }
}

slice_message!(Grid, GridRef, GridHeader, i8, info, cells);
slice_message!(ParticleCloud, ParticleCloudRef, ParticlesHeader, Particle, info, particles);
slice_message!(PlanTree, PlanTreeRef, PlanTreeHeader, TreeEdge, info, edges);
slice_message!(Trajectory, TrajectoryRef, TrajectoryHeader, TrajectoryPoint, info, points);
slice_message!(Scan, ScanRef, ScanHeader, f32, info, ranges);

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Frame, TrajectoryPoint, TreeEdge};

    fn same<M: Message + PartialEq>(m: M) {
        assert_eq!(M::encode_view(m.view()), crate::remote::encode(&m), "{}", std::any::type_name::<M>());
    }

    #[test]
    fn a_view_encodes_as_its_owned_message() {
        let header = Header { stamp_ns: 5, seq: 6, frame: Frame::Map };
        same(Grid { info: GridHeader { header, width: 3, height: 1, resolution: 0.1, ..Default::default() }, cells: vec![-1, 0, 100] });
        same(Scan { info: ScanHeader { header, ..Default::default() }, ranges: vec![1.5, f32::INFINITY, 0.25] });
        same(Trajectory {
            info: TrajectoryHeader { header, plan_id: 3, ..Default::default() },
            points: vec![TrajectoryPoint { x: 1.0, ..Default::default() }; 3],
        });
        same(PlanTree { info: PlanTreeHeader { header, ..Default::default() }, edges: vec![TreeEdge::default(); 2] });
        same(ParticleCloud {
            info: ParticlesHeader { header, total: 9 },
            particles: vec![Particle { weight: 0.5, ..Default::default() }; 2],
        });
        same(VehicleState { header, v: 0.5, ..Default::default() });
    }
}
