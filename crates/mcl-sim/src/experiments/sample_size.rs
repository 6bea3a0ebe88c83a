//! `sample-size`: the article's Fig. 5 (average error of MCL against the number of steps, for several sample set
//! sizes m, at 20% noise) and the landmark analogue of Fig. 7(b) (accuracy against m, log scale), for MCL and
//! Mixture-MCL at 1% and 20% noise.
//!
//! Every point records the error at each of the 100 steps, so both figures come from the same runs; at each noise
//! level every particle count and algorithm sees the same simulated worlds.

use super::common::{
    Csv, ExperimentArgs, finish_manifest, fmt, init_threads, per_step, prepare_out_dir, print_summary,
};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::Summary;
use anyhow::{Context, Result, anyhow};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_scenarios::landmark::LandmarkConfig;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "sample-size";
const DEFAULT_PARTICLES: [usize; 8] = [50, 100, 200, 500, 1000, 2000, 5000, 10_000];
const QUICK_PARTICLES: [usize; 3] = [50, 500, 2000];
const DEFAULT_NOISE: [f64; 2] = [0.01, 0.2];
/// Fig. 5's curves: MCL at 20% noise for these m.
const FIG5_PARTICLES: [usize; 3] = [100, 1000, 10_000];
/// Runs per point by default: the article used 1000, which takes about five times as long as this.
const DEFAULT_RUNS: usize = 200;
const QUICK_RUNS: usize = 6;

#[derive(Clone, Debug, Serialize)]
struct Config {
    scenario: LandmarkConfig,
    filter: FilterParams,
    particles: Vec<usize>,
    noise_levels: Vec<f64>,
    algorithms: Vec<String>,
    seed: u64,
}

fn key(alg: Algorithm, m: usize, noise: f64) -> String {
    format!("{}/{m}/{noise}", alg.name())
}

/// Runs the sample-size experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let particles = args
        .particles
        .clone()
        .unwrap_or_else(|| if args.quick { QUICK_PARTICLES.to_vec() } else { DEFAULT_PARTICLES.to_vec() });
    let noise_levels = args.noise.clone().unwrap_or_else(|| DEFAULT_NOISE.to_vec());
    let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
    let base = LandmarkConfig::default();
    let filter = args.filter_params(&FilterParams::default())?;
    ExperimentArgs::check_filter(&filter, &algorithms)?;
    let dir = args.out_dir(NAME);
    let config = Config {
        scenario: base.clone(),
        filter: filter.clone(),
        particles: particles.clone(),
        noise_levels: noise_levels.clone(),
        algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;
    let mut points: BTreeMap<String, (Algorithm, usize, f64)> = BTreeMap::new();
    for &a in &algorithms {
        for &m in &particles {
            for &p in &noise_levels {
                points.insert(key(a, m, p), (a, m, p));
            }
        }
    }
    let keys: Vec<String> = points.keys().cloned().collect();
    eprintln!(
        "{NAME}: {} points × {runs} runs into {}{}",
        keys.len(),
        dir.display(),
        if runs == DEFAULT_RUNS && !args.quick {
            " (the article used 1000 runs per point; that takes about five times as long: pass --runs 1000)"
        } else {
            ""
        }
    );
    let seed = args.seed;
    let table = runner::execute(&dir, &keys, runs, args.shard, |k, r| {
        let &(alg, m, noise) = points.get(k).ok_or_else(|| anyhow!("unknown point {k}"))?;
        let scenario = LandmarkConfig { noise, ..base.clone() };
        let world = scenario.simulate(&mut seeded_for(seed, point_hash(&format!("world/{noise}")), r))?;
        let params = FilterParams { algorithm: alg, particles: m, ..filter.clone() };
        Ok(scenario.run_filter(&params, &world, seeded_for(seed, point_hash(k), r))?)
    })?;
    if args.shard.is_some() {
        eprintln!("{NAME}: shard done; run again without --shard once every shard has run to write the results");
        return Ok(());
    }
    let curves: BTreeMap<String, Vec<Summary>> =
        keys.iter().map(|k| Ok((k.clone(), per_step(&table, k, runs)?))).collect::<Result<_>>()?;
    let last = |k: &str| curves.get(k).and_then(|c| c.last().copied());

    let mut csv = Csv::new(&["algorithm", "particles", "step", "runs", "mean_error_cm", "ci95_cm", "noise"]);
    for (k, &(alg, m, noise)) in &points {
        for (t, s) in curves[k].iter().enumerate() {
            csv.row(&[
                alg.name().to_string(),
                m.to_string(),
                (t + 1).to_string(),
                s.n.to_string(),
                fmt(s.mean, 2),
                fmt(s.ci95, 2),
                noise.to_string(),
            ]);
        }
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;

    let alg_label =
        |a: Algorithm| if a == Algorithm::Mixture { "Mixture-MCL".to_string() } else { a.name().to_uppercase() };
    let mut series = Vec::new();
    for &a in &algorithms {
        for &p in &noise_levels {
            series.push(Series {
                name: format!("{}, {:.0}% noise", alg_label(a), p * 100.0),
                points: particles
                    .iter()
                    .filter_map(|&m| last(&key(a, m, p)).map(|s| (m as f64, s.mean, s.ci95)))
                    .collect(),
                thick: a == Algorithm::Mixture,
                dashed: p < 0.05,
            });
        }
    }
    let chart = LineChart {
        title: "Error after 100 steps against the number of samples (landmark scenario)".into(),
        x_label: "number of samples m (log scale)".into(),
        y_label: "error after 100 steps [cm]".into(),
        series,
        log_x: true,
        log_y: false,
        marker_x: None,
    };
    chart.save_png(&dir.join(format!("{NAME}.png")), 900, 600)?;
    chart.save_svg(&dir.join(format!("{NAME}.svg")), 900, 600)?;
    let fig5: Vec<Series> = FIG5_PARTICLES
        .iter()
        .filter_map(|&m| {
            let c = curves.get(&key(Algorithm::Mcl, m, 0.2))?;
            Some(Series {
                name: format!("MCL, m = {m}"),
                points: c.iter().enumerate().map(|(t, s)| ((t + 1) as f64, s.mean, s.ci95)).collect(),
                thick: false,
                dashed: false,
            })
        })
        .collect();
    if !fig5.is_empty() {
        LineChart {
            title: "Fig. 5: average error of MCL against the number of steps (20% noise)".into(),
            x_label: "step".into(),
            y_label: "error [cm]".into(),
            series: fig5,
            log_x: false,
            log_y: false,
            marker_x: None,
        }
        .save_png(&dir.join("fig5.png"), 900, 600)?;
    }

    let mut s = String::new();
    let _ = writeln!(s, "# sample-size: error against the number of samples (Figs. 5 and 7b)\n");
    let _ = writeln!(
        s,
        "Landmark scenario of SPEC §4, global localisation, {runs} runs per point; mean error after 100 steps in cm \
         ± 95% confidence half-width. The article (Fig. 5, 1000 runs, 20% noise): MCL's error falls with the \
         number of steps and with m; (Fig. 7b, real robot, real time) the best m lies between 1,000 and 5,000. \
         SPEC §4 expects plain MCL at 1% noise to need m = 10,000 to reach about 30 cm, where Mixture-MCL needs \
         1,000.\n"
    );
    let _ = write!(s, "| m |");
    for &a in &algorithms {
        for &p in &noise_levels {
            let _ = write!(s, " {}, {:.0}% |", alg_label(a), p * 100.0);
        }
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|");
    for _ in 0..algorithms.len() * noise_levels.len() {
        s.push_str("---|");
    }
    let _ = writeln!(s);
    for &m in &particles {
        let _ = write!(s, "| {m} |");
        for &a in &algorithms {
            for &p in &noise_levels {
                match last(&key(a, m, p)) {
                    Some(v) => {
                        let _ = write!(s, " {:.1} ± {:.1} |", v.mean, v.ci95);
                    }
                    None => s.push_str(" – |"),
                }
            }
        }
        let _ = writeln!(s);
    }
    atomic_write(&dir.join("summary.md"), s.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, NAME, &config, seed, runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}
