//! The network transport: Zenoh. Messages are CBOR (RFC 8949) under readable keys
//! (`merlin/<robot_id>/<topic>`), so a laptop subscribes by name and any language decodes them.
//!
//! Sessions never scout by multicast: peers and routers are named by explicit endpoints, from a
//! `config/zenoh/*.json5` file and the options. Topics whose QoS keeps history (the map, the
//! trajectory, the status) also answer queries with their last value, so a subscriber that joins
//! late asks for it and gets it, as on the local bus.
//!
//! Receiving never blocks the session: a best-effort topic's subscriber keeps its newest messages
//! in a ring (the oldest dropped, as the header's sequence numbers tell), a reliable one's queue is
//! Zenoh's FIFO. Listening and connecting are strict ([`check_endpoints`]): TLS with mutual
//! authentication (and, listening, access rules), or plain TCP on loopback when asked for.

use std::marker::PhantomData;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use merlin_interfaces::{Priority, Reliability, Topic};
use zenoh::Wait;
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::qos::CongestionControl;
use zenoh::query::Reply;
use zenoh::sample::{Locality, Sample};

use crate::{BusError, Message, SERIALIZED_BYTES, err_key};

/// How to open a Zenoh session.
#[derive(Debug, Clone, Default)]
pub struct ZenohOptions {
    /// A Zenoh configuration file (`config/zenoh/*.json5`); default: Zenoh's defaults.
    pub config: Option<PathBuf>,
    /// `peer`, `client` or `router` (overrides the file).
    pub mode: Option<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447` (override the file).
    pub listen: Vec<String>,
    /// Endpoints to connect to (override the file).
    pub connect: Vec<String>,
}

impl ZenohOptions {
    /// The Zenoh configuration these options describe, multicast scouting off, a blocked link
    /// closed after 1 s.
    pub fn to_config(&self) -> Result<zenoh::Config, BusError> {
        let what = self.config.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "zenoh config".into());
        let mut c = match &self.config {
            Some(p) => zenoh::Config::from_file(p).map_err(|e| err_key(&what, "read config", e))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value).map_err(|e| BusError { topic: what.clone(), what: "config field", detail: format!("{key}: {e}") })
        };
        set(&mut c, "scouting/multicast/enabled", "false".into())?;
        // a link whose reliable messages have been blocked 1 s (Zenoh's default: 5 s) is closed:
        // a stalled peer is cut loose before it holds a node's loop past its heartbeat timeout
        set(&mut c, "transport/link/tx/queue/congestion_control/block/wait_before_close", "1000000".into())?;
        if let Some(m) = &self.mode {
            if !matches!(m.as_str(), "peer" | "client" | "router") {
                return Err(BusError { topic: what, what: "config field", detail: format!("mode: {m:?} is not peer, client or router") });
            }
            set(&mut c, "mode", format!("{m:?}"))?;
        }
        let list = |v: &[String]| format!("[{}]", v.iter().map(|e| format!("{e:?}")).collect::<Vec<_>>().join(","));
        if !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", list(&self.connect))?;
        }
        Ok(c)
    }
}

/// Whether `endpoint` (`tcp/HOST:PORT`) is on loopback (127.0.0.0/8, ::1, localhost).
pub fn on_loopback(endpoint: &str) -> bool {
    let address = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    let host = address.rsplit_once(':').map_or(address, |(h, _)| h).trim_matches(['[', ']']);
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// The value of `key` in `config` (`null` where it has none).
fn config_field(config: &zenoh::Config, key: &str) -> serde_json::Value {
    config.get_json(key).ok().and_then(|j| serde_json::from_str(&j).ok()).unwrap_or_default()
}

/// The endpoints `config` lists under `key` (`listen/endpoints`, `connect/endpoints`) for its
/// mode: Zenoh keeps either one list or one per mode (its defaults: a router and a peer listen on
/// every interface).
pub fn endpoints(config: &zenoh::Config, key: &str) -> Vec<String> {
    let field = |key: &str| config_field(config, key);
    let mode = field("mode").as_str().unwrap_or("peer").to_string();
    let list = match field(key) {
        serde_json::Value::Object(per_mode) => per_mode.get(&mode).cloned().unwrap_or_default(),
        v => v,
    };
    serde_json::from_value(list).unwrap_or_default()
}

/// Checks the endpoints of `config` (read from `file`, or the options): every `tls/` one with
/// mutual authentication, and a listening one with access control on; a plain `tcp/` one only on
/// loopback and only with `plain_tcp_on_loopback`. The error names the file and the field.
pub fn check_endpoints(config: &zenoh::Config, file: &str, plain_tcp_on_loopback: bool) -> Result<(), BusError> {
    let field = |key: &str| config_field(config, key);
    let bad =
        |field: &str, detail: String| Err(BusError { topic: file.to_string(), what: "config field", detail: format!("{field}: {detail}") });
    for (list, listens) in [("listen/endpoints", true), ("connect/endpoints", false)] {
        for e in endpoints(config, list) {
            if e.starts_with("tls/") {
                if field("transport/link/tls/enable_mtls") != serde_json::Value::Bool(true) {
                    return bad(
                        "transport/link/tls/enable_mtls",
                        "must be true (both sides show a certificate of the fleet's authority)".into(),
                    );
                }
                if listens && field("access_control/enabled") != serde_json::Value::Bool(true) {
                    return bad(
                        "access_control/enabled",
                        "must be true where a session listens (deny by default, rights by certificate)".into(),
                    );
                }
            } else if !(plain_tcp_on_loopback && e.starts_with("tcp/") && on_loopback(&e)) {
                return bad(list, format!("{e:?} is not TLS (plain TCP only on loopback, with --plain-tcp-on-loopback)"));
            }
        }
    }
    Ok(())
}

/// One process's Zenoh session.
pub struct ZenohBus {
    session: zenoh::Session,
    robot_id: String,
    remote_only: bool,
}

/// Encodes a message as CBOR, counting the bytes in [`SERIALIZED_BYTES`].
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    encode_value(m)
}

/// Encodes any value as [`encode`] does (a view of a message, [`Message::encode_view`]).
pub fn encode_value<T: serde::Serialize + ?Sized>(m: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(256);
    ciborium::into_writer(m, &mut out).expect("CBOR encoding of a merlin message writes to memory and cannot fail");
    SERIALIZED_BYTES.fetch_add(out.len() as u64, Ordering::Relaxed);
    out
}

/// Decodes a CBOR message received on `key`; the error names the key and the field.
pub fn decode<M: Message>(key: &str, bytes: &[u8]) -> Result<M, BusError> {
    ciborium::from_reader(bytes).map_err(|e| err_key(key, "decode", e))
}

impl ZenohBus {
    /// Opens a session for robot `robot_id`.
    pub fn open(robot_id: &str, opts: &ZenohOptions) -> Result<Self, BusError> {
        merlin_interfaces::check_robot_id(robot_id).map_err(|e| err_key("zenoh", "robot id", e))?;
        let config = opts.to_config()?;
        let session = zenoh::open(config).wait().map_err(|e| err_key("zenoh", "open session", e))?;
        Ok(Self { session, robot_id: robot_id.to_string(), remote_only: false })
    }

    /// Makes every publisher and subscriber made from now on talk to other sessions only: a
    /// gateway that forwards a topic both ways never hears its own messages.
    pub fn remote_only(mut self) -> Self {
        self.remote_only = true;
        self
    }

    fn locality(&self) -> Locality {
        if self.remote_only { Locality::Remote } else { Locality::Any }
    }

    /// The robot id of this session's keys.
    pub fn robot_id(&self) -> &str {
        &self.robot_id
    }

    /// The underlying session (for tools that need raw Zenoh).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// A publisher of `M` on `topic`'s key for this robot.
    pub fn publisher<M: Message>(&self, topic: &Topic) -> Result<ZenohPublisher<M>, BusError> {
        self.publisher_on(&topic.zenoh_key(&self.robot_id), topic)
    }

    /// A publisher of `M` on `key`, with `topic`'s QoS.
    pub fn publisher_on<M: Message>(&self, key: &str, topic: &Topic) -> Result<ZenohPublisher<M>, BusError> {
        let (priority, congestion, express) = match (topic.qos.priority, topic.qos.reliability) {
            (Priority::Control, _) => (zenoh::qos::Priority::RealTime, CongestionControl::Drop, true),
            (Priority::Data, Reliability::Reliable) => (zenoh::qos::Priority::Data, CongestionControl::Block, false),
            (Priority::Data, Reliability::BestEffort) => (zenoh::qos::Priority::Data, CongestionControl::Drop, false),
            (Priority::Bulk, Reliability::Reliable) => (zenoh::qos::Priority::DataLow, CongestionControl::Block, false),
            (Priority::Bulk, Reliability::BestEffort) => (zenoh::qos::Priority::DataLow, CongestionControl::Drop, false),
        };
        let inner = self
            .session
            .declare_publisher(key.to_string())
            .priority(priority)
            .congestion_control(congestion)
            .express(express)
            .allowed_destination(self.locality())
            .wait()
            .map_err(|e| err_key(key, "declare publisher", e))?;
        let last: Arc<Mutex<Option<Vec<u8>>>> = Arc::new(Mutex::new(None));
        let queryable = if topic.qos.history > 0 {
            let (last, reply_key) = (last.clone(), key.to_string());
            let q = self
                .session
                .declare_queryable(key.to_string())
                .callback(move |query| {
                    let value = last.lock().ok().and_then(|l| l.clone());
                    if let Some(bytes) = value {
                        let _ = query.reply(reply_key.clone(), bytes).wait();
                    }
                })
                .wait()
                .map_err(|e| err_key(key, "declare queryable", e))?;
            Some(q)
        } else {
            None
        };
        Ok(ZenohPublisher { inner, last, _queryable: queryable, key: key.to_string(), _m: PhantomData })
    }

    /// A subscriber of `M` on `topic`'s key for this robot (of a best-effort topic: keeping the
    /// newest `topic.qos.buffer` messages).
    pub fn subscriber<M: Message>(&self, topic: &Topic) -> Result<ZenohSubscriber<M>, BusError> {
        self.subscriber_for(&topic.zenoh_key(&self.robot_id), topic)
    }

    /// A subscriber of `M` on key expression `key` (wildcards allowed: `merlin/*/state`) with
    /// `topic`'s QoS: history asked for if it keeps one, the newest kept if it is best effort.
    pub fn subscriber_for<M: Message>(&self, key: &str, topic: &Topic) -> Result<ZenohSubscriber<M>, BusError> {
        let keep = (topic.qos.reliability == Reliability::BestEffort).then_some(topic.qos.buffer.max(1));
        self.declare(key, topic.qos.history > 0, keep)
    }

    /// A subscriber of `M` on key expression `key`, every message queued (reliable); with
    /// `history` it first asks publishers for their last value.
    pub fn subscriber_on<M: Message>(&self, key: &str, history: bool) -> Result<ZenohSubscriber<M>, BusError> {
        self.declare(key, history, None)
    }

    fn declare<M: Message>(&self, key: &str, history: bool, keep_newest: Option<usize>) -> Result<ZenohSubscriber<M>, BusError> {
        let builder = self.session.declare_subscriber(key.to_string()).allowed_origin(self.locality());
        let inner = match keep_newest {
            Some(n) => Inbox::Newest(builder.with(RingChannel::new(n)).wait().map_err(|e| err_key(key, "declare subscriber", e))?),
            None => Inbox::Every(builder.wait().map_err(|e| err_key(key, "declare subscriber", e))?),
        };
        let replies = if history {
            Some(self.session.get(key.to_string()).timeout(Duration::from_secs(5)).wait().map_err(|e| err_key(key, "query history", e))?)
        } else {
            None
        };
        Ok(ZenohSubscriber { inner, replies, key: key.to_string(), _m: PhantomData })
    }
}

/// Publishes `M` on one key.
pub struct ZenohPublisher<M> {
    inner: zenoh::pubsub::Publisher<'static>,
    last: Arc<Mutex<Option<Vec<u8>>>>,
    _queryable: Option<zenoh::query::Queryable<()>>,
    key: String,
    _m: PhantomData<M>,
}

impl<M: Message> ZenohPublisher<M> {
    /// Publishes `m`.
    pub fn publish(&self, m: &M) -> Result<(), BusError> {
        self.publish_encoded(encode(m))
    }

    /// Publishes a message already encoded (by [`Message::encode_view`]).
    pub fn publish_encoded(&self, bytes: Vec<u8>) -> Result<(), BusError> {
        if self._queryable.is_some()
            && let Ok(mut l) = self.last.lock()
        {
            *l = Some(bytes.clone());
        }
        self.inner.put(bytes).encoding(zenoh::bytes::Encoding::APPLICATION_CBOR).wait().map_err(|e| err_key(&self.key, "put", e))
    }
}

/// A subscriber's queue: every message (reliable), or the newest few (best effort).
enum Inbox {
    Every(zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>),
    Newest(zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>),
}

impl Inbox {
    fn try_recv(&self) -> zenoh::Result<Option<Sample>> {
        match self {
            Inbox::Every(s) => s.try_recv(),
            Inbox::Newest(s) => s.try_recv(),
        }
    }
}

/// Receives `M` on one key expression.
pub struct ZenohSubscriber<M> {
    inner: Inbox,
    replies: Option<FifoChannelHandler<Reply>>,
    key: String,
    _m: PhantomData<M>,
}

impl<M: Message> ZenohSubscriber<M> {
    /// The next message with the key it came on, if one waits; a message that does not decode
    /// is an error naming the key (the subscriber goes on).
    pub fn receive_keyed(&mut self) -> Result<Option<(String, M)>, BusError> {
        if let Some(replies) = &self.replies {
            match replies.try_recv() {
                Ok(Some(reply)) => {
                    if let Ok(sample) = reply.result() {
                        let key = sample.key_expr().as_str().to_string();
                        return decode(&key, &sample.payload().to_bytes()).map(|m| Some((key, m)));
                    }
                }
                Ok(None) => {}
                // the query is over: all replies are in
                Err(_) => self.replies = None,
            }
        }
        match self.inner.try_recv() {
            Ok(Some(sample)) => {
                let key = sample.key_expr().as_str().to_string();
                decode(&key, &sample.payload().to_bytes()).map(|m| Some((key, m)))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(err_key(&self.key, "receive", e)),
        }
    }

    /// The next message, if one waits.
    pub fn receive(&mut self) -> Result<Option<M>, BusError> {
        Ok(self.receive_keyed()?.map(|(_, m)| m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, Pose2, VehicleState, topics};

    fn pair() -> (ZenohBus, ZenohBus) {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let a = ZenohBus::open("r1", &ZenohOptions { mode: Some("peer".into()), listen: vec![endpoint.clone()], ..Default::default() })
            .unwrap();
        let b = ZenohBus::open("r1", &ZenohOptions { mode: Some("client".into()), connect: vec![endpoint], ..Default::default() }).unwrap();
        (a, b)
    }

    fn state(seq: u64) -> VehicleState {
        VehicleState { header: Header { seq, ..Default::default() }, pose: Pose2::default(), v: 0.0, phi: 0.0 }
    }

    /// Receives until nothing more comes for 0.5 s.
    fn drain(sub: &mut ZenohSubscriber<VehicleState>) -> Vec<u64> {
        let (mut seqs, mut quiet) = (Vec::new(), std::time::Instant::now());
        while quiet.elapsed() < Duration::from_millis(500) {
            match sub.receive().unwrap() {
                Some(s) => {
                    seqs.push(s.header.seq);
                    quiet = std::time::Instant::now();
                }
                None => std::thread::sleep(Duration::from_millis(1)),
            }
        }
        seqs
    }

    #[test]
    fn a_best_effort_subscriber_keeps_the_newest_without_holding_the_session() {
        let (publisher, subscriber) = pair();
        let key = topics::STATE.zenoh_key("r1");
        let mut newest: ZenohSubscriber<VehicleState> = subscriber.subscriber_for(&key, &topics::STATE).unwrap();
        // reliable on the way (blocking, not dropping): only the subscriber's queue decides
        let publ = publisher.publisher_on::<VehicleState>(&key, &topics::STATUS).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        // nobody reads while 1,000 states arrive (a consumer slower than the topic)
        for seq in 1..=1000 {
            publ.publish(&state(seq)).unwrap();
        }
        std::thread::sleep(Duration::from_secs(1));
        let kept = drain(&mut newest);
        let buffer = topics::STATE.qos.buffer;
        assert!(!kept.is_empty() && kept.len() <= buffer, "the ring keeps at most {buffer}: {}", kept.len());
        assert_eq!(kept.last(), Some(&1000), "the newest is kept, the oldest dropped (a blocking queue stops at {buffer})");
    }

    #[test]
    fn a_reliable_subscriber_gets_every_message_in_order() {
        let (publisher, subscriber) = pair();
        let key = topics::STATUS.zenoh_key("r1");
        let mut every: ZenohSubscriber<VehicleState> = subscriber.subscriber_for(&key, &topics::STATUS).unwrap();
        let publ = publisher.publisher_on::<VehicleState>(&key, &topics::STATUS).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let sender = std::thread::spawn(move || {
            for seq in 1..=1000 {
                publ.publish(&state(seq)).unwrap();
            }
            publ
        });
        let got = drain(&mut every);
        drop(sender.join().unwrap());
        assert_eq!(got, (1..=1000).collect::<Vec<_>>(), "reliable: every message, in order");
    }
}
