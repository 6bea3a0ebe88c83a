//! File access for the loaders and writers: whole-file reads whose errors name the file, and atomic writes (a
//! temporary file in the same folder, flushed to disk, then renamed over the target), so that a reader never sees a
//! half-written file.

use crate::error::MapError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Reads a whole file.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io { path: path.to_path_buf(), action: "read", source })
}

/// Reads a whole file as UTF-8 text; invalid UTF-8 is a format error naming the line.
pub(crate) fn read_text(path: &Path, format: &'static str) -> Result<String, MapError> {
    let bytes = read_file(path)?;
    String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = good.iter().filter(|&&b| b == b'\n').count() as u64 + 1;
        MapError::Format {
            path: path.to_path_buf(),
            line: Some(line),
            column: None,
            format,
            message: format!("not valid UTF-8 (byte {})", good.len()),
        }
    })
}

/// Writes `bytes` to `path` atomically: the data goes to a temporary file next to `path`, is synced, and is renamed
/// onto `path`, so a reader sees either the old file or the whole new one. The temporary name is unique per call
/// (process id and a counter), so threads or processes writing the same file concurrently never share a temporary
/// file: the last rename wins, and every version seen under `path` is whole. On failure the temporary file is
/// removed and `path` is left as it was.
///
/// This is the one atomic file write of the workspace: maps, learned samplers, trajectories and experiment results
/// are all written through it.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let file_name =
        path.file_name().ok_or_else(|| std::io::Error::other(format!("{} has no file name", path.display())))?;
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let k = NEXT.fetch_add(1, Ordering::Relaxed);
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(".tmp-{}-{k}", std::process::id()));
    let tmp: PathBuf = dir.join(tmp_name);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        // Best effort: the temporary file may not exist if creating it failed.
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// [`atomic_write`] with the error as a [`MapError`] naming the file.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MapError> {
    atomic_write(path, bytes).map_err(|source| MapError::Io { path: path.to_path_buf(), action: "write", source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("mcl-maps-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("a.txt");
        write_atomic(&target, b"one").unwrap();
        write_atomic(&target, b"two").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
        let missing = dir.join("no/such/folder/b.txt");
        let err = write_atomic(&missing, b"x").unwrap_err();
        assert!(err.to_string().contains("no/such/folder/b.txt"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Regression: the temporary name was the process id alone, so two threads writing one file shared a temporary
    /// file, and a rename could publish the other thread's half-written bytes.
    #[test]
    fn concurrent_writers_of_one_file_never_publish_a_mixture() {
        let dir = std::env::temp_dir().join(format!("mcl-maps-io-concurrent-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.csv");
        let contents: Vec<Vec<u8>> = (0..4u8).map(|k| vec![b'a' + k; 200_000 + k as usize]).collect();
        atomic_write(&p, &contents[0]).unwrap();
        std::thread::scope(|s| {
            for c in &contents {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..20 {
                        atomic_write(p, c).unwrap();
                    }
                });
            }
            s.spawn(|| {
                for _ in 0..200 {
                    let seen = std::fs::read(&p).unwrap();
                    assert!(contents.contains(&seen), "a reader saw {} bytes that no writer wrote whole", seen.len());
                }
            });
        });
        assert!(contents.contains(&std::fs::read(&p).unwrap()));
        let leftovers = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).count();
        assert_eq!(leftovers, 1, "no temporary file is left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
