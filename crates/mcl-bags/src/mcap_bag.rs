//! MCAP files (rosbag2's default storage) through the `mcap` crate's streaming reader, which decompresses zstd
//! and lz4 chunks as it goes and checks their CRCs. The file is read in order, never more of it at once than one
//! record needs, and no record may be longer than the byte limit.

use crate::error::{BagError, BagErrorKind};
use crate::source::{Budget, Sink};
use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

fn container(name: &str, e: impl std::fmt::Display) -> BagError {
    BagError::file(name, BagErrorKind::Container(format!("MCAP: {e}")))
}

/// A channel: topic, schema name (the message type) and message encoding.
struct Channel {
    topic: String,
    type_name: String,
    encoding: String,
}

/// Reads the file's channels and messages into `sink`, in storage order.
pub(crate) fn read(path: &Path, name: &str, budget: &mut Budget, sink: &mut dyn Sink) -> Result<(), BagError> {
    let mut file = std::fs::File::open(path).map_err(|e| BagError::file(name, e.into()))?;
    let file_len = file.metadata().map_err(|e| BagError::file(name, e.into()))?.len();
    budget.file(file_len).map_err(|k| BagError::file(name, k))?;
    let record_limit = usize::try_from(budget.limit()).unwrap_or(usize::MAX);
    let options = LinearReaderOptions::default().with_validate_chunk_crcs(true).with_record_length_limit(record_limit);
    let mut reader = LinearReader::new_with_options(options);
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, Channel> = HashMap::new();
    let mut remaining = file_len;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| container(name, e))? {
            LinearReadEvent::ReadRequest(n) => {
                // Never reserve more than the file still holds: a hostile record length fails at the end of the
                // file instead of allocating its declared size.
                let want = n.min(usize::try_from(remaining.max(1)).unwrap_or(usize::MAX));
                let buf = reader.insert(want);
                let got = file.read(buf).map_err(|e| BagError::file(name, e.into()))?;
                remaining = remaining.saturating_sub(got as u64);
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                budget.records(data.len() as u64).map_err(|k| BagError::file(name, k))?;
                match mcap::parse_record(opcode, data).map_err(|e| container(name, e))? {
                    Record::Schema { header, .. } => {
                        schemas.insert(header.id, header.name);
                    }
                    Record::Channel(c) => {
                        let type_name = if c.schema_id == 0 {
                            String::new()
                        } else {
                            schemas.get(&c.schema_id).cloned().ok_or_else(|| {
                                container(name, format!("channel {} names schema {} before it", c.id, c.schema_id))
                            })?
                        };
                        sink.topic(&c.topic, &type_name, &c.message_encoding);
                        channels.insert(c.id, Channel { topic: c.topic, type_name, encoding: c.message_encoding });
                    }
                    Record::Message { header, data } => {
                        let c = channels.get(&header.channel_id).ok_or_else(|| {
                            container(name, format!("a message on channel {} that is not declared", header.channel_id))
                        })?;
                        sink.message(&c.topic, &c.type_name, &c.encoding, &data)?;
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(())
}
