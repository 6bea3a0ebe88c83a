//! `timing`: the article's Figs. 21 and 22 (§6.4) — the time of one filter update against the number of samples m,
//! for MCL and Mixture-MCL, the share of a Mixture-MCL update spent building the belief tree, prediction against
//! correction, expected ranges cast on line against read from a precomputed range table, and laser against sonar;
//! each on 1 and 2 threads.
//!
//! # What is measured
//!
//! Three scenarios, each with its own models: the landmark scenario (the article's robot simulation of Fig. 21,
//! bearing camera, global localisation as in `noise-sweep`), and the office map with the 60-beam laser and with the
//! 12-transducer sonar ring of [`mcl_scenarios::range`] (Fig. 22), tracking from the true start pose by default
//! (`--start`), each range sensor with both back-ends (`online` ray casting and the `table`). Every filter runs
//! over one simulated run of its scenario; the first [`WARMUP`] updates are not timed, then each update's
//! [`mcl_filter::StepTiming`] is recorded.
//!
//! For one scenario and one m, the filters of every back-end, algorithm and thread count exist side by side and
//! are stepped in turn, one update each per round (interleaved), so that ratios between them (Mixture-MCL over
//! MCL, on line over table, one thread over two) come from the same stretch of time on a shared machine. Each
//! thread count has its own local rayon pool, and a whole update runs inside it.
//!
//! # Reproducibility
//!
//! The simulated worlds and the filters are seeded by (seed, configuration) as in every experiment, so the filters
//! compute the same numbers on every run; **the times are measurements and are not reproducible bit for bit**:
//! they depend on the machine, its load and its caches. The experiment therefore runs one measurement at a time,
//! never resumes, and refuses `--shard` (times from different processes or machines do not combine). The load
//! average at the start and the end is written into the summary and the manifest.

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use anyhow::{Context, Result, bail};
use mcl_filter::{
    Algorithm, BackwardMotion, DualSampler, Either, FilterParams, MotionDensity, ParticleFilter, Proposal, SensorModel,
    StepContext, StepReport, UniformBox, seeded_for,
};
use mcl_geometry::{Point2, PoseBox};
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series};
use mcl_harness::runner::{Point, Results, point_hash};
use mcl_harness::stats::median;
use mcl_motion::OdometryModel;
use mcl_scenarios::landmark::{self, LandmarkConfig};
use mcl_scenarios::map_world::{RunWorld, StartKind, odometry_model};
use mcl_scenarios::range::{RangeModel, RangeScenarioConfig, RangeSensor, RangeWorld};
use mcl_sensors::{BearingCamera, BearingCameraParams, BearingDualSampler, RangeScan, RaycastBackend};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Updates run before the timed ones (caches, allocation of the particle arrays and the tree).
pub const WARMUP: usize = 2;
const DEFAULT_PARTICLES: [usize; 5] = [100, 1_000, 10_000, 100_000, 1_000_000];
const QUICK_PARTICLES: [usize; 3] = [100, 1_000, 10_000];
/// On-line ray casting costs about 10 µs per particle and update with 60 rays; above this m it is left out of the
/// default run (a 10⁶-particle update would take about 10 s per thread).
const ONLINE_MAX_PARTICLES: usize = 100_000;
/// Noise level of the range scenarios (as `laser-kidnap` and `sonar-kidnap`).
const RANGE_NOISE: f64 = 0.1;
/// Noise level of the landmark scenario (the scenario's default, Fig. 5's 20%).
const LANDMARK_NOISE: f64 = 0.2;

/// Timed updates per configuration at m: enough for a stable median, few where one update takes long.
fn timed_updates(m: usize, quick: bool) -> usize {
    match (m, quick) {
        (..=1_000, false) => 100,
        (..=10_000, false) => 40,
        (..=100_000, false) => 12,
        (_, false) => 5,
        (..=1_000, true) => 20,
        (_, true) => 6,
    }
}

/// The sensor of a measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sensor {
    /// The landmark scenario's bearing camera.
    Bearing,
    /// The 60-beam laser in the office.
    Laser,
    /// The 12-transducer sonar ring in the office.
    Sonar,
}

/// How the expected ranges are obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Raycast {
    /// No ranges (the bearing camera).
    None,
    /// Cast on line for every particle.
    Online,
    /// Read from the precomputed range table.
    Table,
    /// Read from the compressed range table (laser only).
    Compressed,
}

impl Sensor {
    fn name(self) -> &'static str {
        match self {
            Sensor::Bearing => "bearing",
            Sensor::Laser => "laser",
            Sensor::Sonar => "sonar",
        }
    }
}

impl Raycast {
    fn name(self) -> &'static str {
        match self {
            Raycast::None => "none",
            Raycast::Online => "online",
            Raycast::Table => "table",
            Raycast::Compressed => "compressed",
        }
    }
}

/// The sensor and its way of obtaining expected ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorCase {
    /// The sensor.
    pub sensor: Sensor,
    /// How its expected ranges are obtained.
    pub raycast: Raycast,
}

impl SensorCase {
    fn label(&self) -> String {
        match self.raycast {
            Raycast::None => "landmarks (bearing camera)".to_string(),
            Raycast::Table => format!("{} (range table)", self.sensor.name()),
            Raycast::Online => format!("{} (on line)", self.sensor.name()),
            Raycast::Compressed => format!("{} (compressed table)", self.sensor.name()),
        }
    }
}

/// What the measurements depend on (written to the manifest).
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    particles: Vec<usize>,
    #[serde(serialize_with = "super::labels::ser_algorithms")]
    algorithms: Vec<Algorithm>,
    threads: Vec<usize>,
    online_max_particles: usize,
    warmup_updates: usize,
    timed_updates: Vec<(usize, usize)>,
    /// Timed updates given on the command line (`--runs`), for every m.
    fixed_updates: Option<usize>,
    landmark: LandmarkConfig,
    laser: RangeScenarioConfig,
    sonar: RangeScenarioConfig,
    filter: FilterParams,
    load_average_start: String,
    seed: u64,
    reproducible: &'static str,
}

/// One scenario at one m: every back-end, algorithm and thread count measured side by side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimingPoint {
    /// The scenario's sensor.
    pub sensor: Sensor,
    /// m.
    pub particles: usize,
}

impl Point for TimingPoint {
    fn key(&self) -> String {
        format!("timing/{}/{}", self.sensor.name(), self.particles)
    }
}

/// The figures of one measured configuration (one row of the CSV).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    case: SensorCase,
    #[serde(with = "algorithm_name")]
    algorithm: Algorithm,
    particles: usize,
    threads: usize,
    updates: usize,
    update_us_median: f64,
    update_us_mean: f64,
    #[serde(with = "mcl_harness::journal::float")]
    tree_build_share: f64,
    predict_us: f64,
    correct_us: f64,
    resample_us: f64,
    tree_us: f64,
    bytes_per_particle: f64,
    /// Time of each timed update, in step order (for comparisons over the same updates).
    totals: Vec<f64>,
}

/// Algorithms by their command-line names in records.
mod algorithm_name {
    use mcl_filter::Algorithm;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(a: &Algorithm, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(a.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Algorithm, D::Error> {
        String::deserialize(d)?.parse().map_err(serde::de::Error::custom)
    }
}

/// The step reports of one configuration's timed updates.
struct Measured {
    case: SensorCase,
    algorithm: Algorithm,
    particles: usize,
    threads: usize,
    reports: Vec<StepReport>,
    bytes_per_particle: f64,
}

impl Measured {
    fn row(&self) -> Row {
        let t = |f: fn(&StepReport) -> f64| median(&self.reports.iter().map(f).collect::<Vec<f64>>());
        let total: f64 = self.reports.iter().map(|r| r.timing.total_us).sum();
        let tree: f64 = self.reports.iter().map(|r| r.timing.tree_us).sum();
        Row {
            case: self.case,
            algorithm: self.algorithm,
            particles: self.particles,
            threads: self.threads,
            updates: self.reports.len(),
            update_us_median: t(|r| r.timing.total_us),
            update_us_mean: total / self.reports.len().max(1) as f64,
            tree_build_share: if total > 0.0 { tree / total } else { f64::NAN },
            predict_us: t(|r| r.timing.predict_us),
            correct_us: t(|r| r.timing.correct_us),
            resample_us: t(|r| r.timing.resample_us),
            tree_us: t(|r| r.timing.tree_us),
            bytes_per_particle: self.bytes_per_particle,
            totals: self.reports.iter().map(|r| r.timing.total_us).collect(),
        }
    }
}

/// The 1-minute, 5-minute and 15-minute load averages from /proc/loadavg (empty where unavailable).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The landmark scenario's recorded run and models.
struct LandmarkSetup {
    world: landmark::World,
    motion: OdometryModel,
    camera: BearingCamera,
    dual: BearingDualSampler,
    uniform: UniformBox,
    root: PoseBox,
}

/// A range scenario's world, recorded run, on-line model and start.
struct RangeSetup {
    world: RangeWorld,
    run: RunWorld<RangeScan>,
    online: RangeModel,
    /// The laser's model on the compressed range table (the sonar has none).
    compressed: Option<RangeModel>,
    motion: OdometryModel,
    start: StartKind,
}

/// The timing experiment.
pub struct Timing {
    config: Config,
    landmark: LandmarkSetup,
    laser: RangeSetup,
    sonar: RangeSetup,
    pools: Vec<(usize, rayon::ThreadPool)>,
}

impl Experiment for Timing {
    const NAME: &'static str = "timing";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = TimingPoint;
    type Record = Vec<Row>;
    const MEASURES_TIME: bool = true;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        let config = plan_config(args)?;
        eprintln!(
            "timing: m = {:?}, {} thread counts, load average {}; times are measurements (not reproducible bit for \
             bit)",
            config.particles,
            config.threads.len(),
            config.load_average_start
        );
        let pools = config
            .threads
            .iter()
            .map(|&t| Ok((t, rayon::ThreadPoolBuilder::new().num_threads(t).build()?)))
            .collect::<Result<_>>()?;
        let landmark = landmark_setup(&config.landmark, args.seed)?;
        let cache = args.cache_dir(Self::NAME);
        let laser = range_setup(&config.laser, &cache, args.seed)?;
        let sonar = range_setup(&config.sonar, &cache, args.seed)?;
        Ok(Self { config, landmark, laser, sonar, pools })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    fn points(&self) -> Vec<TimingPoint> {
        [Sensor::Bearing, Sensor::Laser, Sensor::Sonar]
            .into_iter()
            .flat_map(|sensor| self.config.particles.iter().map(move |&particles| TimingPoint { sensor, particles }))
            .collect()
    }

    fn runs(&self, _point: &TimingPoint) -> usize {
        1
    }

    fn run(&self, p: &TimingPoint, _run: u64) -> Result<Vec<Row>> {
        let m = p.particles;
        let measured = match p.sensor {
            Sensor::Bearing => {
                let l = &self.landmark;
                let models = Models { motion: &l.motion, dual: &l.dual, uniform: &l.uniform, root: l.root };
                let case = SensorCase { sensor: Sensor::Bearing, raycast: Raycast::None };
                let init = |f: &mut ParticleFilter| -> Result<()> {
                    f.init_from_proposal(&l.uniform);
                    Ok(())
                };
                let run = (l.world.odometry.as_slice(), l.world.readings.as_slice());
                self.measure(&models, &[(case, &l.camera)], run, &init, m)?
            }
            Sensor::Laser => self.measure_range(&self.laser, Sensor::Laser, m)?,
            Sensor::Sonar => self.measure_range(&self.sonar, Sensor::Sonar, m)?,
        };
        Ok(measured.iter().map(Measured::row).collect())
    }

    fn report(&self, results: &Results<TimingPoint, Vec<Row>>, out: &mut Report) -> Result<()> {
        let rows: Vec<Row> = results.iter().flat_map(|(_, runs)| runs.iter().flatten().cloned()).collect();
        out.csv(None, &csv(&rows))?;
        figures(&rows, out)?;
        out.summary(&self.markdown(&rows));
        out.checks("Performance targets, checked on these measurements", &checks(&rows));
        Ok(())
    }

    fn manifest_extra(&self) -> serde_json::Value {
        serde_json::json!({ "load_average_end": load_average() })
    }
}

fn plan_config(args: &ExperimentArgs) -> Result<Config> {
    let particles = args
        .particles
        .clone()
        .unwrap_or_else(|| if args.quick { QUICK_PARTICLES.to_vec() } else { DEFAULT_PARTICLES.to_vec() });
    let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
    let mut threads = vec![1, args.threads.unwrap_or(2)];
    threads.dedup();
    let updates = |m: usize| args.runs.unwrap_or_else(|| timed_updates(m, args.quick));
    let steps = WARMUP + particles.iter().map(|&m| updates(m)).max().unwrap_or(1);
    let filter = args.filter_params(&FilterParams::default())?;
    ExperimentArgs::check_filter(&filter, &algorithms)?;
    let range_noise = match args.noise.as_deref() {
        None => RANGE_NOISE,
        Some([p]) => *p,
        Some(_) => bail!("timing takes one noise level (--noise P)"),
    };
    let range_cfg = |sensor| {
        let mut cfg = RangeScenarioConfig::new(sensor, range_noise);
        if let Some(map) = &args.map {
            cfg.map = map.clone();
        }
        cfg.run.steps = steps;
        cfg.run.start = args.start.unwrap_or(StartKind::Known);
        if args.quick {
            // As laser-kidnap --quick, so the cached sampler is shared.
            cfg.training_scans = 20_000;
            cfg.table_bins = 90;
            cfg.route.waypoints = 6;
        }
        cfg
    };
    let noise = args.noise.as_deref().map_or(LANDMARK_NOISE, |p| p[0]);
    Ok(Config {
        timed_updates: particles.iter().map(|&m| (m, updates(m))).collect(),
        fixed_updates: args.runs,
        particles,
        algorithms,
        threads,
        online_max_particles: ONLINE_MAX_PARTICLES,
        warmup_updates: WARMUP,
        landmark: LandmarkConfig { noise, steps, ..LandmarkConfig::default() },
        laser: range_cfg(RangeSensor::Laser),
        sonar: range_cfg(RangeSensor::Sonar),
        filter,
        load_average_start: load_average(),
        seed: args.seed,
        reproducible: "the filters' numbers are seeded; the times are measurements and differ run to run",
    })
}

fn landmark_setup(landmark: &LandmarkConfig, seed: u64) -> Result<LandmarkSetup> {
    let world = landmark.simulate(&mut seeded_for(seed, point_hash("timing/landmark/world"), 0))?;
    let motion = odometry_model(landmark.odometry_alphas)?;
    let landmarks = landmark.landmarks.iter().map(|l| Point2::new(l[0], l[1])).collect();
    let mut p = BearingCameraParams::at_noise_level(landmarks, landmark.noise);
    p.half_fov_deg = landmark.half_fov_deg;
    p.max_range = landmark.max_range;
    let camera = p.validate()?;
    let dual = BearingDualSampler::new(camera.clone(), landmark.arena_rect());
    let root = landmark.root();
    let uniform = UniformBox::new(root)?;
    Ok(LandmarkSetup { world, motion, camera, dual, uniform, root })
}

fn range_setup(cfg: &RangeScenarioConfig, cache: &std::path::Path, seed: u64) -> Result<RangeSetup> {
    let name = match cfg.sensor {
        RangeSensor::Laser => "laser",
        RangeSensor::Sonar => "sonar",
    };
    let world = super::common::range_world(cfg, cache)?;
    let run = world.simulate(&mut seeded_for(seed, point_hash(&format!("timing/{name}/world")), 0))?;
    let online = on_backend(&world, RaycastBackend::Online)?;
    // The sonar has no compressed table.
    let compressed = (cfg.sensor == RangeSensor::Laser)
        .then(|| on_backend(&world, RaycastBackend::CompressedTable { angle_bins: cfg.table_bins }))
        .transpose()?;
    let motion = odometry_model(cfg.run.odometry_alphas)?;
    Ok(RangeSetup { world, run, online, compressed, motion, start: cfg.run.start })
}

/// The world's sensor model on another ray-casting back-end.
fn on_backend(world: &RangeWorld, backend: RaycastBackend) -> Result<RangeModel> {
    let what = || format!("sensor model, back-end {backend:?}");
    let model = match &world.sensor.model {
        Either::Left(m) => Either::Left(
            mcl_sensors::BeamModelParams { backend, ..*m.params() }.validate(&world.map).with_context(what)?,
        ),
        Either::Right(m) => {
            Either::Right(mcl_sensors::SonarParams { backend, ..*m.params() }.validate(&world.map).with_context(what)?)
        }
    };
    Ok(RangeModel { model, field: None, geometry: world.sensor.geometry })
}

/// The models a scenario's filters share (the sensor varies by case).
struct Models<'a, M, D, U> {
    motion: &'a M,
    dual: &'a D,
    uniform: &'a U,
    root: PoseBox,
}

/// One filter being measured.
struct Slot<'s, S> {
    case: SensorCase,
    sensor: &'s S,
    algorithm: Algorithm,
    pool: usize,
    filter: ParticleFilter,
    reports: Vec<StepReport>,
}

impl Timing {
    fn updates(&self, m: usize) -> usize {
        self.config
            .fixed_updates
            .unwrap_or_else(|| self.config.timed_updates.iter().find(|(k, _)| *k == m).map_or(1, |(_, n)| *n))
    }

    fn measure_range(&self, setup: &RangeSetup, sensor: Sensor, m: usize) -> Result<Vec<Measured>> {
        let w = &setup.world;
        let models = Models { motion: &setup.motion, dual: &w.dual, uniform: &w.uniform, root: w.root };
        let truth0 = setup.run.truth[0];
        let init = |f: &mut ParticleFilter| -> Result<()> {
            match setup.start {
                StartKind::Uniform => f.init_from_proposal(&w.uniform),
                StartKind::Known => f.init_gaussian(truth0, 0.1, 3f64.to_radians())?,
            }
            Ok(())
        };
        let table = (SensorCase { sensor, raycast: Raycast::Table }, &w.sensor);
        let on_line = (SensorCase { sensor, raycast: Raycast::Online }, &setup.online);
        let mut cases: Vec<_> = if m <= ONLINE_MAX_PARTICLES || self.config.fixed_updates.is_some() {
            vec![table, on_line]
        } else {
            vec![table]
        };
        if let Some(c) = &setup.compressed {
            cases.push((SensorCase { sensor, raycast: Raycast::Compressed }, c));
        }
        let run = (setup.run.odometry.as_slice(), setup.run.readings.as_slice());
        self.measure(&models, &cases, run, &init, m)
    }

    /// Measures every (case, algorithm, thread count) at one m, interleaved: one update of each per round.
    fn measure<M, S, D, U>(
        &self,
        models: &Models<'_, M, D, U>,
        cases: &[(SensorCase, &S)],
        (actions, readings): (&[M::Action], &[S::Reading]),
        init: &dyn Fn(&mut ParticleFilter) -> Result<()>,
        m: usize,
    ) -> Result<Vec<Measured>>
    where
        M: MotionDensity + BackwardMotion,
        S: SensorModel,
        D: DualSampler<Reading = S::Reading>,
        U: Proposal,
    {
        let updates = self.updates(m);
        let steps = WARMUP + updates;
        if actions.len() < steps || readings.len() < steps {
            bail!("the simulated run has {} steps, {steps} are needed", readings.len());
        }
        let mut slots = self.slots(cases, init, m, updates)?;
        eprintln!("timing: m = {m}: {} configurations × {steps} updates", slots.len());
        for t in 0..steps {
            for s in &mut slots {
                let ctx = StepContext::new(models.motion, s.sensor, models.uniform, models.root).with_dual(models.dual);
                let filter = &mut s.filter;
                let report = self.pools[s.pool].1.install(|| filter.step(&ctx, &actions[t], &readings[t]))?;
                if t >= WARMUP {
                    s.reports.push(report);
                }
            }
        }
        Ok(slots
            .into_iter()
            .map(|s| Measured {
                case: s.case,
                algorithm: s.algorithm,
                particles: m,
                threads: self.pools[s.pool].0,
                bytes_per_particle: s.filter.memory_bytes() as f64 / m as f64,
                reports: s.reports,
            })
            .collect())
    }

    /// The filters of every case, algorithm and thread count at m, seeded by their configuration and started.
    fn slots<'s, S>(
        &self,
        cases: &[(SensorCase, &'s S)],
        init: &dyn Fn(&mut ParticleFilter) -> Result<()>,
        m: usize,
        updates: usize,
    ) -> Result<Vec<Slot<'s, S>>> {
        let mut slots = Vec::new();
        for &(case, sensor) in cases {
            for &algorithm in &self.config.algorithms {
                for (pool, (threads, _)) in self.pools.iter().enumerate() {
                    let params = FilterParams { algorithm, particles: m, ..self.config.filter.clone() };
                    let (s, r) = (case.sensor.name(), case.raycast.name());
                    let key = format!("timing/{s}/{r}/{}/{m}/{threads}", algorithm.name());
                    let mut filter =
                        ParticleFilter::with_rng(params.validate()?, seeded_for(self.config.seed, point_hash(&key), 0));
                    init(&mut filter)?;
                    slots.push(Slot { case, sensor, algorithm, pool, filter, reports: Vec::with_capacity(updates) });
                }
            }
        }
        Ok(slots)
    }

    fn markdown(&self, rows: &[Row]) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "# timing: time per update against the number of samples (Figs. 21, 22)\n");
        let _ = writeln!(
            s,
            "Median time of one update over the timed updates of each configuration ({} warm-up updates first); \
             the configurations of one scenario and m were stepped in turn (interleaved). Load average (1, 5, 15 \
             min) at the start: {}, at the end: {}. Times are measurements on this machine and are not reproducible \
             bit for bit. The article (§6.4, a 500 MHz Pentium): MCL 8.56 ms and Mixture-MCL 10.2 ms per update at \
             m = 1000 (1.19×), 29.7% of a Mixture-MCL update building the tree, 16.9× from precomputed ranges.\n",
            self.config.warmup_updates,
            self.config.load_average_start,
            load_average()
        );
        let _ = writeln!(
            s,
            "| algorithm | sensor | ray casting | m | threads | update [µs] | tree share | predict [µs] | correct \
             [µs] | ns per particle | bytes per particle |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
        for r in rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.1} | {:.1}% | {:.1} | {:.1} | {:.0} | {:.1} |",
                r.algorithm.name(),
                r.case.sensor.name(),
                r.case.raycast.name(),
                r.particles,
                r.threads,
                r.update_us_median,
                100.0 * r.tree_build_share,
                r.predict_us,
                r.correct_us,
                1e3 * r.update_us_median / r.particles as f64,
                r.bytes_per_particle
            );
        }
        s
    }
}

fn csv(rows: &[Row]) -> Csv {
    let mut csv = Csv::new(&[
        "algorithm",
        "sensor",
        "raycast",
        "particles",
        "threads",
        "updates",
        "update_us_median",
        "update_us_mean",
        "tree_build_share",
        "predict_us",
        "correct_us",
        "resample_us",
        "tree_us",
        "ns_per_particle",
        "bytes_per_particle",
    ]);
    for r in rows {
        csv.row(&[
            r.algorithm.name().to_string(),
            r.case.sensor.name().to_string(),
            r.case.raycast.name().to_string(),
            r.particles.to_string(),
            r.threads.to_string(),
            r.updates.to_string(),
            fmt(r.update_us_median, 1),
            fmt(r.update_us_mean, 1),
            fmt(r.tree_build_share, 4),
            fmt(r.predict_us, 1),
            fmt(r.correct_us, 1),
            fmt(r.resample_us, 1),
            fmt(r.tree_us, 1),
            fmt(1e3 * r.update_us_median / r.particles as f64, 1),
            fmt(r.bytes_per_particle, 1),
        ]);
    }
    csv
}

fn find(rows: &[Row], alg: Algorithm, case: SensorCase, m: usize, threads: usize) -> Option<&Row> {
    rows.iter().find(|r| r.algorithm == alg && r.case == case && r.particles == m && r.threads == threads)
}

/// The distinct values of `key` over the rows, in order of appearance.
fn distinct<T: PartialEq>(rows: &[Row], key: impl Fn(&Row) -> T) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for r in rows {
        let k = key(r);
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

/// A series over m of one case and algorithm on one thread.
fn series(
    rows: &[Row],
    case: SensorCase,
    alg: Algorithm,
    value: &dyn Fn(&Row) -> f64,
    dashed: bool,
    name: String,
) -> Series {
    Series {
        name,
        points: rows
            .iter()
            .filter(|r| r.threads == 1 && r.case == case && r.algorithm == alg)
            .map(|r| (r.particles as f64, value(r), 0.0))
            .filter(|p| p.1.is_finite() && p.1 > 0.0)
            .collect(),
        thick: alg == Algorithm::Mixture,
        dashed,
    }
}

fn chart(title: &str, y_label: &str, series: Vec<Series>, log_y: bool) -> Option<LineChart> {
    let series: Vec<Series> = series.into_iter().filter(|s| !s.points.is_empty()).take(8).collect();
    (!series.is_empty()).then(|| LineChart {
        title: title.into(),
        x_label: "number of samples m".into(),
        y_label: y_label.into(),
        series,
        log_x: true,
        log_y,
        marker_x: None,
        note: "median over the timed updates of one process per point, one thread; no bars".into(),
    })
}

fn figures(rows: &[Row], out: &mut Report) -> Result<()> {
    let cases = distinct(rows, |r| r.case);
    let algorithms = distinct(rows, |r| r.algorithm);
    // Fig. 21(a): time per update against m, MCL and Mixture-MCL, landmark scenario and the range sensors with the
    // table.
    let mut s = Vec::new();
    for &case in cases.iter().filter(|c| c.raycast != Raycast::Online) {
        for &alg in &algorithms {
            let name = format!("{}, {}", algorithm_label(alg), case.label());
            s.push(series(rows, case, alg, &|r| r.update_us_median / 1e3, alg == Algorithm::Mcl, name));
        }
    }
    if let Some(c) = chart("Fig. 21(a): time per update (1 thread)", "time per update [ms]", s, true) {
        out.figure(None, &c, (900, 600))?;
    }
    // Fig. 21(b): share of the Mixture-MCL update spent building the belief tree.
    let s = cases
        .iter()
        .map(|&case| series(rows, case, Algorithm::Mixture, &|r| 100.0 * r.tree_build_share, false, case.label()))
        .collect();
    let title = "Fig. 21(b): Mixture-MCL, share of time building the belief tree (1 thread)";
    if let Some(c) = chart(title, "tree building [% of the update]", s, false) {
        out.png("fig21b", &c, (900, 600))?;
    }
    // Fig. 22: MCL's prediction and correction against m, laser and sonar, on line and with the table.
    let range_cases: Vec<SensorCase> = cases.iter().copied().filter(|c| c.sensor != Sensor::Bearing).collect();
    let mut s: Vec<Series> = range_cases
        .iter()
        .map(|&case| {
            let name = format!("correction, {}", case.label());
            series(rows, case, Algorithm::Mcl, &|r| r.correct_us / 1e3, case.raycast == Raycast::Online, name)
        })
        .collect();
    if let Some(&case) = range_cases.first() {
        s.push(series(rows, case, Algorithm::Mcl, &|r| r.predict_us / 1e3, false, "prediction (odometry)".into()));
    }
    if let Some(c) = chart("Fig. 22: MCL, prediction and correction (1 thread)", "time per update [ms]", s, true) {
        out.png("fig22", &c, (900, 600))?;
    }
    Ok(())
}

/// The performance targets: Mixture-MCL's overhead and tree share, the range table's speed-up, linearity in m,
/// parallel speed-up and memory per particle.
fn checks(rows: &[Row]) -> Vec<Check> {
    let mut checks = Vec::new();
    let cases = distinct(rows, |r| r.case);
    for &case in cases.iter().filter(|c| c.raycast != Raycast::Online) {
        let (Some(mcl), Some(mix)) =
            (find(rows, Algorithm::Mcl, case, 1000, 1), find(rows, Algorithm::Mixture, case, 1000, 1))
        else {
            continue;
        };
        let ratio = mix.update_us_median / mcl.update_us_median;
        checks.push(Check {
            what: format!("{}: Mixture-MCL at most 1.1× MCL per update at m = 1000 (article 1.19×)", case.label()),
            holds: ratio <= 1.1,
            detail: format!("{:.1} vs {:.1} µs, {ratio:.2}×", mix.update_us_median, mcl.update_us_median),
        });
        checks.push(Check {
            what: format!(
                "{}: building the tree at most 15% of a Mixture-MCL update at m = 1000 (article 29.7%)",
                case.label()
            ),
            holds: mix.tree_build_share <= 0.15,
            detail: format!("{:.1}%", 100.0 * mix.tree_build_share),
        });
    }
    for sensor in [Sensor::Laser, Sensor::Sonar] {
        let on = find(rows, Algorithm::Mcl, SensorCase { sensor, raycast: Raycast::Online }, 1000, 1);
        let tab = find(rows, Algorithm::Mcl, SensorCase { sensor, raycast: Raycast::Table }, 1000, 1);
        if let (Some(on), Some(tab)) = (on, tab) {
            let ratio = on.correct_us / tab.correct_us;
            checks.push(Check {
                what: format!(
                    "{}: the range table at least 16.9× faster than on-line casting (correction, MCL, m = 1000)",
                    sensor.name()
                ),
                holds: ratio >= 16.9,
                detail: format!(
                    "correction {:.0} vs {:.0} µs, {ratio:.1}×; whole update {:.1}×",
                    on.correct_us,
                    tab.correct_us,
                    on.update_us_median / tab.update_us_median
                ),
            });
        }
    }
    let compressed =
        find(rows, Algorithm::Mcl, SensorCase { sensor: Sensor::Laser, raycast: Raycast::Compressed }, 1000, 1);
    let tab = find(rows, Algorithm::Mcl, SensorCase { sensor: Sensor::Laser, raycast: Raycast::Table }, 1000, 1);
    if let (Some(c), Some(tab)) = (compressed, tab) {
        let ratio = c.correct_us / tab.correct_us;
        checks.push(Check {
            what: "laser: the compressed range table at most 2× the full table's time (correction, MCL, m = 1000)"
                .into(),
            holds: ratio <= 2.0,
            detail: format!("correction {:.0} vs {:.0} µs, {ratio:.2}×", c.correct_us, tab.correct_us),
        });
    }
    for &case in &cases {
        for alg in distinct(rows, |r| r.algorithm) {
            checks.extend(scaling_checks(rows, case, alg));
        }
    }
    let worst = rows
        .iter()
        .filter(|r| r.particles >= 10_000)
        .max_by(|a, b| a.bytes_per_particle.total_cmp(&b.bytes_per_particle));
    if let Some(w) = worst {
        checks.push(Check {
            what: "filter memory at most 48 bytes per particle (m ≥ 10⁴)".into(),
            holds: w.bytes_per_particle <= 48.0,
            detail: format!(
                "largest {:.1} B ({} {} {}, m = {})",
                w.bytes_per_particle,
                w.algorithm.name(),
                w.case.sensor.name(),
                w.case.raycast.name(),
                w.particles
            ),
        });
    }
    checks
}

/// Linearity in m (10⁶ against 10⁴ over the same updates) and the speed-up on 2 threads at m ≥ 10⁴.
fn scaling_checks(rows: &[Row], case: SensorCase, alg: Algorithm) -> Vec<Check> {
    let mut checks = Vec::new();
    if let (Some(a), Some(b)) = (find(rows, alg, case, 10_000, 1), find(rows, alg, case, 1_000_000, 1)) {
        // Over the same updates of the run: the cost per particle changes as a global localisation converges, and
        // 10⁶ times fewer updates than 10⁴.
        let k = b.totals.len().min(a.totals.len());
        let a_same = median(&a.totals[..k]);
        let ratio = b.update_us_median / (100.0 * a_same);
        checks.push(Check {
            what: format!(
                "{}, {}: time linear in m (10⁶ at most 1.2× of 100 × 10⁴, over the same {k} updates)",
                algorithm_label(alg),
                case.label()
            ),
            holds: ratio <= 1.2,
            detail: format!(
                "{:.0} ms vs 100 × {:.2} ms, {ratio:.2}× (10⁴ over all its updates: {:.2} ms)",
                b.update_us_median / 1e3,
                a_same / 1e3,
                a.update_us_median / 1e3
            ),
        });
    }
    let speedups: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.case == case && r.algorithm == alg && r.threads == 2 && r.particles >= 10_000)
        .filter_map(|r2| {
            find(rows, alg, case, r2.particles, 1).map(|r1| (r2.particles, r1.update_us_median / r2.update_us_median))
        })
        .collect();
    if !speedups.is_empty() {
        checks.push(Check {
            what: format!("{}, {}: at least 1.8× faster on 2 threads at m ≥ 10⁴", algorithm_label(alg), case.label()),
            holds: speedups.iter().all(|&(_, v)| v >= 1.8),
            detail: speedups.iter().map(|(m, v)| format!("m = {m}: {v:.2}×")).collect::<Vec<_>>().join(", "),
        });
    }
    checks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_refused_before_any_work() {
        let guard = tempfile::Builder::new().prefix("mcl-timing-shard-").tempdir().unwrap();
        let args = ExperimentArgs {
            quick: true,
            shard: Some(mcl_harness::runner::Shard { index: 0, count: 2 }),
            out: Some(guard.path().join("out")),
            ..Default::default()
        };
        let err = mcl_harness::run::<Timing>(&args, &args.settings("timing")).unwrap_err().to_string();
        assert!(err.contains("--shard"), "{err}");
    }

    #[test]
    fn plans_follow_the_flags() {
        let config = plan_config(&ExperimentArgs { quick: true, ..Default::default() }).unwrap();
        assert_eq!(config.particles, QUICK_PARTICLES);
        assert_eq!(config.threads, vec![1, 2]);
        let steps = config.landmark.steps;
        assert!(steps >= WARMUP + timed_updates(10_000, true));
        let config = plan_config(&ExperimentArgs { threads: Some(1), runs: Some(3), ..Default::default() }).unwrap();
        assert_eq!(config.threads, vec![1]);
        assert_eq!(config.fixed_updates, Some(3));
        assert_eq!(config.landmark.steps, WARMUP + 3);
        assert_eq!(plan_config(&ExperimentArgs::default()).unwrap().particles, DEFAULT_PARTICLES);
    }

    #[test]
    fn rows_take_medians_and_the_share_of_sums() {
        let report = |total: f64, tree: f64| {
            let mut r = StepReport::default();
            r.timing.total_us = total;
            r.timing.tree_us = tree;
            r.timing.predict_us = total / 4.0;
            r
        };
        let m = Measured {
            case: SensorCase { sensor: Sensor::Laser, raycast: Raycast::Table },
            algorithm: Algorithm::Mixture,
            particles: 10,
            threads: 1,
            reports: vec![report(10.0, 1.0), report(30.0, 3.0), report(20.0, 6.0)],
            bytes_per_particle: 40.0,
        };
        let row = m.row();
        assert_eq!(row.update_us_median, 20.0);
        assert_eq!(row.predict_us, 5.0);
        assert!((row.tree_build_share - 10.0 / 60.0).abs() < 1e-12);
        assert!((row.update_us_mean - 20.0).abs() < 1e-12);
        // The row survives the journal.
        let back: Row = serde_json::from_value(serde_json::to_value(&row).unwrap()).unwrap();
        assert_eq!((back.algorithm, back.case, back.totals), (row.algorithm, row.case, row.totals));
    }
}
