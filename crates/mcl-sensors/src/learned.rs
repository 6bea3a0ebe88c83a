//! Training learned dual samplers for range sensors, and the [`DualSampler`] adaptor that serves them to the filter
//! (the article's §5).
//!
//! The sampler itself lives in `mcl-density-tree` ([`LearnedSampler`]: a feature grid with a kd-tree over poses per
//! cell; [`PoolSampler`]: nearest-neighbour pools). This module produces its training tuples `⟨f(o), x, w⟩` from
//! the joint `p(x, o)` in the article's two ways:
//!
//! 1. **Synthetic** ([`synthetic_training_set`]): `x` uniform over the map's free space × headings, `o ~ p(o | x)`
//!    from a scan simulator (any `Fn(&Pose2, &mut Rng) -> RangeScan`, e.g. the beam model's), `w = 1`. The article
//!    used about a million such samples.
//! 2. **Importance sampling from real readings with unknown pose** ([`importance_training_set`]): every reading
//!    `o_j` (a sample of `π(o)` when the robot is placed at random) is paired with `K` poses `x_jk` uniform over the
//!    free space, weighted by `p(o_j | x_jk)` from a [`SensorModel`]. The weights are normalised per reading,
//!    `w_jk = p(o_j | x_jk) / Σ_k p(o_j | x_jk)`, a self-normalised estimate of `p(x | o_j) / U(x)`: the article
//!    writes the weight as `p(o | x)`, which is the same up to the factor `π(o_j)` per reading, but the likelihood
//!    of a 60-beam scan varies across readings by many orders of magnitude and, left unnormalised, one reading
//!    would outweigh all others in every feature cell.
//!
//! Both run in parallel (rayon) and deterministically: the items are cut into chunks of [`mcl_filter::CHUNK`], and
//! chunk `k` draws from the master stream advanced by `k` jumps ([`mcl_filter::chunk_streams`]), so a seed gives the
//! same tuples in the same order for any number of threads.
//!
//! [`LearnedDual`] pairs a [`ScanFeatures`] map with a trained [`PoseSampler`]: `prepare` computes the features of
//! a scan and the sampler's query once per reading, `sample` draws poses, and `log_density` returns the exact
//! density of the draws, so the filter can weight dual samples by `p(o | x) / q̄(x)`. It saves and loads the
//! sampler under the map's fingerprint and a fingerprint of the features and the sensor parameters, so a sampler
//! trained for another map or sensor is refused.
//!
//! ```
//! use mcl_density_tree::{LearnedSampler, LearnedSamplerBuilder};
//! use mcl_filter::{DualSampler, Rng, seeded};
//! use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Pose2, RayCastConfig, RayFan};
//! use mcl_sensors::learned::pose_bounds;
//! use mcl_sensors::{
//!     ArticleFeatures, LearnedDual, RangeScan, SyntheticConfig, free_space_of, recommended_grid_config,
//!     synthetic_training_set,
//! };
//! use std::f64::consts::{FRAC_PI_2, PI};
//!
//! // A 6 m × 4 m room at 10 cm, walled, with a wall stub in the middle of its bottom side.
//! let mut map = OccupancyGrid::filled(GridGeometry::new(60, 40, 0.1, Pose2::IDENTITY)?, Occupancy::Free);
//! for i in 0..60 {
//!     map[(i, 0)] = Occupancy::Occupied;
//!     map[(i, 39)] = Occupancy::Occupied;
//! }
//! for j in 0..40 {
//!     map[(0, j)] = Occupancy::Occupied;
//!     map[(59, j)] = Occupancy::Occupied;
//!     if j < 20 {
//!         map[(30, j)] = Occupancy::Occupied;
//!     }
//! }
//! // A noise-free 60-beam laser (a real one would add noise: the beam model's `simulate` does).
//! let mask = map.block_mask(&RayCastConfig::default());
//! let fan = RayFan::evenly_spaced(-FRAC_PI_2, FRAC_PI_2, 60);
//! let simulate = |x: &Pose2, _: &mut Rng| {
//!     let mut ranges = vec![0.0; 60];
//!     mask.cast_fan(x, &fan, 10.0, &mut ranges);
//!     let (angle_min, angle_increment, sensor_in_robot) = (-FRAC_PI_2, PI / 59.0, Pose2::IDENTITY);
//!     RangeScan { angle_min, angle_increment, max_range: 10.0, sensor_in_robot, ranges }
//! };
//!
//! // Train off line: x uniform over the free space, o ~ p(o | x), features f(o).
//! let free = free_space_of(&map)?;
//! let training = SyntheticConfig { scans: 20_000, seed: 1 };
//! let set = synthetic_training_set(&ArticleFeatures, &free, &simulate, &training)?;
//! let config = recommended_grid_config(pose_bounds(&map), 3, set.len());
//! let mut builder = LearnedSamplerBuilder::new(config)?.with_support(free)?;
//! set.add_to(&mut builder)?;
//! let dual = LearnedDual::new(ArticleFeatures, builder.build()?, 0)?;
//!
//! // On line: condition on a scan once, then draw poses and their exact density.
//! let scan = simulate(&Pose2::new(1.5, 2.5, 0.3), &mut seeded(0));
//! let prepared = dual.prepare(&scan).expect("a usable scan");
//! let mut rng = seeded(2);
//! let x = dual.sample(&prepared, &mut rng);
//! assert!(dual.log_density(&prepared, &x).unwrap().is_finite());
//!
//! // Save with the map's fingerprint; loading checks it.
//! let mut file = Vec::new();
//! dual.save(&mut file, &map)?;
//! let again = LearnedDual::<_, LearnedSampler>::load(&file[..], ArticleFeatures, 0, &map)?;
//! assert_eq!(again, dual);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::features::ScanFeatures;
use crate::scan::RangeScan;
use mcl_density_tree::{
    FeatureError, Fingerprints, FreeSpace, LearnedError, LearnedSampler, LearnedSamplerBuilder, PersistError,
    PoolSampler, PoolSamplerBuilder, PoseBox, PoseSampler, SamplerFile, SupportError,
};
use mcl_filter::{CHUNK, DualSampler, ParticleSet, Rng, SensorModel, chunk_streams, seeded};
use mcl_geometry::{Fnv1a64, OccupancyGrid, Pose2};
use rand::RngExt;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::io::{Read, Write};
use std::path::Path;
use std::time::Instant;
use thiserror::Error;

/// Why training or a learned dual sampler failed.
#[derive(Debug, Error)]
pub enum LearnedDualError {
    /// The map cannot give a free-space set.
    #[error("learned dual sampler: map free space: {0}")]
    FreeSpace(#[from] SupportError),
    /// The map's grid is rotated; free-space sets are axis-aligned.
    #[error("learned dual sampler: the map's origin has yaw {0} rad; only axis-aligned maps are supported")]
    RotatedMap(f64),
    /// The sampler could not be built or queried.
    #[error("learned dual sampler: {0}")]
    Sampler(#[from] LearnedError),
    /// The feature map and the sampler disagree on the number of features.
    #[error("learned dual sampler: the feature map gives {features} features, the sampler expects {sampler}")]
    Dimension {
        /// Features computed by the feature map.
        features: usize,
        /// Features the sampler was trained on.
        sampler: usize,
    },
    /// A training configuration field was out of range.
    #[error("learned dual sampler training: {field} = {value} is out of range ({expected})")]
    Config {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A scan was invalid.
    #[error("learned dual sampler: {0}")]
    Scan(#[from] crate::scan::ScanError),
    /// A scan's features could not be placed in the sampler's feature space.
    #[error("learned dual sampler: {0}")]
    Features(#[from] FeatureError),
    /// Saving or loading failed; a sampler built for another map or sensor is refused here.
    #[error("learned dual sampler file: {0}")]
    Persist(#[from] PersistError),
}

/// The free space of an axis-aligned occupancy grid as a [`FreeSpace`] set (one bit per cell).
pub fn free_space_of(map: &OccupancyGrid) -> Result<FreeSpace, LearnedDualError> {
    let g = map.geometry();
    if !g.is_axis_aligned() {
        return Err(LearnedDualError::RotatedMap(g.origin().theta));
    }
    let (w, h) = (g.width(), g.height());
    let too_big = || SupportError::Geometry("grid larger than 2^32 cells per side");
    let (w, h) = (u32::try_from(w).map_err(|_| too_big())?, u32::try_from(h).map_err(|_| too_big())?);
    Ok(FreeSpace::from_indices([g.origin().x, g.origin().y], g.resolution(), w, h, &map.free_cell_indices())?)
}

/// The pose domain of a map: its world bounding box × headings `[−π, π]`.
pub fn pose_bounds(map: &OccupancyGrid) -> PoseBox {
    let (lo, hi) = map.geometry().world_bounds();
    PoseBox::planar(lo.x, hi.x, lo.y, hi.y)
}

/// A pose uniform over the free space × headings `[−π, π)`.
#[inline]
pub fn uniform_free_pose(free: &FreeSpace, rng: &mut Rng) -> Pose2 {
    let [x, y] = free.sample(rng);
    Pose2::new(x, y, PI * (2.0 * rng.random::<f64>() - 1.0))
}

/// Something that accepts training tuples `⟨f(o), x, w⟩`: the builders of `mcl-density-tree`.
pub trait TrainingSink {
    /// Adds one tuple (the builders drop and count non-finite or zero-weight tuples).
    fn add_tuple(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError>;
}

impl TrainingSink for LearnedSamplerBuilder {
    fn add_tuple(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        self.add(features, pose, weight)
    }
}

impl TrainingSink for PoolSamplerBuilder {
    fn add_tuple(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        self.add(features, pose, weight)
    }
}

/// Training tuples in generation order, with how they were made.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainingSet {
    dim: usize,
    features: Vec<f64>,
    poses: Vec<Pose2>,
    weights: Vec<f64>,
    /// How the set was generated.
    pub report: TrainingReport,
}

/// Counts and timings of generating a training set.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrainingReport {
    /// Readings simulated or given.
    pub readings: usize,
    /// Tuples produced.
    pub tuples: usize,
    /// Readings whose features were not all finite (their tuples are kept; the builders drop them).
    pub non_finite_features: usize,
    /// Wall-clock seconds spent generating.
    pub seconds: f64,
}

impl TrainingSet {
    /// Number of features per tuple.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of tuples.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no tuples.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Tuple `i`: its features, pose and weight.
    pub fn get(&self, i: usize) -> (&[f64], Pose2, f64) {
        (&self.features[i * self.dim..(i + 1) * self.dim], self.poses[i], self.weights[i])
    }

    /// Feeds every tuple, in order, into a builder.
    pub fn add_to<S: TrainingSink>(&self, sink: &mut S) -> Result<(), LearnedError> {
        for i in 0..self.len() {
            let (f, p, w) = self.get(i);
            sink.add_tuple(f, p, w)?;
        }
        Ok(())
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        (self.features.capacity() + self.weights.capacity()) * 8 + self.poses.capacity() * 24
    }

    fn from_chunks(dim: usize, chunks: Vec<Chunk>, readings: usize, start: Instant) -> Self {
        let n: usize = chunks.iter().map(|c| c.poses.len()).sum();
        let mut set = TrainingSet {
            dim,
            features: Vec::with_capacity(n * dim),
            poses: Vec::with_capacity(n),
            weights: Vec::with_capacity(n),
            report: TrainingReport::default(),
        };
        let mut non_finite = 0;
        for c in chunks {
            set.features.extend_from_slice(&c.features);
            set.poses.extend_from_slice(&c.poses);
            set.weights.extend_from_slice(&c.weights);
            non_finite += c.non_finite;
        }
        set.report = TrainingReport {
            readings,
            tuples: n,
            non_finite_features: non_finite,
            seconds: start.elapsed().as_secs_f64(),
        };
        set
    }
}

#[derive(Default)]
struct Chunk {
    features: Vec<f64>,
    poses: Vec<Pose2>,
    weights: Vec<f64>,
    non_finite: usize,
}

/// Configuration of synthetic training (the article's §5, scheme 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SyntheticConfig {
    /// Number of training scans (the article: about a million; 3 × 10⁵ – 10⁶ serve a building).
    pub scans: usize,
    /// Seed of the master random stream.
    pub seed: u64,
}

/// Synthetic training tuples: for each of `config.scans` scans, a pose `x` uniform over `free` × headings, a scan
/// `o = simulate(x, rng)` drawn from `p(o | x)`, and the tuple `⟨features(o), x, 1⟩`. Parallel and deterministic
/// (module documentation).
pub fn synthetic_training_set<F, S>(
    features: &F,
    free: &FreeSpace,
    simulate: S,
    config: &SyntheticConfig,
) -> Result<TrainingSet, LearnedDualError>
where
    F: ScanFeatures + ?Sized,
    S: Fn(&Pose2, &mut Rng) -> RangeScan + Sync,
{
    if config.scans == 0 {
        return Err(LearnedDualError::Config { field: "scans", value: 0.0, expected: ">= 1" });
    }
    let start = Instant::now();
    let d = features.dim();
    let mut master = seeded(config.seed);
    let streams = chunk_streams(&mut master, config.scans);
    let chunks: Vec<Chunk> = streams
        .into_par_iter()
        .enumerate()
        .map(|(k, mut rng)| {
            let n = CHUNK.min(config.scans - k * CHUNK);
            let mut c = Chunk {
                features: vec![0.0; n * d],
                poses: Vec::with_capacity(n),
                weights: vec![1.0; n],
                non_finite: 0,
            };
            for i in 0..n {
                let x = uniform_free_pose(free, &mut rng);
                let scan = simulate(&x, &mut rng);
                let f = &mut c.features[i * d..(i + 1) * d];
                features.compute(&scan, f);
                c.non_finite += usize::from(f.iter().any(|v| !v.is_finite()));
                c.poses.push(x);
            }
            c
        })
        .collect();
    Ok(TrainingSet::from_chunks(d, chunks, config.scans, start))
}

/// Configuration of importance-sampled training from real readings (the article's §5, scheme 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImportanceConfig {
    /// `K`: uniform poses drawn per reading.
    pub poses_per_reading: usize,
    /// Tuples whose normalised weight is below this fraction of the reading's largest weight are dropped (they
    /// would not change the trees; 0 keeps all). In [0, 1).
    pub min_relative_weight: f64,
    /// Seed of the master random stream.
    pub seed: u64,
}

impl Default for ImportanceConfig {
    fn default() -> Self {
        Self { poses_per_reading: 10_000, min_relative_weight: 1e-6, seed: 0 }
    }
}

/// Training tuples from readings with unknown poses (module documentation): per reading `o_j`, `K` poses uniform
/// over `free` × headings, each weighted by `p(o_j | x) / Σ_k p(o_j | x_k)` from `model` (the sum over the poses
/// kept, those above `min_relative_weight` of the largest, so each reading's weights sum to one). Readings whose
/// poses all have zero likelihood contribute nothing. Parallel over readings and deterministic (one stream per
/// reading).
pub fn importance_training_set<F, M>(
    features: &F,
    free: &FreeSpace,
    model: &M,
    readings: &[RangeScan],
    config: &ImportanceConfig,
) -> Result<TrainingSet, LearnedDualError>
where
    F: ScanFeatures + ?Sized,
    M: SensorModel<Reading = RangeScan>,
{
    let k = config.poses_per_reading;
    if k == 0 {
        return Err(LearnedDualError::Config { field: "poses_per_reading", value: 0.0, expected: ">= 1" });
    }
    let rel = config.min_relative_weight;
    if !(0.0..1.0).contains(&rel) {
        return Err(LearnedDualError::Config { field: "min_relative_weight", value: rel, expected: "in [0, 1)" });
    }
    let start = Instant::now();
    let d = features.dim();
    let mut master = seeded(config.seed);
    // One stream per reading: the streams of chunk_streams for readings × CHUNK items.
    let streams = chunk_streams(&mut master, readings.len() * CHUNK);
    let chunks: Vec<Chunk> = readings
        .par_iter()
        .zip(streams)
        .map(|(scan, mut rng)| {
            let mut f = vec![0.0; d];
            features.compute(scan, &mut f);
            let mut poses = ParticleSet::with_len(k);
            for i in 0..k {
                poses.set_pose(i, uniform_free_pose(free, &mut rng));
            }
            let mut logw = vec![0.0; k];
            let prepared = model.prepare(scan);
            model.log_likelihoods(&prepared, poses.poses(), &mut logw);
            let max = logw.iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max);
            let mut c = Chunk { non_finite: usize::from(f.iter().any(|v| !v.is_finite())), ..Chunk::default() };
            if !max.is_finite() {
                return c;
            }
            // Relative weights; those kept are normalised to sum to one.
            let keep = |l: f64| {
                let w = if l.is_nan() { 0.0 } else { (l - max).exp() };
                (w > rel && w > 0.0).then_some(w)
            };
            let total: f64 = logw.iter().filter_map(|&l| keep(l)).sum();
            for (i, &l) in logw.iter().enumerate() {
                if let Some(w) = keep(l) {
                    c.features.extend_from_slice(&f);
                    c.poses.push(poses.pose(i));
                    c.weights.push(w / total);
                }
            }
            c
        })
        .collect();
    Ok(TrainingSet::from_chunks(d, chunks, readings.len(), start))
}

/// A grid-sampler configuration for `scans` training scans of `dim` features over `bounds`: quantile axes with
/// `⌊(scans / 300)^(1/dim)⌋` bins each (at least 2), so that a cell holds about 300 training scans, and trees that
/// split every node holding at least 3 poses (`min_split_count = 3`, no mass threshold), so a leaf holds at most
/// two. On the office and CSAIL maps (tests `learned_office`, `learned_csail`) finer leaves raised the fraction of
/// dual samples near the true pose markedly (coarse leaves smear a cell's mass over poses far from the data), and
/// `min_split_count = 3` keeps a CSAIL sampler from 3 × 10⁵ scans within 20 MB, the size a building's sampler should keep to (2 doubles it).
pub fn recommended_grid_config(bounds: PoseBox, dim: usize, scans: usize) -> mcl_density_tree::LearnedSamplerConfig {
    let bins = ((scans as f64 / 300.0).powf(1.0 / dim.max(1) as f64).floor() as u32).max(2);
    let axes = vec![mcl_density_tree::AxisSpec::Quantile { bins }; dim];
    let mut config = mcl_density_tree::LearnedSamplerConfig::new(bounds, axes);
    config.tree.min_split_count = 3;
    config.tree.mass_threshold = 1e-9;
    config
}

/// Heap memory of a trained sampler (a learned laser sampler for a building should fit in 20 MB).
pub trait SamplerMemory {
    /// Heap bytes held.
    fn memory_bytes(&self) -> usize;
}

impl SamplerMemory for LearnedSampler {
    fn memory_bytes(&self) -> usize {
        LearnedSampler::memory_bytes(self)
    }
}

impl SamplerMemory for PoolSampler {
    fn memory_bytes(&self) -> usize {
        PoolSampler::memory_bytes(self)
    }
}

/// The combined fingerprint of a feature map and the sensor parameters its training scans were drawn with.
pub fn features_fingerprint<F: ScanFeatures + ?Sized>(features: &F, sensor_fingerprint: u64) -> u64 {
    let mut h = Fnv1a64::new();
    h.write(b"mcl-sensors/LearnedDual/v1");
    h.write_u64(features.fingerprint());
    h.write_u64(sensor_fingerprint);
    h.finish()
}

/// A sensor fingerprint for samplers trained with [`crate::BeamModel::simulate`]: every field of the beam model's
/// parameters and of the simulated scan geometry, hashed with FNV-1a 64 (stable across platforms).
pub fn beam_model_fingerprint(params: &crate::BeamModelParams, geometry: &crate::ScanGeometry) -> u64 {
    let mut h = Fnv1a64::new();
    h.write(b"mcl-sensors/BeamModel/v1");
    for v in [
        params.mixture.z_hit,
        params.mixture.z_short,
        params.mixture.z_max,
        params.mixture.z_rand,
        params.mixture.sigma_hit,
        params.mixture.lambda_short,
        params.laser_max_range,
        params.mixture.max_range_width,
    ] {
        h.write_f64(v);
    }
    h.write_u64(params.max_beams as u64);
    match params.backend {
        crate::RaycastBackend::Online => h.write_u64(0),
        crate::RaycastBackend::RangeTable { angle_bins } => {
            h.write_u64(1);
            h.write_u64(angle_bins as u64);
        }
        crate::RaycastBackend::CompressedTable { angle_bins } => {
            h.write_u64(2);
            h.write_u64(angle_bins as u64);
        }
    }
    h.write(&[u8::from(params.raycast.unknown_blocks), u8::from(params.raycast.outside_blocks)]);
    for v in [geometry.angle_min, geometry.angle_increment] {
        h.write_f64(v);
    }
    h.write_u64(geometry.n_beams as u64);
    let s = geometry.sensor_in_robot;
    for v in [s.x, s.y, s.theta] {
        h.write_f64(v);
    }
    h.finish()
}

/// A learned dual sampler for range scans: `q̄(x | o) = q̄(x | f(o))` from a trained [`PoseSampler`] and the
/// [`ScanFeatures`] it was trained with (the article's §5, eq. 27). Its density is exact for what it draws.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnedDual<F, P> {
    features: F,
    sampler: P,
    sensor_fingerprint: u64,
}

/// A scan conditioned for dual sampling: its features and the sampler's query.
#[derive(Clone, Debug)]
pub struct PreparedScan<Q> {
    features: Vec<f64>,
    query: Q,
}

impl<Q> PreparedScan<Q> {
    /// The scan's features.
    pub fn features(&self) -> &[f64] {
        &self.features
    }

    /// The sampler's query.
    pub fn query(&self) -> &Q {
        &self.query
    }
}

impl<F: ScanFeatures, P: PoseSampler> LearnedDual<F, P> {
    /// Pairs a feature map with a sampler trained on its features; `sensor_fingerprint` identifies the sensor
    /// model (parameters, beam layout) that produced the training scans.
    pub fn new(features: F, sampler: P, sensor_fingerprint: u64) -> Result<Self, LearnedDualError> {
        if features.dim() != sampler.feature_dim() {
            return Err(LearnedDualError::Dimension { features: features.dim(), sampler: sampler.feature_dim() });
        }
        Ok(Self { features, sampler, sensor_fingerprint })
    }

    /// The feature map.
    pub fn features(&self) -> &F {
        &self.features
    }

    /// The trained sampler.
    pub fn sampler(&self) -> &P {
        &self.sampler
    }

    /// The sensor fingerprint given at construction.
    pub fn sensor_fingerprint(&self) -> u64 {
        self.sensor_fingerprint
    }

    /// The fingerprints a file of this sampler carries for `map`.
    pub fn fingerprints(&self, map: &OccupancyGrid) -> Fingerprints {
        Fingerprints { map: map.fingerprint(), features: features_fingerprint(&self.features, self.sensor_fingerprint) }
    }

    /// Conditions on a scan: `None` if the scan is invalid ([`RangeScan::validate`]) or a feature is not finite.
    pub fn prepare_scan(&self, scan: &RangeScan) -> Option<PreparedScan<P::Query>> {
        self.try_prepare(scan).ok()
    }

    /// [`LearnedDual::prepare_scan`] with the reason for a refusal.
    pub fn try_prepare(&self, scan: &RangeScan) -> Result<PreparedScan<P::Query>, LearnedDualError> {
        scan.validate()?;
        let mut features = vec![0.0; self.features.dim()];
        self.features.compute(scan, &mut features);
        let query = self.sampler.prepare(&features)?;
        Ok(PreparedScan { features, query })
    }
}

impl<F: ScanFeatures, P: PoseSampler + SamplerFile> LearnedDual<F, P> {
    /// Writes the sampler with the fingerprints of `map` and of the features and sensor.
    pub fn save<W: Write>(&self, writer: W, map: &OccupancyGrid) -> Result<(), LearnedDualError> {
        Ok(mcl_density_tree::save(writer, &self.sampler, self.fingerprints(map))?)
    }

    /// Reads a sampler saved by [`LearnedDual::save`]; a file written for another map, another feature map or
    /// other sensor parameters is refused with [`PersistError::FingerprintMismatch`].
    pub fn load<R: Read>(
        reader: R,
        features: F,
        sensor_fingerprint: u64,
        map: &OccupancyGrid,
    ) -> Result<Self, LearnedDualError> {
        let expected =
            Fingerprints { map: map.fingerprint(), features: features_fingerprint(&features, sensor_fingerprint) };
        let sampler: P = mcl_density_tree::load_sampler(reader, expected)?;
        Self::new(features, sampler, sensor_fingerprint)
    }

    /// [`LearnedDual::load`] from a file.
    pub fn load_from_path(
        path: &Path,
        features: F,
        sensor_fingerprint: u64,
        map: &OccupancyGrid,
    ) -> Result<Self, LearnedDualError> {
        let file =
            std::fs::File::open(path).map_err(|source| PersistError::Io { path: Some(path.to_path_buf()), source })?;
        Self::load(std::io::BufReader::new(file), features, sensor_fingerprint, map)
    }
}

impl<F: ScanFeatures, P: PoseSampler> DualSampler for LearnedDual<F, P> {
    type Reading = RangeScan;
    type Prepared = PreparedScan<P::Query>;

    fn prepare(&self, reading: &RangeScan) -> Option<Self::Prepared> {
        self.prepare_scan(reading)
    }

    fn sample(&self, prepared: &Self::Prepared, rng: &mut Rng) -> Pose2 {
        self.sampler.sample_prepared(&prepared.query, rng)
    }

    fn log_density(&self, prepared: &Self::Prepared, pose: &Pose2) -> Option<f64> {
        Some(self.sampler.log_density_prepared(&prepared.query, pose))
    }
}
