//! The error of the localiser: which input, parameter or step failed, and why. Every variant names the file,
//! line, key or scan it is about, so a program can print it as it is.

use std::path::PathBuf;
use thiserror::Error;

/// Why reading an input, validating parameters, training a sampler or replaying a log failed.
#[derive(Debug, Error)]
pub enum Error {
    /// An input file is malformed or does not fit (no scans, unknown format, no data line): the message says where.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Input {
        /// The file.
        path: PathBuf,
        /// The line (1-based) the problem is on, where one line is to blame.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A file could not be opened or read.
    #[error("{path}: cannot {action}")]
    Io {
        /// The file.
        path: PathBuf,
        /// `open` or `read`.
        action: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A log or trajectory did not parse.
    #[error(transparent)]
    Log(#[from] mcl_logs::LogError),
    /// A map did not load.
    #[error(transparent)]
    Map(#[from] mcl_maps::MapError),
    /// A parameter was refused.
    #[error(transparent)]
    Params(#[from] crate::params::ParamsError),
    /// The learned dual sampler could not be trained, saved or loaded.
    #[error(transparent)]
    Dual(#[from] crate::dual::DualError),
    /// Occupancy mapping failed.
    #[error(transparent)]
    Mapping(#[from] crate::mapping::MappingError),
    /// A trajectory could not be evaluated.
    #[error(transparent)]
    Metrics(#[from] mcl_logs::MetricsError),
    /// A filter update failed.
    #[error("filter update at scan {scan} (t = {timestamp})")]
    Step {
        /// Index of the scan among the log's scans.
        scan: usize,
        /// The scan's time.
        timestamp: f64,
        /// The cause.
        #[source]
        source: mcl_filter::StepError,
    },
    /// The replay cannot go on (no scan to replay, an estimate that is not finite, a missing sampler).
    #[error("{0}")]
    Run(String),
}

/// The localiser's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Input`] about `path`.
    pub fn input(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Input { path: path.into(), line: None, message: message.into() }
    }

    /// An [`Error::Input`] about line `line` (1-based) of `path`; it prints as `path:line: message`.
    pub fn input_at(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Error::Input { path: path.into(), line: Some(line), message: message.into() }
    }
}
