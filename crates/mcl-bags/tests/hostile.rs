//! Damaged, truncated and hostile input: each is a `BagError`, never a panic, a huge allocation or a hang.

use mcl_bags::{BagConfig, BagError, BagErrorKind, Log, read_bag};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

/// A folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
struct Scratch(tempfile::TempDir);

impl Scratch {
    fn new(tag: &str) -> Self {
        Self(tempfile::Builder::new().prefix(&format!("mcl-bags-{tag}-")).tempdir().unwrap())
    }

    fn path(&self) -> &Path {
        self.0.path()
    }

    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

/// Reads a bag; a panic escaping `read_bag` fails the test with the case's description.
fn read_no_panic(path: &Path, case: &str) -> Result<Log, BagError> {
    match catch_unwind(AssertUnwindSafe(|| read_bag(path, &BagConfig::default()))) {
        Ok(r) => r,
        Err(_) => panic!("read_bag panicked on {case}"),
    }
}

/// Offsets to cut a file of `len` bytes at: every one of the first 40 and the last 40, and 60 between.
fn cut_offsets(len: usize) -> Vec<usize> {
    let mut cuts: Vec<usize> = (0..40).chain(len.saturating_sub(40)..len).collect();
    cuts.extend((1..60).map(|i| i * len / 60));
    cuts.sort_unstable();
    cuts.dedup();
    cuts.retain(|&c| c < len);
    cuts
}

#[test]
fn truncated_bags_are_errors() {
    let scratch = Scratch::new("truncated");
    for (name, file_name) in [
        ("intel-first300.bag", "cut.bag"),
        ("intel-first300-ros2-mcap/intel-first300-ros2-mcap.mcap", "cut.mcap"),
        ("intel-first300-ros2-sqlite/intel-first300-ros2-sqlite.db3", "cut.db3"),
    ] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let mut panics = 0;
        for cut in cut_offsets(bytes.len()) {
            let path = scratch.file(file_name, &bytes[..cut]);
            let err = read_no_panic(&path, &format!("{name} cut at {cut}"))
                .err()
                .unwrap_or_else(|| panic!("{name} cut at {cut} of {} bytes read without error", bytes.len()));
            assert!(err.to_string().starts_with(&path.display().to_string()), "{err}");
            if matches!(err.kind, BagErrorKind::ContainerPanic { .. }) {
                panics += 1;
            }
        }
        // The layout checks catch every cut before a container library sees it.
        assert_eq!(panics, 0, "{name}: caught panics of the container library");
    }
}

#[test]
fn a_truncated_storage_file_in_a_folder_is_an_error() {
    let scratch = Scratch::new("folder-cut");
    let folder = scratch.path().join("bag");
    std::fs::create_dir(&folder).unwrap();
    let src = fixture("intel-first300-ros2-mcap");
    std::fs::copy(src.join("metadata.yaml"), folder.join("metadata.yaml")).unwrap();
    let bytes = std::fs::read(src.join("intel-first300-ros2-mcap.mcap")).unwrap();
    std::fs::write(folder.join("bag_0.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let err = read_no_panic(&folder, "a cut folder").unwrap_err();
    assert!(err.to_string().contains("bag_0.mcap: damaged or truncated bag: MCAP"), "{err}");
}

#[test]
fn flipped_bytes_never_panic_through() {
    let scratch = Scratch::new("flipped");
    for (name, file_name) in
        [("intel-first300.bag", "flip.bag"), ("intel-first300-ros2-mcap/intel-first300-ros2-mcap.mcap", "flip.mcap")]
    {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let positions: Vec<usize> = (0..200).map(|i| i * 7919 % bytes.len()).chain(0..64).collect();
        let mut n_ok = 0;
        for &at in &positions {
            let mut damaged = bytes.clone();
            damaged[at] ^= 0xff;
            let path = scratch.file(file_name, &damaged);
            match read_no_panic(&path, &format!("{name} with byte {at} flipped")) {
                Err(_) => {}
                Ok(log) => {
                    // A flip inside compressed data that still decodes: the log keeps the model's invariants.
                    assert!(at >= 8, "{name}: a flip in the magic bytes (at {at}) read without error");
                    n_ok += 1;
                    assert!(log.is_time_ordered());
                    for s in log.scans() {
                        assert!(s.max_range.is_finite() && s.max_range > 0.0);
                        assert!(s.ranges.iter().all(|&r| r == f64::INFINITY || (r >= 0.0 && r < s.max_range)));
                        assert!(s.angle_increment >= 0.0 && s.odom_pose.is_finite());
                    }
                }
            }
        }
        assert!(n_ok < positions.len(), "{name}: no flip was an error");
    }
}

/// A copy of the Intel SQLite bag whose message `id` has `edit` applied to its payload.
fn edited_sqlite(scratch: &Scratch, id: i64, edit: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let src = fixture("intel-first300-ros2-sqlite/intel-first300-ros2-sqlite.db3");
    let path = scratch.path().join(format!("edited-{id}.db3"));
    std::fs::copy(src, &path).unwrap();
    let db = rusqlite::Connection::open(&path).unwrap();
    let mut data: Vec<u8> = db.query_row("SELECT data FROM messages WHERE id = ?1", [id], |r| r.get(0)).unwrap();
    edit(&mut data);
    db.execute("UPDATE messages SET data = ?1 WHERE id = ?2", rusqlite::params![data, id]).unwrap();
    drop(db);
    path
}

/// The row id of the `k`-th (0-based) message of a topic.
fn message_id(topic: &str, k: i64) -> i64 {
    let src = fixture("intel-first300-ros2-sqlite/intel-first300-ros2-sqlite.db3");
    let db = rusqlite::Connection::open_with_flags(src, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
    db.query_row(
        "SELECT m.id FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = ?1 ORDER BY m.id LIMIT 1 OFFSET ?2",
        rusqlite::params![topic, k],
        |r| r.get(0),
    )
    .unwrap()
}

/// Byte offset of a LaserScan's `ranges` count in the fixtures' CDR: encapsulation 4, stamp 8, frame `laser` (4 +
/// 6 bytes, then 2 of padding), seven float32.
const RANGES_COUNT_AT: usize = 4 + 8 + 4 + 6 + 2 + 7 * 4;

#[test]
fn hostile_payloads_name_the_topic_and_the_message() {
    let scratch = Scratch::new("payloads");
    let scan4 = message_id("/scan", 4);
    // The fixture's count is 180 beams, little endian.
    let path = edited_sqlite(&scratch, scan4, |d| {
        assert_eq!(&d[RANGES_COUNT_AT..RANGES_COUNT_AT + 4], &180u32.to_le_bytes());
        d[RANGES_COUNT_AT + 3] ^= 0xff;
    });
    let err = read_no_panic(&path, "a flipped count byte").unwrap_err();
    assert!(err.to_string().contains(": topic /scan, message 4: message truncated: field `ranges`"), "{err}");

    let path = edited_sqlite(&scratch, scan4, |d| {
        d[RANGES_COUNT_AT..RANGES_COUNT_AT + 4].copy_from_slice(&(1u32 << 31).to_le_bytes());
    });
    let err = read_no_panic(&path, "a ranges count of 2^31").unwrap_err();
    assert_eq!(err.place.topic.as_deref(), Some("/scan"));
    assert_eq!(err.place.index, Some(4));
    assert!(
        matches!(err.kind, BagErrorKind::Truncated { field: "ranges", needed, .. } if needed == 1u64 << 33),
        "{err}"
    );

    let odom7 = message_id("/odom", 7);
    let path = edited_sqlite(&scratch, odom7, |d| d.truncate(d.len() - 100));
    let err = read_no_panic(&path, "a cut odometry message").unwrap_err();
    assert!(err.to_string().contains(": topic /odom, message 7: message truncated: field `twist"), "{err}");

    let tf0 = message_id("/tf_static", 0);
    let path = edited_sqlite(&scratch, tf0, |d| d[1] = 7);
    let err = read_no_panic(&path, "an unknown encapsulation").unwrap_err();
    assert!(err.to_string().contains("topic /tf_static, message 0: unsupported: CDR encapsulation 00 07"), "{err}");

    // A non-finite range_max.
    let path = edited_sqlite(&scratch, scan4, |d| {
        let at = RANGES_COUNT_AT - 4;
        d[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    let err = read_no_panic(&path, "a NaN range_max").unwrap_err();
    assert!(err.to_string().contains("topic /scan, message 4: range_max is NaN"), "{err}");
}

#[test]
fn files_of_other_kinds_are_named() {
    let scratch = Scratch::new("kinds");
    let text = scratch.file("log.bag", b"FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.0 host 1.0\n");
    let err = read_no_panic(&text, "a text file").unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: not a ROS bag (ROS 1 `#ROSBAG V2.0`, MCAP or rosbag2 SQLite): a text file (it starts with \
             `FLASER 3 1.0 2.0`)",
            text.display()
        )
    );
    let empty = scratch.file("empty.mcap", b"");
    let err = read_no_panic(&empty, "an empty file").unwrap_err();
    assert!(err.to_string().ends_with("the file is empty"), "{err}");
    let gz =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/mit_csail/mit-csail.clf.gz")).unwrap();
    let gz = scratch.file("csail.db3", &gz);
    assert!(read_no_panic(&gz, "gzip").unwrap_err().to_string().contains("gzip-compressed"));
    let old = scratch.file("old.bag", b"#ROSBAG V1.2\n\0\0\0\0");
    assert!(read_no_panic(&old, "an old bag").unwrap_err().to_string().contains("only V2.0 is read"));
    let sqlite = scratch.path().join("other.db3");
    rusqlite::Connection::open(&sqlite).unwrap().execute_batch("CREATE TABLE t(x); INSERT INTO t VALUES (1);").unwrap();
    let err = read_no_panic(&sqlite, "an SQLite database of another kind").unwrap_err();
    assert!(err.to_string().contains("an SQLite database without rosbag2's tables"), "{err}");
    // The content decides, not the name: an MCAP file called .bag reads as MCAP.
    let mcap = std::fs::read(fixture("intel-first300-ros2-mcap/intel-first300-ros2-mcap.mcap")).unwrap();
    let renamed = scratch.file("really-mcap.bag", &mcap);
    assert_eq!(read_no_panic(&renamed, "renamed").unwrap().summary.n_laser, 300);
}

#[test]
fn folders_that_are_not_rosbag2_bags() {
    let scratch = Scratch::new("folders");
    let plain = scratch.path().join("plain");
    std::fs::create_dir(&plain).unwrap();
    std::fs::write(plain.join("x.mcap"), b"\x89MCAP0\r\n").unwrap();
    let err = read_no_panic(&plain, "a folder without metadata.yaml").unwrap_err();
    assert!(err.to_string().ends_with("plain: a folder without metadata.yaml, so not a rosbag2 bag"), "{err}");
    assert!(matches!(err.kind, BagErrorKind::BadFolder(_)));

    let no_storage = scratch.path().join("no-storage");
    std::fs::create_dir(&no_storage).unwrap();
    std::fs::write(no_storage.join("metadata.yaml"), "rosbag2_bagfile_information:\n  version: 9\n").unwrap();
    let err = read_no_panic(&no_storage, "a folder without storage").unwrap_err();
    assert!(err.to_string().contains("without .mcap or .db3 files"), "{err}");

    let compressed = scratch.path().join("compressed");
    std::fs::create_dir(&compressed).unwrap();
    std::fs::write(compressed.join("metadata.yaml"), "rosbag2_bagfile_information:\n  compression_mode: FILE\n")
        .unwrap();
    let err = read_no_panic(&compressed, "a compressed bag").unwrap_err();
    assert!(err.to_string().contains("unsupported: rosbag2 compression mode `FILE`"), "{err}");

    let fake = scratch.path().join("fake");
    std::fs::create_dir(&fake).unwrap();
    std::fs::write(fake.join("metadata.yaml"), "rosbag2_bagfile_information:\n").unwrap();
    std::fs::write(fake.join("fake_0.db3"), "not a database\n").unwrap();
    let err = read_no_panic(&fake, "a storage file that is text").unwrap_err();
    assert!(err.to_string().contains("fake_0.db3: not a ROS bag"), "{err}");

    let missing = scratch.path().join("missing.bag");
    assert!(matches!(read_no_panic(&missing, "a missing file").unwrap_err().kind, BagErrorKind::Io(_)));
}
