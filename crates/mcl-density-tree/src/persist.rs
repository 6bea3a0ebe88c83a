//! Saving and loading learned samplers, so that trees are learned once off line and reloaded (the article's §5:
//! "the tree … can be built off-line, before robot operation").
//!
//! # File format (version 1)
//!
//! | bytes | content |
//! | --- | --- |
//! | 0..8 | magic `MCLDTREE` |
//! | 8..12 | format version, `u32` little-endian |
//! | 12..20 | map fingerprint, `u64` LE (for example `mcl_geometry::OccupancyGrid::fingerprint()`) |
//! | 20..28 | sensor/feature fingerprint, `u64` LE (whatever identifies the sensor model and feature map) |
//! | 28 | sampler kind: 1 = [`LearnedSampler`], 2 = [`crate::pool::PoolSampler`], 3 = [`crate::neighbour::NeighbourSampler`] |
//! | 29..37 | payload length in bytes, `u64` LE |
//! | 37..45 | FNV-1a 64 checksum of the payload, `u64` LE |
//! | 45.. | payload: the sampler encoded with postcard |
//!
//! Loading checks, in order: the magic, the version, both fingerprints (a stale file is refused with the
//! fingerprint that differs and both values), the kind, the payload length (a short file is "truncated"), the
//! checksum, then decodes and validates every index and probability of the trees. Bad files are errors, never
//! panics.
//!
//! The payload uses [postcard](https://docs.rs/postcard) (serde-based, maintained) rather than bincode: bincode
//! 3.0.0 is a tombstone release that does not compile, its authors ended development, and RUSTSEC-2025-0141 marks
//! it unmaintained.

use crate::learned::{LearnedError, LearnedSampler};
use mcl_geometry::Fnv1a64;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The first eight bytes of every sampler file.
pub const MAGIC: [u8; 8] = *b"MCLDTREE";
/// The format version this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;
const HEADER_LEN: usize = 45;

/// What a sampler file was built for: the map and the sensor/feature configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fingerprints {
    /// Fingerprint of the map (for example `OccupancyGrid::fingerprint()`).
    pub map: u64,
    /// Fingerprint of the sensor model and feature map that produced the training features.
    pub features: u64,
}

/// Which fingerprint of a file differs from the expected one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FingerprintKind {
    /// The map fingerprint.
    Map,
    /// The sensor/feature fingerprint.
    Features,
}

impl std::fmt::Display for FingerprintKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FingerprintKind::Map => "map",
            FingerprintKind::Features => "sensor/feature",
        })
    }
}

/// Why a sampler could not be saved or loaded.
#[derive(Debug, Error)]
pub enum PersistError {
    /// Reading or writing failed.
    #[error("sampler file I/O{}: {source}", path.as_ref().map(|p| format!(" on {}", p.display())).unwrap_or_default())]
    Io {
        /// The file, when known.
        path: Option<PathBuf>,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file does not start with the magic bytes.
    #[error("not a learned-sampler file (magic {found:02x?}, expected {MAGIC:02x?})")]
    BadMagic {
        /// The first bytes found.
        found: [u8; 8],
    },
    /// The file was written in another format version.
    #[error("sampler file format version {found} is not supported (this build reads version {FORMAT_VERSION})")]
    UnsupportedVersion {
        /// The version in the file.
        found: u32,
    },
    /// The file was built for another map or sensor.
    #[error("stale sampler file: {which} fingerprint is {found:#018x}, expected {expected:#018x}")]
    FingerprintMismatch {
        /// Which fingerprint differs.
        which: FingerprintKind,
        /// The value the caller expected.
        expected: u64,
        /// The value in the file.
        found: u64,
    },
    /// The file holds another kind of sampler.
    #[error("sampler file holds kind {found}, expected kind {expected}")]
    WrongKind {
        /// Kind expected.
        expected: u8,
        /// Kind in the file.
        found: u8,
    },
    /// The file ended early.
    #[error("sampler file is truncated: {part} of {expected} bytes, {found} present")]
    Truncated {
        /// Which part ended early: `"header"` (fixed length) or `"payload"` (length announced by the header).
        part: &'static str,
        /// Bytes announced (or header bytes needed).
        expected: u64,
        /// Bytes present.
        found: u64,
    },
    /// The payload checksum does not match.
    #[error("sampler file is corrupt: payload checksum {found:#018x}, header says {expected:#018x}")]
    Checksum {
        /// The checksum in the header.
        expected: u64,
        /// The checksum of the payload read.
        found: u64,
    },
    /// The payload could not be decoded.
    #[error("sampler file payload does not decode: {0}")]
    Decode(postcard::Error),
    /// The payload decoded but is inconsistent.
    #[error("sampler file payload is invalid: {0}")]
    Invalid(LearnedError),
    /// The sampler could not be encoded.
    #[error("sampler could not be encoded: {0}")]
    Encode(postcard::Error),
}

/// A sampler type that can be stored in a sampler file.
pub trait SamplerFile: Serialize + Sized {
    /// The kind byte of the file header.
    const KIND: u8;

    /// Decodes and validates a payload.
    fn decode(payload: &[u8]) -> Result<Self, PersistError>;
}

/// Decodes `T` from postcard, then validates it into `S` (so validation errors keep their message).
pub(crate) fn decode_validated<T: DeserializeOwned, S: TryFrom<T, Error = LearnedError>>(
    payload: &[u8],
) -> Result<S, PersistError> {
    let raw: T = postcard::from_bytes(payload).map_err(PersistError::Decode)?;
    S::try_from(raw).map_err(PersistError::Invalid)
}

fn checksum(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a64::new();
    h.write(bytes);
    h.finish()
}

fn io(path: Option<&Path>) -> impl FnOnce(std::io::Error) -> PersistError + '_ {
    move |source| PersistError::Io { path: path.map(Path::to_path_buf), source }
}

/// Writes a sampler with its fingerprints to `writer` (see the module documentation for the format).
pub fn save<S: SamplerFile, W: Write>(writer: W, sampler: &S, fingerprints: Fingerprints) -> Result<(), PersistError> {
    save_inner(writer, sampler, fingerprints, None)
}

fn save_inner<S: SamplerFile, W: Write>(
    mut writer: W,
    sampler: &S,
    fp: Fingerprints,
    path: Option<&Path>,
) -> Result<(), PersistError> {
    let payload = postcard::to_stdvec(sampler).map_err(PersistError::Encode)?;
    let mut header = Vec::with_capacity(HEADER_LEN);
    header.extend_from_slice(&MAGIC);
    header.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    header.extend_from_slice(&fp.map.to_le_bytes());
    header.extend_from_slice(&fp.features.to_le_bytes());
    header.push(S::KIND);
    header.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    header.extend_from_slice(&checksum(&payload).to_le_bytes());
    debug_assert_eq!(header.len(), HEADER_LEN);
    writer.write_all(&header).map_err(io(path))?;
    writer.write_all(&payload).map_err(io(path))?;
    writer.flush().map_err(io(path))
}

/// Reads a [`LearnedSampler`] and checks that it was built for the expected map and sensor.
pub fn load<R: Read>(reader: R, expected: Fingerprints) -> Result<LearnedSampler, PersistError> {
    load_sampler(reader, expected)
}

/// Reads a [`LearnedSampler`] from a file.
pub fn load_from_path(path: &Path, expected: Fingerprints) -> Result<LearnedSampler, PersistError> {
    let file = std::fs::File::open(path).map_err(io(Some(path)))?;
    load_inner(std::io::BufReader::new(file), expected, Some(path))
}

/// Reads any sampler kind (see [`SamplerFile`]).
pub fn load_sampler<S: SamplerFile, R: Read>(reader: R, expected: Fingerprints) -> Result<S, PersistError> {
    load_inner(reader, expected, None)
}

/// Reads the header only: the fingerprints and kind a file was written with (to report what a stale file is for).
pub fn read_header<R: Read>(mut reader: R) -> Result<(Fingerprints, u8), PersistError> {
    let header = read_header_bytes(&mut reader, None)?;
    Ok(parse_header(&header)?.0)
}

fn read_header_bytes<R: Read>(reader: &mut R, path: Option<&Path>) -> Result<[u8; HEADER_LEN], PersistError> {
    let mut header = [0u8; HEADER_LEN];
    let mut got = 0;
    while got < HEADER_LEN {
        match reader.read(&mut header[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(io(path)(e)),
        }
    }
    if got >= 8 && header[..8] != MAGIC {
        return Err(PersistError::BadMagic { found: header[..8].try_into().unwrap_or_default() });
    }
    if got < HEADER_LEN {
        return Err(PersistError::Truncated { part: "header", expected: HEADER_LEN as u64, found: got as u64 });
    }
    Ok(header)
}

/// Fingerprints and kind, payload length and checksum of a complete header.
fn parse_header(h: &[u8; HEADER_LEN]) -> Result<((Fingerprints, u8), u64, u64), PersistError> {
    let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
    let u64_at = |i: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&h[i..i + 8]);
        u64::from_le_bytes(b)
    };
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(PersistError::UnsupportedVersion { found: version });
    }
    let fp = Fingerprints { map: u64_at(12), features: u64_at(20) };
    Ok(((fp, h[28]), u64_at(29), u64_at(37)))
}

fn load_inner<S: SamplerFile, R: Read>(
    mut reader: R,
    expected: Fingerprints,
    path: Option<&Path>,
) -> Result<S, PersistError> {
    let header = read_header_bytes(&mut reader, path)?;
    let ((fp, kind), len, sum) = parse_header(&header)?;
    if fp.map != expected.map {
        return Err(PersistError::FingerprintMismatch {
            which: FingerprintKind::Map,
            expected: expected.map,
            found: fp.map,
        });
    }
    if fp.features != expected.features {
        return Err(PersistError::FingerprintMismatch {
            which: FingerprintKind::Features,
            expected: expected.features,
            found: fp.features,
        });
    }
    if kind != S::KIND {
        return Err(PersistError::WrongKind { expected: S::KIND, found: kind });
    }
    // Read at most `len` bytes; the buffer grows with the data actually present, not with the announced length.
    let mut payload = Vec::new();
    reader.by_ref().take(len).read_to_end(&mut payload).map_err(io(path))?;
    if (payload.len() as u64) < len {
        return Err(PersistError::Truncated { part: "payload", expected: len, found: payload.len() as u64 });
    }
    let found = checksum(&payload);
    if found != sum {
        return Err(PersistError::Checksum { expected: sum, found });
    }
    S::decode(&payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression (bad-input corpus, `fixtures/bad/tree-empty.tree`): an empty or header-only file was reported as
    /// "45 payload bytes announced", although nothing announced them; the message names the header now.
    #[test]
    fn a_short_header_is_named_as_the_header() {
        let fp = Fingerprints { map: 1, features: 2 };
        for bytes in [&b""[..], &MAGIC[..], &b"MCLDTREE\x01\x00\x00"[..]] {
            let err = read_header(bytes).unwrap_err();
            assert!(matches!(err, PersistError::Truncated { part: "header", expected: 45, .. }), "{err}");
            let text = load(bytes, fp).unwrap_err().to_string();
            assert_eq!(text, format!("sampler file is truncated: header of 45 bytes, {} present", bytes.len()));
        }
        let mut file = Vec::from(MAGIC);
        file.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        file.extend_from_slice(&fp.map.to_le_bytes());
        file.extend_from_slice(&fp.features.to_le_bytes());
        file.push(LearnedSampler::KIND);
        file.extend_from_slice(&100u64.to_le_bytes());
        file.extend_from_slice(&0u64.to_le_bytes());
        file.extend_from_slice(&[0u8; 7]);
        let text = load(&file[..], fp).unwrap_err().to_string();
        assert_eq!(text, "sampler file is truncated: payload of 100 bytes, 7 present");
    }
}
