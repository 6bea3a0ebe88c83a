//! The full filter update on real data, single thread, in a set-up other localisers can be run in too (the
//! comparison of docs/performance.md): the CSAIL map, one real 361-beam CSAIL scan with its corrected pose, nav2's
//! defaults (likelihood field with z_hit 0.5, z_rand 0.5, σ_hit 0.2 m, 2 m distance cap; the differential odometry
//! model with all alphas 0.2; resampling at every update), and two particle sets:
//!
//! - tracking: Gaussian around the scan's pose, σ 0.3 m, 0.3 m, 0.2 rad;
//! - global: uniform over the free cells.
//!
//! One update is predict (a 0.25 m forward odometry step, nav2's `update_min_d`) + correct + resample, from the
//! same initial set every time (criterion's batched setup builds it outside the timing). Groups:
//! `update/{60,361}/{tracking,global}/{1000,100000}`. Before criterion runs, each case prints the mean time of its
//! phases over 21 updates from the filter's own step timing (predict, correct, resample, in µs) and the correction
//! in ns per particle-beam.
//!
//! Run: `cargo bench -p mcl-localizer --bench update` (a filter such as `-- update/60/tracking` picks cases).

use criterion::{BatchSize, BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mcl_filter::{Algorithm, ParticleFilter, Pose2, StepContext};
use mcl_geometry::OccupancyGrid;
use mcl_localizer::laser::laser_model;
use mcl_localizer::params::LocalizationParams;
use mcl_logs::{CarmenConfig, read_carmen_file, read_join_file};
use mcl_motion::Odometry;
use mcl_sensors::learned::pose_bounds;
use mcl_sensors::{FreeSpaceUniform, RangeScan};
use std::hint::black_box;
use std::path::PathBuf;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn csail_map() -> OccupancyGrid {
    mcl_maps::load_ros_map(repo().join("fixtures/maps/csail.yaml")).expect("the CSAIL map of fixtures/maps").grid
}

/// A real CSAIL scan (the 200th of the fixture log) and its corrected pose in the map's frame (the rigid transform
/// between the corrected log's frame and the map's, φ = −130°, t = (49.8, 43.05) m, of data/maps/ALIGNMENT_derived.txt).
fn csail_scan() -> (RangeScan, Pose2) {
    let dir = repo().join("fixtures/logs/csail-406");
    let log = read_carmen_file(dir.join("mit-csail-406scans.clf.gz"), &CarmenConfig::default()).expect("CSAIL log");
    let join = read_join_file(dir.join("mit-csail-406scans-raw-vs-corrected.txt")).expect("CSAIL join file");
    let k = 200;
    let s = log.scans().nth(k).expect("scan 200");
    let scan = RangeScan {
        angle_min: s.angle_min,
        angle_increment: s.angle_increment,
        max_range: s.max_range,
        sensor_in_robot: s.laser_pose_in_robot,
        ranges: s.ranges.clone(),
    };
    let c = join.rows[k].corrected;
    let (phi, tx, ty) = ((-130.0f64).to_radians(), 49.8, 43.05);
    let (sp, cp) = phi.sin_cos();
    (scan, Pose2::new(cp * c.x - sp * c.y + tx, sp * c.x + cp * c.y + ty, c.theta + phi))
}

fn update(c: &mut Criterion) {
    let map = csail_map();
    let (scan, truth) = csail_scan();
    let uniform = FreeSpaceUniform::new(&map).expect("free space");
    let root = pose_bounds(&map);
    // nav2 `update_min_d`: the filter updates after 0.25 m of travel; the odometry moves the robot that far ahead.
    let ahead = truth.compose(&Pose2::new(0.25, 0.0, 0.0));
    let odometry = Odometry::new(truth, ahead);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a one-thread pool");
    let mut group = c.benchmark_group("update");
    group.sample_size(20);
    for beams in [60usize, 361] {
        for m in [1000usize, 100_000] {
            let params = LocalizationParams {
                algorithm: Some(Algorithm::Mcl),
                particles: m,
                max_beams: beams,
                ..LocalizationParams::default()
            };
            let config = params.filter_params().validate().expect("filter parameters");
            let motion = params.motion.validate().expect("motion parameters");
            let laser = laser_model(&params, &map, scan.max_range).expect("laser model");
            let ctx = StepContext::new(&motion, &laser, &uniform, root);
            for set in ["tracking", "global"] {
                let mut initial = ParticleFilter::new(config.clone(), 7);
                if set == "tracking" {
                    initial.init_gaussian(truth, 0.3, 0.2).expect("initial set");
                } else {
                    initial.init_from_proposal(&uniform);
                }
                let id = format!("{beams}/{set}/{m}");
                // The phases, from the filter's own timing (mean of 21 updates from the initial set).
                let (mut predict, mut correct, mut resample, mut total) = (0.0, 0.0, 0.0, 0.0);
                let runs = 21;
                pool.install(|| {
                    for _ in 0..runs {
                        let mut f = initial.clone();
                        let r = f.step(&ctx, &odometry, &scan).expect("an update");
                        predict += r.timing.predict_us;
                        correct += r.timing.correct_us;
                        resample += r.timing.resample_us;
                        total += r.timing.total_us;
                    }
                });
                let k = runs as f64;
                eprintln!(
                    "update/{id}: {:.1} µs per update (predict {:.1}, correct {:.1} = {:.2} ns per particle-beam, \
                     resample {:.1}; mean of {runs})",
                    total / k,
                    predict / k,
                    correct / k,
                    1e3 * correct / k / (m * beams) as f64,
                    resample / k
                );
                group.throughput(Throughput::Elements(m as u64));
                let size = if m > 10_000 { BatchSize::LargeInput } else { BatchSize::SmallInput };
                group.bench_function(BenchmarkId::from_parameter(&id), |b| {
                    pool.install(|| {
                        b.iter_batched(
                            || initial.clone(),
                            |mut f| {
                                black_box(f.step(&ctx, &odometry, &scan).expect("an update"));
                                f
                            },
                            size,
                        )
                    })
                });
            }
        }
    }
    group.finish();
}

criterion_group!(benches, update);
criterion_main!(benches);
