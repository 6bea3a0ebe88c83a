//! Nearest-neighbour pool samplers on the synthetic data of `tests/learned.rs` (features = position + Gaussian
//! noise): concentration near the analytic conditional, sampling against the exact density (χ² over leaves), the
//! density's normalisation, and persistence under their own file kind.

use mcl_density_tree::persist::load_sampler;
use mcl_density_tree::sample_in_box;
use mcl_density_tree::{
    FeatureError, Fingerprints, LearnedError, PersistError, PoolSampler, PoolSamplerBuilder, PoolSamplerConfig,
    PoseBox, PoseSampler, save,
};
use mcl_geometry::Pose2;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

type Rng = Xoshiro256PlusPlus;
const SIGMA: f64 = 0.3;

fn bounds() -> PoseBox {
    PoseBox::planar(0.0, 10.0, 0.0, 6.0)
}

fn pool(n: usize, seed: u64, k: u32) -> PoolSampler {
    let mut cfg = PoolSamplerConfig::new(bounds(), 2);
    cfg.pool_size = k;
    let mut b = PoolSamplerBuilder::new(cfg).unwrap();
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..n {
        let p = sample_in_box(&bounds(), &mut rng);
        let (nx, ny): (f64, f64) = (StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng));
        b.add(&[p[0] + SIGMA * nx, p[1] + SIGMA * ny], Pose2::new(p[0], p[1], p[2]), 1.0).unwrap();
    }
    b.build().unwrap()
}

/// Standard normal CDF through erf (Abramowitz & Stegun 7.1.26).
fn phi(z: f64) -> f64 {
    let x = z / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t + 0.254_829_592)
            * t
            * (-x * x).exp();
    0.5 * (1.0 + if x >= 0.0 { y } else { -y })
}

#[test]
fn pooled_samples_concentrate_near_the_truth() {
    let s = pool(200_000, 1, 500);
    let mut rng = Rng::seed_from_u64(2);
    for (fx, fy) in [(3.0, 3.0), (0.4, 5.5), (8.8, 1.1)] {
        let q = s.prepare(&[fx, fy]).unwrap();
        assert!(q.effective_samples() > 499.0 && q.radius() > 0.0);
        let (cx, cy) = (f64::clamp(fx, 0.5, 9.5), f64::clamp(fy, 0.5, 5.5));
        // p(x | f) for an exact feature: a normal around f cut to the box; the pool blurs f by its radius.
        let axis = |c: f64, f: f64, len: f64| {
            let z = |v: f64| (v - f) / SIGMA;
            (phi(z(c + 0.5)) - phi(z(c - 0.5))) / (phi(z(len)) - phi(z(0.0)))
        };
        let truth = axis(cx, fx, 10.0) * axis(cy, fy, 6.0);
        let n = 20_000;
        let hits = (0..n)
            .filter(|_| {
                let p = s.sample_prepared(&q, &mut rng);
                (p.x - cx).abs() < 0.5 && (p.y - cy).abs() < 0.5
            })
            .count();
        let frac = hits as f64 / n as f64;
        eprintln!("pool f=({fx},{fy}): sampled {frac}, truth {truth}, radius {}", q.radius());
        assert!((frac - truth).abs() < 0.25, "f=({fx},{fy}): sampled {frac}, truth {truth}");
        assert!(frac > 15.0 / 60.0, "f=({fx},{fy}): {frac} not far above uniform");
    }
}

#[test]
fn pooled_density_is_exact_and_normalised() {
    let s = pool(50_000, 3, 300);
    let q = s.prepare(&[6.0, 2.0]).unwrap();
    let leaves = s.leaves(&q);
    assert_eq!(leaves.len(), q.leaf_count());
    let total: f64 = leaves.iter().map(|l| l.probability).sum();
    assert!((total - 1.0).abs() < 1e-9);
    assert!(leaves.iter().all(|l| l.probability > 0.0));
    let root = bounds();
    let n = 60_000;
    let mut counts = vec![0usize; leaves.len()];
    let mut rng = Rng::seed_from_u64(4);
    for _ in 0..n {
        let p = s.sample_prepared(&q, &mut rng);
        let v = [p.x, p.y, p.theta];
        let l = (0..leaves.len())
            .find(|&i| {
                let b = &leaves[i].bounds;
                (0..3).all(|d| v[d] >= b.min[d] && (v[d] < b.max[d] || (b.max[d] == root.max[d] && v[d] <= b.max[d])))
            })
            .unwrap();
        counts[l] += 1;
        assert_eq!(s.log_density_prepared(&q, &p), leaves[l].density.ln());
    }
    let (mut chi2, mut df, mut pe, mut po) = (0.0, 0usize, 0.0, 0.0);
    for (l, leaf) in leaves.iter().enumerate() {
        let e = n as f64 * leaf.probability;
        if e < 5.0 {
            pe += e;
            po += counts[l] as f64;
        } else {
            chi2 += (counts[l] as f64 - e).powi(2) / e;
            df += 1;
        }
    }
    chi2 += (po - pe).powi(2) / pe.max(1e-12);
    assert!(chi2 < df as f64 + 5.0 * (2.0 * df as f64).sqrt(), "χ² {chi2:.1} with {df} degrees of freedom");
}

#[test]
fn pool_files_round_trip_and_bad_input_is_refused() {
    let s = pool(5_000, 5, 100);
    let fp = Fingerprints { map: 1, features: 2 };
    let mut bytes = Vec::new();
    save(&mut bytes, &s, fp).unwrap();
    let back: PoolSampler = load_sampler(&bytes[..], fp).unwrap();
    assert_eq!(back, s);
    let (q1, q2) = (s.prepare(&[2.0, 2.0]).unwrap(), back.prepare(&[2.0, 2.0]).unwrap());
    assert_eq!(q1, q2);
    let (mut r1, mut r2) = (Rng::seed_from_u64(6), Rng::seed_from_u64(6));
    for _ in 0..100 {
        assert_eq!(s.sample_prepared(&q1, &mut r1), back.sample_prepared(&q2, &mut r2));
    }
    // A pool file is not a grid-sampler file.
    assert!(matches!(mcl_density_tree::load(&bytes[..], fp), Err(PersistError::WrongKind { expected: 1, found: 2 })));
    for len in [0, 10, 44, 45, bytes.len() / 2, bytes.len() - 1] {
        assert!(load_sampler::<PoolSampler, _>(&bytes[..len], fp).is_err());
    }
    assert!(matches!(s.prepare(&[1.0, 2.0, 3.0]), Err(FeatureError::Dimension { expected: 2, got: 3 })));
    assert!(matches!(s.prepare(&[f64::NAN, 2.0]), Err(FeatureError::NonFinite { index: 0, .. })));
    let mut cfg = PoolSamplerConfig::new(bounds(), 2);
    cfg.pool_size = 0;
    assert!(matches!(PoolSamplerBuilder::new(cfg), Err(LearnedError::Config(_))));
    let empty = PoolSamplerBuilder::new(PoolSamplerConfig::new(bounds(), 2)).unwrap();
    assert!(matches!(empty.build(), Err(LearnedError::NoTrainingData { added: 0, dropped: 0 })));
}
