//! Benchmarks of the nearest-neighbour dual sampler trained with its defaults for the CSAIL map and laser (3 × 10⁵
//! simulated scans, 60 of 361 beams), queried with the real CSAIL scans of `fixtures/logs/csail-406/`:
//!
//! - `prepare`: features of a real scan, the 300 nearest training scans, their boxes and the spatial index;
//! - `sample`: one dual sample;
//! - `log_density` at the query's own dual samples (inside boxes, where Mixture-MCL weighs them) and at poses
//!   uniform over the free space (mostly outside every box).
//!
//! Training takes a few seconds before the measurements start. Run with
//! `cargo bench -p mcl-sensors --bench neighbour`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mcl_filter::{DualSampler, seeded};
use mcl_geometry::Pose2;
use mcl_sensors::learned::uniform_free_pose;
use mcl_sensors::{NeighbourDualConfig, RangeScan, ScanGeometry, free_space_of, train_neighbour_dual};
use std::hint::black_box;

fn csail_scans() -> (mcl_geometry::OccupancyGrid, Vec<RangeScan>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures");
    let map = mcl_maps::load_ros_map(root.join("maps/csail.yaml")).expect("CSAIL map fixture").grid;
    let log = mcl_logs::read_carmen_file(
        root.join("logs/csail-406/mit-csail-406scans.clf.gz"),
        &mcl_logs::CarmenConfig::default(),
    )
    .expect("CSAIL scan fixture");
    let scans = log
        .scans()
        .map(|s| RangeScan {
            angle_min: s.angle_min,
            angle_increment: s.angle_increment,
            max_range: s.max_range,
            sensor_in_robot: s.laser_pose_in_robot,
            ranges: s.ranges.clone(),
        })
        .collect();
    (map, scans)
}

fn benches(c: &mut Criterion) {
    let (map, scans) = csail_scans();
    let config = NeighbourDualConfig::new(ScanGeometry::of_scan(&scans[0]), scans[0].max_range, 3);
    let (dual, _) = train_neighbour_dual(&map, &config).expect("training");
    let free = free_space_of(&map).unwrap();
    let mut g = c.benchmark_group("neighbour_dual_csail");
    let mut k = 0;
    g.bench_function("prepare (real scan)", |b| {
        b.iter(|| {
            k = (k + 37) % scans.len();
            black_box(dual.prepare(&scans[k]))
        })
    });
    let prepared: Vec<_> = scans.iter().step_by(20).map(|s| dual.prepare(s).expect("a usable scan")).collect();
    let mut rng = seeded(2);
    let mut j = 0;
    g.throughput(Throughput::Elements(1));
    g.bench_function("sample", |b| {
        b.iter(|| {
            j = (j + 1) % prepared.len();
            black_box(dual.sample(&prepared[j], &mut rng))
        })
    });
    // Points to evaluate: 1000 dual samples of each prepared scan, and 1000 uniform free poses.
    let own: Vec<Vec<Pose2>> = prepared.iter().map(|p| (0..1000).map(|_| dual.sample(p, &mut rng)).collect()).collect();
    let uniform: Vec<Pose2> = (0..1000).map(|_| uniform_free_pose(&free, &mut rng)).collect();
    g.throughput(Throughput::Elements(1000));
    g.bench_function("log_density x1000 (own samples)", |b| {
        b.iter(|| {
            j = (j + 1) % prepared.len();
            let p = &prepared[j];
            black_box(own[j].iter().map(|x| dual.log_density(p, x).unwrap_or(f64::NAN)).sum::<f64>())
        })
    });
    g.bench_function("log_density x1000 (uniform poses)", |b| {
        b.iter(|| {
            j = (j + 1) % prepared.len();
            let p = &prepared[j];
            black_box(uniform.iter().map(|x| dual.log_density(p, x).unwrap_or(f64::NAN)).sum::<f64>())
        })
    });
    g.finish();
}

criterion_group!(neighbour, benches);
criterion_main!(neighbour);
