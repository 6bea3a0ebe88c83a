//! ROS map_server maps: a YAML sidecar and an image (PGM or PNG), read and written with the semantics of ROS 1
//! map_server (`map_server/src/main.cpp` and `image_loader.cpp`), the reference every ROS map file is made for.
//!
//! # The YAML file
//!
//! | key | meaning | required |
//! | --- | --- | --- |
//! | `image` | image file, relative to the YAML file's folder unless absolute | yes |
//! | `resolution` | metres per pixel, at least 10⁻⁴ (`mcl_geometry::grid::MIN_RESOLUTION`) | yes |
//! | `origin` | `[x, y, yaw]`: world pose of the lower-left pixel's lower-left corner (metres, radians; \|x\|, \|y\| ≤ 10⁸) | yes |
//! | `negate` | `0`/`1` (or `false`/`true`): whether white means occupied | yes |
//! | `occupied_thresh` | in [0, 1]: pixels with occupancy probability above it are occupied | yes |
//! | `free_thresh` | in [0, 1], at most `occupied_thresh`: pixels below it are free | yes |
//! | `mode` | `trinary` (default), `scale` or `raw` | no |
//!
//! Both ROS 1 map_server and nav2 require every key but `mode`, and so does this reader. **Unknown keys are errors**
//! by default (a misspelt `ocupied_thresh` would otherwise be ignored); [`RosLoadOptions::unknown_fields`] can turn
//! them into warnings, returned in [`RosMapMeta::warnings`], for files written by tools that add their own keys.
//!
//! # Pixels to cells (ROS 1 `image_loader.cpp`)
//!
//! For each pixel the mean `c` of its channels is taken on the 0–255 scale; in `trinary` mode the alpha channel is
//! *included* in that mean (a ROS quirk kept by nav2 "to preserve existing behavior"), in `scale` and `raw` modes it
//! is not. Grey + alpha images count as RGBA with three equal colour channels, as SDL_image loads them. With `negate`,
//! `c ← 255 − c`. Then:
//! - `raw`: the cell is `c` truncated to a byte (stored in ROS's `int8` message, so 128–255 read as negative);
//! - otherwise, with p = (255 − c) / 255: p > `occupied_thresh` → 100; p < `free_thresh` → 0; otherwise −1 in
//!   `trinary` mode or for a fully transparent pixel, and in `scale` mode 1 + 98 (p − free) / (occupied − free),
//!   truncated, i.e. 1–99.
//!
//! Image row 0 is the top; grid row 0 is the bottom, so rows are flipped. Samples of images with another `maxval`
//! than 255 (16-bit PNG, PGM with maxval ≠ 255) are put on the 0–255 scale exactly (v · 255 / maxval), as nav2
//! does; ROS 1 first reduces them to 8 bits. Palette PNGs are expanded to their colours (ROS 1 would read the palette
//! indices).
//!
//! The [`OccupancyGrid`] follows amcl's reading of the cells (`amcl_node.cpp`, `convertMap`): 0 is free, 100 is
//! occupied, anything else is unknown.
//!
//! # Writing
//!
//! [`save_ros_map`] writes a binary P5 PGM with ROS map_saver's values (0 occupied, 254 free, 205 unknown) and a YAML
//! file with map_saver's thresholds (`occupied_thresh: 0.65`, `free_thresh: 0.196`), both atomically. Those values
//! read back to the same grid: 254 gives p = 0.004 < 0.196, 205 gives p = 0.196078… (unknown), 0 gives p = 1.

use crate::error::MapError;
use crate::io::{ReadLimits, read_limited, read_text, write_atomic};
use crate::raster::{Raster, decode_image_with, encode_pgm};
use crate::yaml::{Doc, UnknownFields, float_text, resolve_image, string_text};
use mcl_geometry::{Grid, GridGeometry, Occupancy, OccupancyGrid, Pose2};
use std::path::{Path, PathBuf};

/// How map_server turns pixels into cell values (the YAML key `mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MapMode {
    /// Occupied (100), free (0) or unknown (−1) by the two thresholds.
    #[default]
    Trinary,
    /// Like trinary, but pixels between the thresholds get graded values 1–99, and transparent pixels are unknown.
    Scale,
    /// The pixel value itself (0–255, stored as ROS's `int8`).
    Raw,
}

impl MapMode {
    /// The name used in the YAML file.
    pub fn as_str(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// Options for reading a ROS map.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RosLoadOptions {
    /// What to do with YAML keys map_server does not define (default: error).
    pub unknown_fields: UnknownFields,
    /// Bounds on the YAML file's size, the image file's size and the image's pixels (checked from its header
    /// before it is decoded).
    pub limits: ReadLimits,
}

/// The contents of a ROS map YAML file, validated.
///
/// Invariants: `resolution` is positive and finite; `origin` is finite; `0 ≤ free_thresh ≤ occupied_thresh ≤ 1`.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMapMeta {
    /// The YAML file (as given; empty when parsed from memory without a name).
    pub yaml_path: PathBuf,
    /// The image file, resolved against the YAML file's folder.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// World pose of the lower-left corner of the bottom-left pixel; the yaw is wrapped into (−π, π].
    pub origin: Pose2,
    /// Whether white pixels mean occupied.
    pub negate: bool,
    /// Occupancy probability above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy probability below which a pixel is free.
    pub free_thresh: f64,
    /// Pixel interpretation.
    pub mode: MapMode,
    /// One message per unknown key, when [`RosLoadOptions::unknown_fields`] is `Warn`.
    pub warnings: Vec<String>,
}

/// A loaded ROS map.
#[derive(Clone, Debug, PartialEq)]
pub struct RosMap {
    /// Free / occupied / unknown cells (amcl's reading of `cells`: 0 free, 100 occupied, else unknown).
    pub grid: OccupancyGrid,
    /// The cell values map_server would publish in its `nav_msgs/OccupancyGrid` (−1 unknown, 0–100 occupancy in
    /// percent; raw bytes in `raw` mode), row 0 at the bottom.
    pub cells: Grid<i8>,
    /// The YAML fields.
    pub meta: RosMapMeta,
}

const KNOWN: &[&str] = &["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"];
const KNOWN_LIST: &str = "image, resolution, origin, negate, occupied_thresh, free_thresh, mode";

/// Parses the text of a ROS map YAML file; `yaml_path` names the file in errors and anchors the relative image
/// path. Unknown keys are errors.
pub fn parse_ros_yaml(text: &str, yaml_path: &Path) -> Result<RosMapMeta, MapError> {
    parse_ros_yaml_with(text, yaml_path, &RosLoadOptions::default())
}

/// [`parse_ros_yaml`] with options.
pub fn parse_ros_yaml_with(text: &str, yaml_path: &Path, options: &RosLoadOptions) -> Result<RosMapMeta, MapError> {
    let doc = Doc::parse(text, yaml_path)?;
    let warnings = doc.check_fields(KNOWN, KNOWN_LIST, options.unknown_fields)?;
    let image = doc.string("image")?;
    let resolution = doc.resolution()?;
    let origin = doc.origin("origin")?;
    let negate = doc.flag("negate")?;
    let unit = "a number between 0 and 1";
    let (occupied_thresh, _) = doc.number("occupied_thresh", unit, |v| (0.0..=1.0).contains(&v))?;
    let (free_thresh, free_line) = doc.number("free_thresh", unit, |v| (0.0..=1.0).contains(&v))?;
    if free_thresh > occupied_thresh {
        return Err(doc.error_at(
            "free_thresh",
            free_line,
            format!("must not exceed occupied_thresh ({occupied_thresh}), got {free_thresh}"),
        ));
    }
    let modes = [MapMode::Trinary, MapMode::Scale, MapMode::Raw];
    let mode = doc.optional_choice("mode", &modes.map(MapMode::as_str))?.map_or(MapMode::Trinary, |i| modes[i]);
    Ok(RosMapMeta {
        yaml_path: yaml_path.to_path_buf(),
        image: resolve_image(yaml_path, &image),
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
        warnings,
    })
}

/// The cell value map_server computes for one pixel (see the module documentation).
fn cell_value(px: &[u16], channels: u8, maxval: u16, meta: &RosMapMeta) -> i8 {
    let scale = 255.0 / maxval as f64;
    // Colour sum and count, and alpha, with grey + alpha seen as RGBA (g, g, g, a).
    let (colour_sum, n_colour, alpha) = match channels {
        1 => (px[0] as f64, 1.0, None),
        2 => (3.0 * px[0] as f64, 3.0, Some(px[1] as f64 * scale)),
        3 => (px[0] as f64 + px[1] as f64 + px[2] as f64, 3.0, None),
        _ => (px[0] as f64 + px[1] as f64 + px[2] as f64, 3.0, Some(px[3] as f64 * scale)),
    };
    let colour_sum = colour_sum * scale;
    let mut avg = match (meta.mode, alpha) {
        (MapMode::Trinary, Some(a)) => (colour_sum + a) / (n_colour + 1.0),
        _ => colour_sum / n_colour,
    };
    if meta.negate {
        avg = 255.0 - avg;
    }
    if meta.mode == MapMode::Raw {
        return (avg as u8) as i8;
    }
    let occ = (255.0 - avg) / 255.0;
    if occ > meta.occupied_thresh {
        100
    } else if occ < meta.free_thresh {
        0
    } else if meta.mode == MapMode::Trinary || alpha.is_some_and(|a| a < 1.0) {
        -1
    } else {
        let span = meta.occupied_thresh - meta.free_thresh;
        let ratio = if span > 0.0 { (occ - meta.free_thresh) / span } else { 0.0 };
        (1.0 + 98.0 * ratio) as u8 as i8
    }
}

/// amcl's reading of a map_server cell: 0 free, 100 occupied, anything else unknown.
pub fn occupancy_of_cell(value: i8) -> Occupancy {
    match value {
        0 => Occupancy::Free,
        100 => Occupancy::Occupied,
        _ => Occupancy::Unknown,
    }
}

/// Interprets a decoded image with the YAML fields, as map_server does (rows flipped so that row 0 is the bottom).
pub fn ros_map_from_raster(raster: &Raster, meta: RosMapMeta) -> Result<RosMap, MapError> {
    // The geometry comes from the YAML's resolution and origin with the image's size: errors name the YAML.
    let geometry = GridGeometry::new(raster.width(), raster.height(), meta.resolution, meta.origin)
        .map_err(|source| MapError::Grid { path: meta.yaml_path.clone(), error: source })?;
    let (w, h, c) = (raster.width(), raster.height(), raster.channels() as usize);
    let mut cells = Vec::with_capacity(w * h);
    for row in (0..h).rev() {
        let line = &raster.samples()[row * w * c..(row + 1) * w * c];
        cells.extend(line.chunks_exact(c).map(|px| cell_value(px, raster.channels(), raster.maxval(), &meta)));
    }
    let cells =
        Grid::from_vec(geometry, cells).map_err(|source| MapError::Grid { path: meta.image.clone(), error: source })?;
    let grid = cells.map(|&v| occupancy_of_cell(v));
    Ok(RosMap { grid, cells, meta })
}

/// Loads a ROS map from its YAML file and the image it names. Unknown YAML keys are errors.
pub fn load_ros_map(yaml_path: impl AsRef<Path>) -> Result<RosMap, MapError> {
    load_ros_map_with(yaml_path, &RosLoadOptions::default())
}

/// [`load_ros_map`] with options.
pub fn load_ros_map_with(yaml_path: impl AsRef<Path>, options: &RosLoadOptions) -> Result<RosMap, MapError> {
    let yaml_path = yaml_path.as_ref();
    let limits = &options.limits;
    let text = read_text(yaml_path, "YAML", limits.text_bytes, "text_bytes")?;
    let meta = parse_ros_yaml_with(&text, yaml_path, options)?;
    let bytes = read_limited(&meta.image, limits.input_bytes, "input_bytes")?;
    let raster = decode_image_with(&bytes, limits.image_pixels).map_err(|e| e.in_file(&meta.image))?;
    ros_map_from_raster(&raster, meta)
}

/// Options for writing a ROS map.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RosSaveOptions {
    /// Write negated pixels (255 occupied, 1 free, 50 unknown) with `negate: 1`; the map reads back the same.
    pub negate: bool,
    /// Image file name written into the YAML file and next to it; default: the YAML file's stem + `.pgm`.
    pub image_name: Option<String>,
}

/// The two files of a ROS map, in memory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RosMapFiles {
    /// The YAML text.
    pub yaml: String,
    /// The image file name the YAML names.
    pub image_name: String,
    /// The binary P5 PGM.
    pub pgm: Vec<u8>,
}

/// ROS map_saver's occupied threshold.
pub const SAVE_OCCUPIED_THRESH: f64 = 0.65;
/// ROS map_saver's free threshold.
pub const SAVE_FREE_THRESH: f64 = 0.196;

/// Encodes an occupancy grid as a ROS map (YAML text naming `image_name`, and a P5 PGM with 0 occupied, 254 free,
/// 205 unknown, negated when asked), without touching files.
pub fn encode_ros_map(grid: &OccupancyGrid, image_name: &str, negate: bool) -> Result<RosMapFiles, MapError> {
    let (w, h) = (grid.width(), grid.height());
    let mut pixels = Vec::with_capacity(w * h);
    for row in (0..h).rev() {
        pixels.extend(grid.data()[row * w..(row + 1) * w].iter().map(|c| {
            let v = match c {
                Occupancy::Occupied => 0u8,
                Occupancy::Free => 254,
                Occupancy::Unknown => 205,
            };
            if negate { 255 - v } else { v }
        }));
    }
    let pgm = encode_pgm(w, h, &pixels)?;
    let o = grid.geometry().origin();
    let yaml = format!(
        "image: {}\nmode: trinary\nresolution: {}\norigin: [{}, {}, {}]\nnegate: {}\noccupied_thresh: {}\nfree_thresh: {}\n",
        string_text(image_name),
        float_text(grid.resolution()),
        float_text(o.x),
        float_text(o.y),
        float_text(o.theta),
        u8::from(negate),
        float_text(SAVE_OCCUPIED_THRESH),
        float_text(SAVE_FREE_THRESH),
    );
    Ok(RosMapFiles { yaml, image_name: image_name.to_owned(), pgm })
}

/// Writes an occupancy grid as `yaml_path` plus a PGM next to it (named after the YAML file: `x.yaml` → `x.pgm`),
/// each atomically, the image first so the YAML never names a missing image.
pub fn save_ros_map(grid: &OccupancyGrid, yaml_path: impl AsRef<Path>) -> Result<(), MapError> {
    save_ros_map_with(grid, yaml_path, &RosSaveOptions::default())
}

/// [`save_ros_map`] with options.
pub fn save_ros_map_with(
    grid: &OccupancyGrid,
    yaml_path: impl AsRef<Path>,
    options: &RosSaveOptions,
) -> Result<(), MapError> {
    let yaml_path = yaml_path.as_ref();
    let image_name = match &options.image_name {
        Some(name) => name.clone(),
        None => {
            let stem = yaml_path.file_stem().and_then(|s| s.to_str()).ok_or_else(|| MapError::Value {
                path: yaml_path.to_path_buf(),
                message: "cannot name the image after this file name; set RosSaveOptions::image_name".to_owned(),
            })?;
            format!("{stem}.pgm")
        }
    };
    let files = encode_ros_map(grid, &image_name, options.negate).map_err(|e| e.in_file(yaml_path))?;
    write_atomic(&resolve_image(yaml_path, &image_name), &files.pgm)?;
    write_atomic(yaml_path, files.yaml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(mode: MapMode, negate: bool) -> RosMapMeta {
        RosMapMeta {
            yaml_path: PathBuf::new(),
            image: PathBuf::new(),
            resolution: 0.05,
            origin: Pose2::IDENTITY,
            negate,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode,
            warnings: vec![],
        }
    }

    fn cell(px: &[u16], mode: MapMode, negate: bool) -> i8 {
        cell_value(px, px.len() as u8, 255, &meta(mode, negate))
    }

    #[test]
    fn trinary_cells_follow_map_server() {
        // p = (255 - v) / 255: 0 → 1.0, 254 → 0.0039, 205 → 0.196078, 89 → 0.651 (just occupied), 90 → 0.647.
        let check = |v: u16, expected: i8| assert_eq!(cell(&[v], MapMode::Trinary, false), expected, "pixel {v}");
        check(0, 100);
        check(89, 100);
        check(90, -1);
        check(205, -1);
        check(206, 0);
        check(254, 0);
        check(255, 0);
        assert_eq!(cell(&[0], MapMode::Trinary, true), 0);
        assert_eq!(cell(&[255], MapMode::Trinary, true), 100);
    }

    #[test]
    fn scale_and_raw_cells_follow_map_server() {
        // v = 150: p = 105/255 = 0.41176, ratio = (0.41176 - 0.196) / 0.454 = 0.47525, 1 + 98 ratio = 47.57 → 47.
        assert_eq!(cell(&[150], MapMode::Scale, false), 47);
        assert_eq!(cell(&[150], MapMode::Raw, false), -106); // 150 as int8
        assert_eq!(cell(&[100], MapMode::Raw, false), 100);
        assert_eq!(cell(&[100], MapMode::Raw, true), -101); // 155 as int8
        // Transparent pixels are unknown in scale mode only when between the thresholds.
        assert_eq!(cell(&[150, 150, 150, 0], MapMode::Scale, false), -1);
        assert_eq!(cell(&[150, 150, 150, 255], MapMode::Scale, false), 47);
        assert_eq!(cell(&[0, 0, 0, 0], MapMode::Scale, false), 100);
    }

    #[test]
    fn alpha_is_averaged_in_trinary_mode() {
        // RGBA (254, 254, 254, 0): trinary mean 190.5, p = 0.2529 → unknown; scale ignores alpha: mean 254 → free.
        assert_eq!(cell(&[254, 254, 254, 0], MapMode::Trinary, false), -1);
        assert_eq!(cell(&[254, 254, 254, 0], MapMode::Scale, false), 0);
        // Grey + alpha is RGBA with equal colours.
        assert_eq!(cell(&[254, 0], MapMode::Trinary, false), -1);
        assert_eq!(cell(&[254, 255], MapMode::Trinary, false), 0);
        // RGB is averaged: (0 + 255 + 255) / 3 = 170, p = 0.333 → unknown.
        assert_eq!(cell(&[0, 255, 255], MapMode::Trinary, false), -1);
    }

    #[test]
    fn sixteen_bit_samples_are_rescaled() {
        let m = meta(MapMode::Trinary, false);
        assert_eq!(cell_value(&[0], 1, 65535, &m), 100);
        assert_eq!(cell_value(&[65535], 1, 65535, &m), 0);
        assert_eq!(cell_value(&[205 * 257], 1, 65535, &m), -1);
    }
}
