//! ROS bags read into the log model of [`mcl_logs`]: laser scans, odometry and the laser's mounting from tf.
//!
//! Three containers are read, each recognised by its first bytes (never by its extension alone):
//!
//! | kind | magic | container library |
//! | --- | --- | --- |
//! | ROS 1 bag (`.bag`, format 2.0, uncompressed, bz2 or lz4 chunks) | `#ROSBAG V2.0` | `rosbag` |
//! | rosbag2 MCAP (`.mcap`, uncompressed, zstd or lz4 chunks) | `\x89MCAP0\r\n` | `mcap` |
//! | rosbag2 SQLite (`.db3`) | `SQLite format 3\0` | `rusqlite` (bundled SQLite) |
//!
//! and a rosbag2 folder (one holding `metadata.yaml`): its `.mcap` and `.db3` files are read in name order (runs
//! of digits compared by value). rosbag2's own file or message compression (`compression_mode` in
//! `metadata.yaml`) is not read. The messages themselves are decoded here, from the message definitions: ROS 1
//! serialization in ROS 1 bags (and in MCAP channels whose encoding is `ros1`), CDR in rosbag2 bags.
//!
//! Topics and types read ([`BagConfig`] names the topics):
//!
//! - the scan topic (`/scan`), `sensor_msgs/msg/LaserScan` (ROS 1 `sensor_msgs/LaserScan`);
//! - the odometry topic (`/odom`), `nav_msgs/msg/Odometry`;
//! - `/tf` and `/tf_static`, `tf2_msgs/msg/TFMessage`.
//!
//! **What comes out.** A [`Log`] whose events are in time order (header stamps, not the bag's record times):
//!
//! - one [`LogEvent::Odometry`] per odometry reading: each `Odometry` message (pose projected to the plane, `tv =
//!   twist.linear.x`, `rv = twist.angular.z`, `accel = 0`), or, without an odometry topic, the tf chain from the
//!   odometry frame to the robot's frame at the stamps of its moving link (no velocity);
//! - one [`LogEvent::Laser`] per scan: beams that are NaN, ±∞, below `range_min` or at or above `range_max` become
//!   `f64::INFINITY` ("no return"), `max_range = range_max`; a scan whose `angle_increment` is negative has its
//!   beams reversed so that they run counter-clockwise; `odom_pose` is the odometry interpolated at the scan's
//!   stamp (linearly in x and y, the shorter way in θ) between the readings around it; `laser_pose_in_robot` is
//!   the transform from the robot's frame to the scan's frame (static transforms preferred, chains composed in
//!   3-D, then projected to x, y and the heading of the laser's forward axis), the identity when the scan's frame
//!   is the robot's.
//!
//! Scans before the first or after the last odometry reading, and scans without beams, are dropped and counted in
//! [`LogSummary::skipped`](mcl_logs::LogSummary::skipped) under `"/scan: scans before the first odometry
//! reading"`, `"/scan: scans after the last odometry reading"` and `"/scan: scans without beams"`; messages of
//! other topics are counted there under `"TOPIC (TYPE)"`. [`LogSummary::n_lines`](mcl_logs::LogSummary::n_lines)
//! is the number of the bag's messages; timestamps that go back in storage order are reported as time reversals
//! (their `line` is the 1-based position of the message among all the bag's messages) and
//! [`LogSummary::sorted`](mcl_logs::LogSummary::sorted) says the events were reordered. [`Log::params`] holds
//! `bag.odometry_source`, `bag.odom_frame` and `bag.base_frame`, the choices made.
//!
//! **Laser mounting.** A laser mounted upside down (its z axis pointing down, e.g. rolled by π) is mirrored: beam
//! angles are negated (and the beams reversed to stay counter-clockwise), so that the scan is what an upright laser
//! with the same position and heading would see. A laser whose plane is tilted by more than 10° from the robot's
//! (neither upright nor upside down) is refused. A laser on a moving link is taken at that link's first
//! transform.
//!
//! **Bad input.** Every read is bounds-checked; the declared length of an array or string is checked against the
//! bytes left before anything is allocated. A truncated or damaged bag, a truncated or hostile message, a file of
//! another kind, a folder without `metadata.yaml` is a [`BagError`] naming the file and, where it applies, the
//! topic and the 0-based index of the message among the topic's messages. The bytes read are bounded by
//! [`InputLimits::input_bytes`] (file bytes and decompressed records, each). A container library that panics on
//! malformed input has its panic caught at this crate's boundary (with `catch_unwind`) and turned into
//! [`BagErrorKind::ContainerPanic`]; the panic's message is still printed by the process's panic hook. The
//! `rosbag` crate maps a ROS 1 bag into memory: a file that is truncated *while* it is read can stop the process
//! (`SIGBUS`), as with every memory-mapped reader.
//!
//! ```no_run
//! use mcl_bags::{BagConfig, bag_kind, list_topics, read_bag};
//! use std::path::Path;
//!
//! let path = Path::new("run.bag");
//! if bag_kind(path).is_some() {
//!     for t in list_topics(path)? {
//!         println!("{} {} {}", t.name, t.type_name, t.message_count);
//!     }
//!     let log = read_bag(path, &BagConfig { scan_topic: "/base_scan".into(), ..BagConfig::default() })?;
//!     println!("{} scans", log.summary.n_laser);
//! }
//! # Ok::<(), mcl_bags::BagError>(())
//! ```

/// The README's example, compiled as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

mod assemble;
mod decode;
pub mod error;
mod mcap_bag;
mod ros1;
mod source;
mod sqlite;
mod tf;

pub use error::{BagError, BagErrorKind, Place};
pub use mcl_logs::{InputLimits, Log, LogEvent};

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The kind of a bag, from its first bytes (or, for a folder, its `metadata.yaml`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BagKind {
    /// A ROS 1 bag, format 2.0.
    Ros1,
    /// An MCAP file (rosbag2's default storage).
    Mcap,
    /// A rosbag2 SQLite file.
    Sqlite,
    /// A rosbag2 folder: `metadata.yaml` and storage files.
    Rosbag2Folder,
}

/// Where the odometry comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum OdometrySource {
    /// The odometry topic when the bag has it with messages, else the tf chain (the default).
    #[default]
    Auto,
    /// The odometry topic; an error without it.
    Topic,
    /// The tf chain from the odometry frame to the robot's frame, the odometry topic ignored.
    Tf,
}

/// What to read from a bag. [`BagConfig::default`] reads `/scan`, `/odom`, `/tf` and `/tf_static`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BagConfig {
    /// The `sensor_msgs/LaserScan` topic (default `/scan`).
    pub scan_topic: String,
    /// The `nav_msgs/Odometry` topic (default `/odom`).
    pub odom_topic: String,
    /// The tf topic (default `/tf`).
    pub tf_topic: String,
    /// The static tf topic (default `/tf_static`).
    pub tf_static_topic: String,
    /// The odometry frame; by default the first odometry message's `header.frame_id`, else `odom`.
    pub odom_frame: Option<String>,
    /// The robot's frame; by default the first odometry message's `child_frame_id`, else the first of
    /// `base_footprint` and `base_link` that the tf names, else `base_link`.
    pub base_frame: Option<String>,
    /// Where the odometry comes from.
    pub odometry: OdometrySource,
    /// Bound on the bytes read ([`InputLimits::input_bytes`]; the line bound does not apply to bags).
    pub limits: InputLimits,
}

impl Default for BagConfig {
    fn default() -> Self {
        Self {
            scan_topic: "/scan".into(),
            odom_topic: "/odom".into(),
            tf_topic: "/tf".into(),
            tf_static_topic: "/tf_static".into(),
            odom_frame: None,
            base_frame: None,
            odometry: OdometrySource::Auto,
            limits: InputLimits::default(),
        }
    }
}

impl BagConfig {
    /// Checks the configuration: topic names not empty and the scan topic distinct from the others, frames (when
    /// given) not empty.
    pub fn validate(&self) -> Result<(), BagErrorKind> {
        let topics = [&self.scan_topic, &self.odom_topic, &self.tf_topic, &self.tf_static_topic];
        if topics.iter().any(|t| t.is_empty()) {
            return Err(BagErrorKind::Config("a topic name is empty".into()));
        }
        if topics[1..].contains(&&self.scan_topic) {
            return Err(BagErrorKind::Config(format!("the scan topic {} is also another topic", self.scan_topic)));
        }
        if self.odom_frame.as_deref() == Some("") || self.base_frame.as_deref() == Some("") {
            return Err(BagErrorKind::Config("a frame name is empty".into()));
        }
        Ok(())
    }
}

/// A topic of a bag.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicInfo {
    /// The topic's name.
    pub name: String,
    /// Its message type as the bag spells it (`sensor_msgs/LaserScan` in ROS 1, `sensor_msgs/msg/LaserScan` in
    /// rosbag2).
    pub type_name: String,
    /// Its number of messages.
    pub message_count: u64,
}

/// The kind of bag at `path`, or `None` when it is not a bag (or cannot be read). Reads at most 16 bytes; never
/// opens anything but a regular file (a FIFO would block).
pub fn bag_kind(path: &Path) -> Option<BagKind> {
    let meta = std::fs::metadata(path).ok()?;
    if meta.is_dir() {
        return path.join("metadata.yaml").is_file().then_some(BagKind::Rosbag2Folder);
    }
    if !meta.is_file() {
        return None;
    }
    source::sniff_prefix(&source::read_prefix(path).ok()?)
}

/// Reads the bag (a file or a rosbag2 folder) at `path` into a [`Log`] (see the crate's documentation).
pub fn read_bag(path: &Path, config: &BagConfig) -> Result<Log, BagError> {
    let name = path.display().to_string();
    config.validate().map_err(|k| BagError::file(&name, k))?;
    let mut collector = assemble::Collector::new(config);
    let topics = source::walk(path, config.limits.input_bytes, |m| collector.message(m))?;
    collector.finish(&name, topics)
}

/// The topics of the bag at `path` with their types and message counts, in the order they are declared, within
/// the default [`InputLimits`].
pub fn list_topics(path: &Path) -> Result<Vec<TopicInfo>, BagError> {
    list_topics_within(path, &InputLimits::default())
}

/// [`list_topics`] within `limits`.
pub fn list_topics_within(path: &Path, limits: &InputLimits) -> Result<Vec<TopicInfo>, BagError> {
    source::walk(path, limits.input_bytes, |_| Ok(()))
}
