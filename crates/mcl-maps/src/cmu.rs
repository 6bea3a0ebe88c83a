//! The CMU map format (`wean.dat`, CMU 16-831 course data, read by its `bee-map.c`): a text header of
//! `robot_specifications->KEY VALUE` lines, a line `global_map[0]: SIZE_Y SIZE_X`, then SIZE_X × SIZE_Y numbers.
//!
//! Layout, as `bee-map.c` reads it: the numbers fill `prob[x][y]` with x in the outer loop, so each text line of
//! `wean.dat` is one x column of SIZE_Y values along y; y grows upwards (the map's picture `wean.gif` shows the
//! building the same way up when row 0 is drawn at the bottom). Cell (x, y) is grid cell (ix = x, iy = y) with the
//! origin at (0, 0) and the resolution of the header (`robot_specifications->resolution`, centimetres per cell).
//!
//! Values: `instruct.txt` says they are occupancy probabilities, but in the data corridors are 1.0 and walls 0.0:
//! they are **free** probabilities f. −1 (any negative value) means unknown. This reader turns them into occupancy
//! probabilities p = 1 − f and classifies them like ROS map_server with map_saver's thresholds: occupied if
//! p > 0.65, free if p < 0.196, unknown otherwise ([`CmuThresholds`]). The light-grey halos around the corridors of
//! `wean.dat` (f ≈ 0.6–0.8: space behind walls seen only by long beams) come out unknown.
//!
//! Input may be plain text or gzip (`wean.dat.gz`), recognised by the gzip magic bytes `1f 8b`.

use crate::error::{MapError, format_error};
use crate::io::{ReadLimits, read_limited};
use mcl_geometry::{Grid, GridGeometry, Occupancy, OccupancyGrid, Pose2};
use std::io::Read;
use std::path::Path;

const FORMAT: &str = "CMU map";

/// Largest decompressed size accepted (the Wean Hall map is 4.6 MB); guards against decompression bombs.
const MAX_DECOMPRESSED: u64 = 256 << 20;

/// Occupancy thresholds for classifying a CMU map's cells (the meaning of ROS map_server's thresholds).
///
/// Invariant after [`CmuThresholds::validate`]: `0 ≤ free_thresh ≤ occupied_thresh ≤ 1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CmuThresholds {
    /// A cell is occupied when its occupancy probability 1 − f exceeds this (default 0.65, ROS map_saver's).
    pub occupied_thresh: f64,
    /// A cell is free when its occupancy probability 1 − f is below this (default 0.196, ROS map_saver's).
    pub free_thresh: f64,
}

impl Default for CmuThresholds {
    fn default() -> Self {
        Self { occupied_thresh: 0.65, free_thresh: 0.196 }
    }
}

impl CmuThresholds {
    /// Checks the invariant.
    pub fn validate(self) -> Result<Self, MapError> {
        let field = |field: &str, message: String| MapError::Field {
            path: Default::default(),
            line: None,
            column: None,
            field: field.to_owned(),
            message,
        };
        for (name, v) in [("occupied_thresh", self.occupied_thresh), ("free_thresh", self.free_thresh)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(field(name, format!("expected a number between 0 and 1, got {v}")));
            }
        }
        if self.free_thresh > self.occupied_thresh {
            return Err(field(
                "free_thresh",
                format!("must not exceed occupied_thresh ({}), got {}", self.occupied_thresh, self.free_thresh),
            ));
        }
        Ok(self)
    }
}

/// The header values of a CMU map.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CmuMapMeta {
    /// Centimetres per cell (`robot_specifications->resolution`).
    pub resolution_cm: f64,
    /// `robot_specifications->global_mapsize_x` (centimetres), if present.
    pub global_mapsize_x: Option<f64>,
    /// `robot_specifications->global_mapsize_y` (centimetres), if present.
    pub global_mapsize_y: Option<f64>,
    /// `robot_specifications->autoshifted_x` (centimetres), if present. Recorded, not applied: the format does not
    /// document its meaning, and it is 0 in `wean.dat`.
    pub autoshifted_x: Option<f64>,
    /// `robot_specifications->autoshifted_y` (centimetres), if present; recorded, not applied.
    pub autoshifted_y: Option<f64>,
}

/// A loaded CMU map.
#[derive(Clone, Debug, PartialEq)]
pub struct CmuMap {
    /// Free / occupied / unknown cells by [`CmuThresholds`].
    pub grid: OccupancyGrid,
    /// Occupancy probability p = 1 − f of each cell in [0, 1], or exactly −1.0 where the file says unknown.
    pub occupancy: Grid<f32>,
    /// Header values.
    pub meta: CmuMapMeta,
}

/// Value of [`CmuMap::occupancy`] for unknown cells.
pub const UNKNOWN_PROBABILITY: f32 = -1.0;

/// Parses a CMU map (plain text or gzip) with the default thresholds.
pub fn parse_cmu_map(bytes: &[u8]) -> Result<CmuMap, MapError> {
    parse_cmu_map_with(bytes, &CmuThresholds::default())
}

/// Parses a CMU map (plain text or gzip).
pub fn parse_cmu_map_with(bytes: &[u8], thresholds: &CmuThresholds) -> Result<CmuMap, MapError> {
    let thresholds = thresholds.validate()?;
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut text = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .take(MAX_DECOMPRESSED + 1)
            .read_to_end(&mut text)
            .map_err(|e| format_error(FORMAT, None, format!("gzip data is corrupt: {e}")))?;
        if text.len() as u64 > MAX_DECOMPRESSED {
            return Err(format_error(FORMAT, None, format!("decompresses to more than {MAX_DECOMPRESSED} bytes")));
        }
        parse_text(&text, &thresholds)
    } else {
        parse_text(bytes, &thresholds)
    }
}

/// Loads a CMU map file (plain or gzip) with the default thresholds and [`ReadLimits`].
pub fn load_cmu_map(path: impl AsRef<Path>) -> Result<CmuMap, MapError> {
    load_cmu_map_with(path, &ReadLimits::default())
}

/// [`load_cmu_map`] with the file's size bounded by `limits.input_bytes` (a regular file only).
pub fn load_cmu_map_with(path: impl AsRef<Path>, limits: &ReadLimits) -> Result<CmuMap, MapError> {
    let path = path.as_ref();
    parse_cmu_map(&read_limited(path, limits.input_bytes, "input_bytes")?).map_err(|e| e.in_file(path))
}

fn ascii(token: &[u8]) -> String {
    String::from_utf8_lossy(token).into_owned()
}

fn parse_text(text: &[u8], th: &CmuThresholds) -> Result<CmuMap, MapError> {
    let mut meta = CmuMapMeta::default();
    let mut resolution = None;
    let mut size = None;
    let mut lines = text.split(|&b| b == b'\n').enumerate();
    // Header.
    for (i, raw) in lines.by_ref() {
        let line_no = Some(i as u64 + 1);
        let line = raw.trim_ascii();
        if line.is_empty() {
            continue;
        }
        // `global_map[0]:` may be followed by its numbers without a space.
        let global = line.strip_prefix(b"global_map[0]:");
        let mut words = global.unwrap_or(line).split(|b| b.is_ascii_whitespace()).filter(|w| !w.is_empty());
        let key = if global.is_some() { &b"global_map[0]:"[..] } else { words.next().unwrap_or_default() };
        let mut number = |what: &str| -> Result<f64, MapError> {
            let tok = words.next().ok_or_else(|| format_error(FORMAT, line_no, format!("{what}: missing value")))?;
            match ascii(tok).parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format_error(FORMAT, line_no, format!("{what}: expected a number, got {:?}", ascii(tok)))),
            }
        };
        if key == b"global_map[0]:" {
            let (sy, sx) = (number("global_map[0] size y")?, number("global_map[0] size x")?);
            let ok = |v: f64| v >= 1.0 && v.fract() == 0.0 && v <= (1u64 << 24) as f64;
            if !ok(sy) || !ok(sx) {
                return Err(format_error(
                    FORMAT,
                    line_no,
                    format!("global_map[0]: sizes must be positive integers, got {sy} {sx}"),
                ));
            }
            size = Some((sx as usize, sy as usize));
            break;
        }
        let Some(name) = key.strip_prefix(b"robot_specifications->") else {
            return Err(format_error(
                FORMAT,
                line_no,
                format!("expected a 'robot_specifications->' line or 'global_map[0]:', got {:?}", ascii(line)),
            ));
        };
        let name = ascii(name);
        match name.as_str() {
            "resolution" => {
                let r = number("robot_specifications->resolution")?;
                if r <= 0.0 {
                    return Err(format_error(FORMAT, line_no, format!("resolution must be positive, got {r}")));
                }
                resolution = Some(r);
            }
            "global_mapsize_x" => meta.global_mapsize_x = Some(number("global_mapsize_x")?),
            "global_mapsize_y" => meta.global_mapsize_y = Some(number("global_mapsize_y")?),
            "autoshifted_x" => meta.autoshifted_x = Some(number("autoshifted_x")?),
            "autoshifted_y" => meta.autoshifted_y = Some(number("autoshifted_y")?),
            // bee-map.c ignores other specification lines; so do we.
            _ => {}
        }
    }
    let Some((size_x, size_y)) = size else {
        return Err(format_error(FORMAT, None, "no 'global_map[0]: SIZE_Y SIZE_X' line"));
    };
    let Some(resolution_cm) = resolution else {
        return Err(format_error(FORMAT, None, "no 'robot_specifications->resolution' line before the map"));
    };
    meta.resolution_cm = resolution_cm;
    let Some(n) = size_x.checked_mul(size_y) else {
        return Err(format_error(FORMAT, None, format!("{size_x} × {size_y} cells are too many")));
    };
    // Values in file order (x outer, y inner); each takes at least two bytes, which bounds the reservation.
    let mut values: Vec<f64> = Vec::with_capacity(n.min(text.len() / 2 + 1));
    let mut last_line = 0;
    for (i, raw) in lines {
        for tok in raw.split(|b| b.is_ascii_whitespace()).filter(|t| !t.is_empty()) {
            last_line = i as u64 + 1;
            if values.len() == n {
                return Err(format_error(
                    FORMAT,
                    Some(last_line),
                    format!("more than the {size_x} × {size_y} = {n} values the header announces"),
                ));
            }
            let v = match ascii(tok).parse::<f64>() {
                Ok(v) if v < 0.0 => UNKNOWN_PROBABILITY as f64,
                Ok(v) if (0.0..=1.0).contains(&v) => 1.0 - v,
                _ => {
                    let t = values.len();
                    return Err(format_error(
                        FORMAT,
                        Some(last_line),
                        format!(
                            "cell x = {}, y = {}: expected a free probability in [0, 1] or -1, got {:?}",
                            t / size_y,
                            t % size_y,
                            ascii(tok)
                        ),
                    ));
                }
            };
            values.push(v);
        }
    }
    if values.len() < n {
        return Err(format_error(
            FORMAT,
            Some(last_line.max(1)),
            format!("file ends after {} of the {size_x} × {size_y} = {n} values (truncated)", values.len()),
        ));
    }
    let geometry = GridGeometry::new(size_x, size_y, resolution_cm / 100.0, Pose2::IDENTITY)
        .map_err(|source| MapError::Grid { path: Default::default(), error: source })?;
    // Reorder from x-major file order into the grid's row-major (y) order; classify in f64 before rounding to f32.
    let mut occupancy = vec![0f32; n];
    let mut cells = vec![Occupancy::Unknown; n];
    for (t, &p) in values.iter().enumerate() {
        let (x, y) = (t / size_y, t % size_y);
        occupancy[y * size_x + x] = p as f32;
        cells[y * size_x + x] = classify(p, th);
    }
    let grid_err = |source| MapError::Grid { path: Default::default(), error: source };
    let occupancy = Grid::from_vec(geometry, occupancy).map_err(grid_err)?;
    let grid = Grid::from_vec(geometry, cells).map_err(grid_err)?;
    Ok(CmuMap { grid, occupancy, meta })
}

/// Free / occupied / unknown from an occupancy probability (or −1 for unknown).
fn classify(p: f64, th: &CmuThresholds) -> Occupancy {
    if p < 0.0 {
        Occupancy::Unknown
    } else if p > th.occupied_thresh {
        Occupancy::Occupied
    } else if p < th.free_thresh {
        Occupancy::Free
    } else {
        Occupancy::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "robot_specifications->resolution 10\nrobot_specifications->other 3\n\
                         global_map[0]: 2 3\n1 0.0\n-1 0.5\n0.9 0.1\n";

    #[test]
    fn small_map_is_column_major_free_probability() {
        let m = parse_cmu_map(SMALL.as_bytes()).unwrap();
        assert_eq!((m.grid.width(), m.grid.height()), (3, 2));
        assert!((m.grid.resolution() - 0.1).abs() < 1e-12);
        // Line 1 is column x = 0: y = 0 free (1.0), y = 1 occupied (0.0).
        assert_eq!(m.grid[(0, 0)], Occupancy::Free);
        assert_eq!(m.grid[(0, 1)], Occupancy::Occupied);
        assert_eq!(m.grid[(1, 0)], Occupancy::Unknown);
        assert_eq!(m.occupancy[(1, 0)], UNKNOWN_PROBABILITY);
        assert_eq!(m.grid[(1, 1)], Occupancy::Unknown); // f = 0.5 → p = 0.5
        assert_eq!(m.grid[(2, 0)], Occupancy::Free); // p = 0.1
        assert_eq!(m.grid[(2, 1)], Occupancy::Occupied); // p = 0.9
        assert!((m.occupancy[(2, 1)] - 0.9).abs() < 1e-6);
    }

    #[test]
    fn gzip_input_is_sniffed() {
        use std::io::Write;
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(SMALL.as_bytes()).unwrap();
        let gz = enc.finish().unwrap();
        assert_eq!(parse_cmu_map(&gz).unwrap(), parse_cmu_map(SMALL.as_bytes()).unwrap());
        let err = parse_cmu_map(&gz[..gz.len() - 9]).unwrap_err().to_string();
        assert!(err.contains("gzip data is corrupt"), "{err}");
    }

    #[test]
    fn malformed_maps_name_the_line() {
        let cases = [
            (
                "robot_specifications->resolution ten\nglobal_map[0]: 1 1\n1\n",
                ":1: CMU map: robot_specifications->resolution: expected a number, got \"ten\"",
            ),
            (
                "robot_specifications->resolution 10\nglobal_map[0]: 2 2\n1 1\n1\n",
                ":4: CMU map: file ends after 3 of the 2 × 2 = 4 values",
            ),
            (
                "robot_specifications->resolution 10\nglobal_map[0]: 1 2\n1\n1 1\n",
                ":4: CMU map: more than the 2 × 1 = 2 values",
            ),
            (
                "robot_specifications->resolution 10\nglobal_map[0]: 1 2\n1\n1.5\n",
                ":4: CMU map: cell x = 1, y = 0: expected a free probability",
            ),
            ("robot_specifications->resolution 10\nglobal_map[0]: 1 1\nnan\n", ":3: CMU map: cell x = 0, y = 0"),
            ("hello\n", ":1: CMU map: expected a 'robot_specifications->' line"),
            ("robot_specifications->resolution 10\n", "<input>: CMU map: no 'global_map[0]"),
            ("global_map[0]: 1 1\n1\n", "<input>: CMU map: no 'robot_specifications->resolution'"),
            (
                "robot_specifications->resolution 10\nglobal_map[0]: 0 5\n",
                ":2: CMU map: global_map[0]: sizes must be positive",
            ),
        ];
        for (text, expected) in cases {
            let err = parse_cmu_map(text.as_bytes()).unwrap_err().to_string();
            assert!(err.contains(expected), "{err:?} should contain {expected:?}");
        }
    }

    #[test]
    fn thresholds_are_validated() {
        let bad = CmuThresholds { occupied_thresh: 0.2, free_thresh: 0.3 };
        assert!(parse_cmu_map_with(SMALL.as_bytes(), &bad).unwrap_err().to_string().contains("free_thresh"));
        let bad = CmuThresholds { occupied_thresh: 1.5, free_thresh: 0.3 };
        assert!(parse_cmu_map_with(SMALL.as_bytes(), &bad).unwrap_err().to_string().contains("occupied_thresh"));
    }
}
