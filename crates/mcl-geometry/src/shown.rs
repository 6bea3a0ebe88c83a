//! How error messages show values taken from their inputs: numbers without hundreds of digits, long text cut, so
//! that a hostile value (`-1e300`, a token of 10 MB) gives a message of one short line. Shared by the parsers of
//! `mcl-logs`, `mcl-maps` and `mcl-localizer`.

/// Longest quoted text an error message repeats from its input, in characters; longer values are cut (a 10 MB
/// token in a file would otherwise become a 10 MB error line).
pub const SHOWN_TEXT_CHARS: usize = 60;

/// `s` quoted as in Rust's debug form, cut after [`SHOWN_TEXT_CHARS`] characters with its length in bytes.
pub fn shown_text(s: &str) -> String {
    match s.char_indices().nth(SHOWN_TEXT_CHARS) {
        None => format!("{s:?}"),
        Some((end, _)) => format!("{:?}… ({} bytes)", &s[..end], s.len()),
    }
}

/// A number as an error message shows it: plain decimal where that is short (`0.05`, `-3`, `1000000`), scientific
/// otherwise (`1e300`, `-1e-300`), never hundreds of digits.
pub fn shown_number(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() || (1e-4..1e16).contains(&a) { v.to_string() } else { format!("{v:e}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shown_values_stay_short() {
        assert_eq!(shown_text("abc"), "\"abc\"");
        let long = "é".repeat(100);
        let shown = shown_text(&long);
        assert_eq!(shown, format!("{:?}… (200 bytes)", "é".repeat(SHOWN_TEXT_CHARS)), "cut at a character boundary");
        assert_eq!(shown_number(0.05), "0.05");
        assert_eq!(shown_number(-3.0), "-3");
        assert_eq!(shown_number(0.0), "0");
        assert_eq!(shown_number(1e300), "1e300");
        assert_eq!(shown_number(-1e-300), "-1e-300");
        assert_eq!(shown_number(f64::NAN), "NaN");
    }
}
