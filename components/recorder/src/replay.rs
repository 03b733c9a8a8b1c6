//! Replay: a recording republished on the bus at its recorded timing (or faster), leaving out
//! what the nodes being replaced publish, so those can run live on the recorded inputs.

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
}

/// Whether `r` is published by one of the nodes in `replace`.
pub fn replaced(r: &Recorded, replace: &[String]) -> bool {
    let by = |n: &str| replace.iter().any(|x| x == n);
    by(r.topic.producer) || (r.topic.producer == "*" && r.message.node().is_some_and(|n| by(&n)))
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
            if replaced(r, &opts.replace) {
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
