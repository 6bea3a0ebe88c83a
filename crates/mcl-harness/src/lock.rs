//! An advisory lock on an experiment's output folder, taken before any computation and held until the process
//! ends, so that two processes never write one folder's results at once.
//!
//! The lock is the file `.lock` in the folder (created on first use, never removed), locked with the operating
//! system's advisory file locks (`flock` on Unix, `LockFileEx` on Windows, through [`std::fs::File::try_lock`]):
//!
//! - a process that writes the results (no `--shard`) holds it **exclusively**: a second such process, or a shard
//!   started while it runs, is refused;
//! - a shard process holds it **shared**: the shards of one experiment run side by side in one folder (each appends
//!   to its own journal), and a results-writing process is refused while any of them runs. Two processes of the same
//!   shard are kept apart by the lock on that shard's journal ([`crate::journal::Journal::open`]).
//!
//! Creating the folder and the lock file is also the check that the folder can be written, made before anything is
//! computed. Each holder records its process id and role in the file, so a refusal can name the other process. The
//! locks are released by the operating system when the process ends, however it ends, so a killed run leaves no
//! stale lock (only a stale record, which the refusal quotes as "recorded"). On a file system that has no advisory
//! locks (some network mounts) the lock cannot be taken: a warning says so and the process goes on unlocked.

use crate::runner::Shard;
use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// File name of the lock inside an output folder.
pub const LOCK_FILE: &str = ".lock";

/// A held lock on an output folder; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
    path: PathBuf,
    /// The folder, when this lock created it.
    created: Option<PathBuf>,
}

impl Drop for FolderLock {
    /// A folder this lock created and in which nothing but the lock file was written (the command was refused, for
    /// example for a bad flag, before it wrote anything) is removed again, so a refused command leaves no trace.
    fn drop(&mut self) {
        let Some(dir) = &self.created else { return };
        let only_lock = std::fs::read_dir(dir)
            .map(|entries| entries.flatten().all(|e| e.file_name() == LOCK_FILE))
            .unwrap_or(false);
        // Only while no other process holds the lock (a shard's shared lock becomes exclusive only then).
        if only_lock && self._file.try_lock().is_ok() {
            let _ = std::fs::remove_file(&self.path);
            let _ = std::fs::remove_dir(dir);
        }
    }
}

impl FolderLock {
    /// Creates `dir` (and its parents) if needed and locks it for this process: exclusively without a shard,
    /// shared with one. Fails at once, naming the other process as recorded, when the lock is held in a way that
    /// conflicts; fails naming the folder when it cannot be created or written.
    pub fn acquire(dir: &Path, shard: Option<Shard>) -> Result<FolderLock> {
        let created = !dir.is_dir();
        std::fs::create_dir_all(dir).with_context(|| format!("creating the output folder {}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let mut file =
            open_lock_file(&path).with_context(|| format!("{}: the output folder cannot be written", dir.display()))?;
        let attempt = match shard {
            None => file.try_lock(),
            Some(_) => file.try_lock_shared(),
        };
        match attempt {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut recorded = String::new();
                let _ = file.read_to_string(&mut recorded);
                let holders: Vec<&str> = recorded.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
                let who = if holders.is_empty() {
                    "another process".to_string()
                } else {
                    format!("another process (recorded in {}: {})", path.display(), holders.join(", "))
                };
                let mine = match shard {
                    None => "writing its results".to_string(),
                    Some(s) => format!("running shard {}/{}", s.index, s.count),
                };
                bail!(
                    "{} is in use by {who}; this process ({mine}) would write into it at the same time: wait for \
                     the other to finish, or choose another --out",
                    dir.display()
                );
            }
            // A file system without advisory locks (some network mounts): go on unlocked, as before locks existed.
            Err(TryLockError::Error(e)) => {
                eprintln!("warning: {}: cannot be locked ({e}); going on without the lock", path.display());
            }
        }
        let role = match shard {
            None => "results".to_string(),
            Some(s) => format!("shard {}/{}", s.index, s.count),
        };
        let record = format!("pid {} ({role})\n", std::process::id());
        // The exclusive holder replaces the records; shared holders add theirs. A failure to record is not fatal:
        // the lock itself is what keeps processes apart.
        let _ = if shard.is_none() {
            file.set_len(0).and_then(|()| file.seek(SeekFrom::Start(0))).and_then(|_| file.write_all(record.as_bytes()))
        } else {
            file.seek(SeekFrom::End(0)).and_then(|_| file.write_all(record.as_bytes()))
        };
        Ok(FolderLock { _file: file, path, created: created.then(|| dir.to_path_buf()) })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Opens (creating if needed, never truncating) a lock file for reading the holders' records and writing one's own.
fn open_lock_file(path: &Path) -> std::io::Result<File> {
    OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path)
}

/// An advisory lock on one output that is written as several files (a map's YAML and its image), so that two
/// processes writing the same output never interleave their files (a YAML of one run beside the image of the
/// other). The lock file `.NAME.lock` beside the output exists only while the lock is held: it is removed when the
/// lock is dropped (a killed process leaves it unlocked, and the next writer takes it and removes it).
#[derive(Debug)]
pub struct OutputLock {
    file: Option<File>,
    path: PathBuf,
}

impl OutputLock {
    /// Locks `output` for this process, or fails at once naming the other writer's process id when another
    /// process holds the lock.
    pub fn acquire(output: &Path) -> Result<OutputLock> {
        let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let dir = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let path = dir.join(format!(".{name}.lock"));
        let mut file = open_lock_file(&path)
            .with_context(|| format!("{}: cannot create its lock file {}", output.display(), path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut who = String::new();
                let _ = file.read_to_string(&mut who);
                bail!(
                    "{} is being written by another process ({}); wait for it to finish, or choose another output",
                    output.display(),
                    if who.trim().is_empty() { "its lock file is empty".to_string() } else { who.trim().to_string() }
                );
            }
            Err(TryLockError::Error(e)) => {
                eprintln!("warning: {}: cannot be locked ({e}); going on without the lock", path.display());
            }
        }
        // The holder before may have removed the lock file between our open and our lock: then the lock is on a
        // file no other process can find, and another may hold the new one. Refuse rather than write beside it.
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            let same = |a: &std::fs::Metadata, b: &std::fs::Metadata| a.dev() == b.dev() && a.ino() == b.ino();
            let now = std::fs::metadata(&path).ok();
            if !now.zip(file.metadata().ok()).is_some_and(|(a, b)| same(&a, &b)) {
                bail!("{} was being written by another process a moment ago; run the command again", output.display());
            }
        }
        let _ = file
            .set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(format!("pid {}\n", std::process::id()).as_bytes()));
        Ok(OutputLock { file: Some(file), path })
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked, so a process that opened it meanwhile has failed its try_lock already.
        let _ = std::fs::remove_file(&self.path);
        self.file.take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder, removed when the guard is dropped.
    fn temp(name: &str) -> tempfile::TempDir {
        tempfile::Builder::new().prefix(&format!("mcl-lock-{name}-")).tempdir().unwrap()
    }

    #[test]
    fn results_writers_exclude_each_other_and_shards() {
        let guard = temp("exclusive");
        let d = guard.path();
        let held = FolderLock::acquire(&d.join("a/b"), None).unwrap();
        assert!(held.path().exists(), "the folder and its parents are created");
        std::fs::write(d.join("a/b/result.csv"), b"x").unwrap();
        // Locks conflict between open file descriptions, in one process as across processes.
        let again = FolderLock::acquire(&d.join("a/b"), None).unwrap_err().to_string();
        assert!(again.contains("is in use by another process"), "{again}");
        assert!(again.contains(&format!("pid {} (results)", std::process::id())), "{again}");
        let shard = FolderLock::acquire(&d.join("a/b"), Some(Shard { index: 0, count: 2 })).unwrap_err();
        assert!(shard.to_string().contains("running shard 0/2"), "{shard}");
        drop(held);
        assert!(FolderLock::acquire(&d.join("a/b"), None).is_ok(), "released when dropped");
        guard.close().unwrap();
    }

    #[test]
    fn shards_share_the_folder_and_keep_out_a_results_writer() {
        let guard = temp("shared");
        let d = guard.path();
        let s0 = FolderLock::acquire(d, Some(Shard { index: 0, count: 2 })).unwrap();
        let s1 = FolderLock::acquire(d, Some(Shard { index: 1, count: 2 })).unwrap();
        let main = FolderLock::acquire(d, None).unwrap_err().to_string();
        assert!(main.contains("(shard 0/2)") && main.contains("(shard 1/2)"), "{main}");
        drop((s0, s1));
        let text = {
            let _main = FolderLock::acquire(d, None).unwrap();
            std::fs::read_to_string(d.join(LOCK_FILE)).unwrap()
        };
        assert_eq!(
            text,
            format!("pid {} (results)\n", std::process::id()),
            "the exclusive holder replaces the records"
        );
        guard.close().unwrap();
    }

    #[test]
    fn a_created_folder_that_received_nothing_is_removed_with_the_lock() {
        let guard = temp("cleanup");
        let d = &guard.path().join("locked");
        let lock = FolderLock::acquire(d, None).unwrap();
        drop(lock);
        assert!(!d.exists(), "nothing but the lock was written: the folder is gone");
        std::fs::create_dir_all(d).unwrap();
        drop(FolderLock::acquire(d, None).unwrap());
        assert!(d.join(LOCK_FILE).exists(), "a folder that existed before is left as it is");
        guard.close().unwrap();
    }

    #[test]
    fn an_output_has_one_writer_and_its_lock_file_goes_with_the_lock() {
        let guard = temp("output");
        let d = guard.path();
        let out = d.join("map.yaml");
        let first = OutputLock::acquire(&out).unwrap();
        assert!(d.join(".map.yaml.lock").exists());
        let e = OutputLock::acquire(&out).unwrap_err().to_string();
        assert!(e.contains("map.yaml is being written by another process") && e.contains("pid"), "{e}");
        assert!(OutputLock::acquire(&d.join("other.yaml")).is_ok(), "another output of the folder is free");
        drop(first);
        assert!(!d.join(".map.yaml.lock").exists(), "the lock file is removed with the lock");
        assert!(OutputLock::acquire(&out).is_ok());
        guard.close().unwrap();
    }

    #[test]
    fn a_folder_that_cannot_be_created_is_refused() {
        let guard = temp("blocked");
        let d = guard.path();
        std::fs::write(d.join("file"), b"").unwrap();
        let e = format!("{:#}", FolderLock::acquire(&d.join("file/out"), None).unwrap_err());
        assert!(e.contains("creating the output folder") && e.contains("file/out"), "{e}");
        guard.close().unwrap();
    }
}
