//! `timing`: the article's Figs. 21 and 22 (§6.4) — the time of one filter update against the number of samples m,
//! for MCL and Mixture-MCL, the share of a Mixture-MCL update spent building the belief tree, prediction against
//! correction, expected ranges cast on line against read from a precomputed range table, and laser against sonar;
//! each on 1 and 2 threads (SPEC §7).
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
//! they depend on the machine, its load and its caches. The experiment therefore keeps no run journal, never
//! resumes, and refuses `--shard` (times from different processes or machines do not combine). The load average
//! at the start and the end is written into the summary and the manifest.

use super::common::{Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, print_summary};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{Stopwatch, point_hash};
use anyhow::{Context, Result, bail};
use mcl_filter::{
    Algorithm, BackwardMotion, DualSampler, Either, FilterParams, MotionDensity, ParticleFilter, Proposal, SensorModel,
    StepContext, StepReport, UniformBox, seeded_for,
};
use mcl_geometry::Point2;
use mcl_geometry::PoseBox;
use mcl_scenarios::landmark::LandmarkConfig;
use mcl_scenarios::map_world::{StartKind, odometry_model};
use mcl_scenarios::range::{RangeModel, RangeScenarioConfig, RangeSensor};
use mcl_sensors::{BearingCameraParams, BearingDualSampler, RaycastBackend};
use serde::Serialize;
use std::fmt::Write as _;

const NAME: &str = "timing";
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

/// The sensor and its way of obtaining expected ranges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
struct SensorCase {
    /// `bearing`, `laser` or `sonar`.
    sensor: &'static str,
    /// `none` (bearing camera), `online` or `table`.
    raycast: &'static str,
}

impl SensorCase {
    fn label(&self) -> String {
        match self.raycast {
            "none" => "landmarks (bearing camera)".to_string(),
            r => format!("{} ({})", self.sensor, if r == "table" { "range table" } else { "on line" }),
        }
    }
}

/// What the measurements depend on (written to the manifest).
#[derive(Clone, Debug, Serialize)]
struct Config {
    particles: Vec<usize>,
    algorithms: Vec<&'static str>,
    threads: Vec<usize>,
    online_max_particles: usize,
    warmup_updates: usize,
    timed_updates: Vec<(usize, usize)>,
    landmark: LandmarkConfig,
    laser: RangeScenarioConfig,
    sonar: RangeScenarioConfig,
    filter: FilterParams,
    load_average_start: String,
    seed: u64,
}

/// One measured configuration: the step reports of its timed updates.
struct Measured {
    case: SensorCase,
    algorithm: Algorithm,
    particles: usize,
    threads: usize,
    reports: Vec<StepReport>,
    bytes_per_particle: f64,
}

/// The figures of one row of the CSV.
#[derive(Clone, Debug)]
struct Row {
    case: SensorCase,
    algorithm: Algorithm,
    particles: usize,
    threads: usize,
    updates: usize,
    update_us_median: f64,
    update_us_mean: f64,
    tree_build_share: f64,
    predict_us: f64,
    correct_us: f64,
    resample_us: f64,
    tree_us: f64,
    bytes_per_particle: f64,
    /// Time of each timed update, in step order (for comparisons over the same updates).
    totals: Vec<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

impl Measured {
    fn row(&self) -> Row {
        let t = |f: fn(&StepReport) -> f64| median(self.reports.iter().map(f).collect());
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

/// The plan of a run from the flags.
struct Plan {
    particles: Vec<usize>,
    algorithms: Vec<Algorithm>,
    threads: Vec<usize>,
    updates: Option<usize>,
    quick: bool,
}

impl Plan {
    fn from_args(args: &ExperimentArgs) -> Self {
        let particles = args
            .particles
            .clone()
            .unwrap_or_else(|| if args.quick { QUICK_PARTICLES.to_vec() } else { DEFAULT_PARTICLES.to_vec() });
        let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
        let mut threads = vec![1, args.threads.unwrap_or(2)];
        threads.dedup();
        Self { particles, algorithms, threads, updates: args.runs, quick: args.quick }
    }

    fn updates(&self, m: usize) -> usize {
        self.updates.unwrap_or_else(|| timed_updates(m, self.quick))
    }

    fn max_updates(&self) -> usize {
        self.particles.iter().map(|&m| self.updates(m)).max().unwrap_or(1)
    }
}

/// The 1-minute load average from /proc/loadavg (empty where unavailable).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// Runs the timing experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    if args.shard.is_some() {
        bail!("{NAME} measures time on this machine; its results cannot be split across processes (drop --shard)");
    }
    let clock = Stopwatch::start();
    let plan = Plan::from_args(args);
    let dir = args.out_dir(NAME);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let filter = args.filter_params(&FilterParams::default())?;
    ExperimentArgs::check_filter(&filter, &plan.algorithms)?;
    let steps = WARMUP + plan.max_updates();

    let range_noise = match args.noise.as_deref() {
        None => RANGE_NOISE,
        Some([p]) => *p,
        Some(_) => bail!("{NAME} takes one noise level (--noise P)"),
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
    let (laser_cfg, sonar_cfg) = (range_cfg(RangeSensor::Laser), range_cfg(RangeSensor::Sonar));
    let landmark = LandmarkConfig {
        noise: args.noise.as_deref().map_or(LANDMARK_NOISE, |p| p[0]),
        steps,
        ..LandmarkConfig::default()
    };
    let config = Config {
        particles: plan.particles.clone(),
        algorithms: plan.algorithms.iter().map(|a| a.name()).collect(),
        threads: plan.threads.clone(),
        online_max_particles: ONLINE_MAX_PARTICLES,
        warmup_updates: WARMUP,
        timed_updates: plan.particles.iter().map(|&m| (m, plan.updates(m))).collect(),
        landmark: landmark.clone(),
        laser: laser_cfg.clone(),
        sonar: sonar_cfg.clone(),
        filter: filter.clone(),
        load_average_start: load_average(),
        seed: args.seed,
    };
    eprintln!(
        "{NAME}: m = {:?}, {} thread counts, load average {}; times are measurements (not reproducible bit for bit)",
        plan.particles,
        plan.threads.len(),
        config.load_average_start
    );
    let pools: Vec<(usize, rayon::ThreadPool)> = plan
        .threads
        .iter()
        .map(|&t| Ok((t, rayon::ThreadPoolBuilder::new().num_threads(t).build()?)))
        .collect::<Result<_>>()?;

    let mut measured = Vec::new();
    // The landmark scenario: bearing camera, exact dual sampler, global localisation.
    {
        let world = landmark.simulate(&mut seeded_for(args.seed, point_hash("timing/landmark/world"), 0))?;
        let [alpha1, alpha2, alpha3, alpha4] = landmark.odometry_alphas;
        let motion = mcl_motion::OdometryParams { alpha1, alpha2, alpha3, alpha4, ..Default::default() }.validate()?;
        let landmarks = landmark.landmarks.iter().map(|l| Point2::new(l[0], l[1])).collect();
        let mut p = BearingCameraParams::at_noise_level(landmarks, landmark.noise);
        p.half_fov_deg = landmark.half_fov_deg;
        p.max_range = landmark.max_range;
        let camera = p.validate()?;
        let dual = BearingDualSampler::new(camera.clone(), landmark.arena_rect());
        let root = landmark.root();
        let uniform = UniformBox::new(root)?;
        let case = SensorCase { sensor: "bearing", raycast: "none" };
        let models = Models { motion: &motion, dual: &dual, uniform: &uniform, root };
        let init = |f: &mut ParticleFilter| -> Result<()> {
            f.init_from_proposal(&uniform);
            Ok(())
        };
        for &m in &plan.particles {
            let cases = [(case, &camera)];
            measured.extend(measure(
                &models,
                &cases,
                &world.odometry,
                &world.readings,
                &init,
                &plan,
                &filter,
                m,
                &pools,
                args.seed,
            )?);
        }
    }
    // The office with the laser, then with the sonar ring; each with the range table and on line.
    for cfg in [&laser_cfg, &sonar_cfg] {
        let sensor_name = match cfg.sensor {
            RangeSensor::Laser => "laser",
            RangeSensor::Sonar => "sonar",
        };
        let world = super::common::range_world(cfg, &args.cache_dir(NAME))?;
        let run = world.simulate(&mut seeded_for(args.seed, point_hash(&format!("timing/{sensor_name}/world")), 0))?;
        let online = RangeModel {
            model: match &world.sensor.model {
                Either::Left(model) => Either::Left(
                    mcl_sensors::BeamModelParams { backend: RaycastBackend::Online, ..*model.params() }
                        .validate(&world.map)
                        .context("laser model, on line")?,
                ),
                Either::Right(model) => Either::Right(
                    mcl_sensors::SonarParams { backend: RaycastBackend::Online, ..*model.params() }
                        .validate(&world.map)
                        .context("sonar model, on line")?,
                ),
            },
            geometry: world.sensor.geometry,
        };
        let motion = odometry_model(cfg.run.odometry_alphas)?;
        let models = Models { motion: &motion, dual: &world.dual, uniform: &world.uniform, root: world.root };
        let start = cfg.run.start;
        let truth0 = run.truth[0];
        let uniform = &world.uniform;
        let init = move |f: &mut ParticleFilter| -> Result<()> {
            match start {
                StartKind::Uniform => f.init_from_proposal(uniform),
                StartKind::Known => f.init_gaussian(truth0, 0.1, 3f64.to_radians())?,
            }
            Ok(())
        };
        for &m in &plan.particles {
            let table = (SensorCase { sensor: sensor_name, raycast: "table" }, &world.sensor);
            let on_line = (SensorCase { sensor: sensor_name, raycast: "online" }, &online);
            let cases: Vec<_> =
                if m <= ONLINE_MAX_PARTICLES || plan.updates.is_some() { vec![table, on_line] } else { vec![table] };
            measured.extend(measure(
                &models,
                &cases,
                &run.odometry,
                &run.readings,
                &init,
                &plan,
                &filter,
                m,
                &pools,
                args.seed,
            )?);
        }
    }

    let rows: Vec<Row> = measured.iter().map(Measured::row).collect();
    write_csv(&dir, &rows)?;
    write_figures(&dir, &rows)?;
    let load_end = load_average();
    let summary = summary_markdown(&rows, &config, &load_end);
    atomic_write(&dir.join("summary.md"), summary.as_bytes()).context("writing summary.md")?;
    let points: Vec<String> = rows
        .iter()
        .map(|r| format!("{}/{}/{}/{}/{}t", r.algorithm.name(), r.case.sensor, r.case.raycast, r.particles, r.threads))
        .collect();
    #[derive(Serialize)]
    struct ManifestConfig<'a> {
        #[serde(flatten)]
        config: &'a Config,
        load_average_end: String,
        reproducible: &'static str,
    }
    let manifest = ManifestConfig {
        config: &config,
        load_average_end: load_end,
        reproducible: "the filters' numbers are seeded; the times are measurements and differ run to run",
    };
    let updates = plan.max_updates();
    finish_manifest(&dir, NAME, &manifest, args.seed, updates, points, &clock)?;
    print_summary(&dir, NAME, &clock)
}

/// The models a scenario's filters share (the sensor varies by case).
struct Models<'a, M, D, U> {
    motion: &'a M,
    dual: &'a D,
    uniform: &'a U,
    root: PoseBox,
}

/// Measures every (case, algorithm, thread count) at one m, interleaved: one update of each per round.
#[allow(clippy::too_many_arguments)]
fn measure<M, S, D, U>(
    models: &Models<'_, M, D, U>,
    cases: &[(SensorCase, &S)],
    actions: &[M::Action],
    readings: &[S::Reading],
    init: &dyn Fn(&mut ParticleFilter) -> Result<()>,
    plan: &Plan,
    filter: &FilterParams,
    m: usize,
    pools: &[(usize, rayon::ThreadPool)],
    seed: u64,
) -> Result<Vec<Measured>>
where
    M: MotionDensity + BackwardMotion,
    M::Action: Sync,
    S: SensorModel,
    S::Reading: Sync,
    D: DualSampler<Reading = S::Reading>,
    U: Proposal,
{
    let updates = plan.updates(m);
    let steps = WARMUP + updates;
    if actions.len() < steps || readings.len() < steps {
        bail!("the simulated run has {} steps, {steps} are needed", readings.len());
    }
    struct Slot<'s, S> {
        case: SensorCase,
        sensor: &'s S,
        algorithm: Algorithm,
        pool: usize,
        filter: ParticleFilter,
        reports: Vec<StepReport>,
    }
    let mut slots = Vec::new();
    for &(case, sensor) in cases {
        for &algorithm in &plan.algorithms {
            for (k, (threads, _)) in pools.iter().enumerate() {
                let params = FilterParams { algorithm, particles: m, ..filter.clone() };
                let key = format!("timing/{}/{}/{}/{m}/{threads}", case.sensor, case.raycast, algorithm.name());
                let mut f = ParticleFilter::with_rng(params.validate()?, seeded_for(seed, point_hash(&key), 0));
                init(&mut f)?;
                slots.push(Slot { case, sensor, algorithm, pool: k, filter: f, reports: Vec::with_capacity(updates) });
            }
        }
    }
    eprintln!("{NAME}: m = {m}: {} configurations × {steps} updates", slots.len());
    for t in 0..steps {
        for s in &mut slots {
            let ctx = StepContext::new(models.motion, s.sensor, models.uniform, models.root).with_dual(models.dual);
            let filter = &mut s.filter;
            let report = pools[s.pool].1.install(|| filter.step(&ctx, &actions[t], &readings[t]))?;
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
            threads: pools[s.pool].0,
            bytes_per_particle: s.filter.memory_bytes() as f64 / m as f64,
            reports: s.reports,
        })
        .collect())
}

fn write_csv(dir: &std::path::Path, rows: &[Row]) -> Result<()> {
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
            r.case.sensor.to_string(),
            r.case.raycast.to_string(),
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
    csv.write(&dir.join(format!("{NAME}.csv")))
}

fn find<'a>(rows: &'a [Row], alg: Algorithm, sensor: &str, raycast: &str, m: usize, threads: usize) -> Option<&'a Row> {
    rows.iter().find(|r| {
        r.algorithm == alg
            && r.case.sensor == sensor
            && r.case.raycast == raycast
            && r.particles == m
            && r.threads == threads
    })
}

fn alg_label(a: Algorithm) -> &'static str {
    match a {
        Algorithm::Mcl => "MCL",
        Algorithm::Mixture => "Mixture-MCL",
        other => other.name(),
    }
}

fn distinct_cases(rows: &[Row]) -> Vec<SensorCase> {
    let mut cases: Vec<SensorCase> = Vec::new();
    for r in rows {
        if !cases.contains(&r.case) {
            cases.push(r.case);
        }
    }
    cases
}

fn distinct_algorithms(rows: &[Row]) -> Vec<Algorithm> {
    let mut algs: Vec<Algorithm> = Vec::new();
    for r in rows {
        if !algs.contains(&r.algorithm) {
            algs.push(r.algorithm);
        }
    }
    algs
}

fn write_figures(dir: &std::path::Path, rows: &[Row]) -> Result<()> {
    let one = |r: &&Row| r.threads == 1;
    let series = |case: SensorCase, alg: Algorithm, value: &dyn Fn(&Row) -> f64, dashed: bool, name: String| Series {
        name,
        points: rows
            .iter()
            .filter(one)
            .filter(|r| r.case == case && r.algorithm == alg)
            .map(|r| (r.particles as f64, value(r), 0.0))
            .filter(|p| p.1.is_finite() && p.1 > 0.0)
            .collect(),
        thick: alg == Algorithm::Mixture,
        dashed,
    };
    // Fig. 21(a): time per update against m, MCL and Mixture-MCL, landmark scenario and laser with the table.
    let mut s = Vec::new();
    for case in distinct_cases(rows).into_iter().filter(|c| c.raycast != "online") {
        for alg in distinct_algorithms(rows) {
            s.push(series(
                case,
                alg,
                &|r| r.update_us_median / 1e3,
                alg == Algorithm::Mcl,
                format!("{}, {}", alg_label(alg), case.label()),
            ));
        }
    }
    let chart = LineChart {
        title: "Fig. 21(a): time per update (1 thread)".into(),
        x_label: "number of samples m".into(),
        y_label: "time per update [ms]".into(),
        series: s.into_iter().filter(|s| !s.points.is_empty()).take(8).collect(),
        log_x: true,
        log_y: true,
        marker_x: None,
    };
    chart.save_png(&dir.join(format!("{NAME}.png")), 900, 600)?;
    chart.save_svg(&dir.join(format!("{NAME}.svg")), 900, 600)?;

    // Fig. 21(b): share of the Mixture-MCL update spent building the belief tree.
    let s: Vec<Series> = distinct_cases(rows)
        .into_iter()
        .map(|case| series(case, Algorithm::Mixture, &|r| 100.0 * r.tree_build_share, false, case.label()))
        .filter(|s| !s.points.is_empty())
        .take(8)
        .collect();
    if !s.is_empty() {
        let chart = LineChart {
            title: "Fig. 21(b): Mixture-MCL, share of time building the belief tree (1 thread)".into(),
            x_label: "number of samples m".into(),
            y_label: "tree building [% of the update]".into(),
            series: s,
            log_x: true,
            log_y: false,
            marker_x: None,
        };
        chart.save_png(&dir.join("fig21b.png"), 900, 600)?;
    }

    // Fig. 22: MCL's prediction and correction against m, laser and sonar, on line and with the table.
    let mut s = Vec::new();
    let range_cases: Vec<SensorCase> =
        distinct_cases(rows).into_iter().filter(|c| c.sensor == "laser" || c.sensor == "sonar").collect();
    for &case in &range_cases {
        s.push(series(
            case,
            Algorithm::Mcl,
            &|r| r.correct_us / 1e3,
            case.raycast == "online",
            format!("correction, {}", case.label()),
        ));
    }
    if let Some(&case) = range_cases.first() {
        s.push(series(case, Algorithm::Mcl, &|r| r.predict_us / 1e3, false, "prediction (odometry)".to_string()));
    }
    let s: Vec<Series> = s.into_iter().filter(|s| !s.points.is_empty()).take(8).collect();
    if !s.is_empty() {
        let chart = LineChart {
            title: "Fig. 22: MCL, prediction and correction (1 thread)".into(),
            x_label: "number of samples m".into(),
            y_label: "time per update [ms]".into(),
            series: s,
            log_x: true,
            log_y: true,
            marker_x: None,
        };
        chart.save_png(&dir.join("fig22.png"), 900, 600)?;
    }
    Ok(())
}

fn summary_markdown(rows: &[Row], config: &Config, load_end: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# timing: time per update against the number of samples (Figs. 21, 22)\n");
    let _ = writeln!(
        s,
        "Median time of one update over the timed updates of each configuration ({} warm-up updates first); the \
         configurations of one scenario and m were stepped in turn (interleaved). Load average (1, 5, 15 min) at \
         the start: {}, at the end: {}. Times are measurements on this machine and are not reproducible bit for \
         bit. The article (§6.4, a 500 MHz Pentium): MCL 8.56 ms and Mixture-MCL 10.2 ms per update at m = 1000 \
         (1.19×), 29.7% of a Mixture-MCL update building the tree, 16.9× from precomputed ranges.\n",
        config.warmup_updates, config.load_average_start, load_end
    );
    let _ = writeln!(
        s,
        "| algorithm | sensor | ray casting | m | threads | update [µs] | tree share | predict [µs] | correct [µs] | \
         ns per particle | bytes per particle |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.1} | {:.1}% | {:.1} | {:.1} | {:.0} | {:.1} |",
            r.algorithm.name(),
            r.case.sensor,
            r.case.raycast,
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
    let mut checks = Vec::new();
    for case in distinct_cases(rows).into_iter().filter(|c| c.raycast != "online") {
        if let (Some(mcl), Some(mix)) = (
            find(rows, Algorithm::Mcl, case.sensor, case.raycast, 1000, 1),
            find(rows, Algorithm::Mixture, case.sensor, case.raycast, 1000, 1),
        ) {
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
    }
    for sensor in ["laser", "sonar"] {
        if let (Some(on), Some(tab)) = (
            find(rows, Algorithm::Mcl, sensor, "online", 1000, 1),
            find(rows, Algorithm::Mcl, sensor, "table", 1000, 1),
        ) {
            let ratio = on.correct_us / tab.correct_us;
            checks.push(Check {
                what: format!(
                    "{sensor}: the range table at least 16.9× faster than on-line casting (correction, MCL, m = 1000)"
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
    for case in distinct_cases(rows) {
        for alg in distinct_algorithms(rows) {
            if let (Some(a), Some(b)) = (
                find(rows, alg, case.sensor, case.raycast, 10_000, 1),
                find(rows, alg, case.sensor, case.raycast, 1_000_000, 1),
            ) {
                // Over the same updates of the run: the cost per particle changes as a global localisation
                // converges, and 10⁶ times fewer updates than 10⁴.
                let k = b.totals.len().min(a.totals.len());
                let a_same = median(a.totals[..k].to_vec());
                let ratio = b.update_us_median / (100.0 * a_same);
                checks.push(Check {
                    what: format!(
                        "{}, {}: time linear in m (10⁶ at most 1.2× of 100 × 10⁴, over the same {k} updates)",
                        alg_label(alg),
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
                    find(rows, alg, case.sensor, case.raycast, r2.particles, 1)
                        .map(|r1| (r2.particles, r1.update_us_median / r2.update_us_median))
                })
                .collect();
            if !speedups.is_empty() {
                checks.push(Check {
                    what: format!("{}, {}: at least 1.8× faster on 2 threads at m ≥ 10⁴", alg_label(alg), case.label()),
                    holds: speedups.iter().all(|&(_, v)| v >= 1.8),
                    detail: speedups.iter().map(|(m, v)| format!("m = {m}: {v:.2}×")).collect::<Vec<_>>().join(", "),
                });
            }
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
                w.case.sensor,
                w.case.raycast,
                w.particles
            ),
        });
    }
    if !checks.is_empty() {
        let _ = writeln!(s, "\n## SPEC §7 targets, checked on these measurements\n");
        s.push_str(&checks_markdown(&checks));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::Shard;

    #[test]
    fn shards_are_refused_and_plans_follow_the_flags() {
        let args = ExperimentArgs { quick: true, shard: Some(Shard { index: 0, count: 2 }), ..Default::default() };
        let err = run(&args).unwrap_err().to_string();
        assert!(err.contains("--shard"), "{err}");
        let plan = Plan::from_args(&ExperimentArgs { quick: true, ..Default::default() });
        assert_eq!(plan.particles, QUICK_PARTICLES);
        assert_eq!(plan.threads, vec![1, 2]);
        assert!(plan.max_updates() >= plan.updates(10_000));
        let plan = Plan::from_args(&ExperimentArgs { threads: Some(1), runs: Some(3), ..Default::default() });
        assert_eq!(plan.threads, vec![1]);
        assert_eq!(plan.updates(1_000_000), 3);
        assert_eq!(Plan::from_args(&ExperimentArgs::default()).particles, DEFAULT_PARTICLES);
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
            case: SensorCase { sensor: "laser", raycast: "table" },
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
    }
}
