//! Saving and loading learned samplers: a round trip gives an identical sampler (same samples for the same seed),
//! stale files (another map or sensor fingerprint) are refused with both values, and truncated or corrupted files
//! give errors, never panics.

use mcl_density_tree::persist::{FORMAT_VERSION, MAGIC, read_header};
use mcl_density_tree::sample_in_box;
use mcl_density_tree::{
    AxisSpec, FingerprintKind, Fingerprints, FreeSpace, LearnedSampler, LearnedSamplerBuilder, LearnedSamplerConfig,
    PersistError, PoseBox, PoseSampler, load, load_from_path, save,
};
use mcl_geometry::{Fnv1a64, Pose2};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

type Rng = Xoshiro256PlusPlus;

const FP: Fingerprints = Fingerprints { map: 0x1234_5678_9abc_def0, features: 0x0fed_cba9_8765_4321 };

fn sampler(n: usize, with_support: bool) -> LearnedSampler {
    let bounds = PoseBox::planar(0.0, 8.0, 0.0, 4.0);
    let axes = vec![AxisSpec::Uniform { min: 0.0, max: 8.0, bins: 4 }, AxisSpec::Quantile { bins: 3 }];
    let mut b = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(bounds, axes)).unwrap();
    if with_support {
        let free: Vec<bool> = (0..16 * 8).map(|i| i % 5 != 0).collect();
        b = b.with_support(FreeSpace::from_mask([0.0, 0.0], 0.5, 16, 8, &free).unwrap()).unwrap();
    }
    let mut rng = Rng::seed_from_u64(1);
    for _ in 0..n {
        let p = sample_in_box(&bounds, &mut rng);
        let f = [p[0] + 0.3 * (rng.random::<f64>() - 0.5), p[1] + p[2].cos()];
        b.add(&f, Pose2::new(p[0], p[1], p[2]), 0.5 + rng.random::<f64>()).unwrap();
    }
    b.build().unwrap()
}

fn bytes_of(s: &LearnedSampler) -> Vec<u8> {
    let mut out = Vec::new();
    save(&mut out, s, FP).unwrap();
    out
}

fn same_behaviour(a: &LearnedSampler, b: &LearnedSampler) {
    let mut r1 = Rng::seed_from_u64(9);
    let mut r2 = Rng::seed_from_u64(9);
    for f in [[1.0, 1.0], [7.9, -3.0], [4.0, 2.5], [100.0, 100.0]] {
        let (qa, qb) = (a.prepare(&f).unwrap(), b.prepare(&f).unwrap());
        assert_eq!(qa, qb);
        for _ in 0..200 {
            let (pa, pb) = (a.sample_prepared(&qa, &mut r1), b.sample_prepared(&qb, &mut r2));
            assert_eq!(pa, pb);
            assert_eq!(a.log_density_prepared(&qa, &pa).to_bits(), b.log_density_prepared(&qb, &pb).to_bits());
        }
    }
}

#[test]
fn round_trip_gives_an_identical_sampler() {
    for with_support in [false, true] {
        let s = sampler(20_000, with_support);
        let bytes = bytes_of(&s);
        assert_eq!(&bytes[..8], &MAGIC);
        assert_eq!(read_header(&bytes[..]).unwrap(), (FP, 1));
        let back = load(&bytes[..], FP).unwrap();
        assert_eq!(back, s);
        same_behaviour(&s, &back);
    }
}

#[test]
fn files_load_back_and_missing_files_are_named() {
    let dir = tempfile::Builder::new().prefix("mcl-density-tree-persist-").tempdir().unwrap();
    let path = dir.path().join("office.tree");
    let s = sampler(5_000, false);
    std::fs::write(&path, bytes_of(&s)).unwrap();
    let back = load_from_path(&path, FP).unwrap();
    same_behaviour(&s, &back);
    // A file that does not exist: an I/O error naming it.
    let err = load_from_path(&dir.path().join("nope.tree"), FP).unwrap_err();
    assert!(matches!(err, PersistError::Io { path: Some(_), .. }), "{err}");
    assert!(err.to_string().contains("nope.tree"), "{err}");
    dir.close().unwrap();
}

#[test]
fn stale_files_are_refused_with_both_fingerprints() {
    let bytes = bytes_of(&sampler(3_000, false));
    let other_map = Fingerprints { map: 0xdead_beef, ..FP };
    match load(&bytes[..], other_map) {
        Err(PersistError::FingerprintMismatch { which: FingerprintKind::Map, expected, found }) => {
            assert_eq!((expected, found), (0xdead_beef, FP.map));
        }
        other => panic!("expected a map fingerprint mismatch, got {other:?}"),
    }
    let other_sensor = Fingerprints { features: 7, ..FP };
    let err = load(&bytes[..], other_sensor).unwrap_err();
    assert!(matches!(err, PersistError::FingerprintMismatch { which: FingerprintKind::Features, expected: 7, .. }));
    assert!(err.to_string().contains("sensor/feature fingerprint"), "{err}");
}

#[test]
fn bad_magic_version_and_kind_are_refused() {
    let bytes = bytes_of(&sampler(3_000, false));
    let mut b = bytes.clone();
    b[0] = b'X';
    assert!(matches!(load(&b[..], FP), Err(PersistError::BadMagic { .. })));
    let mut b = bytes.clone();
    b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    assert!(matches!(load(&b[..], FP), Err(PersistError::UnsupportedVersion { found }) if found == FORMAT_VERSION + 1));
    let mut b = bytes.clone();
    b[28] = 2;
    assert!(matches!(load(&b[..], FP), Err(PersistError::WrongKind { expected: 1, found: 2 })));
    assert!(matches!(load(&b"not a sampler file at all"[..], FP), Err(PersistError::BadMagic { .. })));
    assert!(matches!(load(&[][..], FP), Err(PersistError::Truncated { .. })));
}

#[test]
fn truncated_and_corrupted_files_are_errors() {
    let bytes = bytes_of(&sampler(2_000, true));
    for len in 0..bytes.len() {
        let err = load(&bytes[..len], FP).unwrap_err();
        assert!(
            matches!(err, PersistError::Truncated { .. } | PersistError::BadMagic { .. }),
            "prefix of {len} bytes: {err}"
        );
    }
    // Any flipped byte is caught: in the header by the field checks, in the payload by the checksum.
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x21;
        assert!(load(&b[..], FP).is_err(), "flipped byte {i} was accepted");
    }
}

#[test]
fn corrupt_payloads_with_valid_checksums_never_panic() {
    // Past the checksum, the decoder and the validation must hold on their own (what a fuzzer reaches).
    let s = sampler(2_000, true);
    let bytes = bytes_of(&s);
    let payload = &bytes[45..];
    let reseal = |p: &[u8]| {
        let mut h = Fnv1a64::new();
        h.write(p);
        let mut out = bytes[..29].to_vec();
        out.extend_from_slice(&(p.len() as u64).to_le_bytes());
        out.extend_from_slice(&h.finish().to_le_bytes());
        out.extend_from_slice(p);
        out
    };
    let mut rng = Rng::seed_from_u64(3);
    let (mut accepted, mut refused) = (0, 0);
    for trial in 0..3000 {
        let mut p = payload.to_vec();
        match trial % 3 {
            0 => {
                let i = rng.random_range(0..p.len());
                p[i] = rng.random();
            }
            1 => {
                for _ in 0..4 {
                    let i = rng.random_range(0..p.len());
                    p[i] ^= 1 << rng.random_range(0..8);
                }
            }
            _ => p.truncate(rng.random_range(0..p.len())),
        }
        match load(&reseal(&p)[..], FP) {
            Ok(t) => {
                // A payload that still decodes must be a usable sampler.
                accepted += 1;
                let mut r = Rng::seed_from_u64(trial);
                for f in [[1.0, 1.0], [6.0, 3.0]] {
                    if let Ok(q) = t.prepare(&f) {
                        let x = t.sample_prepared(&q, &mut r);
                        let _ = t.log_density_prepared(&q, &x);
                    }
                }
            }
            Err(PersistError::Decode(_) | PersistError::Invalid(_)) => refused += 1,
            Err(other) => panic!("unexpected error kind {other}"),
        }
    }
    assert!(refused > 0);
    eprintln!("{accepted} corrupted payloads decoded to valid samplers, {refused} refused");
}
