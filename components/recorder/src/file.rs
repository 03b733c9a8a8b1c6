//! The MCAP recording file: writing and reading back.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use merlin_bus::any::AnyMessage;
use merlin_interfaces::{Topic, schema, topics};

/// The name of the metadata record merlin writes.
pub const METADATA_NAME: &str = "merlin";

/// A recording file's error: which file, and what went wrong.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {what}")]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub what: String,
}

fn file_error(path: &Path, what: impl std::fmt::Display) -> FileError {
    FileError { path: path.to_path_buf(), what: what.to_string() }
}

/// Writes messages to an MCAP file, adding each topic's schema and channel when its first
/// message comes.
pub struct McapWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
}

impl McapWriter {
    /// Creates `path` and writes the `merlin` metadata record.
    pub fn create(path: &Path, metadata: &BTreeMap<String, String>) -> Result<Self, FileError> {
        let file = File::create(path).map_err(|e| file_error(path, format!("cannot create: {e}")))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("")
            .library(format!("merlin {}", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|e| file_error(path, e))?;
        writer
            .write_metadata(&mcap::records::Metadata { name: METADATA_NAME.into(), metadata: metadata.clone() })
            .map_err(|e| file_error(path, e))?;
        Ok(Self { path: path.to_path_buf(), writer, channels: BTreeMap::new() })
    }

    fn channel(&mut self, topic: &Topic) -> Result<u16, FileError> {
        if let Some(&id) = self.channels.get(topic.name) {
            return Ok(id);
        }
        let schema =
            schema::json_schema(topic.payload).ok_or_else(|| file_error(&self.path, format!("no schema for {}", topic.payload)))?;
        let schema_id = self
            .writer
            .add_schema(&format!("merlin.{}", topic.payload), "jsonschema", schema.to_string().as_bytes())
            .map_err(|e| file_error(&self.path, e))?;
        let meta =
            BTreeMap::from([("merlin_topic".to_string(), topic.name.to_string()), ("payload".to_string(), topic.payload.to_string())]);
        let id = self.writer.add_channel(schema_id, &format!("/{}", topic.name), "json", &meta).map_err(|e| file_error(&self.path, e))?;
        self.channels.insert(topic.name, id);
        Ok(id)
    }

    /// Writes `message` of `topic`, received at `log_time_ns`.
    pub fn write(&mut self, topic: &Topic, log_time_ns: u64, message: &AnyMessage) -> Result<(), FileError> {
        let channel_id = self.channel(topic)?;
        let data = message.to_json().map_err(|e| file_error(&self.path, format!("{}: {e}", topic.name)))?;
        let h = message.header();
        let header = mcap::records::MessageHeader {
            channel_id,
            // MCAP's sequence is 32 bits; merlin's is 64 (it wraps after 4e9 messages of one publisher)
            sequence: h.seq as u32,
            log_time: log_time_ns,
            publish_time: h.stamp_ns,
        };
        self.writer.write_to_known_channel(&header, &data).map_err(|e| file_error(&self.path, e))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), FileError> {
        self.writer.finish().map_err(|e| file_error(&self.path, e))?;
        Ok(())
    }
}

/// One recorded message.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Its topic.
    pub topic: &'static Topic,
    /// When the recorder received it [ns].
    pub log_time_ns: u64,
    /// The message.
    pub message: AnyMessage,
}

/// A recording read back: every message in log-time order, and the metadata.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The messages, by log time.
    pub messages: Vec<Recorded>,
    /// The `merlin` metadata record (empty if the file has none).
    pub metadata: BTreeMap<String, String>,
}

impl Recording {
    /// Reads `path`; an unknown topic, a message that does not decode or a damaged file is an
    /// error naming the file, the topic and the message's position.
    pub fn open(path: &Path) -> Result<Self, FileError> {
        let bytes = std::fs::read(path).map_err(|e| file_error(path, format!("cannot read: {e}")))?;
        let mut messages = Vec::new();
        for (i, m) in mcap::MessageStream::new(&bytes).map_err(|e| file_error(path, e))?.enumerate() {
            let m = m.map_err(|e| file_error(path, format!("message {i}: {e}")))?;
            let name =
                m.channel.metadata.get("merlin_topic").cloned().unwrap_or_else(|| m.channel.topic.trim_start_matches('/').to_string());
            let topic = topics::by_name(&name).ok_or_else(|| file_error(path, format!("message {i}: unknown topic {name:?}")))?;
            if m.channel.message_encoding != "json" {
                return Err(file_error(path, format!("{name}: encoding {:?}, expected json", m.channel.message_encoding)));
            }
            let message =
                AnyMessage::from_json(topic.payload, &m.data).map_err(|e| file_error(path, format!("{name}, message {i}: {e}")))?;
            messages.push(Recorded { topic, log_time_ns: m.log_time, message });
        }
        messages.sort_by_key(|r| r.log_time_ns);
        let mut metadata = BTreeMap::new();
        if let Some(summary) = mcap::Summary::read(&bytes).map_err(|e| file_error(path, e))? {
            for index in summary.metadata_indexes.iter().filter(|i| i.name == METADATA_NAME) {
                metadata = mcap::read::metadata(&bytes, index).map_err(|e| file_error(path, e))?.metadata;
            }
        }
        Ok(Self { messages, metadata })
    }

    /// The messages of `topic`.
    pub fn of<'a>(&'a self, topic: &'a Topic) -> impl Iterator<Item = &'a AnyMessage> + 'a {
        self.messages.iter().filter(move |r| r.topic.name == topic.name).map(|r| &r.message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use merlin_interfaces::{Header, VehicleState};

    #[test]
    fn a_written_file_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let meta = BTreeMap::from([("robot_id".to_string(), "rover1".to_string())]);
        let mut w = McapWriter::create(&path, &meta).unwrap();
        for seq in 1..=3 {
            let s = VehicleState { header: Header { seq, stamp_ns: seq * 10, ..Default::default() }, v: seq as f64, ..Default::default() };
            w.write(&topics::STATE, 100 + seq, &AnyMessage::VehicleState(s)).unwrap();
        }
        w.finish().unwrap();
        let r = Recording::open(&path).unwrap();
        assert_eq!(r.metadata, meta);
        assert_eq!(r.messages.len(), 3);
        assert_eq!(r.messages[2].log_time_ns, 103);
        assert!(matches!(&r.messages[1].message, AnyMessage::VehicleState(s) if s.v == 2.0 && s.header.seq == 2));
        std::fs::write(&path, b"not an mcap").unwrap();
        let e = Recording::open(&path).unwrap_err().to_string();
        assert!(e.contains("r.mcap"), "names the file: {e}");
    }
}
