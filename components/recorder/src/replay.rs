//! Replay: a recording republished on the bus at its recorded timing (or faster), leaving out
//! what the nodes being replaced publish, so those can run live on the recorded inputs.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use merlin_bus::Bus;
use merlin_bus::any::TopicPublisher;
use merlin_interfaces::topics;

use crate::file::{Recorded, Recording};

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Speed factor (2: twice as fast); infinite: as fast as possible.
    pub speed: f64,
    /// Nodes whose messages are left out (their topics, and their status and heartbeat).
    pub replace: Vec<String>,
    /// Who published what in the recorded run (node → topics, from its effective configuration),
    /// where known: a node that stands in for another (the emulated rover publishing the truth
    /// and scans the registry gives the bridge) is replaced by what it published. Unknown: the
    /// registry's producers.
    pub outputs: Option<BTreeMap<String, Vec<String>>>,
}

impl ReplayOptions {
    /// The recorded run's outputs per node, from the `config` metadata `merlin run` writes
    /// (none for a recording without it, or of an older run).
    pub fn outputs_of(recording: &Recording) -> Option<BTreeMap<String, Vec<String>>> {
        let config: serde_json::Value = serde_json::from_str(recording.metadata.get("config")?).ok()?;
        serde_json::from_value(config.get("outputs")?.clone()).ok()
    }
}

/// Whether `r` is published by one of the nodes in `opts.replace`.
pub fn replaced(r: &Recorded, opts: &ReplayOptions) -> bool {
    let by = |n: &str| opts.replace.iter().any(|x| x == n);
    if r.topic.producer == "*" {
        return r.message.node().is_some_and(|n| by(&n));
    }
    // an operator's topic (goals, e-stops, teleop) has many publishers: an e-stop names its
    // sender, which is replaced when it is a node of the recorded run (the tracker's runaway
    // stop); the rest is the operators'
    if r.topic.producer == "operator" {
        return match r.message.node() {
            Some(n) if opts.outputs.as_ref().is_some_and(|o| o.contains_key(&n)) => by(&n),
            _ => by("operator"),
        };
    }
    let publishes = |topics: &Vec<String>| topics.iter().any(|t| t == r.topic.name);
    match &opts.outputs {
        Some(outputs) if outputs.values().any(publishes) => outputs.iter().any(|(node, topics)| by(node) && publishes(topics)),
        // a run that did not say
        _ => by(r.topic.producer),
    }
}

/// Publishes a recording, one pass.
pub struct Replayer {
    publishers: Vec<TopicPublisher>,
}

impl Replayer {
    /// Publishers for every topic on `bus`.
    pub fn new(bus: &Bus) -> Result<Self, anyhow::Error> {
        let publishers = topics::ALL.iter().map(|t| TopicPublisher::new(bus, t)).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { publishers })
    }

    /// Publishes `recording` once, at its timing scaled by the speed, while `running()`;
    /// `serve()` hands late subscribers the history between messages. Returns the messages
    /// published.
    pub fn play(&self, recording: &Recording, opts: &ReplayOptions, running: &dyn Fn() -> bool) -> Result<u64, anyhow::Error> {
        let Some(first) = recording.messages.first() else { return Ok(0) };
        let t0 = Instant::now();
        let mut sent = 0;
        for r in &recording.messages {
            if !running() {
                break;
            }
            if replaced(r, opts) {
                continue;
            }
            if opts.speed.is_finite() {
                let at = t0 + Duration::from_secs_f64((r.log_time_ns - first.log_time_ns) as f64 * 1e-9 / opts.speed);
                while Instant::now() < at && running() {
                    self.serve()?;
                    std::thread::sleep((at - Instant::now()).min(Duration::from_millis(2)));
                }
            }
            let p = self
                .publishers
                .iter()
                .find(|p| p.topic.name == r.topic.name)
                .ok_or_else(|| anyhow::anyhow!("no publisher for {}", r.topic.name))?;
            p.publish(&r.message)?;
            sent += 1;
        }
        self.serve()?;
        Ok(sent)
    }

    /// Hands late subscribers every topic's history.
    pub fn serve(&self) -> Result<(), anyhow::Error> {
        for p in &self.publishers {
            p.serve()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_bus::any::AnyMessage;
    use merlin_interfaces::{EStop, VehicleState, text};

    #[test]
    fn a_replaced_node_leaves_out_what_it_published_in_the_recorded_run() {
        let truth = Recorded { topic: &topics::TRUTH, log_time_ns: 1, message: AnyMessage::VehicleState(VehicleState::default()) };
        let goal = Recorded { topic: &topics::GOAL, log_time_ns: 2, message: AnyMessage::Goal(Default::default()) };
        let estop = |source: &str| Recorded {
            topic: &topics::ESTOP,
            log_time_ns: 3,
            message: AnyMessage::EStop(EStop { header: Default::default(), engaged: true, source: text(source), reason: text("a drill") }),
        };
        let outputs = |v: &[&str]| v.iter().map(|t| t.to_string()).collect::<Vec<_>>();
        let recorded = BTreeMap::from([
            ("rover".to_string(), outputs(&["truth", "scan"])),
            ("bridge".into(), outputs(&["odom"])),
            ("tracking".into(), outputs(&["drive", "replan", "tracking", "estop"])),
            ("gateway".into(), outputs(&["goal", "estop", "teleop"])),
        ]);
        let opts = |replace: &str, outputs: Option<&BTreeMap<String, Vec<String>>>| ReplayOptions {
            speed: 1.0,
            replace: vec![replace.to_string()],
            outputs: outputs.cloned(),
        };
        // the emulated rover published the truth the registry gives the bridge
        assert!(replaced(&truth, &opts("rover", Some(&recorded))));
        assert!(!replaced(&truth, &opts("bridge", Some(&recorded))), "the live bridge does not publish the world's truth");
        // a recording that does not say: the registry
        assert!(replaced(&truth, &opts("bridge", None)));
        assert!(!replaced(&truth, &opts("rover", None)));
        // an operator's topic is the operators', whichever nodes may also publish it
        assert!(replaced(&goal, &opts("operator", Some(&recorded))));
        assert!(!replaced(&goal, &opts("gateway", Some(&recorded))), "merlin run's own goal stays for the live gateway");
        assert!(replaced(&estop("estop"), &opts("operator", Some(&recorded))), "merlin estop's");
        assert!(!replaced(&estop("run"), &opts("tracking", Some(&recorded))), "the drill's e-stop reaches the live tracker");
        // an e-stop names its sender: the tracker's runaway stop is the tracker's
        assert!(replaced(&estop("tracking"), &opts("tracking", Some(&recorded))));
        assert!(!replaced(&estop("tracking"), &opts("operator", Some(&recorded))));
    }
}
