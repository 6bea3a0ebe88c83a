//! `noise-sweep`: the article's Figs. 10, 12, 13 and 15 — the error after 100 steps of global localisation in the
//! landmark scenario, against the sensor noise level, for MCL, dual MCL and Mixture-MCL (approaches 2 and 3) at
//! m = 1000, MCL with a sensor model fixed at 10% noise (Fig. 10's dashed curve), and MCL and Mixture-MCL at
//! m = 50 (Fig. 15).
//!
//! At each noise level every algorithm sees the same simulated worlds (run r's world is seeded by the noise level
//! and r alone), so the comparison between algorithms is paired.

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, prepare_out_dir, print_summary,
};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::{Summary, summarize};
use anyhow::{Context, Result, anyhow};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_scenarios::landmark::LandmarkConfig;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

const NAME: &str = "noise-sweep";
const DEFAULT_NOISE: [f64; 9] = [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5];
const QUICK_NOISE: [f64; 3] = [0.01, 0.1, 0.5];
const DEFAULT_RUNS: usize = 1000;
const QUICK_RUNS: usize = 8;
/// The fixed model noise of Fig. 10's dashed curve.
const PESSIMISTIC_MODEL: f64 = 0.1;

/// One line of the figure: an algorithm at a particle count, with the filter's model noise fixed or not.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
struct Line {
    #[serde(serialize_with = "ser_alg")]
    algorithm: Algorithm,
    particles: usize,
    /// The noise level the filter's model assumes; `None`: the true one.
    model_noise: Option<f64>,
}

fn ser_alg<S: serde::Serializer>(a: &Algorithm, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(a.name())
}

impl Line {
    fn label(&self) -> String {
        let name = match self.algorithm {
            Algorithm::Mcl => "MCL",
            Algorithm::Dual => "dual MCL",
            Algorithm::Mixture => "Mixture-MCL",
            Algorithm::Mixture2 => "Mixture-MCL (approach 2)",
            other => other.name(),
        };
        match self.model_noise {
            Some(p) => format!("{name}, m = {}, model fixed at {:.0}%", self.particles, p * 100.0),
            None => format!("{name}, m = {}", self.particles),
        }
    }

    fn key(&self, noise: f64) -> String {
        match self.model_noise {
            Some(p) => format!("{}/{}/{noise}/model{p}", self.algorithm.name(), self.particles),
            None => format!("{}/{}/{noise}", self.algorithm.name(), self.particles),
        }
    }

    /// Whether the line has a point at this noise level (the fixed-model line only where the model is noisier).
    fn covers(&self, noise: f64) -> bool {
        self.model_noise.is_none_or(|p| noise <= p + 1e-12)
    }
}

/// What the runs depend on (written to `runs/config.json` and the manifest).
#[derive(Clone, Debug, Serialize)]
struct Config {
    scenario: LandmarkConfig,
    filter: FilterParams,
    lines: Vec<Line>,
    noise_levels: Vec<f64>,
    seed: u64,
}

fn plan(args: &ExperimentArgs) -> (Vec<Line>, Vec<f64>, usize) {
    let noise =
        args.noise.clone().unwrap_or_else(|| if args.quick { QUICK_NOISE.to_vec() } else { DEFAULT_NOISE.to_vec() });
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let lines = if args.particles.is_none() && args.algorithms.is_none() {
        let mut l: Vec<Line> = [Algorithm::Mcl, Algorithm::Dual, Algorithm::Mixture, Algorithm::Mixture2]
            .into_iter()
            .map(|algorithm| Line { algorithm, particles: 1000, model_noise: None })
            .collect();
        l.push(Line { algorithm: Algorithm::Mcl, particles: 1000, model_noise: Some(PESSIMISTIC_MODEL) });
        l.push(Line { algorithm: Algorithm::Mcl, particles: 50, model_noise: None });
        l.push(Line { algorithm: Algorithm::Mixture, particles: 50, model_noise: None });
        l
    } else {
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000, 50]);
        let algorithms = args
            .algorithms
            .clone()
            .unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Dual, Algorithm::Mixture, Algorithm::Mixture2]);
        particles
            .iter()
            .flat_map(|&m| algorithms.iter().map(move |&a| Line { algorithm: a, particles: m, model_noise: None }))
            .collect()
    };
    (lines, noise, runs)
}

/// Runs the noise sweep.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    let clock = Stopwatch::start();
    let (lines, noise_levels, runs) = plan(args);
    let dir = args.out_dir(NAME);
    let base = LandmarkConfig::default();
    let filter = args.filter_params(&FilterParams::default())?;
    let algorithms: Vec<Algorithm> = lines.iter().map(|l| l.algorithm).collect();
    ExperimentArgs::check_filter(&filter, &algorithms)?;
    let config = Config {
        scenario: base.clone(),
        filter: filter.clone(),
        lines: lines.clone(),
        noise_levels: noise_levels.clone(),
        seed: args.seed,
    };
    prepare_out_dir(&dir, &config, args.fresh)?;

    let mut points: BTreeMap<String, (Line, f64)> = BTreeMap::new();
    for line in &lines {
        for &p in &noise_levels {
            if line.covers(p) {
                points.insert(line.key(p), (*line, p));
            }
        }
    }
    let keys: Vec<String> = points.keys().cloned().collect();
    eprintln!(
        "{NAME}: {} points × {runs} runs{} into {}",
        keys.len(),
        if runs == DEFAULT_RUNS { " (the article's scale)" } else { "" },
        dir.display()
    );
    let seed = args.seed;
    let table = runner::execute(&dir, &keys, runs, args.shard, |key, r| {
        let (line, noise) = points.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
        let scenario = LandmarkConfig { noise: *noise, filter_noise: line.model_noise, ..base.clone() };
        let world = scenario.simulate(&mut seeded_for(seed, point_hash(&format!("world/{noise}")), r))?;
        let params = FilterParams { algorithm: line.algorithm, particles: line.particles, ..filter.clone() };
        let errors = scenario.run_filter(&params, &world, seeded_for(seed, point_hash(key), r))?;
        let last = *errors.last().ok_or_else(|| anyhow!("the scenario has no steps"))?;
        Ok(vec![last])
    })?;
    if args.shard.is_some() {
        eprintln!("{NAME}: shard done; run again without --shard once every shard has run to write the results");
        return Ok(());
    }

    // Summaries per point.
    let mut results: BTreeMap<String, Summary> = BTreeMap::new();
    for key in &keys {
        let values: Vec<f64> = runner::runs_of(&table, key, runs)?.iter().map(|v| v[0]).collect();
        results.insert(key.clone(), summarize(&values));
    }
    let get = |line: &Line, p: f64| results.get(&line.key(p)).copied();

    let mut csv = Csv::new(&[
        "algorithm",
        "particles",
        "noise",
        "runs",
        "mean_error_cm",
        "ci95_cm",
        "median_error_cm",
        "model_noise",
    ]);
    for line in &lines {
        for &p in &noise_levels {
            if let Some(s) = get(line, p) {
                csv.row(&[
                    line.algorithm.name().to_string(),
                    line.particles.to_string(),
                    p.to_string(),
                    s.n.to_string(),
                    fmt(s.mean, 2),
                    fmt(s.ci95, 2),
                    fmt(s.median, 2),
                    line.model_noise.map_or_else(|| p.to_string(), |m| m.to_string()),
                ]);
            }
        }
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;

    let series_of = |line: &Line| Series {
        name: line.label(),
        points: noise_levels.iter().filter_map(|&p| get(line, p).map(|s| (p * 100.0, s.mean, s.ci95))).collect(),
        thick: line.algorithm == Algorithm::Mixture && line.model_noise.is_none(),
        dashed: line.model_noise.is_some(),
    };
    let chart = |title: &str, selected: Vec<&Line>| LineChart {
        title: title.to_string(),
        x_label: "sensor noise level [%]".into(),
        y_label: "error after 100 steps [cm]".into(),
        series: selected.into_iter().map(series_of).collect(),
        log_x: false,
        log_y: false,
        marker_x: None,
    };
    let all = chart("Error against sensor noise (landmark scenario)", lines.iter().collect());
    all.save_png(&dir.join(format!("{NAME}.png")), 900, 600)?;
    all.save_svg(&dir.join(format!("{NAME}.svg")), 900, 600)?;
    let pick = |f: &dyn Fn(&Line) -> bool| lines.iter().filter(|l| f(l)).collect::<Vec<_>>();
    let figures: [(&str, &str, Vec<&Line>); 4] = [
        ("fig10", "Fig. 10: MCL", pick(&|l| l.algorithm == Algorithm::Mcl && l.particles == 1000)),
        ("fig12", "Fig. 12: dual MCL", pick(&|l| l.algorithm == Algorithm::Dual)),
        (
            "fig13",
            "Fig. 13: Mixture-MCL, approaches 3 (thick) and 2",
            pick(&|l| matches!(l.algorithm, Algorithm::Mixture | Algorithm::Mixture2) && l.particles == 1000),
        ),
        ("fig15", "Fig. 15: MCL and Mixture-MCL with 50 samples", pick(&|l| l.particles == 50)),
    ];
    for (file, title, selected) in figures {
        if !selected.is_empty() {
            chart(title, selected).save_png(&dir.join(format!("{file}.png")), 800, 550)?;
        }
    }

    let summary = summary_markdown(&lines, &noise_levels, runs, &get);
    atomic_write(&dir.join("summary.md"), summary.as_bytes()).context("writing summary.md")?;
    finish_manifest(&dir, NAME, &config, args.seed, runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}

fn summary_markdown(lines: &[Line], noise: &[f64], runs: usize, get: &dyn Fn(&Line, f64) -> Option<Summary>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# noise-sweep: error after 100 steps against sensor noise\n");
    let _ = writeln!(
        s,
        "Landmark scenario of SPEC §4, global localisation, {runs} runs per point; mean error in cm ± 95% \
         confidence half-width. The article (§3, §6.1, 1000 runs per point) reports at 1% noise: Mixture-MCL \
         24.6 cm, MCL 238 cm, dual MCL 293 cm, and about 19.5 cm for the optimal estimator with noise-free \
         sensors; Mixture-MCL beats both by a factor of 1.07 (high noise) to 9.7 (low noise); MCL works best at \
         10–20% noise; with 50 samples Mixture-MCL is only slightly worse than with 1000.\n"
    );
    let _ = write!(s, "| noise |");
    for l in lines {
        let _ = write!(s, " {} |", l.label());
    }
    let _ = write!(s, "\n|---|");
    for _ in lines {
        let _ = write!(s, "---|");
    }
    s.push('\n');
    for &p in noise {
        let _ = write!(s, "| {:.0}% |", p * 100.0);
        for l in lines {
            match get(l, p) {
                Some(v) => {
                    let _ = write!(s, " {:.1} ± {:.1} |", v.mean, v.ci95);
                }
                None => s.push_str(" – |"),
            }
        }
        s.push('\n');
    }
    let find =
        |a: Algorithm, m: usize| lines.iter().find(|l| l.algorithm == a && l.particles == m && l.model_noise.is_none());
    let mut checks = Vec::new();
    if let (Some(mcl), Some(mix)) = (find(Algorithm::Mcl, 1000), find(Algorithm::Mixture, 1000)) {
        let worse: Vec<String> = noise
            .iter()
            .filter(|&&p| matches!((get(mix, p), get(mcl, p)), (Some(a), Some(b)) if a.mean > b.mean))
            .map(|p| format!("{:.0}%", p * 100.0))
            .collect();
        checks.push(Check {
            what: "m = 1000: Mixture-MCL's mean error is at most MCL's at every noise level".into(),
            holds: worse.is_empty(),
            detail: if worse.is_empty() {
                "every level".into()
            } else {
                format!("exceeds MCL at {}", worse.join(", "))
            },
        });
        if let (Some(a), Some(b)) = (get(mcl, 0.01), get(mix, 0.01)) {
            checks.push(Check {
                what: "at 1% noise MCL's error is at least 5× Mixture-MCL's (article: 238 vs 24.6 cm, 9.7×)".into(),
                holds: a.mean >= 5.0 * b.mean,
                detail: format!("{:.1} vs {:.1} cm, {:.1}×", a.mean, b.mean, a.mean / b.mean),
            });
            let best = noise
                .iter()
                .filter(|&&p| (0.05..=0.3).contains(&p))
                .filter_map(|&p| get(mcl, p).map(|v| (p, v.mean)))
                .min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((bp, bv)) = best {
                checks.push(Check {
                    what: "MCL's error is not monotonic: at 1% it is at least twice its best over 5–30%".into(),
                    holds: a.mean >= 2.0 * bv,
                    detail: format!("{:.1} cm at 1% vs {:.1} cm at {:.0}%", a.mean, bv, bp * 100.0),
                });
            }
        }
    }
    if let (Some(dual), Some(mix)) = (find(Algorithm::Dual, 1000), find(Algorithm::Mixture, 1000)) {
        let better: Vec<String> = noise
            .iter()
            .filter(|&&p| matches!((get(dual, p), get(mix, p)), (Some(d), Some(m)) if d.mean <= m.mean))
            .map(|p| format!("{:.0}%", p * 100.0))
            .collect();
        checks.push(Check {
            what: "dual MCL is worse than Mixture-MCL at every noise level".into(),
            holds: better.is_empty(),
            detail: if better.is_empty() {
                "every level".into()
            } else {
                format!("not worse at {}", better.join(", "))
            },
        });
    }
    if let (Some(mcl), Some(mix)) = (find(Algorithm::Mcl, 50), find(Algorithm::Mixture, 50)) {
        let worse: Vec<String> = noise
            .iter()
            .filter(|&&p| matches!((get(mix, p), get(mcl, p)), (Some(a), Some(b)) if a.mean > b.mean))
            .map(|p| format!("{:.0}%", p * 100.0))
            .collect();
        checks.push(Check {
            what: "m = 50: Mixture-MCL's mean error is at most MCL's at every noise level".into(),
            holds: worse.is_empty(),
            detail: if worse.is_empty() {
                "every level".into()
            } else {
                format!("exceeds MCL at {}", worse.join(", "))
            },
        });
        if let Some(mix1000) = find(Algorithm::Mixture, 1000) {
            let ratios: Vec<String> = noise
                .iter()
                .filter_map(|&p| match (get(mix, p), get(mix1000, p)) {
                    (Some(a), Some(b)) => Some(format!("{:.0}%: {:.2}×", p * 100.0, a.mean / b.mean)),
                    _ => None,
                })
                .collect();
            let _ = writeln!(
                s,
                "\nMixture-MCL with 50 samples relative to 1000 samples (error ratio; the article: only slightly \
                 worse): {}.",
                ratios.join(", ")
            );
        }
    }
    if !checks.is_empty() {
        let _ = writeln!(s, "\n## The article's findings, checked on these runs\n");
        s.push_str(&checks_markdown(&checks));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_of_the_default_and_of_flags() {
        let (lines, noise, runs) = plan(&ExperimentArgs::default());
        assert_eq!(runs, 1000);
        assert_eq!(noise.len(), 9);
        assert_eq!(lines.len(), 7);
        let quick = plan(&ExperimentArgs { quick: true, ..Default::default() });
        assert!(quick.2 < 20 && quick.1.len() < 5);
        let custom = plan(&ExperimentArgs {
            particles: Some(vec![10, 20]),
            algorithms: Some(vec![Algorithm::Mcl]),
            ..Default::default()
        });
        assert_eq!(custom.0.len(), 2);
        // Keys are distinct for every point.
        let mut keys: Vec<String> =
            lines.iter().flat_map(|l| noise.iter().filter(|&&p| l.covers(p)).map(|&p| l.key(p))).collect();
        let n = keys.len();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), n);
    }
}
