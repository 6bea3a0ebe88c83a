//! Ceiling mosaics (the article's §2.7 and Fig. 8): a grey image of the ceiling registered to the map, read into a
//! [`Grid<f32>`] of brightness in [0, 1] that the ceiling-camera model compares readings with.
//!
//! The registration is a YAML sidecar in the ROS map style, with exactly these keys (unknown keys are errors):
//!
//! ```yaml
//! image: museum_ceiling.png   # PNG or PGM, relative to this file's folder
//! resolution: 0.1             # metres per pixel
//! origin: [0.0, 0.0, 0.0]     # world pose of the lower-left corner of the bottom-left pixel
//! ```
//!
//! Brightness is the mean of the colour channels (alpha ignored) divided by the image's maximum sample value.
//! Image row 0 is the top, grid row 0 the bottom. Writing produces an 8-bit grey PNG (brightness × 255, rounded)
//! and the sidecar, each written atomically.

use crate::error::MapError;
use crate::io::{ReadLimits, read_file, read_text, write_atomic};
use crate::raster::{Raster, decode_image, encode_png_grey};
use crate::yaml::{Doc, UnknownFields, float_text, resolve_image, string_text};
use mcl_geometry::{Grid, GridGeometry, Pose2};
use std::path::{Path, PathBuf};

/// The fields of a mosaic sidecar, validated (positive finite resolution, finite origin).
#[derive(Clone, Debug, PartialEq)]
pub struct MosaicMeta {
    /// The image file, resolved against the YAML file's folder.
    pub image: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// World pose of the lower-left corner of the bottom-left pixel.
    pub origin: Pose2,
}

/// Parses a mosaic sidecar; `yaml_path` names the file in errors and anchors the relative image path.
pub fn parse_mosaic_yaml(text: &str, yaml_path: &Path) -> Result<MosaicMeta, MapError> {
    let doc = Doc::parse(text, yaml_path)?;
    doc.check_fields(&["image", "resolution", "origin"], "image, resolution, origin", UnknownFields::Error)?;
    let image = doc.string("image")?;
    let resolution = doc.resolution()?;
    let origin = doc.origin("origin")?;
    Ok(MosaicMeta { image: resolve_image(yaml_path, &image), resolution, origin })
}

/// The brightness grid of a decoded image placed by `meta` (rows flipped so that row 0 is the bottom).
pub fn mosaic_from_raster(raster: &Raster, meta: &MosaicMeta) -> Result<Grid<f32>, MapError> {
    let geometry = GridGeometry::new(raster.width(), raster.height(), meta.resolution, meta.origin)
        .map_err(|source| MapError::Grid { path: meta.image.clone(), error: source })?;
    let top_first = raster.brightness();
    let w = raster.width();
    let mut data = Vec::with_capacity(top_first.len());
    for row in (0..raster.height()).rev() {
        data.extend_from_slice(&top_first[row * w..(row + 1) * w]);
    }
    Grid::from_vec(geometry, data).map_err(|source| MapError::Grid { path: meta.image.clone(), error: source })
}

/// Loads a ceiling mosaic from its sidecar YAML file and the image it names.
pub fn load_mosaic(yaml_path: impl AsRef<Path>) -> Result<Grid<f32>, MapError> {
    let yaml_path = yaml_path.as_ref();
    let limits = ReadLimits::default();
    let meta = parse_mosaic_yaml(&read_text(yaml_path, "YAML", limits.text_bytes, "text_bytes")?, yaml_path)?;
    let raster = decode_image(&read_file(&meta.image)?).map_err(|e| e.in_file(&meta.image))?;
    mosaic_from_raster(&raster, &meta)
}

/// The two files of a mosaic, in memory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MosaicFiles {
    /// The sidecar YAML text.
    pub yaml: String,
    /// The image file name the YAML names.
    pub image_name: String,
    /// The 8-bit grey PNG.
    pub png: Vec<u8>,
}

/// The 8-bit grey levels of a brightness grid, rows from the top: round(255 · b). Non-finite or out-of-range
/// brightness is an error (never clamped silently).
pub fn mosaic_pixels(mosaic: &Grid<f32>) -> Result<Vec<u8>, MapError> {
    let (w, h) = (mosaic.width(), mosaic.height());
    let mut pixels = Vec::with_capacity(w * h);
    for iy in (0..h).rev() {
        for (ix, &b) in mosaic.data()[iy * w..(iy + 1) * w].iter().enumerate() {
            if !(0.0..=1.0).contains(&b) {
                return Err(MapError::Value {
                    path: Default::default(),
                    message: format!("brightness of cell ({ix}, {iy}) must be in [0, 1], got {b}"),
                });
            }
            pixels.push((b * 255.0).round() as u8);
        }
    }
    Ok(pixels)
}

/// Encodes a mosaic as a sidecar naming `image_name` and an 8-bit grey PNG, without touching files.
pub fn encode_mosaic(mosaic: &Grid<f32>, image_name: &str) -> Result<MosaicFiles, MapError> {
    let png = encode_png_grey(mosaic.width(), mosaic.height(), &mosaic_pixels(mosaic)?)?;
    let o = mosaic.geometry().origin();
    let yaml = format!(
        "image: {}\nresolution: {}\norigin: [{}, {}, {}]\n",
        string_text(image_name),
        float_text(mosaic.resolution()),
        float_text(o.x),
        float_text(o.y),
        float_text(o.theta)
    );
    Ok(MosaicFiles { yaml, image_name: image_name.to_owned(), png })
}

/// Writes a mosaic as `yaml_path` plus a PNG next to it named after it (`x.yaml` → `x.png`), image first.
pub fn save_mosaic(mosaic: &Grid<f32>, yaml_path: impl AsRef<Path>) -> Result<(), MapError> {
    let yaml_path = yaml_path.as_ref();
    let stem = yaml_path.file_stem().and_then(|s| s.to_str()).ok_or_else(|| MapError::Value {
        path: yaml_path.to_path_buf(),
        message: "cannot name the image after this file name".to_owned(),
    })?;
    let image_name = format!("{stem}.png");
    let files = encode_mosaic(mosaic, &image_name).map_err(|e| e.in_file(yaml_path))?;
    write_atomic(&resolve_image(yaml_path, &image_name), &files.png)?;
    write_atomic(yaml_path, files.yaml.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brightness_rows_are_flipped() {
        let raster = crate::raster::parse_pgm(b"P2 2 2 10 0 10 5 5").unwrap();
        let meta = MosaicMeta { image: PathBuf::new(), resolution: 0.1, origin: Pose2::IDENTITY };
        let g = mosaic_from_raster(&raster, &meta).unwrap();
        assert_eq!(g[(0, 1)], 0.0);
        assert_eq!(g[(1, 1)], 1.0);
        assert_eq!(g[(0, 0)], 0.5);
    }

    #[test]
    fn sidecar_fields_are_checked() {
        let p = Path::new("c.yaml");
        let ok = parse_mosaic_yaml("image: c.png\nresolution: 0.1\norigin: [1, 2, 0]\n", p).unwrap();
        assert_eq!(ok.origin, Pose2::new(1.0, 2.0, 0.0));
        let e = parse_mosaic_yaml("image: c.png\nresolution: 0.1\norigin: [1, 2, 0]\nnegate: 0\n", p).unwrap_err();
        assert!(e.to_string().starts_with("c.yaml:4: unknown field 'negate'"), "{e}");
        let e = parse_mosaic_yaml("image: c.png\nresolution: 0\norigin: [1, 2, 0]\n", p).unwrap_err();
        assert!(
            e.to_string().starts_with("c.yaml:2: field 'resolution': expected a positive number, got \"0\""),
            "{e}"
        );
    }

    #[test]
    fn out_of_range_brightness_is_not_written() {
        let geom = GridGeometry::new(2, 1, 0.1, Pose2::IDENTITY).unwrap();
        let g = Grid::from_vec(geom, vec![0.5, f32::NAN]).unwrap();
        assert!(encode_mosaic(&g, "x.png").unwrap_err().to_string().contains("cell (1, 0)"));
    }
}
