//! Line-oriented text input shared by every reader: transparent gzip decompression (sniffed by the magic bytes
//! `1f 8b`), UTF-8 lines with their 1-based numbers, read within [`InputLimits`], the opening of input files (regular
//! files only), and number parsing that names the field on failure.

use crate::error::{LogError, LogErrorKind, shown_token};
use flate2::bufread::MultiGzDecoder;
use serde::{Deserialize, Serialize};
use std::io::{self, BufRead, BufReader, Read};
use std::path::Path;

/// Upper bounds on what a reader takes from one input, so that a hostile file (one line of gigabytes, a small gzip
/// file that decompresses to terabytes) is a [`LogError`] after reading at most the bound instead of an allocation
/// that aborts the process. The defaults are far above every real log; the `mcl` program sets both from
/// `MCL_LIMITS` (the names are those of the fields).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct InputLimits {
    /// Longest line, in bytes, its line terminator excluded ([`LogErrorKind::LineTooLong`]). Default 16 MiB: a
    /// CARMEN scan of 10⁴ beams is about 100 kB, the longest line of the data folder's logs about 2 kB.
    pub line_bytes: u64,
    /// Most bytes read from one input, counted after decompression ([`LogErrorKind::TooLarge`]). Default 1 GiB: the
    /// logs of the data folder decompress to a few MB, and a parsed log takes up to about 5 bytes of memory per byte
    /// of text (a range written `0 ` in 2 bytes is an 8-byte number, and the list of events grows by doubling), so
    /// the default keeps a whole log within about 5 GB.
    pub input_bytes: u64,
}

impl InputLimits {
    /// The default of [`InputLimits::line_bytes`].
    pub const DEFAULT_LINE_BYTES: u64 = 16 << 20;
    /// The default of [`InputLimits::input_bytes`].
    pub const DEFAULT_INPUT_BYTES: u64 = 1 << 30;
}

impl Default for InputLimits {
    fn default() -> Self {
        Self { line_bytes: Self::DEFAULT_LINE_BYTES, input_bytes: Self::DEFAULT_INPUT_BYTES }
    }
}

/// Opens an input file for reading, refusing anything but a regular file (links are followed) before opening it:
/// opening a FIFO blocks until a writer appears, and a character device such as `/dev/zero` never ends. Errors name
/// the file.
pub fn open_input(path: &Path) -> Result<BufReader<std::fs::File>, LogError> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| LogError::whole(&name, LogErrorKind::Io(e)))?;
    if let Some(kind) = mcl_geometry::files::irregular_kind(meta.file_type()) {
        return Err(LogError::whole(&name, LogErrorKind::NotRegularFile { kind }));
    }
    let file = std::fs::File::open(path).map_err(|e| LogError::whole(&name, LogErrorKind::Io(e)))?;
    Ok(BufReader::new(file))
}

/// The two bytes every gzip member starts with (RFC 1952 §2.3.1).
pub const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Wraps a reader so that gzip-compressed input is decompressed and anything else passes through unchanged.
///
/// The first two bytes decide: `1f 8b` is gzip (all members of a multi-member file are read), anything else is
/// plain text. Nothing is consumed from the input that is not handed on.
pub fn maybe_gunzip<'a, R: BufRead + 'a>(mut input: R) -> io::Result<Box<dyn BufRead + 'a>> {
    let mut prefix = Vec::with_capacity(2);
    while prefix.len() < 2 {
        let buf = input.fill_buf()?;
        if buf.is_empty() {
            break;
        }
        let take = (2 - prefix.len()).min(buf.len());
        prefix.extend_from_slice(&buf[..take]);
        input.consume(take);
    }
    let is_gzip = prefix == GZIP_MAGIC;
    let chained = io::Cursor::new(prefix).chain(input);
    if is_gzip { Ok(Box::new(BufReader::new(MultiGzDecoder::new(chained)))) } else { Ok(Box::new(chained)) }
}

/// Reads the (decompressed) input line by line within `limits`, calling `f(line_number, bytes)` for each line (its
/// `\n` included) until `f` returns `true` or the input ends. Errors of `f` stop the loop and are returned. No more
/// than `limits.line_bytes + 1` bytes are held at a time, and no more than `limits.input_bytes` plus one line are
/// read.
fn for_each_raw_line(
    input: impl BufRead,
    name: &str,
    limits: &InputLimits,
    mut f: impl FnMut(usize, &[u8]) -> Result<bool, LogError>,
) -> Result<(), LogError> {
    let mut input = maybe_gunzip(input).map_err(|e| LogError::whole(name, LogErrorKind::Io(e)))?;
    let mut buf = Vec::new();
    let mut line_no = 0usize;
    let mut total = 0u64;
    loop {
        buf.clear();
        let n = input.by_ref().take(limits.line_bytes.saturating_add(1)).read_until(b'\n', &mut buf).map_err(|e| {
            LogError { name: name.to_owned(), line: Some(line_no + 1), field: None, kind: LogErrorKind::Io(e) }
        })?;
        if n == 0 {
            return Ok(());
        }
        line_no += 1;
        let content = buf.len() - usize::from(buf.last() == Some(&b'\n'));
        if content as u64 > limits.line_bytes {
            return Err(LogError::on_line(name, line_no, LogErrorKind::LineTooLong { max: limits.line_bytes }));
        }
        total = total.saturating_add(n as u64);
        if total > limits.input_bytes {
            return Err(LogError::whole(name, LogErrorKind::TooLarge { max: limits.input_bytes }));
        }
        if f(line_no, &buf)? {
            return Ok(());
        }
    }
}

/// Reads the input line by line within `limits`, calling `f(line_number, text)` for each line (without its line
/// terminator). Errors of `f` stop the loop and are returned.
pub(crate) fn for_each_line(
    input: impl BufRead,
    name: &str,
    limits: &InputLimits,
    mut f: impl FnMut(usize, &str) -> Result<(), LogError>,
) -> Result<(), LogError> {
    for_each_raw_line(input, name, limits, |line_no, bytes| {
        let text = std::str::from_utf8(bytes).map_err(|_| LogError::on_line(name, line_no, LogErrorKind::NotUtf8))?;
        f(line_no, text.trim_end_matches(['\n', '\r'])).map(|()| false)
    })
}

/// The first line of the (decompressed) input that is neither blank nor a `#` comment, trimmed, with its 1-based
/// number and the number of lines read; `None` with the number of lines read when there is none. Bytes that are not
/// UTF-8 are replaced (this is for telling formats apart, not for parsing). Any number of comment lines may come
/// first: only `limits` bound the reading.
pub fn first_data_line(
    input: impl BufRead,
    name: &str,
    limits: &InputLimits,
) -> Result<(Option<(usize, String)>, usize), LogError> {
    let mut found = None;
    let mut lines = 0;
    for_each_raw_line(input, name, limits, |line_no, bytes| {
        lines = line_no;
        let text = String::from_utf8_lossy(bytes);
        let t = text.trim();
        if t.is_empty() || t.starts_with('#') {
            return Ok(false);
        }
        found = Some((line_no, t.to_owned()));
        Ok(true)
    })?;
    Ok((found, lines))
}

/// Where a token came from, to build errors that name the input, line and field.
#[derive(Clone, Copy)]
pub(crate) struct At<'a> {
    pub name: &'a str,
    pub line: usize,
}

impl At<'_> {
    pub fn err(&self, field: impl Into<String>, kind: LogErrorKind) -> LogError {
        LogError::at(self.name, self.line, field, kind)
    }

    pub fn line_err(&self, kind: LogErrorKind) -> LogError {
        LogError::on_line(self.name, self.line, kind)
    }

    /// Any number Rust's `f64` parser accepts (`1`, `-0.5`, `1.13486e+09`, `.5`, `inf`, `NaN`, ...).
    pub fn number(&self, token: &str, field: &str) -> Result<f64, LogError> {
        token.parse::<f64>().map_err(|_| self.err(field, LogErrorKind::NotANumber { token: shown_token(token) }))
    }

    /// A finite number.
    pub fn finite(&self, token: &str, field: &str) -> Result<f64, LogError> {
        let v = self.number(token, field)?;
        if v.is_finite() { Ok(v) } else { Err(self.err(field, LogErrorKind::NotFinite { value: v })) }
    }

    /// A non-negative integer (a count or an index).
    pub fn count(&self, token: &str, field: &str) -> Result<usize, LogError> {
        token.parse::<usize>().map_err(|_| self.err(field, LogErrorKind::NotAnInteger { token: shown_token(token) }))
    }

    /// A range reading, multiplied by `scale` into metres, with the no-return policy of [`RangeRule`].
    pub fn range(&self, token: &str, index: usize, rule: RangeRule) -> Result<f64, LogError> {
        let field = || format!("range[{index}]");
        let v = token
            .parse::<f64>()
            .map_err(|_| self.err(field(), LogErrorKind::NotANumber { token: shown_token(token) }))?;
        rule.apply(v).map_err(|kind| self.err(field(), kind))
    }
}

/// How a range reading in the file's units becomes metres: NaN and negative readings are errors; +∞ and readings at
/// or above `no_return_from` metres are "no return" and become `f64::INFINITY`; everything else is scaled.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RangeRule {
    /// Multiplier from the file's unit to metres (1 for CARMEN, 0.01 for the CMU centimetres).
    pub scale: f64,
    /// Smallest reading, in metres, that means "no return".
    pub no_return_from: f64,
}

impl RangeRule {
    /// Slack for comparing a scaled reading with the no-return threshold: `8183 × 0.01` is not exactly `81.83`.
    const SLACK: f64 = 1e-9;

    pub fn apply(self, raw: f64) -> Result<f64, LogErrorKind> {
        if raw.is_nan() {
            return Err(LogErrorKind::NanRange);
        }
        if raw < 0.0 {
            return Err(LogErrorKind::NegativeRange { value: raw });
        }
        let metres = raw * self.scale;
        // `raw` may be −0.0, which is not negative; store +0.0.
        if metres + Self::SLACK >= self.no_return_from { Ok(f64::INFINITY) } else { Ok(metres.abs()) }
    }
}

/// Splits a line into whitespace-separated tokens, or `None` for blank lines and `#` comments.
pub(crate) fn data_tokens(line: &str) -> Option<Vec<&str>> {
    let trimmed = line.trim_start();
    if trimmed.is_empty() || trimmed.starts_with('#') {
        return None;
    }
    Some(trimmed.split_ascii_whitespace().collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn lines_of(bytes: &[u8]) -> Vec<(usize, String)> {
        let mut out = Vec::new();
        for_each_line(bytes, "t", &InputLimits::default(), |n, l| {
            out.push((n, l.to_owned()));
            Ok(())
        })
        .unwrap();
        out
    }

    #[test]
    fn plain_and_gzip_inputs_give_the_same_lines() {
        let text = b"a 1\r\nb 2\n\nc";
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text).unwrap();
        let gz = gz.finish().unwrap();
        assert_eq!(&gz[..2], &GZIP_MAGIC);
        let want = vec![(1, "a 1".into()), (2, "b 2".into()), (3, String::new()), (4, "c".into())];
        assert_eq!(lines_of(text), want);
        assert_eq!(lines_of(&gz), want);
    }

    #[test]
    fn one_byte_and_empty_inputs_are_plain_text() {
        assert_eq!(lines_of(b""), vec![]);
        assert_eq!(lines_of(b"\x1f"), vec![(1, "\u{1f}".to_owned())]);
    }

    #[test]
    fn corrupt_gzip_is_an_io_error_not_a_panic() {
        let err =
            for_each_line(&[0x1f, 0x8b, 0, 1, 2, 3][..], "x.gz", &InputLimits::default(), |_, _| Ok(())).unwrap_err();
        assert!(matches!(err.kind, LogErrorKind::Io(_)), "{err}");
        assert_eq!(err.name, "x.gz");
    }

    #[test]
    fn invalid_utf8_names_the_line() {
        let err = for_each_line(&b"ok\n\xff\xfe\n"[..], "bin", &InputLimits::default(), |_, _| Ok(())).unwrap_err();
        assert_eq!(err.line, Some(2));
        assert!(matches!(err.kind, LogErrorKind::NotUtf8));
    }

    fn limits(line_bytes: u64, input_bytes: u64) -> InputLimits {
        InputLimits { line_bytes, input_bytes }
    }

    fn gzip(bytes: &[u8]) -> Vec<u8> {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(bytes).unwrap();
        gz.finish().unwrap()
    }

    #[test]
    fn a_line_longer_than_the_limit_is_refused_naming_the_line_and_the_limit() {
        let ok = |bytes: &[u8], l: InputLimits| for_each_line(bytes, "t", &l, |_, _| Ok(()));
        // The limit counts the line without its terminator: 4 bytes pass, with or without `\n` or `\r\n`.
        assert!(ok(b"abcd\nabcd", limits(4, 100)).is_ok());
        assert!(ok(b"abc\r\n", limits(4, 100)).is_ok());
        let text = b"ab\nabcde\nab\n";
        for input in [text.to_vec(), gzip(text)] {
            let err = ok(&input, limits(4, 100)).unwrap_err();
            assert!(matches!(err.kind, LogErrorKind::LineTooLong { max: 4 }), "{err}");
            assert_eq!(
                err.to_string(),
                "t:2: the line is longer than the limit of 4 bytes per line (more than 4 bytes read)"
            );
        }
        // A line far longer than the limit is not read whole.
        let huge = vec![b'x'; 1 << 20];
        let err = ok(&gzip(&huge), limits(1000, u64::MAX)).unwrap_err();
        assert!(matches!(err.kind, LogErrorKind::LineTooLong { max: 1000 }), "{err}");
    }

    #[test]
    fn an_input_larger_than_the_limit_is_refused_after_decompression() {
        let text = "0123456789\n".repeat(100);
        let run = |bytes: &[u8], max: u64| for_each_line(bytes, "t.gz", &limits(64, max), |_, _| Ok(()));
        assert!(run(text.as_bytes(), 1100).is_ok());
        for input in [text.as_bytes().to_vec(), gzip(text.as_bytes())] {
            let err = run(&input, 1099).unwrap_err();
            assert!(matches!(err.kind, LogErrorKind::TooLarge { max: 1099 }), "{err}");
            assert_eq!(
                err.to_string(),
                "t.gz: the input holds more than the limit of 1099 bytes (counted after decompression)"
            );
        }
    }

    #[test]
    fn the_first_data_line_is_found_behind_any_number_of_comments() {
        let text = format!("{}\n  \n  ODOM 1 2 3\nFLASER\n", "# comment\n".repeat(5000));
        let (found, lines) = first_data_line(text.as_bytes(), "t", &InputLimits::default()).unwrap();
        assert_eq!(found, Some((5003, "ODOM 1 2 3".to_owned())));
        assert_eq!(lines, 5003);
        let (found, lines) = first_data_line(&b"# a\n\n# b"[..], "t", &InputLimits::default()).unwrap();
        assert_eq!((found, lines), (None, 3));
        // Bytes that are not UTF-8 are replaced, not an error.
        let (found, _) = first_data_line(&b"\xff\xfeL 1\n"[..], "t", &InputLimits::default()).unwrap();
        assert!(found.is_some_and(|(n, t)| n == 1 && t.ends_with("L 1")));
        // Only the limits bound the search.
        let err = first_data_line(text.as_bytes(), "t", &limits(100, 1000)).unwrap_err();
        assert!(matches!(err.kind, LogErrorKind::TooLarge { .. }), "{err}");
    }

    #[test]
    fn inputs_that_are_not_regular_files_are_refused_before_opening() {
        let dir = std::env::temp_dir();
        let err = open_input(&dir).unwrap_err();
        assert_eq!(err.to_string(), format!("{}: not a regular file (a folder)", dir.display()));
        let zero = Path::new("/dev/zero");
        if zero.exists() {
            let err = open_input(zero).unwrap_err();
            assert_eq!(err.to_string(), "/dev/zero: not a regular file (a character device)");
        }
        assert!(matches!(open_input(Path::new("no/such/file")).unwrap_err().kind, LogErrorKind::Io(_)));
    }

    #[test]
    fn range_rule_policy() {
        let carmen = RangeRule { scale: 1.0, no_return_from: 81.83 };
        assert_eq!(carmen.apply(1.5).unwrap(), 1.5);
        assert_eq!(carmen.apply(-0.0).unwrap().to_bits(), 0.0f64.to_bits());
        assert_eq!(carmen.apply(81.91).unwrap(), f64::INFINITY);
        assert_eq!(carmen.apply(81.83).unwrap(), f64::INFINITY);
        assert_eq!(carmen.apply(81.82).unwrap(), 81.82);
        assert_eq!(carmen.apply(f64::INFINITY).unwrap(), f64::INFINITY);
        assert!(matches!(carmen.apply(f64::NAN), Err(LogErrorKind::NanRange)));
        assert!(matches!(carmen.apply(-1.0), Err(LogErrorKind::NegativeRange { .. })));
        assert!(matches!(carmen.apply(f64::NEG_INFINITY), Err(LogErrorKind::NegativeRange { .. })));
        let cmu = RangeRule { scale: 0.01, no_return_from: 81.83 };
        assert_eq!(cmu.apply(8183.0).unwrap(), f64::INFINITY);
        assert!((cmu.apply(8182.0).unwrap() - 81.82).abs() < 1e-12);
    }
}
