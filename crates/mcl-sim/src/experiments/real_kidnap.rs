//! `real-kidnap`: the analogue of the article's Fig. 18 on real logs. Odometry errors are injected with probability
//! 0.01 per metre travelled (each a jump of 1–3 m in a random direction and up to ±180° of rotation, after which the
//! odometry is consistent again), so the filter's belief is carried away from the robot; the score is the
//! percentage of time the estimate is more than 2 m from the reference, for MCL, MCL with 5% random samples (the
//! article's baseline) and Mixture-MCL, on CSAIL and Intel (the datasets and maps of `real-tracking`).
//!
//! Every algorithm sees the same injected errors in run r (their stream is seeded by the dataset and the run, not
//! the algorithm). Runs start at the first reference pose, as in `real-tracking`.

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, prepare_out_dir, print_summary,
};
use super::real_tracking::label;
use crate::datasets::{data_dir, dataset};
use crate::experiments::real_data::{Prepared, errors_against, experiment_params};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::summarize;
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::{Algorithm, seeded_for};
use mcl_localizer::dual::RealDual;
use mcl_localizer::localize::{Init, Localizer, OdometryErrors, RunOptions};
use mcl_logs::fraction_of_time_within;
use rand::Rng as _;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "real-kidnap";
const DATASETS: [&str; 2] = ["csail", "intel"];
const DEFAULT_RUNS: usize = 20;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;
/// The article's Fig. 18: Mixture-MCL reduces the error rate by 70% against MCL and by 32% against MCL with random
/// samples.
const ARTICLE_REDUCTION_VS_MCL: f64 = 0.70;
const ARTICLE_REDUCTION_VS_RANDOM: f64 = 0.32;

#[derive(Clone, Debug, Serialize)]
struct Config {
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

/// Runs the real-kidnap experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
    let algorithms =
        args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::McLRandom, Algorithm::Mixture]);
    if args.noise.is_some() {
        bail!("{NAME} has no noise levels (real data)");
    }
    if !args.filter_overrides.is_empty() {
        bail!(
            "{NAME} runs nav2_amcl's default parameters; --filter is not supported here (run `mcl localize --params` \
             for other parameters)"
        );
    }
    let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
    let errors = OdometryErrors::default();
    let data = data_dir(None);
    let dir = args.out_dir(NAME);
    let config = Config {
        datasets: DATASETS.iter().map(|s| s.to_string()).collect(),
        algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
        particles: particles.clone(),
        training_scans,
        params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
        odometry_errors: errors,
        data: data.display().to_string(),
        quick: args.quick,
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;
    let mut prepared: BTreeMap<&str, Prepared> = BTreeMap::new();
    for name in DATASETS {
        prepared.insert(name, Prepared::load(&dataset(name, &data, args.quick)?, &dir.join("maps"))?);
    }
    let mut duals: BTreeMap<&str, RealDual> = BTreeMap::new();
    if algorithms.iter().any(|a| a.default_dual_approach().is_some() || *a == Algorithm::SensorResetting) {
        for (name, p) in &prepared {
            let params = experiment_params(Algorithm::Mixture, particles[0], training_scans);
            eprintln!("{NAME}: learned dual sampler for {name} (cached in {}/cache)", dir.display());
            let (dual, _, _) = p.dual(&params, &dir.join("cache"))?;
            duals.insert(name, dual);
        }
    }
    let mut points: BTreeMap<String, (&str, Algorithm, usize)> = BTreeMap::new();
    for name in DATASETS {
        for &a in &algorithms {
            for &m in &particles {
                points.insert(format!("{name}/{}/{m}", a.name()), (name, a, m));
            }
        }
    }
    let keys: Vec<String> = points.keys().cloned().collect();
    eprintln!("{NAME}: {} points × {runs} runs into {}", keys.len(), dir.display());
    let seed = args.seed;
    // Values per run: % of time more than 2 m off, injected errors, ATE RMSE.
    let table = runner::execute(&dir, &keys, runs, args.shard, |key, r| {
        let &(name, alg, m) = points.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
        let p = &prepared[name];
        let params = experiment_params(alg, m, training_scans);
        let localizer = Localizer::new(&params, &p.map, p.max_range).map_err(|e| anyhow!("{e}"))?;
        let (t0, start) = p.first_reference().ok_or_else(|| anyhow!("{name}: no reference pose within the log"))?;
        let options = RunOptions {
            init: Init::Known(start),
            seed: seeded_for(seed, point_hash(key), r).next_u64(),
            start_time: Some(t0 - 1e-6),
            odometry_errors: Some(OdometryErrors {
                seed: seeded_for(seed, point_hash(&format!("errors/{name}")), r).next_u64(),
                ..errors
            }),
        };
        let out = localizer.run(&p.log, duals.get(name), &options, &mut ())?;
        let reference = p.reference.as_ref().ok_or_else(|| anyhow!("{name}: no reference"))?;
        let e = errors_against(&out, reference, 0.05);
        let (ts, es): (Vec<f64>, Vec<f64>) = e.iter().copied().unzip();
        let within = fraction_of_time_within(&ts, &es, 2.0).map_err(|e| anyhow!("{name}: {e}"))?;
        let rmse = (es.iter().map(|x| x * x).sum::<f64>() / es.len().max(1) as f64).sqrt();
        Ok(vec![100.0 * (1.0 - within), out.injected.len() as f64, rmse])
    })?;
    if args.shard.is_some() {
        eprintln!("{NAME}: shard done; run again without --shard once every shard has run to write the results");
        return Ok(());
    }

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
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| dataset | algorithm | particles | runs | time > 2 m off [%] | injected errors per run | ATE RMSE [m] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let mut pct: BTreeMap<String, f64> = BTreeMap::new();
    let mut series: BTreeMap<String, Vec<(f64, f64, f64)>> = BTreeMap::new();
    // Rows in dataset, algorithm, particle-count order (the keys sort particle counts as text).
    let mut ordered: Vec<(&String, &(&str, Algorithm, usize))> = points.iter().collect();
    ordered.sort_by_key(|(_, (name, alg, m))| (*name, alg.name(), *m));
    for (key, &(name, alg, m)) in ordered {
        let all = runner::runs_of(&table, key, runs)?;
        let over = summarize(&all.iter().map(|v| v[0]).collect::<Vec<_>>());
        let inj = summarize(&all.iter().map(|v| v[1]).collect::<Vec<_>>()).mean;
        let ate = summarize(&all.iter().map(|v| v[2]).collect::<Vec<_>>()).mean;
        csv.row(&[
            name.to_string(),
            alg.name().to_string(),
            m.to_string(),
            runs.to_string(),
            fmt(over.mean, 2),
            fmt(over.ci95, 2),
            fmt(inj, 2),
            fmt(ate, 3),
        ]);
        let _ = writeln!(
            md,
            "| {name} | {} | {m} | {runs} | {:.1} ± {:.1} | {inj:.1} | {ate:.2} |",
            alg.name(),
            over.mean,
            over.ci95
        );
        pct.insert(key.clone(), over.mean);
        series.entry(format!("{name}, {}", label(alg))).or_default().push((m as f64, over.mean, over.ci95));
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;
    let chart = LineChart {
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
        log_x: particles.len() > 2,
        log_y: false,
        marker_x: None,
    };
    chart.save_png(&dir.join(format!("{NAME}.png")), 900, 600)?;
    chart.save_svg(&dir.join(format!("{NAME}.svg")), 900, 600)?;

    let mut checks = Vec::new();
    let mut comparison = String::new();
    for name in DATASETS {
        for &m in &particles {
            let get = |a: Algorithm| pct.get(&format!("{name}/{}/{m}", a.name())).copied();
            if let (Some(mcl), Some(rnd), Some(mix)) =
                (get(Algorithm::Mcl), get(Algorithm::McLRandom), get(Algorithm::Mixture))
            {
                let red = |base: f64| {
                    if base > 0.0 {
                        format!("{:.0}%", 100.0 * (1.0 - mix / base))
                    } else {
                        "– (no error to reduce)".into()
                    }
                };
                let _ = writeln!(
                    comparison,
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
    }
    let mut s = String::new();
    let _ = writeln!(s, "# real-kidnap: recovery from injected odometry errors (the analogue of Fig. 18)\n");
    let _ = writeln!(
        s,
        "{}Odometry errors with probability {} per metre travelled, each a jump of {}–{} m and up to ±{:.0}°; the \
         score is the percentage of the reference's time during which the estimate is more than 2 m from it (mean \
         over {runs} runs ± 95% confidence half-width). The article's Fig. 18 (Minerva in the Smithsonian): \
         Mixture-MCL reduces the error rate by {:.0}% against MCL and by {:.0}% against MCL with 5% random \
         samples.\n",
        if args.quick { "**Quick mode** (fixtures): not the experiment's figures. " } else { "" },
        errors.rate_per_m,
        errors.translation_m.0,
        errors.translation_m.1,
        errors.max_rotation.to_degrees(),
        100.0 * ARTICLE_REDUCTION_VS_MCL,
        100.0 * ARTICLE_REDUCTION_VS_RANDOM
    );
    s.push_str(&md);
    if !comparison.is_empty() {
        let _ = writeln!(s, "\n## Beside the article's Fig. 18\n");
        let _ = writeln!(
            s,
            "| dataset | particles | MCL | MCL + random | Mixture-MCL | reduction vs MCL | reduction vs MCL + random |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        s.push_str(&comparison);
    }
    let _ = writeln!(s, "\n## Checks\n\n{}", checks_markdown(&checks));
    atomic_write(&dir.join("summary.md"), s.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, NAME, config, args.seed, runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}
