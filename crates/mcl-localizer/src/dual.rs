//! The learned dual sampler of a map and a laser (the article's §5): training from synthetic scans, saving with the
//! fingerprints of the map and of the training configuration, loading (a file made for another map or sensor is
//! refused) and a cache that retrains only when the configuration changed.
//!
//! Training follows the article's first scheme (§5): poses uniform over the map's free space × headings, a scan
//! simulated at each, the features of each scan, and a sampler over `⟨f(o), x⟩`. Three samplers are offered
//! (`dual_sampler`):
//!
//! - **`neighbour`** (the default): the nearest-neighbour dual sampler of `mcl_sensors::neighbour_dual` with the
//!   order-statistic features of `mcl_sensors::quantile_features` (`dual_features: quantile`). Its training scans
//!   have the geometry of the log's laser (first angle, increment, beam count, mounting), `dual_beams` of its beams
//!   chosen as the features choose them from real scans, cast exactly through the map's occupied cells with 2 cm
//!   noise; a beam reaching the log's maximum range reads as a no-return, and so does one at or beyond
//!   `laser_max_range` when that is shorter. The sampler answers a scan with boxes around the poses of the
//!   training scans whose features are nearest; its density is exact.
//! - **`grid`** and **`pool`**, with the article's or the robust features (`article`, `robust`, `rich`): the
//!   training scans are drawn from the laser **beam model** (ray casting plus the four-part mixture, whatever
//!   model the filter weights with, since the beam model is the one that describes how a laser produces
//!   readings) on `dual_beams` beams over the 180° in front of the laser; real scans are queried with the same
//!   number of beams (evenly spaced), so simulated and real features are computed alike.

use crate::params::{DualFeatures, DualSamplerKind, LocalizationParams};
use mcl_density_tree::{
    AxisSpec, LearnedSampler, LearnedSamplerBuilder, LearnedSamplerConfig, PoolSampler, PoolSamplerBuilder,
    PoolSamplerConfig,
};
use mcl_filter::{DualSampler, Either, Rng};
use mcl_geometry::{Fnv1a64, OccupancyGrid, Pose2};
use mcl_sensors::features::FeatureConfigError;
use mcl_sensors::learned::pose_bounds;
use mcl_sensors::{
    ArticleFeatures, BeamModelParams, LearnedDual, LearnedDualError, MixtureParams, NeighbourDual, NeighbourDualConfig,
    RangeScan, RobustFeatureConfig, ScanFeatures, ScanGeometry, Subsampled, SyntheticConfig, free_space_of,
    load_neighbour_dual_from_path, synthetic_training_set, train_neighbour_dual,
};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use thiserror::Error;

/// The feature map of a real-data sampler: one of the feature sets, on `dual_beams` evenly spaced beams.
pub type RealFeatures = Subsampled<Box<dyn ScanFeatures>>;

/// Why a dual sampler could not be trained, saved or loaded.
#[derive(Debug, Error)]
pub enum DualError {
    /// The sensor or training configuration was refused.
    #[error("dual sampler: {0}")]
    Features(#[from] FeatureConfigError),
    /// The simulator's laser parameters were refused.
    #[error("dual sampler: simulator laser: {0}")]
    Sensor(#[from] mcl_sensors::SensorParamsError),
    /// Training, building or persistence failed.
    #[error(transparent)]
    Learned(#[from] LearnedDualError),
    /// The sampler could not be built.
    #[error("dual sampler: {0}")]
    Build(#[from] mcl_density_tree::LearnedError),
    /// The sampler does not read these features (see [`DualSamplerKind::reads`]).
    #[error(
        "dual sampler: `dual_features: {}` does not go with `dual_sampler: {}`",
        features.name(),
        sampler.name()
    )]
    Conflict {
        /// The sampler asked for.
        sampler: DualSamplerKind,
        /// The features asked for.
        features: DualFeatures,
    },
}

/// Everything a trained sampler depends on besides the map: it is hashed into the file's fingerprint.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DualTraining {
    /// The feature set.
    pub features: DualFeatures,
    /// The sampler structure.
    pub sampler: DualSamplerKind,
    /// Synthetic training scans.
    pub scans: usize,
    /// Beams of the features (and of the simulated scans).
    pub beams: usize,
    /// The grid and pool samplers: the beam model the training scans are drawn from.
    pub simulator: BeamModelParams,
    /// The log's laser: its beams and its mounting in the robot frame (the neighbour sampler's training scans have
    /// its beams; the grid and pool samplers use its mounting).
    pub laser: ScanGeometry,
    /// The maximum range the log's scans report, metres.
    pub log_max_range: f64,
    /// The maximum range of the parameters (`laser_max_range`, or the log's), metres.
    pub max_range: f64,
    /// Seed of the training stream.
    pub seed: u64,
}

impl DualTraining {
    /// The training configuration of a parameter set, for the log's laser `laser` (beams and mounting, as the
    /// filter sees them: `ScanConversion::geometry`) whose scans report the maximum range `log_max_range`.
    ///
    /// The grid and pool samplers' simulator keeps `sigma_hit`, `lambda_short` and the maximum range of the
    /// parameters; its weights are the parameters' when they form a valid beam mixture (`laser_model_type: beam`),
    /// otherwise a mixture of 85% hits, 5% short readings, 5% max-range failures and 5% random readings.
    pub fn of(params: &LocalizationParams, laser: ScanGeometry, log_max_range: f64, seed: u64) -> Self {
        let max_range = params.max_range_for(log_max_range);
        let m = &params.mixture;
        let sum = m.z_hit + m.z_short + m.z_max + m.z_rand;
        let mixture = if (sum - 1.0).abs() <= 1e-6 {
            *m
        } else {
            MixtureParams { z_hit: 0.85, z_short: 0.05, z_max: 0.05, z_rand: 0.05, ..*m }
        };
        let simulator = BeamModelParams {
            mixture: MixtureParams { max_range_width: BeamModelParams::default().mixture.max_range_width, ..mixture },
            laser_max_range: max_range,
            max_beams: params.dual_beams,
            ..BeamModelParams::default()
        };
        Self {
            features: params.dual_features,
            sampler: params.dual_sampler,
            scans: params.dual_training_scans,
            beams: params.dual_beams,
            simulator,
            laser,
            log_max_range,
            max_range,
            seed,
        }
    }

    /// Refuses features the sampler does not read.
    fn check(&self) -> Result<(), DualError> {
        if self.sampler.reads(self.features) {
            Ok(())
        } else {
            Err(DualError::Conflict { sampler: self.sampler, features: self.features })
        }
    }

    /// A fingerprint of the whole configuration (stable across runs and platforms).
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sim/real/DualTraining/v1");
        h.write(&[self.features as u8, self.sampler as u8]);
        if self.sampler == DualSamplerKind::Neighbour {
            // Every field of the neighbour sampler's training, the features' configuration included.
            let c = self.neighbour_config();
            h.write_u64(c.fingerprint());
            let f = &c.features;
            for v in [f.cog_clip, f.no_return_range, f.range_clip, f.sector_quantile] {
                h.write_f64(v);
            }
            h.write(&[u8::from(f.skip_no_returns)]);
            h.write_u64(u64::from(f.sectors));
            h.write_u64(f.quantiles.len() as u64);
            for &q in &f.quantiles {
                h.write_f64(q);
            }
            return h.finish();
        }
        // The grid and pool samplers' fingerprint, as files made before the neighbour sampler carry it.
        h.write_u64(self.scans as u64);
        h.write_u64(self.beams as u64);
        let s = &self.simulator;
        for v in [
            s.mixture.z_hit,
            s.mixture.z_short,
            s.mixture.z_max,
            s.mixture.z_rand,
            s.mixture.sigma_hit,
            s.mixture.lambda_short,
            s.laser_max_range,
            s.mixture.max_range_width,
        ] {
            h.write_f64(v);
        }
        // The mounting read from a log's poses varies in the last digits from log to log of one robot: 0.1 mm and
        // 0.1 mrad are the same laser.
        let mounting = self.laser.sensor_in_robot;
        for v in [mounting.x, mounting.y, mounting.theta] {
            h.write_f64((v * 1e4).round() + 0.0);
        }
        h.write_u64(self.seed);
        h.finish()
    }

    /// The neighbour sampler's training: `NeighbourDualConfig::new` for the log's laser and maximum range, with
    /// these scans, beams and seed, and beams at or beyond `laser_max_range` read as no-returns when it is shorter
    /// than the log's maximum range.
    pub fn neighbour_config(&self) -> NeighbourDualConfig {
        let mut c = NeighbourDualConfig::new(self.laser, self.log_max_range, self.seed);
        c.scans = self.scans;
        c.beams = self.beams;
        if self.max_range < self.log_max_range {
            c.features.no_return_range = self.max_range;
        }
        c
    }

    /// The feature map of the grid and pool samplers.
    pub fn feature_map(&self) -> Result<RealFeatures, DualError> {
        let inner: Box<dyn ScanFeatures> = match self.features {
            DualFeatures::Article => Box::new(ArticleFeatures),
            DualFeatures::Robust => Box::new(RobustFeatureConfig::default().validate()?),
            DualFeatures::Rich => Box::new(RobustFeatureConfig::rich().validate()?),
            DualFeatures::Quantile => {
                return Err(DualError::Conflict { sampler: self.sampler, features: self.features });
            }
        };
        Ok(Subsampled::new(inner, self.beams)?)
    }

    /// The geometry of the grid and pool samplers' simulated scans: `beams` beams over the 180° in front of the
    /// laser.
    pub fn geometry(&self) -> ScanGeometry {
        ScanGeometry::front_180(self.beams).with_sensor(self.laser.sensor_in_robot)
    }
}

/// The grid sampler on real-scan features.
pub type GridDual = LearnedDual<RealFeatures, LearnedSampler>;

/// The nearest-neighbour pool sampler on real-scan features.
pub type PoolDual = LearnedDual<RealFeatures, PoolSampler>;

/// The samplers a [`RealDual`] holds: the neighbour sampler, or a grid or a pool sampler.
pub type RealSampler = Either<NeighbourDual, Either<GridDual, PoolDual>>;

/// A trained dual sampler for real scans: the neighbour, grid or pool sampler, as the training configuration
/// chose.
pub struct RealDual {
    /// The sampler.
    pub sampler: RealSampler,
}

/// What training took and made.
#[derive(Clone, Debug, Default, Serialize)]
pub struct TrainingReport {
    /// Training scans simulated.
    pub scans: usize,
    /// Seconds spent simulating scans and computing features.
    pub simulate_s: f64,
    /// Seconds spent building the sampler.
    pub build_s: f64,
    /// Heap bytes of the sampler.
    pub memory_bytes: usize,
    /// Whether the sampler was read from a cache file instead of trained.
    pub from_cache: bool,
}

impl TrainingReport {
    /// What `mcl tree` prints about a sampler trained with `training` in `seconds` and saved to `out` (a file of
    /// `file_bytes`).
    pub fn summary(&self, training: &DualTraining, seconds: f64, out: &Path, file_bytes: Option<u64>) -> String {
        format!(
            "trained a {} sampler with {} features on {} scans in {seconds:.1} s (simulation {:.1} s, build {:.1} \
             s), {:.1} MB in memory; wrote {} ({:.1} MB)",
            training.sampler.name(),
            training.features.name(),
            self.scans,
            self.simulate_s,
            self.build_s,
            self.memory_bytes as f64 / 1e6,
            out.display(),
            file_bytes.map_or(f64::NAN, |b| b as f64 / 1e6)
        )
    }
}

impl RealDual {
    /// Trains a sampler for `map` (module documentation).
    pub fn train(map: &OccupancyGrid, training: &DualTraining) -> Result<(Self, TrainingReport), DualError> {
        training.check()?;
        match training.sampler {
            DualSamplerKind::Neighbour => {
                let (dual, report) = train_neighbour_dual(map, &training.neighbour_config())?;
                let report = TrainingReport {
                    scans: report.scans,
                    simulate_s: report.simulate_seconds,
                    build_s: report.build_seconds,
                    memory_bytes: report.memory_bytes,
                    from_cache: false,
                };
                Ok((RealDual { sampler: Either::Left(dual) }, report))
            }
            DualSamplerKind::Grid => Self::train_on_features(map, training, true),
            DualSamplerKind::Pool => Self::train_on_features(map, training, false),
        }
    }

    /// Trains the grid (`grid`) or the pool sampler on beam-model scans (module documentation).
    fn train_on_features(
        map: &OccupancyGrid,
        training: &DualTraining,
        grid: bool,
    ) -> Result<(Self, TrainingReport), DualError> {
        let t0 = Instant::now();
        let features = training.feature_map()?;
        let free = free_space_of(map)?;
        let model = training.simulator.validate(map)?;
        let geometry = training.geometry();
        let set = synthetic_training_set(
            &features,
            &free,
            |x: &Pose2, rng: &mut Rng| model.simulate(x, &geometry, rng),
            &SyntheticConfig { scans: training.scans, seed: training.seed },
        )?;
        let simulate_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let bounds = pose_bounds(map);
        let fingerprint = training.fingerprint();
        let sampler = if grid {
            // About 200 training scans per feature cell.
            let bins = ((set.len() as f64 / 200.0).powf(1.0 / set.dim() as f64).floor() as u32).max(2);
            let config = LearnedSamplerConfig::new(bounds, vec![AxisSpec::Quantile { bins }; set.dim()]);
            let mut b = LearnedSamplerBuilder::new(config)?.with_support(free)?;
            b.reserve(set.len());
            set.add_to(&mut b)?;
            Either::Left(LearnedDual::new(features, b.build()?, fingerprint)?)
        } else {
            let config = PoolSamplerConfig::new(bounds, set.dim());
            let mut b = PoolSamplerBuilder::new(config)?.with_support(free)?;
            set.add_to(&mut b)?;
            Either::Right(LearnedDual::new(features, b.build()?, fingerprint)?)
        };
        let dual = RealDual { sampler: Either::Right(sampler) };
        let report = TrainingReport {
            scans: training.scans,
            simulate_s,
            build_s: t1.elapsed().as_secs_f64(),
            memory_bytes: dual.memory_bytes(),
            from_cache: false,
        };
        Ok((dual, report))
    }

    /// Heap bytes of the sampler.
    pub fn memory_bytes(&self) -> usize {
        match &self.sampler {
            Either::Left(d) => d.sampler().memory_bytes(),
            Either::Right(Either::Left(d)) => d.sampler().memory_bytes(),
            Either::Right(Either::Right(d)) => d.sampler().memory_bytes(),
        }
    }

    /// The fingerprints a file of this sampler carries for `map`.
    pub fn fingerprints(&self, map: &OccupancyGrid) -> mcl_density_tree::Fingerprints {
        match &self.sampler {
            Either::Left(d) => d.fingerprints(map),
            Either::Right(Either::Left(d)) => d.fingerprints(map),
            Either::Right(Either::Right(d)) => d.fingerprints(map),
        }
    }

    /// Writes the sampler with the fingerprints of `map` and of the training configuration, atomically.
    pub fn save(&self, path: &Path, map: &OccupancyGrid) -> Result<(), DualError> {
        let mut bytes = Vec::new();
        match &self.sampler {
            Either::Left(d) => d.save(&mut bytes, map)?,
            Either::Right(Either::Left(d)) => d.save(&mut bytes, map)?,
            Either::Right(Either::Right(d)) => d.save(&mut bytes, map)?,
        }
        mcl_maps::atomic_write(path, &bytes).map_err(|source| {
            LearnedDualError::Persist(mcl_density_tree::PersistError::Io { path: Some(path.to_path_buf()), source })
        })?;
        Ok(())
    }

    /// The sampler of a localisation run: loaded from `tree` (checked against `map` and `training`, with a hint
    /// to train a matching one when it does not match), or trained, after `announce` is told how many scans.
    pub fn for_run(
        tree: Option<&Path>,
        map: &OccupancyGrid,
        training: &DualTraining,
        announce: impl FnOnce(usize),
    ) -> Result<Self, crate::Error> {
        match tree {
            Some(path) => Self::load(path, map, training).map_err(|e| {
                crate::Error::input(
                    path,
                    format!(
                        "{e} (train it for this map, this log's laser and these parameters with `mcl tree --map \
                         ... --params ... --log ... --out {}`)",
                        path.display()
                    ),
                )
            }),
            None => {
                announce(training.scans);
                Ok(Self::train(map, training)?.0)
            }
        }
    }

    /// Reads a sampler saved by [`RealDual::save`] for this map and training configuration; a file made for another
    /// map or configuration is refused.
    /// A path that is not a regular file (a FIFO, a device) is refused before it is opened.
    pub fn load(path: &Path, map: &OccupancyGrid, training: &DualTraining) -> Result<Self, DualError> {
        training.check()?;
        if let Err(mcl_maps::MapError::NotRegularFile { kind, .. }) = mcl_maps::require_regular_file(path) {
            let source = std::io::Error::other(format!("not a regular file ({kind})"));
            let e = mcl_density_tree::PersistError::Io { path: Some(path.to_path_buf()), source };
            return Err(LearnedDualError::Persist(e).into());
        }
        let sampler = match training.sampler {
            DualSamplerKind::Neighbour => {
                Either::Left(load_neighbour_dual_from_path(path, map, &training.neighbour_config())?)
            }
            DualSamplerKind::Grid => {
                let (features, fp) = (training.feature_map()?, training.fingerprint());
                Either::Right(Either::Left(LearnedDual::load_from_path(path, features, fp, map)?))
            }
            DualSamplerKind::Pool => {
                let (features, fp) = (training.feature_map()?, training.fingerprint());
                Either::Right(Either::Right(LearnedDual::load_from_path(path, features, fp, map)?))
            }
        };
        Ok(RealDual { sampler })
    }

    /// Loads the sampler from `path` if it was made for this map and configuration, else trains one and saves it
    /// there (a stale or unreadable file is replaced).
    pub fn load_or_train(
        path: &Path,
        map: &OccupancyGrid,
        training: &DualTraining,
    ) -> Result<(Self, TrainingReport), DualError> {
        if path.exists()
            && let Ok(dual) = Self::load(path, map, training)
        {
            let memory_bytes = dual.memory_bytes();
            return Ok((
                dual,
                TrainingReport { scans: training.scans, memory_bytes, from_cache: true, ..Default::default() },
            ));
        }
        let (dual, report) = Self::train(map, training)?;
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        dual.save(path, map)?;
        Ok((dual, report))
    }
}

impl DualSampler for RealDual {
    type Reading = RangeScan;
    type Prepared = <RealSampler as DualSampler>::Prepared;

    fn prepare(&self, reading: &RangeScan) -> Option<Self::Prepared> {
        self.sampler.prepare(reading)
    }

    fn sample(&self, prepared: &Self::Prepared, rng: &mut Rng) -> Pose2 {
        self.sampler.sample(prepared, rng)
    }

    fn log_density(&self, prepared: &Self::Prepared, pose: &Pose2) -> Option<f64> {
        self.sampler.log_density(prepared, pose)
    }
}

/// What a sampler file holds, as `(label, value)` lines for a person to read (`mcl tree --inspect`): the
/// fingerprints, the kind of sampler and its configuration, the training tuples it kept and its size in memory.
/// The file is read in full, so a damaged payload is an error here as it would be when loading. With `map`, a last
/// line says whether the file was made for that map.
pub fn describe_file(file: &Path, map: Option<&OccupancyGrid>) -> Result<Vec<(&'static str, String)>, crate::Error> {
    use mcl_density_tree::persist::read_header;
    use mcl_density_tree::{NeighbourSampler, load_sampler};
    mcl_maps::require_regular_file(file)?;
    let open = || {
        std::fs::File::open(file).map(std::io::BufReader::new).map_err(|source| crate::Error::Io {
            path: file.to_path_buf(),
            action: "open",
            source,
        })
    };
    let refused = |e: mcl_density_tree::PersistError| crate::Error::input(file, e.to_string());
    let (fp, kind) = read_header(open()?).map_err(refused)?;
    let size = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0);
    let mut lines = vec![
        ("file", format!("{} ({:.1} MB)", file.display(), size as f64 / 1e6)),
        ("map fingerprint", format!("{:016x}", fp.map)),
        ("training fingerprint", format!("{:016x}", fp.features)),
    ];
    match kind {
        1 => {
            let s: LearnedSampler = load_sampler(open()?, fp).map_err(refused)?;
            let st = s.stats();
            let c = &st.cells;
            lines.extend([
                ("sampler", "feature grid with kd-trees (the article's §5)".to_string()),
                ("features", format!("{} (bins per feature {:?})", s.grid().dim(), st.bins)),
                ("training tuples", format!("{} accepted, {:?}", st.input.accepted, st.input)),
                (
                    "cells",
                    format!(
                        "{} total, {} with a tree, {} sparse, {} empty",
                        c.cells_total, c.cells_with_tree, c.cells_sparse, c.cells_empty
                    ),
                ),
                ("trees", format!("{} ({} leaves, {} nodes)", st.trees, st.leaf_count, st.node_count)),
                ("memory", format!("{:.1} MB", st.memory_bytes as f64 / 1e6)),
            ]);
        }
        2 => {
            let s: PoolSampler = load_sampler(open()?, fp).map_err(refused)?;
            lines.extend([
                ("sampler", format!("nearest-neighbour pools of {} tuples", s.config().pool_size)),
                ("features", s.config().feature_dim.to_string()),
                ("training tuples", format!("{} ({:?})", s.len(), s.input())),
                ("memory", format!("{:.1} MB", s.memory_bytes() as f64 / 1e6)),
            ]);
        }
        3 => {
            let s: NeighbourSampler = load_sampler(open()?, fp).map_err(refused)?;
            let c = s.config();
            let boxes: Vec<String> = c
                .scales
                .iter()
                .map(|b| format!("{} nearest, ±{} m ±{:.0}°", b.neighbours, b.half_width, b.half_heading.to_degrees()))
                .collect();
            let n = s.input();
            lines.extend([
                ("sampler", format!("boxes around the nearest training scans ({})", boxes.join("; "))),
                ("features", format!("{} (rank-normalised, each capped at {} in rank)", c.feature_dim, c.feature_cap)),
                (
                    "training tuples",
                    format!(
                        "{} of {} offered (dropped: {} non-finite, {} with a bad weight, {} outside the free space \
                         once rounded to the stored pose steps)",
                        s.len(),
                        n.accepted + n.non_finite + n.bad_weight + n.outside_bounds,
                        n.non_finite,
                        n.bad_weight,
                        n.outside_bounds
                    ),
                ),
                ("memory", format!("{:.1} MB", s.memory_bytes() as f64 / 1e6)),
            ]);
        }
        k => return Err(crate::Error::input(file, format!("unknown sampler kind {k}"))),
    }
    if let Some(map) = map {
        let same = map.fingerprint() == fp.map;
        lines.push(("made for the map", if same { "yes" } else { "no (another map)" }.to_string()));
    }
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laser::ScanConversion;
    use mcl_density_tree::{FingerprintKind, PersistError};
    use mcl_geometry::RayCastConfig;
    use mcl_logs::LaserScan;

    /// A laser of 181 beams over 180°, mounted ahead of the robot's centre.
    fn laser() -> ScanGeometry {
        ScanGeometry::front_180(181).with_sensor(Pose2::new(0.1, 0.0, 0.0))
    }

    fn training(text: &str, laser: ScanGeometry, log_max_range: f64) -> DualTraining {
        let params = LocalizationParams::parse(text, "p.yaml").unwrap().params;
        DualTraining::of(&params, laser, log_max_range, 5)
    }

    /// A fresh folder (removed when the guard is dropped) and the path of file `name` in it.
    fn temp_file(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::Builder::new().prefix("mcl-localizer-dual-").tempdir().unwrap();
        let path = dir.path().join(name);
        (dir, path)
    }

    /// A log's scan of `laser` at robot pose `x` in `map`: noise-free exact casts through occupied cells, beams
    /// beyond `max_range` as no-returns (`+∞`, as logs write them).
    fn log_scan(map: &OccupancyGrid, laser: &ScanGeometry, x: &Pose2, max_range: f64) -> LaserScan {
        let mask = map.block_mask(&RayCastConfig { unknown_blocks: false, outside_blocks: false });
        let fan = mcl_geometry::RayFan::new(&(0..laser.n_beams).map(|i| laser.angle(i)).collect::<Vec<_>>());
        let mut ranges = vec![0.0; laser.n_beams];
        mask.cast_fan(&x.compose(&laser.sensor_in_robot), &fan, max_range, &mut ranges);
        for r in &mut ranges {
            if *r >= max_range {
                *r = f64::INFINITY;
            }
        }
        LaserScan {
            timestamp: 0.0,
            ranges,
            angle_min: laser.angle_min,
            angle_increment: laser.angle_increment,
            max_range,
            laser_pose_in_robot: laser.sensor_in_robot,
            odom_pose: Pose2::IDENTITY,
        }
    }

    #[test]
    fn the_default_is_the_neighbour_sampler_serving_the_scans_the_filter_sees() {
        let map = mcl_maps::office();
        let t = training("dual_training_scans: 20000\n", laser(), 30.0);
        assert_eq!((t.sampler, t.features), (DualSamplerKind::Neighbour, DualFeatures::Quantile));
        let (dual, report) = RealDual::train(&map, &t).unwrap();
        assert!(matches!(dual.sampler, Either::Left(_)), "the neighbour sampler");
        assert_eq!(report.scans, 20_000);
        assert!(report.memory_bytes > 20_000 * 17, "{} bytes", report.memory_bytes);
        // Scans converted as the filter converts them (no-returns at the maximum range, every beam) are served:
        // most dual samples fall near the pose of the scan.
        let free = free_space_of(&map).unwrap();
        let conversion = ScanConversion { laser_pose: None, min_range: None };
        let mut rng = mcl_filter::seeded(9);
        let (mut near, mut draws) = (0usize, 0usize);
        for _ in 0..20 {
            let x = mcl_sensors::learned::uniform_free_pose(&free, &mut rng);
            let scan = log_scan(&map, &laser(), &x, 30.0);
            assert_eq!(conversion.geometry(&scan), laser());
            let prepared = dual.prepare(&conversion.convert(&scan)).expect("a scan with features");
            for _ in 0..100 {
                let y = dual.sample(&prepared, &mut rng);
                let log_q = dual.log_density(&prepared, &y).expect("a density");
                assert!(log_q.is_finite(), "the density of a drawn pose is positive");
                draws += 1;
                near += usize::from(y.distance(&x) < 0.5 && mcl_geometry::angle_diff(y.theta, x.theta).abs() < 0.5);
            }
        }
        // Poses uniform over the free space × headings are this near at most this often (a disc of 0.5 m, 1 rad
        // of the 2π of headings); the dual samples are, twenty times as often at least.
        let uniform = std::f64::consts::PI * 0.25 / free.area() / (2.0 * std::f64::consts::PI);
        let fraction = near as f64 / draws as f64;
        assert!(
            fraction > 20.0 * uniform,
            "{near} of {draws} dual samples near the scan's pose ({uniform:.5} uniform)"
        );
    }

    #[test]
    fn a_saved_file_loads_for_its_settings_only() {
        let map = mcl_maps::office();
        let t = training("dual_training_scans: 3000\n", laser(), 30.0);
        let (dual, _) = RealDual::train(&map, &t).unwrap();
        let (_dir, path) = temp_file("office-neighbour.tree");
        dual.save(&path, &map).unwrap();
        let loaded = RealDual::load(&path, &map, &t).unwrap();
        assert_eq!(loaded.fingerprints(&map), dual.fingerprints(&map));
        assert!(matches!(loaded.sampler, Either::Left(_)));
        let stale = |other: &DualTraining, map: &OccupancyGrid| match RealDual::load(&path, map, other) {
            Err(DualError::Learned(LearnedDualError::Persist(PersistError::FingerprintMismatch { which, .. }))) => {
                which
            }
            Err(e) => panic!("expected a stale file, got {e}"),
            Ok(_) => panic!("a file for other settings was accepted"),
        };
        let others = [
            training("dual_training_scans: 3001\n", laser(), 30.0),
            training("dual_training_scans: 3000\ndual_beams: 50\n", laser(), 30.0),
            training(
                "dual_training_scans: 3000\n",
                ScanGeometry::front_180(180).with_sensor(laser().sensor_in_robot),
                30.0,
            ),
            training("dual_training_scans: 3000\n", ScanGeometry::front_180(181), 30.0),
            training("dual_training_scans: 3000\n", laser(), 25.0),
            // laser_max_range shorter than the log's: beams beyond it are no-returns.
            training("dual_training_scans: 3000\nlaser_max_range: 20.0\n", laser(), 30.0),
            training("dual_training_scans: 3000\ndual_sampler: pool\n", laser(), 30.0),
            training("dual_training_scans: 3000\ndual_sampler: grid\n", laser(), 30.0),
        ];
        for other in &others {
            assert_ne!(other.fingerprint(), t.fingerprint(), "{other:?}");
            assert_eq!(stale(other, &map), FingerprintKind::Features, "{other:?}");
        }
        // Settings the neighbour sampler does not read leave its fingerprint alone.
        let same = training("dual_training_scans: 3000\nsigma_hit: 0.1\nlaser_max_range: 40.0\n", laser(), 30.0);
        assert_eq!(same.fingerprint(), t.fingerprint());
        assert!(RealDual::load(&path, &map, &same).is_ok());
        assert_eq!(stale(&t, &mcl_maps::museum()), FingerprintKind::Map);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn features_a_sampler_does_not_read_are_refused() {
        let map = mcl_maps::office();
        let params = LocalizationParams::default();
        for (sampler, features) in [
            (DualSamplerKind::Neighbour, DualFeatures::Article),
            (DualSamplerKind::Grid, DualFeatures::Quantile),
            (DualSamplerKind::Pool, DualFeatures::Quantile),
        ] {
            let t = DualTraining { sampler, features, ..DualTraining::of(&params, laser(), 30.0, 1) };
            let e = RealDual::train(&map, &t).err().expect("refused");
            assert!(matches!(e, DualError::Conflict { .. }), "{e}");
            assert!(e.to_string().contains("does not go with"), "{e}");
            assert!(matches!(RealDual::load(Path::new("nowhere.tree"), &map, &t), Err(DualError::Conflict { .. })));
        }
    }

    #[test]
    fn grid_and_pool_samplers_are_trained_and_loaded_as_chosen() {
        let map = mcl_maps::office();
        for (text, grid) in [("dual_sampler: grid\n", true), ("dual_features: robust\n", false)] {
            let t = training(&format!("{text}dual_training_scans: 2000\n"), laser(), 30.0);
            let (dual, report) = RealDual::train(&map, &t).unwrap();
            assert_eq!(report.scans, 2000);
            let is_grid = matches!(dual.sampler, Either::Right(Either::Left(_)));
            let is_pool = matches!(dual.sampler, Either::Right(Either::Right(_)));
            assert!(if grid { is_grid } else { is_pool }, "{text}");
            let (_dir, path) = temp_file(if grid { "office-grid.tree" } else { "office-pool.tree" });
            dual.save(&path, &map).unwrap();
            let loaded = RealDual::load(&path, &map, &t).unwrap();
            assert_eq!(loaded.fingerprints(&map), dual.fingerprints(&map));
            // The other structure, or the neighbour sampler, is refused for this file.
            let other = training(if grid { "dual_sampler: pool\n" } else { "dual_sampler: grid\n" }, laser(), 30.0);
            let other = DualTraining { scans: 2000, ..other };
            assert!(RealDual::load(&path, &map, &other).is_err());
            assert!(RealDual::load(&path, &map, &training("dual_training_scans: 2000\n", laser(), 30.0)).is_err());
            let _ = std::fs::remove_file(&path);
        }
    }
}
