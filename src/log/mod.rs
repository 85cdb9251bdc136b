//! MCAP + ROS 2 CDR: reading (streamed, topics found by type) and writing (for the simulator).
//!
//! CONTRACT (implemented by the log module; signatures are what other stages code against):
//! - `LogReader::open(path)` accepts an `.mcap` file or a rosbag2 directory.
//! - `LogReader::topics()` lists every channel with its type, message count and log times.
//! - `LogReader::find_topic(kind, explicit)` picks the one topic of a kind, or errors when the
//!   choice is ambiguous (listing the candidates) or the explicit topic is missing.
//!   `find_topic_of(kinds, explicit, flag)` does the same for a stream of several types.
//! - `LogReader::messages(topics)` streams decoded messages in log-time order; a truncated or
//!   corrupt tail yields one `Err` naming where it stopped, then ends.
//! - `LogReader::summary()` gives rates, gaps and stamp anomalies per topic (`uwsld info`).
//! - `decode_gray(&Message)` turns Image / CompressedImage into a `GrayFrame`.
//! - `LogWriter` writes ros2msg schemas, CDR messages, zstd chunks, qos metadata.
//!
//! `marine_acoustic_msgs/msg/Dvl` follows the released `.msg`: `range_covar`, `beam_velocity`
//! and `beam_velocity_covar` are `float32[4]` (held as 4 `f64` in `DvlMsg`), and its
//! `beam_quality` (`float32[4]`) is read past and written as zeros.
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
