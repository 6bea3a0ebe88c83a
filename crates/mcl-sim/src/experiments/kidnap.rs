//! `kidnap`: the article's Fig. 16 — localisation error against time when the robot, well localised, is teleported
//! to a random pose (a uniformly random point of its circle) after step 100 of 200, for MCL, MCL with uniform random
//! samples, Mixture-MCL, Augmented MCL and Sensor Resetting Localization, in the landmark scenario.
//!
//! The article optimised the ratio of random samples beforehand; here the fraction of `mcl-random` and the threshold
//! of `sensor-resetting` are tuned on separate seeds (a quarter as many runs, at least 20), choosing the value with
//! the smallest mean error after the kidnapping, and the chosen values are reported; so is `recovery_alpha_fast` of
//! Augmented MCL, with `recovery_alpha_slow` at 0.001 (Probabilistic Robotics' example value).

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, per_step, prepare_out_dir,
    print_summary,
};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::Summary;
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_scenarios::landmark::LandmarkConfig;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "kidnap";
const STEPS: usize = 200;
const KIDNAP_AFTER: usize = 100;
const DEFAULT_NOISE: f64 = 0.2;
const DEFAULT_RUNS: usize = 1000;
const QUICK_RUNS: usize = 8;
const RANDOM_FRACTIONS: [f64; 6] = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2];
/// Candidate thresholds of sensor resetting: ln of the mean likelihood below which samples are replaced (the
/// bearing camera's likelihoods of a reading range from about e⁻⁸ when lost to e¹ when localised).
const RESET_LOG_THRESHOLDS: [f64; 7] = [-8.0, -6.0, -4.0, -3.0, -2.0, -1.0, 0.0];
/// Candidate α_fast of Augmented MCL (α_slow stays at 0.001).
const AUGMENTED_ALPHA_FAST: [f64; 4] = [0.01, 0.03, 0.1, 0.3];

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
struct Config {
    scenario: serde_json::Value,
    filter: FilterParams,
    algorithms: Vec<String>,
    particles: usize,
    random_fractions: Vec<f64>,
    reset_log_thresholds: Vec<f64>,
    augmented_alpha_fast: Vec<f64>,
    tuning_runs: usize,
    seed: u64,
}

/// A filter variant: the algorithm and its tuned parameter.
#[derive(Clone, Copy, Debug)]
struct Variant {
    algorithm: Algorithm,
    parameter: Option<f64>,
}

impl Variant {
    fn key(&self, prefix: &str, m: usize) -> String {
        match self.parameter {
            Some(v) => format!("{prefix}{}/{m}/{v}", self.algorithm.name()),
            None => format!("{prefix}{}/{m}", self.algorithm.name()),
        }
    }

    fn params(&self, base: &FilterParams, m: usize) -> FilterParams {
        let mut p = FilterParams { algorithm: self.algorithm, particles: m, ..base.clone() };
        match (self.algorithm, self.parameter) {
            (Algorithm::McLRandom, Some(f)) => p.random_fraction = f,
            (Algorithm::SensorResetting, Some(t)) => p.sensor_reset_log_threshold = t,
            (Algorithm::Augmented, Some(a)) => {
                p.recovery_alpha_slow = 0.001;
                p.recovery_alpha_fast = a;
            }
            _ => {}
        }
        p
    }
}

/// Runs the kidnap experiment in the landmark scenario.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    let noise = match args.noise.as_deref() {
        None => DEFAULT_NOISE,
        Some([p]) => *p,
        Some(_) => bail!("kidnap takes one noise level (--noise P)"),
    };
    let scenario = LandmarkConfig { noise, steps: STEPS, kidnap_after: Some(KIDNAP_AFTER), ..Default::default() };
    let setup = KidnapSetup {
        name: NAME,
        heading: "the kidnapped robot problem",
        title: format!("Kidnapped robot after step {KIDNAP_AFTER} (landmark scenario, {:.0}% noise)", noise * 100.0),
        description: format!(
            "Landmark scenario of SPEC §4 at {:.0}% noise; after step {KIDNAP_AFTER} the robot is teleported to a \
             uniformly random point of its circle. The article (§6.1, 1000 runs): plain MCL fails entirely to \
             recover, MCL with random samples recovers but inefficiently, and Mixture-MCL recovers fastest.",
            noise * 100.0
        ),
        steps: STEPS,
        kidnap_after: KIDNAP_AFTER,
        default_runs: DEFAULT_RUNS,
        quick_runs: QUICK_RUNS,
        default_tuning_runs: None,
        scenario: serde_json::to_value(&scenario)?,
        reset_log_thresholds: RESET_LOG_THRESHOLDS.to_vec(),
        seconds_per_step: None,
    };
    run_kidnap(args, &setup, |params, key, r, master| {
        let world = scenario.simulate(&mut seeded_for(master, point_hash("world"), r))?;
        Ok(scenario.run_filter(params, &world, seeded_for(master, point_hash(key), r))?)
    })
}

/// What distinguishes one kidnap experiment from another.
pub struct KidnapSetup {
    /// Experiment name (output folder, file names).
    pub name: &'static str,
    /// Title of the figure.
    pub title: String,
    /// What the experiment is about, after its name in the summary's heading.
    pub heading: &'static str,
    /// First paragraph of the summary.
    pub description: String,
    /// Steps per run.
    pub steps: usize,
    /// The robot is kidnapped after this step.
    pub kidnap_after: usize,
    /// Runs per algorithm by default.
    pub default_runs: usize,
    /// Runs per algorithm with `--quick`.
    pub quick_runs: usize,
    /// Tuning runs per candidate by default (`None`: a quarter of the runs, at least 20).
    pub default_tuning_runs: Option<usize>,
    /// The scenario's configuration, for the manifest and the resume guard.
    pub scenario: serde_json::Value,
    /// Candidate thresholds (ln of the mean likelihood) of sensor resetting, on this sensor's scale.
    pub reset_log_thresholds: Vec<f64>,
    /// Seconds per step: adds a `time_s` column and puts time on the figure's axis.
    pub seconds_per_step: Option<f64>,
}

/// The kidnap experiment for any scenario: `run(params, point_key, run_index, master_seed)` simulates run
/// `run_index` of the world seeded by `master_seed` and returns the error in cm after each step.
pub fn run_kidnap<F>(args: &ExperimentArgs, setup: &KidnapSetup, run_filter: F) -> Result<()>
where
    F: Fn(&FilterParams, &str, u64, u64) -> Result<Vec<f64>> + Sync,
{
    let name = setup.name;
    let (steps, kidnap_after) = (setup.steps, setup.kidnap_after);
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let runs = args.runs.unwrap_or(if args.quick { setup.quick_runs } else { setup.default_runs });
    let tuning_runs =
        if args.quick { (runs / 4).max(4) } else { setup.default_tuning_runs.unwrap_or((runs / 4).max(20)) };
    let m = match args.particles.as_deref() {
        None => 1000,
        Some([m]) => *m,
        Some(_) => bail!("{name} takes one particle count (--particles M)"),
    };
    let algorithms = args.algorithms.clone().unwrap_or_else(|| {
        vec![Algorithm::Mcl, Algorithm::McLRandom, Algorithm::Mixture, Algorithm::Augmented, Algorithm::SensorResetting]
    });
    let filter = args.filter_params(&FilterParams::default())?;
    ExperimentArgs::check_filter(&filter, &algorithms)?;
    let (fractions, thresholds, alphas) = if args.quick {
        let t = &setup.reset_log_thresholds;
        (vec![0.01, 0.05], vec![t[t.len() / 3], t[2 * t.len() / 3]], vec![0.03, 0.3])
    } else {
        (RANDOM_FRACTIONS.to_vec(), setup.reset_log_thresholds.clone(), AUGMENTED_ALPHA_FAST.to_vec())
    };
    let dir = args.out_dir(name);
    let config = Config {
        scenario: setup.scenario.clone(),
        filter: filter.clone(),
        algorithms: algorithms.iter().map(|a| a.name().to_string()).collect(),
        particles: m,
        random_fractions: fractions.clone(),
        reset_log_thresholds: thresholds.clone(),
        augmented_alpha_fast: alphas.clone(),
        tuning_runs,
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;
    let seed = args.seed;
    // Tuning runs use another master seed, so they share no world with the evaluation runs.
    let tuning_seed = seed ^ 0x7475_6e65_7475_6e65;
    let run_variant = |variant: Variant, key: &str, r: u64, master: u64| -> Result<Vec<f64>> {
        run_filter(&variant.params(&filter, m), key, r, master)
    };
    // 1. Tuning of the baselines that have a free parameter.
    let mut tuned: BTreeMap<&'static str, f64> = BTreeMap::new();
    let mut tuning_report = String::new();
    for (alg, candidates) in
        [(Algorithm::McLRandom, &fractions), (Algorithm::SensorResetting, &thresholds), (Algorithm::Augmented, &alphas)]
    {
        if !algorithms.contains(&alg) {
            continue;
        }
        let variants: BTreeMap<String, Variant> = candidates
            .iter()
            .map(|&v| {
                let var = Variant { algorithm: alg, parameter: Some(v) };
                (var.key("tune/", m), var)
            })
            .collect();
        let keys: Vec<String> = variants.keys().cloned().collect();
        eprintln!("{name}: tuning {} on {} candidates × {tuning_runs} runs", alg.name(), keys.len());
        let table = runner::execute(&dir, &keys, tuning_runs, args.shard, |key, r| {
            let v = variants.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
            run_variant(*v, key, r, tuning_seed)
        })?;
        if args.shard.is_some() {
            continue;
        }
        let mut best: Option<(f64, f64)> = None;
        let _ = write!(tuning_report, "- `{}`: ", alg.name());
        for (key, v) in &variants {
            let curve = per_step(&table, key, tuning_runs)?;
            let after = window_mean(&curve, kidnap_after + 1, steps);
            let _ = write!(tuning_report, "{} → {:.1} cm; ", short(v.parameter.unwrap_or(f64::NAN)), after);
            if best.is_none_or(|(_, b)| after < b) {
                best = Some((v.parameter.unwrap_or(f64::NAN), after));
            }
        }
        let (value, err) = best.ok_or_else(|| anyhow!("no tuning candidates"))?;
        let _ = writeln!(
            tuning_report,
            "chosen **{}** ({err:.1} cm over steps {}–{steps}).",
            short(value),
            kidnap_after + 1
        );
        tuned.insert(alg.name(), value);
    }
    if args.shard.is_some() {
        // The evaluation needs the tuned values, which need every tuning shard: run the shards, then once without.
        eprintln!("{name}: tuning shard done; run every shard, then once without --shard to tune and evaluate");
        return Ok(());
    }

    // 2. Evaluation.
    let variants: Vec<Variant> =
        algorithms.iter().map(|&a| Variant { algorithm: a, parameter: tuned.get(a.name()).copied() }).collect();
    let by_key: BTreeMap<String, Variant> = variants.iter().map(|v| (v.key("", m), *v)).collect();
    let keys: Vec<String> = variants.iter().map(|v| v.key("", m)).collect();
    eprintln!(
        "{name}: {} algorithms × {runs} runs{} of {steps} steps",
        keys.len(),
        if runs == 1000 { " (the article's scale)" } else { "" }
    );
    let table = runner::execute(&dir, &keys, runs, None, |key, r| {
        let v = by_key.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
        run_variant(*v, key, r, seed)
    })?;
    let curves: Vec<(Variant, Vec<Summary>)> =
        variants.iter().map(|v| Ok((*v, per_step(&table, &v.key("", m), runs)?))).collect::<Result<_>>()?;

    let mut columns = vec!["algorithm", "particles", "step", "runs", "mean_error_cm", "ci95_cm", "parameter"];
    if setup.seconds_per_step.is_some() {
        columns.push("time_s");
    }
    let mut csv = Csv::new(&columns);
    for (v, curve) in &curves {
        for (t, s) in curve.iter().enumerate() {
            let mut row = vec![
                v.algorithm.name().to_string(),
                m.to_string(),
                (t + 1).to_string(),
                s.n.to_string(),
                fmt(s.mean, 2),
                fmt(s.ci95, 2),
                v.parameter.map_or_else(String::new, |p| p.to_string()),
            ];
            if let Some(dt) = setup.seconds_per_step {
                row.push(fmt((t + 1) as f64 * dt, 2));
            }
            csv.row(&row);
        }
    }
    csv.write(&dir.join(format!("{name}.csv")))?;
    let chart = LineChart {
        title: setup.title.clone(),
        x_label: if setup.seconds_per_step.is_some() { "time [s]".into() } else { "step".into() },
        y_label: "error [cm]".into(),
        series: curves
            .iter()
            .map(|(v, curve)| Series {
                name: label(v),
                points: curve
                    .iter()
                    .enumerate()
                    .map(|(t, s)| ((t + 1) as f64 * setup.seconds_per_step.unwrap_or(1.0), s.mean, 0.0))
                    .collect(),
                thick: v.algorithm == Algorithm::Mixture,
                dashed: false,
            })
            .collect(),
        log_x: false,
        log_y: false,
        marker_x: Some((kidnap_after as f64 + 0.5) * setup.seconds_per_step.unwrap_or(1.0)),
    };
    chart.save_png(&dir.join(format!("{name}.png")), 900, 600)?;
    chart.save_svg(&dir.join(format!("{name}.svg")), 900, 600)?;

    let summary = summary_markdown(setup, &curves, runs, m, &tuning_report);
    atomic_write(&dir.join("summary.md"), summary.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, name, (&config, &tuned), seed, runs, keys, &clock)?;
    print_summary(&dir, name, &clock)
}

fn label(v: &Variant) -> String {
    match v.algorithm {
        Algorithm::Mcl => "MCL".to_string(),
        Algorithm::McLRandom => format!("MCL + random samples ({}%)", v.parameter.unwrap_or(0.0) * 100.0),
        Algorithm::Mixture => "Mixture-MCL".to_string(),
        Algorithm::Augmented => format!("Augmented MCL (α_fast {})", v.parameter.unwrap_or(0.1)),
        Algorithm::SensorResetting => "Sensor Resetting".to_string(),
        Algorithm::Mixture2 => "Mixture-MCL (approach 2)".to_string(),
        other => other.name().to_string(),
    }
}

/// Mean of the per-step means over steps `from..=to` (1-based).
fn window_mean(curve: &[Summary], from: usize, to: usize) -> f64 {
    let w = &curve[from - 1..to.min(curve.len())];
    w.iter().map(|s| s.mean).sum::<f64>() / w.len() as f64
}

/// First step after the kidnapping from which the mean error stays within 1.5× of its mean over the 20 steps
/// before the kidnapping for ten steps in a row.
fn recovery_step(curve: &[Summary], kidnap_after: usize) -> Option<usize> {
    let level = 1.5 * window_mean(curve, kidnap_after - 19, kidnap_after);
    let mut run = 0;
    for (t, step) in curve.iter().enumerate().skip(kidnap_after) {
        if step.mean <= level {
            run += 1;
            if run == 10 {
                return Some(t + 1 - 9);
            }
        } else {
            run = 0;
        }
    }
    None
}

fn summary_markdown(
    setup: &KidnapSetup,
    curves: &[(Variant, Vec<Summary>)],
    runs: usize,
    m: usize,
    tuning: &str,
) -> String {
    let (steps, kidnap_after) = (setup.steps, setup.kidnap_after);
    let mut s = String::new();
    let _ = writeln!(s, "# {}: {}\n", setup.name, setup.heading);
    let _ = writeln!(s, "{} m = {m}, {runs} runs of {steps} steps per algorithm.\n", setup.description);
    if !tuning.is_empty() {
        let _ =
            writeln!(s, "Tuned on separate seeds (mean error over steps {}–{steps}):\n\n{tuning}", kidnap_after + 1);
    }
    let (pre, post, end) = ((kidnap_after - 19, kidnap_after), (kidnap_after + 1, steps), (steps - 19, steps));
    let _ = writeln!(
        s,
        "| algorithm | mean error {}–{} [cm] | mean error {}–{} [cm] | mean error {}–{} [cm] | steps to get back to 1.5× the pre-kidnap level |",
        pre.0, pre.1, post.0, post.1, end.0, end.1
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (v, c) in curves {
        let back = recovery_step(c, kidnap_after)
            .map_or_else(|| format!("not within {steps}"), |t| format!("{}", t - kidnap_after));
        let _ = writeln!(
            s,
            "| {} | {:.1} | {:.1} | {:.1} | {back} |",
            label(v),
            window_mean(c, pre.0, pre.1),
            window_mean(c, post.0, post.1),
            window_mean(c, end.0, end.1)
        );
    }
    let mut checks = Vec::new();
    let find = |a: Algorithm| curves.iter().find(|(v, _)| v.algorithm == a).map(|(_, c)| c);
    if let Some(c) = find(Algorithm::Mcl) {
        let (before, after) = (window_mean(c, pre.0, pre.1), window_mean(c, end.0, end.1));
        checks.push(Check {
            what: format!(
                "plain MCL has not recovered by step {steps}: its mean error over steps {}–{} is more than twice its mean over {}–{}",
                end.0, end.1, pre.0, pre.1
            ),
            holds: after > 2.0 * before,
            detail: format!("{after:.1} vs {before:.1} cm"),
        });
    }
    if let Some(c) = find(Algorithm::Mixture) {
        let (before, after) = (window_mean(c, pre.0, pre.1), window_mean(c, end.0, end.1));
        checks.push(Check {
            what: format!(
                "Mixture-MCL has recovered: its mean over {}–{} is within 1.5× of its mean over {}–{}",
                end.0, end.1, pre.0, pre.1
            ),
            holds: after <= 1.5 * before,
            detail: format!("{after:.1} vs {before:.1} cm"),
        });
    }
    if !checks.is_empty() {
        let _ = writeln!(s, "\n## The article's findings, checked on these runs\n");
        s.push_str(&checks_markdown(&checks));
    }
    s
}

/// A parameter value for the summary: at most four decimals, without trailing zeros (the exact value is in the CSV).
fn short(v: f64) -> String {
    let s = format!("{v:.4}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}
