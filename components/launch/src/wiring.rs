//! A graph's wiring checked against the topic registry (`merlin_interfaces::topics`): every topic
//! a node names exists and carries the payload the node says; a node publishes only topics the
//! registry gives it (or an operator's, or every node's); every topic a node reads is published
//! by a node of the graph, on any host, or comes from an operator (`merlin goal`, a gateway).

use anyhow::{Result, bail};
use merlin_interfaces::topics::{self, Topic};

use crate::graph::NodeSpec;

/// The registry's producer for topics that operators send from outside the graph.
const OPERATOR: &str = "operator";
/// The registry's producer for topics every node publishes.
const EVERY_NODE: &str = "*";

fn topic(field: &str, name: &str, payload: &str) -> Result<&'static Topic> {
    let Some(t) = topics::by_name(name) else {
        let known: Vec<&str> = topics::ALL.iter().map(|t| t.name).collect();
        bail!("{field}.{name}: no such topic (topics: {})", known.join(", "));
    };
    if payload != t.payload {
        bail!("{field}.{name}: the topic carries {}, not {payload}", t.payload);
    }
    Ok(t)
}

/// Whether `node` may publish `producer`'s topics: the simulated rover (`merlin-motor-emulator
/// --world`) stands in for the bridge's sensors, and a simulator (`--pose sim`) or a serial
/// bridge on `state` for the localisation (the pose with nothing to estimate it).
fn stands_in(node: &str, producer: &str) -> bool {
    matches!((node, producer), ("rover", "bridge") | ("rover", "localisation") | ("bridge", "localisation"))
}

/// Checks the inputs and outputs of `nodes` (errors name `node[i].inputs.TOPIC` or `.outputs`).
pub fn check(nodes: &[NodeSpec]) -> Result<()> {
    for (i, n) in nodes.iter().enumerate() {
        for (name, payload) in &n.outputs {
            let t = topic(&format!("node[{i}].outputs"), name, payload)?;
            if t.producer != n.name && t.producer != OPERATOR && t.producer != EVERY_NODE && !stands_in(&n.name, t.producer) {
                bail!("node[{i}].outputs.{name}: the topic is published by {}, not by {}", t.producer, n.name);
            }
        }
        for (name, payload) in &n.inputs {
            if name == "*" && payload == "*" {
                continue;
            }
            let t = topic(&format!("node[{i}].inputs"), name, payload)?;
            let published = t.producer == OPERATOR || t.producer == EVERY_NODE || nodes.iter().any(|m| m.outputs.contains_key(name));
            if !published {
                bail!("node[{i}].inputs.{name}: no node of the graph publishes it (the registry's producer: {})", t.producer);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Graph, Restart};

    fn node(name: &str, inputs: &[(&str, &str)], outputs: &[(&str, &str)]) -> NodeSpec {
        let mut n = NodeSpec::new(name, "x", vec![], Restart::Never);
        n.inputs = inputs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        n.outputs = outputs.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        n
    }

    #[test]
    fn the_shipped_graph_is_wired_as_the_registry_says() {
        let g = Graph::shipped().unwrap();
        check(&g.nodes).unwrap();
        let tracking = g.nodes.iter().find(|n| n.name == "tracking").unwrap();
        assert_eq!(tracking.outputs.get("drive").map(String::as_str), Some("DriveCommand"));
        for n in ["mapping", "planning", "tracking"] {
            let node = g.nodes.iter().find(|m| m.name == n).unwrap();
            assert!(!node.inputs.contains_key("truth"), "{n} never reads the simulation's ground truth");
        }
    }

    #[test]
    fn wrong_wiring_is_refused_with_the_field_named() {
        let bridge = node("bridge", &[("drive", "DriveCommand")], &[("state", "VehicleState")]);
        let tracking = node("tracking", &[("state", "VehicleState")], &[("drive", "DriveCommand")]);
        check(&[bridge.clone(), tracking]).unwrap();
        let e = check(std::slice::from_ref(&bridge)).unwrap_err().to_string();
        assert!(e.contains("node[0].inputs.drive") && e.contains("no node"), "{e}");
        let e = check(&[node("mapping", &[], &[("drive", "DriveCommand")])]).unwrap_err().to_string();
        assert!(e.contains("node[0].outputs.drive") && e.contains("published by tracking"), "{e}");
        let e = check(&[node("bridge", &[], &[("state", "Grid")])]).unwrap_err().to_string();
        assert!(e.contains("outputs.state") && e.contains("carries VehicleState"), "{e}");
        let e = check(&[node("bridge", &[], &[("odometry", "VehicleState")])]).unwrap_err().to_string();
        assert!(e.contains("outputs.odometry: no such topic"), "{e}");
        // the emulated rover stands in for the bridge's sensors, nobody else does
        check(&[node("rover", &[], &[("state", "VehicleState"), ("scan", "Scan")])]).unwrap();
        let e = check(&[node("mapping", &[], &[("state", "VehicleState")])]).unwrap_err().to_string();
        assert!(e.contains("published by localisation"), "{e}");
        check(&[node("bridge", &[], &[("state", "VehicleState")])]).unwrap();
        let e = check(&[node("localisation", &[], &[("odom", "VehicleState")])]).unwrap_err().to_string();
        assert!(e.contains("published by bridge"), "{e}");
        // goals come from operators outside the graph
        check(&[node("planning", &[("goal", "Goal")], &[])]).unwrap();
    }
}
