//! The laser and sonar scenarios: a robot on a route through a map (the built-in symmetric office by
//! default, or any ROS map), a 60-beam laser or a 12-transducer sonar ring at noise level `p` (σ_hit = p · 1 m,
//! random-reading rate p, max-range failure rate p/2), the filter using the same model with a precomputed range
//! table, and a learned dual sampler (§5) trained off line on synthetic scans of the map and cached on disk.

use crate::error::{Context, Result, ScenarioError};
use crate::map_world::{MapWorld, ReadingSimulator, RunConfig};
use crate::route_plan::{RoutePlanConfig, plan_route};
use mcl_density_tree::{LearnedSampler, LearnedSamplerBuilder};
use mcl_filter::{Either, SensorModel};
use mcl_geometry::OccupancyGrid;
use mcl_sensors::learned::{beam_model_fingerprint, pose_bounds};
use mcl_sensors::{
    ArticleFeatures, BeamModel, BeamModelParams, FreeSpaceUniform, LearnedDual, LikelihoodField, LikelihoodFieldParams,
    RangeScan, RaycastBackend, RobustFeatureConfig, RobustFeatures, ScanFeatures, ScanGeometry, SonarModel,
    SonarParams, SyntheticConfig, free_space_of, recommended_grid_config, synthetic_training_set,
};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Which range sensor the robot carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RangeSensor {
    /// A laser of `beams` beams over the front 180°.
    Laser,
    /// A ring of sonar transducers.
    Sonar,
}

/// Which features the learned dual sampler is trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeatureChoice {
    /// The article's three: centre of gravity in polar coordinates and mean range.
    Article,
    /// Centre of gravity from ranges clipped at 8 m and the median range.
    Robust,
}

/// Either feature map, so one sampler type serves both.
pub type Features = Either<ArticleFeatures, RobustFeatures>;

impl FeatureChoice {
    fn features(self) -> Result<Features> {
        Ok(match self {
            FeatureChoice::Article => Either::Left(ArticleFeatures),
            FeatureChoice::Robust => {
                Either::Right(RobustFeatureConfig::default().validate().context("robust feature configuration")?)
            }
        })
    }
}

/// Every parameter of a laser or sonar scenario.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RangeScenarioConfig {
    /// The sensor.
    pub sensor: RangeSensor,
    /// `office`, `museum`, or the path of a ROS map (YAML).
    pub map: String,
    /// Noise level p of the simulated sensor and of the filter's model (a fraction).
    pub noise: f64,
    /// Run settings.
    pub run: RunConfig,
    /// Route planning.
    pub route: RoutePlanConfig,
    /// Laser beams over the front 180°.
    pub laser_beams: usize,
    /// Laser maximum range, metres.
    pub laser_max_range: f64,
    /// Heading bins of the range table of the filter's model.
    pub table_bins: usize,
    /// Weight of unexpected short readings in the *simulated* laser (people blocking beams); `None`: the filter's.
    pub simulated_z_short: Option<f64>,
    /// The laser model the filter weighs with: `None`, the simulated sensor's own beam model (through the range
    /// table); `Some`, a likelihood field (the model of nav2_amcl and beluga), whatever the simulated sensor is. The
    /// sonar always uses its own model.
    pub filter_likelihood_field: Option<LikelihoodFieldParams>,
    /// Features of the learned dual sampler.
    pub features: FeatureChoice,
    /// Synthetic training scans of the learned dual sampler.
    pub training_scans: usize,
    /// Seed of the training scans.
    pub training_seed: u64,
}

impl RangeScenarioConfig {
    /// The defaults of the scenario (docs/experiments.md) for a sensor, on the built-in office.
    pub fn new(sensor: RangeSensor, noise: f64) -> Self {
        Self {
            sensor,
            map: "office".into(),
            noise,
            run: RunConfig::default(),
            route: RoutePlanConfig::default(),
            laser_beams: 60,
            laser_max_range: 10.0,
            table_bins: 360,
            simulated_z_short: None,
            filter_likelihood_field: None,
            features: FeatureChoice::Article,
            training_scans: 300_000,
            training_seed: 1,
        }
    }
}

/// Loads a map by built-in name or ROS YAML path.
pub fn load_map(name: &str) -> Result<OccupancyGrid> {
    let map = match name {
        "office" => mcl_maps::builtin::office(),
        "museum" => mcl_maps::builtin::museum(),
        path => mcl_maps::ros::load_ros_map(Path::new(path)).with_context(|| format!("loading map {path}"))?.grid,
    };
    mcl_maps::require_free_space(&map).with_context(|| format!("map {name}"))?;
    Ok(map)
}

/// The range sensor of a scenario: the laser beam model (with the geometry of its simulated scans) or the sonar
/// ring, behind one type, so one world type serves both scenarios; the filter weighs with `field` when there is
/// one, with `model` otherwise.
pub struct RangeModel {
    /// The sensor's model: what [`RangeModel::simulate`] draws from, and what the filter weighs with unless
    /// `field` is set.
    pub model: Either<BeamModel, SonarModel>,
    /// A likelihood field the filter weighs with instead of `model` (laser only).
    pub field: Option<LikelihoodField>,
    /// The beams of simulated laser scans (unused for the sonar, whose ring is part of its model).
    pub geometry: ScanGeometry,
}

impl SensorModel for RangeModel {
    type Reading = RangeScan;
    type Prepared =
        Either<<Either<BeamModel, SonarModel> as SensorModel>::Prepared, <LikelihoodField as SensorModel>::Prepared>;

    fn prepare(&self, reading: &RangeScan) -> Self::Prepared {
        match &self.field {
            Some(f) => Either::Right(f.prepare(reading)),
            None => Either::Left(self.model.prepare(reading)),
        }
    }

    fn log_likelihoods(&self, prepared: &Self::Prepared, poses: mcl_filter::Poses<'_>, out: &mut [f64]) {
        match (prepared, &self.field) {
            (Either::Right(p), Some(f)) => f.log_likelihoods(p, poses, out),
            (Either::Left(p), _) => self.model.log_likelihoods(p, poses, out),
            (Either::Right(_), None) => out.fill(f64::NAN),
        }
    }
}

impl RangeModel {
    /// A simulated reading at `pose`, `o ~ p(o | x)`.
    pub fn simulate(&self, pose: &mcl_geometry::Pose2, rng: &mut mcl_filter::Rng) -> RangeScan {
        match &self.model {
            Either::Left(m) => m.simulate(pose, &self.geometry, rng),
            Either::Right(m) => m.simulate(pose, rng),
        }
    }
}

/// The learned dual sampler of the range scenarios.
pub type RangeDual = LearnedDual<Features, LearnedSampler>;

/// A built laser or sonar world.
pub type RangeWorld = MapWorld<RangeModel, RangeDual>;

fn models(cfg: &RangeScenarioConfig, map: &OccupancyGrid, z_short: Option<f64>) -> Result<(RangeModel, u64)> {
    match cfg.sensor {
        RangeSensor::Laser => {
            let mut p = BeamModelParams::at_noise_level(cfg.noise);
            p.laser_max_range = cfg.laser_max_range;
            p.max_beams = cfg.laser_beams;
            p.backend = RaycastBackend::RangeTable { angle_bins: cfg.table_bins };
            if let Some(z) = z_short {
                // People in front of the sensor: more short readings, taken from the correct-range part.
                p.mixture.z_hit -= z - p.mixture.z_short;
                p.mixture.z_short = z;
            }
            let geometry = ScanGeometry::front_180(cfg.laser_beams);
            let fp = beam_model_fingerprint(&p, &geometry);
            Ok((RangeModel { model: Either::Left(p.validate(map).context("laser model")?), field: None, geometry }, fp))
        }
        RangeSensor::Sonar => {
            let mut p = SonarParams::at_noise_level(cfg.noise);
            p.backend = RaycastBackend::RangeTable { angle_bins: cfg.table_bins };
            let mut h = mcl_geometry::Fnv1a64::new();
            h.write(serde_json::to_string(&p).context("sonar parameters")?.as_bytes());
            let model = Either::Right(p.validate(map).context("sonar model")?);
            Ok((RangeModel { model, field: None, geometry: ScanGeometry::front_180(cfg.laser_beams) }, h.finish()))
        }
    }
}

/// Builds the world of a laser or sonar scenario; the learned dual sampler is loaded from `cache_dir` when a
/// sampler for the same map, sensor, features and training exists there, and trained (and saved) otherwise. The
/// report says which.
pub fn build(cfg: &RangeScenarioConfig, cache_dir: &Path) -> Result<(RangeWorld, SamplerReport)> {
    if !(cfg.noise > 0.0 && cfg.noise < 1.0) {
        return Err(ScenarioError::Invalid(format!("noise level {} is not a fraction in (0, 1)", cfg.noise)));
    }
    if cfg.sensor == RangeSensor::Sonar && cfg.filter_likelihood_field.is_some() {
        return Err(ScenarioError::Invalid("the sonar has no likelihood-field model; it weighs with its own".into()));
    }
    let map = load_map(&cfg.map)?;
    let route = plan_route(&map, &cfg.route).with_context(|| format!("planning a route through {}", cfg.map))?;
    let (mut sensor, sensor_fp) = models(cfg, &map, None)?;
    let simulated = match cfg.simulated_z_short {
        Some(z) if cfg.sensor == RangeSensor::Laser => Some(models(cfg, &map, Some(z))?.0),
        _ => None,
    };
    let features = cfg.features.features()?;
    let (dual, report) = learned_dual(cfg, &map, &sensor, sensor_fp, &features, cache_dir)?;
    let uniform = FreeSpaceUniform::new(&map).context("uniform proposal over the free space")?;
    let root = pose_bounds(&map);
    let sim_model = Arc::new(simulated.unwrap_or(models(cfg, &map, None)?.0));
    // The filter's own laser model, when it is not the sensor's (the sampler above learns the sensor's scans).
    if let Some(f) = &cfg.filter_likelihood_field {
        sensor.field = Some(f.validate(&map).context("the filter's likelihood field")?);
    }
    let simulate_reading: ReadingSimulator<RangeScan> = Box::new(move |x, rng| sim_model.simulate(x, rng));
    Ok((MapWorld { map, route, run: cfg.run.clone(), sensor, dual, uniform, root, simulate_reading }, report))
}

/// Where a scenario's learned dual sampler came from.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplerReport {
    /// The cache file.
    pub path: PathBuf,
    /// Whether it was read from the cache (else trained and saved there).
    pub from_cache: bool,
    /// Why an existing cache file was not used, if one was there.
    pub ignored_cache: Option<String>,
    /// Seconds spent training (0 when read from the cache).
    pub training_s: f64,
    /// Leaves of the sampler's trees.
    pub leaves: usize,
    /// Heap bytes of the sampler.
    pub memory_bytes: usize,
}

fn cache_path(
    cfg: &RangeScenarioConfig,
    map: &OccupancyGrid,
    sensor_fp: u64,
    features: &Features,
    dir: &Path,
) -> PathBuf {
    let mut h = mcl_geometry::Fnv1a64::new();
    h.write_u64(map.fingerprint());
    h.write_u64(sensor_fp);
    h.write_u64(features.fingerprint());
    h.write_u64(cfg.training_scans as u64);
    h.write_u64(cfg.training_seed);
    dir.join(format!("learned-{:?}-{:016x}.bin", cfg.sensor, h.finish()).to_lowercase())
}

fn learned_dual(
    cfg: &RangeScenarioConfig,
    map: &OccupancyGrid,
    sensor: &RangeModel,
    sensor_fp: u64,
    features: &Features,
    cache_dir: &Path,
) -> Result<(RangeDual, SamplerReport)> {
    let path = cache_path(cfg, map, sensor_fp, features, cache_dir);
    let report = |dual: &RangeDual, from_cache, ignored_cache, training_s| SamplerReport {
        path: path.clone(),
        from_cache,
        ignored_cache,
        training_s,
        leaves: dual.sampler().stats().leaf_count,
        memory_bytes: dual.sampler().memory_bytes(),
    };
    let mut ignored = None;
    if path.exists() {
        match RangeDual::load_from_path(&path, *features, sensor_fp, map) {
            Ok(d) => {
                let r = report(&d, true, None, 0.0);
                return Ok((d, r));
            }
            Err(e) => ignored = Some(e.to_string()),
        }
    }
    let t = std::time::Instant::now();
    let free = free_space_of(map).context("free space of the map")?;
    let training = SyntheticConfig { scans: cfg.training_scans, seed: cfg.training_seed };
    let set = synthetic_training_set(features, &free, |x, rng| sensor.simulate(x, rng), &training)
        .context("synthetic training scans")?;
    let config = recommended_grid_config(pose_bounds(map), features.dim(), set.len());
    let sampler = (|| {
        let mut builder = LearnedSamplerBuilder::new(config)?.with_support(free)?;
        set.add_to(&mut builder)?;
        builder.build()
    })()
    .context("building the learned dual sampler")?;
    let dual = RangeDual::new(*features, sampler, sensor_fp).context("learned dual sampler")?;
    std::fs::create_dir_all(cache_dir).with_context(|| format!("creating {}", cache_dir.display()))?;
    let mut bytes = Vec::new();
    dual.save(&mut bytes, map).context("encoding the learned dual sampler")?;
    mcl_maps::atomic_write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    let r = report(&dual, false, ignored, t.elapsed().as_secs_f64());
    Ok((dual, r))
}
