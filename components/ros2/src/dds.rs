//! The DDS side: one participant per process on the ROS domain and discovery range that ROS 2's
//! own environment variables choose (`ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`, and the
//! older `ROS_LOCALHOST_ONLY`), topics by their ROS names and types, and QoS by ROS convention.
//!
//! ros2-client's `Context::new()` always takes domain 0 and every interface, so the participant
//! is built here with RustDDS's builder: on `LOCALHOST` it joins no multicast group and sends
//! discovery only to 127.0.0.1 (as rmw_fastrtps does on that range), so nothing leaves the machine.

use std::net::Ipv4Addr;
use std::time::Duration;

use anyhow::{Context as _, Result, anyhow, bail};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription};

use crate::msg::RosType;

/// Where DDS discovery looks, as ROS 2 Jazzy's `ROS_AUTOMATIC_DISCOVERY_RANGE` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Range {
    /// This machine only (loopback).
    Localhost,
    /// The machine's networks (multicast), ROS's default.
    Subnet,
}

/// The ROS domain and discovery range of this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Discovery {
    /// `ROS_DOMAIN_ID` (0 when unset).
    pub domain: u16,
    /// The discovery range.
    pub range: Range,
}

impl Discovery {
    /// From the values of `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` and
    /// `ROS_LOCALHOST_ONLY` (each `None` when unset; `ROS_LOCALHOST_ONLY=1` wins, as in Jazzy's
    /// rcl); a value ROS would not take is an error naming the variable. `OFF` (no discovery at
    /// all) is refused: a bridge that finds no one would be silent.
    pub fn from_vars(domain: Option<&str>, range: Option<&str>, localhost_only: Option<&str>) -> Result<Self> {
        let domain = match domain.map(str::trim).filter(|s| !s.is_empty()) {
            None => 0,
            Some(s) => match s.parse::<u16>() {
                Ok(d) if d <= 232 => d,
                _ => bail!("ROS_DOMAIN_ID: {s:?} is not a domain id (0 to 232)"),
            },
        };
        let range = match range.map(str::trim).filter(|s| !s.is_empty()) {
            _ if localhost_only.map(str::trim) == Some("1") => Range::Localhost,
            None | Some("SYSTEM_DEFAULT") | Some("SUBNET") => Range::Subnet,
            Some("LOCALHOST") => Range::Localhost,
            Some("OFF") => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE: OFF is not supported (merlin-ros2 would reach no one)"),
            Some(other) => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE: {other:?} is not one of SUBNET, LOCALHOST, SYSTEM_DEFAULT"),
        };
        Ok(Discovery { domain, range })
    }

    /// From this process's environment.
    pub fn from_env() -> Result<Self> {
        let var = |n: &str| std::env::var(n).ok();
        Self::from_vars(
            var("ROS_DOMAIN_ID").as_deref(),
            var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref(),
            var("ROS_LOCALHOST_ONLY").as_deref(),
        )
    }

    /// The process's DDS participant, as a ros2-client context.
    pub fn context(&self) -> Result<Context> {
        let mut b = rustdds::DomainParticipantBuilder::new(self.domain);
        if self.range == Range::Localhost {
            b = b.with_only_networks([Ipv4Addr::LOCALHOST]);
        }
        let participant = b.build().map_err(|e| anyhow!("DDS participant on domain {}: {e}", self.domain))?;
        Context::from_domain_participant(participant).map_err(|e| anyhow!("ROS 2 context: {e}"))
    }
}

/// A ROS node named `name` in namespace `/` (no rosout, no parameter services: merlin's nodes
/// are configured by their command lines).
pub fn node(context: &Context, name: &str) -> Result<Node> {
    let n = NodeName::new("/", name).map_err(|e| anyhow!("ROS node name {name:?}: {e}"))?;
    context
        .new_node(n, NodeOptions::new().enable_rosout(false).start_parameter_services(false))
        .map_err(|e| anyhow!("ROS node {name}: {e}"))
}

/// QoS by ROS convention.
pub mod qos {
    use super::*;

    /// Latched: reliable, transient local, the last one (`/map`, `/tf_static`, `/amcl_pose`),
    /// as map_server and AMCL publish them; a late subscriber (RViz) gets the last message.
    pub fn latched() -> QosProfile {
        QosProfile::default()
            .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 })
    }

    /// ROS's default: reliable, volatile, the last `depth`.
    pub fn reliable(depth: usize) -> QosProfile {
        QosProfile::default()
            .reliability_reliable(WhenFull::Wait(Duration::from_millis(20)))
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth })
    }

    /// Sensor data (rclpy's `qos_profile_sensor_data`): best effort, the last 5.
    pub fn sensor() -> QosProfile {
        QosProfile::default().reliability(Reliability::BestEffort).durability(Durability::Volatile).history(History::KeepLast { depth: 5 })
    }

    /// The profile of ROS topic `topic` (`crate::translate::qos_of`).
    pub fn of(topic: &str) -> QosProfile {
        let q = crate::translate::qos_of(topic);
        match (q.reliable, q.latched) {
            (true, true) => latched(),
            (true, false) => reliable(q.depth),
            (false, _) => sensor().history(History::KeepLast { depth: q.depth }),
        }
    }
}

fn topic<M: RosType>(node: &mut Node, name: &str, qos: &QosProfile) -> Result<rustdds::Topic> {
    let n = Name::new("/", name).map_err(|e| anyhow!("ROS topic name {name:?}: {e}"))?;
    node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), qos).with_context(|| format!("ROS topic /{name}"))
}

/// A publisher of `/name`, with the topic's QoS ([`qos::of`]).
pub fn publisher<M: RosType>(node: &mut Node, name: &str) -> Result<Publisher<M>> {
    let qos = qos::of(&format!("/{name}"));
    let t = topic::<M>(node, name, &qos)?;
    node.create_publisher(&t, Some(qos)).with_context(|| format!("ROS publisher of /{name}"))
}

/// A subscription of `/name`, with the topic's QoS ([`qos::of`]).
pub fn subscription<M: RosType>(node: &mut Node, name: &str) -> Result<Subscription<M>> {
    let qos = qos::of(&format!("/{name}"));
    let t = topic::<M>(node, name, &qos)?;
    node.create_subscription(&t, Some(qos)).with_context(|| format!("ROS subscription of /{name}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_environment_chooses_domain_and_range_as_ros_does() {
        let d = |a, b, c| Discovery::from_vars(a, b, c);
        assert_eq!(d(None, None, None).unwrap(), Discovery { domain: 0, range: Range::Subnet });
        assert_eq!(d(Some("42"), Some("LOCALHOST"), None).unwrap(), Discovery { domain: 42, range: Range::Localhost });
        assert_eq!(d(None, None, Some("1")).unwrap().range, Range::Localhost, "the older ROS_LOCALHOST_ONLY");
        assert_eq!(d(None, Some("SUBNET"), Some("1")).unwrap().range, Range::Localhost, "ROS_LOCALHOST_ONLY=1 wins, as in rcl");
        assert!(d(Some("233"), None, None).unwrap_err().to_string().contains("ROS_DOMAIN_ID"));
        assert!(d(Some("x"), None, None).unwrap_err().to_string().contains("ROS_DOMAIN_ID"));
        assert!(d(None, Some("OFF"), None).unwrap_err().to_string().contains("OFF"));
        assert!(d(None, Some("LAN"), None).unwrap_err().to_string().contains("ROS_AUTOMATIC_DISCOVERY_RANGE"));
    }
}
