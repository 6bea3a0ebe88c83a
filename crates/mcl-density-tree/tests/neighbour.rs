//! Nearest-neighbour box samplers on a small walled map with synthetic features (features = position and heading
//! plus noise): the density integrates to one (exact summation over the arrangement of box faces and cell edges),
//! samples follow the reported density (χ² over cells × headings, including a box whose free part is one cell, so
//! that the exact fallback draw is exercised), samples stay in the free space, the spatial index gives the same
//! density as a pass over every box, a build does not depend on the thread count, and persistence: round trip,
//! stale files, bad files.

use mcl_density_tree::persist::{load_sampler, read_header};
use mcl_density_tree::{
    FeatureError, FingerprintKind, Fingerprints, FreeSpace, LearnedError, NeighbourQuery, NeighbourSampler,
    NeighbourSamplerBuilder, NeighbourSamplerConfig, NeighbourScale, PersistError, PoseSampler, save,
};
use mcl_geometry::{Fnv1a64, Pose2, angle_diff, wrap_angle};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::PI;

type Rng = Xoshiro256PlusPlus;

const RES: f64 = 0.1;
const W: u32 = 40;
const H: u32 = 30;

/// A 4 m × 3 m room at 10 cm: walls round the edge, a wall with a door across x = 2 m, a pillar, and a closed
/// pocket of one free cell at (3.45, 2.45) inside a block of wall.
fn room() -> FreeSpace {
    let mut free = vec![true; (W * H) as usize];
    let mut set = |ix: u32, iy: u32, v: bool| free[(iy * W + ix) as usize] = v;
    for ix in 0..W {
        set(ix, 0, false);
        set(ix, H - 1, false);
    }
    for iy in 0..H {
        set(0, iy, false);
        set(W - 1, iy, false);
        if !(12..18).contains(&iy) {
            set(20, iy, false);
        }
    }
    for ix in 8..11 {
        for iy in 8..11 {
            set(ix, iy, false);
        }
    }
    for ix in 32..37 {
        for iy in 22..27 {
            set(ix, iy, ix == 34 && iy == 24);
        }
    }
    FreeSpace::from_mask([0.0, 0.0], RES, W, H, &free).unwrap()
}

/// The pocket's single free cell.
const POCKET: [f64; 2] = [3.45, 2.45];

fn features_of(p: &Pose2, rng: &mut Rng) -> [f64; 3] {
    let n = |rng: &mut Rng| -> f64 { StandardNormal.sample(rng) };
    [p.x + 0.15 * n(rng), p.y + 0.15 * n(rng), p.theta.cos() + 0.1 * n(rng)]
}

fn config() -> NeighbourSamplerConfig {
    let mut c = NeighbourSamplerConfig::new(3, 25);
    c.scales = vec![
        NeighbourScale { neighbours: 25, share: 0.7, half_width: 0.25, half_heading: 10f64.to_radians() },
        NeighbourScale { neighbours: 80, share: 0.3, half_width: 0.15, half_heading: 25f64.to_radians() },
    ];
    c.feature_cap = 0.3;
    c.rank_knots = 512;
    c
}

/// 3000 tuples uniform over the free space, plus one in the pocket with features (9, 9, 9) that nothing else has.
fn sampler(seed: u64, weighted: bool) -> NeighbourSampler {
    let free = room();
    let mut b = NeighbourSamplerBuilder::new(config(), free.clone()).unwrap();
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..3000 {
        let [x, y] = free.sample(&mut rng);
        let p = Pose2::new(x, y, PI * (2.0 * rng.random::<f64>() - 1.0));
        let w = if weighted { 0.5 + rng.random::<f64>() } else { 1.0 };
        b.add(&features_of(&p, &mut rng), p, w).unwrap();
    }
    b.add(&[9.0, 9.0, 9.0], Pose2::new(POCKET[0], POCKET[1], 3.0), 1.0).unwrap();
    b.build().unwrap()
}

/// Breakpoints of a piecewise-constant profile inside `[lo, hi]`: the ends and every box face strictly inside.
fn breaks(lo: f64, hi: f64, faces: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v = vec![lo, hi];
    v.extend(faces.filter(|&e| e > lo && e < hi));
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// ∫ q̄ over `[x0, x1] × [y0, y1] × [t0, t1]` where `[x0, x1] × [y0, y1]` lies inside one map cell: q̄ is constant
/// on every cell of the arrangement of the boxes' faces, so the midpoint rule on that arrangement is exact.
fn integrate(s: &NeighbourSampler, q: &NeighbourQuery, x: [f64; 2], y: [f64; 2], t: [f64; 2]) -> f64 {
    // Only boxes whose square overlaps the cell change the density there.
    let boxes: Vec<_> = q
        .boxes()
        .iter()
        .filter(|b| {
            let h = b.half_width * (1.0 + 1e-9);
            b.centre[0] - h < x[1] && b.centre[0] + h > x[0] && b.centre[1] - h < y[1] && b.centre[1] + h > y[0]
        })
        .collect();
    let xs = breaks(x[0], x[1], boxes.iter().flat_map(|b| [b.centre[0] - b.half_width, b.centre[0] + b.half_width]));
    let ys = breaks(y[0], y[1], boxes.iter().flat_map(|b| [b.centre[1] - b.half_width, b.centre[1] + b.half_width]));
    // Heading faces, shifted by whole turns into [t0, t1] where they fall.
    let ts = breaks(
        t[0],
        t[1],
        boxes.iter().flat_map(|b| {
            [b.centre[2] - b.half_heading, b.centre[2] + b.half_heading].into_iter().flat_map(|e| {
                let e = wrap_angle(e);
                [e - 2.0 * PI, e, e + 2.0 * PI]
            })
        }),
    );
    let mut total = 0.0;
    for xw in xs.windows(2) {
        for yw in ys.windows(2) {
            for tw in ts.windows(2) {
                let mid = Pose2::new(0.5 * (xw[0] + xw[1]), 0.5 * (yw[0] + yw[1]), 0.5 * (tw[0] + tw[1]));
                let v = s.log_density_prepared(q, &mid).exp();
                total += v * (xw[1] - xw[0]) * (yw[1] - yw[0]) * (tw[1] - tw[0]);
            }
        }
    }
    total
}

/// The map cells any box of the query overlaps.
fn touched_cells(q: &NeighbourQuery) -> Vec<(u32, u32)> {
    let mut cells = Vec::new();
    for b in q.boxes() {
        let h = b.half_width;
        let i0 = ((b.centre[0] - h) / RES).floor().max(0.0) as u32;
        let i1 = (((b.centre[0] + h) / RES).floor() as u32).min(W - 1);
        let j0 = ((b.centre[1] - h) / RES).floor().max(0.0) as u32;
        let j1 = (((b.centre[1] + h) / RES).floor() as u32).min(H - 1);
        for i in i0..=i1 {
            for j in j0..=j1 {
                cells.push((i, j));
            }
        }
    }
    cells.sort_unstable();
    cells.dedup();
    cells
}

fn queries(s: &NeighbourSampler) -> Vec<NeighbourQuery> {
    let mut rng = Rng::seed_from_u64(99);
    let mut out = Vec::new();
    for p in [Pose2::new(1.0, 1.0, 0.3), Pose2::new(2.05, 1.5, -2.9), Pose2::new(0.3, 2.6, 3.1)] {
        out.push(s.prepare(&features_of(&p, &mut rng)).unwrap());
    }
    out.push(s.prepare(&[9.0, 9.0, 9.0]).unwrap());
    out
}

#[test]
fn the_density_integrates_to_one_exactly() {
    for weighted in [false, true] {
        let s = sampler(1, weighted);
        for q in queries(&s) {
            let total: f64 = touched_cells(&q)
                .into_iter()
                .map(|(i, j)| {
                    let x = [f64::from(i) * RES, f64::from(i + 1) * RES];
                    let y = [f64::from(j) * RES, f64::from(j + 1) * RES];
                    integrate(&s, &q, x, y, [-PI, PI])
                })
                .sum();
            assert!((total - 1.0).abs() < 1e-9, "∫ q̄ = {total} (weighted {weighted}, {} boxes)", q.boxes().len());
            let weights: f64 = q.boxes().iter().map(|b| b.weight).sum();
            assert!((weights - 1.0).abs() < 1e-12);
        }
    }
}

#[test]
fn samples_follow_the_reported_density() {
    let s = sampler(2, false);
    let qs = queries(&s);
    // The last query's nearest tuple is the pocket's: a box whose free part is one cell (4% of its square).
    assert!(qs[3].boxes().iter().any(|b| (b.free_area - RES * RES).abs() < 1e-12));
    let mut rng = Rng::seed_from_u64(5);
    let tbins = 36;
    for (k, q) in qs.iter().enumerate() {
        let cells = touched_cells(q);
        let index = |x: f64, y: f64, t: f64| {
            let c = ((x / RES).floor() as u32, (y / RES).floor() as u32);
            let ti = (((t + PI) / (2.0 * PI) * f64::from(tbins)).floor() as usize).min(tbins as usize - 1);
            cells.binary_search(&c).ok().map(|ci| ci * tbins as usize + ti)
        };
        let mut expected = vec![0.0; cells.len() * tbins as usize];
        for (ci, &(i, j)) in cells.iter().enumerate() {
            for tb in 0..tbins {
                let t0 = -PI + 2.0 * PI * f64::from(tb) / f64::from(tbins);
                let t1 = -PI + 2.0 * PI * f64::from(tb + 1) / f64::from(tbins);
                let x = [f64::from(i) * RES, f64::from(i + 1) * RES];
                let y = [f64::from(j) * RES, f64::from(j + 1) * RES];
                expected[ci * tbins as usize + tb as usize] = integrate(&s, q, x, y, [t0, t1]);
            }
        }
        let n = 300_000;
        let mut counts = vec![0u64; expected.len()];
        for _ in 0..n {
            let p = s.sample_prepared(q, &mut rng);
            assert!(s.support().contains(p.x, p.y), "sample {p:?} outside the free space");
            assert!(s.log_density_prepared(q, &p).is_finite(), "sample {p:?} where the density is zero");
            let i = index(p.x, p.y, p.theta).unwrap_or_else(|| panic!("sample {p:?} outside every box"));
            counts[i] += 1;
        }
        // χ² over bins with an expected count of at least 5; the rest pooled into one bin.
        let (mut chi2, mut df, mut pool_e, mut pool_c) = (0.0, 0usize, 0.0, 0u64);
        for (&e, &c) in expected.iter().zip(&counts) {
            let e = e * n as f64;
            if e == 0.0 {
                assert_eq!(c, 0, "samples in a bin of zero probability");
            } else if e >= 5.0 {
                chi2 += (c as f64 - e).powi(2) / e;
                df += 1;
            } else {
                pool_e += e;
                pool_c += c;
            }
        }
        if pool_e > 0.0 {
            chi2 += (pool_c as f64 - pool_e).powi(2) / pool_e;
            df += 1;
        }
        let df = (df - 1) as f64;
        // Wilson–Hilferty: χ²_df exceeds this bound with probability about 1e-5.
        let z = 4.26;
        let bound = df * (1.0 - 2.0 / (9.0 * df) + z * (2.0 / (9.0 * df)).sqrt()).powi(3);
        println!("query {k}: χ² = {chi2:.0} with {df} degrees of freedom (bound {bound:.0})");
        assert!(chi2 < bound, "query {k}: χ² = {chi2} with {df} degrees of freedom");
    }
}

#[test]
fn the_spatial_index_gives_the_brute_force_density() {
    let s = sampler(3, true);
    let mut rng = Rng::seed_from_u64(8);
    for q in queries(&s) {
        assert!(q.index_len() <= 4 * q.boxes().len());
        for i in 0..20_000 {
            // Half near a box (often on its faces' neighbourhood), half anywhere in the map.
            let p = if i % 2 == 0 {
                let b = &q.boxes()[rng.random_range(0..q.boxes().len())];
                let u = |rng: &mut Rng| 2.4 * rng.random::<f64>() - 1.2;
                Pose2::new(
                    b.centre[0] + b.half_width * u(&mut rng),
                    b.centre[1] + b.half_width * u(&mut rng),
                    b.centre[2] + b.half_heading * u(&mut rng),
                )
            } else {
                Pose2::new(4.2 * rng.random::<f64>() - 0.1, 3.2 * rng.random::<f64>() - 0.1, 7.0 * rng.random::<f64>())
            };
            let (a, b) = (s.density_prepared(&q, &p), s.density_brute_force(&q, &p));
            assert_eq!(a.to_bits(), b.to_bits(), "{p:?}: index {a}, brute force {b}");
        }
    }
    let q = &queries(&s)[0];
    for p in [Pose2::new(f64::NAN, 1.0, 0.0), Pose2::new(-50.0, 1.0, 0.0), Pose2::new(1.0, 1e12, 0.0)] {
        assert_eq!(s.log_density_prepared(q, &p), f64::NEG_INFINITY);
    }
}

#[test]
fn boxes_are_centred_on_the_nearest_training_poses() {
    let s = sampler(4, false);
    let mut rng = Rng::seed_from_u64(4);
    let truth = Pose2::new(1.0, 1.0, 0.3);
    let q = s.prepare(&features_of(&truth, &mut rng)).unwrap();
    // The nearest training poses cluster round the truth: features carry position to ±0.15 m.
    let near = q
        .boxes()
        .iter()
        .filter(|b| {
            (b.centre[0] - truth.x).hypot(b.centre[1] - truth.y) < 0.6
                && angle_diff(b.centre[2], truth.theta).abs() < 1.2
        })
        .count();
    assert!(near * 2 > q.boxes().len(), "{near} of {} boxes near the truth", q.boxes().len());
    // 25 boxes of the first shape and 80 of the second (the first 25 tuples carry both).
    assert_eq!(q.boxes().len(), 105);
    assert!(q.radius() > 0.0);
    let draws: Vec<Pose2> = (0..2000).map(|_| s.sample_prepared(&q, &mut rng)).collect();
    let close = draws.iter().filter(|p| (p.x - truth.x).hypot(p.y - truth.y) < 0.6).count();
    assert!(close > 1000, "{close} of 2000 draws within 0.6 m");
}

#[test]
fn a_build_does_not_depend_on_the_thread_count() {
    let build =
        |threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| sampler(6, true));
    assert_eq!(build(1), build(2));
}

#[test]
fn bad_configurations_and_queries_are_refused() {
    let free = room();
    let base = config();
    let cases: Vec<(&str, NeighbourSamplerConfig)> = vec![
        ("feature_dim", NeighbourSamplerConfig { feature_dim: 0, ..base.clone() }),
        ("scales", NeighbourSamplerConfig { scales: vec![], ..base.clone() }),
        (
            "scales.share",
            NeighbourSamplerConfig { scales: vec![NeighbourScale { share: 0.5, ..base.scales[0] }], ..base.clone() },
        ),
        (
            "scales.half_heading",
            NeighbourSamplerConfig {
                scales: vec![NeighbourScale { half_heading: 4.0, share: 1.0, ..base.scales[0] }],
                ..base.clone()
            },
        ),
        ("feature_cap", NeighbourSamplerConfig { feature_cap: f64::NAN, ..base.clone() }),
        ("rank_knots", NeighbourSamplerConfig { rank_knots: 1, ..base.clone() }),
    ];
    for (field, c) in cases {
        match NeighbourSamplerBuilder::new(c, free.clone()) {
            Err(LearnedError::Config(e)) => assert!(e.field.starts_with(field), "{field}: {e}"),
            other => panic!("{field}: expected a config error, got {other:?}"),
        }
    }
    let mut b = NeighbourSamplerBuilder::new(base, free).unwrap();
    assert!(matches!(b.add(&[1.0], Pose2::IDENTITY, 1.0), Err(LearnedError::Features(FeatureError::Dimension { .. }))));
    b.add(&[1.0, f64::NAN, 0.0], Pose2::new(1.0, 1.0, 0.0), 1.0).unwrap();
    b.add(&[1.0, 1.0, 0.0], Pose2::new(1.0, 1.0, 0.0), 0.0).unwrap();
    b.add(&[1.0, 1.0, 0.0], Pose2::new(0.05, 0.05, 0.0), 1.0).unwrap(); // in the outer wall
    b.add(&[1.0, 1.0, 0.0], Pose2::new(9.0, 1.0, 0.0), 1.0).unwrap(); // off the map
    assert!(b.is_empty());
    assert!(matches!(b.build(), Err(LearnedError::NoTrainingData { added: 4, dropped: 4 })));
    let s = sampler(7, false);
    assert!(matches!(s.prepare(&[1.0, 2.0]), Err(FeatureError::Dimension { expected: 3, got: 2 })));
    assert!(matches!(s.prepare(&[1.0, f64::INFINITY, 0.0]), Err(FeatureError::NonFinite { index: 1, .. })));
}

const FP: Fingerprints = Fingerprints { map: 0x1111_2222_3333_4444, features: 0x5555_6666_7777_8888 };

fn bytes_of(s: &NeighbourSampler) -> Vec<u8> {
    let mut out = Vec::new();
    save(&mut out, s, FP).unwrap();
    out
}

fn load(bytes: &[u8], fp: Fingerprints) -> Result<NeighbourSampler, PersistError> {
    load_sampler(bytes, fp)
}

#[test]
fn round_trip_gives_an_identical_sampler() {
    for weighted in [false, true] {
        let s = sampler(8, weighted);
        let bytes = bytes_of(&s);
        assert_eq!(read_header(&bytes[..]).unwrap(), (FP, 3));
        let back = load(&bytes, FP).unwrap();
        assert_eq!(back, s);
        let (mut r1, mut r2) = (Rng::seed_from_u64(1), Rng::seed_from_u64(1));
        for (qa, qb) in queries(&s).iter().zip(&queries(&back)) {
            assert_eq!(qa, qb);
            for _ in 0..200 {
                let (a, b) = (s.sample_prepared(qa, &mut r1), back.sample_prepared(qb, &mut r2));
                assert_eq!(a, b);
                assert_eq!(s.log_density_prepared(qa, &a).to_bits(), back.log_density_prepared(qb, &b).to_bits());
            }
        }
        // One byte per feature and six per pose, plus the rank tables, the free space and the header.
        let tuples = s.len();
        assert!(bytes.len() < tuples * (3 + 6) + (if weighted { 4 * tuples } else { 0 }) + 3 * 513 * 8 + 2000);
    }
}

#[test]
fn a_loaded_sampler_holds_no_more_memory_than_the_built_one() {
    // Arrays of more than a mebibyte, which decoding grows by doubling.
    let free = room();
    let mut b = NeighbourSamplerBuilder::new(NeighbourSamplerConfig::new(16, 10), free.clone()).unwrap();
    let mut rng = Rng::seed_from_u64(4);
    for _ in 0..80_000 {
        let [x, y] = free.sample(&mut rng);
        let features: Vec<f64> = (0..16).map(|_| rng.random::<f64>()).collect();
        b.add(&features, Pose2::new(x, y, 0.0), 1.0).unwrap();
    }
    let s = b.build().unwrap();
    let back = load(&bytes_of(&s), FP).unwrap();
    assert_eq!(back, s);
    assert!(
        back.memory_bytes() <= s.memory_bytes(),
        "loaded {} bytes, built {}",
        back.memory_bytes(),
        s.memory_bytes()
    );
}

#[test]
fn stale_and_foreign_files_are_refused() {
    let bytes = bytes_of(&sampler(9, false));
    match load(&bytes, Fingerprints { map: 7, ..FP }) {
        Err(PersistError::FingerprintMismatch { which: FingerprintKind::Map, expected: 7, found }) => {
            assert_eq!(found, FP.map)
        }
        other => panic!("expected a map fingerprint mismatch, got {other:?}"),
    }
    assert!(matches!(
        load(&bytes, Fingerprints { features: 8, ..FP }),
        Err(PersistError::FingerprintMismatch { which: FingerprintKind::Features, expected: 8, .. })
    ));
    // A grid sampler's file is another kind.
    let mut b = bytes.clone();
    b[28] = 1;
    assert!(matches!(load(&b, FP), Err(PersistError::WrongKind { expected: 3, found: 1 })));
    assert!(matches!(mcl_density_tree::load(&bytes[..], FP), Err(PersistError::WrongKind { expected: 1, found: 3 })));
}

#[test]
fn truncated_and_corrupted_files_are_errors() {
    let bytes = bytes_of(&sampler(10, true));
    for len in (0..bytes.len()).step_by(97).chain(bytes.len() - 3..bytes.len()) {
        let err = load(&bytes[..len], FP).unwrap_err();
        assert!(matches!(err, PersistError::Truncated { .. } | PersistError::BadMagic { .. }), "{len}: {err}");
    }
    let mut rng = Rng::seed_from_u64(2);
    for _ in 0..300 {
        let mut b = bytes.clone();
        let i = rng.random_range(0..b.len());
        b[i] ^= 1 << rng.random_range(0..8);
        assert!(load(&b, FP).is_err(), "flipped byte {i} was accepted");
    }
}

#[test]
fn corrupt_payloads_with_valid_checksums_never_panic() {
    let bytes = bytes_of(&sampler(11, true));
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
    for trial in 0..2000 {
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
        match load(&reseal(&p), FP) {
            Ok(t) => {
                // A payload that still decodes must be a usable sampler with an exact density.
                accepted += 1;
                let mut r = Rng::seed_from_u64(trial);
                if let Ok(q) = t.prepare(&[1.0, 1.0, 0.5]) {
                    for _ in 0..20 {
                        let x = t.sample_prepared(&q, &mut r);
                        assert!(
                            t.log_density_prepared(&q, &x).is_finite(),
                            "{:?} {x:?} {:?}",
                            t.config(),
                            t.support().bounds()
                        );
                        assert!(t.support().contains(x.x, x.y));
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
