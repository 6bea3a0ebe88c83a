//! Learned samplers on synthetic data whose true conditional density is known: features are noisy functions of the
//! pose (f = (x, y) + Gaussian noise), so p(x | f ∈ cell) is a product of differences of normal CDFs. Checks that
//! samples concentrate where they should, that sampling matches `log_density` (χ² over leaves and over a grid),
//! that the density integrates to one, that every leaf is non-zero, the fallbacks, determinism, and the free-space
//! prior. Fixed seeds throughout.

use mcl_density_tree::sample_in_box;
use mcl_density_tree::{
    AxisSpec, Component, DirichletPrior, FallbackConfig, FallbackRule, FeatureError, FreeSpace, LearnedError,
    LearnedSampler, LearnedSamplerBuilder, LearnedSamplerConfig, MassLeaf, MassTreeConfig, PoseBox, PoseSampler,
    PriorSpread, QuerySource, SplitRule, TreeId,
};
use mcl_geometry::Pose2;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::PI;

type Rng = Xoshiro256PlusPlus;

const SIGMA: f64 = 0.3;

fn bounds() -> PoseBox {
    PoseBox::planar(0.0, 10.0, 0.0, 6.0)
}

fn axes() -> Vec<AxisSpec> {
    vec![AxisSpec::Uniform { min: 0.0, max: 10.0, bins: 20 }, AxisSpec::Uniform { min: 0.0, max: 6.0, bins: 12 }]
}

/// `n` synthetic tuples: pose uniform in the bounds, features (x, y) plus N(0, σ²) noise, weight one.
fn synthetic(n: usize, seed: u64) -> Vec<([f64; 2], Pose2)> {
    let mut rng = Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let p = sample_in_box(&bounds(), &mut rng);
            let nx: f64 = StandardNormal.sample(&mut rng);
            let ny: f64 = StandardNormal.sample(&mut rng);
            ([p[0] + SIGMA * nx, p[1] + SIGMA * ny], Pose2::new(p[0], p[1], p[2]))
        })
        .collect()
}

fn build(config: LearnedSamplerConfig, data: &[([f64; 2], Pose2)]) -> LearnedSampler {
    let mut b = LearnedSamplerBuilder::new(config).unwrap();
    for (f, p) in data {
        b.add(f, *p, 1.0).unwrap();
    }
    b.build().unwrap()
}

/// erf by Abramowitz & Stegun 7.1.26 (absolute error below 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t + 0.254_829_592)
            * t
            * (-x * x).exp();
    if x >= 0.0 { y } else { -y }
}

fn phi(z: f64) -> f64 {
    0.5 * (1.0 + erf(z / std::f64::consts::SQRT_2))
}

/// P(x ∈ [w0, w1] | f ∈ [a, b]) for x uniform on [0, len] and f = x + N(0, σ²) (midpoint rule).
fn window_probability(a: f64, b: f64, w0: f64, w1: f64, len: f64) -> f64 {
    let g = |x: f64| phi((b - x) / SIGMA) - phi((a - x) / SIGMA);
    let n = 20_000;
    let h = len / n as f64;
    let (mut inside, mut total) = (0.0, 0.0);
    for i in 0..n {
        let x = (i as f64 + 0.5) * h;
        let v = g(x);
        total += v;
        if x >= w0 && x < w1 {
            inside += v;
        }
    }
    inside / total
}

/// The probability a set of weighted trees gives to a box (exact, from the leaf tables).
fn box_mass(sampler: &LearnedSampler, components: &[(Component, f64)], b: &PoseBox) -> f64 {
    let mut m = 0.0;
    for &(c, w) in components {
        let Component::Tree(id) = c else {
            m += w * b.volume() / sampler.config().bounds.volume();
            continue;
        };
        for l in sampler.leaves(id) {
            let overlap: f64 =
                (0..3).map(|d| (l.bounds.max[d].min(b.max[d]) - l.bounds.min[d].max(b.min[d])).max(0.0)).product();
            m += w * l.density * overlap;
        }
    }
    m
}

#[test]
fn samples_concentrate_where_the_true_conditional_density_is() {
    // The tree's resolution is limited by the data per cell (833 here, 4167 with MCL_HEAVY_TESTS=1), and more so
    // when heading, which these features say nothing about, is split as often as position (θ scale 1 m/rad).
    let heavy = std::env::var("MCL_HEAVY_TESTS").is_ok_and(|v| v == "1");
    let data = synthetic(if heavy { 1_000_000 } else { 200_000 }, 1);
    for (split, theta_scale, tol) in [
        (SplitRule::Midpoint, 1.0, 0.25),
        (SplitRule::Median, 1.0, 0.25),
        (SplitRule::Midpoint, 0.1, 0.07),
        (SplitRule::Median, 0.1, 0.07),
    ] {
        let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
        cfg.tree.split = split;
        cfg.tree.theta_scale = theta_scale;
        let s = build(cfg, &data);
        let mut rng = Rng::seed_from_u64(2);
        for (fx, fy) in [(3.2, 2.7), (0.1, 5.9), (7.6, 1.3)] {
            let q = s.prepare(&[fx, fy]).unwrap();
            assert_eq!(q.source(), QuerySource::OwnCell);
            // The feature cell [a, b) × [c, d) and a 1 m × 1 m window around its centre.
            let (a, c) = ((fx / 0.5f64).floor() * 0.5, (fy / 0.5f64).floor() * 0.5);
            let (cx, cy) = ((a + 0.25).clamp(0.5, 9.5), (c + 0.25).clamp(0.5, 5.5));
            let truth = window_probability(a, a + 0.5, cx - 0.5, cx + 0.5, 10.0)
                * window_probability(c, c + 0.5, cy - 0.5, cy + 0.5, 6.0);
            let n = 20_000;
            let hits = (0..n)
                .filter(|_| {
                    let p = s.sample_prepared(&q, &mut rng);
                    (p.x - cx).abs() < 0.5 && (p.y - cy).abs() < 0.5
                })
                .count();
            let frac = hits as f64 / n as f64;
            let uniform = 1.0 / 60.0;
            let window = PoseBox { min: [cx - 0.5, cy - 0.5, -PI], max: [cx + 0.5, cy + 0.5, PI] };
            let tree_mass = box_mass(&s, q.components(), &window);
            let se = (frac * (1.0 - frac) / n as f64).sqrt();
            // Samples follow the tree's own mass; the tree follows the truth up to its leaf resolution.
            assert!((frac - tree_mass).abs() < 5.0 * se, "{split:?} f=({fx},{fy}): sampled {frac}, tree {tree_mass}");
            eprintln!("{split:?} {theta_scale} f=({fx},{fy}): sampled {frac}, tree {tree_mass}, truth {truth}");
            let tol = if heavy { 0.07 } else { tol };
            assert!((tree_mass - truth).abs() < tol, "{split:?} f=({fx},{fy}): tree {tree_mass}, truth {truth}");
            assert!(frac > 15.0 * uniform, "{split:?}: {frac} is not far above uniform {uniform}");
        }
    }
}

#[test]
fn importance_weighted_training_concentrates_too() {
    // The article's second route: readings with unknown pose, many uniform poses each weighted by p(o | x).
    let mut rng = Rng::seed_from_u64(3);
    let mut b = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(bounds(), axes())).unwrap();
    let truth = [(2.3, 4.1), (6.8, 0.9), (8.9, 3.3)];
    for &(tx, ty) in &truth {
        for _ in 0..200 {
            let (nx, ny): (f64, f64) = (StandardNormal.sample(&mut rng), StandardNormal.sample(&mut rng));
            let f = [tx + SIGMA * nx, ty + SIGMA * ny];
            for _ in 0..200 {
                let p = sample_in_box(&bounds(), &mut rng);
                let w = (-((f[0] - p[0]).powi(2) + (f[1] - p[1]).powi(2)) / (2.0 * SIGMA * SIGMA)).exp();
                b.add(&f, Pose2::new(p[0], p[1], p[2]), w).unwrap();
            }
        }
    }
    let s = b.build().unwrap();
    assert_eq!(s.stats().input.accepted + s.stats().input.bad_weight, 3 * 200 * 200);
    for &(tx, ty) in &truth {
        let q = s.prepare(&[tx, ty]).unwrap();
        let n = 10_000;
        let near = (0..n)
            .filter(|_| {
                let p = s.sample_prepared(&q, &mut rng);
                (p.x - tx).abs() < 0.75 && (p.y - ty).abs() < 0.75
            })
            .count() as f64
            / n as f64;
        assert!(near > 0.5, "truth ({tx},{ty}): only {near} of the samples within 0.75 m (uniform: 0.0375)");
    }
}

/// The leaf of a tree holding `p`, by brute force.
fn leaf_index(leaves: &[MassLeaf], root: &PoseBox, p: [f64; 3]) -> usize {
    let hits: Vec<usize> = (0..leaves.len())
        .filter(|&i| {
            let b = &leaves[i].bounds;
            (0..3).all(|d| p[d] >= b.min[d] && (p[d] < b.max[d] || (b.max[d] == root.max[d] && p[d] <= b.max[d])))
        })
        .collect();
    assert_eq!(hits.len(), 1, "{p:?} in {} leaves", hits.len());
    hits[0]
}

fn chi2_limit(df: usize) -> f64 {
    df as f64 + 5.0 * (2.0 * df as f64).sqrt()
}

#[test]
fn sampling_matches_the_density_over_leaves() {
    let data = synthetic(60_000, 4);
    for spread in [PriorSpread::Volume, PriorSpread::PerLeaf] {
        let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
        // A strong prior, so the low-probability leaves are tested too.
        cfg.prior = DirichletPrior { pseudo_count: 30.0, spread };
        let s = build(cfg, &data);
        let q = s.prepare(&[4.4, 2.2]).unwrap();
        let Component::Tree(id) = q.components()[0].0 else { panic!("expected a tree") };
        let leaves = s.leaves(id);
        let root = bounds();
        let n = 100_000;
        let mut counts = vec![0usize; leaves.len()];
        let mut rng = Rng::seed_from_u64(5);
        for _ in 0..n {
            let p = s.sample_prepared(&q, &mut rng);
            let l = leaf_index(&leaves, &root, [p.x, p.y, p.theta]);
            counts[l] += 1;
            // The density at a sample is the density of its leaf, exactly.
            let ld = s.log_density_prepared(&q, &p);
            assert_eq!(ld, leaves[l].density.ln());
        }
        let (mut chi2, mut bins, mut pool_e, mut pool_o) = (0.0, 0usize, 0.0, 0.0);
        for (l, leaf) in leaves.iter().enumerate() {
            let e = n as f64 * leaf.probability;
            if e < 5.0 {
                pool_e += e;
                pool_o += counts[l] as f64;
            } else {
                chi2 += (counts[l] as f64 - e).powi(2) / e;
                bins += 1;
            }
        }
        chi2 += (pool_o - pool_e).powi(2) / pool_e.max(1e-12);
        let df = bins;
        assert!(chi2 < chi2_limit(df), "{spread:?}: χ² {chi2:.1} with {df} degrees of freedom");
    }
}

#[test]
fn densities_integrate_to_one_and_every_leaf_is_positive() {
    let data = synthetic(50_000, 6);
    for spread in [PriorSpread::Volume, PriorSpread::PerLeaf] {
        for split in [SplitRule::Midpoint, SplitRule::Median] {
            let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
            cfg.prior = DirichletPrior { pseudo_count: 0.5, spread };
            cfg.tree.split = split;
            let s = build(cfg, &data);
            let root = bounds();
            let mut n_trees = 0;
            for (cell, _, _) in s.cells().collect::<Vec<_>>() {
                let id = s.cell_tree(cell).unwrap();
                let leaves = s.leaves(id);
                let total: f64 = leaves.iter().map(|l| l.probability).sum();
                let volume: f64 = leaves.iter().map(|l| l.bounds.volume()).sum();
                assert!((total - 1.0).abs() < 1e-9, "cell {cell}: leaf probabilities sum to {total}");
                assert!((volume / root.volume() - 1.0).abs() < 1e-9);
                assert!(leaves.iter().all(|l| l.probability > 0.0), "a leaf of cell {cell} has zero probability");
                let integral: f64 = leaves.iter().map(|l| l.density * l.bounds.volume()).sum();
                assert!((integral - 1.0).abs() < 1e-9);
                n_trees += 1;
            }
            assert_eq!(n_trees, s.cell_stats().cells_with_tree);
            // An independent check through `log_density` alone: E_uniform[q] · V = 1 (Monte Carlo, 5 s.e.).
            let mut rng = Rng::seed_from_u64(7);
            for f in [[1.2, 1.2], [9.9, 0.1], [5.0, 3.0]] {
                let q = s.prepare(&f).unwrap();
                let n = 200_000;
                let vals: Vec<f64> = (0..n)
                    .map(|_| {
                        let p = sample_in_box(&root, &mut rng);
                        s.log_density_prepared(&q, &Pose2::new(p[0], p[1], p[2])).exp() * root.volume()
                    })
                    .collect();
                let mean = vals.iter().sum::<f64>() / n as f64;
                let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
                let se = (var / n as f64).sqrt();
                assert!((mean - 1.0).abs() < 5.0 * se + 1e-6, "{spread:?} {split:?}: ∫q = {mean} ± {se}");
            }
        }
    }
}

#[test]
fn sparse_cells_fall_back_by_rule() {
    // Training data only for x < 5: cells with x ≥ 5 are empty.
    let data: Vec<_> = synthetic(80_000, 8).into_iter().filter(|(f, _)| f[0] < 5.0).collect();
    let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
    cfg.fallback = FallbackConfig { min_effective_samples: 50.0, rule: FallbackRule::Neighbours { max_radius: 2 } };
    let s = build(cfg.clone(), &data);
    let st = s.cell_stats();
    assert_eq!(st.cells_total, 240);
    assert_eq!(st.cells_with_tree + st.cells_sparse + st.cells_empty, st.cells_total);
    assert_eq!(st.tuples_in_tree_cells + st.tuples_in_sparse_cells, data.len() as u64);
    assert!(st.cells_empty >= 100, "{st:?}");
    // Just across the edge of the data: a mixture of the nearest populated cells.
    let q = s.prepare(&[5.2, 3.1]).unwrap();
    let QuerySource::Neighbours { radius: 1, cells } = q.source() else { panic!("got {:?}", q.source()) };
    assert!(cells >= 2 && cells as usize == q.components().len());
    assert!((q.components().iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-12);
    let q2 = s.prepare(&[5.7, 3.1]).unwrap();
    assert!(matches!(q2.source(), QuerySource::Neighbours { radius: 2, .. }), "{:?}", q2.source());
    // Far from the data: the union tree.
    let q3 = s.prepare(&[9.0, 3.0]).unwrap();
    assert_eq!(q3.source(), QuerySource::Union);
    assert_eq!(q3.components(), &[(Component::Tree(s.union_tree().unwrap()), 1.0)]);
    // The mixture's samples follow its density: χ² over a 10 × 6 × 4 grid with exact expected masses.
    chi2_over_grid(&s, &q, 9);

    cfg.fallback.rule = FallbackRule::Uniform;
    let u = build(cfg.clone(), &data);
    let qu = u.prepare(&[9.0, 3.0]).unwrap();
    assert_eq!(qu.source(), QuerySource::Uniform);
    assert!(u.union_tree().is_none());
    let p = Pose2::new(7.0, 2.0, 0.3);
    assert!((u.log_density_prepared(&qu, &p) + bounds().volume().ln()).abs() < 1e-12);
    chi2_over_grid(&u, &qu, 10);
    cfg.fallback.rule = FallbackRule::Union;
    let un = build(cfg, &data);
    assert_eq!(un.prepare(&[5.2, 3.1]).unwrap().source(), QuerySource::Union);
}

fn chi2_over_grid(s: &LearnedSampler, q: &mcl_density_tree::CellQuery, seed: u64) {
    let (gx, gy, gt) = (10usize, 6usize, 4usize);
    let n = 60_000;
    let mut counts = vec![0usize; gx * gy * gt];
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..n {
        let p = s.sample_prepared(q, &mut rng);
        let (i, j) = ((p.x as usize).min(gx - 1), (p.y as usize).min(gy - 1));
        let k = (((p.theta + PI) / (PI / 2.0)) as usize).min(gt - 1);
        counts[(i * gy + j) * gt + k] += 1;
    }
    let (mut chi2, mut df) = (0.0, 0usize);
    for i in 0..gx {
        for j in 0..gy {
            for k in 0..gt {
                let b = PoseBox {
                    min: [i as f64, j as f64, -PI + k as f64 * PI / 2.0],
                    max: [(i + 1) as f64, (j + 1) as f64, -PI + (k + 1) as f64 * PI / 2.0],
                };
                let e = n as f64 * box_mass(s, q.components(), &b);
                if e >= 5.0 {
                    chi2 += (counts[(i * gy + j) * gt + k] as f64 - e).powi(2) / e;
                    df += 1;
                }
            }
        }
    }
    assert!(chi2 < chi2_limit(df), "χ² {chi2:.1} with {df} bins");
}

#[test]
fn bad_features_and_configs_are_errors() {
    let s = build(LearnedSamplerConfig::new(bounds(), axes()), &synthetic(5_000, 11));
    assert!(matches!(s.prepare(&[1.0]), Err(FeatureError::Dimension { expected: 2, got: 1 })));
    assert!(matches!(s.prepare(&[1.0, f64::NAN]), Err(FeatureError::NonFinite { index: 1, .. })));
    // Values outside the axes are clamped to the edge bins.
    assert_eq!(s.prepare(&[-50.0, 1e9]).unwrap().cell(), s.grid().cell(&[0.0, 5.99]).unwrap());

    let mut b = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(bounds(), axes())).unwrap();
    assert!(matches!(b.add(&[1.0, 2.0, 3.0], Pose2::IDENTITY, 1.0), Err(LearnedError::Features(_))));
    b.add(&[1.0, f64::INFINITY], Pose2::new(1.0, 1.0, 0.0), 1.0).unwrap();
    b.add(&[1.0, 1.0], Pose2::new(1.0, 1.0, 0.0), f64::NAN).unwrap();
    b.add(&[1.0, 1.0], Pose2::new(1.0, 1.0, 0.0), 0.0).unwrap();
    b.add(&[1.0, 1.0], Pose2::new(11.0, 1.0, 0.0), 1.0).unwrap();
    assert!(b.is_empty());
    assert_eq!(b.clone().build(), Err(LearnedError::NoTrainingData { added: 4, dropped: 4 }));

    let mut bad = LearnedSamplerConfig::new(bounds(), axes());
    bad.tree.mass_threshold = 0.0;
    assert!(
        matches!(LearnedSamplerBuilder::new(bad), Err(LearnedError::Config(e)) if e.field == "tree.mass_threshold")
    );
    let mut bad = LearnedSamplerConfig::new(bounds(), axes());
    bad.prior.pseudo_count = 0.0;
    assert!(LearnedSamplerBuilder::new(bad).is_err());
    let mut bad = LearnedSamplerConfig::new(bounds(), vec![AxisSpec::Quantile { bins: 4 }; 12]);
    bad.fallback.rule = FallbackRule::Neighbours { max_radius: 3 };
    assert!(matches!(LearnedSamplerBuilder::new(bad), Err(LearnedError::NeighbourSearchTooLarge { .. })));
    let bad = LearnedSamplerConfig::new(PoseBox::planar(0.0, 0.0, 0.0, 1.0), axes());
    assert!(matches!(LearnedSamplerBuilder::new(bad), Err(LearnedError::BadBounds(_))));
    let mut other = LearnedSamplerConfig::new(bounds(), axes());
    other.tree.max_depth = 5;
    let mut b1 = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(bounds(), axes())).unwrap();
    assert_eq!(b1.merge(LearnedSamplerBuilder::new(other).unwrap()), Err(LearnedError::MismatchedBuilders));
}

#[test]
fn builds_are_deterministic_across_threads_and_merges() {
    let data = synthetic(40_000, 12);
    let mut cfg =
        LearnedSamplerConfig::new(bounds(), vec![AxisSpec::Quantile { bins: 8 }, AxisSpec::Quantile { bins: 5 }]);
    cfg.tree.split = SplitRule::Median;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap().install(|| build(cfg.clone(), &data));
    let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap().install(|| build(cfg.clone(), &data));
    assert_eq!(one, two);
    // Tuples added to four builders and merged in order give the same sampler.
    let mut parts: Vec<LearnedSamplerBuilder> =
        (0..4).map(|_| LearnedSamplerBuilder::new(cfg.clone()).unwrap()).collect();
    for (k, chunk) in data.chunks(10_000).enumerate() {
        for (f, p) in chunk {
            parts[k].add(f, *p, 1.0).unwrap();
        }
    }
    let mut merged = parts.remove(0);
    for p in parts {
        merged.merge(p).unwrap();
    }
    assert_eq!(merged.build().unwrap(), one);
    // Quantile bins: every cell of the 8 × 5 grid got data.
    assert_eq!(one.grid().bins(), vec![8, 5]);
    assert_eq!(one.cell_stats().cells_empty, 0);
}

#[test]
fn free_space_prior_stays_in_free_space_and_exact() {
    // A 10 m × 6 m map at 0.5 m with a wall block x ∈ [4, 6), y ∈ [0, 4): occupied.
    let (w, h) = (20u32, 12u32);
    let free: Vec<bool> = (0..w * h).map(|i| !((8..12).contains(&(i % w)) && (i / w) < 8)).collect();
    let support = FreeSpace::from_mask([0.0, 0.0], 0.5, w, h, &free).unwrap();
    let area = support.area();
    assert!((area - (60.0 - 8.0)).abs() < 1e-9);
    let data: Vec<_> = synthetic(60_000, 13).into_iter().filter(|(_, p)| support.contains(p.x, p.y)).collect();
    let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
    cfg.fallback.rule = FallbackRule::Uniform;
    cfg.prior.pseudo_count = 20.0;
    let mut b = LearnedSamplerBuilder::new(cfg.clone()).unwrap().with_support(support.clone()).unwrap();
    for (f, p) in &data {
        b.add(f, *p, 1.0).unwrap();
    }
    let s = b.build().unwrap();
    // The uniform fallback draws only from free space, with density 1 / (area · 2π).
    let qu = s.prepare(&[5.0, 2.0]).unwrap();
    assert_eq!(qu.source(), QuerySource::Uniform);
    let mut rng = Rng::seed_from_u64(14);
    for _ in 0..5000 {
        let p = s.sample_prepared(&qu, &mut rng);
        assert!(support.contains(p.x, p.y));
        assert!((s.log_density_prepared(&qu, &p) + (area * 2.0 * PI).ln()).abs() < 1e-12);
    }
    assert_eq!(s.log_density_prepared(&qu, &Pose2::new(5.0, 1.0, 0.0)), f64::NEG_INFINITY);
    // A populated cell: tree leaves plus the free-space prior; it still integrates to one, and the prior share of
    // the mass inside the wall is zero.
    let q = s.prepare(&[2.2, 4.6]).unwrap();
    let Component::Tree(id) = q.components()[0].0 else { panic!("expected a tree") };
    let leaves = s.leaves(id);
    let tree_share: f64 = leaves.iter().map(|l| l.density * l.bounds.volume()).sum();
    let n = 100_000;
    let mut vals = Vec::with_capacity(n);
    for _ in 0..n {
        let p = sample_in_box(&bounds(), &mut rng);
        vals.push(s.log_density_prepared(&q, &Pose2::new(p[0], p[1], p[2])).exp() * bounds().volume());
    }
    let mean = vals.iter().sum::<f64>() / n as f64;
    let se = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n * (n - 1)) as f64).sqrt();
    assert!((mean - 1.0).abs() < 5.0 * se, "∫q = {mean} ± {se}");
    assert!(tree_share < 1.0 && tree_share > 0.9, "tree share {tree_share}");
    // Points inside the wall get no prior density: only data leaves (none reach this far from the query's mass).
    assert!(s.log_density_prepared(&q, &Pose2::new(5.0, 1.0, 0.0)).exp() < 1e-3);
    // A per-leaf prior cannot be restricted to free space.
    cfg.prior.spread = PriorSpread::PerLeaf;
    let b = LearnedSamplerBuilder::new(cfg).unwrap();
    assert_eq!(b.with_support(support).unwrap_err(), LearnedError::SupportNeedsVolumePrior);
}

#[test]
fn stats_count_leaves_nodes_and_memory() {
    let data = synthetic(100_000, 15);
    let mut cfg = LearnedSamplerConfig::new(bounds(), axes());
    cfg.tree = MassTreeConfig { mass_threshold: 0.02, ..Default::default() };
    let s = build(cfg, &data);
    let st = s.stats();
    assert_eq!(st.input.accepted, 100_000);
    assert_eq!(st.trees as u64, st.cells.cells_with_tree + 1);
    let leaves: usize = (0..st.trees as u32).map(|k| s.leaves(tree_id(&s, k)).len()).sum();
    assert_eq!(st.leaf_count, leaves);
    assert_eq!(st.node_count, 2 * st.leaf_count - st.trees);
    assert!(st.memory_bytes >= 12 * st.node_count && st.memory_bytes < 12 * st.node_count + 64 * st.trees + 4096);
    eprintln!("{st:?}; {:.1} bytes per leaf", st.memory_bytes as f64 / st.leaf_count as f64);
}

fn tree_id(s: &LearnedSampler, k: u32) -> TreeId {
    let cells: Vec<u64> = s.cells().map(|c| c.0).collect();
    match cells.get(k as usize) {
        Some(&c) => s.cell_tree(c).unwrap(),
        None => s.union_tree().unwrap(),
    }
}
