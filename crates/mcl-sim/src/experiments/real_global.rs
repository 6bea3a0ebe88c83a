//! `real-global`: global localisation on real logs, from particles uniform over the map's free space (SPEC §6).
//!
//! - **CSAIL**: the raw log from the time of the first reference pose; a run succeeds when the estimate comes within
//!   0.5 m of the reference and stays there until the end; its time to converge is when that began.
//! - **Wean Hall 1–4** (`cmu_wean_hall`, map `wean.dat.gz`): no reference. A run succeeds when, over the last 10
//!   scans, on average at least 80% of the beams with a return end within 20 cm of an occupied cell at the
//!   estimated pose; its time to converge is the time of the last correction of the estimate by more than 0.5 m
//!   beyond what odometry explains (when the filter committed to the pose it ends at).
//!
//! The median time to converge is over the successful runs. Mixture-MCL's learned dual sampler is trained per map
//! and cached under the output folder. Parameters: nav2_amcl's defaults (see
//! [`crate::experiments::real_data::experiment_params`]).

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, prepare_out_dir, print_summary,
};
use super::real_tracking::label;
use crate::datasets::{data_dir, dataset};
use crate::experiments::real_data::{
    Prepared, errors_against, experiment_params, journal_get, journal_put, last_jump, median, settles_at,
};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::{Algorithm, seeded_for};
use mcl_localizer::dual::RealDual;
use mcl_localizer::localize::{Init, Localizer, RunOptions};
use rand::Rng as _;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "real-global";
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

#[derive(Clone, Debug, Serialize)]
struct Config {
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

/// Runs the real-global experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let particles = args.particles.clone().unwrap_or_else(|| vec![1000]);
    let algorithms = args
        .algorithms
        .clone()
        .unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::McLRandom, Algorithm::Augmented, Algorithm::Mixture]);
    if args.noise.is_some() {
        bail!("{NAME} has no noise levels (real data)");
    }
    if !args.filter_overrides.is_empty() {
        bail!(
            "{NAME} runs nav2_amcl's default parameters; --filter is not supported here (run `mcl localize --params` \
             for other parameters)"
        );
    }
    let names: Vec<&str> = if args.quick { QUICK_DATASETS.to_vec() } else { DATASETS.to_vec() };
    let training_scans = if args.quick { QUICK_TRAINING_SCANS } else { TRAINING_SCANS };
    let data = data_dir(None);
    let dir = args.out_dir(NAME);
    let config = Config {
        datasets: names.iter().map(|s| s.to_string()).collect(),
        algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
        particles: particles.clone(),
        training_scans,
        params: experiment_params(Algorithm::Mcl, particles[0], training_scans),
        success_radius_m: SUCCESS_RADIUS,
        fit_success: FIT_SUCCESS,
        fit_tolerance_m: FIT_TOLERANCE,
        data: data.display().to_string(),
        quick: args.quick,
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;
    let mut prepared: BTreeMap<&str, Prepared> = BTreeMap::new();
    for &name in &names {
        prepared.insert(name, Prepared::load(&dataset(name, &data, args.quick)?, &dir.join("maps"))?);
    }
    // One sampler per map: the four Wean logs share theirs when their lasers agree (the cache key includes the
    // laser's mounting).
    let mut duals: BTreeMap<&str, RealDual> = BTreeMap::new();
    if algorithms.iter().any(|a| a.default_dual_approach().is_some() || *a == Algorithm::SensorResetting) {
        for (name, p) in &prepared {
            let params = experiment_params(Algorithm::Mixture, particles[0], training_scans);
            eprintln!("{NAME}: learned dual sampler for {name} (cached in {}/cache)", dir.display());
            let cache = dir.join("cache");
            let (dual, _, _) = p.dual(&params, &cache)?;
            duals.insert(name, dual);
        }
    }

    let mut points: BTreeMap<String, (&str, Algorithm, usize)> = BTreeMap::new();
    for &name in &names {
        for &a in &algorithms {
            for &m in &particles {
                points.insert(format!("{name}/{}/{m}", a.name()), (name, a, m));
            }
        }
    }
    let keys: Vec<String> = points.keys().cloned().collect();
    eprintln!("{NAME}: {} points × {runs} runs into {}", keys.len(), dir.display());
    let seed = args.seed;
    // Values per run: success (0/1), time to converge (s, NaN when not), final error (m, NaN without reference),
    // final scan fit, updates, ms per update.
    let table = runner::execute(&dir, &keys, runs, args.shard, |key, r| {
        let &(name, alg, m) = points.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
        let p = &prepared[name];
        let params = experiment_params(alg, m, training_scans);
        let localizer = Localizer::new(&params, &p.map, p.max_range).map_err(|e| anyhow!("{e}"))?;
        let start = match p.first_reference() {
            Some((t, _)) => t - 1e-6,
            None => p.log.scan_time_span().map(|s| s.0).unwrap_or(0.0),
        };
        let options = RunOptions {
            init: Init::Uniform,
            seed: seeded_for(seed, point_hash(key), r).next_u64(),
            start_time: Some(start),
            odometry_errors: None,
        };
        let out = localizer.run(&p.log, duals.get(name), &options, &mut ())?;
        let fit = p.final_fit(&out.trajectory, FIT_SCANS, FIT_TOLERANCE).unwrap_or(f64::NAN);
        let (success, converge, final_error) = match &p.reference {
            Some(reference) => {
                let errors = errors_against(&out, reference, 0.05);
                let at = settles_at(&errors, SUCCESS_RADIUS);
                (at.is_some(), at.map_or(f64::NAN, |t| t - start), errors.last().map_or(f64::NAN, |e| e.1))
            }
            None => {
                let ok = fit >= FIT_SUCCESS;
                let at = last_jump(&out.trajectory, &p.log, JUMP_THRESHOLD);
                (ok, if ok { at.map_or(f64::NAN, |t| t - start) } else { f64::NAN }, f64::NAN)
            }
        };
        Ok(vec![
            f64::from(u8::from(success)),
            journal_put(converge),
            journal_put(final_error),
            journal_put(fit),
            out.n_updates as f64,
            1e3 * out.filter_seconds / out.n_updates.max(1) as f64,
        ])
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
        "successes",
        "median_converge_s",
        "success_rate",
        "mean_final_fit",
        "mean_final_error_m",
        "update_ms",
    ]);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| dataset | algorithm | particles | successes | median time to converge [s] | mean final scan fit | ms per update |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let mut summary: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    // Convergence times of the successful runs, by figure (CSAIL, or the Wean logs pooled) and series.
    let mut times_by: BTreeMap<(bool, String), (Vec<f64>, usize, bool)> = BTreeMap::new();
    // Rows in dataset, algorithm, particle-count order (the keys sort particle counts as text).
    let mut ordered: Vec<(&String, &(&str, Algorithm, usize))> = points.iter().collect();
    ordered.sort_by_key(|(_, (name, alg, m))| (*name, alg.name(), *m));
    for (key, &(name, alg, m)) in ordered {
        let all = runner::runs_of(&table, key, runs)?;
        let successes = all.iter().filter(|v| v[0] > 0.5).count();
        let times: Vec<f64> = all.iter().filter(|v| v[0] > 0.5).map(|v| journal_get(v[1])).collect();
        let med = median(&times);
        let mean = |i: usize| {
            let v: Vec<f64> = all.iter().map(|v| journal_get(v[i])).filter(|x| x.is_finite()).collect();
            if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
        };
        let (fit, err, ms) = (mean(3), mean(2), mean(5));
        csv.row(&[
            name.to_string(),
            alg.name().to_string(),
            m.to_string(),
            runs.to_string(),
            successes.to_string(),
            fmt(med, 2),
            fmt(successes as f64 / runs as f64, 3),
            fmt(fit, 3),
            fmt(err, 3),
            fmt(ms, 3),
        ]);
        let _ = writeln!(
            md,
            "| {name} | {} | {m} | {successes} of {runs} | {} | {:.3} | {ms:.2} |",
            alg.name(),
            fmt(med, 1),
            fit
        );
        summary.insert(key.clone(), (successes, med, fit));
        let entry = times_by.entry((name.starts_with("wean"), format!("{}, m = {m}", label(alg)))).or_insert((
            Vec::new(),
            0,
            alg == Algorithm::Mixture,
        ));
        entry.0.extend(times.iter().copied().filter(|t| t.is_finite()));
        entry.1 += runs;
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;
    // Figures: the share of runs converged by each time (a step curve), CSAIL in NAME.png, the Wean logs pooled in
    // NAME-wean.png.
    for wean in [false, true] {
        let series: Vec<Series> = times_by
            .iter()
            .filter(|((w, _), _)| *w == wean)
            .map(|((_, name), (times, total, thick))| {
                let mut sorted = times.clone();
                sorted.sort_by(f64::total_cmp);
                let mut pts = vec![(0.0, 0.0, 0.0)];
                for (i, t) in sorted.iter().enumerate() {
                    pts.push((*t, 100.0 * i as f64 / *total as f64, 0.0));
                    pts.push((*t, 100.0 * (i + 1) as f64 / *total as f64, 0.0));
                }
                Series { name: name.clone(), points: pts, thick: *thick, dashed: false }
            })
            .collect();
        if series.is_empty() {
            continue;
        }
        let (title, stem) = if wean {
            ("Global localisation, Wean Hall logs 1–4 pooled: runs converged against time", format!("{NAME}-wean"))
        } else {
            ("Global localisation on CSAIL: runs converged against time", NAME.to_string())
        };
        let chart = LineChart {
            title: title.into(),
            x_label: "time since the start [s]".into(),
            y_label: "runs converged (and successful) [%]".into(),
            series,
            log_x: false,
            log_y: false,
            marker_x: None,
        };
        chart.save_png(&dir.join(format!("{stem}.png")), 900, 600)?;
        chart.save_svg(&dir.join(format!("{stem}.svg")), 900, 600)?;
    }

    let mut checks = Vec::new();
    if let Some(&(n, _, _)) = summary.get("csail/mixture/1000") {
        let need = (runs * 18).div_ceil(20);
        checks.push(Check {
            what: format!("csail: Mixture-MCL localised in ≥ {need} of {runs} seeds (18 of 20)"),
            holds: n >= need,
            detail: format!("{n} of {runs}"),
        });
    }
    for w in names.iter().filter(|n| n.starts_with("wean")) {
        for alg in &algorithms {
            if let Some(&(n, _, fit)) = summary.get(&format!("{w}/{}/{}", alg.name(), particles[0])) {
                checks.push(Check {
                    what: format!(
                        "{w}, {}: in most runs converges to a pose where ≥ 80% of beams end within 20 cm of an obstacle",
                        alg.name()
                    ),
                    holds: 2 * n > runs,
                    detail: format!("{n} of {runs} runs; mean final fit {:.1}%", 100.0 * fit),
                });
            }
        }
    }
    let mut s = String::new();
    let _ = writeln!(s, "# real-global: global localisation on real logs\n");
    let _ = writeln!(
        s,
        "{}Particles start uniform over the map's free space × headings. CSAIL: success = within {SUCCESS_RADIUS} m \
         of the reference from some time to the end (the replay starts at the first reference pose's time). Wean: \
         success = at least {:.0}% of the returns of the last {FIT_SCANS} scans end within {:.0} cm of an occupied \
         cell at the estimate; time to converge = the time of the last correction of the estimate by more than \
         {JUMP_THRESHOLD} m beyond what odometry explains (when the filter committed to the pose it ends at). Medians are over the successful runs. {runs} runs per point (seeds).\n",
        if args.quick {
            "**Quick mode** (fixtures: 200 CSAIL scans, 96 Wean scans): not the experiment's figures. "
        } else {
            ""
        },
        100.0 * FIT_SUCCESS,
        100.0 * FIT_TOLERANCE
    );
    s.push_str(&md);
    let _ = writeln!(s, "\n## Acceptance targets\n\n{}", checks_markdown(&checks));
    atomic_write(&dir.join("summary.md"), s.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, NAME, config, args.seed, runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}
