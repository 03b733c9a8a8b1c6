//! Every topic at once, whatever its type: [`AnyMessage`] holds one message of any topic, and
//! [`TopicSubscriber`]/[`TopicPublisher`] move it by its [`Topic`]. The recorder, the replayer
//! and the viewer bridge handle every topic this way without a match per message type.

use merlin_interfaces::{
    ClearRequest, DriveCommand, EStop, Goal, Grid, Header, Heartbeat, ParticleCloud, PlanTree, PoseEstimate, ReplanRequest, Scan, Status,
    Topic, TrackingState, Trajectory, VehicleState,
};

use crate::{Bus, BusError, Message, Pub, Sub};

macro_rules! any_messages {
    ($($v:ident),*) => {
        /// One message of any of merlin's topics.
        #[derive(Debug, Clone, PartialEq)]
        pub enum AnyMessage {
            $(
                #[doc = concat!("A `", stringify!($v), "`.")]
                $v($v),
            )*
        }

        enum SubInner {
            $($v(Sub<$v>),)*
        }

        enum PubInner {
            $($v(Pub<$v>),)*
        }

        impl AnyMessage {
            /// The message's header.
            pub fn header(&self) -> Header {
                match self {
                    $(AnyMessage::$v(m) => m.header(),)*
                }
            }

            /// Its payload type's name (as [`Topic::payload`] names it).
            pub fn payload(&self) -> &'static str {
                match self {
                    $(AnyMessage::$v(_) => stringify!($v),)*
                }
            }

            /// The message as JSON (the encoding of recordings).
            pub fn to_json(&self) -> Result<Vec<u8>, String> {
                match self {
                    $(AnyMessage::$v(m) => serde_json::to_vec(m).map_err(|e| e.to_string()),)*
                }
            }

            /// A message of payload type `payload` from JSON; the error says which field failed.
            pub fn from_json(payload: &str, bytes: &[u8]) -> Result<Self, String> {
                match payload {
                    $(stringify!($v) => {
                        let de = &mut serde_json::Deserializer::from_slice(bytes);
                        serde_path_to_error::deserialize(de).map(AnyMessage::$v).map_err(|e| format!("{}: {}", e.path(), e.inner()))
                    })*
                    other => Err(format!("unknown payload type {other:?}")),
                }
            }
        }

        fn subscribe(bus: &Bus, topic: &Topic) -> Result<SubInner, BusError> {
            match topic.payload {
                $(stringify!($v) => Ok(SubInner::$v(bus.subscriber(topic)?)),)*
                other => Err(unknown(topic, other)),
            }
        }

        fn advertise(bus: &Bus, topic: &Topic) -> Result<PubInner, BusError> {
            match topic.payload {
                $(stringify!($v) => Ok(PubInner::$v(bus.publisher(topic)?)),)*
                other => Err(unknown(topic, other)),
            }
        }

        impl TopicSubscriber {
            /// Every waiting message (at most 1024), and the errors met on the way.
            pub fn drain(&mut self) -> (Vec<AnyMessage>, Vec<BusError>) {
                match &mut self.inner {
                    $(SubInner::$v(s) => {
                        let (ms, errors) = s.drain();
                        (ms.into_iter().map(AnyMessage::$v).collect(), errors)
                    })*
                }
            }
        }

        impl TopicPublisher {
            /// Publishes `m`, which must be of the topic's type.
            pub fn publish(&self, m: &AnyMessage) -> Result<(), BusError> {
                match (&self.inner, m) {
                    $((PubInner::$v(p), AnyMessage::$v(m)) => p.publish(m),)*
                    _ => Err(BusError {
                        topic: self.topic.name.into(),
                        what: "publish",
                        detail: format!("a {} on a topic of {}", m.payload(), self.topic.payload),
                    }),
                }
            }

            /// Hands late subscribers the topic's history (see [`Pub::serve`]).
            pub fn serve(&self) -> Result<(), BusError> {
                match &self.inner {
                    $(PubInner::$v(p) => p.serve(),)*
                }
            }
        }
    };
}

any_messages!(
    VehicleState,
    PoseEstimate,
    Goal,
    DriveCommand,
    EStop,
    ReplanRequest,
    ClearRequest,
    TrackingState,
    Status,
    Heartbeat,
    Grid,
    Trajectory,
    Scan,
    PlanTree,
    ParticleCloud
);

fn unknown(topic: &Topic, payload: &str) -> BusError {
    BusError { topic: topic.name.into(), what: "open topic", detail: format!("unknown payload type {payload:?}") }
}

impl AnyMessage {
    /// Who published it, for messages that say (status and heartbeat carry their node's name).
    pub fn node(&self) -> Option<String> {
        match self {
            AnyMessage::Status(s) => Some(s.node.to_string()),
            AnyMessage::Heartbeat(h) => Some(h.node.to_string()),
            AnyMessage::EStop(e) => Some(e.source.to_string()),
            _ => None,
        }
    }
}

/// A subscriber of one topic, of whatever type.
pub struct TopicSubscriber {
    /// The topic.
    pub topic: Topic,
    inner: SubInner,
}

impl TopicSubscriber {
    /// Subscribes to `topic` on `bus`.
    pub fn new(bus: &Bus, topic: &Topic) -> Result<Self, BusError> {
        Ok(Self { topic: *topic, inner: subscribe(bus, topic)? })
    }
}

/// A publisher on one topic, of whatever type.
pub struct TopicPublisher {
    /// The topic.
    pub topic: Topic,
    inner: PubInner,
}

impl TopicPublisher {
    /// A publisher on `topic` on `bus`.
    pub fn new(bus: &Bus, topic: &Topic) -> Result<Self, BusError> {
        Ok(Self { topic: *topic, inner: advertise(bus, topic)? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Frame, text};

    #[test]
    fn json_round_trip_of_any_message() {
        let h = Header { stamp_ns: 3, seq: 4, frame: Frame::Map };
        let m = AnyMessage::Status(Status { header: h, node: text("mapping"), level: Default::default(), code: 2, reason: text("ok") });
        let back = AnyMessage::from_json(m.payload(), &m.to_json().unwrap()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.header(), h);
        assert_eq!(back.node().as_deref(), Some("mapping"));
        let e = AnyMessage::from_json("Goal", br#"{"header":{"stamp_ns":1,"seq":1,"frame":"map"},"pose":{"x":"a"}}"#).unwrap_err();
        assert!(e.contains("pose.x"), "names the field: {e}");
        assert!(AnyMessage::from_json("Nope", b"{}").unwrap_err().contains("Nope"));
        // recordings replay bit for bit: every f64 reads back as written
        let mut x = 0.1f64;
        for _ in 0..2000 {
            x = x * 1.618_033_988_749_895 + 1e-7;
            x = x.fract() * 37.0 - 11.0;
            let m = AnyMessage::VehicleState(VehicleState {
                pose: merlin_interfaces::Pose2 { x, y: -x / 3.0, theta: x.sin() },
                ..Default::default()
            });
            assert_eq!(AnyMessage::from_json("VehicleState", &m.to_json().unwrap()).unwrap(), m, "{x:e}");
        }
    }
}
