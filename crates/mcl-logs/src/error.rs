//! The error of every reader and writer in this crate: it names the input, the 1-based line and the field at fault,
//! e.g. `mit-csail.clf:12: field 'range[7]': range -1.5 is negative`.
//!
//! Readers never panic on their input: anything they cannot make sense of becomes a [`LogError`].

use mcl_geometry::shown::shown_number;
use std::fmt;
use thiserror::Error;

/// What was wrong with a line or a field.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LogErrorKind {
    /// The input could not be read (an I/O error, or a corrupt gzip stream).
    #[error("cannot read the input: {0}")]
    Io(#[source] std::io::Error),
    /// The output could not be written.
    #[error("cannot write the output: {0}")]
    Write(#[source] std::io::Error),
    /// The line holds bytes that are not UTF-8 text.
    #[error("the line is not UTF-8 text")]
    NotUtf8,
    /// A token that should be a number is not one.
    #[error("`{token}` is not a number")]
    NotANumber {
        /// The token as written (cut to 40 characters).
        token: String,
    },
    /// A token that should be a count or an index is not a non-negative integer.
    #[error("`{token}` is not a non-negative integer")]
    NotAnInteger {
        /// The token as written (cut to 40 characters).
        token: String,
    },
    /// A range reading is NaN. A NaN cannot be told apart from a failed conversion, so it is rejected.
    #[error("range is NaN")]
    NanRange,
    /// A range reading is negative (including −∞).
    #[error("range {} is negative", shown_number(*value))]
    NegativeRange {
        /// The reading, in the file's units.
        value: f64,
    },
    /// A pose coordinate, timestamp or parameter must be finite and is not.
    #[error("value {} is not finite", shown_number(*value))]
    NotFinite {
        /// The value read.
        value: f64,
    },
    /// The beam count of a laser message does not match the number of range values on its line.
    #[error("the beam count says {declared} but the line holds {found} range values")]
    BeamCount {
        /// The count the message declares (or the format prescribes).
        declared: usize,
        /// The number of range values the line actually holds.
        found: usize,
    },
    /// The line ends before all the fields of its message.
    #[error("the line ends after {found} fields, {expected} expected (truncated line?)")]
    Truncated {
        /// Tokens the message needs, the message name included.
        expected: usize,
        /// Tokens found.
        found: usize,
    },
    /// The line has more fields than its message defines.
    #[error("the line has {found} fields, {expected} expected")]
    ExtraFields {
        /// Tokens the message needs, the message name included.
        expected: usize,
        /// Tokens found.
        found: usize,
    },
    /// The line does not have one of the column counts the format allows.
    #[error("the line has {found} columns, expected {expected}")]
    ColumnCount {
        /// The allowed counts, in words ("7 or 8").
        expected: &'static str,
        /// Columns found.
        found: usize,
    },
    /// A timestamp is earlier than the one of the message before it (reported as an error only when the reader is
    /// configured with [`crate::TimeOrderPolicy::Error`]).
    #[error("timestamp {current} is earlier than the previous message's {previous}")]
    TimeBackwards {
        /// Timestamp of the previous message, in seconds.
        previous: f64,
        /// Timestamp of this message, in seconds.
        current: f64,
    },
    /// A value is a number but outside what the field allows.
    #[error("{0}")]
    Invalid(String),
    /// A line is longer than [`crate::InputLimits::line_bytes`]; the reader stopped after the limit.
    #[error("the line is longer than the limit of {max} bytes per line (more than {max} bytes read)")]
    LineTooLong {
        /// The limit in force, in bytes.
        max: u64,
    },
    /// The input holds more than [`crate::InputLimits::input_bytes`] (after decompression); the reader stopped
    /// after the limit.
    #[error("the input holds more than the limit of {max} bytes (counted after decompression)")]
    TooLarge {
        /// The limit in force, in bytes.
        max: u64,
    },
    /// The input path is not a regular file (a FIFO, a socket, a device, a folder): it is refused before it is opened.
    #[error("not a regular file ({kind})")]
    NotRegularFile {
        /// What it is (`a FIFO`, `a character device`, ...).
        kind: &'static str,
    },
    /// A reader or writer configuration value is not acceptable.
    #[error("configuration: {0}")]
    Config(String),
}

/// An error of a log, trajectory or relations reader or writer, naming where it happened.
#[derive(Debug, Error)]
pub struct LogError {
    /// The input's name as given to the parser (a file name, or a label such as `<string>`).
    pub name: String,
    /// 1-based line number, when the error belongs to a line.
    pub line: Option<usize>,
    /// The field at fault (`range[7]`, `odom_x`, `num_readings`, ...), when the error belongs to one.
    pub field: Option<String>,
    /// What was wrong.
    #[source]
    pub kind: LogErrorKind,
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = if self.name.is_empty() { "<input>" } else { &self.name };
        f.write_str(name)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field '{field}'")?;
        }
        write!(f, ": {}", self.kind)
    }
}

impl LogError {
    /// An error that belongs to the whole input (no line, no field).
    pub fn whole(name: &str, kind: LogErrorKind) -> Self {
        Self { name: name.to_owned(), line: None, field: None, kind }
    }

    /// An error of one field on one line.
    pub fn at(name: &str, line: usize, field: impl Into<String>, kind: LogErrorKind) -> Self {
        Self { name: name.to_owned(), line: Some(line), field: Some(field.into()), kind }
    }

    /// An error of one line as a whole.
    pub fn on_line(name: &str, line: usize, kind: LogErrorKind) -> Self {
        Self { name: name.to_owned(), line: Some(line), field: None, kind }
    }
}

/// Cuts a token for an error message, so a line of garbage does not make a huge message.
pub(crate) fn shown_token(token: &str) -> String {
    const MAX: usize = 40;
    match token.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}…", &token[..cut]),
        None => token.to_owned(),
    }
}
