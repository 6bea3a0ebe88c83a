//! What a path is (a ROS 1 bag, an MCAP file, a rosbag2 SQLite file, a rosbag2 folder) by its magic bytes, and the
//! walk over the messages of its storage files, in storage order, within the byte limit, with the container
//! libraries' panics turned into errors.

use crate::error::{BagError, BagErrorKind};
use crate::{BagKind, TopicInfo};
use std::collections::HashMap;
use std::io::Read;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

/// The first bytes of a ROS 1 bag (format 2.0).
pub(crate) const ROS1_MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// The first bytes of an MCAP file.
pub(crate) const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// The first bytes of an SQLite 3 database.
pub(crate) const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// The kind of a regular file from its first bytes, or `None`.
pub(crate) fn sniff_prefix(prefix: &[u8]) -> Option<BagKind> {
    if prefix.starts_with(ROS1_MAGIC) {
        Some(BagKind::Ros1)
    } else if prefix.starts_with(MCAP_MAGIC) {
        Some(BagKind::Mcap)
    } else if prefix.starts_with(SQLITE_MAGIC) {
        Some(BagKind::Sqlite)
    } else {
        None
    }
}

/// Up to 16 first bytes of a file.
pub(crate) fn read_prefix(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut prefix = Vec::with_capacity(16);
    std::fs::File::open(path)?.take(16).read_to_end(&mut prefix)?;
    Ok(prefix)
}

/// What a file that is not a bag looks like, for the error message.
fn describe(prefix: &[u8]) -> String {
    if prefix.is_empty() {
        return "the file is empty".into();
    }
    if prefix.starts_with(b"#ROSBAG") {
        let version: String = prefix.iter().take_while(|&&b| b != b'\n').map(|&b| char::from(b)).collect();
        return format!("a ROS bag of another version (`{version}`; only V2.0 is read)");
    }
    if prefix.starts_with(&[0x1f, 0x8b]) {
        return "a gzip-compressed file (decompress it first)".into();
    }
    if prefix.starts_with(&[0x28, 0xb5, 0x2f, 0xfd]) {
        return "a zstd-compressed file (rosbag2 file compression is not read; decompress it first)".into();
    }
    if prefix.starts_with(b"BZh") {
        return "a bzip2-compressed file (decompress it first)".into();
    }
    if prefix.starts_with(b"rosbag2_bagfile_information") {
        return "a rosbag2 metadata.yaml (pass its folder instead)".into();
    }
    if std::str::from_utf8(prefix).is_ok_and(|s| s.chars().all(|c| !c.is_control() || c.is_whitespace()))
        || prefix.iter().all(|b| b.is_ascii_graphic() || b.is_ascii_whitespace())
    {
        let shown: String = String::from_utf8_lossy(prefix).chars().take_while(|&c| c != '\n').collect();
        return format!("a text file (it starts with `{}`)", shown.trim_end());
    }
    let hex: Vec<String> = prefix.iter().take(8).map(|b| format!("{b:02x}")).collect();
    format!("unknown content (first bytes {})", hex.join(" "))
}

/// One storage file to read and its kind.
pub(crate) struct Storage {
    pub path: PathBuf,
    pub kind: BagKind,
}

/// The storage files of a path: itself, or the `.mcap`/`.db3` files of a rosbag2 folder in name order (runs of
/// digits compared by value, so `bag_2.mcap` comes before `bag_10.mcap`).
pub(crate) fn storages(path: &Path) -> Result<Vec<Storage>, BagError> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| BagError::file(&name, e.into()))?;
    if meta.is_dir() {
        return folder_storages(path, &name);
    }
    if let Some(kind) = mcl_geometry::files::irregular_kind(meta.file_type()) {
        return Err(BagError::file(&name, BagErrorKind::NotRegularFile { kind }));
    }
    let prefix = read_prefix(path).map_err(|e| BagError::file(&name, e.into()))?;
    match sniff_prefix(&prefix) {
        Some(kind) => Ok(vec![Storage { path: path.to_path_buf(), kind }]),
        None => Err(BagError::file(&name, BagErrorKind::NotABag { what: describe(&prefix) })),
    }
}

fn folder_storages(path: &Path, name: &str) -> Result<Vec<Storage>, BagError> {
    let metadata = path.join("metadata.yaml");
    if !metadata.is_file() {
        return Err(BagError::file(
            name,
            BagErrorKind::BadFolder("a folder without metadata.yaml, so not a rosbag2 bag".into()),
        ));
    }
    let meta_name = metadata.display().to_string();
    let meta_meta = std::fs::metadata(&metadata).map_err(|e| BagError::file(&meta_name, e.into()))?;
    if meta_meta.len() > 16 << 20 {
        return Err(BagError::file(&meta_name, BagErrorKind::TooLarge { limit: 16 << 20 }));
    }
    let text = std::fs::read(&metadata).map_err(|e| BagError::file(&meta_name, e.into()))?;
    if let Some(mode) = compression_mode(&String::from_utf8_lossy(&text)) {
        return Err(BagError::file(
            &meta_name,
            BagErrorKind::Unsupported(format!("rosbag2 compression mode `{mode}` (decompress the bag first)")),
        ));
    }
    let entries = std::fs::read_dir(path).map_err(|e| BagError::file(name, e.into()))?;
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| BagError::file(name, e.into()))?;
        let p = entry.path();
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !(ext == "mcap" || ext == "db3") || !p.is_file() {
            continue;
        }
        let file_name = p.display().to_string();
        let prefix = read_prefix(&p).map_err(|e| BagError::file(&file_name, e.into()))?;
        match sniff_prefix(&prefix) {
            Some(kind @ (BagKind::Mcap | BagKind::Sqlite)) => found.push(Storage { path: p, kind }),
            _ => {
                return Err(BagError::file(
                    &file_name,
                    BagErrorKind::NotABag {
                        what: format!("a storage file of the folder that is {}", describe(&prefix)),
                    },
                ));
            }
        }
    }
    if found.is_empty() {
        return Err(BagError::file(
            name,
            BagErrorKind::BadFolder("a rosbag2 folder without .mcap or .db3 files".into()),
        ));
    }
    found.sort_by(|a, b| natural_cmp(&a.path.to_string_lossy(), &b.path.to_string_lossy()));
    Ok(found)
}

/// The `compression_mode` of a rosbag2 `metadata.yaml` when it is set (not empty), read line by line.
fn compression_mode(text: &str) -> Option<String> {
    text.lines().find_map(|line| {
        let value = line.trim().strip_prefix("compression_mode:")?.trim().trim_matches(|c| c == '"' || c == '\'');
        (!value.is_empty()).then(|| value.to_owned())
    })
}

/// Compares names with runs of digits compared as numbers.
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    fn chunks(s: &str) -> Vec<(bool, &str)> {
        let mut out = Vec::new();
        let mut start = 0;
        let bytes = s.as_bytes();
        for i in 1..=bytes.len() {
            if i == bytes.len() || bytes[i].is_ascii_digit() != bytes[start].is_ascii_digit() {
                out.push((bytes[start].is_ascii_digit(), &s[start..i]));
                start = i;
            }
        }
        out
    }
    let (ca, cb) = (chunks(a), chunks(b));
    for (x, y) in ca.iter().zip(&cb) {
        let ord = match (x, y) {
            ((true, dx), (true, dy)) => {
                let (tx, ty) = (dx.trim_start_matches('0'), dy.trim_start_matches('0'));
                tx.len().cmp(&ty.len()).then(tx.cmp(ty))
            }
            ((_, sx), (_, sy)) => sx.cmp(sy),
        };
        if ord.is_ne() {
            return ord;
        }
    }
    ca.len().cmp(&cb.len()).then(a.cmp(b))
}

/// The byte budget of one read: the file bytes and the record bytes (decompressed chunks included) each stay
/// within the limit.
pub(crate) struct Budget {
    limit: u64,
    file_bytes: u64,
    record_bytes: u64,
}

impl Budget {
    pub fn new(limit: u64) -> Self {
        Self { limit, file_bytes: 0, record_bytes: 0 }
    }

    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Counts `n` bytes read from a file.
    pub fn file(&mut self, n: u64) -> Result<(), BagErrorKind> {
        self.file_bytes = self.file_bytes.saturating_add(n);
        if self.file_bytes > self.limit { Err(BagErrorKind::TooLarge { limit: self.limit }) } else { Ok(()) }
    }

    /// Counts `n` bytes of records (after decompression).
    pub fn records(&mut self, n: u64) -> Result<(), BagErrorKind> {
        self.record_bytes = self.record_bytes.saturating_add(n);
        if self.record_bytes > self.limit { Err(BagErrorKind::TooLarge { limit: self.limit }) } else { Ok(()) }
    }
}

/// What a container reader hands over.
pub(crate) trait Sink {
    /// A topic is declared (a connection, channel or table row); may repeat.
    fn topic(&mut self, name: &str, type_name: &str, format: &str);
    /// A message of a topic, in storage order. `format` is the serialization (`ros1`, `cdr`).
    fn message(&mut self, name: &str, type_name: &str, format: &str, data: &[u8]) -> Result<(), BagError>;
}

/// A message as the assembler sees it.
pub(crate) struct Message<'a> {
    /// The storage file.
    pub file: &'a str,
    pub topic: &'a str,
    pub type_name: &'a str,
    pub format: &'a str,
    /// 0-based index among the topic's messages.
    pub index: u64,
    /// 0-based index among all the bag's messages.
    pub seq: u64,
    pub data: &'a [u8],
}

/// Counts the messages of each topic, gives each message its indices, and keeps the topic list.
struct Counter<'f, F> {
    file: String,
    topics: &'f mut Vec<TopicInfo>,
    by_name: &'f mut HashMap<String, usize>,
    seq: &'f mut u64,
    f: &'f mut F,
}

impl<F> Counter<'_, F> {
    fn entry(&mut self, name: &str, type_name: &str) -> usize {
        if let Some(&i) = self.by_name.get(name) {
            return i;
        }
        self.topics.push(TopicInfo { name: name.to_owned(), type_name: type_name.to_owned(), message_count: 0 });
        self.by_name.insert(name.to_owned(), self.topics.len() - 1);
        self.topics.len() - 1
    }
}

impl<F: FnMut(&Message) -> Result<(), BagError>> Sink for Counter<'_, F> {
    fn topic(&mut self, name: &str, type_name: &str, _format: &str) {
        self.entry(name, type_name);
    }

    fn message(&mut self, name: &str, type_name: &str, format: &str, data: &[u8]) -> Result<(), BagError> {
        let i = self.entry(name, type_name);
        let index = self.topics[i].message_count;
        self.topics[i].message_count += 1;
        let seq = *self.seq;
        *self.seq += 1;
        (self.f)(&Message { file: &self.file, topic: name, type_name, format, index, seq, data })
    }
}

/// Reads every storage file of `path` in order, calling `f` for each message; returns the topics with their
/// message counts, in the order they were first seen.
pub(crate) fn walk(
    path: &Path,
    limit: u64,
    mut f: impl FnMut(&Message) -> Result<(), BagError>,
) -> Result<Vec<TopicInfo>, BagError> {
    let mut topics = Vec::new();
    let mut by_name = HashMap::new();
    let mut seq = 0u64;
    let mut budget = Budget::new(limit);
    for storage in storages(path)? {
        let file = storage.path.display().to_string();
        let mut sink =
            Counter { file: file.clone(), topics: &mut topics, by_name: &mut by_name, seq: &mut seq, f: &mut f };
        let (library, result) = match storage.kind {
            BagKind::Ros1 => (
                "rosbag",
                catch_unwind(AssertUnwindSafe(|| crate::ros1::read(&storage.path, &file, &mut budget, &mut sink))),
            ),
            BagKind::Mcap => (
                "mcap",
                catch_unwind(AssertUnwindSafe(|| crate::mcap_bag::read(&storage.path, &file, &mut budget, &mut sink))),
            ),
            BagKind::Sqlite => (
                "rusqlite",
                catch_unwind(AssertUnwindSafe(|| crate::sqlite::read(&storage.path, &file, &mut budget, &mut sink))),
            ),
            BagKind::Rosbag2Folder => {
                return Err(BagError::file(&file, BagErrorKind::BadFolder("a folder inside a rosbag2 folder".into())));
            }
        };
        match result {
            Ok(r) => r?,
            Err(panic) => {
                let message = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".into());
                return Err(BagError::file(&file, BagErrorKind::ContainerPanic { library, message }));
            }
        }
    }
    Ok(topics)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_sort_with_numbers_by_value() {
        let mut names = vec!["b_10.mcap", "b_2.mcap", "b_1.mcap", "a.db3", "b_02.mcap"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, vec!["a.db3", "b_1.mcap", "b_02.mcap", "b_2.mcap", "b_10.mcap"]);
    }

    #[test]
    fn compression_mode_is_found_when_set() {
        assert_eq!(compression_mode("  compression_format: ''\n  compression_mode: ''\n"), None);
        assert_eq!(compression_mode("  compression_mode: file\n"), Some("file".into()));
        assert_eq!(compression_mode("x: 1\n  compression_mode: \"message\"\n"), Some("message".into()));
    }

    #[test]
    fn descriptions_of_other_files() {
        assert_eq!(describe(b""), "the file is empty");
        assert!(describe(b"FLASER 3 1.0 2.0").starts_with("a text file (it starts with `FLASER 3 1.0 2.0`"));
        assert!(describe(&[0x1f, 0x8b, 8, 0]).contains("gzip"));
        assert!(describe(b"#ROSBAG V1.2\nxx").contains("V1.2"));
        assert!(describe(&[0, 1, 2, 0xff]).contains("00 01 02 ff"));
        assert_eq!(sniff_prefix(b"#ROSBAG V2.0\n\x45"), Some(BagKind::Ros1));
        assert_eq!(sniff_prefix(b"\x89MCAP0\r\n"), Some(BagKind::Mcap));
        assert_eq!(sniff_prefix(b"SQLite format 3\0"), Some(BagKind::Sqlite));
        assert_eq!(sniff_prefix(b"SQLite format 3"), None);
    }
}
