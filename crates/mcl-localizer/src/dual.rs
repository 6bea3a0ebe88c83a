//! The learned dual sampler of a map and a laser (the article's §5): training from synthetic scans, saving with the
//! fingerprints of the map and of the training configuration, loading (a file made for another map or sensor is
//! refused) and a cache that retrains only when the configuration changed.
//!
//! Training follows the article's first scheme (§5): poses uniform over the map's free space × headings,
//! a scan simulated at each from the laser **beam model** (ray casting plus the four-part mixture, whatever model
//! the filter weights with, since the beam model is the one that describes how a laser produces readings), the
//! features of each scan, and a sampler over `⟨f(o), x⟩`. Real scans are queried with the same number of beams
//! (`dual_beams`, evenly spaced), so simulated and real features are computed alike.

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
    ArticleFeatures, BeamModelParams, LearnedDual, LearnedDualError, MixtureParams, RangeScan, RobustFeatureConfig,
    ScanFeatures, ScanGeometry, Subsampled, SyntheticConfig, free_space_of, synthetic_training_set,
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
    /// Beams of the simulated scans and of the features.
    pub beams: usize,
    /// The beam model the training scans are drawn from.
    pub simulator: BeamModelParams,
    /// The laser's pose in the robot frame for the simulated scans.
    pub laser_pose: Pose2,
    /// Seed of the training stream.
    pub seed: u64,
}

impl DualTraining {
    /// The training configuration of a parameter set, for a laser at `laser_pose` with maximum range `max_range`.
    ///
    /// The simulator's beam mixture keeps `sigma_hit`, `lambda_short` and the maximum range of the parameters; its
    /// weights are the parameters' when they form a valid beam mixture (`laser_model_type: beam`), otherwise a
    /// mixture of 85% hits, 5% short readings, 5% max-range failures and 5% random readings.
    pub fn of(params: &LocalizationParams, laser_pose: Pose2, max_range: f64, seed: u64) -> Self {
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
            laser_pose,
            seed,
        }
    }

    /// A fingerprint of the whole configuration (stable across runs and platforms).
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sim/real/DualTraining/v1");
        h.write(&[self.features as u8, self.sampler as u8]);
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
        for v in [self.laser_pose.x, self.laser_pose.y, self.laser_pose.theta] {
            h.write_f64((v * 1e4).round() + 0.0);
        }
        h.write_u64(self.seed);
        h.finish()
    }

    /// The feature map.
    pub fn feature_map(&self) -> Result<RealFeatures, DualError> {
        let inner: Box<dyn ScanFeatures> = match self.features {
            DualFeatures::Article => Box::new(ArticleFeatures),
            DualFeatures::Robust => Box::new(RobustFeatureConfig::default().validate()?),
            DualFeatures::Rich => Box::new(RobustFeatureConfig::rich().validate()?),
        };
        Ok(Subsampled::new(inner, self.beams)?)
    }

    /// The geometry of the simulated scans: `beams` beams over the 180° in front of the laser.
    pub fn geometry(&self) -> ScanGeometry {
        ScanGeometry::front_180(self.beams).with_sensor(self.laser_pose)
    }
}

/// The grid sampler on real-scan features.
pub type GridDual = LearnedDual<RealFeatures, LearnedSampler>;

/// The nearest-neighbour pool sampler on real-scan features.
pub type PoolDual = LearnedDual<RealFeatures, PoolSampler>;

/// A trained dual sampler for real scans: a grid or a pool sampler, as the training configuration chose.
pub struct RealDual {
    /// The sampler.
    pub sampler: Either<GridDual, PoolDual>,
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

impl RealDual {
    /// Trains a sampler for `map` (module documentation).
    pub fn train(map: &OccupancyGrid, training: &DualTraining) -> Result<(Self, TrainingReport), DualError> {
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
        let sampler = match training.sampler {
            DualSamplerKind::Grid => {
                // About 200 training scans per feature cell.
                let bins = ((set.len() as f64 / 200.0).powf(1.0 / set.dim() as f64).floor() as u32).max(2);
                let config = LearnedSamplerConfig::new(bounds, vec![AxisSpec::Quantile { bins }; set.dim()]);
                let mut b = LearnedSamplerBuilder::new(config)?.with_support(free)?;
                b.reserve(set.len());
                set.add_to(&mut b)?;
                Either::Left(LearnedDual::new(features, b.build()?, fingerprint)?)
            }
            DualSamplerKind::Pool => {
                let config = PoolSamplerConfig::new(bounds, set.dim());
                let mut b = PoolSamplerBuilder::new(config)?.with_support(free)?;
                set.add_to(&mut b)?;
                Either::Right(LearnedDual::new(features, b.build()?, fingerprint)?)
            }
        };
        let dual = RealDual { sampler };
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
        self.sampler.either(|d| d.sampler().memory_bytes(), |d| d.sampler().memory_bytes())
    }

    /// The fingerprints a file of this sampler carries for `map`.
    pub fn fingerprints(&self, map: &OccupancyGrid) -> mcl_density_tree::Fingerprints {
        self.sampler.either(|d| d.fingerprints(map), |d| d.fingerprints(map))
    }

    /// Writes the sampler with the fingerprints of `map` and of the training configuration, atomically.
    pub fn save(&self, path: &Path, map: &OccupancyGrid) -> Result<(), DualError> {
        let mut bytes = Vec::new();
        match &self.sampler {
            Either::Left(d) => d.save(&mut bytes, map)?,
            Either::Right(d) => d.save(&mut bytes, map)?,
        }
        mcl_maps::atomic_write(path, &bytes).map_err(|source| {
            LearnedDualError::Persist(mcl_density_tree::PersistError::Io { path: Some(path.to_path_buf()), source })
        })?;
        Ok(())
    }

    /// Reads a sampler saved by [`RealDual::save`] for this map and training configuration; a file made for another
    /// map or configuration is refused.
    pub fn load(path: &Path, map: &OccupancyGrid, training: &DualTraining) -> Result<Self, DualError> {
        let features = training.feature_map()?;
        let fp = training.fingerprint();
        let sampler = match training.sampler {
            DualSamplerKind::Grid => Either::Left(LearnedDual::load_from_path(path, features, fp, map)?),
            DualSamplerKind::Pool => Either::Right(LearnedDual::load_from_path(path, features, fp, map)?),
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
    type Prepared = <Either<GridDual, PoolDual> as DualSampler>::Prepared;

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
