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
    Log(mcl_logs::LogError),
    /// A map did not load.
    #[error(transparent)]
    Map(mcl_maps::MapError),
    /// An input file is larger than a limit of [`crate::limits`]: the reader's message (naming the file, the limit and
    /// the size, or "more than") and how to raise the limit with `MCL_LIMITS`.
    #[error("{message}")]
    InputLimit {
        /// The limit.
        limit: crate::limits::Limit,
        /// The whole message.
        message: String,
    },
    /// A limit of [`crate::limits`] is malformed (`MCL_LIMITS`) or refused a value.
    #[error(transparent)]
    Limits(#[from] crate::limits::LimitError),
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
    /// A ROS bag could not be read.
    #[error(transparent)]
    Bag(mcl_bags::BagError),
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

impl Error {
    fn input_limit(limit: crate::limits::Limit, refusal: impl std::fmt::Display) -> Self {
        Error::InputLimit { limit, message: format!("{refusal} {}", crate::limits::raise_hint(limit)) }
    }
}

/// A log reader's error; a refusal by a limit says how to raise it.
impl From<mcl_logs::LogError> for Error {
    fn from(e: mcl_logs::LogError) -> Self {
        use crate::limits::Limit;
        use mcl_logs::LogErrorKind as K;
        match e.kind {
            K::LineTooLong { .. } => Error::input_limit(Limit::LineBytes, e),
            K::TooLarge { .. } => Error::input_limit(Limit::InputBytes, e),
            _ => Error::Log(e),
        }
    }
}

/// A bag reader's error; a refusal by the byte limit says how to raise it.
impl From<mcl_bags::BagError> for Error {
    fn from(e: mcl_bags::BagError) -> Self {
        match e.kind {
            mcl_bags::BagErrorKind::TooLarge { .. } => Error::input_limit(crate::limits::Limit::InputBytes, e),
            _ => Error::Bag(e),
        }
    }
}

/// A map reader's error; a refusal by a limit says how to raise it.
impl From<mcl_maps::MapError> for Error {
    fn from(e: mcl_maps::MapError) -> Self {
        match &e {
            mcl_maps::MapError::TooLarge { limit, .. } => match crate::limits::Limit::from_name(limit) {
                Some(limit) => Error::input_limit(limit, e),
                None => Error::Map(e),
            },
            _ => Error::Map(e),
        }
    }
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
