//! `real-kidnap`: the analogue of the article's Fig. 18 on real logs. Odometry errors are injected with probability
//! 0.01 per metre travelled (each a jump of 1–3 m in a random direction and up to ±180° of rotation, after which the
//! odometry is consistent again), so the filter's belief is carried away from the robot; the score is the
//! percentage of time the estimate is more than 2 m from the reference, for MCL, MCL with 5% random samples (the
//! article's baseline) and Mixture-MCL, on CSAIL and Intel (the datasets and maps of `real-tracking`).
//!
//! Every algorithm sees the same injected errors in run r (their stream is seeded by the dataset and the run, not
//! the algorithm). Runs start at the first reference pose, as in `real-tracking`.

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use super::real_data::{
    RealData, RealPoint, errors_against, experiment_params, real_points, refuse_simulation_flags, run_seed,
};
use anyhow::{Result, anyhow};
use mcl_filter::{Algorithm, seeded_for};
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series, bars_note};
use mcl_harness::runner::{Results, point_hash};
use mcl_harness::stats::{Summary, summarize};
use mcl_localizer::localize::{Init, OdometryErrors, RunOptions};
use mcl_logs::fraction_of_time_within;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

const DATASETS: [&str; 2] = ["csail", "intel"];
const DEFAULT_RUNS: usize = 20;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;
/// The article's Fig. 18: Mixture-MCL reduces the error rate by 70% against MCL and by 32% against MCL with random
/// samples.
const ARTICLE_REDUCTION_VS_MCL: f64 = 0.70;
const ARTICLE_REDUCTION_VS_RANDOM: f64 = 0.32;

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    datasets: Vec<String>,
    algorithms: Vec<String>,
    particles: Vec<usize>,
    training_scans: usize,
    params: mcl_localizer::params::LocalizationParams,
    odometry_errors: OdometryErrors,
    data: String,
    quick: bool,
    seed: u64,
}

/// One kidnapping run.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Record {
    /// Percentage of the reference's time the estimate was more than 2 m off.
    pub pct_over_2m: f64,
    /// Odometry errors injected.
    pub injected: usize,
    /// RMSE of the position errors, metres.
    pub rmse_m: f64,
}

/// The kidnapping experiment on real logs.
pub struct RealKidnap {
    config: Config,
    data: RealData,
    runs: usize,
    points: Vec<RealPoint>,
}

impl Experiment for RealKidnap {
    const NAME: &'static str = "real-kidnap";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = RealPoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        refuse_simulation_flags(Self::NAME, args)?;
        let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
        let algorithms =
            args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::McLRandom, Algorithm::Mixture]);
        let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
        let config = Config {
            datasets: DATASETS.iter().map(|s| s.to_string()).collect(),
            algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
            particles: particles.clone(),
            training_scans,
            params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
            odometry_errors: OdometryErrors::default(),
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
        let errors_seed = seeded_for(self.config.seed, point_hash(&format!("errors/{name}")), r).next_u64();
        let options = RunOptions {
            init: Init::Known(start),
            seed: run_seed(self.config.seed, point, r),
            start_time: Some(t0 - 1e-6),
            odometry_errors: Some(OdometryErrors { seed: errors_seed, ..self.config.odometry_errors }),
        };
        let out = self.data.replay(name, &params, &options)?;
        let reference = p.reference.as_ref().ok_or_else(|| anyhow!("{name}: no reference"))?;
        let (ts, es): (Vec<f64>, Vec<f64>) = errors_against(&out, reference, 0.05).into_iter().unzip();
        let within = fraction_of_time_within(&ts, &es, 2.0).map_err(|e| anyhow!("{name}: {e}"))?;
        let rmse_m = (es.iter().map(|x| x * x).sum::<f64>() / es.len().max(1) as f64).sqrt();
        Ok(Record { pct_over_2m: 100.0 * (1.0 - within), injected: out.injected.len(), rmse_m })
    }

    fn report(&self, results: &Results<RealPoint, Record>, out: &mut Report) -> Result<()> {
        let rows: Vec<Row> = results.iter().map(|(p, runs)| Row::of(p, runs)).collect();
        out.csv(None, &csv(&rows))?;
        out.figure(None, &self.chart(&rows), (900, 600))?;
        out.summary(&self.markdown(&rows));
        let (comparison, checks) = self.comparison(&rows);
        if !comparison.is_empty() {
            out.summary(&comparison);
        }
        out.checks("Checks", &checks);
        Ok(())
    }
}

/// The summary of one point over its runs.
struct Row {
    point: RealPoint,
    runs: usize,
    over: Summary,
    injected: f64,
    ate: f64,
}

impl Row {
    fn of(point: &RealPoint, runs: &[Record]) -> Self {
        let over = summarize(&runs.iter().map(|r| r.pct_over_2m).collect::<Vec<_>>());
        let injected = summarize(&runs.iter().map(|r| r.injected as f64).collect::<Vec<_>>()).mean;
        let ate = summarize(&runs.iter().map(|r| r.rmse_m).collect::<Vec<_>>()).mean;
        Row { point: point.clone(), runs: runs.len(), over, injected, ate }
    }
}

fn csv(rows: &[Row]) -> Csv {
    let mut csv = Csv::new(&[
        "dataset",
        "algorithm",
        "particles",
        "runs",
        "pct_time_over_2m",
        "ci95_pct",
        "mean_injected_errors",
        "ate_rmse_m",
    ]);
    for r in rows {
        csv.row(&[
            r.point.dataset.clone(),
            r.point.algorithm.name().to_string(),
            r.point.particles.to_string(),
            r.runs.to_string(),
            fmt(r.over.mean, 2),
            fmt(r.over.ci95, 2),
            fmt(r.injected, 2),
            fmt(r.ate, 3),
        ]);
    }
    csv
}

impl RealKidnap {
    fn chart(&self, rows: &[Row]) -> LineChart {
        let mut series: BTreeMap<String, Vec<(f64, f64, f64)>> = BTreeMap::new();
        for r in rows {
            let name = format!("{}, {}", r.point.dataset, algorithm_label(r.point.algorithm));
            series.entry(name).or_default().push((r.point.particles as f64, r.over.mean, r.over.ci95));
        }
        LineChart {
            title: "Kidnapping by odometry errors (0.01 per metre): time the estimate is more than 2 m off".into(),
            x_label: "number of samples".into(),
            y_label: "time more than 2 m from the reference [%]".into(),
            series: series
                .into_iter()
                .map(|(name, mut points)| {
                    points.sort_by(|a, b| a.0.total_cmp(&b.0));
                    let thick = name.contains("Mixture");
                    Series { name, points, thick, dashed: false }
                })
                .collect(),
            log_x: self.config.particles.len() > 2,
            log_y: false,
            marker_x: None,
            note: bars_note(self.runs),
        }
    }

    fn markdown(&self, rows: &[Row]) -> String {
        let (runs, errors) = (self.runs, &self.config.odometry_errors);
        let mut s = String::new();
        let _ = writeln!(s, "# real-kidnap: recovery from injected odometry errors (the analogue of Fig. 18)\n");
        let quick = if self.config.quick { "**Quick mode**: not the experiment's figures. " } else { "" };
        let _ = writeln!(
            s,
            "{quick}Odometry errors with probability {} per metre travelled, each a jump of {}–{} m and up to \
             ±{:.0}°; the score is the percentage of the reference's time during which the estimate is more than \
             2 m from it (mean over {runs} runs ± 95% confidence half-width). The article's Fig. 18 (Minerva in \
             the Smithsonian): Mixture-MCL reduces the error rate by {:.0}% against MCL and by {:.0}% against MCL \
             with 5% random samples.\n",
            errors.rate_per_m,
            errors.translation_m.0,
            errors.translation_m.1,
            errors.max_rotation.to_degrees(),
            100.0 * ARTICLE_REDUCTION_VS_MCL,
            100.0 * ARTICLE_REDUCTION_VS_RANDOM
        );
        let _ = writeln!(
            s,
            "| dataset | algorithm | particles | runs | time > 2 m off [%] | injected errors per run | ATE RMSE [m] |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for r in rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {runs} | {:.1} ± {:.1} | {:.1} | {:.2} |",
                r.point.dataset,
                r.point.algorithm.name(),
                r.point.particles,
                r.over.mean,
                r.over.ci95,
                r.injected,
                r.ate
            );
        }
        s
    }

    /// The reductions beside the article's, and whether Mixture-MCL has the lowest error rate.
    fn comparison(&self, rows: &[Row]) -> (String, Vec<Check>) {
        let mut table = String::new();
        let mut checks = Vec::new();
        for name in DATASETS {
            for &m in &self.config.particles {
                let get = |a: Algorithm| {
                    rows.iter()
                        .find(|r| r.point.dataset == name && r.point.algorithm == a && r.point.particles == m)
                        .map(|r| r.over.mean)
                };
                let (Some(mcl), Some(rnd), Some(mix)) =
                    (get(Algorithm::Mcl), get(Algorithm::McLRandom), get(Algorithm::Mixture))
                else {
                    continue;
                };
                let red = |base: f64| {
                    if base > 0.0 {
                        format!("{:.0}%", 100.0 * (1.0 - mix / base))
                    } else {
                        "– (no error to reduce)".into()
                    }
                };
                let _ = writeln!(
                    table,
                    "| {name} | {m} | {mcl:.1}% | {rnd:.1}% | {mix:.1}% | {} (article 70%) | {} (article 32%) |",
                    red(mcl),
                    red(rnd)
                );
                checks.push(Check {
                    what: format!(
                        "{name}, m = {m}: Mixture-MCL has a lower error rate than MCL and than MCL + random samples"
                    ),
                    holds: mix < mcl && mix < rnd,
                    detail: format!("{mix:.1}% against {mcl:.1}% and {rnd:.1}%"),
                });
            }
        }
        if table.is_empty() {
            return (table, checks);
        }
        let head = "\n## Beside the article's Fig. 18\n\n| dataset | particles | MCL | MCL + random | Mixture-MCL | \
                    reduction vs MCL | reduction vs MCL + random |\n|---|---|---|---|---|---|---|\n";
        (format!("{head}{table}"), checks)
    }
}
