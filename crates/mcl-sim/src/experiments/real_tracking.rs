//! `real-tracking`: position tracking on real logs from the first reference pose (SPEC §6), MCL and Mixture-MCL at
//! 1000 particles, scored by the absolute trajectory error against the SLAM-corrected poses.
//!
//! - **CSAIL**: the complete raw log `mit-csail.clf` (1988 scans, raw wheel odometry) on the CSAIL map; the replay
//!   starts at the scan of the first of the 406 corrected poses, from that pose; ATE against the 406 corrected
//!   poses mapped into the map by `ALIGNMENT_derived.txt`.
//! - **Intel**: the 910 scans with raw odometry on a map built by `mcl map` (occupancy mapping with known poses) from
//!   the corrected Intel log, whose frame is the reference's; ATE against the 910 corrected poses, and the relations
//!   metric of Kümmerle et al. 2009 on the relations whose two scans are both in the log.
//!
//! Mixture-MCL's learned dual sampler is trained within the experiment and cached under the output folder
//! (`cache/`); the built Intel map is written to `maps/`. Parameters: nav2_amcl's defaults (see
//! [`crate::experiments::real_data::experiment_params`]); each run differs only in the filter's seed.

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, prepare_out_dir, print_summary,
};
use crate::datasets::{data_dir, dataset};
use crate::experiments::real_data::{Prepared, errors_against, experiment_params, journal_get, journal_put};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::summarize;
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::{Algorithm, seeded_for};
use mcl_localizer::dual::RealDual;
use mcl_localizer::evaluate::{EvalSettings, evaluate_trajectory};
use mcl_localizer::localize::{Init, Localizer, RunOptions};
use rand::Rng as _;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "real-tracking";
const DATASETS: [&str; 2] = ["csail", "intel"];
const DEFAULT_RUNS: usize = 10;
const QUICK_RUNS: usize = 2;
const TRAINING_SCANS: usize = 300_000;
const QUICK_TRAINING_SCANS: usize = 20_000;
/// Values recorded per run before the per-reference errors.
const N_METRICS: usize = 9;

#[derive(Clone, Debug, Serialize)]
struct Config {
    datasets: Vec<String>,
    algorithms: Vec<String>,
    particles: Vec<usize>,
    training_scans: usize,
    params: mcl_localizer::params::LocalizationParams,
    data: String,
    quick: bool,
    seed: u64,
}

/// Runs the real-tracking experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
    let algorithms = args.algorithms.clone().unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Mixture]);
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
    let data = data_dir(None);
    let dir = args.out_dir(NAME);
    let config = Config {
        datasets: DATASETS.iter().map(|s| s.to_string()).collect(),
        algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
        particles: particles.clone(),
        training_scans,
        params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
        data: data.display().to_string(),
        quick: args.quick,
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;

    let mut prepared: BTreeMap<&str, Prepared> = BTreeMap::new();
    for name in DATASETS {
        let ds = dataset(name, &data, args.quick)?;
        prepared.insert(name, Prepared::load(&ds, &dir.join("maps"))?);
    }
    // The learned samplers, one per dataset (they depend on the sensor, not on the algorithm or particle count).
    let mut duals: BTreeMap<&str, RealDual> = BTreeMap::new();
    let mut training_notes = String::new();
    if algorithms.iter().any(|a| a.default_dual_approach().is_some() || *a == Algorithm::SensorResetting) {
        for (name, p) in &prepared {
            let params = experiment_params(Algorithm::Mixture, particles[0], training_scans);
            eprintln!(
                "{NAME}: learned dual sampler for {name} ({training_scans} synthetic scans, cached in {}/cache)",
                dir.display()
            );
            let (dual, training, report) = p.dual(&params, &dir.join("cache"))?;
            let _ = writeln!(
                training_notes,
                "- `{name}`: {:?} sampler, {:?} features on {} beams, {} synthetic scans ({}), {:.1} MB",
                training.sampler,
                training.features,
                training.beams,
                training.scans,
                if report.from_cache {
                    "read from the cache".to_string()
                } else {
                    format!("simulated in {:.0} s, built in {:.0} s", report.simulate_s, report.build_s)
                },
                report.memory_bytes as f64 / 1e6
            );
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
            odometry_errors: None,
        };
        let out = localizer.run(&p.log, duals.get(name), &options, &mut ())?;
        let reference = p.reference.as_ref().ok_or_else(|| anyhow!("{name}: no reference"))?;
        let report = evaluate_trajectory(&out.trajectory, reference, p.relations.as_deref(), &EvalSettings::default())
            .map_err(|e| anyhow!("{name}: {e}"))?;
        let e = &report.evaluation;
        let (rel_t, rel_r, rel_n) = match &report.relations {
            Some(rel) => (rel.translation.mean, rel.rotation_deg.mean, rel.n_used as f64),
            None => (f64::NAN, f64::NAN, 0.0),
        };
        let mut values = vec![
            e.ate.position.rmse,
            e.ate.position.max,
            e.ate.heading_deg.rmse,
            journal_put(report.within(0.25).unwrap_or(f64::NAN)),
            journal_put(report.within(2.0).unwrap_or(f64::NAN)),
            journal_put(rel_t),
            journal_put(rel_r),
            rel_n,
            1e3 * out.filter_seconds / out.n_updates.max(1) as f64,
        ];
        debug_assert_eq!(values.len(), N_METRICS);
        // The per-reference errors of the run, for the figure.
        values.extend(errors_against(&out, reference, 0.05).into_iter().flat_map(|(t, e)| [t - t0, e]));
        Ok(values)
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
    let mut rows: BTreeMap<String, [f64; 5]> = BTreeMap::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| dataset | algorithm | particles | runs | ATE RMSE [m] | ATE max [m] | rotation RMSE [°] | time within 0.25 m | relations (translation, rotation) | ms per update |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    // Rows in dataset, algorithm, particle-count order (the keys sort particle counts as text).
    let mut ordered: Vec<(&String, &(&str, Algorithm, usize))> = points.iter().collect();
    ordered.sort_by_key(|(_, (name, alg, m))| (*name, alg.name(), *m));
    for (key, &(name, alg, m)) in ordered {
        let all = runner::runs_of(&table, key, runs)?;
        let col = |i: usize| all.iter().map(|v| journal_get(v[i])).collect::<Vec<f64>>();
        let rmse = summarize(&col(0));
        let max = col(1).into_iter().fold(f64::NEG_INFINITY, f64::max);
        let rot = summarize(&col(2)).mean;
        let within = summarize(&col(3)).mean;
        let within2 = summarize(&col(4)).mean;
        let rel_t = summarize(&col(5)).mean;
        let rel_r = summarize(&col(6)).mean;
        let rel_n = col(7).first().copied().unwrap_or(0.0);
        let ms = summarize(&col(8)).mean;
        csv.row(&[
            name.to_string(),
            alg.name().to_string(),
            m.to_string(),
            runs.to_string(),
            fmt(rmse.mean, 4),
            fmt(rmse.ci95, 4),
            fmt(max, 4),
            fmt(rot, 3),
            fmt(100.0 * within, 2),
            fmt(100.0 * within2, 2),
            format!("{rel_n:.0}"),
            fmt(rel_t, 4),
            fmt(rel_r, 3),
            fmt(ms, 3),
        ]);
        rows.insert(key.clone(), [rmse.mean, max, rot, within, rel_t]);
        let rel = if rel_n > 0.0 { format!("{rel_n:.0} used: {rel_t:.3} m, {rel_r:.2}°") } else { "–".into() };
        let _ = writeln!(
            md,
            "| {name} | {} | {m} | {runs} | {:.3} ± {:.3} | {max:.3} | {rot:.2} | {:.1}% | {rel} | {ms:.2} |",
            alg.name(),
            rmse.mean,
            rmse.ci95,
            100.0 * within
        );
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;

    // Figures: the position error of the first run of each point against time, one chart per dataset.
    for name in DATASETS {
        let series: Vec<Series> = points
            .iter()
            .filter(|(_, (n, _, _))| *n == name)
            .filter_map(|(key, &(_, alg, m))| {
                let v = table.get(key)?.get(&0)?;
                let pts = v[N_METRICS..].chunks_exact(2).map(|c| (c[0], c[1], 0.0)).collect();
                Some(Series {
                    name: format!("{}, m = {m}", label(alg)),
                    points: pts,
                    thick: alg == Algorithm::Mixture,
                    dashed: false,
                })
            })
            .collect();
        let chart = LineChart {
            title: format!("Tracking on {} (run 0): position error against time", name.to_uppercase()),
            x_label: "time since the first reference pose [s]".into(),
            y_label: "position error [m]".into(),
            series,
            log_x: false,
            log_y: false,
            marker_x: None,
        };
        let stem = if name == DATASETS[0] { NAME.to_string() } else { format!("{NAME}-{name}") };
        chart.save_png(&dir.join(format!("{stem}.png")), 900, 600)?;
        chart.save_svg(&dir.join(format!("{stem}.svg")), 900, 600)?;
    }

    let mut checks = Vec::new();
    for (name, target) in [("csail", 0.15), ("intel", 0.20)] {
        for alg in [Algorithm::Mcl, Algorithm::Mixture] {
            if let Some(v) = rows.get(&format!("{name}/{}/1000", alg.name())) {
                checks.push(Check {
                    what: format!("{name}: ATE RMSE of {} at 1000 particles ≤ {target} m", alg.name()),
                    holds: v[0] <= target,
                    detail: format!("{:.3} m, mean over {runs} runs", v[0]),
                });
            }
        }
    }
    let mut s = String::new();
    let _ = writeln!(s, "# real-tracking: position tracking on real logs from the first reference pose\n");
    let _ = writeln!(
        s,
        "{}Each run starts at the first reference pose (a Gaussian of 0.5 m and 15° around it) and replays the log \
         with raw odometry; the error of each reference pose is the distance to the estimate (heaviest cluster's \
         mean) at the same scan. Parameters: nav2_amcl's defaults (likelihood field, z_hit = z_rand = 0.5, \
         σ_hit = 0.2 m, 60 beams, alpha1…4 = 0.2, updates after 0.25 m or 0.2 rad); {runs} runs per point differing \
         in the filter's seed. ATE RMSE is the mean over runs ± its 95% confidence half-width, ATE max the largest \
         error of any run.\n",
        if args.quick {
            "**Quick mode** (fixtures: the first 200 CSAIL scans, the first 300 Intel scans and a map of them): the figures below are not the experiment's. "
        } else {
            ""
        }
    );
    s.push_str(&md);
    let _ = writeln!(s, "\n## Acceptance targets\n\n{}", checks_markdown(&checks));
    if !training_notes.is_empty() {
        let _ = writeln!(s, "## Learned dual samplers\n\n{training_notes}");
    }
    for (name, p) in &prepared {
        if let Some(m) = &p.mapping {
            let _ = writeln!(
                s,
                "Map of `{name}` built from the corrected log: {} × {} cells at 0.05 m, {} occupied, {} free; {:.1}% of \
                 the corrected scans' end points on or next to an occupied cell (written to `maps/{name}-built.yaml`).\n",
                m.width,
                m.height,
                m.occupied,
                m.free,
                100.0 * m.endpoint_hit_fraction
            );
        }
    }
    atomic_write(&dir.join("summary.md"), s.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, NAME, config, args.seed, runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}

/// The label of an algorithm in figures.
pub(crate) fn label(a: Algorithm) -> String {
    match a {
        Algorithm::Mixture => "Mixture-MCL".into(),
        Algorithm::Mcl => "MCL".into(),
        Algorithm::McLRandom => "MCL + random samples".into(),
        Algorithm::Augmented => "Augmented MCL".into(),
        Algorithm::SensorResetting => "Sensor resetting".into(),
        other => other.name().to_string(),
    }
}
