//! The typed experiment interface and the steps every experiment shares.
//!
//! An experiment is a type implementing [`Experiment`]: it **plans** its points from the flags
//! ([`Experiment::plan`]), optionally **prepares** (trains samplers, tunes baselines on separate seeds,
//! [`Experiment::prepare`]), **runs** one point once into a serde record ([`Experiment::run`]), and **reports** the
//! records of all runs as CSV, figures and a summary ([`Experiment::report`]). [`run`] does the rest, once for
//! every experiment: it sets the thread count, guards the output folder against mixing configurations, executes
//! the runs (seeded, parallel, journalled, resumable, shardable: [`crate::runner`]), writes the manifest and
//! prints the summary.

use crate::journal::atomic_write;
use crate::plot::LineChart;
use crate::runner::{self, Execution, Manifest, Point, Results, Shard, Stopwatch};
use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How one invocation runs an experiment: where it writes, whether it starts afresh, which shard it runs.
#[derive(Clone, Debug, Default)]
pub struct Settings {
    /// The output folder.
    pub out: PathBuf,
    /// Discard the runs of an earlier invocation in the folder instead of resuming from them.
    pub fresh: bool,
    /// Run only one shard of the runs.
    pub shard: Option<Shard>,
    /// Worker threads of the global pool (`None`: one per core).
    pub threads: Option<usize>,
    /// The master seed, recorded in the manifest.
    pub seed: u64,
    /// The git revision of the program, recorded in the manifest.
    pub revision: &'static str,
}

/// One experiment.
pub trait Experiment: Sized + Sync {
    /// The name on the command line and of the output folder.
    const NAME: &'static str;
    /// The flags it is planned from.
    type Args;
    /// Everything the runs depend on: recorded in `runs/config.json` (a resumed run must match it) and in the
    /// manifest.
    type Config: Serialize;
    /// One point of the experiment.
    type Point: Point;
    /// What one run of a point records.
    type Record: Serialize + DeserializeOwned + Send;

    /// Plans the experiment from the flags (no runs yet).
    fn plan(args: &Self::Args) -> Result<Self>;

    /// The configuration.
    fn config(&self) -> &Self::Config;

    /// Work before the runs, in the output folder: tuning the baselines' free parameters on separate seeds, for
    /// example. Returns `false` when this process ran one shard of it and the runs must wait for the others.
    fn prepare(&mut self, _stage: &Stage<'_>) -> Result<bool> {
        Ok(true)
    }

    /// The points, in the order of the report.
    fn points(&self) -> Vec<Self::Point>;

    /// Runs per point.
    fn runs(&self, point: &Self::Point) -> usize;

    /// Whether the runs measure time on this machine. Then they run one at a time, are not sharded (`--shard` is
    /// refused: times from different processes do not combine) and never resume (the journal is discarded first).
    const MEASURES_TIME: bool = false;

    /// One run: point `point`, run index `run` (seed the run from `(seed, hash(point.key()), run)`).
    fn run(&self, point: &Self::Point, run: u64) -> Result<Self::Record>;

    /// Writes the results: CSV, figures and the summary.
    fn report(&self, results: &Results<Self::Point, Self::Record>, out: &mut Report) -> Result<()>;

    /// What the manifest records besides the configuration (for example the tuned parameters).
    fn manifest_extra(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

/// Runs an experiment end to end (module documentation).
pub fn run<E: Experiment>(args: &E::Args, settings: &Settings) -> Result<()> {
    init_threads(settings.threads);
    let clock = Stopwatch::start();
    let measures = E::MEASURES_TIME;
    if measures && settings.shard.is_some() {
        bail!("{} measures time on this machine; its results cannot be split across processes (drop --shard)", E::NAME);
    }
    let dir = settings.out.clone();
    // Before anything is computed: the folder exists, can be written, and no other process writes it.
    let _lock = crate::lock::FolderLock::acquire(&dir, settings.shard)?;
    let mut experiment = E::plan(args)?;
    prepare_out_dir(&dir, experiment.config(), settings.fresh || measures)?;
    let shard = settings.shard;
    let stage = Stage { dir: &dir, shard, name: E::NAME };
    if !experiment.prepare(&stage)? {
        eprintln!(
            "{}: shard done; run every shard, then once without --shard to finish the preparation and the runs",
            E::NAME
        );
        return Ok(());
    }
    let points = experiment.points();
    let total: usize = points.iter().map(|p| experiment.runs(p)).sum();
    eprintln!("{}: {} points, {total} runs, into {}", E::NAME, points.len(), dir.display());
    let runs = |p: &E::Point| experiment.runs(p);
    let mode = Execution { shard, sequential: measures };
    let Some(results) = runner::execute_with(&dir, &points, &runs, mode, |p, r| experiment.run(p, r))? else {
        eprintln!("{}: shard done; run again without --shard once every shard has run to write the results", E::NAME);
        return Ok(());
    };
    let mut report = Report::new(&dir, E::NAME);
    experiment.report(&results, &mut report)?;
    report.finish()?;
    let manifest = Manifest {
        experiment: E::NAME.to_string(),
        version: env!("CARGO_PKG_VERSION"),
        git_revision: settings.revision,
        command_line: std::env::args().collect(),
        config: (experiment.config(), experiment.manifest_extra()),
        seed: settings.seed,
        runs: points.iter().map(|p| experiment.runs(p)).max().unwrap_or(0),
        points: points.iter().map(Point::key).collect(),
        machine: runner::Machine::current(),
        elapsed_s: clock.seconds(),
        finished_unix_s: runner::unix_now(),
    };
    runner::write_manifest(&dir, &manifest)?;
    eprintln!("{}: wrote {} ({:.0} s)", E::NAME, dir.display(), clock.seconds());
    println!("{}", report.summary);
    Ok(())
}

/// What [`Experiment::prepare`] may run: stages of points journalled in the experiment's folder.
pub struct Stage<'a> {
    dir: &'a Path,
    shard: Option<Shard>,
    name: &'static str,
}

impl Stage<'_> {
    /// Executes the runs of `points` (`runs` each) like the experiment's own (seeded, journalled, resumable,
    /// sharded); `None` when this process ran one shard of them.
    pub fn execute<P, R, F>(&self, what: &str, points: &[P], runs: usize, run: F) -> Result<Option<Results<P, R>>>
    where
        P: Point,
        R: Serialize + DeserializeOwned + Send,
        F: Fn(&P, u64) -> Result<R> + Sync,
    {
        eprintln!("{}: {what}: {} points × {runs} runs", self.name, points.len());
        runner::execute(self.dir, points, &|_| runs, self.shard, run)
    }

    /// Where trained samplers and other cached inputs of the experiment live: `cache/` beside the output folders.
    pub fn cache_dir(&self) -> PathBuf {
        cache_dir_of(self.dir)
    }
}

/// Configures the global thread pool once (later calls keep the first setting).
pub fn init_threads(threads: Option<usize>) {
    if let Some(n) = threads {
        let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
    }
}

/// Prepares the output folder: with `fresh` removes an earlier run's journal; otherwise refuses to resume from
/// runs made with a different configuration (`runs/config.json` records the configuration the runs depend on).
pub fn prepare_out_dir<C: Serialize>(dir: &Path, config: &C, fresh: bool) -> Result<()> {
    let runs = dir.join("runs");
    if fresh && runs.exists() {
        std::fs::remove_dir_all(&runs).with_context(|| format!("removing {}", runs.display()))?;
    }
    std::fs::create_dir_all(&runs).with_context(|| format!("creating {}", runs.display()))?;
    let path = runs.join("config.json");
    let json = serde_json::to_string_pretty(config)?;
    match std::fs::read_to_string(&path) {
        Ok(old) if old == json => Ok(()),
        Ok(_) => bail!(
            "{} holds runs of a different configuration; use --fresh to discard them or --out for another folder",
            dir.display()
        ),
        Err(_) => atomic_write(&path, json.as_bytes()).with_context(|| format!("writing {}", path.display())),
    }
}

/// `cache/` beside an output folder.
pub fn cache_dir_of(out: &Path) -> PathBuf {
    out.parent().map_or_else(|| PathBuf::from("cache"), |p| p.join("cache"))
}

/// The files an experiment writes into its folder; every one atomically.
pub struct Report {
    dir: PathBuf,
    name: &'static str,
    summary: String,
}

impl Report {
    fn new(dir: &Path, name: &'static str) -> Self {
        Self { dir: dir.to_path_buf(), name, summary: String::new() }
    }

    /// The output folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Writes the experiment's table, `NAME.csv`, or `NAME-SUFFIX.csv` for a second table.
    pub fn csv(&mut self, suffix: Option<&str>, table: &Csv) -> Result<()> {
        table.write(&self.dir.join(self.file(suffix, "csv")))
    }

    /// Writes a figure as PNG and SVG (`NAME.png` or `NAME-SUFFIX.png`).
    pub fn figure(&mut self, suffix: Option<&str>, chart: &LineChart, size: (u32, u32)) -> Result<()> {
        chart.save_png(&self.dir.join(self.file(suffix, "png")), size.0, size.1)?;
        chart.save_svg(&self.dir.join(self.file(suffix, "svg")), size.0, size.1)
    }

    /// Writes a figure as PNG only, under its own name (`fig10.png`).
    pub fn png(&mut self, file_stem: &str, chart: &LineChart, size: (u32, u32)) -> Result<()> {
        chart.save_png(&self.dir.join(format!("{file_stem}.png")), size.0, size.1)
    }

    /// Appends markdown to `summary.md`.
    pub fn summary(&mut self, markdown: &str) {
        self.summary.push_str(markdown);
        if !markdown.ends_with('\n') {
            self.summary.push('\n');
        }
    }

    /// Appends the acceptance checks to `summary.md` under a heading.
    pub fn checks(&mut self, heading: &str, checks: &[Check]) {
        if checks.is_empty() {
            return;
        }
        let _ = writeln!(self.summary, "\n## {heading}\n");
        for c in checks {
            let mark = if c.holds { "holds" } else { "**does not hold**" };
            let _ = writeln!(self.summary, "- {} — {mark} ({})", c.what, c.detail);
        }
    }

    fn file(&self, suffix: Option<&str>, ext: &str) -> String {
        match suffix {
            Some(s) => format!("{}-{s}.{ext}", self.name),
            None => format!("{}.{ext}", self.name),
        }
    }

    fn finish(&self) -> Result<()> {
        atomic_write(&self.dir.join("summary.md"), self.summary.as_bytes()).context("writing summary.md")
    }
}

/// A CSV table built in memory and written atomically.
pub struct Csv {
    text: String,
}

impl Csv {
    /// A table with the given header.
    pub fn new(columns: &[&str]) -> Self {
        Self { text: format!("{}\n", columns.join(",")) }
    }

    /// Appends one row of already formatted cells.
    pub fn row(&mut self, cells: &[String]) {
        let _ = writeln!(self.text, "{}", cells.join(","));
    }

    /// Writes the table to `path` atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        atomic_write(path, self.text.as_bytes()).with_context(|| format!("writing {}", path.display()))
    }

    /// The table as a markdown table (for `summary.md`): the header, the separator line, one line per row.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        for (i, line) in self.text.lines().enumerate() {
            let _ = writeln!(out, "| {} |", line.split(',').collect::<Vec<_>>().join(" | "));
            if i == 0 {
                let _ = writeln!(out, "|{}", "---|".repeat(line.split(',').count()));
            }
        }
        out
    }
}

/// One line of the acceptance checks in `summary.md`.
pub struct Check {
    /// What is checked, in words.
    pub what: String,
    /// Whether it holds.
    pub holds: bool,
    /// The measured figures behind it.
    pub detail: String,
}

/// Formats a float with `digits` decimals, `nan` for NaN.
pub fn fmt(v: f64, digits: usize) -> String {
    if v.is_nan() { "nan".to_string() } else { format!("{v:.digits$}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_csv_table_reads_as_markdown() {
        let mut t = Csv::new(&["dataset", "ate_m"]);
        t.row(&["csail".into(), fmt(0.1234, 3)]);
        t.row(&["intel".into(), fmt(f64::NAN, 3)]);
        assert_eq!(t.markdown(), "| dataset | ate_m |\n|---|---|\n| csail | 0.123 |\n| intel | nan |\n");
    }
}
