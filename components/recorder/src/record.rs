//! The recording loop: every topic drained on the caller's thread (so the bus never waits on the
//! disk), encoded and written on a writer thread, through a queue bounded in messages and in
//! bytes (so memory stays bounded; if the disk cannot keep up, the bus buffers overflow and the
//! gaps say so).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use merlin_bus::any::{AnyMessage, TopicSubscriber};
use merlin_bus::node::now_ns;
use merlin_bus::{Bus, BusError};
use merlin_interfaces::Topic;

use crate::file::{FileError, McapWriter};
use crate::gaps::{Gap, GapTracker};

/// Messages waiting for the writer thread at most.
pub const QUEUE: usize = 8192;
/// Bytes (of messages in memory) waiting for the writer thread at most.
pub const QUEUE_BYTES: usize = 256 << 20;

/// About how much memory a message holds.
fn size_of(m: &AnyMessage) -> usize {
    128 + match m {
        AnyMessage::Grid(g) => g.cells.len(),
        AnyMessage::Trajectory(t) => t.points.len() * std::mem::size_of::<merlin_interfaces::TrajectoryPoint>(),
        AnyMessage::PlanTree(t) => t.edges.len() * std::mem::size_of::<merlin_interfaces::TreeEdge>(),
        AnyMessage::Scan(s) => s.ranges.len() * 4,
        AnyMessage::ParticleCloud(c) => c.particles.len() * std::mem::size_of::<merlin_interfaces::Particle>(),
        _ => 0,
    }
}

/// What a recording held, when it ends.
#[derive(Debug, Clone, Default)]
pub struct RecordReport {
    /// Messages written per topic.
    pub messages: BTreeMap<String, u64>,
    /// Every gap seen.
    pub gaps: Vec<Gap>,
    /// Messages missing, in all.
    pub missing: u64,
    /// Publishers that started over.
    pub restarts: u64,
}

impl RecordReport {
    /// Messages written, in all.
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

type Item = (&'static Topic, u64, AnyMessage);

/// Records the topics of a bus into an MCAP file while [`Recorder::poll`] is called.
pub struct Recorder {
    subscribers: Vec<(&'static Topic, TopicSubscriber)>,
    queue: Option<SyncSender<Item>>,
    writer: Option<JoinHandle<Result<(), FileError>>>,
    tracker: GapTracker,
    report: RecordReport,
    inflight: Arc<AtomicUsize>,
}

fn write_all(mut w: McapWriter, rx: Receiver<Item>, inflight: Arc<AtomicUsize>) -> Result<(), FileError> {
    while let Ok((topic, log_time, m)) = rx.recv() {
        w.write(topic, log_time, &m)?;
        inflight.fetch_sub(size_of(&m), Ordering::Relaxed);
    }
    w.finish()
}

impl Recorder {
    /// Subscribes to `topics` on `bus` and creates `path` with `metadata`.
    pub fn start(bus: &Bus, path: &Path, topics: &[&'static Topic], metadata: &BTreeMap<String, String>) -> Result<Self, anyhow::Error> {
        let subscribers = topics.iter().map(|t| Ok((*t, TopicSubscriber::new(bus, t)?))).collect::<Result<Vec<_>, BusError>>()?;
        let w = McapWriter::create(path, metadata)?;
        let (tx, rx) = sync_channel(QUEUE);
        let inflight = Arc::new(AtomicUsize::new(0));
        let counter = inflight.clone();
        let writer = std::thread::Builder::new().name("mcap-writer".into()).spawn(move || write_all(w, rx, counter))?;
        let (tracker, report) = (GapTracker::default(), RecordReport::default());
        Ok(Self { subscribers, queue: Some(tx), writer: Some(writer), tracker, report, inflight })
    }

    /// Takes every waiting message of every topic; returns the gaps found and the bus errors.
    pub fn poll(&mut self) -> Result<(Vec<Gap>, Vec<BusError>), anyhow::Error> {
        let (mut gaps, mut errors) = (Vec::new(), Vec::new());
        for (topic, sub) in &mut self.subscribers {
            let (ms, es) = sub.drain();
            errors.extend(es);
            let t = now_ns();
            for m in ms {
                let publisher = m.node().unwrap_or_else(|| topic.name.to_string());
                if let Some(g) = self.tracker.see(topic.name, &publisher, m.header().seq) {
                    gaps.push(g);
                }
                *self.report.messages.entry(topic.name.to_string()).or_default() += 1;
                let queue = self.queue.as_ref().ok_or_else(|| anyhow::anyhow!("recorder already finished"))?;
                // the byte budget: wait for the writer (the bus buffers meanwhile, and overflow shows as gaps)
                while self.inflight.load(Ordering::Relaxed) > QUEUE_BYTES && self.writer.as_ref().is_some_and(|w| !w.is_finished()) {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                self.inflight.fetch_add(size_of(&m), Ordering::Relaxed);
                if queue.send((topic, t, m)).is_err() {
                    // the writer thread ended: its error says why
                    return Err(self.join().err().unwrap_or_else(|| anyhow::anyhow!("the MCAP writer stopped")));
                }
            }
        }
        self.report.gaps.extend(gaps.iter().cloned());
        Ok((gaps, errors))
    }

    fn join(&mut self) -> Result<(), anyhow::Error> {
        self.queue = None;
        match self.writer.take().map(|w| w.join()) {
            Some(Ok(r)) => Ok(r?),
            Some(Err(_)) => Err(anyhow::anyhow!("the MCAP writer thread panicked")),
            None => Ok(()),
        }
    }

    /// Writes what is queued, closes the file, and reports.
    pub fn finish(mut self) -> Result<RecordReport, anyhow::Error> {
        self.join()?;
        let mut r = std::mem::take(&mut self.report);
        r.missing = self.tracker.missing;
        r.restarts = self.tracker.restarts;
        Ok(r)
    }
}
