//! `noisy-odometry`: tracking and kidnapping with exact ground truth. The real scans of the SLAM-corrected logs
//! (CSAIL, Intel, Freiburg 101) are replayed with odometry simulated along the corrected poses by a known error law
//! ([`mcl_scenarios::odometry_noise`]), on maps built from the corrected logs at 0.05 m (written to `maps/`); the
//! truth of each scan is its corrected pose, paired with the estimate by scan index. `csail-dense` is every raw CSAIL
//! scan between the first and last corrected ones, with poses interpolated between them
//! ([`mcl_logs::JoinTable::interpolate`]) and a filter update at every scan. Tracking starts at the first pose;
//! kidnapping injects the odometry errors of `real-kidnap`. Run r of a dataset has the same odometry and injected
//! errors for every algorithm (their streams are seeded by the seed, the dataset and r). docs/experiments.md has
//! the method and the measured figures.

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use super::real_data::{RealPoint, experiment_params, real_points, refuse_simulation_flags};
use crate::datasets::{data_dir, find};
use anyhow::{Context, Result, anyhow, bail, ensure};
use mcl_filter::{Algorithm, seeded_for};
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series, window_maxima};
use mcl_harness::runner::{Point, Results, point_hash};
use mcl_harness::stats::{Summary, summarize};
use mcl_localizer::dual::{DualTraining, RealDual};
use mcl_localizer::inputs::read_log;
use mcl_localizer::laser::ScanConversion;
use mcl_localizer::localize::{Init, Localizer, OdometryErrors, RunObserver, RunOptions};
use mcl_localizer::mapping::{MappingConfig, MappingReport, build_map};
use mcl_logs::{ErrorStats, Log, fraction_of_time_within, longest_time_beyond, read_join_file};
use mcl_scenarios::odometry_noise::OdometryNoise;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

const DATASETS: [&str; 4] = ["csail", "csail-dense", "freiburg-101", "intel"];
const DEFAULT_RUNS: usize = 20;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;
/// Scans of each log replayed in quick mode (the first ones).
const QUICK_SCANS: usize = 120;

/// A corrected log ready for replays: its scans with the truth as odometry, the time of each scan, and the map.
pub struct Corrected {
    /// The scans, in order; their odometry poses are the truth.
    pub log: Log,
    /// The true pose at each scan.
    pub truth: Vec<Pose2>,
    /// The time of each scan, seconds.
    pub times: Vec<f64>,
    /// The name of the map (the corrected log it is built from).
    pub map: String,
}

const JOIN: &str = "mit_csail/mit-csail-406scans-raw-vs-corrected.txt";

/// Reads dataset `name` (`csail`, `csail-dense`, `freiburg-101`, `intel`) from the data folder, with the corrected
/// log its map is built from; `quick` keeps the first scans.
pub fn load_corrected(name: &str, data: &Path, quick: bool) -> Result<(Corrected, Log)> {
    let map = if name == "csail-dense" { "csail" } else { name };
    if !["csail", "freiburg-101", "intel"].contains(&map) {
        bail!("unknown dataset `{name}` (expected one of {})", DATASETS.join(", "));
    }
    let (mapped, _) = read_log(&find(data, &format!("corrected_logs/{map}-corrected.log")), None)?;
    let mut log = if name == "csail-dense" {
        let (raw, _) = read_log(&find(data, "mit_csail/mit-csail.clf"), None)?;
        read_join_file(find(data, JOIN))?.dense_log(&raw).context("interpolating the corrected CSAIL poses")?
    } else {
        mapped.with_scan_odometry(&mapped.scans().map(|s| s.odom_pose).collect::<Vec<_>>())
    };
    log.events.truncate(if quick { QUICK_SCANS } else { usize::MAX });
    let truth: Vec<Pose2> = log.scans().map(|s| s.odom_pose).collect();
    let mut times: Vec<f64> = log.scans().map(|s| s.timestamp).collect();
    if name == "csail" {
        // The corrected CSAIL log's timestamps have 6 significant digits; the join file has its scans' times.
        let join = read_join_file(find(data, JOIN))?;
        for (k, c) in truth.iter().enumerate() {
            let row = join.rows.get(k).filter(|row| row.corrected.distance(c) < 1e-3);
            times[k] = row.ok_or_else(|| anyhow!("CSAIL scan {k}: not the join file's row {k}"))?.timestamp;
        }
    }
    Ok((Corrected { log, truth, times, map: map.into() }, mapped))
}

/// The random stream `what` (`noise`, `errors`) of run `r` on `dataset`: the same for every algorithm.
fn stream(seed: u64, what: &str, dataset: &str, r: u64) -> mcl_filter::Rng {
    seeded_for(seed, point_hash(&format!("{what}/{dataset}")), r)
}

/// The simulated odometry of run `r` on dataset `dataset` (loaded as `c`) under experiment seed `seed`.
pub fn noisy_odometry(c: &Corrected, noise: &OdometryNoise, seed: u64, dataset: &str, r: u64) -> Result<Vec<Pose2>> {
    Ok(noise.corrupt(&c.truth, &mut stream(seed, "noise", dataset, r))?)
}

/// One point: tracking or kidnapping, a dataset, an algorithm and a particle count.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NoisyPoint {
    /// Kidnapping (with injected odometry errors) rather than tracking.
    pub kidnap: bool,
    /// Dataset, algorithm, particles.
    pub real: RealPoint,
}

impl Point for NoisyPoint {
    fn key(&self) -> String {
        format!("{}/{}", if self.kidnap { "kidnap" } else { "track" }, self.real.key())
    }
}

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    datasets: Vec<String>,
    algorithms: Vec<String>,
    particles: Vec<usize>,
    training_scans: usize,
    params: mcl_localizer::params::LocalizationParams,
    dense_updates: &'static str,
    noise: OdometryNoise,
    odometry_errors: OdometryErrors,
    mapping: MappingConfig,
    data: String,
    quick: bool,
    quick_scans: Option<usize>,
    seed: u64,
}

/// One run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    /// RMSE of the position errors over the scans, metres.
    pub ate_rmse_m: f64,
    /// Largest position error, metres.
    pub max_error_m: f64,
    /// The longest time more than 1 m off, seconds (0: never).
    pub longest_over_1m_s: f64,
    /// Percentage of the time more than 2 m off.
    pub pct_over_2m: f64,
    /// Odometry errors injected.
    pub injected: usize,
    /// Updates after which one dual sample had more than half of the weight.
    pub dual_dominated: usize,
    /// The smallest effective sample size after an update.
    pub min_ess: f64,
    /// RMSE of the noisy odometry's positions against the truth (what the filter corrects), metres.
    pub odometry_rmse_m: f64,
    /// `(seconds since the first scan, position error)` per scan, for run 0 only.
    pub errors: Vec<(f64, f64)>,
}

/// The experiment.
pub struct NoisyOdometry {
    config: Config,
    data: BTreeMap<String, Corrected>,
    maps: BTreeMap<String, (OccupancyGrid, MappingReport)>,
    duals: BTreeMap<String, RealDual>,
    runs: usize,
    points: Vec<NoisyPoint>,
}

impl Experiment for NoisyOdometry {
    const NAME: &'static str = "noisy-odometry";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = NoisyPoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        refuse_simulation_flags(Self::NAME, args)?;
        let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
        let algorithms = args.algorithms.clone().unwrap_or_else(|| {
            vec![Algorithm::Mcl, Algorithm::Mixture, Algorithm::Mixture2, Algorithm::McLRandom, Algorithm::Augmented]
        });
        let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
        let (out, cache) = (args.out_dir(Self::NAME), args.cache_dir(Self::NAME));
        let folder = data_dir(&cache)?;
        let (mut data, mut maps, mut duals) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
        let (mapping, needs_dual) =
            (MappingConfig::default(), algorithms.iter().any(|a| a.default_dual_approach().is_some()));
        let dual_params = experiment_params(Algorithm::Mixture, particles[0], training_scans);
        for name in DATASETS {
            let (c, mapped) = load_corrected(name, &folder, args.quick)?;
            if !maps.contains_key(&c.map) {
                let (grid, report) = build_map(&mapped, &mapping).with_context(|| format!("the map of {}", c.map))?;
                std::fs::create_dir_all(out.join("maps"))?;
                mcl_maps::save_ros_map(&grid, out.join(format!("maps/{}-corrected.yaml", c.map)))
                    .map_err(|e| anyhow!("{e}"))?;
                if needs_dual {
                    let first = c.log.scans().next().ok_or_else(|| anyhow!("{name}: no scans"))?;
                    let laser = ScanConversion { laser_pose: None, min_range: None }.geometry(first);
                    let training = DualTraining::of(&dual_params, laser, first.max_range, 0x7472_6565);
                    let path = cache.join(format!("noisy-{}-{:016x}.tree", c.map, training.fingerprint()));
                    eprintln!("{}: learned dual sampler for {} ({training_scans} synthetic scans)", Self::NAME, c.map);
                    let (dual, _) = RealDual::load_or_train(&path, &grid, &training)?;
                    duals.insert(c.map.clone(), dual);
                }
                maps.insert(c.map.clone(), (grid, report));
            }
            data.insert(name.to_string(), c);
        }
        let config = Config {
            datasets: DATASETS.iter().map(|s| s.to_string()).collect(),
            algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
            particles: particles.clone(),
            training_scans,
            params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
            dense_updates: "csail-dense: update_min_d = update_min_a = 0 (an update at every scan)",
            noise: OdometryNoise::default(),
            odometry_errors: OdometryErrors::default(),
            mapping,
            data: crate::datasets::data_source().label(),
            quick: args.quick,
            quick_scans: args.quick.then_some(QUICK_SCANS),
            seed: args.seed,
        };
        let real = real_points(&DATASETS, &algorithms, &particles);
        let points =
            [false, true].iter().flat_map(|&kidnap| real.iter().map(move |p| NoisyPoint { kidnap, real: p.clone() }));
        Ok(Self { config, data, maps, duals, runs, points: points.collect() })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    fn points(&self) -> Vec<NoisyPoint> {
        self.points.clone()
    }

    fn runs(&self, _point: &NoisyPoint) -> usize {
        self.runs
    }

    fn run(&self, point: &NoisyPoint, r: u64) -> Result<Record> {
        self.replay(point, r, &mut ())
    }

    fn report(&self, results: &Results<NoisyPoint, Record>, out: &mut Report) -> Result<()> {
        let rows: Vec<Row> = results.iter().map(|(p, runs)| Row::of(p, runs)).collect();
        let (track, kidnap) = tables(&rows);
        out.csv(None, &track)?;
        out.csv(Some("kidnap"), &kidnap)?;
        out.figure(None, &self.chart(results), (900, 600))?;
        out.summary(&self.markdown(&track, &kidnap));
        out.checks("Checks", &checks(&rows));
        Ok(())
    }
}

/// The summary of one point over its runs.
struct Row {
    point: NoisyPoint,
    runs: usize,
    median_ate: f64,
    worst: f64,
    runs_over_1m: usize,
    longest: f64,
    runs_dominated: usize,
    dominated: usize,
    min_ess: f64,
    over_2m: Summary,
    injected: f64,
    odometry_rmse: f64,
}

impl Row {
    fn of(point: &NoisyPoint, runs: &[Record]) -> Self {
        let values = |f: &dyn Fn(&Record) -> f64| runs.iter().map(f).collect::<Vec<f64>>();
        Row {
            point: point.clone(),
            runs: runs.len(),
            median_ate: summarize(&values(&|r| r.ate_rmse_m)).median,
            worst: values(&|r| r.max_error_m).into_iter().fold(0.0, f64::max),
            runs_over_1m: runs.iter().filter(|r| r.max_error_m > 1.0).count(),
            longest: values(&|r| r.longest_over_1m_s).into_iter().fold(0.0, f64::max),
            runs_dominated: runs.iter().filter(|r| r.dual_dominated > 0).count(),
            dominated: runs.iter().map(|r| r.dual_dominated).sum(),
            min_ess: values(&|r| r.min_ess).into_iter().fold(f64::INFINITY, f64::min),
            over_2m: summarize(&values(&|r| r.pct_over_2m)),
            injected: summarize(&values(&|r| r.injected as f64)).mean,
            odometry_rmse: summarize(&values(&|r| r.odometry_rmse_m)).median,
        }
    }
}

const TRACK_COLUMNS: &str = "dataset,algorithm,particles,runs,median_ate_m,worst_error_m,runs_over_1m,\
                             longest_over_1m_s,runs_dual_dominated,dual_dominated_updates,min_ess,median_odometry_rmse_m";
const KIDNAP_COLUMNS: &str = "dataset,algorithm,particles,runs,pct_time_over_2m,ci95_pct,mean_injected_errors,\
                              runs_dual_dominated,dual_dominated_updates";

/// The tracking and the kidnapping table.
fn tables(rows: &[Row]) -> (Csv, Csv) {
    let columns = |c: &str| Csv::new(&c.split(',').collect::<Vec<_>>());
    let (mut track, mut kidnap) = (columns(TRACK_COLUMNS), columns(KIDNAP_COLUMNS));
    for r in rows {
        let p = &r.point.real;
        let mut cells = vec![p.dataset.clone(), p.algorithm.name().into(), p.particles.to_string(), r.runs.to_string()];
        let dominated = [r.runs_dominated.to_string(), r.dominated.to_string()];
        if !r.point.kidnap {
            cells.extend([fmt(r.median_ate, 4), fmt(r.worst, 3), r.runs_over_1m.to_string(), fmt(r.longest, 1)]);
            cells.extend(dominated.into_iter().chain([fmt(r.min_ess, 1), fmt(r.odometry_rmse, 3)]));
            track.row(&cells);
        } else {
            cells.extend([fmt(r.over_2m.mean, 2), fmt(r.over_2m.ci95, 2), fmt(r.injected, 2)]);
            cells.extend(dominated);
            kidnap.row(&cells);
        }
    }
    (track, kidnap)
}

/// Per dataset and particle count: Mixture-MCL against MCL when tracking, against every algorithm that is not a
/// Mixture-MCL when kidnapped (approach 2, `mixture2`, is the same filter with another dual weight; the tables give
/// both).
fn checks(rows: &[Row]) -> Vec<Check> {
    let mut checks = Vec::new();
    for r in rows.iter().filter(|r| r.point.real.algorithm == Algorithm::Mixture) {
        let (d, m) = (r.point.real.dataset.as_str(), r.point.real.particles);
        let mut others = rows.iter().filter(|o| {
            (o.point.kidnap, o.point.real.dataset.as_str(), o.point.real.particles) == (r.point.kidnap, d, m)
                && o.point.real.algorithm != Algorithm::Mixture
        });
        if !r.point.kidnap {
            let Some(mcl) = others.find(|o| o.point.real.algorithm == Algorithm::Mcl) else { continue };
            checks.push(Check {
                what: format!("{d}, m = {m}: Mixture-MCL has no run more than 1 m off where MCL has none"),
                holds: mcl.runs_over_1m > 0 || r.runs_over_1m == 0,
                detail: format!("{} and {} of {} runs", r.runs_over_1m, mcl.runs_over_1m, r.runs),
            });
            checks.push(Check {
                what: format!("{d}, m = {m}: Mixture-MCL's median ATE is at most 5% above MCL's"),
                holds: r.median_ate <= 1.05 * mcl.median_ate,
                detail: format!("{:.4} m against {:.4} m", r.median_ate, mcl.median_ate),
            });
        } else if let Some(best) = others
            .filter(|o| o.point.real.algorithm != Algorithm::Mixture2)
            .min_by(|a, b| a.over_2m.mean.total_cmp(&b.over_2m.mean))
        {
            let (mix, low, name) = (r.over_2m.mean, best.over_2m.mean, best.point.real.algorithm.name());
            checks.push(Check {
                what: format!(
                    "{d}, m = {m}: kidnapped, Mixture-MCL is more than 2 m off for less time than every other kind of \
                     filter"
                ),
                holds: mix <= low,
                detail: format!("{mix:.2}% against {low:.2}% for the best other ({name})"),
            });
        }
    }
    checks
}

impl NoisyOdometry {
    /// Run `r` of `point`, as the experiment runs it, telling `observer` about every filter update (the
    /// `excursion` example prints the updates around a run's first error above 1 m).
    pub fn replay(&self, point: &NoisyPoint, r: u64, observer: &mut dyn RunObserver) -> Result<Record> {
        let p = &point.real;
        let c = self.data.get(&p.dataset).ok_or_else(|| anyhow!("dataset `{}` is not loaded", p.dataset))?;
        let odometry = noisy_odometry(c, &self.config.noise, self.config.seed, &p.dataset, r)?;
        let log = c.log.with_scan_odometry(&odometry);
        let mut params = experiment_params(p.algorithm, p.particles, self.config.training_scans);
        if p.dataset == "csail-dense" {
            // An update at every scan.
            (params.update_min_d, params.update_min_a) = (0.0, 0.0);
        }
        let errors = point.kidnap.then(|| OdometryErrors {
            seed: stream(self.config.seed, "errors", &p.dataset, r).next_u64(),
            ..self.config.odometry_errors
        });
        let options = RunOptions {
            init: Init::Known(c.truth[0]),
            seed: seeded_for(self.config.seed, point_hash(&point.key()), r).next_u64(),
            start_time: None,
            odometry_errors: errors,
        };
        let max_range = c.log.scans().next().map_or(0.0, |s| s.max_range);
        let localizer = Localizer::new(&params, &self.maps[&c.map].0, max_range).map_err(|e| anyhow!("{e}"))?;
        let out = localizer.run(&log, self.duals.get(&c.map), &options, observer)?;
        let est = &out.trajectory.points;
        ensure!(est.len() == c.truth.len(), "{}: {} estimates for {} scans", p.dataset, est.len(), c.truth.len());
        let e: Vec<f64> = est.iter().zip(&c.truth).map(|(x, t)| x.pose.distance(t)).collect();
        let stats = ErrorStats::of(&e);
        let odometry_errors: Vec<f64> = odometry.iter().zip(&c.truth).map(|(o, t)| o.distance(t)).collect();
        Ok(Record {
            ate_rmse_m: stats.rmse,
            max_error_m: stats.max,
            longest_over_1m_s: longest_time_beyond(&c.times, &e, 1.0)?,
            pct_over_2m: 100.0 * (1.0 - fraction_of_time_within(&c.times, &e, 2.0)?),
            injected: out.injected.len(),
            dual_dominated: out.n_dual_dominated,
            min_ess: out.min_ess.ok_or_else(|| anyhow!("{}: no filter update", p.dataset))?,
            odometry_rmse_m: ErrorStats::of(&odometry_errors).rmse,
            errors: if r == 0 { c.times.iter().zip(&e).map(|(t, e)| (t - c.times[0], *e)).collect() } else { vec![] },
        })
    }

    /// The true pose and the time of every scan of `dataset`.
    pub fn truth(&self, dataset: &str) -> Option<(&[Pose2], &[f64])> {
        self.data.get(dataset).map(|c| (&c.truth[..], &c.times[..]))
    }

    /// The tracking error of run 0 against time on the dense log (CSAIL when it is not run).
    fn chart(&self, results: &Results<NoisyPoint, Record>) -> LineChart {
        let dataset = if self.data.contains_key("csail-dense") { "csail-dense" } else { "csail" };
        let series = results
            .iter()
            .filter(|(p, _)| !p.kidnap && p.real.dataset == dataset)
            .filter_map(|(p, runs)| {
                Some(Series {
                    name: format!("{}, m = {}", algorithm_label(p.real.algorithm), p.real.particles),
                    points: window_maxima(&runs.first()?.errors, 5.0, 1e-3),
                    thick: p.real.algorithm == Algorithm::Mixture,
                    dashed: p.real.algorithm == Algorithm::Mixture2,
                })
            })
            .collect();
        LineChart {
            title: format!("Tracking on {dataset} with simulated wheel odometry (run 0): largest error per 5 s"),
            x_label: "time since the first scan [s]".into(),
            y_label: "distance to the corrected pose [m]".into(),
            series,
            log_x: false,
            log_y: true,
            marker_x: None,
            note: format!(
                "run 0 of n = {}, the same odometry for every curve; the largest error in each 5 s; no bars",
                self.runs
            ),
        }
    }

    fn markdown(&self, track: &Csv, kidnap: &Csv) -> String {
        let quick = if self.config.quick {
            format!("**Quick mode** (the first {QUICK_SCANS} scans of each log): not the experiment's figures. ")
        } else {
            String::new()
        };
        let e = &self.config.odometry_errors;
        let mut s = format!(
            "# noisy-odometry: tracking and kidnapping on corrected logs with exact ground truth\n\n{quick}The real \
             scans of each SLAM-corrected log with odometry simulated along the corrected poses (per step, x and y \
             each off by N(0, (5% of the distance + 2 cm)²), the heading by N(0, (3% of the rotation + 1.5°)²)); the \
             truth is the corrected pose of each scan (interpolated between the corrected scans on csail-dense, which \
             updates at every scan); nav2_amcl's defaults otherwise; {} runs per point, run r with the same odometry \
             for every algorithm. ATE: median over runs of each run's RMSE; worst: largest error of any run; \
             dual-dominated: updates after which one dual sample had more than half of the weight; min ESS: the \
             smallest effective sample size after an update in any run.\n\n{}\n## Kidnapping\n\nThe same noisy logs \
             with odometry errors injected with probability {} per metre (jumps of {}–{} m and up to ±{:.0}°), as in \
             `real-kidnap`: time more than 2 m from the truth, mean over runs ± 95% confidence half-width.\n\n{}\n",
            self.runs,
            track.markdown(),
            e.rate_per_m,
            e.translation_m.0,
            e.translation_m.1,
            e.max_rotation.to_degrees(),
            kidnap.markdown()
        );
        for (name, (_, m)) in &self.maps {
            let _ = writeln!(
                s,
                "Map of `{name}` built from its corrected log ({} scans): {} × {} cells at {} m, {:.1}% of the end \
                 points on or next to an occupied cell (`maps/{name}-corrected.yaml`).\n",
                m.scans,
                m.width,
                m.height,
                self.config.mapping.resolution,
                100.0 * m.endpoint_hit_fraction
            );
        }
        s
    }
}
