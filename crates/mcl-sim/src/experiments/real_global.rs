//! `real-global`: global localisation on real logs, from particles uniform over the map's free space.
//!
//! - **CSAIL**: the raw log from the time of the first reference pose; a run succeeds when the estimate comes within
//!   0.5 m of the reference and stays there until the end; its time to converge is when that began.
//! - **Wean Hall 1–4** (`cmu_wean_hall`, map `wean.dat.gz`): no reference. A run succeeds when, over the last 10
//!   scans, on average at least 80% of the beams with a return end within 20 cm of an occupied cell at the
//!   estimated pose; its time to converge is the time of the last correction of the estimate by more than 0.5 m
//!   beyond what odometry explains (when the filter committed to the pose it ends at).
//!
//! The median time to converge is over the successful runs. Mixture-MCL's learned dual sampler is trained per map
//! and cached. Parameters: nav2_amcl's defaults (see [`super::real_data::experiment_params`]).

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use super::real_data::{
    RealData, RealPoint, errors_against, experiment_params, last_jump, real_points, refuse_simulation_flags, run_seed,
    settles_at,
};
use anyhow::Result;
use mcl_filter::Algorithm;
use mcl_geometry::Pose2;
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series};
use mcl_harness::runner::{Point, Results};
use mcl_harness::stats::{median, summarize};
use mcl_localizer::evaluate::{PoseCluster, best_fitting_cluster};
use mcl_localizer::localize::{Init, RunOptions};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

const DATASETS: [&str; 5] = ["csail", "wean1", "wean2", "wean3", "wean4"];
const QUICK_DATASETS: [&str; 2] = ["csail", "wean1"];
const DEFAULT_RUNS: usize = 20;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;
/// Success threshold against the reference, metres.
const SUCCESS_RADIUS: f64 = 0.5;
/// Scan-fit success: share of beams within [`FIT_TOLERANCE`] of an obstacle.
const FIT_SUCCESS: f64 = 0.8;
const FIT_TOLERANCE: f64 = 0.2;
const FIT_SCANS: usize = 10;
/// A correction of the estimate beyond what odometry explains larger than this (metres) is a jump; a reference-free
/// run has converged after its last jump.
const JUMP_THRESHOLD: f64 = 0.5;
/// End poses closer than this (metres, and [`CLUSTER_HEADING_DEG`]) are one place: converged runs at one place end
/// within a few decimetres and degrees of each other, while distinct hypotheses along a corridor are metres apart.
const CLUSTER_RADIUS: f64 = 1.0;
const CLUSTER_HEADING_DEG: f64 = 30.0;

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    datasets: Vec<String>,
    algorithms: Vec<String>,
    particles: Vec<usize>,
    training_scans: usize,
    params: mcl_localizer::params::LocalizationParams,
    success_radius_m: f64,
    fit_success: f64,
    fit_tolerance_m: f64,
    data: String,
    quick: bool,
    seed: u64,
}

/// One global localisation run.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Record {
    /// Whether the run met its dataset's criterion.
    pub success: bool,
    /// Seconds from the start to convergence, for successful runs.
    pub converge_s: Option<f64>,
    /// Error against the reference at the end, metres (datasets with a reference).
    pub final_error_m: Option<f64>,
    /// Mean scan fit of the last scans at the estimate.
    pub final_fit: Option<f64>,
    /// Filter updates.
    pub updates: usize,
    /// Milliseconds per filter update.
    pub update_ms: f64,
    /// The estimate at the end of the log.
    pub final_pose: Pose2,
}

/// The global localisation experiment.
pub struct RealGlobal {
    config: Config,
    data: RealData,
    runs: usize,
    points: Vec<RealPoint>,
}

impl Experiment for RealGlobal {
    const NAME: &'static str = "real-global";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = RealPoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        refuse_simulation_flags(Self::NAME, args)?;
        let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
        let algorithms = args
            .algorithms
            .clone()
            .unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::McLRandom, Algorithm::Augmented, Algorithm::Mixture]);
        let names: Vec<&str> = if args.quick { QUICK_DATASETS.to_vec() } else { DATASETS.to_vec() };
        let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
        let config = Config {
            datasets: names.iter().map(|s| s.to_string()).collect(),
            algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
            particles: particles.clone(),
            training_scans,
            params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
            success_radius_m: SUCCESS_RADIUS,
            fit_success: FIT_SUCCESS,
            fit_tolerance_m: FIT_TOLERANCE,
            data: crate::datasets::data_source().label(),
            quick: args.quick,
            seed: args.seed,
        };
        // One sampler per map: the four Wean logs share theirs when their lasers agree (the cache key includes the
        // laser's mounting).
        let data = RealData::load(Self::NAME, &names, args, &algorithms, training_scans)?;
        let points = real_points(&names, &algorithms, &particles);
        Ok(Self { config, data, runs, points })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    fn points(&self) -> Vec<RealPoint> {
        self.points.clone()
    }

    fn runs(&self, _point: &RealPoint) -> usize {
        self.runs
    }

    fn run(&self, point: &RealPoint, r: u64) -> Result<Record> {
        let name = point.dataset.as_str();
        let p = self.data.get(name)?;
        let params = experiment_params(point.algorithm, point.particles, self.config.training_scans);
        let start = match p.first_reference() {
            Some((t, _)) => t - 1e-6,
            None => p.log.scan_time_span().map(|s| s.0).unwrap_or(0.0),
        };
        let options = RunOptions {
            init: Init::Uniform,
            seed: run_seed(self.config.seed, point, r),
            start_time: Some(start),
            odometry_errors: None,
        };
        let out = self.data.replay(name, &params, &options)?;
        let final_fit = p.final_fit(&out.trajectory, FIT_SCANS, FIT_TOLERANCE);
        let (success, converge_s, final_error_m) = match &p.reference {
            Some(reference) => {
                let errors = errors_against(&out, reference, 0.05);
                let at = settles_at(&errors, SUCCESS_RADIUS);
                (at.is_some(), at.map(|t| t - start), errors.last().map(|e| e.1))
            }
            None => {
                let ok = final_fit.is_some_and(|f| f >= FIT_SUCCESS);
                let at = last_jump(&out.trajectory, &p.log, JUMP_THRESHOLD);
                (ok, if ok { at.map(|t| t - start) } else { None }, None)
            }
        };
        let update_ms = 1e3 * out.filter_seconds / out.n_updates.max(1) as f64;
        let final_pose = out.trajectory.points.last().map(|p| p.pose).unwrap_or(Pose2::IDENTITY);
        Ok(Record { success, converge_s, final_error_m, final_fit, updates: out.n_updates, update_ms, final_pose })
    }

    fn report(&self, results: &Results<RealPoint, Record>, out: &mut Report) -> Result<()> {
        let clusters = best_clusters(results);
        let rows: Vec<Row> = results.iter().map(|(p, runs)| Row::of(p, runs, clusters.get(&p.dataset))).collect();
        out.csv(None, &csv(&rows))?;
        for wean in [false, true] {
            if let Some(chart) = convergence_chart(results, wean) {
                out.figure(wean.then_some("wean"), &chart, (900, 600))?;
            }
        }
        out.summary(&self.markdown(&rows, &clusters));
        out.checks("Acceptance targets", &self.checks(&rows));
        Ok(())
    }
}

/// The summary of one point over its runs.
struct Row {
    point: RealPoint,
    runs: usize,
    successes: usize,
    median_converge_s: f64,
    mean_fit: f64,
    mean_error: f64,
    update_ms: f64,
    /// Runs that end in their dataset's best-fitting cluster (datasets without a reference).
    in_cluster: Option<usize>,
}

/// Per dataset without a reference, the best-fitting cluster of the end poses of all its runs (every algorithm and
/// sample size), and how many runs of each point (by key) end in it.
type Clusters = BTreeMap<String, (PoseCluster, BTreeMap<String, usize>)>;

fn best_clusters(results: &Results<RealPoint, Record>) -> Clusters {
    let mut by_dataset: BTreeMap<String, Vec<(String, Record)>> = BTreeMap::new();
    for (p, runs) in results.iter().filter(|(p, _)| p.dataset.starts_with("wean")) {
        by_dataset.entry(p.dataset.clone()).or_default().extend(runs.iter().map(|r| (p.key(), *r)));
    }
    let mut out = Clusters::new();
    for (dataset, runs) in by_dataset {
        let ends: Vec<(Pose2, f64)> =
            runs.iter().map(|(_, r)| (r.final_pose, r.final_fit.unwrap_or(f64::NAN))).collect();
        let heading = CLUSTER_HEADING_DEG.to_radians();
        if let Some(c) = best_fitting_cluster(&ends, CLUSTER_RADIUS, heading, FIT_SUCCESS) {
            let mut counts = BTreeMap::new();
            c.members.iter().for_each(|&i| *counts.entry(runs[i].0.clone()).or_default() += 1);
            out.insert(dataset, (c, counts));
        }
    }
    out
}

/// The mean of the values that are there, NaN if none is.
fn mean_of(values: impl Iterator<Item = Option<f64>>) -> f64 {
    summarize(&values.flatten().filter(|x| x.is_finite()).collect::<Vec<f64>>()).mean
}

impl Row {
    fn of(point: &RealPoint, runs: &[Record], cluster: Option<&(PoseCluster, BTreeMap<String, usize>)>) -> Self {
        let in_cluster = cluster.map(|(_, counts)| counts.get(&point.key()).copied().unwrap_or(0));
        let times: Vec<f64> = runs.iter().filter(|r| r.success).map(|r| r.converge_s.unwrap_or(f64::NAN)).collect();
        Row {
            point: point.clone(),
            runs: runs.len(),
            successes: runs.iter().filter(|r| r.success).count(),
            median_converge_s: median(&times),
            mean_fit: mean_of(runs.iter().map(|r| r.final_fit)),
            mean_error: mean_of(runs.iter().map(|r| r.final_error_m)),
            update_ms: mean_of(runs.iter().map(|r| Some(r.update_ms))),
            in_cluster,
        }
    }
}

fn csv(rows: &[Row]) -> Csv {
    let mut csv = Csv::new(&[
        "dataset",
        "algorithm",
        "particles",
        "runs",
        "successes",
        "median_converge_s",
        "success_rate",
        "mean_final_fit",
        "mean_final_error_m",
        "update_ms",
        "in_best_cluster",
    ]);
    for r in rows {
        csv.row(&[
            r.point.dataset.clone(),
            r.point.algorithm.name().to_string(),
            r.point.particles.to_string(),
            r.runs.to_string(),
            r.successes.to_string(),
            fmt(r.median_converge_s, 2),
            fmt(r.successes as f64 / r.runs as f64, 3),
            fmt(r.mean_fit, 3),
            fmt(r.mean_error, 3),
            fmt(r.update_ms, 3),
            r.in_cluster.map(|n| n.to_string()).unwrap_or_default(),
        ]);
    }
    csv
}

/// The share of runs converged (and successful) by each time, as a step curve per algorithm: CSAIL alone, or the
/// Wean logs pooled.
fn convergence_chart(results: &Results<RealPoint, Record>, wean: bool) -> Option<LineChart> {
    let mut by_series: BTreeMap<String, (Vec<f64>, usize, bool)> = BTreeMap::new();
    for (p, runs) in results.iter().filter(|(p, _)| p.dataset.starts_with("wean") == wean) {
        let name = format!("{}, m = {}", algorithm_label(p.algorithm), p.particles);
        let entry = by_series.entry(name).or_insert((Vec::new(), 0, p.algorithm == Algorithm::Mixture));
        entry.0.extend(runs.iter().filter(|r| r.success).filter_map(|r| r.converge_s).filter(|t| t.is_finite()));
        entry.1 += runs.len();
    }
    let series: Vec<Series> = by_series
        .into_iter()
        .map(|(name, (mut times, total, thick))| {
            times.sort_by(f64::total_cmp);
            let mut pts = vec![(0.0, 0.0, 0.0)];
            for (i, t) in times.iter().enumerate() {
                pts.push((*t, 100.0 * i as f64 / total as f64, 0.0));
                pts.push((*t, 100.0 * (i + 1) as f64 / total as f64, 0.0));
            }
            Series { name, points: pts, thick, dashed: false }
        })
        .collect();
    let title = if wean {
        "Global localisation, Wean Hall logs 1–4 pooled: runs converged against time"
    } else {
        "Global localisation on CSAIL: runs converged against time"
    };
    (!series.is_empty()).then(|| LineChart {
        title: title.into(),
        x_label: "time since the start [s]".into(),
        y_label: "runs converged (and successful) [%]".into(),
        series,
        log_x: false,
        log_y: false,
        marker_x: None,
        note: "one step per run that localised and stayed localised, at the time it first met the criterion".into(),
    })
}

impl RealGlobal {
    fn checks(&self, rows: &[Row]) -> Vec<Check> {
        let runs = self.runs;
        let mut checks = Vec::new();
        let find = |d: &str, a: Algorithm, m: usize| {
            rows.iter().find(|r| r.point.dataset == d && r.point.algorithm == a && r.point.particles == m)
        };
        if let Some(r) = find("csail", Algorithm::Mixture, 1000) {
            let need = (runs * 18).div_ceil(20);
            checks.push(Check {
                what: format!("csail: Mixture-MCL localised in ≥ {need} of {runs} seeds (18 of 20)"),
                holds: r.successes >= need,
                detail: format!("{} of {runs}", r.successes),
            });
        }
        let m = self.config.particles[0];
        for r in rows.iter().filter(|r| r.point.dataset.starts_with("wean") && r.point.particles == m) {
            checks.push(Check {
                what: format!(
                    "{}, {}: in most runs converges to a pose where ≥ 80% of beams end within 20 cm of an obstacle",
                    r.point.dataset,
                    r.point.algorithm.name()
                ),
                holds: 2 * r.successes > runs,
                detail: format!("{} of {runs} runs; mean final fit {:.1}%", r.successes, 100.0 * r.mean_fit),
            });
        }
        checks
    }

    fn markdown(&self, rows: &[Row], clusters: &Clusters) -> String {
        let runs = self.runs;
        let mut s = String::new();
        let _ = writeln!(s, "# real-global: global localisation on real logs\n");
        let quick = if self.config.quick {
            "**Quick mode** (200 CSAIL scans, 96 Wean scans): not the experiment's figures. "
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "{quick}Particles start uniform over the map's free space × headings. CSAIL: success = within \
             {SUCCESS_RADIUS} m of the reference from some time to the end (the replay starts at the first \
             reference pose's time). Wean: success = at least {:.0}% of the returns of the last {FIT_SCANS} scans \
             end within {:.0} cm of an occupied cell at the estimate; time to converge = the time of the last \
             correction of the estimate by more than {JUMP_THRESHOLD} m beyond what odometry explains (when the \
             filter committed to the pose it ends at). Medians are over the successful runs. {runs} runs per point \
             (seeds). Since a wrong pose can fit too, each Wean log also gets its best-fitting cluster: the end poses \
             of all runs are grouped (within {CLUSTER_RADIUS} m and {CLUSTER_HEADING_DEG}°), the group where the \
             most runs end with a fit meeting the criterion is taken as the true end pose (a consensus of all \
             algorithms, not proof), and the table counts the runs that end in it.\n",
            100.0 * FIT_SUCCESS,
            100.0 * FIT_TOLERANCE
        );
        let _ = writeln!(
            s,
            "| dataset | algorithm | particles | successes | median time to converge [s] | mean final scan fit | ms \
             per update | in the best-fitting cluster |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for r in rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} of {runs} | {} | {:.3} | {:.2} | {} |",
                r.point.dataset,
                r.point.algorithm.name(),
                r.point.particles,
                r.successes,
                fmt(r.median_converge_s, 1),
                r.mean_fit,
                r.update_ms,
                r.in_cluster.map(|n| format!("{n} of {runs}")).unwrap_or_else(|| "–".into())
            );
        }
        if !clusters.is_empty() {
            s.push('\n');
        }
        for (dataset, (c, _)) in clusters {
            let (p, n) = (c.leader, c.members.len());
            let _ = writeln!(
                s,
                "- {dataset}: best-fitting cluster at ({:.2} m, {:.2} m, {:.0}°), {n} runs, mean fit {:.3}",
                p.x,
                p.y,
                p.theta.to_degrees(),
                c.mean_fit
            );
        }
        s
    }
}
