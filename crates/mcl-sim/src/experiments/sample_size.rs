//! `sample-size`: the article's Fig. 5 (average error of MCL against the number of steps, for several sample set
//! sizes m, at 20% noise) and the landmark analogue of Fig. 7(b) (accuracy against m, log scale), for MCL and
//! Mixture-MCL at 1% and 20% noise.
//!
//! Every point records the error at each of the 100 steps, so both figures come from the same runs; at each noise
//! level every particle count and algorithm sees the same simulated worlds.

use super::common::ExperimentArgs;
use super::kidnap::{Curve, errors_per_step};
use super::labels::algorithm_label;
use anyhow::Result;
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_harness::experiment::{Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series, bars_note};
use mcl_harness::runner::{Point, Results, point_hash};
use mcl_harness::stats::Summary;
use mcl_scenarios::landmark::LandmarkConfig;
use serde::Serialize;
use std::fmt::Write as _;

const DEFAULT_PARTICLES: [usize; 8] = [50, 100, 200, 500, 1000, 2000, 5000, 10_000];
const QUICK_PARTICLES: [usize; 3] = [50, 500, 2000];
const DEFAULT_NOISE: [f64; 2] = [0.01, 0.2];
/// Fig. 5's curves: MCL at 20% noise for these m.
const FIG5_PARTICLES: [usize; 3] = [100, 1000, 10_000];
/// Runs per point by default: the article used 1000, which takes about five times as long as this.
const DEFAULT_RUNS: usize = 200;
const QUICK_RUNS: usize = 6;

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    scenario: LandmarkConfig,
    filter: FilterParams,
    particles: Vec<usize>,
    noise_levels: Vec<f64>,
    #[serde(serialize_with = "super::labels::ser_algorithms")]
    algorithms: Vec<Algorithm>,
    seed: u64,
}

/// An algorithm at a particle count and noise level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizePoint {
    /// The filter.
    pub algorithm: Algorithm,
    /// m.
    pub particles: usize,
    /// The camera's noise level.
    pub noise: f64,
}

impl Point for SizePoint {
    fn key(&self) -> String {
        format!("{}/{}/{}", self.algorithm.name(), self.particles, self.noise)
    }
}

/// The sample-size experiment.
pub struct SampleSize {
    config: Config,
    runs: usize,
}

impl Experiment for SampleSize {
    const NAME: &'static str = "sample-size";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = SizePoint;
    type Record = Curve;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
        let particles = args
            .particles
            .clone()
            .unwrap_or_else(|| if args.quick { QUICK_PARTICLES.to_vec() } else { DEFAULT_PARTICLES.to_vec() });
        let noise_levels = args.noise.clone().unwrap_or_else(|| DEFAULT_NOISE.to_vec());
        let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
        let filter = args.filter_params(&FilterParams::default())?;
        ExperimentArgs::check_filter(&filter, &algorithms)?;
        if runs == DEFAULT_RUNS && !args.quick {
            eprintln!(
                "sample-size: the article used 1000 runs per point; that takes about five times as long: pass --runs 1000"
            );
        }
        let scenario = LandmarkConfig::default();
        Ok(Self { config: Config { scenario, filter, particles, noise_levels, algorithms, seed: args.seed }, runs })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    /// In the order of their keys, as the table lists them.
    fn points(&self) -> Vec<SizePoint> {
        let c = &self.config;
        let mut points: Vec<SizePoint> = c
            .algorithms
            .iter()
            .flat_map(|&algorithm| {
                c.particles.iter().flat_map(move |&particles| {
                    c.noise_levels.iter().map(move |&noise| SizePoint { algorithm, particles, noise })
                })
            })
            .collect();
        points.sort_by_key(Point::key);
        points.dedup_by_key(|p| p.key());
        points
    }

    fn runs(&self, _point: &SizePoint) -> usize {
        self.runs
    }

    fn run(&self, p: &SizePoint, r: u64) -> Result<Curve> {
        let c = &self.config;
        let scenario = LandmarkConfig { noise: p.noise, ..c.scenario.clone() };
        let world = scenario.simulate(&mut seeded_for(c.seed, point_hash(&format!("world/{}", p.noise)), r))?;
        let params = FilterParams { algorithm: p.algorithm, particles: p.particles, ..c.filter.clone() };
        let errors_cm = scenario.run_filter(&params, &world, seeded_for(c.seed, point_hash(&p.key()), r))?;
        Ok(Curve { errors_cm })
    }

    fn report(&self, results: &Results<SizePoint, Curve>, out: &mut Report) -> Result<()> {
        let curves: Vec<(SizePoint, Vec<Summary>)> =
            results.iter().map(|(p, runs)| (*p, errors_per_step(runs))).collect();
        let mut csv = Csv::new(&["algorithm", "particles", "step", "runs", "mean_error_cm", "ci95_cm", "noise"]);
        for (p, curve) in &curves {
            for (t, s) in curve.iter().enumerate() {
                csv.row(&[
                    p.algorithm.name().to_string(),
                    p.particles.to_string(),
                    (t + 1).to_string(),
                    s.n.to_string(),
                    fmt(s.mean, 2),
                    fmt(s.ci95, 2),
                    p.noise.to_string(),
                ]);
            }
        }
        out.csv(None, &csv)?;
        out.figure(None, &self.against_m(&curves), (900, 600))?;
        if let Some(fig5) = fig5(&curves, self.runs) {
            out.png("fig5", &fig5, (900, 600))?;
        }
        out.summary(&self.markdown(&curves));
        Ok(())
    }
}

/// The summary after the last step of the point `(a, m, noise)`.
fn last(curves: &[(SizePoint, Vec<Summary>)], a: Algorithm, m: usize, noise: f64) -> Option<Summary> {
    let found = curves.iter().find(|(p, _)| p.algorithm == a && p.particles == m && p.noise == noise);
    found.and_then(|(_, c)| c.last().copied())
}

/// Fig. 5: MCL's error against the number of steps at 20% noise, for three sample set sizes.
fn fig5(curves: &[(SizePoint, Vec<Summary>)], runs: usize) -> Option<LineChart> {
    let series: Vec<Series> = FIG5_PARTICLES
        .iter()
        .filter_map(|&m| {
            let (_, c) =
                curves.iter().find(|(p, _)| p.algorithm == Algorithm::Mcl && p.particles == m && p.noise == 0.2)?;
            Some(Series {
                name: format!("MCL, m = {m}"),
                points: c.iter().enumerate().map(|(t, s)| ((t + 1) as f64, s.mean, s.ci95)).collect(),
                thick: false,
                dashed: false,
            })
        })
        .collect();
    (!series.is_empty()).then(|| LineChart {
        title: "Fig. 5: average error of MCL against the number of steps (20% noise)".into(),
        x_label: "step".into(),
        y_label: "error [cm]".into(),
        series,
        log_x: false,
        log_y: false,
        marker_x: None,
        note: bars_note(runs),
    })
}

impl SampleSize {
    fn against_m(&self, curves: &[(SizePoint, Vec<Summary>)]) -> LineChart {
        let c = &self.config;
        let mut series = Vec::new();
        for &a in &c.algorithms {
            for &p in &c.noise_levels {
                series.push(Series {
                    name: format!("{}, {:.0}% noise", algorithm_label(a), p * 100.0),
                    points: c
                        .particles
                        .iter()
                        .filter_map(|&m| last(curves, a, m, p).map(|s| (m as f64, s.mean, s.ci95)))
                        .collect(),
                    thick: a == Algorithm::Mixture,
                    dashed: p < 0.05,
                });
            }
        }
        LineChart {
            title: "Error after 100 steps against the number of samples (landmark scenario)".into(),
            x_label: "number of samples m (log scale)".into(),
            y_label: "error after 100 steps [cm]".into(),
            series,
            log_x: true,
            log_y: false,
            marker_x: None,
            note: bars_note(self.runs),
        }
    }

    fn markdown(&self, curves: &[(SizePoint, Vec<Summary>)]) -> String {
        let c = &self.config;
        let mut s = String::new();
        let _ = writeln!(s, "# sample-size: error against the number of samples (Figs. 5 and 7b)\n");
        let _ = writeln!(
            s,
            "Landmark scenario (docs/experiments.md), global localisation, {} runs per point; mean error after 100 \
             steps in cm ± 95% confidence half-width. The article (Fig. 5, 1000 runs, 20% noise): MCL's error falls \
             with the number of steps and with m; (Fig. 7b, real robot, real time) the best m lies between 1,000 and \
             5,000.\n",
            self.runs
        );
        let _ = write!(s, "| m |");
        for &a in &c.algorithms {
            for &p in &c.noise_levels {
                let _ = write!(s, " {}, {:.0}% |", algorithm_label(a), p * 100.0);
            }
        }
        let _ = write!(s, "\n|---|{}\n", "---|".repeat(c.algorithms.len() * c.noise_levels.len()));
        for &m in &c.particles {
            let _ = write!(s, "| {m} |");
            for &a in &c.algorithms {
                for &p in &c.noise_levels {
                    let _ = match last(curves, a, m, p) {
                        Some(v) => write!(s, " {:.1} ± {:.1} |", v.mean, v.ci95),
                        None => write!(s, " – |"),
                    };
                }
            }
            s.push('\n');
        }
        s
    }
}
