//! Results that are never lost or half-written: atomic file writes and an append-only run journal from which
//! interrupted experiments resume.
//!
//! Final files (`NAME.csv`, figures, `summary.md`, `manifest.json`) are written to a temporary file in the same folder
//! and renamed into place, so a reader sees either the old file or the whole new one. Completed runs are appended to
//! `runs/journal-*.jsonl`, one JSON object per line, flushed as they finish; a line cut short by a kill does not
//! parse and is dropped (and cut off) when the journal is reopened; a complete line that does not parse is skipped
//! without hiding the lines after it. Each line holds the experiment's typed record of one run; floats that may be
//! NaN or infinite are written as strings through [`float`] and [`floats`], since JSON has no such numbers. Every
//! journal file in the folder is read back, so runs split across processes or machines merge by copying their
//! journals into one folder.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The workspace's atomic file write (a temporary file in the same folder, synced, then renamed over the target).
pub use mcl_maps::atomic_write;

/// One completed run of one experiment point, as the journal stores it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The experiment point's key (for example `mixture/1000/0.01`).
    pub point: String,
    /// The run index within the point.
    pub run: u64,
    /// What the run recorded: the experiment's typed record, as JSON.
    pub record: serde_json::Value,
}

/// Serde adapters for floats that may be NaN or infinite in records: finite values as JSON numbers (shortest
/// round-trip form), the three non-finite values as the strings `"NaN"`, `"inf"` and `"-inf"` (JSON has no such
/// numbers; serde_json would write `null`, which does not read back as a number). Use
/// `#[serde(with = "crate::output::float")]` on an `f64` field and `#[serde(with = "crate::output::floats")]` on a
/// `Vec<f64>` field.
pub mod float {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};
    use std::fmt;

    /// Writes one value.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        let v = *v;
        if v.is_finite() {
            s.serialize_f64(v)
        } else if v.is_nan() {
            s.serialize_str("NaN")
        } else if v > 0.0 {
            s.serialize_str("inf")
        } else {
            s.serialize_str("-inf")
        }
    }

    /// One value: a number, one of the three strings, or `null` (read as NaN).
    pub(super) struct Value(pub(super) f64);

    impl<'de> serde::Deserialize<'de> for Value {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl Visitor<'_> for V {
                type Value = Value;
                fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                    f.write_str("a number, \"NaN\", \"inf\", \"-inf\" or null")
                }
                fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
                    Ok(Value(v))
                }
                fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
                    Ok(Value(v as f64))
                }
                fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
                    Ok(Value(v as f64))
                }
                fn visit_unit<E>(self) -> Result<Value, E> {
                    Ok(Value(f64::NAN))
                }
                fn visit_str<E: de::Error>(self, v: &str) -> Result<Value, E> {
                    match v {
                        "NaN" => Ok(Value(f64::NAN)),
                        "inf" => Ok(Value(f64::INFINITY)),
                        "-inf" => Ok(Value(f64::NEG_INFINITY)),
                        other => Err(E::invalid_value(de::Unexpected::Str(other), &self)),
                    }
                }
            }
            d.deserialize_any(V)
        }
    }

    /// Reads one value.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        <Value as serde::Deserialize>::deserialize(d).map(|v| v.0)
    }
}

/// The [`float`] adapter for a sequence of floats.
pub mod floats {
    use serde::de::{SeqAccess, Visitor};
    use serde::ser::SerializeSeq;
    use serde::{Deserializer, Serializer};
    use std::fmt;

    /// Writes the values.
    pub fn serialize<S: Serializer>(values: &[f64], s: S) -> Result<S::Ok, S::Error> {
        struct One(f64);
        impl serde::Serialize for One {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                super::float::serialize(&self.0, s)
            }
        }
        let mut seq = s.serialize_seq(Some(values.len()))?;
        for &v in values {
            seq.serialize_element(&One(v))?;
        }
        seq.end()
    }

    /// Reads the values.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        struct Seq;
        impl<'de> Visitor<'de> for Seq {
            type Value = Vec<f64>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a sequence of values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<f64>, A::Error> {
                let mut out = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 16));
                while let Some(super::float::Value(v)) = seq.next_element()? {
                    out.push(v);
                }
                Ok(out)
            }
        }
        d.deserialize_seq(Seq)
    }
}

/// Completed runs as the journal stores them, keyed by point then run index.
pub type RunTable = BTreeMap<String, BTreeMap<u64, serde_json::Value>>;

/// An append-only journal of completed runs in `dir/runs/`.
pub struct Journal {
    file: File,
    path: PathBuf,
}

impl Journal {
    /// Opens (or creates) this process's journal `dir/runs/journal-<tag>.jsonl` and reads back every journal in
    /// `dir/runs/`. Lines that do not parse (a run cut short by a kill) are dropped, and this process's own journal
    /// is cut back to its last complete line before appending.
    pub fn open(dir: &Path, tag: &str) -> io::Result<(Journal, RunTable)> {
        let runs_dir = dir.join("runs");
        fs::create_dir_all(&runs_dir)?;
        let path = runs_dir.join(format!("journal-{tag}.jsonl"));
        let mut file = OpenOptions::new().create(true).append(true).open(&path)?;
        // One writer per journal, locked before it is read or cut back: a second process of the same shard (or a
        // second results-writing process that got past the folder lock of [`crate::lock`]) is refused instead of
        // appending beside the first.
        match file.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                return Err(io::Error::new(
                    io::ErrorKind::WouldBlock,
                    format!("{} is being appended to by another process", path.display()),
                ));
            }
            // A file system without advisory locks: the folder lock's warning has said so; go on unlocked.
            Err(fs::TryLockError::Error(_)) => {}
        }
        let mut table = RunTable::new();
        let mut entries: Vec<PathBuf> = fs::read_dir(&runs_dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "jsonl"))
            .collect();
        entries.sort();
        for p in &entries {
            let valid_len = read_journal(p, &mut table)?;
            if *p == path {
                file.set_len(valid_len)?;
            }
        }
        file.seek(SeekFrom::End(0))?;
        Ok((Journal { file, path }, table))
    }

    /// Appends one completed run and flushes it to the file.
    pub fn append(&mut self, record: &RunRecord) -> io::Result<()> {
        let mut line = serde_json::to_vec(record).map_err(io::Error::other)?;
        line.push(b'\n');
        self.file.write_all(&line)?;
        self.file.flush()
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Reads the complete, parseable lines of one journal into `table`; returns the byte length of the complete lines
/// (everything up to the end of the last newline: a line cut short by a kill is the only incomplete one, since each
/// journal has one writer that appends whole lines). A complete line that does not parse is skipped, never allowed
/// to hide the lines after it.
fn read_journal(path: &Path, table: &mut RunTable) -> io::Result<u64> {
    let mut reader = BufReader::new(File::open(path)?);
    let mut complete = 0u64;
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = reader.read_until(b'\n', &mut line)?;
        if n == 0 || line.last() != Some(&b'\n') {
            break;
        }
        complete += n as u64;
        if let Ok(r) = serde_json::from_slice::<RunRecord>(&line[..n - 1]) {
            table.entry(r.point).or_default().insert(r.run, r.record);
        }
    }
    Ok(complete)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A fresh folder, removed when the guard is dropped.
    fn temp_dir(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new().prefix(&format!("mcl-sim-output-{name}-")).tempdir().unwrap()
    }

    fn rec(run: u64, record: serde_json::Value) -> RunRecord {
        RunRecord { point: "p".into(), run, record }
    }

    #[test]
    fn a_journal_has_one_writer_at_a_time() {
        let guard = temp_dir("one-writer");
        let dir = guard.path();
        let (mut first, _) = Journal::open(dir, "a").unwrap();
        first.append(&rec(0, json!({"error_cm": 1.0}))).unwrap();
        let e = Journal::open(dir, "a").err().expect("the journal is locked");
        assert_eq!(e.kind(), io::ErrorKind::WouldBlock);
        assert!(e.to_string().contains("journal-a.jsonl is being appended to by another process"), "{e}");
        let (_, table) = Journal::open(dir, "b").expect("another journal of the folder opens");
        assert_eq!(table["p"].len(), 1, "and reads the locked one");
        drop(first);
        let (_, table) = Journal::open(dir, "a").expect("released when the writer is dropped");
        assert_eq!(table["p"].len(), 1, "the record is kept");
        guard.close().unwrap();
    }

    #[test]
    fn journal_drops_a_torn_last_line_and_resumes() {
        let guard = temp_dir("torn");
        let dir = guard.path();
        {
            let (mut j, table) = Journal::open(dir, "a").unwrap();
            assert!(table.is_empty());
            j.append(&rec(0, json!({"error_cm": 1.0}))).unwrap();
            j.append(&rec(1, json!({"error_cm": 3.0}))).unwrap();
        }
        // Simulate a kill in the middle of a write.
        let path = dir.join("runs/journal-a.jsonl");
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"{\"point\":\"p\",\"run\":2,\"record\":{\"error_cm\":4.").unwrap();
        drop(f);
        let (mut j, table) = Journal::open(dir, "a").unwrap();
        assert_eq!(table["p"].len(), 2);
        j.append(&rec(2, json!({"error_cm": 5.0}))).unwrap();
        drop(j);
        let (_, table) = Journal::open(dir, "a").unwrap();
        assert_eq!(table["p"][&2], json!({"error_cm": 5.0}));
        assert_eq!(table["p"].len(), 3);
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Floats {
        #[serde(with = "float")]
        one: f64,
        #[serde(with = "floats")]
        many: Vec<f64>,
    }

    #[test]
    fn non_finite_values_survive_the_journal() {
        let guard = temp_dir("nonfinite");
        let dir = guard.path();
        let values = vec![1.5, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 1e-310, f64::MAX];
        {
            let (mut j, _) = Journal::open(dir, "a").unwrap();
            let r = Floats { one: f64::NAN, many: values.clone() };
            j.append(&rec(0, serde_json::to_value(&r).unwrap())).unwrap();
        }
        let text = fs::read_to_string(dir.join("runs/journal-a.jsonl")).unwrap();
        assert!(text.contains(r#"[1.5,"NaN","inf","-inf",-0.0,"#), "{text}");
        let (_, table) = Journal::open(dir, "a").unwrap();
        let back: Floats = serde_json::from_value(table["p"][&0].clone()).unwrap();
        assert!(back.one.is_nan());
        assert_eq!(back.many.len(), values.len());
        for (a, b) in back.many.iter().zip(&values) {
            assert!(a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()), "{a} != {b}");
        }
        // `null`, as JSON writers give for NaN, reads as NaN.
        let nulls: Floats = serde_json::from_str(r#"{"one": null, "many": [null, 2]}"#).unwrap();
        assert!(nulls.one.is_nan() && nulls.many[0].is_nan() && nulls.many[1] == 2.0);
        assert!(serde_json::from_str::<Floats>(r#"{"one": "nan?", "many": []}"#).is_err());
    }

    #[test]
    fn a_bad_line_in_the_middle_hides_nothing_after_it() {
        let guard = temp_dir("middle");
        let dir = guard.path();
        fs::create_dir_all(dir.join("runs")).unwrap();
        // A line of an older format, a line that is not JSON, then a good line, then a torn one.
        let text = concat!(
            "{\"point\":\"p\",\"run\":0,\"record\":1.0}\n",
            "{\"point\":\"p\",\"run\":1,\"values\":[1.0]}\n",
            "garbage\n",
            "{\"point\":\"p\",\"run\":2,\"record\":3.0}\n",
            "{\"point\":\"p\",\"run\":3,\"rec"
        );
        fs::write(dir.join("runs/journal-a.jsonl"), text).unwrap();
        let (mut j, table) = Journal::open(dir, "a").unwrap();
        assert_eq!(table["p"].keys().copied().collect::<Vec<_>>(), vec![0, 2]);
        j.append(&rec(3, json!(4.0))).unwrap();
        drop(j);
        let after = fs::read_to_string(dir.join("runs/journal-a.jsonl")).unwrap();
        assert!(
            after.ends_with(
                "garbage\n{\"point\":\"p\",\"run\":2,\"record\":3.0}\n{\"point\":\"p\",\"run\":3,\"record\":4.0}\n"
            ),
            "{after}"
        );
        let (_, table) = Journal::open(dir, "a").unwrap();
        assert_eq!(table["p"].len(), 3);
    }

    #[test]
    fn journals_of_several_processes_merge() {
        let guard = temp_dir("merge");
        let dir = guard.path();
        let (mut a, _) = Journal::open(dir, "a").unwrap();
        let (mut b, _) = Journal::open(dir, "b").unwrap();
        a.append(&rec(0, json!(1.0))).unwrap();
        b.append(&rec(1, json!(2.0))).unwrap();
        drop((a, b));
        let (_, table) = Journal::open(dir, "c").unwrap();
        assert_eq!(table["p"].keys().copied().collect::<Vec<_>>(), vec![0, 1]);
    }
}
