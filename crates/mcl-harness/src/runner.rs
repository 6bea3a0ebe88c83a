//! The experiment runner: points × runs, seeded by (seed, point, run), executed in parallel, journalled as they
//! complete, resumed after an interruption, and summarised into the final files.
//!
//! A run is a pure function of its point key, its run index and the seed, so the same run gives the same numbers
//! whatever process, thread or order executes it. Runs can be split across processes with `--shard K/N` (run
//! indices congruent to K modulo N); the journals of all shards merge when their folders are combined.

use crate::journal::{Journal, RunRecord, RunTable, atomic_write};
use crate::progress::Progress;
use anyhow::{Context, Result, anyhow, bail};
use rayon::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Which runs this process executes: run indices `r` with `r % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Shard {
    /// This shard's index, `0 ≤ index < count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (a, b) = s.split_once('/').ok_or_else(|| format!("shard `{s}` is not of the form K/N"))?;
        let index: usize = a.trim().parse().map_err(|_| format!("shard index `{a}` is not a number"))?;
        let count: usize = b.trim().parse().map_err(|_| format!("shard count `{b}` is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("shard `{s}`: need 0 ≤ K < N"));
        }
        Ok(Shard { index, count })
    }
}

/// A stable 64-bit hash of a point key (FNV-1a), used to seed the point's runs.
pub fn point_hash(key: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in key.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// One point of an experiment (an algorithm at a particle count and noise level, a dataset and algorithm, ...).
///
/// Its key is its stable identity: it seeds the point's runs (run `r` of a point is seeded by `(seed, hash(key),
/// r)`) and names the point in the run journal, so it must not change between versions that should resume each
/// other's runs. Experiments never look results up by key: [`Results`] hands them back with their typed point.
pub trait Point: Clone + Send + Sync {
    /// The point's stable identity.
    fn key(&self) -> String;
}

/// The records of every run of every point, in the points' order and run order.
pub struct Results<P, R> {
    points: Vec<(P, Vec<R>)>,
}

impl<P: Point, R> Results<P, R> {
    /// Every point with its runs, in order.
    pub fn iter(&self) -> impl Iterator<Item = (&P, &[R])> {
        self.points.iter().map(|(p, r)| (p, r.as_slice()))
    }

    /// The first point that `select` picks, with its runs.
    pub fn find(&self, select: impl Fn(&P) -> bool) -> Option<(&P, &[R])> {
        self.iter().find(|(p, _)| select(p))
    }

    /// The runs of `point` (compared by key).
    pub fn of(&self, point: &P) -> Option<&[R]> {
        let key = point.key();
        self.iter().find(|(p, _)| p.key() == key).map(|(_, r)| r)
    }
}

/// Executes every missing run of `points` (`runs(point)` runs each) with `run(point, run_index)`, journalling each
/// record in `dir/runs/` as it completes, in parallel. Returns every run's record (including those found from
/// earlier or other processes) once all are there, or `None` when this process ran one shard and others remain.
pub fn execute<P, R, F>(
    dir: &Path,
    points: &[P],
    runs: &(dyn Fn(&P) -> usize + Sync),
    shard: Option<Shard>,
    run: F,
) -> Result<Option<Results<P, R>>>
where
    P: Point,
    R: Serialize + DeserializeOwned + Send,
    F: Fn(&P, u64) -> Result<R> + Sync,
{
    execute_with(dir, points, runs, Execution { shard, sequential: false }, run)
}

/// How [`execute_with`] runs the pending runs.
#[derive(Clone, Copy, Debug, Default)]
pub struct Execution {
    /// Run only this shard of the runs.
    pub shard: Option<Shard>,
    /// One run at a time, in point and run order (for runs that measure time and must not share the machine).
    pub sequential: bool,
}

/// [`execute`] with the execution mode spelled out.
pub fn execute_with<P, R, F>(
    dir: &Path,
    points: &[P],
    runs: &(dyn Fn(&P) -> usize + Sync),
    mode: Execution,
    run: F,
) -> Result<Option<Results<P, R>>>
where
    P: Point,
    R: Serialize + DeserializeOwned + Send,
    F: Fn(&P, u64) -> Result<R> + Sync,
{
    let shard = mode.shard;
    let tag = match shard {
        Some(s) => format!("shard{}of{}", s.index, s.count),
        None => "main".to_string(),
    };
    let (journal, mut table) =
        Journal::open(dir, &tag).with_context(|| format!("opening the run journal in {}", dir.display()))?;
    let keys: Vec<String> = points.iter().map(Point::key).collect();
    let mut pending: Vec<(usize, u64)> = Vec::new();
    let mut total = 0;
    for (p, key) in keys.iter().enumerate() {
        let n = runs(&points[p]) as u64;
        total += n as usize;
        for r in 0..n {
            let mine = shard.is_none_or(|s| r as usize % s.count == s.index);
            if mine && !table.get(key).is_some_and(|t| t.contains_key(&r)) {
                pending.push((p, r));
            }
        }
    }
    if !pending.is_empty() {
        let done = total - pending.len();
        if done > 0 {
            eprintln!("resuming: {done} of {total} runs already done in {}", dir.display());
        }
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let progress = Progress::new(name, pending.len() as u64, "runs", false);
        let journal = Mutex::new(journal);
        let new_records = Mutex::new(Vec::with_capacity(pending.len()));
        // Run in a fixed order of (point, run) so the work is spread over points evenly from the start.
        if !mode.sequential {
            pending.sort_by_key(|&(p, r)| (r, p));
        }
        let one = |&(p, r): &(usize, u64)| -> Result<()> {
            let key = &keys[p];
            let record = run(&points[p], r).with_context(|| format!("run {r} of point {key}"))?;
            let line = RunRecord { point: key.clone(), run: r, record: serde_json::to_value(&record)? };
            journal
                .lock()
                .map_err(|_| anyhow!("journal lock poisoned"))?
                .append(&line)
                .with_context(|| format!("appending to the journal in {}", dir.display()))?;
            new_records.lock().map_err(|_| anyhow!("record lock poisoned"))?.push(line);
            progress.inc(1);
            Ok(())
        };
        let result: Result<()> =
            if mode.sequential { pending.iter().try_for_each(one) } else { pending.par_iter().try_for_each(one) };
        progress.finish();
        result?;
        for r in new_records.into_inner().map_err(|_| anyhow!("record lock poisoned"))? {
            table.entry(r.point).or_default().insert(r.run, r.record);
        }
    }
    collect(&table, points, &keys, runs, shard)
}

/// The typed records of every run, or `None` when runs are missing and this process ran one shard.
fn collect<P: Point, R: DeserializeOwned>(
    table: &RunTable,
    points: &[P],
    keys: &[String],
    runs: &(dyn Fn(&P) -> usize + Sync),
    shard: Option<Shard>,
) -> Result<Option<Results<P, R>>> {
    let mut out = Vec::with_capacity(points.len());
    for (point, key) in points.iter().zip(keys) {
        let n = runs(point) as u64;
        let recorded = table.get(key);
        let mut records = Vec::with_capacity(n as usize);
        for r in 0..n {
            match recorded.and_then(|t| t.get(&r)) {
                Some(v) => records.push(
                    serde_json::from_value(v.clone())
                        .with_context(|| format!("run {r} of point {key} in the journal does not read back"))?,
                ),
                None if shard.is_some() => return Ok(None),
                None => bail!("point {key}: run {r} is missing from the journal (are other shards still to run?)"),
            }
        }
        out.push((point.clone(), records));
    }
    Ok(Some(Results { points: out }))
}

/// What a run of an experiment writes into `manifest.json`.
#[derive(Debug, Serialize)]
pub struct Manifest<C: Serialize> {
    /// Experiment name.
    pub experiment: String,
    /// Version of the harness.
    pub version: &'static str,
    /// The git revision of the program that made the runs (with `-dirty` when it had changes), or `unknown`.
    pub git_revision: &'static str,
    /// The command line.
    pub command_line: Vec<String>,
    /// The full configuration of the experiment, scenario and filters.
    pub config: C,
    /// The master seed; run `r` of point `k` is seeded by `(seed, hash(k), r)`.
    pub seed: u64,
    /// Runs per point.
    pub runs: usize,
    /// The point keys.
    pub points: Vec<String>,
    /// The machine the runs were made on.
    pub machine: Machine,
    /// Wall-clock seconds of this invocation.
    pub elapsed_s: f64,
    /// Seconds since the Unix epoch when this invocation finished.
    pub finished_unix_s: u64,
}

/// A description of the machine.
#[derive(Debug, Serialize)]
pub struct Machine {
    /// Operating system.
    pub os: &'static str,
    /// CPU architecture.
    pub arch: &'static str,
    /// Logical cores available.
    pub cores: usize,
    /// Rayon worker threads used.
    pub threads: usize,
    /// CPU model name from /proc/cpuinfo, where available.
    pub cpu: String,
}

impl Machine {
    /// Describes the current machine.
    pub fn current() -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|v| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".to_string());
        Self {
            os: std::env::consts::OS,
            arch: std::env::consts::ARCH,
            cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            threads: rayon::current_num_threads(),
            cpu,
        }
    }
}

/// Writes `manifest.json` into `dir`.
pub fn write_manifest<C: Serialize>(dir: &Path, manifest: &Manifest<C>) -> Result<PathBuf> {
    let path = dir.join("manifest.json");
    let json = serde_json::to_vec_pretty(manifest)?;
    atomic_write(&path, &json).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// A timer for the manifest's elapsed time.
pub struct Stopwatch(Instant);

impl Stopwatch {
    /// Starts timing.
    pub fn start() -> Self {
        Self(Instant::now())
    }
    /// Seconds since the start.
    pub fn seconds(&self) -> f64 {
        self.0.elapsed().as_secs_f64()
    }
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn shards_parse_and_reject_nonsense() {
        assert_eq!("1/3".parse::<Shard>().unwrap(), Shard { index: 1, count: 3 });
        assert!("3/3".parse::<Shard>().is_err());
        assert!("x/3".parse::<Shard>().is_err());
        assert!("2".parse::<Shard>().is_err());
    }

    #[derive(Clone, Debug, PartialEq)]
    struct Key(&'static str);
    impl Point for Key {
        fn key(&self) -> String {
            self.0.to_string()
        }
    }

    #[test]
    fn execute_resumes_and_shards_merge() {
        let guard = tempfile::Builder::new().prefix("mcl-sim-runner-").tempdir().unwrap();
        let dir = guard.path();
        let points = vec![Key("a"), Key("b")];
        let calls = AtomicUsize::new(0);
        let f = |k: &Key, r: u64| {
            calls.fetch_add(1, Ordering::SeqCst);
            Ok(point_hash(k.0) as f64 % 7.0 + r as f64)
        };
        let four = |_: &Key| 4;
        let t0: Option<Results<Key, f64>> =
            execute(dir, &points, &four, Some(Shard { index: 0, count: 2 }), f).unwrap();
        assert_eq!(calls.load(Ordering::SeqCst), 4);
        assert!(t0.is_none(), "half the runs are missing");
        let t1: Results<Key, f64> =
            execute(dir, &points, &four, Some(Shard { index: 1, count: 2 }), f).unwrap().unwrap();
        assert_eq!(calls.load(Ordering::SeqCst), 8);
        assert_eq!(t1.of(&Key("a")).unwrap().len(), 4);
        // Everything is done: a plain run executes nothing and reads the same records.
        let t2: Results<Key, f64> = execute(dir, &points, &four, None, f).unwrap().unwrap();
        assert_eq!(calls.load(Ordering::SeqCst), 8);
        assert_eq!(t1.of(&Key("b")), t2.of(&Key("b")));
        assert_eq!(t2.of(&Key("a")).unwrap()[3], point_hash("a") as f64 % 7.0 + 3.0);
        // More runs than recorded and a run that fails: an error, not a silent gap.
        let five = |_: &Key| 5;
        let fails = |_: &Key, _: u64| -> Result<f64> { Err(anyhow!("not run")) };
        assert!(execute::<Key, f64, _>(dir, &points, &five, None, fails).is_err());
    }
}
