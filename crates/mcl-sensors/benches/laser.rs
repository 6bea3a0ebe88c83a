//! Laser model benchmarks (the targets are in docs/performance.md), single thread:
//!
//! - `beam_office/…` and `beam_csail/…`: the beam model with 60 beams over m = 1000 poses, expected ranges cast on
//!   line or read from a 360-bin range table (the article's 16.9× speed-up, §6.4), in the built-in office with a
//!   simulated scan and in the CSAIL map with a real scan, and from a 360-bin compressed table (`compressed`);
//!   `*_ranges_only` and `densities_only` split the cost;
//! - `likelihood_field/{60,360}/{tracking,global}/{1000,100000}`: the likelihood field on the CSAIL map with a real
//!   CSAIL scan, poses clustered around the scan's corrected pose (tracking) or spread over the free space
//!   (global);
//! - `lookup_only/...`: the same table look-ups from precomputed indices, the floor the likelihood field is
//!   compared with.
//!
//! Throughput is in beam evaluations (particles × beams), so criterion's "elem/s" inverts to ns per beam per
//! particle.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mcl_filter::{GaussianProposal, Poses, Proposal, SensorModel, seeded};
use mcl_geometry::{OccupancyGrid, Pose2, RangeTable, RangeTableConfig};
use mcl_logs::{CarmenConfig, read_carmen_file, read_join_file};
use mcl_sensors::{BeamModelParams, FreeSpaceUniform, LikelihoodFieldParams, RangeScan, RaycastBackend, ScanGeometry};
use std::hint::black_box;
use std::path::PathBuf;
use std::sync::Arc;

struct PoseSet {
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
}

impl PoseSet {
    fn from_poses(p: &[Pose2]) -> Self {
        Self {
            x: p.iter().map(|p| p.x).collect(),
            y: p.iter().map(|p| p.y).collect(),
            theta: p.iter().map(|p| p.theta).collect(),
        }
    }
    fn poses(&self) -> Poses<'_> {
        Poses::new(&self.x, &self.y, &self.theta)
    }
}

fn tracking(centre: Pose2, n: usize, seed: u64) -> PoseSet {
    let g = GaussianProposal::new(centre, [0.3, 0.3, 0.1]).unwrap();
    let mut rng = seeded(seed);
    PoseSet::from_poses(&(0..n).map(|_| g.sample(&mut rng)).collect::<Vec<_>>())
}

fn global(map: &OccupancyGrid, n: usize, seed: u64) -> PoseSet {
    let u = FreeSpaceUniform::new(map).unwrap();
    let mut rng = seeded(seed);
    PoseSet::from_poses(&(0..n).map(|_| u.sample(&mut rng)).collect::<Vec<_>>())
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Beam model, on line against the range table, on one map with one scan; the table has 360 bins.
fn beam_on(c: &mut Criterion, group_name: &str, map: &OccupancyGrid, scan: &RangeScan, truth: Pose2, max_range: f64) {
    let params = BeamModelParams { laser_max_range: max_range, ..Default::default() };
    let online = params.validate(map).unwrap();
    let t0 = std::time::Instant::now();
    let table = Arc::new(
        RangeTable::build(map, &RangeTableConfig { angle_bins: 360, max_range, raycast: Default::default() }).unwrap(),
    );
    eprintln!(
        "{group_name}: range table of {} MB built in {:.1} s ({} threads)",
        table.memory_bytes() >> 20,
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let tabled = params.validate_with_table(map, table).unwrap();
    let t0 = std::time::Instant::now();
    let compressed = BeamModelParams { backend: RaycastBackend::CompressedTable { angle_bins: 360 }, ..params }
        .validate(map)
        .unwrap();
    eprintln!(
        "{group_name}: compressed table of {} MB built in {:.1} s",
        compressed.compressed_table().map_or(0, |t| t.memory_bytes() >> 20),
        t0.elapsed().as_secs_f64()
    );
    let m = 1000;
    // The machine is shared: besides criterion's figures, measure the ratio with the two back-ends interleaved,
    // taking the fastest of 21 alternating runs of each (the run least disturbed by other processes).
    for (name, poses) in [("tracking", tracking(truth, m, 2)), ("global", global(map, m, 3))] {
        let (po, pt, pc) = (online.prepare(scan), tabled.prepare(scan), compressed.prepare(scan));
        let mut out = vec![0.0; m];
        let (mut best_online, mut best_table, mut best_compressed) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for _ in 0..21 {
            let t = std::time::Instant::now();
            online.log_likelihoods(black_box(&po), poses.poses(), &mut out);
            best_online = best_online.min(t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            tabled.log_likelihoods(black_box(&pt), poses.poses(), &mut out);
            best_table = best_table.min(t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            compressed.log_likelihoods(black_box(&pc), poses.poses(), &mut out);
            best_compressed = best_compressed.min(t.elapsed().as_secs_f64());
        }
        let per_beam = |t: f64| 1e9 * t / (m * po.len()) as f64;
        eprintln!(
            "{group_name}/{name}: on line {:.1} ns, range table {:.1} ns, compressed table {:.1} ns per beam per \
             particle; on line / table {:.1}×, compressed / table {:.2}× (fastest of 21 interleaved runs, {} beams, \
             m = {m})",
            per_beam(best_online),
            per_beam(best_table),
            per_beam(best_compressed),
            best_online / best_table,
            best_compressed / best_table,
            po.len()
        );
        // The look-ups alone (expected ranges, no densities), interleaved the same way.
        let mut g = vec![0.0; pt.len()];
        let (mut lookup_table, mut lookup_compressed) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..21 {
            let t = std::time::Instant::now();
            for p in poses.poses().iter() {
                tabled.expected_ranges(black_box(&pt), &p, &mut g);
            }
            lookup_table = lookup_table.min(t.elapsed().as_secs_f64());
            let t = std::time::Instant::now();
            for p in poses.poses().iter() {
                compressed.expected_ranges(black_box(&pc), &p, &mut g);
            }
            lookup_compressed = lookup_compressed.min(t.elapsed().as_secs_f64());
        }
        eprintln!(
            "{group_name}/{name}: look-ups alone, range table {:.1} ns, compressed table {:.1} ns per beam per \
             particle: {:.2}×",
            per_beam(lookup_table),
            per_beam(lookup_compressed),
            lookup_compressed / lookup_table
        );
    }
    let mut group = c.benchmark_group(group_name);
    for (name, poses) in [("tracking", tracking(truth, m, 2)), ("global", global(map, m, 3))] {
        let prepared = online.prepare(scan);
        let mut out = vec![0.0; m];
        group.throughput(Throughput::Elements((m * prepared.len()) as u64));
        group.bench_function(BenchmarkId::new("online", name), |b| {
            b.iter(|| online.log_likelihoods(black_box(&prepared), poses.poses(), &mut out))
        });
        let prepared_compressed = compressed.prepare(scan);
        group.bench_function(BenchmarkId::new("compressed", name), |b| {
            b.iter(|| compressed.log_likelihoods(black_box(&prepared_compressed), poses.poses(), &mut out))
        });
        let prepared = tabled.prepare(scan);
        group.bench_function(BenchmarkId::new("table", name), |b| {
            b.iter(|| tabled.log_likelihoods(black_box(&prepared), poses.poses(), &mut out))
        });
        // Where the time goes: the expected ranges alone (cast or looked up), and the densities alone.
        let mut g = vec![0.0; prepared.len()];
        for (label, model) in
            [("online_ranges_only", &online), ("table_ranges_only", &tabled), ("compressed_ranges_only", &compressed)]
        {
            group.bench_function(BenchmarkId::new(label, name), |b| {
                b.iter(|| {
                    for p in poses.poses().iter() {
                        model.expected_ranges(black_box(&prepared), &p, &mut g);
                    }
                })
            });
        }
        let readings: Vec<f64> = prepared.readings().collect();
        let mixture = online.mixture().clone();
        let mut terms = mcl_sensors::mixture::BeamTerms32::default();
        for &z in &readings {
            terms.push(&mixture.beam_term(z).unwrap());
        }
        let (mut gs, mut ds) = (Vec::with_capacity(m * terms.len()), Vec::with_capacity(m * terms.len()));
        for p in poses.poses().iter() {
            online.expected_ranges(&prepared, &p, &mut g);
            gs.extend(g.iter().map(|&v| v as f32));
            ds.extend(g.iter().zip(&readings).map(|(&v, &z)| (z - v) as f32));
        }
        let n = terms.len();
        group.bench_function(BenchmarkId::new("densities_only", name), |b| {
            b.iter(|| {
                let mut total = 0.0;
                for (gr, dr) in black_box(&gs).chunks_exact(n).zip(ds.chunks_exact(n)) {
                    total += mixture.log_density_block(&terms.z, &terms.constant, &terms.short_numerator, gr, dr);
                }
                total
            })
        });
    }
    group.finish();
}

fn beam(c: &mut Criterion) {
    // The office with a simulated 181-beam scan (60 used), maximum range 100 m (nav2's default).
    let map = mcl_maps::office();
    let truth = Pose2::new(7.0, 5.0, 0.3);
    let simulator = BeamModelParams::default().validate(&map).unwrap();
    let scan = simulator.simulate(&truth, &ScanGeometry::front_180(181), &mut seeded(1));
    beam_on(c, "beam_office", &map, &scan, truth, 100.0);
    // The CSAIL map with a real scan (60 of 361 beams), maximum range 81.83 m.
    let map = csail_map();
    let (scan, truth) = csail_scan();
    beam_on(c, "beam_csail", &map, &scan, truth, mcl_logs::DEFAULT_MAX_RANGE);
}

fn csail_map() -> OccupancyGrid {
    mcl_maps::load_ros_map(repo().join("fixtures/maps/csail.yaml")).unwrap().grid
}

/// A real CSAIL scan (the 200th of the fixture) with its corrected pose in the map frame.
fn csail_scan() -> (RangeScan, Pose2) {
    let dir = repo().join("fixtures/logs/csail-406");
    let log = read_carmen_file(dir.join("mit-csail-406scans.clf.gz"), &CarmenConfig::default()).unwrap();
    let join = read_join_file(dir.join("mit-csail-406scans-raw-vs-corrected.txt")).unwrap();
    let k = 200;
    let s = log.scans().nth(k).unwrap();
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

/// The look-up floor: the same table entries as the likelihood field reads, from precomputed indices, summed the
/// same way (eight `f32` lanes per pose).
fn lookup_only(table: &[f32], idx: &[u32], n: usize, out: &mut [f64]) {
    let mask = table.len() - 1;
    let table = &table[..mask + 1];
    for (o, row) in out.iter_mut().zip(idx.chunks_exact(n)) {
        let mut acc = [0.0f32; 8];
        let chunks = row.chunks_exact(8);
        let rest = chunks.remainder();
        for ch in chunks {
            for k in 0..8 {
                acc[k] += table[ch[k] as usize & mask];
            }
        }
        let mut tail = 0.0f32;
        for &i in rest {
            tail += table[i as usize & mask];
        }
        *o = f64::from(acc.iter().sum::<f32>() + tail);
    }
}

fn likelihood_field(c: &mut Criterion) {
    let map = csail_map();
    let (scan, truth) = csail_scan();
    let mut group = c.benchmark_group("likelihood_field");
    let mut floor = Vec::new();
    for beams in [60usize, 360] {
        let params = LikelihoodFieldParams {
            max_beams: beams,
            laser_max_range: mcl_logs::DEFAULT_MAX_RANGE,
            ..Default::default()
        };
        let field = params.validate(&map).unwrap();
        let prepared = field.prepare(&scan);
        for m in [1000usize, 100_000] {
            for (name, poses) in [("tracking", tracking(truth, m, 4)), ("global", global(&map, m, 5))] {
                let id = format!("{beams}/{name}/{m}");
                let n = prepared.len();
                let mut out = vec![0.0; m];
                let mut idx = Vec::with_capacity(m * n);
                for p in poses.poses().iter() {
                    field.table_indices(&prepared, &p, &mut idx);
                }
                // Interleaved, fastest of 11 runs each, as for the beam model (the machine is shared).
                let (mut best_field, mut best_floor) = (f64::INFINITY, f64::INFINITY);
                for _ in 0..11 {
                    let t = std::time::Instant::now();
                    field.log_likelihoods(black_box(&prepared), poses.poses(), &mut out);
                    best_field = best_field.min(t.elapsed().as_secs_f64());
                    let t = std::time::Instant::now();
                    lookup_only(field.table(), black_box(&idx), n, &mut out);
                    best_floor = best_floor.min(t.elapsed().as_secs_f64());
                }
                let per = |t: f64| 1e9 * t / (m * n) as f64;
                eprintln!(
                    "likelihood_field/{id}: {:.2} ns per beam per particle, look-ups alone {:.2} ns, ratio {:.2} \
                     (fastest of 11 interleaved runs, {n} beams)",
                    per(best_field),
                    per(best_floor),
                    best_field / best_floor
                );
                group.throughput(Throughput::Elements((m * n) as u64));
                group.bench_function(BenchmarkId::from_parameter(&id), |b| {
                    b.iter(|| field.log_likelihoods(black_box(&prepared), poses.poses(), &mut out))
                });
                floor.push((id, n, field.clone(), idx, m));
            }
        }
    }
    group.finish();
    let mut group = c.benchmark_group("lookup_only");
    for (id, n, field, idx, m) in &floor {
        let mut out = vec![0.0; *m];
        group.throughput(Throughput::Elements((m * n) as u64));
        group.bench_function(BenchmarkId::from_parameter(id), |b| {
            b.iter(|| lookup_only(field.table(), black_box(idx), *n, &mut out))
        });
    }
    group.finish();
}

criterion_group!(benches, beam, likelihood_field);
criterion_main!(benches);
