//! Streaming MCAP reader over a memory map.
//!
//! The record framing (opcode, u64 length, body) is walked here rather than through the `mcap`
//! crate's readers for three reasons: every failure can name the byte offset where the log stops
//! being readable, a truncated or corrupt tail still yields every complete chunk before it, and
//! chunks are decompressed one at a time in log-time order (k-way merge by chunk start time), so
//! memory stays at a few chunks whatever the log size. Individual record bodies (schema,
//! channel) are still parsed by `mcap::parse_record`.
use super::cdr;
use super::msg::{Message, MessageKind, StampNs};
use crate::error::{Error, Result};
use std::borrow::Cow;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

const MAGIC: &[u8] = mcap::MAGIC;
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_DATA_END: u8 = 0x0F;
/// Runs of un-chunked messages are grouped into blocks of about this many bytes.
const LOOSE_BLOCK_BYTES: usize = 4 << 20;
/// No chunk this large is plausible; a larger claim is corruption, refused before allocating.
const MAX_CHUNK_BYTES: u64 = 2 << 30;

/// One topic of the log (channels with the same topic and type are merged).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicInfo {
    pub topic: String,
    /// The schema name, e.g. `sensor_msgs/msg/Image` (empty when the channel has no schema).
    pub type_name: String,
    /// `None` for types uwsld does not decode (or a message encoding other than `cdr`).
    #[serde(serialize_with = "ser_kind")]
    pub kind: Option<MessageKind>,
    pub message_encoding: String,
    pub message_count: u64,
    /// MCAP log time (receive time) of the first and last message; header stamps need decoding,
    /// see [`LogReader::summary`].
    pub first_log_time_ns: Option<i64>,
    pub last_log_time_ns: Option<i64>,
    #[serde(skip)]
    pub(crate) channel_ids: Vec<u16>,
}

fn ser_kind<S: serde::Serializer>(
    k: &Option<MessageKind>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    match k {
        Some(k) => s.serialize_some(k.ros_type()),
        None => s.serialize_none(),
    }
}

/// One decoded message from [`LogReader::messages`].
#[derive(Debug, Clone, PartialEq)]
pub struct LogItem {
    pub topic: String,
    pub log_time_ns: i64,
    /// The header stamp, or `log_time_ns` when the header stamp is zero. `msg.header().stamp_ns`
    /// holds the same value.
    pub stamp_ns: StampNs,
    pub msg: Message,
}

#[derive(Debug, Clone)]
pub(crate) struct ChannelDef {
    pub(crate) topic: String,
    pub(crate) schema_name: String,
    pub(crate) message_encoding: String,
    pub(crate) kind: Option<MessageKind>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BlockKind {
    Chunk,
    Loose,
}

#[derive(Debug, Clone)]
struct Block {
    kind: BlockKind,
    /// File offset of the first record (the chunk record, or the first loose message).
    offset: usize,
    end: usize,
    start_time: u64,
    /// Channels with messages in this block, when message-index records said so.
    channels: Option<Vec<u16>>,
}

/// Where and why the readable part of the log ends.
#[derive(Debug, Clone)]
struct Fault {
    offset: usize,
    reason: String,
}

#[derive(Default, Clone, Copy)]
struct Stat {
    count: u64,
    first: Option<u64>,
    last: Option<u64>,
}

impl Stat {
    fn add(&mut self, n: u64, lo: u64, hi: u64) {
        self.count += n;
        self.first = Some(self.first.map_or(lo, |f| f.min(lo)));
        self.last = Some(self.last.map_or(hi, |l| l.max(hi)));
    }
}

/// A read-only, memory-mapped MCAP log.
pub struct LogReader {
    path: PathBuf,
    map: memmap2::Mmap,
    blocks: Vec<Block>,
    channels: BTreeMap<u16, ChannelDef>,
    topics: Vec<TopicInfo>,
    fault: Option<Fault>,
    used_summary: bool,
}

impl std::fmt::Debug for LogReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogReader")
            .field("path", &self.path)
            .field("size", &self.map.len())
            .field("topics", &self.topics)
            .finish_non_exhaustive()
    }
}

fn rd_u16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at + 2)?.try_into().ok()?))
}
fn rd_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?))
}
fn rd_u64(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at + 8)?.try_into().ok()?))
}

/// The record at `pos`: (opcode, body, offset of the next record).
fn record_at(buf: &[u8], pos: usize) -> std::result::Result<(u8, &[u8], usize), String> {
    let left = buf.len().saturating_sub(pos);
    if left < 9 {
        return Err(format!("record header cut off ({left} of 9 bytes present)"));
    }
    let op = buf[pos];
    let len = rd_u64(buf, pos + 1).unwrap_or(u64::MAX);
    if len > (left - 9) as u64 {
        return Err(format!(
            "record (opcode {op:#04x}) claims {len} bytes but only {} remain",
            left - 9
        ));
    }
    let len = len as usize;
    Ok((op, &buf[pos + 9..pos + 9 + len], pos + 9 + len))
}

/// Message record body: channel id, sequence, log time, publish time, payload.
fn message_parts(body: &[u8]) -> Option<(u16, u64, &[u8])> {
    Some((rd_u16(body, 0)?, rd_u64(body, 6)?, body.get(22..)?))
}

struct ChunkParts<'a> {
    start_time: u64,
    uncompressed_size: u64,
    crc: u32,
    compression: &'a [u8],
    records: &'a [u8],
}

fn chunk_parts(body: &[u8]) -> std::result::Result<ChunkParts<'_>, String> {
    let bad = || "chunk header is malformed".to_string();
    let start_time = rd_u64(body, 0).ok_or_else(bad)?;
    let uncompressed_size = rd_u64(body, 16).ok_or_else(bad)?;
    let crc = rd_u32(body, 24).ok_or_else(bad)?;
    let clen = rd_u32(body, 28).ok_or_else(bad)? as usize;
    let compression = body
        .get(32..32usize.checked_add(clen).ok_or_else(bad)?)
        .ok_or_else(bad)?;
    let rlen_at = 32 + clen;
    let rlen = rd_u64(body, rlen_at).ok_or_else(bad)?;
    let records = body
        .get(rlen_at + 8..)
        .filter(|r| r.len() as u64 == rlen)
        .ok_or_else(|| format!("chunk records length {rlen} does not match the record size"))?;
    Ok(ChunkParts {
        start_time,
        uncompressed_size,
        crc,
        compression,
        records,
    })
}

fn decompress<'a>(c: &ChunkParts<'a>) -> std::result::Result<Cow<'a, [u8]>, String> {
    if c.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(format!(
            "chunk claims an implausible {} uncompressed bytes",
            c.uncompressed_size
        ));
    }
    let data: Cow<[u8]> = match c.compression {
        b"" => Cow::Borrowed(c.records),
        b"zstd" => {
            use std::io::Read;
            let size = c.uncompressed_size as usize;
            let dec = zstd::stream::read::Decoder::with_buffer(c.records)
                .map_err(|e| format!("zstd: {e}"))?;
            // Grow with the data actually produced, never to a size the header merely claims.
            let mut out = Vec::with_capacity(size.min(64 << 20));
            dec.take(size as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("zstd decompression failed: {e}"))?;
            Cow::Owned(out)
        }
        other => {
            return Err(format!(
                "chunk compression '{}' is not supported (only zstd and none)",
                String::from_utf8_lossy(other)
            ))
        }
    };
    if data.len() as u64 != c.uncompressed_size {
        return Err(format!(
            "chunk decompresses to {} bytes, its header says {}",
            data.len(),
            c.uncompressed_size
        ));
    }
    if c.crc != 0 && crc32fast::hash(&data) != c.crc {
        return Err("chunk CRC mismatch".into());
    }
    Ok(data)
}

/// Records found inside one block.
struct Loaded<'a> {
    buf: Arc<Cow<'a, [u8]>>,
    /// (channel, log time, payload start, payload end) into `buf`.
    msgs: Vec<(u16, u64, usize, usize)>,
}

fn schema_channel(
    op: u8,
    body: &[u8],
    schemas: &mut BTreeMap<u16, String>,
    channels: &mut BTreeMap<u16, ChannelDef>,
) -> std::result::Result<(), String> {
    match mcap::parse_record(op, body) {
        Ok(mcap::records::Record::Schema { header, .. }) => {
            schemas.insert(header.id, header.name);
        }
        Ok(mcap::records::Record::Channel(c)) => {
            let schema_name = if c.schema_id == 0 {
                String::new()
            } else {
                schemas.get(&c.schema_id).cloned().ok_or_else(|| {
                    format!(
                        "channel {} refers to unknown schema {}",
                        c.topic, c.schema_id
                    )
                })?
            };
            let kind = if c.message_encoding == "cdr" {
                MessageKind::from_ros_type(&schema_name)
            } else {
                None
            };
            channels.entry(c.id).or_insert(ChannelDef {
                topic: c.topic,
                schema_name,
                message_encoding: c.message_encoding,
                kind,
            });
        }
        Ok(_) => {}
        Err(e) => return Err(format!("malformed record (opcode {op:#04x}): {e}")),
    }
    Ok(())
}

/// Walks `[start, end)` of `buf`; calls `f(op, body, offset)` for each record.
fn walk<'a>(
    buf: &'a [u8],
    start: usize,
    end: usize,
    mut f: impl FnMut(u8, &'a [u8], usize) -> std::result::Result<bool, String>,
) -> std::result::Result<(), (usize, String)> {
    let view = &buf[..end];
    let mut pos = start;
    while pos < end {
        let (op, body, next) = record_at(view, pos).map_err(|e| (pos, e))?;
        if !f(op, body, pos).map_err(|e| (pos, e))? {
            break;
        }
        pos = next;
    }
    Ok(())
}

/// Schema names and channels being collected while chunks are opened.
type Defs<'d> = (
    &'d mut BTreeMap<u16, String>,
    &'d mut BTreeMap<u16, ChannelDef>,
);

fn load_block<'a>(
    map: &'a [u8],
    block: &Block,
    mut defs: Option<Defs<'_>>,
) -> std::result::Result<Loaded<'a>, String> {
    let mut msgs = Vec::new();
    let buf: Cow<'a, [u8]> = match block.kind {
        BlockKind::Loose => {
            walk(map, block.offset, block.end, |op, body, pos| {
                if op == OP_MESSAGE {
                    let (ch, t, payload) = message_parts(body).ok_or("message record too short")?;
                    let s = pos + 9 + 22;
                    msgs.push((ch, t, s, s + payload.len()));
                }
                Ok(true)
            })
            .map_err(|(p, e)| format!("at byte {p}: {e}"))?;
            return Ok(Loaded {
                buf: Arc::new(Cow::Borrowed(map)),
                msgs,
            });
        }
        BlockKind::Chunk => {
            let (_, body, _) = record_at(map, block.offset)?;
            decompress(&chunk_parts(body)?)?
        }
    };
    walk(&buf, 0, buf.len(), |op, body, pos| {
        match op {
            OP_MESSAGE => {
                let (ch, t, payload) = message_parts(body).ok_or("message record too short")?;
                let s = pos + 9 + 22;
                msgs.push((ch, t, s, s + payload.len()));
            }
            OP_SCHEMA | OP_CHANNEL => {
                if let Some((s, c)) = defs.as_mut() {
                    schema_channel(op, body, s, c)?;
                }
            }
            _ => {}
        }
        Ok(true)
    })
    .map_err(|(p, e)| format!("inside the chunk at record offset {p}: {e}"))?;
    Ok(Loaded {
        buf: Arc::new(buf),
        msgs,
    })
}

/// Schemas and channels from an intact summary section (CRC-checked when the writer set one).
fn read_summary(map: &[u8]) -> Option<(BTreeMap<u16, String>, BTreeMap<u16, ChannelDef>)> {
    let len = map.len();
    if len < 8 + 29 + 8 || !map.ends_with(MAGIC) {
        return None;
    }
    let fpos = len - 8 - 29;
    if map[fpos] != OP_FOOTER || rd_u64(map, fpos + 1)? != 20 {
        return None;
    }
    let start = rd_u64(map, fpos + 9)? as usize;
    let crc = rd_u32(map, fpos + 25)?;
    if start < 8 || start > fpos {
        return None;
    }
    if crc != 0 && crc32fast::hash(&map[start..fpos + 25]) != crc {
        return None;
    }
    let mut schemas = BTreeMap::new();
    let mut channels = BTreeMap::new();
    walk(map, start, fpos, |op, body, _| {
        if op == OP_SCHEMA || op == OP_CHANNEL {
            schema_channel(op, body, &mut schemas, &mut channels)?;
        }
        Ok(true)
    })
    .ok()?;
    Some((schemas, channels))
}

/// Finds the single `.mcap` of a rosbag2 directory.
fn resolve(path: &Path) -> Result<PathBuf> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let mut listed = Vec::new();
    if let Ok(text) = std::fs::read_to_string(path.join("metadata.yaml")) {
        let mut inside = false;
        for line in text.lines() {
            let t = line.trim();
            if t == "relative_file_paths:" {
                inside = true;
            } else if inside {
                match t.strip_prefix("- ") {
                    Some(name) => listed.push(name.trim().trim_matches(['"', '\'']).to_string()),
                    None => inside = false,
                }
            }
        }
    }
    listed.retain(|n| n.ends_with(".mcap"));
    listed.sort();
    listed.dedup();
    match listed.len() {
        1 => return Ok(path.join(&listed[0])),
        0 => {}
        n => {
            return Err(Error::input(
                path,
                format!(
                    "split rosbag2 bag ({n} files: {}) is not supported; pass one .mcap file",
                    listed.join(", ")
                ),
            ))
        }
    }
    let rd = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
    let mut found: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(Error::input(path, "directory holds no .mcap file")),
        n => Err(Error::input(
            path,
            format!(
                "directory holds {n} .mcap files and no metadata.yaml naming one; pass the file"
            ),
        )),
    }
}

/// The `--topic-...` flag the CLI offers for choosing among topics of this kind.
pub fn topic_flag(kind: MessageKind) -> &'static str {
    match kind {
        MessageKind::Image | MessageKind::CompressedImage => "--topic-camera",
        MessageKind::CameraInfo => "--topic-camera-info",
        MessageKind::Imu => "--topic-imu",
        MessageKind::Dvl | MessageKind::TwistWithCovarianceStamped => "--topic-dvl",
        MessageKind::JointState => "--topic-servo",
        MessageKind::PoseStamped => "--topic-truth",
    }
}

impl LogReader {
    /// Opens an `.mcap` file or a rosbag2 directory. Reads the summary (or, when the file has
    /// none or it is damaged, scans the data section) but decodes no message.
    pub fn open(path: impl AsRef<Path>) -> Result<LogReader> {
        let path = resolve(path.as_ref())?;
        let file = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
        let len = file.metadata().map_err(|e| Error::io(&path, e))?.len();
        if len < MAGIC.len() as u64 {
            return Err(Error::input(
                &path,
                format!("not an MCAP file ({len} bytes, shorter than the MCAP magic)"),
            ));
        }
        // SAFETY: the map is read-only; uwsld never writes a log it is reading. A file
        // truncated by another process while mapped is outside what any reader can defend.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(&path, e))?;
        if !map.starts_with(MAGIC) {
            return Err(Error::input(
                &path,
                "not an MCAP file (it does not start with the MCAP magic bytes)",
            ));
        }
        let mut r = LogReader {
            path,
            map,
            blocks: Vec::new(),
            channels: BTreeMap::new(),
            topics: Vec::new(),
            fault: None,
            used_summary: false,
        };
        r.index();
        Ok(r)
    }

    fn index(&mut self) {
        let map: &[u8] = &self.map;
        let mut blocks: Vec<Block> = Vec::new();
        let mut schemas = BTreeMap::new();
        let mut channels = BTreeMap::new();
        let mut idx_stats: BTreeMap<u16, Stat> = BTreeMap::new();
        let mut fault = None;
        let mut data_end = false;
        let mut last_was_chunk = false;
        let res = walk(map, MAGIC.len(), map.len(), |op, body, pos| {
            let next = pos + 9 + body.len();
            match op {
                OP_HEADER => {}
                OP_SCHEMA | OP_CHANNEL => schema_channel(op, body, &mut schemas, &mut channels)?,
                OP_MESSAGE => {
                    let (ch, t, _) = message_parts(body).ok_or("message record too short")?;
                    idx_stats.entry(ch).or_default().add(1, t, t);
                    match blocks.last_mut() {
                        Some(b)
                            if b.kind == BlockKind::Loose
                                && b.end == pos
                                && b.end - b.offset < LOOSE_BLOCK_BYTES =>
                        {
                            b.end = next;
                            b.start_time = b.start_time.min(t);
                        }
                        _ => blocks.push(Block {
                            kind: BlockKind::Loose,
                            offset: pos,
                            end: next,
                            start_time: t,
                            channels: None,
                        }),
                    }
                    if let Some(b) = blocks.last_mut() {
                        let chs = b.channels.get_or_insert_with(Vec::new);
                        if !chs.contains(&ch) {
                            chs.push(ch);
                        }
                    }
                    last_was_chunk = false;
                    return Ok(true);
                }
                OP_CHUNK => {
                    let c = chunk_parts(body)?;
                    blocks.push(Block {
                        kind: BlockKind::Chunk,
                        offset: pos,
                        end: next,
                        start_time: c.start_time,
                        channels: None,
                    });
                    last_was_chunk = true;
                    return Ok(true);
                }
                OP_MESSAGE_INDEX => {
                    let bad = || "message index record is malformed".to_string();
                    let ch = rd_u16(body, 0).ok_or_else(bad)?;
                    let n = rd_u32(body, 2).ok_or_else(bad)? as usize;
                    let entries = body.get(6..6 + n).ok_or_else(bad)?;
                    if n % 16 != 0 {
                        return Err(bad());
                    }
                    let times = entries.chunks_exact(16).filter_map(|e| rd_u64(e, 0));
                    let (mut lo, mut hi, mut cnt) = (u64::MAX, 0, 0u64);
                    for t in times {
                        lo = lo.min(t);
                        hi = hi.max(t);
                        cnt += 1;
                    }
                    if last_was_chunk {
                        if let Some(b) = blocks.last_mut() {
                            b.channels.get_or_insert_with(Vec::new).push(ch);
                        }
                        if cnt > 0 {
                            idx_stats.entry(ch).or_default().add(cnt, lo, hi);
                        }
                    }
                    return Ok(true);
                }
                OP_DATA_END => {
                    data_end = true;
                    return Ok(false);
                }
                OP_FOOTER => return Ok(false),
                _ => {}
            }
            last_was_chunk = false;
            Ok(true)
        });
        if let Err((offset, reason)) = res {
            fault = Some(Fault { offset, reason });
        } else if !data_end {
            fault = Some(Fault {
                offset: map.len(),
                reason: "the file ends before the data section does (truncated)".into(),
            });
        }

        let summary = read_summary(map);
        let all_indexed = blocks.iter().all(|b| b.channels.is_some());
        let mut stats: BTreeMap<u16, Stat> = BTreeMap::new();
        let used_summary = summary.is_some() && fault.is_none() && all_indexed;
        if used_summary {
            let (_, sc) = summary.unwrap_or_default();
            for (id, c) in sc {
                channels.entry(id).or_insert(c);
            }
            stats = idx_stats;
        } else {
            // Every chunk must be opened to learn which channels it defines and holds.
            for b in &blocks {
                match load_block(map, b, Some((&mut schemas, &mut channels))) {
                    Ok(l) => {
                        for (ch, t, _, _) in l.msgs {
                            stats.entry(ch).or_default().add(1, t, t);
                        }
                    }
                    Err(reason) => {
                        if fault.as_ref().is_none_or(|f| f.offset > b.offset) {
                            fault = Some(Fault {
                                offset: b.offset,
                                reason,
                            });
                        }
                        break;
                    }
                }
            }
        }

        let mut topics: Vec<TopicInfo> = Vec::new();
        for (id, c) in &channels {
            let s = stats.get(id).copied().unwrap_or_default();
            let to_i64 = |t: u64| i64::try_from(t).unwrap_or(i64::MAX);
            let first = s.first.map(to_i64);
            let last = s.last.map(to_i64);
            if let Some(t) = topics
                .iter_mut()
                .find(|t| t.topic == c.topic && t.type_name == c.schema_name && t.kind == c.kind)
            {
                t.message_count += s.count;
                t.first_log_time_ns = opt_min(t.first_log_time_ns, first);
                t.last_log_time_ns = opt_max(t.last_log_time_ns, last);
                t.channel_ids.push(*id);
            } else {
                topics.push(TopicInfo {
                    topic: c.topic.clone(),
                    type_name: c.schema_name.clone(),
                    kind: c.kind,
                    message_encoding: c.message_encoding.clone(),
                    message_count: s.count,
                    first_log_time_ns: first,
                    last_log_time_ns: last,
                    channel_ids: vec![*id],
                });
            }
        }
        topics.sort_by(|a, b| a.topic.cmp(&b.topic).then(a.type_name.cmp(&b.type_name)));
        self.blocks = blocks;
        self.channels = channels;
        self.topics = topics;
        self.fault = fault;
        self.used_summary = used_summary;
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn file_size(&self) -> u64 {
        self.map.len() as u64
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// Messages on all channels (readable ones, when the log is damaged).
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.message_count).sum()
    }

    /// True when the log holds no message at all; callers should refuse it with a clear error.
    pub fn is_empty(&self) -> bool {
        self.message_count() == 0
    }

    /// When the log is truncated or corrupt: where and why reading stops. Messages before that
    /// point are still delivered.
    pub fn damage(&self) -> Option<String> {
        self.fault
            .as_ref()
            .map(|f| format!("unreadable from byte offset {}: {}", f.offset, f.reason))
    }

    /// Whether topic statistics came from the summary section (false: a full scan was needed).
    #[doc(hidden)]
    pub fn used_summary(&self) -> bool {
        self.used_summary
    }

    /// "topics in the log: /a (type), ..." for error messages that must list what was found.
    pub fn topic_list(&self) -> String {
        if self.topics.is_empty() {
            return "the log has no topics".into();
        }
        let list: Vec<String> = self
            .topics
            .iter()
            .map(|t| format!("{} ({})", t.topic, t.type_name))
            .collect();
        format!("topics in the log: {}", list.join(", "))
    }

    /// The one topic of `kind`, or the explicit one (which must exist and have that kind).
    /// `Ok(None)` when the log has no topic of that kind; an error when it has several.
    pub fn find_topic(
        &self,
        kind: MessageKind,
        explicit: Option<&str>,
    ) -> Result<Option<&TopicInfo>> {
        self.find_topic_of(&[kind], explicit, topic_flag(kind))
    }

    /// The one camera stream (Image or CompressedImage), or the explicit one; an error that
    /// lists the log's topics when there is none.
    pub fn camera_topic(&self, explicit: Option<&str>) -> Result<String> {
        let kinds = [MessageKind::Image, MessageKind::CompressedImage];
        match self.find_topic_of(&kinds, explicit, "--topic-camera")? {
            Some(t) => Ok(t.topic.clone()),
            None => Err(Error::input(
                &self.path,
                format!(
                    "no camera topic (sensor_msgs/msg/Image or CompressedImage); {}",
                    self.topic_list()
                ),
            )),
        }
    }

    /// Like [`LogReader::find_topic`] for a stream that accepts several types (the camera:
    /// Image or CompressedImage); `flag` is named in the ambiguity error.
    pub fn find_topic_of(
        &self,
        kinds: &[MessageKind],
        explicit: Option<&str>,
        flag: &str,
    ) -> Result<Option<&TopicInfo>> {
        let types: Vec<&str> = kinds.iter().map(|k| k.ros_type()).collect();
        let types = types.join(" or ");
        if let Some(name) = explicit {
            let same: Vec<&TopicInfo> = self.topics.iter().filter(|t| t.topic == name).collect();
            if same.is_empty() {
                return Err(Error::input(
                    &self.path,
                    format!("topic {name} is not in the log; {}", self.topic_list()),
                ));
            }
            return match same
                .into_iter()
                .find(|t| t.kind.is_some_and(|k| kinds.contains(&k)))
            {
                Some(t) => Ok(Some(t)),
                None => Err(Error::input(
                    &self.path,
                    format!("topic {name} does not carry {types}; {}", self.topic_list()),
                )),
            };
        }
        let found: Vec<&TopicInfo> = self
            .topics
            .iter()
            .filter(|t| t.kind.is_some_and(|k| kinds.contains(&k)))
            .collect();
        match found.len() {
            0 => Ok(None),
            1 => Ok(Some(found[0])),
            _ => {
                let names: Vec<&str> = found.iter().map(|t| t.topic.as_str()).collect();
                Err(Error::input(
                    &self.path,
                    format!(
                        "several topics carry {types}: {}; choose one with {flag} TOPIC",
                        names.join(", ")
                    ),
                ))
            }
        }
    }

    fn channel_filter(&self, topics: &[&str], all_types: bool) -> (Vec<bool>, Option<Error>) {
        let mut wanted = vec![false; 1 << 16];
        let mut missing = Vec::new();
        for name in topics {
            let mut any = false;
            for t in self.topics.iter().filter(|t| t.topic == *name) {
                any = true;
                for &id in &t.channel_ids {
                    wanted[id as usize] = true;
                }
            }
            if !any {
                missing.push(*name);
            }
        }
        if topics.is_empty() {
            for id in self.channels.keys() {
                wanted[*id as usize] = true;
            }
        }
        // Only types uwsld decodes are delivered.
        for (id, c) in &self.channels {
            if c.kind.is_none() && !all_types {
                wanted[*id as usize] = false;
            }
        }
        let err = (!missing.is_empty()).then(|| {
            Error::input(
                &self.path,
                format!(
                    "topic {} is not in the log; {}",
                    missing.join(", "),
                    self.topic_list()
                ),
            )
        });
        (wanted, err)
    }

    /// Undecoded messages of every channel, whatever its type.
    pub(crate) fn raw_all(&self) -> RawIter<'_> {
        self.raw(&[], true)
    }

    pub(crate) fn raw(&self, topics: &[&str], all_types: bool) -> RawIter<'_> {
        let (wanted, err) = self.channel_filter(topics, all_types);
        let mut order: Vec<usize> = (0..self.blocks.len())
            .filter(|&i| {
                self.blocks[i]
                    .channels
                    .as_ref()
                    .is_none_or(|chs| chs.iter().any(|c| wanted[*c as usize]))
            })
            .collect();
        order.sort_by_key(|&i| (self.blocks[i].start_time, self.blocks[i].offset));
        RawIter {
            reader: self,
            wanted,
            order,
            next_block: 0,
            heap: BinaryHeap::new(),
            pending_error: err,
            stop_error: None,
            yielded: 0,
            done: false,
            first_error: true,
        }
    }

    /// Decoded messages of `topics` (all decodable topics when empty) in log-time order.
    ///
    /// A message that fails to decode yields an `Err` naming topic, type and log time, and the
    /// stream goes on. A truncated or corrupt log yields every complete message before the
    /// damage, then one `Err` naming the byte offset and the messages read, then ends.
    pub fn messages<'r>(&'r self, topics: &[&str]) -> impl Iterator<Item = Result<LogItem>> + 'r {
        self.raw(topics, false).map(move |item| {
            let raw = item?;
            let c = &self.channels[&raw.channel];
            let kind = c
                .kind
                .ok_or_else(|| Error::Internal("undecodable channel".into()))?;
            let log_time_ns = i64::try_from(raw.log_time).unwrap_or(i64::MAX);
            let mut msg = cdr::decode(kind, raw.data()).map_err(|e| {
                Error::input(
                    &self.path,
                    format!(
                        "topic {} ({}): message at log time {} ns cannot be decoded: {e}",
                        c.topic, c.schema_name, raw.log_time
                    ),
                )
            })?;
            let stamp_ns = fix_stamp(&mut msg, log_time_ns);
            Ok(LogItem {
                topic: c.topic.clone(),
                log_time_ns,
                stamp_ns,
                msg,
            })
        })
    }

    pub(crate) fn channel(&self, id: u16) -> Option<&ChannelDef> {
        self.channels.get(&id)
    }
}

/// Applies the stamp rule (zero header stamp → log time) and returns the stamp used.
fn fix_stamp(msg: &mut Message, log_time_ns: i64) -> StampNs {
    let h = match msg {
        Message::Image(m) => &mut m.header,
        Message::CompressedImage(m) => &mut m.header,
        Message::Imu(m) => &mut m.header,
        Message::Dvl(m) => &mut m.header,
        Message::TwistCov(m) => &mut m.header,
        Message::JointState(m) => &mut m.header,
        Message::Pose(m) => &mut m.header,
        Message::CameraInfo(m) => &mut m.header,
    };
    if h.stamp_ns == 0 {
        h.stamp_ns = log_time_ns;
    }
    h.stamp_ns
}

fn opt_min(a: Option<i64>, b: Option<i64>) -> Option<i64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn opt_max(a: Option<i64>, b: Option<i64>) -> Option<i64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

/// One undecoded message.
pub(crate) struct RawMsg<'a> {
    pub(crate) log_time: u64,
    pub(crate) channel: u16,
    buf: Arc<Cow<'a, [u8]>>,
    start: usize,
    end: usize,
}

impl RawMsg<'_> {
    pub(crate) fn data(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }
}

struct Pending<'a> {
    key: (u64, usize, usize),
    msg: RawMsg<'a>,
}

impl PartialEq for Pending<'_> {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
    }
}
impl Eq for Pending<'_> {}
impl PartialOrd for Pending<'_> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending<'_> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.key.cmp(&o.key)
    }
}

/// k-way merge of blocks by log time: a block is opened only once every message already
/// pending is later than the block's first message could be.
pub(crate) struct RawIter<'a> {
    reader: &'a LogReader,
    wanted: Vec<bool>,
    order: Vec<usize>,
    next_block: usize,
    heap: BinaryHeap<Reverse<Pending<'a>>>,
    /// Reported first (a bad topic name).
    pending_error: Option<Error>,
    /// Reported once everything readable has been delivered.
    stop_error: Option<Error>,
    yielded: u64,
    done: bool,
    first_error: bool,
}

impl<'a> RawIter<'a> {
    fn damage_error(&self, offset: usize, reason: &str) -> Error {
        Error::input(
            &self.reader.path,
            format!(
                "log is truncated or corrupt at byte offset {offset} ({reason}); \
                 stopped after {} messages",
                self.yielded
            ),
        )
    }
}

impl<'a> Iterator for RawIter<'a> {
    type Item = Result<RawMsg<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.first_error {
            self.first_error = false;
            if let Some(e) = self.pending_error.take() {
                return Some(Err(e));
            }
        }
        if self.done {
            return None;
        }
        let map: &'a [u8] = &self.reader.map;
        while self.next_block < self.order.len() {
            let bi = self.order[self.next_block];
            let block = &self.reader.blocks[bi];
            if let Some(Reverse(top)) = self.heap.peek() {
                if top.key.0 < block.start_time {
                    break;
                }
            }
            self.next_block += 1;
            match load_block(map, block, None) {
                Ok(l) => {
                    for (i, (ch, t, s, e)) in l.msgs.into_iter().enumerate() {
                        if !self.wanted[ch as usize] || self.reader.channel(ch).is_none() {
                            continue;
                        }
                        self.heap.push(Reverse(Pending {
                            key: (t, bi, i),
                            msg: RawMsg {
                                log_time: t,
                                channel: ch,
                                buf: l.buf.clone(),
                                start: s,
                                end: e,
                            },
                        }));
                    }
                }
                Err(reason) => {
                    self.stop_error = Some(self.damage_error(block.offset, &reason));
                    self.next_block = self.order.len();
                }
            }
        }
        if let Some(Reverse(p)) = self.heap.pop() {
            self.yielded += 1;
            return Some(Ok(p.msg));
        }
        self.done = true;
        if let Some(e) = self.stop_error.take() {
            return Some(Err(e));
        }
        let f = self.reader.fault.as_ref()?;
        Some(Err(self.damage_error(f.offset, &f.reason)))
    }
}
