//! rosbag2 SQLite files (`.db3`) through `rusqlite` with its bundled SQLite, opened read-only: the tables
//! `topics(id, name, type, serialization_format, ...)` and `messages(id, topic_id, timestamp, data)`.
//!
//! Before the rows are read, the file's length is checked against the page count its header declares (a cut file
//! is an error, not a silently shorter bag) and SQLite's `quick_check` must pass.

use crate::error::{BagError, BagErrorKind};
use crate::source::{Budget, Sink};
use rusqlite::{Connection, OpenFlags};
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

fn container(name: &str, e: impl std::fmt::Display) -> BagError {
    BagError::file(name, BagErrorKind::Container(format!("SQLite: {e}")))
}

/// Checks the database header's page count against the file's length (SQLite file format §1.3: page size at
/// offset 16, change counter at 24, page count at 28, valid when the number at 92 equals the change counter).
fn check_length(path: &Path, name: &str, file_len: u64) -> Result<(), BagError> {
    let mut header = [0u8; 100];
    let mut file = std::fs::File::open(path).map_err(|e| BagError::file(name, e.into()))?;
    file.read_exact(&mut header).map_err(|_| container(name, "the file ends inside the 100-byte database header"))?;
    let be32 = |at: usize| u32::from_be_bytes([header[at], header[at + 1], header[at + 2], header[at + 3]]);
    let page_size = match u16::from_be_bytes([header[16], header[17]]) {
        1 => 65536u64,
        n => u64::from(n),
    };
    let pages = u64::from(be32(28));
    if be32(92) == be32(24) && pages > 0 && pages * page_size > file_len {
        return Err(container(
            name,
            format!(
                "the header declares {pages} pages of {page_size} bytes, the file has {file_len} bytes: it is truncated"
            ),
        ));
    }
    Ok(())
}

/// Reads the topics and the messages (in `id` order) into `sink`.
pub(crate) fn read(path: &Path, name: &str, budget: &mut Budget, sink: &mut dyn Sink) -> Result<(), BagError> {
    let file_len = std::fs::metadata(path).map_err(|e| BagError::file(name, e.into()))?.len();
    budget.file(file_len).map_err(|k| BagError::file(name, k))?;
    check_length(path, name, file_len)?;
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
        .map_err(|e| container(name, e))?;
    let check: String = db.query_row("PRAGMA quick_check", [], |r| r.get(0)).map_err(|e| container(name, e))?;
    if check != "ok" {
        return Err(container(name, format!("the database is damaged ({check})")));
    }
    let not_rosbag2 = |e: rusqlite::Error| {
        BagError::file(
            name,
            BagErrorKind::NotABag { what: format!("an SQLite database without rosbag2's tables ({e})") },
        )
    };
    let mut topics: HashMap<i64, (String, String, String)> = HashMap::new();
    {
        let mut stmt =
            db.prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id").map_err(not_rosbag2)?;
        let mut rows = stmt.query([]).map_err(|e| container(name, e))?;
        while let Some(row) = rows.next().map_err(|e| container(name, e))? {
            let id: i64 = row.get(0).map_err(|e| container(name, e))?;
            let topic: String = row.get(1).map_err(|e| container(name, e))?;
            let type_name: String = row.get(2).map_err(|e| container(name, e))?;
            let format: String = row.get(3).map_err(|e| container(name, e))?;
            sink.topic(&topic, &type_name, &format);
            topics.insert(id, (topic, type_name, format));
        }
    }
    let mut stmt = db.prepare("SELECT topic_id, data FROM messages ORDER BY id").map_err(not_rosbag2)?;
    let mut rows = stmt.query([]).map_err(|e| container(name, e))?;
    while let Some(row) = rows.next().map_err(|e| container(name, e))? {
        let topic_id: i64 = row.get(0).map_err(|e| container(name, e))?;
        let data = row.get_ref(1).map_err(|e| container(name, e))?;
        let data = data.as_bytes().map_err(|e| container(name, format!("a message's data: {e}")))?;
        budget.records(data.len() as u64).map_err(|k| BagError::file(name, k))?;
        let (topic, type_name, format) = topics.get(&topic_id).ok_or_else(|| {
            container(name, format!("a message of topic id {topic_id}, which the topics table lacks"))
        })?;
        sink.message(topic, type_name, format, data)?;
    }
    Ok(())
}
