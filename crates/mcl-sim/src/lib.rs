//! Where the crates of robust-mcl meet: the experiment harness and the article's experiments, the real-data
//! commands and the `mcl` program.
//!
//! - [`experiments`]: one module per experiment (`mcl experiment NAME`), on the harness of [`runner`] (seeded,
//!   journalled, resumable and shardable runs) and [`output`] (atomic files, the run journal).
//! - [`commands`]: `mcl localize`, `evaluate`, `map`, `tree` and `render` (the flags and what they print), on the
//!   library crate `mcl-localizer`.
//! - [`datasets`]: where the real-data experiments find the CSAIL, Intel and Wean Hall data.
//! - [`plot`], [`render`], [`snapshot`]: figures, pictures of real-data runs, pictures of simulated runs.
//! - [`stats`]: summaries with confidence intervals; [`progress`]: progress of long work on standard error.

pub mod commands;
pub mod datasets;
pub mod experiments;
pub mod output;
pub mod plot;
pub mod progress;
pub mod render;
pub mod runner;
pub mod snapshot;
pub mod stats;
