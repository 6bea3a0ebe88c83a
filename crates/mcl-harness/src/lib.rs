//! Experiment runs for localisation research, the way the experiments of robust-mcl run: an experiment is a type
//! with typed points and a serde record per run ([`Experiment`]); [`run`] plans it, executes every run seeded by
//! `(seed, point, run index)` in parallel, journals each record as it completes so that an interrupted experiment
//! resumes and shards run in separate processes merge, and writes the CSV, figures, summary and manifest
//! atomically.
//!
//! - [`experiment`]: the [`Experiment`] trait, [`run`], and the [`Report`] an experiment writes its results into.
//! - [`runner`]: [`Point`], [`Results`], [`runner::execute`], shards and the manifest.
//! - [`journal`]: the append-only run journal and the atomic file write.
//! - [`plot`]: line charts with confidence bars as PNG and SVG, without system fonts.
//! - [`stats`]: means with Student-t confidence intervals and medians.
//! - [`progress`]: progress of long work on standard error (a bar on a terminal, lines otherwise).

pub mod experiment;
pub mod journal;
pub mod lock;
pub mod plot;
pub mod progress;
pub mod render;
pub mod runner;
pub mod stats;

pub use experiment::{Check, Csv, Experiment, Report, Settings, Stage, cache_dir_of, fmt, run};
pub use runner::{Point, Results, Shard, point_hash};

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
