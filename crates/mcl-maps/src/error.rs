//! The one error type of this crate: every message names the file, the line (and column where known) and the field
//! at fault, e.g. `maps/x.yaml:3: field 'resolution': expected a positive number, got "-0.05"`.
//!
//! Parsers that work on bytes (`parse_*`) do not know the file name; their errors carry an empty path, shown as
//! `<input>`, and the file-loading wrappers fill it in with [`MapError::in_file`].

use mcl_geometry::GridError;
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a map, image or mosaic could not be read or written.
#[derive(Debug, Error)]
pub enum MapError {
    /// The operating system refused to read or write a file.
    #[error("{}: cannot {action}: {source}", Shown(path))]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done ("read", "write", "rename onto", ...).
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The bytes are not a well-formed file of the expected format (YAML syntax, PGM header or raster, PNG stream,
    /// ASCII map rows, CMU map text).
    #[error("{}: {format}: {message}", At(path, *line, *column))]
    Format {
        /// The file.
        path: PathBuf,
        /// 1-based line, where the format has lines and the error has one.
        line: Option<u64>,
        /// 1-based column (characters), where known.
        column: Option<u64>,
        /// The format being read: "YAML", "PGM", "PNG", "ASCII map", "CMU map".
        format: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A field is present but its value is not acceptable.
    #[error("{}: field '{field}': {message}", At(path, *line, None))]
    Field {
        /// The file.
        path: PathBuf,
        /// 1-based line of the value, where known.
        line: Option<u64>,
        /// 1-based column of the value, where known.
        column: Option<u64>,
        /// The field's name (for sequence elements, e.g. `origin[2]`).
        field: String,
        /// What was expected and what was found.
        message: String,
    },
    /// A required field is absent.
    #[error("{}: field '{field}': missing (it is required)", Shown(path))]
    MissingField {
        /// The file.
        path: PathBuf,
        /// The field's name.
        field: &'static str,
    },
    /// A key the format does not define (a typo, or a field of another format).
    #[error("{}: unknown field '{field}' (known fields: {known})", At(path, *line, None))]
    UnknownField {
        /// The file.
        path: PathBuf,
        /// 1-based line of the key's value.
        line: Option<u64>,
        /// The key as written.
        field: String,
        /// The fields the format defines, comma separated.
        known: &'static str,
    },
    /// The image's pixels cannot be used (an unsupported colour type, or a size that does not match).
    #[error("{}: {message}", At(path, *line, None))]
    Image {
        /// The image file.
        path: PathBuf,
        /// 1-based line, for text images.
        line: Option<u64>,
        /// What is wrong.
        message: String,
    },
    /// The map has no free cell, so it cannot serve as a localisation map (there is nowhere to put a particle).
    #[error(
        "{}: the map has no free cell ({width} × {height} cells, {occupied} occupied, {unknown} unknown)",
        Shown(path)
    )]
    NoFreeSpace {
        /// The map file (empty for maps made in memory).
        path: PathBuf,
        /// Width in cells.
        width: usize,
        /// Height in cells.
        height: usize,
        /// Number of occupied cells.
        occupied: usize,
        /// Number of unknown cells.
        unknown: usize,
    },
    /// The map's geometry is invalid (for example a zero-sized image).
    #[error("{}: {error}", Shown(path))]
    Grid {
        /// The file.
        path: PathBuf,
        /// The geometry error (shown in the message, so not also a source: a chain would print it twice).
        error: GridError,
    },
    /// An input path is not a regular file (a FIFO, a socket, a device, a folder): it is refused before it is opened,
    /// since opening a FIFO blocks until a writer appears and a device such as `/dev/zero` never ends.
    #[error("{}: not a regular file ({kind})", Shown(path))]
    NotRegularFile {
        /// The file.
        path: PathBuf,
        /// What it is (`a FIFO`, `a character device`, ...).
        kind: &'static str,
    },
    /// An input is larger than a [`crate::ReadLimits`] bound: a file of more bytes, an image of more pixels. It is
    /// refused before the bulk of it is read or decoded.
    #[error(
        "{}: {what}: {} the limit of {max} {unit}",
        Shown(path),
        value.map_or_else(|| "more than".to_string(), |v| format!("{v} {unit} is above"))
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What is measured (`file size`, `image of 20000 × 20000 pixels`).
        what: String,
        /// The name of the bound, a field of [`crate::ReadLimits`] (`text_bytes`, `input_bytes`, `image_pixels`).
        limit: &'static str,
        /// The bound in force.
        max: u64,
        /// The size found, when it is known (`None`: more than `max` was seen and reading stopped).
        value: Option<u64>,
        /// The unit (`bytes`, `pixels`).
        unit: &'static str,
    },
    /// A value to be written cannot be represented in the file (for example a non-finite brightness).
    #[error("{}: {message}", Shown(path))]
    Value {
        /// The file being written (empty when encoding to memory).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl MapError {
    /// The same error attributed to `path` if it carries no path yet (errors of the byte parsers); errors that
    /// already name a file are returned unchanged.
    pub fn in_file(mut self, file: &Path) -> Self {
        let slot = match &mut self {
            MapError::Io { path, .. }
            | MapError::Format { path, .. }
            | MapError::Field { path, .. }
            | MapError::MissingField { path, .. }
            | MapError::UnknownField { path, .. }
            | MapError::Image { path, .. }
            | MapError::NoFreeSpace { path, .. }
            | MapError::Grid { path, .. }
            | MapError::NotRegularFile { path, .. }
            | MapError::TooLarge { path, .. }
            | MapError::Value { path, .. } => path,
        };
        if slot.as_os_str().is_empty() {
            *slot = file.to_path_buf();
        }
        self
    }

    /// The file the error is about (empty for errors of the byte parsers not yet attributed to a file).
    pub fn path(&self) -> &Path {
        match self {
            MapError::Io { path, .. }
            | MapError::Format { path, .. }
            | MapError::Field { path, .. }
            | MapError::MissingField { path, .. }
            | MapError::UnknownField { path, .. }
            | MapError::Image { path, .. }
            | MapError::NoFreeSpace { path, .. }
            | MapError::Grid { path, .. }
            | MapError::NotRegularFile { path, .. }
            | MapError::TooLarge { path, .. }
            | MapError::Value { path, .. } => path,
        }
    }

    /// The 1-based line the error points at, where there is one.
    pub fn line(&self) -> Option<u64> {
        match self {
            MapError::Format { line, .. }
            | MapError::Field { line, .. }
            | MapError::UnknownField { line, .. }
            | MapError::Image { line, .. } => *line,
            _ => None,
        }
    }

    /// The field the error is about, for field errors.
    pub fn field(&self) -> Option<&str> {
        match self {
            MapError::Field { field, .. } | MapError::UnknownField { field, .. } => Some(field),
            MapError::MissingField { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// Shows a path, or `<input>` for the empty path of in-memory parsing.
struct Shown<'a>(&'a Path);

impl fmt::Display for Shown<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.as_os_str().is_empty() { f.write_str("<input>") } else { write!(f, "{}", self.0.display()) }
    }
}

/// Shows `path:line:column`, leaving out the parts that are unknown.
struct At<'a>(&'a Path, Option<u64>, Option<u64>);

impl fmt::Display for At<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", Shown(self.0))?;
        if let Some(line) = self.1 {
            write!(f, ":{line}")?;
            if let Some(column) = self.2 {
                write!(f, ":{column}")?;
            }
        }
        Ok(())
    }
}

/// A `Format` error without a file name yet.
pub(crate) fn format_error(format: &'static str, line: Option<u64>, message: impl Into<String>) -> MapError {
    MapError::Format { path: PathBuf::new(), line, column: None, format, message: message.into() }
}

/// An `Image` error without a file name yet.
pub(crate) fn image_error(line: Option<u64>, message: impl Into<String>) -> MapError {
    MapError::Image { path: PathBuf::new(), line, message: message.into() }
}
