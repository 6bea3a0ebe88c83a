//! Belief-tree benchmark: rebuild from m weighted particles (copying, and in place on the caller's arrays as the
//! filter does), then 1000 density queries and 1000 samples, at m = 10³, 10⁴, 10⁵ (the target: building at most 15% of a Mixture-MCL update).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mcl_density_tree::{BeliefTree, BeliefTreeConfig, PoseBox, sample_in_box};
use mcl_geometry::Pose2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;

struct Particles {
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
    w: Vec<f64>,
}

/// A belief of three clusters in a 50 m × 30 m map (a multimodal global-localisation stage), random weights.
fn particles(m: usize, seed: u64) -> Particles {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let centres = [(10.0, 5.0, 0.3), (30.0, 20.0, -2.0), (45.0, 10.0, 3.0)];
    let mut p = Particles { x: Vec::new(), y: Vec::new(), theta: Vec::new(), w: Vec::new() };
    for i in 0..m {
        let (cx, cy, ct) = centres[i % 3];
        let g = |rng: &mut Xoshiro256PlusPlus| -> f64 { (0..4).map(|_| rng.random::<f64>() - 0.5).sum::<f64>() };
        p.x.push(cx + g(&mut rng));
        p.y.push(cy + g(&mut rng));
        p.theta.push(ct + 0.3 * g(&mut rng));
        p.w.push(rng.random::<f64>());
    }
    p
}

fn bench(c: &mut Criterion) {
    let root = PoseBox::planar(0.0, 50.0, 0.0, 30.0);
    let mut group = c.benchmark_group("belief_tree");
    for m in [1_000usize, 10_000, 100_000] {
        let p = particles(m, 42);
        let mut tree = BeliefTree::new(BeliefTreeConfig::default(), root).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let queries: Vec<Pose2> = (0..1000)
            .map(|i| {
                if i % 2 == 0 {
                    Pose2::new(p.x[i], p.y[i], p.theta[i])
                } else {
                    let q = sample_in_box(&root, &mut rng);
                    Pose2::new(q[0], q[1], q[2])
                }
            })
            .collect();
        group.bench_with_input(BenchmarkId::new("rebuild", m), &m, |b, _| {
            b.iter(|| tree.rebuild(black_box(&p.x), &p.y, &p.theta, &p.w).unwrap())
        });
        // In place, as the filter builds it: each iteration reorders the same copy further (the order only moves
        // the estimated medians a little; the work per build is the same).
        let (mut x, mut y, mut t, mut w) = (p.x.clone(), p.y.clone(), p.theta.clone(), p.w.clone());
        group.bench_with_input(BenchmarkId::new("rebuild_in_place", m), &m, |b, _| {
            b.iter(|| tree.rebuild_in_place(black_box(&mut x), &mut y, &mut t, &mut w).unwrap())
        });
        tree.rebuild(&p.x, &p.y, &p.theta, &p.w).unwrap();
        group.bench_with_input(BenchmarkId::new("density_x1000", m), &m, |b, _| {
            b.iter(|| queries.iter().map(|q| tree.density(black_box(q))).sum::<f64>())
        });
        group.bench_with_input(BenchmarkId::new("sample_x1000", m), &m, |b, _| {
            b.iter(|| (0..1000).map(|_| tree.sample(&mut rng).x).sum::<f64>())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
