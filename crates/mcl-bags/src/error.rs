//! The error type: [`BagError`] names the bag and, where it applies, the topic and the message; its
//! [`BagErrorKind`] says what went wrong.

use crate::TopicInfo;
use std::fmt;

/// An error while reading a bag. Its `Display` reads `FILE: topic TOPIC, message N: WHAT` (the topic and the
/// message index only where they apply; the index is 0-based, counted over the topic's messages in storage order).
#[derive(Debug, thiserror::Error)]
#[error("{place}: {kind}")]
pub struct BagError {
    /// Where: the file, and the topic and message when the error is about one message (boxed, so that results
    /// stay small).
    pub place: Box<Place>,
    /// What went wrong.
    pub kind: BagErrorKind,
}

/// Where an error happened: a file (or folder), optionally a topic and a message of it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Place {
    /// The bag's path as given (a file or a rosbag2 folder), or the storage file inside a folder.
    pub file: String,
    /// The topic, when the error is about one.
    pub topic: Option<String>,
    /// The 0-based index of the message among the topic's messages in storage order.
    pub index: Option<u64>,
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        match (&self.topic, self.index) {
            (Some(t), Some(i)) => write!(f, ": topic {t}, message {i}"),
            (Some(t), None) => write!(f, ": topic {t}"),
            (None, Some(i)) => write!(f, ": message {i}"),
            (None, None) => Ok(()),
        }
    }
}

/// What went wrong while reading a bag.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagErrorKind {
    /// The file could not be opened or read.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The path is neither a regular file nor a folder (a FIFO, a device, ...).
    #[error("not a regular file or folder but {kind}")]
    NotRegularFile {
        /// What the path is.
        kind: &'static str,
    },
    /// The file is not a bag of a kind this crate reads; `what` describes what it looks like.
    #[error("not a ROS bag (ROS 1 `#ROSBAG V2.0`, MCAP or rosbag2 SQLite): {what}")]
    NotABag {
        /// What the file looks like instead (text, gzip, empty, ...).
        what: String,
    },
    /// A folder without `metadata.yaml`, or without storage files.
    #[error("{0}")]
    BadFolder(String),
    /// A feature of the bag this reader does not support (rosbag2 file or message compression, a serialization
    /// format other than CDR or ROS 1, ...).
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The container (chunks, records, tables) is damaged or truncated; the text comes from the container reader.
    #[error("damaged or truncated bag: {0}")]
    Container(String),
    /// The container library panicked on this input; the panic was caught at this crate's boundary.
    #[error("damaged bag: the {library} reader failed on it ({message})")]
    ContainerPanic {
        /// The library (`rosbag`, `mcap` or `rusqlite`).
        library: &'static str,
        /// The panic's message.
        message: String,
    },
    /// More bytes than [`mcl_logs::InputLimits::input_bytes`] would be read (counting decompressed chunks).
    #[error("more than {limit} bytes to read (input_bytes limit)")]
    TooLarge {
        /// The limit, bytes.
        limit: u64,
    },
    /// A message ends before a field: `needed` bytes for `field` at byte `offset`, `remaining` left.
    #[error("message truncated: field `{field}` at byte {offset} needs {needed} bytes, {remaining} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Byte offset of the field in the message.
        offset: usize,
        /// Bytes the field needs (for arrays and strings, the bytes their declared length implies).
        needed: u64,
        /// Bytes left in the message.
        remaining: usize,
    },
    /// A message's content is invalid (a string that is not UTF-8, a scan with a non-finite maximum range, ...).
    #[error("{0}")]
    Invalid(String),
    /// The configured topic is not in the bag.
    #[error("no topic {topic}; the bag has {}", shown_topics(.available))]
    MissingTopic {
        /// The topic looked for.
        topic: String,
        /// The bag's topics.
        available: Vec<TopicInfo>,
    },
    /// The topic has another message type than the one expected.
    #[error("topic {topic} has type {found}, expected {expected}")]
    WrongType {
        /// The topic.
        topic: String,
        /// Its type in the bag.
        found: String,
        /// The type expected (ROS 2 spelling).
        expected: &'static str,
    },
    /// The bag has no odometry: neither the odometry topic nor a transform chain between the odometry frame and
    /// the robot's frame on the tf topic.
    #[error("no odometry: {0}")]
    NoOdometry(String),
    /// The laser's frame cannot be reached from the robot's frame through the bag's transforms.
    #[error("no transform from {from} to {to} in the bag's tf; its frames are {}", shown_frames(.frames))]
    FrameUnreachable {
        /// The robot's (base) frame.
        from: String,
        /// The laser's frame.
        to: String,
        /// Every frame named by the bag's transforms.
        frames: Vec<String>,
    },
    /// The configuration is unusable.
    #[error("configuration: {0}")]
    Config(String),
}

fn shown_topics(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "no topics".to_string();
    }
    topics
        .iter()
        .map(|t| format!("{} ({}, {} messages)", t.name, t.type_name, t.message_count))
        .collect::<Vec<_>>()
        .join(", ")
}

fn shown_frames(frames: &[String]) -> String {
    if frames.is_empty() { "none (no transforms)".to_string() } else { frames.join(", ") }
}

impl BagError {
    /// An error about the whole file.
    pub fn file(file: &str, kind: BagErrorKind) -> Self {
        Self { place: Box::new(Place { file: file.to_owned(), topic: None, index: None }), kind }
    }

    /// An error about a topic.
    pub fn topic(file: &str, topic: &str, kind: BagErrorKind) -> Self {
        Self { place: Box::new(Place { file: file.to_owned(), topic: Some(topic.to_owned()), index: None }), kind }
    }

    /// An error about one message of a topic.
    pub fn message(file: &str, topic: &str, index: u64, kind: BagErrorKind) -> Self {
        Self {
            place: Box::new(Place { file: file.to_owned(), topic: Some(topic.to_owned()), index: Some(index) }),
            kind,
        }
    }
}
