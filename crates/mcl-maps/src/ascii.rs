//! ASCII fixture maps: small occupancy grids written as text, for tests and examples.
//!
//! ```text
//! // a comment line
//! resolution: 0.5
//! origin: 1.0 -2.0 0.0
//! ######
//! #..?.#
//! #....#
//! ######
//! ```
//!
//! Optional header lines come first: `resolution: R` (metres per cell, default 0.1) and `origin: X Y [YAW]` (the
//! world pose of the lower-left corner of the bottom-left cell, metres and radians; default `0 0 0`; commas and
//! brackets are allowed, so `origin: [0, 0, 0]` works too). Then the rows, **top row first** as on a page: `#`
//! occupied, `.` free, `?` unknown. All rows have the same length. Lines starting with `//` are comments; blank lines
//! may come before and after the rows but not between them; trailing whitespace and `\r` are ignored.

use crate::error::MapError;
use crate::io::{ReadLimits, read_text};
use crate::yaml::float_text;
use mcl_geometry::{Grid, GridGeometry, Occupancy, OccupancyGrid, Pose2};
use std::path::Path;

const FORMAT: &str = "ASCII map";

/// Resolution used when the header gives none, metres per cell.
pub const DEFAULT_RESOLUTION: f64 = 0.1;

fn err(line: usize, column: Option<usize>, message: String) -> MapError {
    MapError::Format {
        path: Default::default(),
        line: Some(line as u64),
        column: column.map(|c| c as u64),
        format: FORMAT,
        message,
    }
}

fn field_err(line: usize, field: &str, message: String) -> MapError {
    MapError::Field { path: Default::default(), line: Some(line as u64), column: None, field: field.into(), message }
}

/// Parses an ASCII map (see the module documentation).
pub fn parse_ascii_map(text: &str) -> Result<OccupancyGrid, MapError> {
    let mut resolution: Option<f64> = None;
    let mut origin: Option<Pose2> = None;
    let mut rows: Vec<(usize, &str)> = Vec::new();
    let mut blank_after_rows: Option<usize> = None;
    for (i, raw) in text.split('\n').enumerate() {
        let line_no = i + 1;
        let line = raw.trim_end();
        if line.trim_start().starts_with("//") {
            continue;
        }
        if line.trim_start().is_empty() {
            if !rows.is_empty() && blank_after_rows.is_none() {
                blank_after_rows = Some(line_no);
            }
            continue;
        }
        if let Some(blank) = blank_after_rows {
            return Err(err(blank, None, "blank line between map rows".to_owned()));
        }
        let is_header = rows.is_empty()
            && line
                .split_once(':')
                .is_some_and(|(k, _)| !k.is_empty() && k.trim().chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
        if is_header {
            let (key, value) = line.split_once(':').unwrap_or_default();
            let (key, value) = (key.trim(), value.trim());
            match key {
                "resolution" => {
                    if resolution.is_some() {
                        return Err(field_err(line_no, key, "given twice".to_owned()));
                    }
                    match value.parse::<f64>() {
                        Ok(r) if r.is_finite() && r > 0.0 => resolution = Some(r),
                        _ => return Err(field_err(line_no, key, format!("expected a positive number, got {value:?}"))),
                    }
                }
                "origin" => {
                    if origin.is_some() {
                        return Err(field_err(line_no, key, "given twice".to_owned()));
                    }
                    let cleaned = value.trim_start_matches('[').trim_end_matches(']').replace(',', " ");
                    let parts: Vec<&str> = cleaned.split_whitespace().collect();
                    let numbers: Option<Vec<f64>> =
                        parts.iter().map(|p| p.parse::<f64>().ok().filter(|v| v.is_finite())).collect();
                    match numbers.as_deref() {
                        Some([x, y]) => origin = Some(Pose2::new(*x, *y, 0.0)),
                        Some([x, y, yaw]) => origin = Some(Pose2::new(*x, *y, *yaw)),
                        _ => {
                            return Err(field_err(
                                line_no,
                                key,
                                format!("expected 'x y' or 'x y yaw' (finite numbers), got {value:?}"),
                            ));
                        }
                    }
                }
                other => {
                    return Err(MapError::UnknownField {
                        path: Default::default(),
                        line: Some(line_no as u64),
                        field: other.to_owned(),
                        known: "resolution, origin",
                    });
                }
            }
            continue;
        }
        rows.push((line_no, line));
    }
    let Some(&(first_line, first)) = rows.first() else {
        return Err(err(text.split('\n').count(), None, "no map rows".to_owned()));
    };
    let width = first.chars().count();
    let height = rows.len();
    let mut cells = vec![Occupancy::Unknown; width * height];
    for (r, &(line_no, row)) in rows.iter().enumerate() {
        let n = row.chars().count();
        if n != width {
            return Err(err(
                line_no,
                None,
                format!("row has {n} cells, the first row (line {first_line}) has {width}"),
            ));
        }
        let iy = height - 1 - r;
        for (ix, c) in row.chars().enumerate() {
            cells[iy * width + ix] = match c {
                '#' => Occupancy::Occupied,
                '.' => Occupancy::Free,
                '?' => Occupancy::Unknown,
                other => {
                    return Err(err(
                        line_no,
                        Some(ix + 1),
                        format!("unexpected character {other:?} (cells are '#' occupied, '.' free, '?' unknown)"),
                    ));
                }
            };
        }
    }
    let geometry =
        GridGeometry::new(width, height, resolution.unwrap_or(DEFAULT_RESOLUTION), origin.unwrap_or(Pose2::IDENTITY))
            .map_err(|source| MapError::Grid { path: Default::default(), error: source })?;
    Grid::from_vec(geometry, cells).map_err(|source| MapError::Grid { path: Default::default(), error: source })
}

/// Loads an ASCII map file.
pub fn load_ascii_map(path: impl AsRef<Path>) -> Result<OccupancyGrid, MapError> {
    let path = path.as_ref();
    parse_ascii_map(&read_text(path, FORMAT, ReadLimits::DEFAULT_INPUT_BYTES, "input_bytes")?)
        .map_err(|e| e.in_file(path))
}

/// Writes an occupancy grid as an ASCII map with both header lines; [`parse_ascii_map`] reads it back exactly
/// (numbers are written in Rust's shortest round-trip form).
pub fn write_ascii_map(grid: &OccupancyGrid) -> String {
    let o = grid.geometry().origin();
    let (w, h) = (grid.width(), grid.height());
    let mut out = format!(
        "resolution: {}\norigin: {} {} {}\n",
        float_text(grid.resolution()),
        float_text(o.x),
        float_text(o.y),
        float_text(o.theta)
    );
    out.reserve((w + 1) * h);
    for iy in (0..h).rev() {
        out.extend(grid.data()[iy * w..(iy + 1) * w].iter().map(|c| match c {
            Occupancy::Occupied => '#',
            Occupancy::Free => '.',
            Occupancy::Unknown => '?',
        }));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rows_top_first() {
        let g = parse_ascii_map("// test\nresolution: 0.5\norigin: [1, -2, 0.25]\n\n#.?\n..#\n\n").unwrap();
        assert_eq!((g.width(), g.height(), g.resolution()), (3, 2, 0.5));
        assert_eq!(g.geometry().origin(), Pose2::new(1.0, -2.0, 0.25));
        assert_eq!(g[(0, 1)], Occupancy::Occupied); // top-left
        assert_eq!(g[(2, 1)], Occupancy::Unknown);
        assert_eq!(g[(2, 0)], Occupancy::Occupied); // bottom-right
        assert_eq!(g[(0, 0)], Occupancy::Free);
    }

    #[test]
    fn defaults_and_crlf() {
        let g = parse_ascii_map("#.\r\n.#\r\n").unwrap();
        assert_eq!((g.width(), g.height(), g.resolution()), (2, 2, DEFAULT_RESOLUTION));
        assert_eq!(g.geometry().origin(), Pose2::IDENTITY);
        assert_eq!(g[(1, 0)], Occupancy::Occupied);
    }

    #[test]
    fn round_trip() {
        let text = "resolution: 0.05\norigin: -1.5 2.25 -3.0\n#..#\n?..#\n####\n";
        let g = parse_ascii_map(text).unwrap();
        assert_eq!(write_ascii_map(&g), text);
        assert_eq!(parse_ascii_map(&write_ascii_map(&g)).unwrap(), g);
    }

    #[test]
    fn malformed_maps_name_line_and_column() {
        let cases = [
            ("##\n#x\n", "<input>:2:2: ASCII map: unexpected character 'x'"),
            ("##\n#\n", "<input>:2: ASCII map: row has 1 cells, the first row (line 1) has 2"),
            ("##\n\n##\n", "<input>:2: ASCII map: blank line between map rows"),
            ("resolution: -1\n#\n", "<input>:1: field 'resolution': expected a positive number, got \"-1\""),
            ("resolution: abc\n#\n", "<input>:1: field 'resolution': expected a positive number, got \"abc\""),
            ("origin: 1\n#\n", "<input>:1: field 'origin': expected 'x y' or 'x y yaw'"),
            ("origin: 1 2 nan\n#\n", "<input>:1: field 'origin'"),
            ("colour: red\n#\n", "<input>:1: unknown field 'colour'"),
            ("resolution: 1\nresolution: 2\n#\n", "<input>:2: field 'resolution': given twice"),
            ("resolution: 1\n", "ASCII map: no map rows"),
            ("", "ASCII map: no map rows"),
        ];
        for (text, expected) in cases {
            let e = parse_ascii_map(text).unwrap_err().to_string();
            assert!(e.contains(expected), "{e:?} should contain {expected:?}");
        }
    }
}
