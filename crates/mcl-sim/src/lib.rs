//! Where the crates of robust-mcl meet: the experiment harness and the article's experiments, the real-data
//! commands and the `mcl` program.
//!
//! - [`experiments`]: one module per experiment (`mcl experiment NAME`), on the harness of `mcl-harness` (seeded,
//!   journalled, resumable and shardable runs, typed records, CSV, figures and summaries).
//! - [`commands`]: `mcl localize`, `evaluate`, `map`, `tree` and `render` (the flags and what they print), on the
//!   library crate `mcl-localizer`.
//! - [`datasets`]: where the real-data experiments find the CSAIL, Intel and Wean Hall data.
//! - [`render`], [`snapshot`]: pictures of real-data runs and of simulated runs.

pub mod commands;
pub mod datasets;
pub mod experiments;
pub mod snapshot;

/// The git revision the program was built from (`-dirty` when tracked files had changed; `unknown` outside a git
/// checkout), recorded in every experiment's manifest.
pub const GIT_REVISION: &str = env!("MCL_GIT_REVISION");
