//! File access for the loaders and writers: whole-file reads of regular files within a size bound, whose errors
//! name the file, and atomic writes (a temporary file in the same folder, flushed to disk, then renamed over the
//! target), so that a reader never sees a half-written file.

use crate::error::MapError;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds on what the loaders read, so that a hostile input is an error after reading at most the bound (or
/// before reading, from the file's size or an image's header) instead of an allocation that aborts the process.
/// The field names are the names of the bounds in [`MapError::TooLarge`]; the `mcl` program sets them from
/// `MCL_LIMITS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReadLimits {
    /// Size of a small text file: a map's YAML, a mosaic's YAML. Default 16 MiB; these files are a few hundred
    /// bytes.
    pub text_bytes: u64,
    /// Size of a bulk input: a map image, a CMU or ASCII map file. Default 1 GiB, four times an 8-bit PGM at the
    /// pixel limit; the maps of the data folder are at most 2 MB.
    pub input_bytes: u64,
    /// Pixels of an image (width × height), checked from the header before decoding. Default 2.5·10⁸, a square of
    /// 15811 pixels (at 5 cm per cell, 790 m on a side): decoding takes the decoder's buffer (1 to 8 bytes per
    /// pixel), the 16-bit raster (2 bytes per sample) and the two grids of the map (2 bytes), so 1.25 GB for an 8-bit
    /// grey image and about 4.5 GB for a 16-bit RGBA one at the limit; the maps of the data folder are below 2·10⁶
    /// pixels.
    pub image_pixels: u64,
}

impl ReadLimits {
    /// The default of [`ReadLimits::text_bytes`].
    pub const DEFAULT_TEXT_BYTES: u64 = 16 << 20;
    /// The default of [`ReadLimits::input_bytes`].
    pub const DEFAULT_INPUT_BYTES: u64 = 1 << 30;
    /// The default of [`ReadLimits::image_pixels`].
    pub const DEFAULT_IMAGE_PIXELS: u64 = 250_000_000;
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            text_bytes: Self::DEFAULT_TEXT_BYTES,
            input_bytes: Self::DEFAULT_INPUT_BYTES,
            image_pixels: Self::DEFAULT_IMAGE_PIXELS,
        }
    }
}

/// Checks, without opening it, that `path` is a regular file (links are followed): opening a FIFO blocks until a
/// writer appears, and a device such as `/dev/zero` never ends.
pub fn require_regular_file(path: &Path) -> Result<(), MapError> {
    let meta =
        std::fs::metadata(path).map_err(|source| MapError::Io { path: path.to_path_buf(), action: "read", source })?;
    match mcl_geometry::files::irregular_kind(meta.file_type()) {
        Some(kind) => Err(MapError::NotRegularFile { path: path.to_path_buf(), kind }),
        None => Ok(()),
    }
}

/// Reads a whole regular file of at most `max_bytes` bytes: anything but a regular file is refused before it is
/// opened, a larger file before it is read (and a file that grows while it is read after `max_bytes + 1` bytes).
/// `limit` names the bound in the [`MapError::TooLarge`] error.
pub fn read_limited(path: &Path, max_bytes: u64, limit: &'static str) -> Result<Vec<u8>, MapError> {
    require_regular_file(path)?;
    let io = |source| MapError::Io { path: path.to_path_buf(), action: "read", source };
    let too_large = |value| MapError::TooLarge {
        path: path.to_path_buf(),
        what: "file size".into(),
        limit,
        max: max_bytes,
        value,
        unit: "bytes",
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    if len > max_bytes {
        return Err(too_large(Some(len)));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    file.take(max_bytes.saturating_add(1)).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(None));
    }
    Ok(bytes)
}

/// Reads a whole bulk input (an image, a map file) within the default [`ReadLimits::input_bytes`].
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, MapError> {
    read_limited(path, ReadLimits::DEFAULT_INPUT_BYTES, "input_bytes")
}

/// Reads a whole file of at most `max_bytes` (named `limit`) as UTF-8 text; invalid UTF-8 is a format error naming
/// the line.
pub(crate) fn read_text(
    path: &Path,
    format: &'static str,
    max_bytes: u64,
    limit: &'static str,
) -> Result<String, MapError> {
    let bytes = read_limited(path, max_bytes, limit)?;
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
    fn limited_reads_refuse_large_files_and_irregular_ones_naming_the_file_and_the_bound() {
        let guard = tempfile::Builder::new().prefix("mcl-maps-io-limited-").tempdir().unwrap();
        let dir = guard.path();
        let p = dir.join("ten.txt");
        std::fs::write(&p, b"0123456789").unwrap();
        assert_eq!(read_limited(&p, 10, "text_bytes").unwrap(), b"0123456789");
        let e = read_limited(&p, 9, "text_bytes").unwrap_err();
        assert!(matches!(e, MapError::TooLarge { limit: "text_bytes", max: 9, value: Some(10), .. }), "{e:?}");
        assert_eq!(e.to_string(), format!("{}: file size: 10 bytes is above the limit of 9 bytes", p.display()));
        let e = read_text(dir, "YAML", 100, "text_bytes").unwrap_err();
        assert_eq!(e.to_string(), format!("{}: not a regular file (a folder)", dir.display()));
        let zero = Path::new("/dev/zero");
        if zero.exists() {
            let e = read_limited(zero, 100, "input_bytes").unwrap_err();
            assert_eq!(e.to_string(), "/dev/zero: not a regular file (a character device)");
        }
        guard.close().unwrap();
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary_file() {
        let guard = tempfile::Builder::new().prefix("mcl-maps-io-").tempdir().unwrap();
        let dir = guard.path();
        let target = dir.join("a.txt");
        write_atomic(&target, b"one").unwrap();
        write_atomic(&target, b"two").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.txt")]);
        let missing = dir.join("no/such/folder/b.txt");
        let err = write_atomic(&missing, b"x").unwrap_err();
        assert!(err.to_string().contains("no/such/folder/b.txt"), "{err}");
        guard.close().unwrap();
    }

    /// Regression: the temporary name was the process id alone, so two threads writing one file shared a temporary
    /// file, and a rename could publish the other thread's half-written bytes.
    #[test]
    fn concurrent_writers_of_one_file_never_publish_a_mixture() {
        let guard = tempfile::Builder::new().prefix("mcl-maps-io-concurrent-").tempdir().unwrap();
        let dir = guard.path();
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
        let leftovers = std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()).count();
        assert_eq!(leftovers, 1, "no temporary file is left behind");
        guard.close().unwrap();
    }
}
