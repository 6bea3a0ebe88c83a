//! Stable fuzzing of the map readers inside `cargo test` (the `map_yaml`, `image` and `cmu_map` targets of `fuzz/`
//! need a nightly toolchain): structure-aware mutations of the repository's map YAML files, PGM and PNG images (PNG
//! chunks mutated with their CRC recomputed, and the image data re-compressed after mutation so that the decoder's
//! scanline code is reached) and CMU maps (plain and gzip). Each case must be refused with an error or accepted
//! with the readers' invariants, never a panic. See `fuzz/stable.rs` for the generic mutations and the environment
//! variables (`MCL_FUZZ_CASES`, `MCL_FUZZ_SEED`, `MCL_FUZZ_REPLAY`).

#[path = "../../../fuzz/stable.rs"]
mod stable;

use flate2::Compression;
use flate2::write::{GzEncoder, ZlibEncoder};
use mcl_geometry::grid::{MAX_COORDINATE, MIN_RESOLUTION};
use mcl_maps::cmu::UNKNOWN_PROBABILITY;
use mcl_maps::{
    RosLoadOptions, UnknownFields, decode_image, parse_cmu_map, parse_mosaic_yaml, parse_ros_yaml, parse_ros_yaml_with,
    require_free_space, ros_map_from_raster,
};
use stable::{Rng, Verdict, bad_files, fixture, mutate};
use std::io::{Cursor, Read, Write};
use std::path::Path;

/// Cases per reader in `cargo test`.
const CASES: usize = 20_000;

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::fast());
    e.write_all(data).expect("writing to memory");
    e.finish().expect("writing to memory")
}

#[test]
fn map_yaml_is_refused_or_validated() {
    let mut seeds = bad_files("map-", ".yaml");
    seeds.extend(bad_files("good", ".yaml"));
    for f in [
        "fixtures/maps/csail.yaml",
        "fixtures/maps/intel-corrected.yaml",
        "maps/office.yaml",
        "maps/museum_ceiling.yaml",
    ] {
        seeds.push(fixture(f));
    }
    let path = Path::new("fuzz/map.yaml");
    stable::run("map_yaml", &seeds, CASES, mutate, |data| {
        let Ok(text) = std::str::from_utf8(data) else { return Verdict::Refused };
        let mut verdict = Verdict::Refused;
        for unknown_fields in [UnknownFields::Error, UnknownFields::Warn] {
            if let Ok(meta) = parse_ros_yaml_with(text, path, &RosLoadOptions { unknown_fields, ..Default::default() })
            {
                assert!(meta.resolution >= MIN_RESOLUTION && meta.resolution.is_finite(), "{meta:?}");
                let o = meta.origin;
                assert!(o.is_finite() && o.x.abs() <= MAX_COORDINATE && o.y.abs() <= MAX_COORDINATE, "{meta:?}");
                assert!(
                    0.0 <= meta.free_thresh && meta.free_thresh <= meta.occupied_thresh && meta.occupied_thresh <= 1.0,
                    "{meta:?}"
                );
                verdict = Verdict::Accepted;
            }
        }
        if let Ok(meta) = parse_mosaic_yaml(text, path) {
            assert!(meta.resolution >= MIN_RESOLUTION && meta.resolution.is_finite(), "{meta:?}");
            assert!(meta.origin.is_finite(), "{meta:?}");
            verdict = Verdict::Accepted;
        }
        verdict
    });
}

/// The chunks of a PNG file: the offset of each chunk's length field and its data length.
fn png_chunks(data: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    if !data.starts_with(b"\x89PNG\r\n\x1a\n") {
        return out;
    }
    let mut at = 8;
    while at + 12 <= data.len() {
        let len = u32::from_be_bytes(data[at..at + 4].try_into().expect("four bytes")) as usize;
        if at + 12 + len > data.len() {
            break;
        }
        out.push((at, len));
        at += 12 + len;
    }
    out
}

/// Rewrites the CRC of the chunk at `at` of `len` data bytes.
fn fix_crc(data: &mut [u8], at: usize, len: usize) {
    let mut crc = flate2::Crc::new();
    crc.update(&data[at + 4..at + 8 + len]);
    data[at + 8 + len..at + 12 + len].copy_from_slice(&crc.sum().to_be_bytes());
}

fn chunk(kind: &[u8; 4], body: &[u8]) -> Vec<u8> {
    let mut out = (body.len() as u32).to_be_bytes().to_vec();
    out.extend_from_slice(kind);
    out.extend_from_slice(body);
    let mut crc = flate2::Crc::new();
    crc.update(&out[4..]);
    out.extend_from_slice(&crc.sum().to_be_bytes());
    out
}

/// A PNG-aware mutation that keeps every CRC valid (so the decoder goes past its checks): an IHDR field set to a
/// hostile value, bytes of a chunk changed, a chunk removed, duplicated or taken from another seed, or the image
/// data decompressed, mutated (filter bytes, scanlines, length) and compressed again. `None` for a file that is not
/// a PNG with chunks.
fn mutate_png(rng: &mut Rng, data: &[u8], donors: &[Vec<u8>]) -> Option<Vec<u8>> {
    let chunks = png_chunks(data);
    if chunks.is_empty() {
        return None;
    }
    let mut out = data.to_vec();
    let (at, len) = *rng.pick(&chunks);
    match rng.below(6) {
        0 if &out[at + 4..at + 8] == b"IHDR" && len == 13 => {
            let body = at + 8;
            match rng.below(4) {
                0 | 1 => {
                    let v: u32 = *rng.pick(&[0, 1, 2, 3, 255, 65535, 65536, 20000, 0x7fff_ffff, 0x8000_0000, u32::MAX]);
                    let field = body + 4 * rng.below(2);
                    out[field..field + 4].copy_from_slice(&v.to_be_bytes());
                }
                2 => out[body + 8] = *rng.pick(&[0, 1, 2, 3, 4, 5, 8, 16, 32, 255]),
                _ => out[body + 9 + rng.below(4)] = *rng.pick(&[0, 1, 2, 3, 4, 5, 6, 7, 255]),
            }
            fix_crc(&mut out, at, len);
        }
        1 if len > 0 => {
            for _ in 0..1 + rng.below(4) {
                let i = at + 8 + rng.below(len);
                out[i] = rng.next_u64() as u8;
            }
            fix_crc(&mut out, at, len);
        }
        2 => {
            out.drain(at..at + 12 + len);
        }
        3 => {
            let copy = out[at..at + 12 + len].to_vec();
            out.splice(at..at, copy);
        }
        4 => {
            let donor = rng.pick(donors);
            let theirs = png_chunks(donor);
            if theirs.is_empty() {
                return None;
            }
            let (dat, dlen) = *rng.pick(&theirs);
            out.splice(at..at, donor[dat..dat + 12 + dlen].iter().copied());
        }
        _ => {
            // All IDAT chunks, decompressed, mutated and compressed again into one IDAT at the first one's place.
            let idat: Vec<(usize, usize)> =
                chunks.iter().copied().filter(|&(a, _)| &data[a + 4..a + 8] == b"IDAT").collect();
            let first = idat.first()?.0;
            let compressed: Vec<u8> = idat.iter().flat_map(|&(a, l)| data[a + 8..a + 8 + l].iter().copied()).collect();
            let mut raw = Vec::new();
            flate2::read::ZlibDecoder::new(&compressed[..]).read_to_end(&mut raw).ok()?;
            let raw = mutate(rng, &raw, &[raw.clone()]);
            let mut z = ZlibEncoder::new(Vec::new(), Compression::fast());
            z.write_all(&raw).expect("writing to memory");
            let new = chunk(b"IDAT", &z.finish().expect("writing to memory"));
            let end = idat.last().map(|&(a, l)| a + 12 + l).expect("an IDAT chunk");
            let mut rebuilt = data[..first].to_vec();
            rebuilt.extend_from_slice(&new);
            // Chunks between IDATs are dropped with them; what follows the last one is kept.
            rebuilt.extend_from_slice(&data[end..]);
            out = rebuilt;
        }
    }
    Some(out)
}

/// Seeds for the image readers: the images of `fixtures/bad/`, and `good.pgm` written again as plain PGM, binary
/// and plain PPM, and as PNG in every colour type the image library writes (grey, grey + alpha, RGB, RGBA, 8 and
/// 16 bits), so that each decoding path starts from a valid file.
fn image_seeds() -> Vec<Vec<u8>> {
    let mut seeds = bad_files("", ".pgm");
    seeds.extend(bad_files("", ".png"));
    let good = decode_image(&fixture("fixtures/bad/good.pgm")).expect("good.pgm decodes");
    let (w, h) = (good.width(), good.height());
    let grey: Vec<u8> = good.samples().iter().map(|&s| s as u8).collect();
    let plain = |magic: &str, per_pixel: usize| {
        let mut s = format!("{magic}\n# written by the fuzz test\n{w} {h}\n255\n");
        for row in grey.chunks(w) {
            let line: Vec<String> = row.iter().flat_map(|v| std::iter::repeat_n(v.to_string(), per_pixel)).collect();
            s.push_str(&line.join(" "));
            s.push('\n');
        }
        s.into_bytes()
    };
    seeds.push(plain("P2", 1));
    seeds.push(plain("P3", 3));
    let mut ppm = format!("P6\n{w} {h}\n255\n").into_bytes();
    ppm.extend(grey.iter().flat_map(|&v| [v, v, v]));
    seeds.push(ppm);
    let img = image::DynamicImage::ImageLuma8(
        image::GrayImage::from_raw(w as u32, h as u32, grey.clone()).expect("the size of good.pgm"),
    );
    let variants = [
        img.clone(),
        image::DynamicImage::ImageLumaA8(img.to_luma_alpha8()),
        image::DynamicImage::ImageRgb8(img.to_rgb8()),
        image::DynamicImage::ImageRgba8(img.to_rgba8()),
        image::DynamicImage::ImageLuma16(img.to_luma16()),
        image::DynamicImage::ImageRgba16(img.to_rgba16()),
    ];
    for v in variants {
        let mut png = Cursor::new(Vec::new());
        v.write_to(&mut png, image::ImageFormat::Png).expect("PNG encoding in memory");
        seeds.push(png.into_inner());
    }
    seeds
}

#[test]
fn images_are_refused_or_become_occupancy_grids() {
    let metas: Vec<_> = ["trinary", "scale", "raw"]
        .iter()
        .map(|mode| {
            let yaml = format!(
                "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n\
                 free_thresh: 0.196\nmode: {mode}\n"
            );
            parse_ros_yaml(&yaml, Path::new("fuzz/map.yaml")).expect("the fixed YAML is valid")
        })
        .collect();
    let mutator = |rng: &mut Rng, seed: &[u8], donors: &[Vec<u8>]| {
        if rng.one_in(3)
            && let Some(png) = mutate_png(rng, seed, donors)
        {
            return png;
        }
        mutate(rng, seed, donors)
    };
    stable::run("image", &image_seeds(), CASES, mutator, |data| {
        let Ok(raster) = decode_image(data) else { return Verdict::Refused };
        assert_eq!(raster.samples().len(), raster.width() * raster.height() * raster.channels() as usize);
        assert!(raster.samples().iter().all(|&s| s <= raster.maxval()), "a sample above maxval {}", raster.maxval());
        let _ = raster.brightness();
        for meta in &metas {
            if let Ok(map) = ros_map_from_raster(&raster, meta.clone()) {
                assert_eq!((map.grid.width(), map.grid.height()), (raster.width(), raster.height()));
                let _ = require_free_space(&map.grid);
            }
        }
        Verdict::Accepted
    });
}

#[test]
fn cmu_maps_are_refused_or_hold_probabilities() {
    let mut seeds = bad_files("cmu-", ".dat");
    seeds.extend(bad_files("cmu-", ".dat.gz"));
    // A small valid map in the layout of wean.dat (its header, a 5 × 6 grid with free, occupied and unknown cells).
    let valid = b"robot_specifications->global_mapsize_x                 50\n\
robot_specifications->global_mapsize_y                 60\n\
robot_specifications->resolution                       10\n\
robot_specifications->autoshifted_x                    0\n\
robot_specifications->autoshifted_y                    0\n\
\n\
global_map[0]: 5 6\n\
-1.000 0.000 0.000 0.000 0.000 -1.000\n\
0.000 1.000 1.000 0.950 1.000 0.000\n\
0.000 1.000 0.200 0.000 1.000 0.000\n\
0.000 0.999 1.000 1.000 1.000 0.000\n\
-1.000 0.000 0.000 0.000 0.000 -1.000\n"
        .to_vec();
    seeds.push(gzip(&valid));
    seeds.push(valid);
    let mutator = |rng: &mut Rng, seed: &[u8], donors: &[Vec<u8>]| {
        let text = mutate(rng, seed, donors);
        if rng.one_in(8) { gzip(&text) } else { text }
    };
    stable::run("cmu_map", &seeds, CASES, mutator, |data| {
        let Ok(map) = parse_cmu_map(data) else { return Verdict::Refused };
        assert!(map.meta.resolution_cm > 0.0 && map.meta.resolution_cm.is_finite(), "{:?}", map.meta);
        assert!(
            map.occupancy.data().iter().all(|&p| p == UNKNOWN_PROBABILITY || (0.0..=1.0).contains(&p)),
            "an occupancy value that is neither a probability nor the unknown marker"
        );
        assert_eq!((map.grid.width(), map.grid.height()), (map.occupancy.width(), map.occupancy.height()));
        let _ = require_free_space(&map.grid);
        Verdict::Accepted
    });
}
