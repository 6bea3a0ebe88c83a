//! ROS 1 bags (format 2.0) through the `rosbag` crate, which maps the file and decompresses its bz2 and lz4 chunks.
//!
//! Before the crate sees the file, the record layout is checked here: the bag header's index position lies within
//! the file (a truncated or unfinished recording is an error, not a slice out of bounds), every record of the chunk
//! section fits before it, and the chunks' declared decompressed sizes stay within the byte limit (the crate
//! reserves that size before decompressing).

use crate::error::{BagError, BagErrorKind};
use crate::source::{Budget, ROS1_MAGIC, Sink};
use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};
use std::collections::HashMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Op code of the bag header record.
const OP_BAG_HEADER: u8 = 0x03;
/// Op code of a chunk record.
const OP_CHUNK: u8 = 0x05;

fn damaged(name: &str, what: String) -> BagError {
    BagError::file(name, BagErrorKind::Container(what))
}

/// The fields `name=value` of a record header.
fn header_fields(header: &[u8]) -> Option<Vec<(&[u8], &[u8])>> {
    let mut fields = Vec::new();
    let mut rest = header;
    while !rest.is_empty() {
        let len_bytes: [u8; 4] = rest.get(..4)?.try_into().ok()?;
        let len = u32::from_le_bytes(len_bytes) as usize;
        let field = rest.get(4..4usize.checked_add(len)?)?;
        let eq = field.iter().position(|&b| b == b'=')?;
        fields.push((&field[..eq], &field[eq + 1..]));
        rest = &rest[4 + len..];
    }
    Some(fields)
}

fn field<'a>(fields: &[(&[u8], &'a [u8])], name: &str) -> Option<&'a [u8]> {
    fields.iter().find(|(n, _)| *n == name.as_bytes()).map(|(_, v)| *v)
}

fn le_u64(v: &[u8]) -> Option<u64> {
    Some(u64::from_le_bytes(v.try_into().ok()?))
}

fn le_u32(v: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(v.try_into().ok()?))
}

/// Reads a record's header (`u32` length, fields) and data length at `pos`; returns the header bytes, the data's
/// position and length. Everything must end at or before `end`.
fn record_at(file: &mut std::fs::File, pos: u64, end: u64) -> Result<(Vec<u8>, u64, u64), String> {
    let mut len = [0u8; 4];
    let short =
        |what: &str| format!("the record at byte {pos} ends after {what} (at byte {end}): the file is truncated");
    if pos + 4 > end {
        return Err(short("its header length"));
    }
    file.seek(SeekFrom::Start(pos)).map_err(|e| e.to_string())?;
    file.read_exact(&mut len).map_err(|e| e.to_string())?;
    let header_len = u64::from(u32::from_le_bytes(len));
    if pos + 4 + header_len + 4 > end {
        return Err(short("its header"));
    }
    let mut header = vec![0u8; header_len as usize];
    file.read_exact(&mut header).map_err(|e| e.to_string())?;
    file.read_exact(&mut len).map_err(|e| e.to_string())?;
    let data_len = u64::from(u32::from_le_bytes(len));
    let data_pos = pos + 4 + header_len + 4;
    if data_pos + data_len > end {
        return Err(short("its data"));
    }
    Ok((header, data_pos, data_len))
}

/// Checks the layout described in the module's documentation.
fn check_layout(path: &Path, name: &str, budget: &mut Budget) -> Result<(), BagError> {
    let mut file = std::fs::File::open(path).map_err(|e| BagError::file(name, e.into()))?;
    let file_len = file.metadata().map_err(|e| BagError::file(name, e.into()))?.len();
    budget.file(file_len).map_err(|k| BagError::file(name, k))?;
    let start = ROS1_MAGIC.len() as u64;
    let (header, data_pos, data_len) = record_at(&mut file, start, file_len).map_err(|e| damaged(name, e))?;
    let fields = header_fields(&header).ok_or_else(|| damaged(name, "the bag header record is malformed".into()))?;
    if field(&fields, "op") != Some(&[OP_BAG_HEADER]) {
        return Err(damaged(name, "the first record is not a bag header".into()));
    }
    let index_pos = field(&fields, "index_pos")
        .and_then(le_u64)
        .ok_or_else(|| damaged(name, "the bag header has no index_pos".into()))?;
    let chunks_start = data_pos + data_len;
    if index_pos == 0 {
        return Err(damaged(
            name,
            "the bag has no index (its recording did not finish; `rosbag reindex` repairs such a bag)".into(),
        ));
    }
    if index_pos > file_len || index_pos < chunks_start {
        return Err(damaged(
            name,
            format!("the index is declared at byte {index_pos}, the file has {file_len} bytes: it is truncated"),
        ));
    }
    let mut pos = chunks_start;
    while pos < index_pos {
        let (header, data_pos, data_len) = record_at(&mut file, pos, index_pos).map_err(|e| damaged(name, e))?;
        let fields =
            header_fields(&header).ok_or_else(|| damaged(name, format!("the record at byte {pos} is malformed")))?;
        if field(&fields, "op") == Some(&[OP_CHUNK]) {
            let size = field(&fields, "size")
                .and_then(le_u32)
                .ok_or_else(|| damaged(name, format!("the chunk at byte {pos} has no size")))?;
            budget.records(u64::from(size)).map_err(|k| BagError::file(name, k))?;
        }
        pos = data_pos + data_len;
    }
    Ok(())
}

fn container(name: &str, e: impl std::fmt::Display) -> BagError {
    damaged(name, format!("ROS 1 bag: {e}"))
}

/// Reads the bag's connections and messages into `sink`, in storage order.
pub(crate) fn read(path: &Path, name: &str, budget: &mut Budget, sink: &mut dyn Sink) -> Result<(), BagError> {
    check_layout(path, name, budget)?;
    let bag = RosBag::new(path).map_err(|e| container(name, e))?;
    let mut connections: HashMap<u32, (String, String)> = HashMap::new();
    let (mut n_connections, mut n_chunk_infos) = (0u64, 0u64);
    for record in bag.index_records() {
        match record.map_err(|e| container(name, e))? {
            IndexRecord::Connection(c) => {
                n_connections += 1;
                sink.topic(c.topic, c.tp, "ros1");
                connections.entry(c.id).or_insert_with(|| (c.topic.to_owned(), c.tp.to_owned()));
            }
            IndexRecord::ChunkInfo(_) => n_chunk_infos += 1,
            IndexRecord::IndexData(_) => {}
        }
    }
    // An index cut at a record boundary reads without error: its counts tell.
    if n_connections < u64::from(bag.get_conn_count()) || n_chunk_infos < u64::from(bag.get_chunk_count()) {
        return Err(damaged(
            name,
            format!(
                "the index has {n_connections} of {} connections and {n_chunk_infos} of {} chunk records: the file is \
                 truncated",
                bag.get_conn_count(),
                bag.get_chunk_count()
            ),
        ));
    }
    for record in bag.chunk_records() {
        let ChunkRecord::Chunk(chunk) = record.map_err(|e| container(name, e))? else { continue };
        for message in chunk.messages() {
            match message.map_err(|e| container(name, e))? {
                MessageRecord::Connection(c) => {
                    sink.topic(c.topic, c.tp, "ros1");
                    connections.entry(c.id).or_insert_with(|| (c.topic.to_owned(), c.tp.to_owned()));
                }
                MessageRecord::MessageData(m) => {
                    let (topic, type_name) = connections.get(&m.conn_id).ok_or_else(|| {
                        damaged(name, format!("a message on connection {} that is not declared", m.conn_id))
                    })?;
                    sink.message(topic, type_name, "ros1", m.data)?;
                }
            }
        }
    }
    Ok(())
}
