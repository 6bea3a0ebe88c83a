//! Shared measurements of the nearest-neighbour dual sampler on real scans: training with the default
//! configuration for a laser, the enrichment of dual samples near the true poses (with a count of samples outside
//! the free space), and the normalisation of a query's density by quadrature.

#![allow(dead_code)]

use crate::common::{Enrichment, near, uniform_near_fraction};
use mcl_density_tree::PoseSampler;
use mcl_filter::DualSampler;
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_sensors::{NeighbourDual, NeighbourDualConfig, RangeScan, ScanGeometry, free_space_of, train_neighbour_dual};
use std::f64::consts::PI;
use std::time::Instant;

/// The default training for the laser of these scans (geometry and maximum range of the first scan).
pub fn default_config(cases: &[(RangeScan, Pose2)], seed: u64) -> NeighbourDualConfig {
    let scan = &cases[0].0;
    NeighbourDualConfig::new(ScanGeometry::of_scan(scan), scan.max_range, seed)
}

/// A trained sampler, read back from its file, with the wall-clock training time and the file's size.
pub struct Trained {
    /// The sampler as loaded from the saved file.
    pub dual: NeighbourDual,
    /// Wall-clock seconds of `train_neighbour_dual` (simulation, features and building).
    pub train_seconds: f64,
    /// Seconds of it spent simulating scans and computing features.
    pub simulate_seconds: f64,
    /// Bytes of the saved file.
    pub file_bytes: usize,
    /// Heap bytes of the sampler.
    pub memory_bytes: usize,
}

/// Trains for `map`, saves to memory and loads back (so the measurements use what a file gives).
pub fn train(map: &OccupancyGrid, config: &NeighbourDualConfig) -> Trained {
    let start = Instant::now();
    let (dual, report) = train_neighbour_dual(map, config).expect("training");
    let train_seconds = start.elapsed().as_secs_f64();
    let mut file = Vec::new();
    dual.save(&mut file, map).expect("saving");
    let loaded = mcl_sensors::load_neighbour_dual(&file[..], map, config).expect("loading");
    assert!(loaded == dual, "a loaded sampler differs from the saved one");
    Trained {
        dual: loaded,
        train_seconds,
        simulate_seconds: report.simulate_seconds,
        file_bytes: file.len(),
        memory_bytes: report.memory_bytes,
    }
}

/// A map, its real scans with their reference poses, and the sampler trained for them with the default
/// configuration (training seed 3).
pub struct Prepared {
    /// The map.
    pub map: OccupancyGrid,
    /// The real scans and their reference poses.
    pub cases: Vec<(RangeScan, Pose2)>,
    /// The trained sampler.
    pub trained: Trained,
    /// Its configuration.
    pub config: NeighbourDualConfig,
}

/// Trains the default sampler for `cases` on `map` and prints how long it took and how large it is.
pub fn prepare(name: &str, map: OccupancyGrid, cases: Vec<(RangeScan, Pose2)>) -> Prepared {
    let config = default_config(&cases, 3);
    let trained = train(&map, &config);
    println!(
        "{name} neighbour sampler: trained in {:.1} s wall clock ({:.1} s simulating {} scans), file {:.2} MB, {:.2} \
         MB in memory",
        trained.train_seconds,
        trained.simulate_seconds,
        config.scans,
        trained.file_bytes as f64 / 1e6,
        trained.memory_bytes as f64 / 1e6
    );
    Prepared { map, cases, trained, config }
}

/// The enrichment (and samples outside the free space) on scans simulated by the training scanner at the real
/// scans' reference poses (simulation seed 5, sampling seed 12).
pub fn simulated_enrichment(p: &Prepared) -> (Enrichment, usize) {
    let scanner = mcl_sensors::TrainingScanner::new(&p.map, &p.config).unwrap();
    let mut rng = mcl_filter::seeded(5);
    let simulated: Vec<_> = p.cases.iter().map(|(_, x)| (scanner.simulate(x, &mut rng), *x)).collect();
    enrichment(&p.trained.dual, &p.map, &simulated, 1000, 12)
}

/// Asserts that the query densities of the real scans `scans` integrate to one (quadrature, to 1%).
pub fn assert_densities_integrate_to_one(p: &Prepared, name: &str, scans: &[usize]) {
    for &k in scans {
        let (total, cells) = quadrature(&p.trained.dual, &p.map, &p.cases[k].0);
        println!("{name} scan {k}: ∫ q̄ = {total:.5} by quadrature over {cells} lattice cells");
        assert!((total - 1.0).abs() < 0.01, "scan {k}: ∫ q̄ = {total}");
    }
}

/// Enrichment of `draws` dual samples per scan near its true pose (within 0.5 m and 30°), and the number of
/// samples that fell outside the map's free space.
pub fn enrichment(
    dual: &NeighbourDual,
    map: &OccupancyGrid,
    cases: &[(RangeScan, Pose2)],
    draws: usize,
    seed: u64,
) -> (Enrichment, usize) {
    let free = free_space_of(map).unwrap();
    let mut rng = mcl_filter::seeded(seed);
    let mut e = Enrichment::default();
    let mut outside = 0;
    for (scan, truth) in cases {
        let u = uniform_near_fraction(&free, truth);
        let Some(p) = dual.prepare(scan) else {
            e.declined += 1;
            e.per_scan.push(0.0);
            continue;
        };
        let mut k = 0;
        for _ in 0..draws {
            let x = dual.sample(&p, &mut rng);
            outside += usize::from(!free.contains(x.x, x.y));
            k += usize::from(near(&x, truth));
        }
        e.per_scan.push(k as f64 / draws as f64 / u);
    }
    (e, outside)
}

/// `∫ q̄(x | o) dx` for one scan by the midpoint rule on a lattice of half-cell squares (aligned with the map's
/// cells, so the free-space boundary falls on lattice lines) × 1° headings, over every lattice cell whose centre
/// lies in the square and heading range of some box (the density is zero elsewhere). Only box faces cut lattice
/// cells, so the error is a fraction of a per cent.
pub fn quadrature(dual: &NeighbourDual, map: &OccupancyGrid, scan: &RangeScan) -> (f64, usize) {
    let free = free_space_of(map).unwrap();
    let prepared = dual.prepare(scan).expect("a usable scan");
    let q = prepared.query();
    let h = 0.5 * free.resolution();
    let [ox, oy] = free.origin();
    let nt = 360i64;
    let ht = 2.0 * PI / nt as f64;
    let mut keys: Vec<(i64, i64, i64)> = Vec::new();
    for b in q.boxes() {
        let (cx, cy, ct) = (b.centre[0], b.centre[1], b.centre[2]);
        let cells = |c: f64, o: f64| {
            let lo = ((c - b.half_width - o) / h - 0.5).ceil() as i64;
            let hi = ((c + b.half_width - o) / h - 0.5).floor() as i64;
            lo..=hi
        };
        let tlo = ((ct - b.half_heading + PI) / ht - 0.5).ceil() as i64;
        let thi = ((ct + b.half_heading + PI) / ht - 0.5).floor() as i64;
        for i in cells(cx, ox) {
            for j in cells(cy, oy) {
                for t in tlo..=thi {
                    keys.push((i, j, t.rem_euclid(nt)));
                }
            }
        }
    }
    keys.sort_unstable();
    keys.dedup();
    let sampler = dual.sampler();
    let total: f64 = keys
        .iter()
        .map(|&(i, j, t)| {
            let p = Pose2::new(ox + (i as f64 + 0.5) * h, oy + (j as f64 + 0.5) * h, -PI + (t as f64 + 0.5) * ht);
            sampler.log_density_prepared(q, &p).exp()
        })
        .sum::<f64>()
        * h
        * h
        * ht;
    (total, keys.len())
}

/// A 95% interval of the median of per-scan figures by a moving-block bootstrap: consecutive scans of a log are
/// correlated (the robot sees the same corridor for many scans), so resamples are made of `block` consecutive scans
/// at random starts, `resamples` times; the interval is the 2.5th and 97.5th percentiles of the resampled medians.
pub fn block_bootstrap_median(values: &[f64], block: usize, resamples: usize, seed: u64) -> (f64, f64) {
    use rand::RngExt;
    let n = values.len();
    let mut rng = mcl_filter::seeded(seed);
    let mut medians: Vec<f64> = (0..resamples)
        .map(|_| {
            let mut v = Vec::with_capacity(n + block);
            while v.len() < n {
                let start = rng.random_range(0..=n - block);
                v.extend_from_slice(&values[start..start + block]);
            }
            v.truncate(n);
            v.sort_by(f64::total_cmp);
            if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
        })
        .collect();
    medians.sort_by(f64::total_cmp);
    let at = |p: f64| medians[((p * (resamples - 1) as f64).round() as usize).min(resamples - 1)];
    (at(0.025), at(0.975))
}
