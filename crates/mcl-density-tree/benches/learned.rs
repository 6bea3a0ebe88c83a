//! Learned-sampler benchmark: building from 10⁵ and 10⁶ synthetic training tuples (three features, a 10 × 12 × 10
//! grid, a 60 m × 40 m map), and per-reading costs: preparing a query, then 1000 samples and 1000 density
//! evaluations, for the grid sampler and for nearest-neighbour pools (K = 500).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mcl_density_tree::sample_in_box;
use mcl_density_tree::{
    AxisSpec, LearnedSampler, LearnedSamplerBuilder, LearnedSamplerConfig, PoolSamplerBuilder, PoolSamplerConfig,
    PoseBox, PoseSampler,
};
use mcl_geometry::Pose2;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;

fn bounds() -> PoseBox {
    PoseBox::planar(0.0, 60.0, 0.0, 40.0)
}

/// Features that depend on the pose in a multimodal way, as scan features do in a building.
fn features(p: [f64; 3], rng: &mut Xoshiro256PlusPlus) -> [f64; 3] {
    let n = |rng: &mut Xoshiro256PlusPlus| rng.random::<f64>() - 0.5;
    [(p[0] / 3.0).cos() + 0.2 * n(rng), (p[1] / 4.0 + p[2]).sin() + 0.2 * n(rng), (p[0] + p[1]) / 10.0 + 0.5 * n(rng)]
}

fn tuples(n: usize) -> Vec<([f64; 3], Pose2)> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    (0..n)
        .map(|_| {
            let p = sample_in_box(&bounds(), &mut rng);
            (features(p, &mut rng), Pose2::new(p[0], p[1], p[2]))
        })
        .collect()
}

fn grid_config() -> LearnedSamplerConfig {
    LearnedSamplerConfig::new(
        bounds(),
        vec![
            AxisSpec::Uniform { min: -1.1, max: 1.1, bins: 10 },
            AxisSpec::Uniform { min: -1.1, max: 1.1, bins: 12 },
            AxisSpec::Quantile { bins: 10 },
        ],
    )
}

fn build_grid(data: &[([f64; 3], Pose2)]) -> LearnedSampler {
    let mut b = LearnedSamplerBuilder::new(grid_config()).unwrap();
    b.reserve(data.len());
    for (f, p) in data {
        b.add(f, *p, 1.0).unwrap();
    }
    b.build().unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("learned_build");
    g.sample_size(10);
    for n in [100_000usize, 1_000_000] {
        let data = tuples(n);
        let s = build_grid(&data);
        let st = s.stats();
        eprintln!(
            "n = {n}: {} trees, {} leaves, {} nodes, {:.2} MB, {:.1} bytes per leaf, cells {:?}",
            st.trees,
            st.leaf_count,
            st.node_count,
            st.memory_bytes as f64 / 1e6,
            st.memory_bytes as f64 / st.leaf_count as f64,
            st.cells
        );
        g.bench_with_input(BenchmarkId::new("grid_add_and_build", n), &n, |b, _| {
            b.iter(|| build_grid(black_box(&data)))
        });
    }
    g.finish();

    let data = tuples(1_000_000);
    let grid = build_grid(&data);
    let mut pb = PoolSamplerBuilder::new(PoolSamplerConfig::new(bounds(), 3)).unwrap();
    for (f, p) in &data[..300_000] {
        pb.add(f, *p, 1.0).unwrap();
    }
    let pool = pb.build().unwrap();
    eprintln!("pool: {} tuples, {:.2} MB", pool.len(), pool.memory_bytes() as f64 / 1e6);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let readings: Vec<[f64; 3]> = (0..64).map(|_| features(sample_in_box(&bounds(), &mut rng), &mut rng)).collect();
    let poses: Vec<Pose2> = (0..1000)
        .map(|_| {
            let p = sample_in_box(&bounds(), &mut rng);
            Pose2::new(p[0], p[1], p[2])
        })
        .collect();
    let mut g = c.benchmark_group("learned_query");
    let mut k = 0;
    g.bench_function("grid_prepare", |b| {
        b.iter(|| {
            k = (k + 1) % readings.len();
            grid.prepare(black_box(&readings[k])).unwrap()
        })
    });
    let q = grid.prepare(&readings[0]).unwrap();
    let mut out = vec![Pose2::IDENTITY; 1000];
    g.bench_function("grid_sample_x1000", |b| b.iter(|| grid.sample_many(&q, &mut rng, &mut out)));
    g.bench_function("grid_log_density_x1000", |b| {
        b.iter(|| poses.iter().map(|p| grid.log_density_prepared(&q, p)).sum::<f64>())
    });
    g.bench_function("pool_prepare_k500_n300k", |b| {
        b.iter(|| {
            k = (k + 1) % readings.len();
            pool.prepare(black_box(&readings[k])).unwrap()
        })
    });
    let pq = pool.prepare(&readings[0]).unwrap();
    g.bench_function("pool_sample_x1000", |b| b.iter(|| pool.sample_many(&pq, &mut rng, &mut out)));
    g.bench_function("pool_log_density_x1000", |b| {
        b.iter(|| poses.iter().map(|p| pool.log_density_prepared(&pq, p)).sum::<f64>())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
