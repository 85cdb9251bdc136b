//! MCAP writer in the layout `ros2 bag record -s mcap` produces, used by the simulator.
use super::cdr;
use super::msg::{Message, MessageKind};
use super::schema;
use crate::error::{Error, Result};
use crate::fsutil::temp_path;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriterOptions {
    /// Encode messages as big-endian CDR (`00 00`) instead of little-endian (`00 01`).
    pub big_endian: bool,
}

/// A channel added with [`LogWriter::add_topic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicId(u16);

/// What rosbag2 (Humble) records for a default reliable, volatile, keep-last subscription.
const QOS_YAML: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false";

/// Writes to a temporary file beside the target and renames it on [`LogWriter::finish`]; dropped
/// without `finish`, it deletes the temporary file, so no half-written log is left behind.
pub struct LogWriter {
    path: PathBuf,
    tmp: PathBuf,
    inner: Option<mcap::Writer<BufWriter<File>>>,
    big_endian: bool,
    channels: Vec<(u16, MessageKind, String, u32)>,
    schemas: BTreeMap<&'static str, u16>,
}

impl LogWriter {
    /// Default uncompressed chunk size. A chunk is the unit a truncated log loses, so it is
    /// kept to about 1 MiB: a crash mid-recording costs at most a second or so of small frames.
    pub const DEFAULT_CHUNK_SIZE: u64 = 1024 * 1024;

    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<LogWriter> {
        Self::create_with_chunk_size(path, options, Self::DEFAULT_CHUNK_SIZE)
    }

    /// Like [`LogWriter::create`] with a chosen chunk size (uncompressed bytes); small chunks let
    /// tests exercise multi-chunk logs.
    pub fn create_with_chunk_size(
        path: impl AsRef<Path>,
        options: WriterOptions,
        chunk_size: u64,
    ) -> Result<LogWriter> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let tmp = temp_path(&path);
        let file = File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
        // One compression thread: the output must not depend on the machine it ran on.
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("uwsld/", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(chunk_size.max(1)));
        let inner = match opts.create(BufWriter::new(file)) {
            Ok(w) => w,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(mcap_err(&tmp, e));
            }
        };
        Ok(LogWriter {
            path,
            tmp,
            inner: Some(inner),
            big_endian: options.big_endian,
            channels: Vec::new(),
            schemas: BTreeMap::new(),
        })
    }

    fn inner(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        self.inner
            .as_mut()
            .ok_or_else(|| Error::Internal("log writer used after finish".into()))
    }

    pub fn add_topic(&mut self, topic: &str, kind: MessageKind) -> Result<TopicId> {
        if let Some((id, k, _, _)) = self.channels.iter().find(|c| c.2 == topic) {
            if *k == kind {
                return Ok(TopicId(*id));
            }
            return Err(Error::Internal(format!(
                "topic {topic} added twice with different types ({} and {})",
                k.ros_type(),
                kind.ros_type()
            )));
        }
        let tmp = self.tmp.clone();
        let schema_id = match self.schemas.get(kind.ros_type()) {
            Some(id) => *id,
            None => {
                let def = schema::definition(kind);
                let id = self
                    .inner()?
                    .add_schema(kind.ros_type(), "ros2msg", def.as_bytes())
                    .map_err(|e| mcap_err(&tmp, e))?;
                self.schemas.insert(kind.ros_type(), id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), QOS_YAML.to_string());
        let id = self
            .inner()?
            .add_channel(schema_id, topic, "cdr", &meta)
            .map_err(|e| mcap_err(&tmp, e))?;
        self.channels.push((id, kind, topic.to_string(), 0));
        Ok(TopicId(id))
    }

    pub fn write(&mut self, id: TopicId, log_time_ns: i64, msg: &Message) -> Result<()> {
        let big_endian = self.big_endian;
        let tmp = self.tmp.clone();
        let Some(ch) = self.channels.iter_mut().find(|c| c.0 == id.0) else {
            return Err(Error::Internal(format!("unknown topic id {}", id.0)));
        };
        if msg.kind() != ch.1 {
            return Err(Error::Internal(format!(
                "topic {} carries {}, not {}",
                ch.2,
                ch.1.ros_type(),
                msg.kind().ros_type()
            )));
        }
        let log_time = u64::try_from(log_time_ns).map_err(|_| {
            Error::Internal(format!("negative log time {log_time_ns} ns on {}", ch.2))
        })?;
        let data = cdr::encode(msg, big_endian)
            .map_err(|e| Error::Internal(format!("topic {}: {e}", ch.2)))?;
        let sequence = ch.3;
        ch.3 = ch.3.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: id.0,
            sequence,
            log_time,
            publish_time: log_time,
        };
        self.inner()?
            .write_to_known_channel(&header, &data)
            .map_err(|e| mcap_err(&tmp, e))
    }

    /// Writes the summary, syncs and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        let Some(mut inner) = self.inner.take() else {
            return Err(Error::Internal("log writer finished twice".into()));
        };
        let tmp = self.tmp.clone();
        let result = (|| -> Result<()> {
            inner.finish().map_err(|e| mcap_err(&tmp, e))?;
            let mut bw = inner.into_inner();
            bw.flush().map_err(|e| Error::io(&tmp, e))?;
            let file = bw
                .into_inner()
                .map_err(|e| Error::io(&tmp, e.into_error()))?;
            file.sync_all().map_err(|e| Error::io(&tmp, e))?;
            drop(file);
            std::fs::rename(&tmp, &self.path).map_err(|e| Error::io(&self.path, e))
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if let Some(inner) = self.inner.take() {
            drop(inner);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(io) => Error::io(path, io),
        other => Error::Internal(format!("{}: MCAP write failed: {other}", path.display())),
    }
}
