//! MCAP + ROS 2 CDR: reading (streamed, topics found by type) and writing (for the simulator).
//!
//! CONTRACT (implemented by the log module; signatures are what other stages code against):
//! - `LogReader::open(path)` accepts an `.mcap` file or a rosbag2 directory.
//! - `LogReader::topics()` lists every channel with its type, message count and stamps.
//! - `LogReader::find_topic(kind, explicit)` picks the one topic of a kind, or errors when the
//!   choice is ambiguous (listing the candidates) or the explicit topic is missing.
//! - `LogReader::messages(topics)` streams decoded messages in log-time order; a truncated or
//!   corrupt tail yields one `Err` naming where it stopped, then ends.
//! - `decode_gray(&Message)` turns Image / CompressedImage into a `GrayFrame`.
//! - `LogWriter` writes ros2msg schemas, CDR messages, zstd chunks, qos metadata.
pub mod msg;

pub use msg::*;

// TEMPORARY STUBS (replaced by feat-log).
use crate::error::Result;
use std::path::Path;
pub struct TopicInfo {
    pub topic: String,
    pub type_name: String,
    pub kind: Option<MessageKind>,
    pub message_count: u64,
    pub first_stamp_ns: Option<i64>,
}
pub struct LogItem {
    pub topic: String,
    pub log_time_ns: i64,
    pub msg: Message,
}
#[derive(serde::Serialize)]
pub struct LogSummary {}
impl LogSummary {
    pub fn to_text(&self) -> String {
        String::new()
    }
}
pub struct LogReader {
    topics: Vec<TopicInfo>,
}
impl LogReader {
    pub fn open(_p: &Path) -> Result<Self> {
        todo!()
    }
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }
    pub fn find_topic(&self, _k: MessageKind, _e: Option<&str>) -> Result<Option<&TopicInfo>> {
        todo!()
    }
    pub fn messages(&self, _t: &[&str]) -> impl Iterator<Item = Result<LogItem>> + '_ {
        std::iter::empty()
    }
    pub fn summary(&self) -> Result<LogSummary> {
        todo!()
    }
}
pub fn decode_gray(_m: &Message) -> Result<GrayFrame> {
    todo!()
}
