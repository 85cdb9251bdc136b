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
pub mod cdr;
mod gray;
pub mod msg;
mod reader;
pub mod schema;
mod summary;
mod writer;

pub use gray::decode_gray;
pub use msg::*;
pub use reader::{topic_flag, LogItem, LogReader, TopicInfo};
pub use summary::{Gap, LogSummary, TopicSummary, GAP_FACTOR, LARGEST_GAPS};
pub use writer::{LogWriter, TopicId, WriterOptions};
