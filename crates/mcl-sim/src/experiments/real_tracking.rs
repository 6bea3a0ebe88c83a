//! `real-tracking`: position tracking on real logs from the first reference pose, MCL and Mixture-MCL at 1000
//! particles, scored by the absolute trajectory error against the SLAM-corrected poses.
//!
//! - **CSAIL**: the complete raw log `mit-csail.clf` (1988 scans, raw wheel odometry) on the CSAIL map; the replay
//!   starts at the scan of the first of the 406 corrected poses, from that pose; ATE against the 406 corrected
//!   poses mapped into the map by `ALIGNMENT_derived.txt`.
//! - **Intel**: the 910 scans with raw odometry on a map built by occupancy mapping with known poses from the
//!   corrected Intel log, whose frame is the reference's; ATE against the 910 corrected poses, and the relations
//!   metric of Kümmerle et al. 2009 on the relations whose two scans are both in the log.
//!
//! Mixture-MCL's learned dual sampler is trained within the experiment and cached (`cache/` beside the output
//! folders); the built Intel map is written to `maps/`. Parameters: nav2_amcl's defaults (see
//! [`super::real_data::experiment_params`]); each run differs only in the filter's seed.

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use super::real_data::{
    RealData, RealPoint, errors_against, experiment_params, real_points, refuse_simulation_flags, run_seed,
};
use anyhow::{Result, anyhow};
use mcl_filter::Algorithm;
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series};
use mcl_harness::runner::Results;
use mcl_harness::stats::summarize;
use mcl_localizer::evaluate::{EvalSettings, evaluate_trajectory};
use mcl_localizer::localize::{Init, RunOptions};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

const DATASETS: [&str; 2] = ["csail", "intel"];
const DEFAULT_RUNS: usize = 10;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    datasets: Vec<String>,
    algorithms: Vec<String>,
    particles: Vec<usize>,
    training_scans: usize,
    params: mcl_localizer::params::LocalizationParams,
    data: String,
    quick: bool,
    seed: u64,
}

/// The relations metric of one run.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct RelationsRecord {
    /// Mean translation error, metres.
    pub translation_m: f64,
    /// Mean rotation error, degrees.
    pub rotation_deg: f64,
    /// Relations whose two scans are in the log.
    pub used: usize,
}

/// One tracking run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    /// ATE RMSE, metres.
    pub ate_rmse_m: f64,
    /// Largest position error, metres.
    pub ate_max_m: f64,
    /// Heading RMSE, degrees.
    pub rot_rmse_deg: f64,
    /// Share of the reference's time within 0.25 m.
    pub within_025m: Option<f64>,
    /// Share of the reference's time within 2 m.
    pub within_2m: Option<f64>,
    /// The relations metric, where the dataset has relations.
    pub relations: Option<RelationsRecord>,
    /// Milliseconds per filter update.
    pub update_ms: f64,
    /// `(seconds since the first reference pose, position error in metres)` for each reference pose.
    pub errors: Vec<(f64, f64)>,
}

/// The tracking experiment.
pub struct RealTracking {
    config: Config,
    data: RealData,
    runs: usize,
    points: Vec<RealPoint>,
}

impl Experiment for RealTracking {
    const NAME: &'static str = "real-tracking";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = RealPoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        refuse_simulation_flags(Self::NAME, args)?;
        let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
        let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
        let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
        let config = Config {
            datasets: DATASETS.iter().map(|s| s.to_string()).collect(),
            algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
            particles: particles.clone(),
            training_scans,
            params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
            data: crate::datasets::data_source().label(),
            quick: args.quick,
            seed: args.seed,
        };
        let data = RealData::load(Self::NAME, &DATASETS, args, &algorithms, training_scans)?;
        let points = real_points(&DATASETS, &algorithms, &particles);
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
        let (t0, start) = p.first_reference().ok_or_else(|| anyhow!("{name}: no reference pose within the log"))?;
        let options = RunOptions {
            init: Init::Known(start),
            seed: run_seed(self.config.seed, point, r),
            start_time: Some(t0 - 1e-6),
            odometry_errors: None,
        };
        let out = self.data.replay(name, &params, &options)?;
        let reference = p.reference.as_ref().ok_or_else(|| anyhow!("{name}: no reference"))?;
        let report = evaluate_trajectory(&out.trajectory, reference, p.relations.as_deref(), &EvalSettings::default())
            .map_err(|e| anyhow!("{name}: {e}"))?;
        let e = &report.evaluation;
        let relations = report.relations.as_ref().map(|rel| RelationsRecord {
            translation_m: rel.translation.mean,
            rotation_deg: rel.rotation_deg.mean,
            used: rel.n_used,
        });
        Ok(Record {
            ate_rmse_m: e.ate.position.rmse,
            ate_max_m: e.ate.position.max,
            rot_rmse_deg: e.ate.heading_deg.rmse,
            within_025m: report.within(0.25),
            within_2m: report.within(2.0),
            relations,
            update_ms: 1e3 * out.filter_seconds / out.n_updates.max(1) as f64,
            errors: errors_against(&out, reference, 0.05).into_iter().map(|(t, e)| (t - t0, e)).collect(),
        })
    }

    fn report(&self, results: &Results<RealPoint, Record>, out: &mut Report) -> Result<()> {
        let rows: Vec<Row> = results.iter().map(|(p, runs)| Row::of(p, runs)).collect();
        out.csv(None, &csv(&rows))?;
        for (k, name) in DATASETS.iter().enumerate() {
            let suffix = (k > 0).then_some(*name);
            out.figure(suffix, &chart(name, results, self.runs), (900, 600))?;
        }
        out.summary(&self.markdown(&rows));
        out.checks("Acceptance targets", &checks(&rows, self.runs));
        if !self.data.training_notes.is_empty() {
            out.summary(&format!("## Learned dual samplers\n\n{}", self.data.training_notes));
        }
        out.summary(&self.data.mapping_notes());
        Ok(())
    }
}

/// The summary of one point over its runs.
struct Row {
    point: RealPoint,
    runs: usize,
    rmse_mean: f64,
    rmse_ci95: f64,
    max: f64,
    rot: f64,
    within_025: f64,
    within_2: f64,
    rel_translation: f64,
    rel_rotation: f64,
    rel_used: usize,
    update_ms: f64,
}

impl Row {
    fn of(point: &RealPoint, runs: &[Record]) -> Self {
        let mean = |f: &dyn Fn(&Record) -> f64| summarize(&runs.iter().map(f).collect::<Vec<f64>>()).mean;
        let rmse = summarize(&runs.iter().map(|r| r.ate_rmse_m).collect::<Vec<f64>>());
        let rel = |r: &Record| r.relations;
        Row {
            point: point.clone(),
            runs: runs.len(),
            rmse_mean: rmse.mean,
            rmse_ci95: rmse.ci95,
            max: runs.iter().map(|r| r.ate_max_m).fold(f64::NEG_INFINITY, f64::max),
            rot: mean(&|r| r.rot_rmse_deg),
            within_025: mean(&|r| r.within_025m.unwrap_or(f64::NAN)),
            within_2: mean(&|r| r.within_2m.unwrap_or(f64::NAN)),
            rel_translation: mean(&|r| rel(r).map_or(f64::NAN, |x| x.translation_m)),
            rel_rotation: mean(&|r| rel(r).map_or(f64::NAN, |x| x.rotation_deg)),
            rel_used: runs.first().and_then(|r| r.relations).map_or(0, |x| x.used),
            update_ms: mean(&|r| r.update_ms),
        }
    }
}

fn csv(rows: &[Row]) -> Csv {
    let mut csv = Csv::new(&[
        "dataset",
        "algorithm",
        "particles",
        "runs",
        "ate_rmse_m",
        "ate_rmse_ci95_m",
        "ate_max_m",
        "rot_rmse_deg",
        "pct_time_within_0.25m",
        "pct_time_within_2m",
        "relations_used",
        "relations_trans_mean_m",
        "relations_rot_mean_deg",
        "update_ms",
    ]);
    for r in rows {
        csv.row(&[
            r.point.dataset.clone(),
            r.point.algorithm.name().to_string(),
            r.point.particles.to_string(),
            r.runs.to_string(),
            fmt(r.rmse_mean, 4),
            fmt(r.rmse_ci95, 4),
            fmt(r.max, 4),
            fmt(r.rot, 3),
            fmt(100.0 * r.within_025, 2),
            fmt(100.0 * r.within_2, 2),
            r.rel_used.to_string(),
            fmt(r.rel_translation, 4),
            fmt(r.rel_rotation, 3),
            fmt(r.update_ms, 3),
        ]);
    }
    csv
}

/// The position error of the first run of each point against time, for one dataset.
fn chart(dataset: &str, results: &Results<RealPoint, Record>, runs: usize) -> LineChart {
    let series = results
        .iter()
        .filter(|(p, _)| p.dataset == dataset)
        .filter_map(|(p, runs)| {
            let first = runs.first()?;
            Some(Series {
                name: format!("{}, m = {}", algorithm_label(p.algorithm), p.particles),
                points: first.errors.iter().map(|&(t, e)| (t, e, 0.0)).collect(),
                thick: p.algorithm == Algorithm::Mixture,
                dashed: false,
            })
        })
        .collect();
    LineChart {
        title: format!("Tracking on {} (run 0): position error against time", dataset.to_uppercase()),
        x_label: "time since the first reference pose [s]".into(),
        y_label: "position error [m]".into(),
        series,
        log_x: false,
        log_y: false,
        marker_x: None,
        note: format!("run 0 of n = {} per curve, no bars (the table gives the mean and spread over all runs)", runs),
    }
}

fn checks(rows: &[Row], runs: usize) -> Vec<Check> {
    let mut checks = Vec::new();
    for (name, target) in [("csail", 0.15), ("intel", 0.20)] {
        for alg in [Algorithm::Mcl, Algorithm::Mixture] {
            let found =
                rows.iter().find(|r| r.point.dataset == name && r.point.algorithm == alg && r.point.particles == 1000);
            if let Some(r) = found {
                checks.push(Check {
                    what: format!("{name}: ATE RMSE of {} at 1000 particles ≤ {target} m", alg.name()),
                    holds: r.rmse_mean <= target,
                    detail: format!("{:.3} m, mean over {runs} runs", r.rmse_mean),
                });
            }
        }
    }
    checks
}

impl RealTracking {
    fn markdown(&self, rows: &[Row]) -> String {
        let runs = self.runs;
        let mut s = String::new();
        let _ = writeln!(s, "# real-tracking: position tracking on real logs from the first reference pose\n");
        let quick = if self.config.quick {
            "**Quick mode** (the first 200 CSAIL scans, the first 300 Intel scans and a map of them): the figures \
             below are not the experiment's. "
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "{quick}Each run starts at the first reference pose (a Gaussian of 0.5 m and 15° around it) and replays \
             the log with raw odometry; the error of each reference pose is the distance to the estimate (heaviest \
             cluster's mean) at the same scan. Parameters: nav2_amcl's defaults (likelihood field, z_hit = z_rand = \
             0.5, σ_hit = 0.2 m, 60 beams, alpha1…4 = 0.2, updates after 0.25 m or 0.2 rad); {runs} runs per point \
             differing in the filter's seed. ATE RMSE is the mean over runs ± its 95% confidence half-width, ATE max \
             the largest error of any run.\n"
        );
        let _ = writeln!(
            s,
            "| dataset | algorithm | particles | runs | ATE RMSE [m] | ATE max [m] | rotation RMSE [°] | time within \
             0.25 m | relations (translation, rotation) | ms per update |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        for r in rows {
            let rel = if r.rel_used > 0 {
                format!("{} used: {:.3} m, {:.2}°", r.rel_used, r.rel_translation, r.rel_rotation)
            } else {
                "–".into()
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {runs} | {:.3} ± {:.3} | {:.3} | {:.2} | {:.1}% | {rel} | {:.2} |",
                r.point.dataset,
                r.point.algorithm.name(),
                r.point.particles,
                r.rmse_mean,
                r.rmse_ci95,
                r.max,
                r.rot,
                100.0 * r.within_025,
                r.update_ms
            );
        }
        s
    }
}
