//! Shared helpers of the learned-sampler tests: a simple laser simulator (exact ray casting plus Gaussian noise,
//! occasional max-range readings and random readings), the CSAIL real-data loader, and the enrichment measure of
//! the sensors README (the fraction of dual samples near the true pose against uniform sampling over the free space).

#![allow(dead_code)]

use mcl_density_tree::FreeSpace;
use mcl_filter::{DualSampler, Rng};
use mcl_geometry::{BlockMask, Fnv1a64, OccupancyGrid, Point2, Pose2, RayCastConfig, RayFan, angle_diff};
use mcl_sensors::RangeScan;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::{FRAC_PI_2, PI};

/// Whether heavy (full-scale) tests were asked for.
pub fn heavy() -> bool {
    std::env::var("MCL_HEAVY_TESTS").is_ok_and(|v| v == "1")
}

/// A laser simulator: exact ray casts through the map, Gaussian noise, a no-return with probability `p_max` and an
/// unexpected short reading (uniform between the sensor and the obstacle: a person, a chair leg) with probability
/// `p_short`. A ray that reaches the maximum range reads as a no-return.
pub struct SimpleLaser {
    mask: BlockMask,
    fan: RayFan,
    /// Maximum range, metres.
    pub max_range: f64,
    /// Range noise, metres.
    pub sigma: f64,
    /// Probability of a no-return reading.
    pub p_max: f64,
    /// Probability of an unexpected short reading.
    pub p_short: f64,
}

impl SimpleLaser {
    /// `beams` beams evenly over 180° (−90° … +90°).
    pub fn new(map: &OccupancyGrid, beams: usize, max_range: f64) -> Self {
        Self {
            mask: map.block_mask(&RayCastConfig::default()),
            fan: RayFan::evenly_spaced(-FRAC_PI_2, FRAC_PI_2, beams),
            max_range,
            sigma: 0.05,
            p_max: 0.02,
            p_short: 0.02,
        }
    }

    /// A fingerprint of the simulator's parameters (stands for the sensor model's).
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"tests/SimpleLaser");
        for v in [self.max_range, self.sigma, self.p_max, self.p_short, self.fan.len() as f64] {
            h.write_f64(v);
        }
        h.finish()
    }

    /// A scan `o ~ p(o | x)`.
    pub fn simulate(&self, pose: &Pose2, rng: &mut Rng) -> RangeScan {
        let n = self.fan.len();
        let mut ranges = vec![0.0; n];
        self.mask.cast_fan(pose, &self.fan, self.max_range, &mut ranges);
        for r in &mut ranges {
            let u: f64 = rng.random();
            *r = if u < self.p_max || *r >= self.max_range {
                f64::INFINITY
            } else if u < self.p_max + self.p_short {
                rng.random::<f64>() * *r
            } else {
                let e: f64 = StandardNormal.sample(rng);
                let v = *r + self.sigma * e;
                if v >= self.max_range { f64::INFINITY } else { v.max(0.0) }
            };
        }
        RangeScan {
            angle_min: -FRAC_PI_2,
            angle_increment: PI / (n - 1) as f64,
            max_range: self.max_range,
            sensor_in_robot: Pose2::IDENTITY,
            ranges,
        }
    }
}

/// Within 0.5 m and 30° of the truth.
pub fn near(a: &Pose2, truth: &Pose2) -> bool {
    a.position().distance(truth.position()) <= 0.5 && angle_diff(a.theta, truth.theta).abs() <= 30f64.to_radians()
}

/// The fraction of poses uniform over `free` × headings that are near `truth`: the free area within 0.5 m of the
/// true position (counted on an 8 × 8 sub-grid of every free cell) over the free area, times 60° / 360°.
pub fn uniform_near_fraction(free: &FreeSpace, truth: &Pose2) -> f64 {
    let r = free.resolution();
    let [ox, oy] = free.origin();
    let (w, h) = free.size();
    let sub = 8;
    let (mut inside, mut total) = (0u64, 0u64);
    let ix0 = (((truth.x - 0.5 - ox) / r).floor().max(0.0)) as u32;
    let iy0 = (((truth.y - 0.5 - oy) / r).floor().max(0.0)) as u32;
    let ix1 = ((((truth.x + 0.5 - ox) / r).ceil()).max(0.0) as u32).min(w);
    let iy1 = ((((truth.y + 0.5 - oy) / r).ceil()).max(0.0) as u32).min(h);
    for iy in iy0..iy1 {
        for ix in ix0..ix1 {
            let cx = ox + (f64::from(ix) + 0.5) * r;
            let cy = oy + (f64::from(iy) + 0.5) * r;
            if !free.contains(cx, cy) {
                continue;
            }
            for a in 0..sub {
                for b in 0..sub {
                    let p = Point2::new(
                        ox + (f64::from(ix) + (f64::from(a) + 0.5) / f64::from(sub)) * r,
                        oy + (f64::from(iy) + (f64::from(b) + 0.5) / f64::from(sub)) * r,
                    );
                    total += 1;
                    inside += u64::from(p.distance(truth.position()) <= 0.5);
                }
            }
        }
    }
    let _ = total;
    let area_near = inside as f64 * r * r / f64::from(sub * sub);
    area_near / free.area() / 6.0
}

/// Enrichment figures over a set of queries.
#[derive(Clone, Debug, Default)]
pub struct Enrichment {
    /// Per query: fraction of dual samples near the truth divided by the uniform fraction (0 if the sampler
    /// declined the reading).
    pub per_scan: Vec<f64>,
    /// Queries the sampler declined.
    pub declined: usize,
    /// Total samples near the truth over total samples.
    pub pooled_fraction: f64,
    /// Mean uniform fraction.
    pub mean_uniform_fraction: f64,
}

impl Enrichment {
    /// Mean of the per-scan enrichments.
    pub fn mean(&self) -> f64 {
        self.per_scan.iter().sum::<f64>() / self.per_scan.len() as f64
    }

    /// Median of the per-scan enrichments.
    pub fn median(&self) -> f64 {
        let mut v = self.per_scan.clone();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
    }

    /// Fraction of scans with at least one sample near the truth.
    pub fn served(&self) -> f64 {
        self.per_scan.iter().filter(|&&e| e > 0.0).count() as f64 / self.per_scan.len() as f64
    }

    /// Fraction of scans whose enrichment is at least `x`.
    pub fn at_least(&self, x: f64) -> f64 {
        self.per_scan.iter().filter(|&&e| e >= x).count() as f64 / self.per_scan.len() as f64
    }

    /// The per-scan figures of the selected scans (pooled figures are left at zero).
    pub fn select(&self, selected: &[bool]) -> Enrichment {
        let per_scan = self.per_scan.iter().zip(selected).filter(|(_, s)| **s).map(|(e, _)| *e).collect();
        Enrichment { per_scan, ..Enrichment::default() }
    }

    /// Median, share at 20× or more and share served, for reports.
    pub fn short(&self) -> String {
        format!(
            "median {:.1}x, mean {:.1}x, {:.1}% of scans >= 20x, {:.1}% served ({} scans)",
            self.median(),
            self.mean(),
            100.0 * self.at_least(20.0),
            100.0 * self.served(),
            self.per_scan.len()
        )
    }

    /// Pooled fraction over mean uniform fraction.
    pub fn pooled(&self) -> f64 {
        self.pooled_fraction / self.mean_uniform_fraction
    }

    /// One line for reports.
    pub fn summary(&self) -> String {
        format!(
            "mean {:.1}x, median {:.1}x, pooled {:.1}x, served {:.1}% of {} scans ({} declined)",
            self.mean(),
            self.median(),
            self.pooled(),
            100.0 * self.served(),
            self.per_scan.len(),
            self.declined
        )
    }
}

/// Draws `draws` dual samples per (scan, true pose) and measures the enrichment.
pub fn enrichment<D: DualSampler<Reading = RangeScan>>(
    dual: &D,
    free: &FreeSpace,
    cases: &[(RangeScan, Pose2)],
    draws: usize,
    rng: &mut Rng,
) -> Enrichment {
    let mut e = Enrichment::default();
    let (mut near_total, mut drawn) = (0usize, 0usize);
    let mut uniform_sum = 0.0;
    for (scan, truth) in cases {
        let u = uniform_near_fraction(free, truth);
        uniform_sum += u;
        let Some(p) = dual.prepare(scan) else {
            e.declined += 1;
            e.per_scan.push(0.0);
            drawn += draws;
            continue;
        };
        let k = (0..draws).filter(|_| near(&dual.sample(&p, rng), truth)).count();
        near_total += k;
        drawn += draws;
        e.per_scan.push(k as f64 / draws as f64 / u);
    }
    e.pooled_fraction = near_total as f64 / drawn as f64;
    e.mean_uniform_fraction = uniform_sum / cases.len() as f64;
    e
}

/// A grid sampler over `set` with the recommended configuration, restricted to the map's free space.
pub fn build_grid(set: &mcl_sensors::TrainingSet, map: &OccupancyGrid) -> mcl_density_tree::LearnedSampler {
    use mcl_density_tree::LearnedSamplerBuilder;
    let config = mcl_sensors::recommended_grid_config(mcl_sensors::learned::pose_bounds(map), set.dim(), set.len());
    let free = mcl_sensors::free_space_of(map).unwrap();
    let mut b = LearnedSamplerBuilder::new(config).unwrap().with_support(free).unwrap();
    b.reserve(set.len());
    set.add_to(&mut b).unwrap();
    b.build().unwrap()
}

/// A nearest-neighbour pool sampler over `set`, restricted to the map's free space.
pub fn build_pool(set: &mcl_sensors::TrainingSet, map: &OccupancyGrid, pool: u32) -> mcl_density_tree::PoolSampler {
    use mcl_density_tree::{PoolSamplerBuilder, PoolSamplerConfig};
    let mut config = PoolSamplerConfig::new(mcl_sensors::learned::pose_bounds(map), set.dim());
    config.pool_size = pool;
    let free = mcl_sensors::free_space_of(map).unwrap();
    let mut b = PoolSamplerBuilder::new(config).unwrap().with_support(free).unwrap();
    set.add_to(&mut b).unwrap();
    b.build().unwrap()
}

/// The CSAIL map and the 406 real scans with their corrected poses in the map frame (data/README.md):
/// scans from `fixtures/logs/csail-406/` joined row by row with the join file (checked by timestamp), corrected
/// poses moved into the map by `ALIGNMENT_derived.txt`'s transform (φ = −130°, t = (49.8, 43.05)).
pub fn csail() -> (OccupancyGrid, Vec<(RangeScan, Pose2)>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures");
    let map = mcl_maps::load_ros_map(root.join("maps/csail.yaml")).expect("CSAIL map fixture").grid;
    let dir = root.join("logs/csail-406");
    let log = mcl_logs::read_carmen_file(dir.join("mit-csail-406scans.clf.gz"), &mcl_logs::CarmenConfig::default())
        .expect("CSAIL scan fixture");
    let join = mcl_logs::read_join_file(dir.join("mit-csail-406scans-raw-vs-corrected.txt")).expect("join fixture");
    let map_from_log = Pose2::new(49.8, 43.05, (-130f64).to_radians());
    let scans: Vec<_> = log.scans().collect();
    assert_eq!(scans.len(), join.rows.len(), "one fixture scan per join row");
    let cases = scans
        .iter()
        .zip(&join.rows)
        .map(|(s, row)| {
            assert!(
                (s.timestamp - row.timestamp).abs() < 1e-3,
                "scan at {} joined to row at {}",
                s.timestamp,
                row.timestamp
            );
            let scan = RangeScan {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                max_range: s.max_range,
                sensor_in_robot: s.laser_pose_in_robot,
                ranges: s.ranges.clone(),
            };
            (scan, map_from_log.compose(&row.corrected))
        })
        .collect();
    (map, cases)
}

/// The Intel Research Lab map built from the corrected log (`fixtures/maps/intel-corrected.yaml`) and the 910
/// real scans of `data/intel_lab/` with their corrected poses (the join file's, in the frame of the corrected log and
/// so of the map), each scan joined to its row by timestamp (within 1 ms).
pub fn intel() -> (OccupancyGrid, Vec<(RangeScan, Pose2)>) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let map = mcl_maps::load_ros_map(root.join("fixtures/maps/intel-corrected.yaml")).expect("Intel map fixture").grid;
    let dir = root.join("data/intel_lab");
    let log = mcl_logs::read_carmen_file(
        dir.join("intel-910scans-raw-odometry.flaser.log.gz"),
        &mcl_logs::CarmenConfig::default(),
    )
    .expect("Intel scans");
    let join = mcl_logs::read_join_file(dir.join("intel-910scans-raw-vs-corrected.txt")).expect("Intel join file");
    let mut scans: Vec<_> = log.scans().collect();
    scans.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    let cases: Vec<_> = join
        .rows
        .iter()
        .map(|row| {
            let k = scans.partition_point(|s| s.timestamp < row.timestamp - 1e-3);
            let s = scans.get(k).filter(|s| (s.timestamp - row.timestamp).abs() < 1e-3).unwrap_or_else(|| {
                panic!("no Intel scan within 1 ms of the join row at {}", row.timestamp);
            });
            let scan = RangeScan {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                max_range: s.max_range,
                sensor_in_robot: s.laser_pose_in_robot,
                ranges: s.ranges.clone(),
            };
            (scan, row.corrected)
        })
        .collect();
    assert_eq!(cases.len(), 910);
    (map, cases)
}

/// Which real scans have a reference pose that fits the map (the definition of `tests/real_csail.rs`): at least
/// half of the end points of ranges below 40 m lie within 0.075 m (1.5 pixels) of an occupied cell, by the
/// likelihood field's distance table.
pub fn fits_map(map: &OccupancyGrid, cases: &[(RangeScan, Pose2)]) -> Vec<bool> {
    let field =
        mcl_sensors::LikelihoodFieldParams { laser_max_range: mcl_logs::DEFAULT_MAX_RANGE, ..Default::default() }
            .validate(map)
            .expect("likelihood field");
    cases
        .iter()
        .map(|(scan, pose)| {
            let (mut hit, mut n) = (0usize, 0usize);
            for (i, &r) in scan.ranges.iter().enumerate() {
                if r < 40.0 {
                    let a = pose.theta + scan.angle(i);
                    let e = Point2::new(pose.x + r * a.cos(), pose.y + r * a.sin());
                    n += 1;
                    hit += usize::from(field.distances().at_world(e).is_some_and(|&d| f64::from(d) <= 0.075));
                }
            }
            hit as f64 / n.max(1) as f64 >= 0.5
        })
        .collect()
}

/// Which sampler a measurement uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The feature grid ([`mcl_density_tree::LearnedSampler`]) with the recommended configuration.
    Grid,
    /// Nearest-neighbour pools of this many tuples.
    Pool(u32),
}

/// What one measurement found.
pub struct Measured {
    /// Enrichment figures.
    pub enrichment: Enrichment,
    /// Seconds to build the sampler from the training set.
    pub build_seconds: f64,
    /// Heap bytes of the sampler.
    pub memory_bytes: usize,
    /// Leaves over all trees (grid only).
    pub leaves: usize,
}

/// Builds a sampler of `kind` from `set` and measures its enrichment on `cases`.
pub fn measure<F: mcl_sensors::ScanFeatures>(
    features: F,
    set: &mcl_sensors::TrainingSet,
    map: &OccupancyGrid,
    kind: Kind,
    cases: &[(RangeScan, Pose2)],
    draws: usize,
    seed: u64,
) -> Measured {
    let free = mcl_sensors::free_space_of(map).unwrap();
    let mut rng = mcl_filter::seeded(seed);
    let start = std::time::Instant::now();
    match kind {
        Kind::Grid => {
            let sampler = build_grid(set, map);
            let build_seconds = start.elapsed().as_secs_f64();
            let stats = sampler.stats();
            let dual = mcl_sensors::LearnedDual::new(features, sampler, 0).unwrap();
            let enrichment = enrichment(&dual, &free, cases, draws, &mut rng);
            Measured { enrichment, build_seconds, memory_bytes: stats.memory_bytes, leaves: stats.leaf_count }
        }
        Kind::Pool(k) => {
            let sampler = build_pool(set, map, k);
            let build_seconds = start.elapsed().as_secs_f64();
            let memory_bytes = sampler.memory_bytes();
            let dual = mcl_sensors::LearnedDual::new(features, sampler, 0).unwrap();
            let enrichment = enrichment(&dual, &free, cases, draws, &mut rng);
            Measured { enrichment, build_seconds, memory_bytes, leaves: 0 }
        }
    }
}
