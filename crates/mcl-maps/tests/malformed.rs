//! Malformed map files give errors that name the file, the line and the field; odd but valid images are read as
//! ROS map_server reads them.

use mcl_geometry::Occupancy;
use mcl_maps::{
    MapError, MapMode, RosLoadOptions, UnknownFields, load_ros_map, load_ros_map_with, parse_ascii_map,
    require_free_space,
};
use std::path::Path;
use tempfile::TempDir;

/// A fresh empty folder, removed when dropped (also when the test fails).
fn scratch_dir() -> TempDir {
    tempfile::Builder::new().prefix("mcl-maps-bad-").tempdir().unwrap()
}

const GOOD_YAML: &str =
    "image: m.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
const GOOD_PGM: &[u8] = b"P5\n2 2\n255\n\x00\xfe\xcd\xfe";

/// Writes `m.yaml` and `m.pgm` into a fresh folder and loads the map.
fn load(yaml: &str, pgm: &[u8]) -> (Result<mcl_maps::RosMap, MapError>, TempDir) {
    let dir = scratch_dir();
    std::fs::write(dir.path().join("m.yaml"), yaml).unwrap();
    std::fs::write(dir.path().join("m.pgm"), pgm).unwrap();
    (load_ros_map(dir.path().join("m.yaml")), dir)
}

/// Loads a broken map and checks that the message is `<file>:<expected>`.
fn check(yaml: &str, pgm: &[u8], file: &str, expected: &str) {
    let (result, dir) = load(yaml, pgm);
    let err = result.err().unwrap_or_else(|| panic!("{yaml:?} loaded"));
    let text = err.to_string();
    let prefix = format!("{}", dir.path().join(file).display());
    assert!(text.starts_with(&prefix), "{text:?} should start with {prefix:?}");
    assert!(text[prefix.len()..].starts_with(expected), "{text:?} should continue with {expected:?}");
    dir.close().unwrap();
}

fn with(line: &str, replacement: &str) -> String {
    let key = line.split(':').next().unwrap();
    GOOD_YAML
        .lines()
        .map(|l| if l.starts_with(key) { replacement.to_owned() } else { l.to_owned() })
        .filter(|l| !l.is_empty())
        .map(|l| l + "\n")
        .collect()
}

#[test]
fn the_good_map_loads() {
    let (map, dir) = load(GOOD_YAML, GOOD_PGM);
    let map = map.unwrap();
    // Image row 0 (0, 254) is the top row: grid row 1.
    assert_eq!(map.grid[(0, 1)], Occupancy::Occupied);
    assert_eq!(map.grid[(1, 1)], Occupancy::Free);
    assert_eq!(map.grid[(0, 0)], Occupancy::Unknown);
    assert_eq!(map.grid[(1, 0)], Occupancy::Free);
    dir.close().unwrap();
}

#[test]
fn bad_fields_name_file_line_and_field() {
    let cases: &[(String, &str)] = &[
        (with("resolution", "resolution: -0.05"), ":2: field 'resolution': expected a positive number, got \"-0.05\""),
        (with("resolution", "resolution: abc"), ":2: field 'resolution': expected a positive number, got \"abc\""),
        (with("resolution", "resolution:"), ":2: field 'resolution': expected a positive number, got nothing"),
        (with("resolution", "resolution: [1]"), ":2: field 'resolution': expected a positive number, got a sequence"),
        (with("resolution", ""), ": field 'resolution': missing (it is required)"),
        (
            with("resolution", "resolution: 1e-9"),
            ":2: field 'resolution': 1e-9 m per cell is finer than the 1e-4 m the sensor models can resolve",
        ),
        (
            with("origin", "origin: [1e308, 0.0, 0.0]"),
            ":3: field 'origin[0]': expected a number within ±1e8 for x (metres), got \"1e308\"",
        ),
        (
            with("origin", "origin: [0.0, a, 0.0]"),
            ":3: field 'origin[1]': expected a finite number for y (metres), got \"a\"",
        ),
        (
            with("origin", "origin: [0.0, 0.0]"),
            ":3: field 'origin': expected a sequence of three numbers [x, y, yaw], got 2 elements",
        ),
        (with("origin", "origin: 0.0"), ":3: field 'origin': expected a sequence of three numbers"),
        (with("negate", "negate: 2"), ":4: field 'negate': expected 0, 1, false or true, got \"2\""),
        (
            with("occupied_thresh", "occupied_thresh: 1.5"),
            ":5: field 'occupied_thresh': expected a number between 0 and 1, got \"1.5\"",
        ),
        (
            with("free_thresh", "free_thresh: -0.1"),
            ":6: field 'free_thresh': expected a number between 0 and 1, got \"-0.1\"",
        ),
        (
            with("free_thresh", "free_thresh: 0.7"),
            ":6: field 'free_thresh': must not exceed occupied_thresh (0.65), got 0.7",
        ),
        (GOOD_YAML.to_owned() + "mode: binary\n", ":7: field 'mode': expected trinary, scale or raw, got \"binary\""),
        (GOOD_YAML.to_owned() + "ocupied_thresh: 0.6\n", ":7: unknown field 'ocupied_thresh' (known fields: image"),
        (with("image", "image: \"\""), ":1: field 'image': expected a non-empty file name, got \"\""),
        (with("image", ""), ": field 'image': missing"),
        (GOOD_YAML.replace("origin: [0.0, 0.0, 0.0]", "origin: [0.0, 0.0, 0.0"), ":4:"),
        (String::new(), ": field 'image': missing"),
        ("just a string\n".to_owned(), ":1:1: YAML:"),
    ];
    for (yaml, expected) in cases {
        check(yaml, GOOD_PGM, "m.yaml", expected);
    }
}

#[test]
fn bad_images_name_the_image_file() {
    check(GOOD_YAML, b"P5\n2 2\n255\n\x00\xfe", "m.pgm", ":3: PGM: truncated pixel data");
    // The header says 3 × 3 but there are 4 pixels: a size mismatch is a truncation.
    check(
        GOOD_YAML,
        b"P5\n3 3\n255\n\x00\xfe\xcd\xfe",
        "m.pgm",
        ":3: PGM: truncated pixel data: the header promises 9",
    );
    check(GOOD_YAML, b"P2\n2 2\n255\n0 254\n205\n", "m.pgm", ":5: PGM: file ends after 3 of 4 samples");
    check(GOOD_YAML, b"P7\nWIDTH 2\nHEIGHT 2\n", "m.pgm", ":1: PGM: P7 (PAM) images are not supported");
    check(GOOD_YAML, b"", "m.pgm", ": not a PGM/PPM or PNG image");
    check(GOOD_YAML, b"\x89PNG\r\n\x1a\n\x00\x00", "m.pgm", ": PNG:");
    check(GOOD_YAML, b"P5\n0 2\n255\n", "m.pgm", ":2: PGM: width must be at least 1");
}

#[test]
fn a_missing_image_names_the_resolved_path() {
    let dir = scratch_dir();
    std::fs::write(dir.path().join("m.yaml"), with("image", "image: nothing.pgm")).unwrap();
    let err = load_ros_map(dir.path().join("m.yaml")).unwrap_err();
    assert!(matches!(err, MapError::Io { .. }));
    assert!(
        err.to_string().starts_with(&format!("{}: cannot read", dir.path().join("nothing.pgm").display())),
        "{err}"
    );
    let err = load_ros_map(dir.path().join("absent.yaml")).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!("{}: cannot read", dir.path().join("absent.yaml").display())),
        "{err}"
    );
    dir.close().unwrap();
}

#[test]
fn non_utf8_yaml_is_an_error_with_a_line() {
    let (result, dir) = load("image: m.pgm\nresolution: \u{0}\n", GOOD_PGM);
    assert!(result.is_err());
    std::fs::write(dir.path().join("m.yaml"), b"image: m.pgm\n\xff\xfe\n").unwrap();
    let err = load_ros_map(dir.path().join("m.yaml")).unwrap_err().to_string();
    assert!(err.contains("m.yaml:2: YAML: not valid UTF-8"), "{err}");
    dir.close().unwrap();
}

#[test]
fn unknown_fields_can_be_warnings() {
    let dir = scratch_dir();
    std::fs::write(dir.path().join("m.yaml"), GOOD_YAML.to_owned() + "map_name: lab\n").unwrap();
    std::fs::write(dir.path().join("m.pgm"), GOOD_PGM).unwrap();
    let options = RosLoadOptions { unknown_fields: UnknownFields::Warn, ..RosLoadOptions::default() };
    let map = load_ros_map_with(dir.path().join("m.yaml"), &options).unwrap();
    assert_eq!(map.meta.warnings.len(), 1);
    assert!(map.meta.warnings[0].contains("m.yaml:7: unknown field 'map_name'"), "{:?}", map.meta.warnings);
    assert!(load_ros_map(dir.path().join("m.yaml")).is_err());
    dir.close().unwrap();
}

#[test]
fn yaml_variants_that_ros_accepts() {
    // Booleans for negate (nav2), quoted numbers (yaml-cpp), integers, a flow-free origin, an absolute image path.
    let dir = scratch_dir();
    std::fs::write(dir.path().join("m.pgm"), GOOD_PGM).unwrap();
    let yaml = format!(
        "image: {}\nresolution: \"0.5\"\norigin:\n  - 1\n  - -2\n  - 3.5\nnegate: true\noccupied_thresh: 1\n\
         free_thresh: 0\nmode: scale\n",
        dir.path().join("m.pgm").display()
    );
    std::fs::write(dir.path().join("sub.yaml"), yaml).unwrap();
    let map = load_ros_map(dir.path().join("sub.yaml")).unwrap();
    assert_eq!(map.meta.resolution, 0.5);
    assert_eq!(map.meta.origin, mcl_geometry::Pose2::new(1.0, -2.0, 3.5));
    assert!(map.meta.negate);
    assert_eq!(map.meta.mode, MapMode::Scale);
    // negate: pixel 0 → c = 255 → p = 0, not below free_thresh 0 → graded 1 + 98·0 = 1; 254 → p = 254/255 → 98.
    assert_eq!(map.cells[(0, 1)], 1);
    assert_eq!(map.cells[(1, 1)], 98);
    dir.close().unwrap();
}

/// Writes a PNG with the `image` crate and loads it through a YAML file with the given mode.
fn load_png(img: image::DynamicImage, mode: &str) -> mcl_maps::RosMap {
    let dir = scratch_dir();
    img.save_with_format(dir.path().join("m.png"), image::ImageFormat::Png).unwrap();
    let yaml = GOOD_YAML.replace("m.pgm", "m.png") + &format!("mode: {mode}\n");
    std::fs::write(dir.path().join("m.yaml"), yaml).unwrap();
    let map = load_ros_map(dir.path().join("m.yaml")).unwrap();
    dir.close().unwrap();
    map
}

#[test]
fn png_colour_types_are_read_as_map_server_reads_them() {
    use image::{DynamicImage, GrayAlphaImage, GrayImage, LumaA, Rgb, RgbImage, Rgba, RgbaImage};
    let grey = GrayImage::from_raw(3, 1, vec![0, 205, 254]).unwrap();
    let map = load_png(DynamicImage::ImageLuma8(grey), "trinary");
    assert_eq!(map.cells.data(), &[100, -1, 0]);
    // RGB is averaged: (0, 254, 254) → 169.3 → p = 0.336 → unknown; (254, 254, 250) → free.
    let rgb = RgbImage::from_fn(2, 1, |x, _| if x == 0 { Rgb([0, 254, 254]) } else { Rgb([254, 254, 250]) });
    assert_eq!(load_png(DynamicImage::ImageRgb8(rgb), "trinary").cells.data(), &[-1, 0]);
    // Trinary mode averages alpha in: opaque white is free, transparent white is unknown.
    let rgba = RgbaImage::from_fn(2, 1, |x, _| Rgba([254, 254, 254, if x == 0 { 255 } else { 0 }]));
    let img = DynamicImage::ImageRgba8(rgba);
    assert_eq!(load_png(img.clone(), "trinary").cells.data(), &[0, -1]);
    // Scale mode ignores alpha in the mean: both are free.
    assert_eq!(load_png(img, "scale").cells.data(), &[0, 0]);
    // Grey + alpha counts as RGBA (g, g, g, a); a transparent mid grey is unknown in scale mode, opaque it is graded.
    let ga = GrayAlphaImage::from_fn(2, 1, |x, _| LumaA([150, if x == 0 { 0 } else { 255 }]));
    assert_eq!(load_png(DynamicImage::ImageLumaA8(ga), "scale").cells.data(), &[-1, 47]);
    // 16-bit grey is rescaled to 0–255.
    let g16 = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(2, 1, vec![0u16, 65535]).unwrap();
    let map = load_png(DynamicImage::ImageLuma16(g16), "raw");
    assert_eq!(map.cells.data(), &[0, -1]); // raw 255 is -1 as ROS's int8
    assert_eq!(map.grid.data(), &[Occupancy::Free, Occupancy::Unknown]);
}

#[test]
fn sixteen_bit_plain_pgm_loads() {
    let (map, dir) = load(GOOD_YAML, b"P2\n# 16-bit\n2 1\n65535\n0 65535\n");
    assert_eq!(map.unwrap().grid.data(), &[Occupancy::Occupied, Occupancy::Free]);
    dir.close().unwrap();
}

#[test]
fn a_map_without_free_space_cannot_localise() {
    let grid = parse_ascii_map("###\n#?#\n###\n").unwrap();
    let err = require_free_space(&grid).unwrap_err().in_file(Path::new("maps/walls.yaml"));
    assert_eq!(err.to_string(), "maps/walls.yaml: the map has no free cell (3 × 3 cells, 8 occupied, 1 unknown)");
    assert!(require_free_space(&parse_ascii_map("#.#\n").unwrap()).is_ok());
}
