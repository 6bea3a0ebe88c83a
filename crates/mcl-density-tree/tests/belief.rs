//! Belief-tree properties: the density integrates to one and tiles the root box, leaf masses equal the summed weight
//! of the points inside them (brute force), the tree follows a known density, it is positive everywhere, and its
//! samples follow its density (χ² over the leaves). Fixed seeds throughout.

use mcl_density_tree::{BeliefLeaf, BeliefTree, BeliefTreeConfig, PoseBox, sample_in_box};
use mcl_geometry::{Pose2, wrap_angle};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::PI;

type Rng = Xoshiro256PlusPlus;

#[derive(Clone, Default)]
struct Points {
    x: Vec<f64>,
    y: Vec<f64>,
    t: Vec<f64>,
    w: Vec<f64>,
}

impl Points {
    fn push(&mut self, x: f64, y: f64, t: f64, w: f64) {
        self.x.push(x);
        self.y.push(y);
        self.t.push(t);
        self.w.push(w);
    }
    fn build(&self, cfg: BeliefTreeConfig, root: PoseBox) -> BeliefTree {
        BeliefTree::build(cfg, root, &self.x, &self.y, &self.t, &self.w).unwrap()
    }
}

fn root() -> PoseBox {
    PoseBox::planar(0.0, 10.0, 0.0, 6.0)
}

/// Two clusters and a sprinkle of uniform points, with random weights.
fn clusters(n: usize, seed: u64) -> Points {
    let mut rng = Rng::seed_from_u64(seed);
    let mut p = Points::default();
    for i in 0..n {
        let g = |rng: &mut Rng| (0..3).map(|_| rng.random::<f64>() - 0.5).sum::<f64>();
        match i % 5 {
            0 | 1 => p.push(2.0 + 0.5 * g(&mut rng), 4.0 + 0.5 * g(&mut rng), 1.0 + 0.3 * g(&mut rng), rng.random()),
            2 | 3 => p.push(7.0 + g(&mut rng), 1.5 + 0.3 * g(&mut rng), -2.0 + g(&mut rng), rng.random()),
            _ => p.push(
                10.0 * rng.random::<f64>(),
                6.0 * rng.random::<f64>(),
                PI * (2.0 * rng.random::<f64>() - 1.0),
                0.1,
            ),
        }
    }
    p
}

/// Whether `p` lies in `leaf` under the tree's convention: `[min, max)` along every axis, closed at the root's
/// upper faces.
fn in_leaf(leaf: &PoseBox, root: &PoseBox, p: [f64; 3]) -> bool {
    (0..3).all(|d| p[d] >= leaf.min[d] && (p[d] < leaf.max[d] || (leaf.max[d] == root.max[d] && p[d] <= root.max[d])))
}

/// The leaf holding `p`, found by brute force over all leaves; exactly one must hold it.
fn leaf_of(leaves: &[BeliefLeaf], root: &PoseBox, p: [f64; 3]) -> usize {
    let hits: Vec<usize> = (0..leaves.len()).filter(|&i| in_leaf(&leaves[i].bounds, root, p)).collect();
    assert_eq!(hits.len(), 1, "point {p:?} lies in {} leaves", hits.len());
    hits[0]
}

/// The points as the tree sees them: θ wrapped, clamped into the root box, non-finite dropped, weights cleaned and
/// normalised (equal if none is positive).
fn cleaned(p: &Points, root: &PoseBox) -> Vec<([f64; 3], f64)> {
    let mut out = Vec::new();
    for i in 0..p.x.len() {
        let mut q = [p.x[i], p.y[i], wrap_angle(p.t[i])];
        if q.iter().any(|v| !v.is_finite()) {
            continue;
        }
        for (d, v) in q.iter_mut().enumerate() {
            *v = v.clamp(root.min[d], root.max[d]);
        }
        let w = if p.w[i].is_finite() && p.w[i] > 0.0 { p.w[i] } else { 0.0 };
        out.push((q, w));
    }
    let total: f64 = out.iter().map(|o| o.1).sum();
    let n = out.len() as f64;
    for o in &mut out {
        o.1 = if total > 0.0 { o.1 / total } else { 1.0 / n };
    }
    out
}

/// The checks every tree must pass: the leaves tile the root box, the density integrates to one, `density` agrees
/// with the leaf table at random points, the density is positive when the prior is, and (without smoothing) every
/// leaf's mass is `(1 − ε)` times the weight of the points inside it plus the prior's share of its volume.
fn check(tree: &BeliefTree, points: &Points, seed: u64) {
    let cfg = *tree.config();
    let root = *tree.root_box();
    let leaves = tree.leaves();
    assert_eq!(leaves.len(), tree.leaf_count());
    let volume: f64 = leaves.iter().map(|l| l.bounds.volume()).sum();
    assert!((volume / root.volume() - 1.0).abs() < 1e-9, "leaves cover {volume} of {}", root.volume());
    let integral: f64 = leaves.iter().map(|l| l.density * l.bounds.volume()).sum();
    assert!((integral - 1.0).abs() < 1e-9, "density integrates to {integral}");
    let weight: f64 = leaves.iter().map(|l| l.weight).sum();
    assert!((weight - 1.0).abs() < 1e-9, "leaf weights sum to {weight}");

    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..2000 {
        let p = sample_in_box(&root, &mut rng);
        let l = leaf_of(&leaves, &root, p);
        let d = tree.density(&Pose2 { x: p[0], y: p[1], theta: p[2] });
        assert_eq!(d, leaves[l].density, "density at {p:?}");
        if cfg.prior_weight > 0.0 {
            assert!(d >= cfg.prior_weight / root.volume() * (1.0 - 1e-12), "density {d} below the prior at {p:?}");
        }
    }
    if cfg.prior_weight > 0.0 {
        assert!(leaves.iter().all(|l| l.density > 0.0));
    }

    if cfg.smoothing == 0.0 {
        let pts = cleaned(points, &root);
        let mut mass = vec![0.0; leaves.len()];
        for (p, w) in &pts {
            mass[leaf_of(&leaves, &root, *p)] += w;
        }
        if pts.is_empty() {
            mass[0] = 1.0; // no usable point: a single leaf, uniform over the root box
        }
        let eps = cfg.prior_weight;
        for (l, leaf) in leaves.iter().enumerate() {
            let expected = (1.0 - eps) * mass[l] + eps * leaf.bounds.volume() / root.volume();
            let got = leaf.density * leaf.bounds.volume();
            assert!((got - expected).abs() < 1e-9, "leaf {l}: mass {got}, brute force {expected}");
            assert!((leaf.weight - mass[l]).abs() < 1e-9);
        }
    }
}

#[test]
fn density_is_a_density_for_many_configs() {
    let points = clusters(3000, 11);
    let mut n_configs = 0;
    for smoothing in [0.0, 0.3, 1.0] {
        for prior_weight in [0.0, 1e-3, 0.25] {
            for min_leaf_count in [1, 10, 100] {
                for min_leaf_weight in [0.0, 0.05] {
                    let cfg = BeliefTreeConfig {
                        min_leaf_count,
                        min_leaf_weight,
                        smoothing,
                        prior_weight,
                        ..Default::default()
                    };
                    let tree = points.build(cfg, root());
                    check(&tree, &points, n_configs);
                    n_configs += 1;
                }
            }
        }
    }
    // A shallow depth limit and a large heading scale change the shape, not the invariants.
    for (max_depth, theta_scale) in [(0u8, 1.0), (3, 1.0), (24, 10.0), (24, 0.01)] {
        let cfg = BeliefTreeConfig { max_depth, theta_scale, smoothing: 0.2, ..Default::default() };
        let tree = points.build(cfg, root());
        assert!(tree.depth() <= max_depth as usize);
        check(&tree, &points, 100 + max_depth as u64);
    }
}

#[test]
fn smoothed_density_integrates_on_a_grid() {
    // An independent check of `density` alone: a midpoint rule over a fine grid.
    let mut rng = Rng::seed_from_u64(3);
    let mut points = Points::default();
    for _ in 0..500 {
        let tri = |rng: &mut Rng| 0.5 * (rng.random::<f64>() + rng.random::<f64>());
        points.push(10.0 * tri(&mut rng), 6.0 * tri(&mut rng), PI * (2.0 * tri(&mut rng) - 1.0), rng.random());
    }
    let cfg = BeliefTreeConfig { smoothing: 0.4, ..Default::default() };
    let tree = points.build(cfg, root());
    let (nx, ny, nt) = (100, 60, 40);
    let mut sum = 0.0;
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nt {
                let p = Pose2::new(
                    (i as f64 + 0.5) * 0.1,
                    (j as f64 + 0.5) * 0.1,
                    -PI + (k as f64 + 0.5) * 2.0 * PI / nt as f64,
                );
                sum += tree.density(&p);
            }
        }
    }
    let integral = sum * root().volume() / (nx * ny * nt) as f64;
    assert!((integral - 1.0).abs() < 0.03, "grid integral {integral}");
}

#[test]
fn degenerate_inputs_still_give_densities() {
    let r = root();
    let mut cases: Vec<(&str, Points)> = Vec::new();
    let mut one = Points::default();
    one.push(3.0, 3.0, 0.5, 1.0);
    cases.push(("one particle", one));
    let mut same = Points::default();
    for _ in 0..500 {
        same.push(4.0, 2.0, -1.0, 2.0);
    }
    cases.push(("identical particles", same));
    let mut zero = clusters(300, 5);
    zero.w.iter_mut().for_each(|w| *w = 0.0);
    cases.push(("all-zero weights", zero));
    let mut nan = clusters(300, 6);
    for (i, w) in nan.w.iter_mut().enumerate() {
        if i % 3 == 0 {
            *w = f64::NAN;
        } else if i % 3 == 1 {
            *w = -1.0;
        }
    }
    cases.push(("NaN and negative weights", nan));
    let mut all_nan = clusters(100, 7);
    all_nan.w.iter_mut().for_each(|w| *w = f64::NAN);
    cases.push(("all NaN weights", all_nan));
    let mut outside = clusters(300, 8);
    for i in 0..outside.x.len() {
        if i % 4 == 0 {
            outside.x[i] += 20.0;
            outside.y[i] -= 15.0;
        }
    }
    cases.push(("particles outside the root box", outside));
    let mut wrap = Points::default();
    let mut rng = Rng::seed_from_u64(9);
    for i in 0..400 {
        let t = match i % 4 {
            0 => PI - 1e-9 * rng.random::<f64>(),
            1 => -PI + 1e-9 * rng.random::<f64>(),
            2 => 3.0 * PI,
            _ => -PI,
        };
        wrap.push(5.0 + rng.random::<f64>(), 3.0 + rng.random::<f64>(), t, 1.0);
    }
    cases.push(("headings near ±π", wrap));
    let mut bad_coords = clusters(200, 10);
    bad_coords.x[0] = f64::NAN;
    bad_coords.t[1] = f64::INFINITY;
    cases.push(("non-finite coordinates", bad_coords));
    cases.push(("no particles", Points::default()));

    for (name, pts) in &cases {
        for smoothing in [0.0, 0.5] {
            let cfg = BeliefTreeConfig { smoothing, ..Default::default() };
            let tree = pts.build(cfg, r);
            check(&tree, pts, 1);
            eprintln!("{name}: {} leaves, depth {}", tree.leaf_count(), tree.depth());
        }
    }

    // Identical particles: the tree isolates them in a small box that carries all their weight.
    let same = &cases[1].1;
    let tree = same.build(BeliefTreeConfig::default(), r);
    let at = tree.density(&Pose2::new(4.0, 2.0, -1.0));
    assert!(at > 1e3 / r.volume(), "density at the particles {at}");
    // No particles: the density is uniform over the box.
    let empty = cases.last().unwrap().1.build(BeliefTreeConfig::default(), r);
    assert_eq!(empty.leaf_count(), 1);
    assert!((empty.density(&Pose2::new(1.0, 1.0, 0.0)) - 1.0 / r.volume()).abs() < 1e-15);
}

#[test]
fn compact_cluster_leaves_the_rest_of_the_map_to_the_prior() {
    // A tracking belief: 1000 particles within 20 cm and 0.1 rad in a 10 m × 6 m map.
    let mut rng = Rng::seed_from_u64(12);
    let mut pts = Points::default();
    for _ in 0..1000 {
        pts.push(5.0 + 0.2 * rng.random::<f64>(), 3.0 + 0.2 * rng.random::<f64>(), 0.1 * rng.random::<f64>(), 1.0);
    }
    let cfg = BeliefTreeConfig::default();
    let tree = pts.build(cfg, root());
    let prior = cfg.prior_weight / root().volume();
    // Far from the cluster only the prior remains; on it the density is near the true 1 / (0.2 · 0.2 · 0.1).
    for far in [Pose2::new(0.5, 0.5, 0.0), Pose2::new(9.5, 5.5, 0.05), Pose2::new(5.1, 3.1, 2.0)] {
        assert!((tree.density(&far) - prior).abs() < 1e-12 * prior, "density at {far:?} is {}", tree.density(&far));
    }
    let at = tree.density(&Pose2::new(5.1, 3.1, 0.05));
    assert!(at > 0.25 * 250.0 && at < 4.0 * 250.0, "density on the cluster {at}, true 250");
}

/// The probability a tree gives to a box (exact, from the leaf table).
fn tree_mass(leaves: &[BeliefLeaf], b: &PoseBox) -> f64 {
    leaves
        .iter()
        .map(|l| {
            let overlap: f64 =
                (0..3).map(|d| (l.bounds.max[d].min(b.max[d]) - l.bounds.min[d].max(b.min[d])).max(0.0)).product();
            l.density * overlap
        })
        .sum()
}

#[test]
fn tree_follows_a_known_density_like_a_histogram() {
    // Points from a smooth known density (a product of triangular densities); the tree's mass over a coarse grid of
    // regions is compared with a histogram of a large independent sample of the same density.
    let r = root();
    let draw = |rng: &mut Rng| {
        let tri = |rng: &mut Rng, lo: f64, hi: f64| lo + (hi - lo) * 0.5 * (rng.random::<f64>() + rng.random::<f64>());
        [tri(rng, 0.0, 10.0), tri(rng, 0.0, 6.0), tri(rng, -PI, PI)]
    };
    let mut rng = Rng::seed_from_u64(21);
    let mut pts = Points::default();
    let n = 20_000;
    for _ in 0..n {
        let p = draw(&mut rng);
        pts.push(p[0], p[1], p[2], 1.0);
    }
    let tree = pts.build(BeliefTreeConfig { prior_weight: 0.0, ..Default::default() }, r);
    let leaves = tree.leaves();
    let (gx, gy, gt) = (5usize, 3usize, 4usize);
    let big = 200_000;
    let mut hist = vec![0usize; gx * gy * gt];
    for _ in 0..big {
        let p = draw(&mut rng);
        let i = ((p[0] / 2.0) as usize).min(gx - 1);
        let j = ((p[1] / 2.0) as usize).min(gy - 1);
        let k = (((p[2] + PI) / (PI / 2.0)) as usize).min(gt - 1);
        hist[(i * gy + j) * gt + k] += 1;
    }
    for i in 0..gx {
        for j in 0..gy {
            for k in 0..gt {
                let b = PoseBox {
                    min: [2.0 * i as f64, 2.0 * j as f64, -PI + k as f64 * PI / 2.0],
                    max: [2.0 * (i + 1) as f64, 2.0 * (j + 1) as f64, -PI + (k + 1) as f64 * PI / 2.0],
                };
                let m = tree_mass(&leaves, &b);
                let h = hist[(i * gy + j) * gt + k] as f64 / big as f64;
                // Sampling error of the tree's points and of the histogram, plus the smearing of leaves that cross a
                // region's faces (one leaf holds 10 of 20 000 points, so a region's rim carries little mass).
                let sd = (h * (1.0 - h) * (1.0 / n as f64 + 1.0 / big as f64)).sqrt();
                assert!((m - h).abs() < 5.0 * sd + 0.1 * h + 1e-3, "region ({i},{j},{k}): tree {m}, histogram {h}");
            }
        }
    }
}

/// χ² of `n_samples` tree samples against the leaf masses, bins with expected count below 5 pooled.
fn chi2_over_leaves(tree: &BeliefTree, n_samples: usize, seed: u64) -> (f64, usize) {
    let root = *tree.root_box();
    let leaves = tree.leaves();
    let mut counts = vec![0usize; leaves.len()];
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..n_samples {
        let s = tree.sample(&mut rng);
        counts[leaf_of(&leaves, &root, [s.x, s.y, s.theta])] += 1;
    }
    let mut chi2 = 0.0;
    let mut bins = 0;
    let (mut pool_e, mut pool_o) = (0.0, 0.0);
    for (l, leaf) in leaves.iter().enumerate() {
        let e = n_samples as f64 * leaf.density * leaf.bounds.volume();
        if e < 5.0 {
            pool_e += e;
            pool_o += counts[l] as f64;
        } else {
            chi2 += (counts[l] as f64 - e).powi(2) / e;
            bins += 1;
        }
    }
    if pool_e > 0.0 {
        chi2 += (pool_o - pool_e).powi(2) / pool_e;
        bins += 1;
    }
    (chi2, bins - 1)
}

#[test]
fn samples_follow_the_density() {
    let points = clusters(1500, 31);
    for (smoothing, prior_weight) in [(0.0, 1e-3), (0.5, 0.05), (1.0, 0.2)] {
        let cfg = BeliefTreeConfig { min_leaf_count: 20, smoothing, prior_weight, ..Default::default() };
        let tree = points.build(cfg, root());
        let (chi2, df) = chi2_over_leaves(&tree, 100_000, 41);
        // Mean df, standard deviation sqrt(2 df): five standard deviations.
        let limit = df as f64 + 5.0 * (2.0 * df as f64).sqrt();
        assert!(chi2 < limit, "smoothing {smoothing}: χ² {chi2:.1} with {df} degrees of freedom (limit {limit:.1})");
    }
}

#[test]
fn log_weights_rebuild_equals_linear_rebuild() {
    let points = clusters(800, 51);
    let cfg = BeliefTreeConfig::default();
    let a = points.build(cfg, root());
    let logw: Vec<f64> = points.w.iter().map(|w| w.ln() - 700.0).collect();
    let mut b = BeliefTree::new(cfg, root()).unwrap();
    b.rebuild_from_log_weights(&points.x, &points.y, &points.t, &logw).unwrap();
    let (la, lb) = (a.leaves(), b.leaves());
    assert_eq!(la.len(), lb.len());
    for (x, y) in la.iter().zip(&lb) {
        assert_eq!(x.bounds, y.bounds);
        assert!((x.weight - y.weight).abs() < 1e-12);
    }
    // All −∞ log weights: the samples count equally.
    b.rebuild_from_log_weights(&points.x, &points.y, &points.t, &vec![f64::NEG_INFINITY; points.x.len()]).unwrap();
    check(&b, &Points { w: vec![0.0; points.x.len()], ..points.clone() }, 3);
}

#[test]
fn rebuild_is_deterministic_and_batch_queries_agree() {
    let points = clusters(2000, 61);
    let cfg = BeliefTreeConfig { smoothing: 0.2, ..Default::default() };
    let mut t = points.build(cfg, root());
    let first = t.leaves();
    t.rebuild(&points.x, &points.y, &points.t, &points.w).unwrap();
    assert_eq!(first, t.leaves());
    let mut out = vec![0.0; points.x.len()];
    t.log_density_batch(&points.x, &points.y, &points.t, &mut out).unwrap();
    for (i, &v) in out.iter().enumerate() {
        assert_eq!(v, t.log_density(&Pose2::new(points.x[i], points.y[i], points.t[i])));
    }
    assert_eq!(t.log_density(&Pose2::new(-1.0, 0.0, 0.0)), f64::NEG_INFINITY);
    // A batch whose length is no multiple of the lanes, mixing poses inside, outside, NaN and unwrapped headings.
    let (mut xs, mut ys, mut ts) = (points.x[..11].to_vec(), points.y[..11].to_vec(), points.t[..11].to_vec());
    xs.extend([-1.0, f64::NAN, points.x[3]]);
    ys.extend([0.0, 0.0, points.y[3]]);
    ts.extend([0.0, 0.0, points.t[3] + 4.0 * std::f64::consts::PI]);
    let mut mixed = vec![0.0; xs.len()];
    t.log_density_batch(&xs, &ys, &ts, &mut mixed).unwrap();
    for (i, &v) in mixed.iter().enumerate() {
        assert_eq!(v.to_bits(), t.log_density(&Pose2::new(xs[i], ys[i], ts[i])).to_bits(), "pose {i}");
    }
    assert_eq!(mixed[11], f64::NEG_INFINITY);
    assert_eq!(mixed[12], f64::NEG_INFINITY);
    assert!(mixed[13].is_finite());
    assert!(t.log_density_batch(&points.x, &points.y, &points.t, &mut out[1..]).is_err());
}

#[test]
fn serialised_trees_round_trip_and_corrupt_ones_are_refused() {
    let points = clusters(700, 71);
    let t = points.build(BeliefTreeConfig::default(), root());
    let bytes = postcard::to_stdvec(&t).unwrap();
    let back: BeliefTree = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(t.leaves(), back.leaves());
    let mut rng = Rng::seed_from_u64(1);
    for _ in 0..100 {
        let p = sample_in_box(&root(), &mut rng);
        let q = Pose2::new(p[0], p[1], p[2]);
        assert_eq!(t.density(&q), back.density(&q));
    }
    // Flip bytes and truncate: decoding either fails or gives a structurally valid tree; it never panics.
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x5a;
        if let Ok(tree) = postcard::from_bytes::<BeliefTree>(&b) {
            let _ = tree.density(&Pose2::new(5.0, 3.0, 0.0));
            let _ = tree.sample(&mut rng);
        }
        assert!(postcard::from_bytes::<BeliefTree>(&bytes[..i]).is_err());
    }
}

#[test]
fn large_trees_do_not_depend_on_the_thread_count() {
    // Above 16 384 samples the two subtrees of a node grow in parallel; the layout must not change.
    let points = clusters(60_000, 81);
    let cfg = BeliefTreeConfig { smoothing: 0.1, ..Default::default() };
    let build_with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| points.build(cfg, root()))
    };
    let (one, two) = (build_with(1), build_with(2));
    assert_eq!(one.leaves(), two.leaves());
    check(&two, &points, 5);
    let mut r1 = Rng::seed_from_u64(2);
    let mut r2 = Rng::seed_from_u64(2);
    for _ in 0..1000 {
        assert_eq!(one.sample(&mut r1), two.sample(&mut r2));
    }
}
