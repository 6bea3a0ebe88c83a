//! The nearest-neighbour dual sampler for laser scans: training from simulated scans of a map, saving and loading,
//! and the [`DualSampler`](mcl_filter::DualSampler) it serves through [`LearnedDual`].
//!
//! Training follows the article's first scheme (§5): poses `x` uniform over the map's free space × headings, a scan
//! `o` simulated at each, and the tuples `⟨f(o), x⟩` with the order-statistic features of
//! [`crate::quantile_features`]. The sampler ([`NeighbourSampler`] of `mcl-density-tree`) answers a real scan with
//! a mixture of small boxes around the poses of the training scans whose rank-normalised features are nearest.
//!
//! # The training laser
//!
//! [`TrainingLaser`] casts every beam exactly (cell traversal through the grid, [`mcl_geometry::BlockMask`]) with
//! only occupied cells blocking by default: a map's unknown cells are mostly what its builder never saw, behind
//! glass, through doors or beyond the range, and the real laser sees into them. Noise is Gaussian with a small
//! share of short readings and no-returns. The scans have the beams the features use: `beams` of the real laser's
//! beams, chosen as [`crate::Subsampled`] chooses them (`round(i (n − 1) / (beams − 1))`), so that simulated and
//! real scans give their features alike.
//!
//! # Files
//!
//! [`LearnedDual::save`] writes the sampler under the map's fingerprint and a fingerprint of the features and of
//! this module's whole training configuration ([`NeighbourDualConfig::fingerprint`]); [`load_neighbour_dual`]
//! refuses a file written for another map or configuration.

use crate::features::{FeatureConfigError, ScanFeatures, Subsampled};
use crate::laser::ScanGeometry;
use crate::learned::{
    LearnedDual, LearnedDualError, SyntheticConfig, TrainingSink, free_space_of, synthetic_training_set,
};
use crate::quantile_features::{QuantileFeatureConfig, QuantileFeatures};
use crate::scan::RangeScan;
use mcl_density_tree::{
    LearnedError, NeighbourSampler, NeighbourSamplerBuilder, NeighbourSamplerConfig, NeighbourScale, PersistError,
};
use mcl_filter::Rng;
use mcl_geometry::{BlockMask, Fnv1a64, OccupancyGrid, Pose2, RayCastConfig, RayFan};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;
use std::time::Instant;

/// The dual sampler this module trains: order-statistic features on `beams` beams, nearest-neighbour boxes.
pub type NeighbourDual = LearnedDual<Subsampled<QuantileFeatures>, NeighbourSampler>;

impl TrainingSink for NeighbourSamplerBuilder {
    fn add_tuple(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        self.add(features, pose, weight)
    }
}

/// The simulated laser of the training scans; see the module documentation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingLaser {
    /// Maximum range, metres: a beam reaching it, or leaving the map, reads as a no-return.
    pub max_range: f64,
    /// Standard deviation of the Gaussian range noise, metres (≥ 0).
    pub sigma: f64,
    /// Probability of a short reading, uniform between the sensor and the obstacle.
    pub p_short: f64,
    /// Probability of a no-return reading.
    pub p_no_return: f64,
    /// Whether unknown cells stop beams (default false: only occupied cells do).
    pub unknown_blocks: bool,
}

impl TrainingLaser {
    /// A laser of maximum range `max_range` with 2 cm noise, no short readings and no spurious no-returns,
    /// blocked by occupied cells only.
    pub fn new(max_range: f64) -> Self {
        Self { max_range, sigma: 0.02, p_short: 0.0, p_no_return: 0.0, unknown_blocks: false }
    }

    fn validate(&self) -> Result<(), LearnedDualError> {
        let bad = |field, value, expected| Err(LearnedDualError::Config { field, value, expected });
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad("laser.max_range", self.max_range, "> 0 and finite");
        }
        if !(self.sigma.is_finite() && self.sigma >= 0.0) {
            return bad("laser.sigma", self.sigma, ">= 0 and finite");
        }
        for (field, p) in [("laser.p_short", self.p_short), ("laser.p_no_return", self.p_no_return)] {
            if !(0.0..=1.0).contains(&p) {
                return bad(field, p, "in [0, 1]");
            }
        }
        if self.p_short + self.p_no_return > 1.0 {
            return bad("laser.p_short + laser.p_no_return", self.p_short + self.p_no_return, "<= 1");
        }
        Ok(())
    }
}

/// Everything a trained [`NeighbourDual`] depends on besides the map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeighbourDualConfig {
    /// Training scans (default 3 × 10⁵).
    pub scans: usize,
    /// Seed of the training stream.
    pub seed: u64,
    /// The real laser's beams: first angle, increment, count, and mounting in the robot frame.
    pub geometry: ScanGeometry,
    /// Beams of the laser used by the features (default 60; all of them when the laser has fewer).
    pub beams: usize,
    /// The simulated laser.
    pub laser: TrainingLaser,
    /// The features.
    pub features: QuantileFeatureConfig,
    /// The mixture's scales. `neighbours` of 0 means `⌈scans · neighbour_fraction⌉` for that scale.
    pub scales: Vec<NeighbourScale>,
    /// Fraction of the training scans a scale with `neighbours: 0` uses (default 10⁻³).
    pub neighbour_fraction: f64,
    /// Largest contribution of one feature to the distance, in rank units (`+∞`: none; default 0.08).
    pub feature_cap: f64,
}

impl NeighbourDualConfig {
    /// The default training for a laser of this geometry and maximum range: 3 × 10⁵ scans of 60 beams, the
    /// seventeen default features, each feature's distance capped at 0.08 in rank, boxes of ±0.25 m and ±10°
    /// around the `scans / 1000` nearest training scans.
    pub fn new(geometry: ScanGeometry, max_range: f64, seed: u64) -> Self {
        Self {
            scans: 300_000,
            seed,
            geometry,
            beams: 60,
            laser: TrainingLaser::new(max_range),
            features: QuantileFeatureConfig::default(),
            scales: vec![NeighbourScale {
                neighbours: 0,
                share: 1.0,
                half_width: 0.25,
                half_heading: 10f64.to_radians(),
            }],
            neighbour_fraction: 1e-3,
            feature_cap: 0.08,
        }
    }

    /// The feature map: the configured features on the used beams.
    pub fn feature_map(&self) -> Result<Subsampled<QuantileFeatures>, LearnedDualError> {
        let config_error =
            |e: FeatureConfigError| LearnedDualError::Config { field: e.field, value: e.value, expected: e.expected };
        let inner = self.features.validate().map_err(config_error)?;
        Subsampled::new(inner, self.beams).map_err(config_error)
    }

    /// The sampler configuration for this many features.
    pub fn sampler_config(&self, feature_dim: usize) -> NeighbourSamplerConfig {
        let scales = self
            .scales
            .iter()
            .map(|s| {
                let auto = (self.scans as f64 * self.neighbour_fraction).ceil().clamp(1.0, f64::from(u32::MAX));
                NeighbourScale { neighbours: if s.neighbours == 0 { auto as u32 } else { s.neighbours }, ..*s }
            })
            .collect();
        NeighbourSamplerConfig { scales, feature_cap: self.feature_cap, ..NeighbourSamplerConfig::new(feature_dim, 1) }
    }

    /// Indices of the laser's beams the features use (as [`Subsampled`] picks them).
    pub fn used_beams(&self) -> Vec<usize> {
        let n = self.geometry.n_beams;
        let m = self.beams;
        if n <= m || m < 2 {
            return (0..n).collect();
        }
        (0..m).map(|i| ((i * (n - 1)) as f64 / (m - 1) as f64).round() as usize).collect()
    }

    /// A fingerprint of the whole configuration (stable across platforms): what a sampler file is checked against
    /// besides the map.
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sensors/NeighbourDual/v1");
        h.write_u64(self.scans as u64);
        h.write_u64(self.seed);
        let g = &self.geometry;
        h.write_f64(g.angle_min);
        h.write_f64(g.angle_increment);
        h.write_u64(g.n_beams as u64);
        // The mounting read from a log varies in its last digits between logs of one robot: 0.1 mm and 0.1 mrad
        // are the same laser.
        for v in [g.sensor_in_robot.x, g.sensor_in_robot.y, g.sensor_in_robot.theta] {
            h.write_f64((v * 1e4).round() + 0.0);
        }
        h.write_u64(self.beams as u64);
        let l = &self.laser;
        for v in [l.max_range, l.sigma, l.p_short, l.p_no_return] {
            h.write_f64(v);
        }
        h.write(&[u8::from(l.unknown_blocks)]);
        // The feature configuration enters through the feature map's own fingerprint (LearnedDual adds it).
        h.write_u64(self.scales.len() as u64);
        for s in &self.scales {
            h.write_u64(u64::from(s.neighbours));
            for v in [s.share, s.half_width, s.half_heading] {
                h.write_f64(v);
            }
        }
        h.write_f64(self.neighbour_fraction);
        h.write_f64(self.feature_cap);
        h.finish()
    }

    fn validate(&self) -> Result<(), LearnedDualError> {
        let bad = |field, value, expected| Err(LearnedDualError::Config { field, value, expected });
        if self.scans == 0 {
            return bad("scans", 0.0, ">= 1");
        }
        if self.geometry.n_beams == 0 {
            return bad("geometry.n_beams", 0.0, ">= 1");
        }
        if !(self.geometry.angle_min.is_finite()
            && self.geometry.angle_increment.is_finite()
            && self.geometry.sensor_in_robot.is_finite())
        {
            return bad("geometry", f64::NAN, "finite angles and mounting");
        }
        if !(self.neighbour_fraction > 0.0 && self.neighbour_fraction <= 1.0) {
            return bad("neighbour_fraction", self.neighbour_fraction, "in (0, 1]");
        }
        self.laser.validate()
    }
}

/// What training took and made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct NeighbourTrainingReport {
    /// Training scans simulated.
    pub scans: usize,
    /// Wall-clock seconds spent simulating scans and computing their features.
    pub simulate_seconds: f64,
    /// Wall-clock seconds spent building the sampler.
    pub build_seconds: f64,
    /// Heap bytes of the sampler.
    pub memory_bytes: usize,
}

/// Simulated scans of the used beams of a laser in a map (the training laser of the module documentation).
pub struct TrainingScanner {
    mask: BlockMask,
    fan: RayFan,
    laser: TrainingLaser,
    geometry: ScanGeometry,
    angle_min: f64,
    angle_increment: f64,
    /// Rays are cast this far; a ray reaching it reads as a no-return.
    cast_limit: f64,
}

impl TrainingScanner {
    /// The scanner of `config`'s laser in `map`.
    pub fn new(map: &OccupancyGrid, config: &NeighbourDualConfig) -> Result<Self, LearnedDualError> {
        config.validate()?;
        let raycast = RayCastConfig { unknown_blocks: config.laser.unknown_blocks, outside_blocks: false };
        let used = config.used_beams();
        let g = config.geometry;
        let angles: Vec<f64> = used.iter().map(|&i| g.angle(i)).collect();
        let (n, m) = (g.n_beams, used.len());
        let angle_increment =
            if m < n && m > 1 { g.angle_increment * (n - 1) as f64 / (m - 1) as f64 } else { g.angle_increment };
        // When the features treat every beam beyond `no_return_range` as a no-return, a ray need not be cast
        // farther than that plus a margin the noise cannot cross (short readings, drawn below the true range, need
        // the whole ray).
        let l = config.laser;
        let far = config.features.no_return_range + 1.0 + 10.0 * l.sigma;
        let cast_limit = if l.p_short > 0.0 || !far.is_finite() { l.max_range } else { l.max_range.min(far) };
        Ok(Self {
            cast_limit,
            mask: map.block_mask(&raycast),
            fan: RayFan::new(&angles),
            laser: config.laser,
            geometry: g,
            angle_min: g.angle_min,
            angle_increment,
        })
    }

    /// A scan `o ~ p(o | x)` at robot pose `x`, laid out as [`Subsampled`] lays out the used beams of a real scan.
    pub fn simulate(&self, pose: &Pose2, rng: &mut Rng) -> RangeScan {
        let sensor = pose.compose(&self.geometry.sensor_in_robot);
        let l = &self.laser;
        let mut ranges = vec![0.0; self.fan.len()];
        self.mask.cast_fan(&sensor, &self.fan, self.cast_limit, &mut ranges);
        for r in &mut ranges {
            let u: f64 = rng.random();
            *r = if *r >= self.cast_limit || u < l.p_no_return {
                l.max_range
            } else if u < l.p_no_return + l.p_short {
                rng.random::<f64>() * *r
            } else {
                let e: f64 = StandardNormal.sample(rng);
                let v = *r + l.sigma * e;
                if v >= l.max_range { l.max_range } else { v.max(0.0) }
            };
        }
        RangeScan {
            angle_min: self.angle_min,
            angle_increment: self.angle_increment,
            max_range: l.max_range,
            sensor_in_robot: self.geometry.sensor_in_robot,
            ranges,
        }
    }
}

/// Trains the nearest-neighbour dual sampler of `config` for `map` (module documentation). Parallel and
/// deterministic: a seed gives the same sampler for any number of threads.
pub fn train_neighbour_dual(
    map: &OccupancyGrid,
    config: &NeighbourDualConfig,
) -> Result<(NeighbourDual, NeighbourTrainingReport), LearnedDualError> {
    let t0 = Instant::now();
    let features = config.feature_map()?;
    let scanner = TrainingScanner::new(map, config)?;
    let free = free_space_of(map)?;
    let set = synthetic_training_set(
        &features,
        &free,
        |x: &Pose2, rng: &mut Rng| scanner.simulate(x, rng),
        &SyntheticConfig { scans: config.scans, seed: config.seed },
    )?;
    let simulate_seconds = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut builder = NeighbourSamplerBuilder::new(config.sampler_config(features.dim()), free)?;
    builder.reserve(set.len());
    set.add_to(&mut builder)?;
    drop(set);
    let sampler = builder.build()?;
    let memory_bytes = sampler.memory_bytes();
    let dual = LearnedDual::new(features, sampler, config.fingerprint())?;
    let report = NeighbourTrainingReport {
        scans: config.scans,
        simulate_seconds,
        build_seconds: t1.elapsed().as_secs_f64(),
        memory_bytes,
    };
    Ok((dual, report))
}

/// Reads a sampler saved with [`LearnedDual::save`] for `map` and `config`; a file made for another map, feature
/// set or training configuration is refused ([`PersistError::FingerprintMismatch`]).
pub fn load_neighbour_dual<R: Read>(
    reader: R,
    map: &OccupancyGrid,
    config: &NeighbourDualConfig,
) -> Result<NeighbourDual, LearnedDualError> {
    LearnedDual::load(reader, config.feature_map()?, config.fingerprint(), map)
}

/// [`load_neighbour_dual`] from a file.
pub fn load_neighbour_dual_from_path(
    path: &Path,
    map: &OccupancyGrid,
    config: &NeighbourDualConfig,
) -> Result<NeighbourDual, LearnedDualError> {
    let file =
        std::fs::File::open(path).map_err(|source| PersistError::Io { path: Some(path.to_path_buf()), source })?;
    load_neighbour_dual(std::io::BufReader::new(file), map, config)
}
