//! Raster images as the map readers see them: a hand-written Netpbm reader (PGM `P2`/`P5` and PPM `P3`/`P6`, 8 and
//! 16 bits per sample) whose errors name the line, a PNG reader built on the `image` crate (grey, grey + alpha,
//! RGB, RGBA, 8 or 16 bits), and the two writers the crate needs (binary `P5` PGM and 8-bit grey PNG).
//!
//! Rows are stored as in the file, **top row first**; the map readers flip them so that grid row 0 is the bottom
//! (ROS map_server does the same, see `image_loader.cpp`).
//!
//! The format is recognised from the first bytes, never from the file name: PNG by its 8-byte signature, Netpbm by
//! `P` and a digit.

use crate::error::{MapError, format_error, image_error};
use crate::io::ReadLimits;

/// A decoded image: `height` rows of `width` pixels of `channels` samples each, every sample in `0..=maxval`.
///
/// Invariant: `samples.len() == width * height * channels`, `width, height ≥ 1`, `channels ∈ 1..=4` (1 grey,
/// 2 grey + alpha, 3 RGB, 4 RGBA), `maxval ≥ 1` and no sample exceeds `maxval`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Raster {
    width: usize,
    height: usize,
    channels: u8,
    maxval: u16,
    samples: Vec<u16>,
}

impl Raster {
    /// A raster from its parts, rows top first; checks the invariant.
    pub fn new(width: usize, height: usize, channels: u8, maxval: u16, samples: Vec<u16>) -> Result<Self, MapError> {
        if width == 0 || height == 0 {
            return Err(image_error(None, format!("image has no pixels ({width} × {height})")));
        }
        if !(1..=4).contains(&channels) {
            return Err(image_error(None, format!("images have 1 to 4 channels, got {channels}")));
        }
        if maxval == 0 {
            return Err(image_error(None, "maxval must be at least 1"));
        }
        let expected = width.checked_mul(height).and_then(|n| n.checked_mul(channels as usize));
        if expected != Some(samples.len()) {
            let needed = expected.map_or_else(|| "more than usize::MAX".to_string(), |n| n.to_string());
            return Err(image_error(
                None,
                format!(
                    "{width} × {height} pixels of {channels} channels need {needed} samples, got {}",
                    samples.len()
                ),
            ));
        }
        if let Some(bad) = samples.iter().position(|&s| s > maxval) {
            let (col, row) = ((bad / channels as usize) % width, bad / channels as usize / width);
            return Err(image_error(
                None,
                format!("sample {} at row {row}, column {col} exceeds maxval {maxval}", samples[bad]),
            ));
        }
        Ok(Self { width, height, channels, maxval, samples })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Samples per pixel: 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    pub fn channels(&self) -> u8 {
        self.channels
    }

    /// Whether the last channel is alpha (2 or 4 channels).
    pub fn has_alpha(&self) -> bool {
        self.channels == 2 || self.channels == 4
    }

    /// The largest sample value (255 for 8-bit images, 65535 for 16-bit PNG, the header's maxval for Netpbm).
    pub fn maxval(&self) -> u16 {
        self.maxval
    }

    /// All samples, row by row from the top, `channels` per pixel.
    pub fn samples(&self) -> &[u16] {
        &self.samples
    }

    /// The samples of the pixel in image row `row` (0 = top) and column `col`, or `None` outside the image.
    pub fn pixel(&self, col: usize, row: usize) -> Option<&[u16]> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let c = self.channels as usize;
        let start = (row * self.width + col) * c;
        self.samples.get(start..start + c)
    }

    /// Mean of the colour channels (alpha excluded) as a fraction of `maxval`, in [0, 1], for every pixel, rows
    /// from the top. This is the brightness of a grey image.
    pub fn brightness(&self) -> Vec<f32> {
        let c = self.channels as usize;
        let n_colour = if self.has_alpha() { c - 1 } else { c };
        let scale = 1.0 / (self.maxval as f64 * n_colour as f64);
        self.samples
            .chunks_exact(c)
            .map(|px| (px[..n_colour].iter().map(|&s| s as f64).sum::<f64>() * scale) as f32)
            .collect()
    }
}

/// Decodes a PNG or Netpbm image, recognised from its first bytes, of at most the default
/// [`crate::ReadLimits::image_pixels`].
pub fn decode_image(bytes: &[u8]) -> Result<Raster, MapError> {
    decode_image_with(bytes, ReadLimits::DEFAULT_IMAGE_PIXELS)
}

/// [`decode_image`] of an image of at most `max_pixels` pixels (width × height), checked from the header before
/// anything is decoded or allocated ([`MapError::TooLarge`] naming the bound `image_pixels`).
pub fn decode_image_with(bytes: &[u8], max_pixels: u64) -> Result<Raster, MapError> {
    if bytes.starts_with(PNG_SIGNATURE) {
        if let Some((width, height)) = png_size(bytes) {
            check_pixels(width.into(), height.into(), max_pixels)?;
        }
        decode_png(bytes)
    } else if bytes.first() == Some(&b'P') && bytes.get(1).is_some_and(u8::is_ascii_digit) {
        parse_pgm_with(bytes, max_pixels)
    } else {
        let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
        Err(image_error(
            None,
            format!(
                "not a PGM/PPM or PNG image (first bytes: {})",
                if head.is_empty() { "none".into() } else { head.join(" ") }
            ),
        ))
    }
}

const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The width and height of a PNG image from its header: the first chunk must be `IHDR`, whose data starts with the
/// width and the height, 4 big-endian bytes each (PNG specification §11.2.2). `None` when the header is not there;
/// the decoder then reports what is wrong.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.get(12..16)? != b"IHDR" {
        return None;
    }
    let word = |at: usize| bytes.get(at..at + 4).map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
    Some((word(16)?, word(20)?))
}

/// Refuses an image of more than `max_pixels` pixels.
fn check_pixels(width: u64, height: u64, max_pixels: u64) -> Result<(), MapError> {
    let pixels = width.saturating_mul(height);
    if pixels <= max_pixels {
        return Ok(());
    }
    Err(MapError::TooLarge {
        path: Default::default(),
        what: format!("image of {width} × {height} pixels"),
        limit: "image_pixels",
        max: max_pixels,
        value: Some(pixels),
        unit: "pixels",
    })
}

/// Netpbm whitespace (the `isspace` set of the Netpbm specification).
fn is_pnm_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// A reading position in a Netpbm file that keeps the 1-based line number.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: u64,
}

impl<'a> Cursor<'a> {
    /// Skips whitespace and `#` comments (a comment runs to the end of its line).
    fn skip_space_and_comments(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'#' {
                while let Some(&c) = self.bytes.get(self.pos) {
                    if c == b'\n' {
                        break;
                    }
                    self.pos += 1;
                }
            } else if is_pnm_space(b) {
                if b == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The next token (a run of bytes that are neither whitespace nor `#`) and its line, or `None` at the end.
    fn token(&mut self) -> Option<(&'a [u8], u64)> {
        self.skip_space_and_comments();
        let start = self.pos;
        while let Some(&b) = self.bytes.get(self.pos) {
            if is_pnm_space(b) || b == b'#' {
                break;
            }
            self.pos += 1;
        }
        (self.pos > start).then(|| (&self.bytes[start..self.pos], self.line))
    }

    /// The next token as a decimal unsigned integer no larger than `max`.
    fn number(&mut self, what: &str, max: u64) -> Result<(u64, u64), MapError> {
        let Some((tok, line)) = self.token() else {
            return Err(format_error("PGM", Some(self.line), format!("file ends before the {what}")));
        };
        let shown = String::from_utf8_lossy(tok);
        if !tok.iter().all(u8::is_ascii_digit) {
            return Err(format_error(
                "PGM",
                Some(line),
                format!("{what}: expected a non-negative integer, got {}", crate::spanned::shown_text(&shown)),
            ));
        }
        match shown.parse::<u64>() {
            Ok(v) if v <= max => Ok((v, line)),
            _ => Err(format_error(
                "PGM",
                Some(line),
                match shown.len() {
                    ..=40 => format!("{what}: {shown} is larger than {max}"),
                    n => format!("{what}: a number of {n} digits is larger than {max}"),
                },
            )),
        }
    }
}

/// Largest width or height accepted; far beyond any map, small enough that `width × height × 4` cannot overflow.
const MAX_SIDE: u64 = 1 << 24;

/// Parses a Netpbm grey map (`P2` plain, `P5` binary) or pixel map (`P3`, `P6`), 8 bits per sample when
/// `maxval < 256` and 16 bits big-endian otherwise (the Netpbm specification). Comments (`#` to the end of the line)
/// may appear anywhere in the header and, for the plain formats, between samples. Data after the first image is
/// ignored, as Netpbm readers do.
///
/// Errors name the line of the offending token; `P7` (PAM), which `image`'s `GrayImage::save("x.pgm")` writes and
/// ROS cannot read, and the bitmaps `P1`/`P4` are rejected with a message saying so.
pub fn parse_pgm(bytes: &[u8]) -> Result<Raster, MapError> {
    parse_pgm_with(bytes, ReadLimits::DEFAULT_IMAGE_PIXELS)
}

/// [`parse_pgm`] of an image of at most `max_pixels` pixels, checked from the header before the samples are read.
pub fn parse_pgm_with(bytes: &[u8], max_pixels: u64) -> Result<Raster, MapError> {
    let magic = bytes.get(..2).unwrap_or(bytes);
    let (plain, channels) = match magic {
        b"P2" => (true, 1u8),
        b"P5" => (false, 1),
        b"P3" => (true, 3),
        b"P6" => (false, 3),
        b"P7" => {
            return Err(format_error(
                "PGM",
                Some(1),
                "P7 (PAM) images are not supported (ROS map_server cannot read them either); write binary P5",
            ));
        }
        b"P1" | b"P4" => return Err(format_error("PGM", Some(1), "bitmaps (P1/P4) are not supported; use P2 or P5")),
        _ => {
            let shown = String::from_utf8_lossy(magic);
            return Err(format_error(
                "PGM",
                Some(1),
                format!("expected magic number P2, P3, P5 or P6, got {}", crate::spanned::shown_text(&shown)),
            ));
        }
    };
    let mut cur = Cursor { bytes, pos: 2, line: 1 };
    if cur.bytes.get(cur.pos).is_some_and(|&b| !is_pnm_space(b) && b != b'#') {
        return Err(format_error("PGM", Some(1), "the magic number must be followed by whitespace"));
    }
    let (width, wline) = cur.number("width", MAX_SIDE)?;
    let (height, hline) = cur.number("height", MAX_SIDE)?;
    let (maxval, mline) = cur.number("maxval", 65535)?;
    if width == 0 {
        return Err(format_error("PGM", Some(wline), "width must be at least 1"));
    }
    if height == 0 {
        return Err(format_error("PGM", Some(hline), "height must be at least 1"));
    }
    if maxval == 0 {
        return Err(format_error("PGM", Some(mline), "maxval must be between 1 and 65535, got 0"));
    }
    check_pixels(width, height, max_pixels)?;
    let (width, height, maxval) = (width as usize, height as usize, maxval as u16);
    let Some(n_samples) = width.checked_mul(height).and_then(|n| n.checked_mul(channels as usize)) else {
        return Err(format_error("PGM", Some(hline), format!("{width} × {height} pixels are too many")));
    };
    let samples = if plain {
        read_plain(&mut cur, n_samples, maxval, width, channels)?
    } else {
        read_binary(&mut cur, n_samples, maxval, mline)?
    };
    Raster::new(width, height, channels, maxval, samples)
}

/// Reads `n` ASCII decimal samples.
fn read_plain(cur: &mut Cursor<'_>, n: usize, maxval: u16, width: usize, channels: u8) -> Result<Vec<u16>, MapError> {
    // Each sample takes at least two bytes ("0 "), so a short file cannot make us reserve much.
    let mut samples = Vec::with_capacity(n.min(cur.bytes.len() / 2 + 1));
    let mut last_line = cur.line;
    while samples.len() < n {
        let idx = samples.len();
        let Some((tok, line)) = cur.token() else {
            return Err(format_error(
                "PGM",
                Some(last_line),
                format!("file ends after {idx} of {n} samples (truncated pixel data)"),
            ));
        };
        let pixel = idx / channels as usize;
        let (row, col) = (pixel / width, pixel % width);
        let shown = String::from_utf8_lossy(tok);
        let value = match shown.parse::<u32>() {
            Ok(v) if tok.iter().all(u8::is_ascii_digit) => v,
            _ => {
                return Err(format_error(
                    "PGM",
                    Some(line),
                    format!(
                        "pixel at row {row}, column {col}: expected a sample value, got {}",
                        crate::spanned::shown_text(&shown)
                    ),
                ));
            }
        };
        if value > maxval as u32 {
            return Err(format_error(
                "PGM",
                Some(line),
                format!("pixel at row {row}, column {col}: sample {value} exceeds maxval {maxval}"),
            ));
        }
        samples.push(value as u16);
        last_line = line;
    }
    Ok(samples)
}

/// Reads `n` binary samples (one byte each, or two big-endian bytes when `maxval > 255`) after the single whitespace
/// byte that ends the header.
fn read_binary(cur: &mut Cursor<'_>, n: usize, maxval: u16, maxval_line: u64) -> Result<Vec<u16>, MapError> {
    match cur.bytes.get(cur.pos) {
        Some(&b) if is_pnm_space(b) => cur.pos += 1,
        Some(_) => {
            return Err(format_error("PGM", Some(maxval_line), "maxval must be followed by a single whitespace byte"));
        }
        None => return Err(format_error("PGM", Some(maxval_line), "file ends after the header (no pixel data)")),
    }
    let bytes_per_sample = if maxval > 255 { 2 } else { 1 };
    let Some(needed) = n.checked_mul(bytes_per_sample) else {
        return Err(format_error("PGM", Some(maxval_line), format!("{n} samples are too many")));
    };
    let data = &cur.bytes[cur.pos..];
    if data.len() < needed {
        return Err(format_error(
            "PGM",
            Some(maxval_line),
            format!(
                "truncated pixel data: the header promises {n} samples ({needed} bytes) after byte {}, the file has {}",
                cur.pos,
                data.len()
            ),
        ));
    }
    let data = &data[..needed];
    let samples: Vec<u16> = if bytes_per_sample == 1 {
        data.iter().map(|&b| b as u16).collect()
    } else {
        data.chunks_exact(2).map(|p| u16::from_be_bytes([p[0], p[1]])).collect()
    };
    Ok(samples)
}

/// Decodes a PNG image with the `image` crate (its default memory limits apply). Palette images are expanded to
/// RGB(A); 16-bit images keep their 16-bit samples (`maxval` 65535).
pub fn decode_png(bytes: &[u8]) -> Result<Raster, MapError> {
    use image::DynamicImage as D;
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| format_error("PNG", None, e.to_string()))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let widen = |v: &[u8]| v.iter().map(|&s| s as u16).collect::<Vec<u16>>();
    let (channels, maxval, samples) = match &img {
        D::ImageLuma8(b) => (1, 255, widen(b.as_raw())),
        D::ImageLumaA8(b) => (2, 255, widen(b.as_raw())),
        D::ImageRgb8(b) => (3, 255, widen(b.as_raw())),
        D::ImageRgba8(b) => (4, 255, widen(b.as_raw())),
        D::ImageLuma16(b) => (1, 65535, b.as_raw().clone()),
        D::ImageLumaA16(b) => (2, 65535, b.as_raw().clone()),
        D::ImageRgb16(b) => (3, 65535, b.as_raw().clone()),
        D::ImageRgba16(b) => (4, 65535, b.as_raw().clone()),
        other => {
            return Err(image_error(None, format!("unsupported PNG colour type {:?}", other.color())));
        }
    };
    Raster::new(w, h, channels, maxval, samples)
}

/// Encodes 8-bit grey pixels (rows from the top) as a binary `P5` PGM with maxval 255: the header is
/// `P5\n<width> <height>\n255\n`, which every PGM reader, ROS map_server included, accepts.
pub fn encode_pgm(width: usize, height: usize, pixels: &[u8]) -> Result<Vec<u8>, MapError> {
    if width == 0 || height == 0 || width.checked_mul(height) != Some(pixels.len()) {
        return Err(MapError::Value {
            path: Default::default(),
            message: format!("{width} × {height} pixels do not match {} bytes of pixel data", pixels.len()),
        });
    }
    let mut out = format!("P5\n{width} {height}\n255\n").into_bytes();
    out.extend_from_slice(pixels);
    Ok(out)
}

/// Encodes 8-bit grey pixels (rows from the top) as a PNG.
pub fn encode_png_grey(width: usize, height: usize, pixels: &[u8]) -> Result<Vec<u8>, MapError> {
    use image::ImageEncoder;
    let bad = || MapError::Value {
        path: Default::default(),
        message: format!("{width} × {height} pixels do not match {} bytes of pixel data", pixels.len()),
    };
    if width == 0 || height == 0 || width.checked_mul(height) != Some(pixels.len()) {
        return Err(bad());
    }
    let (w, h) = (u32::try_from(width).map_err(|_| bad())?, u32::try_from(height).map_err(|_| bad())?);
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(pixels, w, h, image::ExtendedColorType::L8)
        .map_err(|e| MapError::Value { path: Default::default(), message: format!("PNG encoding failed: {e}") })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err_text(bytes: &[u8]) -> String {
        parse_pgm(bytes).unwrap_err().to_string()
    }

    #[test]
    fn binary_and_plain_pgm_agree() {
        let binary = b"P5\n# made by hand\n3 2\n255\n\x00\x80\xff\x01\x02\x03";
        let plain = b"P2\n3 2 # width height\n255\n0 128 255\n1 2 3\n";
        let a = parse_pgm(binary).unwrap();
        let b = parse_pgm(plain).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.pixel(1, 0), Some(&[128u16][..]));
        assert_eq!(a.pixel(2, 1), Some(&[3u16][..]));
        assert_eq!(a.pixel(3, 0), None);
    }

    #[test]
    fn sixteen_bit_pgm_is_big_endian() {
        let r = parse_pgm(b"P5 2 1 65535\n\x01\x02\xff\xfe").unwrap();
        assert_eq!(r.samples(), &[0x0102, 0xfffe]);
        assert_eq!(r.maxval(), 65535);
    }

    #[test]
    fn ppm_has_three_channels() {
        let r = parse_pgm(b"P3 1 1 255 10 20 30").unwrap();
        assert_eq!((r.channels(), r.samples()), (3, &[10u16, 20, 30][..]));
        assert!((r.brightness()[0] - 20.0 / 255.0).abs() < 1e-6);
    }

    #[test]
    fn a_long_pgm_token_is_cut_in_the_message() {
        for token in ["x".repeat(100_000), "9".repeat(100_000)] {
            let pgm = [b"P5\n", token.as_bytes(), b" 1\n255\n\x00"].concat();
            let e = decode_image(&pgm).unwrap_err().to_string();
            assert!(e.len() < 200 && (e.contains("(100000 bytes)") || e.contains("of 100000 digits")), "{e}");
        }
    }

    #[test]
    fn malformed_pgm_errors_name_the_line() {
        let cases: &[(&[u8], &str)] = &[
            (b"P5\n3 2\n255\n\x00\x01", ":3: PGM: truncated pixel data: the header promises 6 samples"),
            (b"P2\n2 2\n255\n1 2\n3\n", ":5: PGM: file ends after 3 of 4 samples"),
            (b"P2\n2 1\n9\n1 x\n", ":4: PGM: pixel at row 0, column 1: expected a sample value, got \"x\""),
            (b"P2\n2 1\n9\n1 10\n", ":4: PGM: pixel at row 0, column 1: sample 10 exceeds maxval 9"),
            (b"P5\n0 2\n255\n", ":2: PGM: width must be at least 1"),
            (b"P5\n2\n-2\n255\n", ":3: PGM: height: expected a non-negative integer, got \"-2\""),
            (b"P5\n2 2\n70000\n", ":3: PGM: maxval: 70000 is larger than 65535"),
            (b"P5\n2 2\n", ":3: PGM: file ends before the maxval"),
            (b"P5\n2 2\n255", ":3: PGM: file ends after the header"),
            (b"P7\nWIDTH 2\n", ":1: PGM: P7 (PAM) images are not supported"),
            (b"GIF89a", ":1: PGM: expected magic number"),
            (b"", ":1: PGM: expected magic number"),
        ];
        for (bytes, expected) in cases {
            let text = err_text(bytes);
            assert!(text.starts_with("<input>") && text.contains(expected), "{text:?} should contain {expected:?}");
        }
    }

    #[test]
    fn binary_sample_above_maxval_is_an_error() {
        let text = err_text(b"P5 2 1 100\n\x05\xff");
        assert!(text.contains("sample 255 at row 0, column 1 exceeds maxval 100"), "{text}");
    }

    /// A PNG whose header claims `width × height` pixels: a 1 × 1 grey image with its IHDR patched (and the chunk's
    /// CRC recomputed), a few dozen bytes.
    fn png_claiming(width: u32, height: u32) -> Vec<u8> {
        let mut png = encode_png_grey(1, 1, &[0]).unwrap();
        png[16..20].copy_from_slice(&width.to_be_bytes());
        png[20..24].copy_from_slice(&height.to_be_bytes());
        let crc = crc32(&png[12..29]);
        png[29..33].copy_from_slice(&crc.to_be_bytes());
        png
    }

    /// CRC-32 (ISO 3309, the one of PNG chunks), bit by bit.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }

    #[test]
    fn images_of_more_pixels_than_the_limit_are_refused_from_the_header() {
        let big = png_claiming(20_000, 20_000);
        assert!(big.len() < 100);
        let e = decode_image(&big).unwrap_err();
        assert!(matches!(e, MapError::TooLarge { limit: "image_pixels", value: Some(400_000_000), .. }), "{e:?}");
        assert_eq!(
            e.to_string(),
            "<input>: image of 20000 × 20000 pixels: 400000000 pixels is above the limit of 250000000 pixels"
        );
        // The patched header is otherwise valid: below a raised limit the decoder gets it (and finds the data short).
        let small = png_claiming(3, 2);
        assert!(!matches!(decode_image_with(&small, 6).unwrap_err(), MapError::TooLarge { .. }));
        assert!(matches!(decode_image_with(&small, 5).unwrap_err(), MapError::TooLarge { max: 5, .. }));
        let pgm = b"P5\n3 2\n255\n\x00\x01\x02\x03\x04\x05";
        assert!(decode_image_with(pgm, 6).is_ok());
        let e = decode_image_with(pgm, 5).unwrap_err().to_string();
        assert_eq!(e, "<input>: image of 3 × 2 pixels: 6 pixels is above the limit of 5 pixels");
        let e = parse_pgm(b"P5 16000000 16000000 255\n").unwrap_err();
        assert!(matches!(e, MapError::TooLarge { limit: "image_pixels", .. }), "{e:?}");
    }

    #[test]
    fn png_round_trip_and_sniffing() {
        let pixels = [0u8, 50, 205, 254, 255, 7];
        let png = encode_png_grey(3, 2, &pixels).unwrap();
        let r = decode_image(&png).unwrap();
        assert_eq!((r.width(), r.height(), r.channels(), r.maxval()), (3, 2, 1, 255));
        assert_eq!(r.samples(), pixels.map(u16::from));
        let pgm = encode_pgm(3, 2, &pixels).unwrap();
        assert_eq!(decode_image(&pgm).unwrap(), r);
        assert!(decode_image(b"\x00\x01garbage").unwrap_err().to_string().contains("not a PGM/PPM or PNG image"));
        assert!(decode_image(&png[..png.len() / 2]).is_err());
        assert!(encode_pgm(2, 2, &pixels).is_err());
    }
}
