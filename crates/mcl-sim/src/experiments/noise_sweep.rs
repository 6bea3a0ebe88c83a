//! `noise-sweep`: the article's Figs. 10, 12, 13 and 15 — the error after 100 steps of global localisation in the
//! landmark scenario, against the sensor noise level, for MCL, dual MCL and Mixture-MCL (approaches 2 and 3) at
//! m = 1000, MCL with a sensor model fixed at 10% noise (Fig. 10's dashed curve), and MCL and Mixture-MCL at
//! m = 50 (Fig. 15).
//!
//! At each noise level every algorithm sees the same simulated worlds (run r's world is seeded by the noise level
//! and r alone), so the comparison between algorithms is paired.

use super::common::ExperimentArgs;
use super::labels::algorithm_label;
use anyhow::{Result, anyhow};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series, bars_note};
use mcl_harness::runner::{Point, Results, point_hash};
use mcl_harness::stats::{Summary, summarize};
use mcl_scenarios::landmark::LandmarkConfig;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

const DEFAULT_NOISE: [f64; 9] = [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5];
const QUICK_NOISE: [f64; 3] = [0.01, 0.1, 0.5];
const DEFAULT_RUNS: usize = 1000;
const QUICK_RUNS: usize = 8;
/// The fixed model noise of Fig. 10's dashed curve.
const PESSIMISTIC_MODEL: f64 = 0.1;

/// One line of the figure: an algorithm at a particle count, with the filter's model noise fixed or not.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Line {
    /// The filter.
    #[serde(serialize_with = "super::labels::ser_algorithm")]
    pub algorithm: Algorithm,
    /// m.
    pub particles: usize,
    /// The noise level the filter's model assumes; `None`: the true one.
    pub model_noise: Option<f64>,
}

impl Line {
    fn label(&self) -> String {
        let name = algorithm_label(self.algorithm);
        match self.model_noise {
            Some(p) => format!("{name}, m = {}, model fixed at {:.0}%", self.particles, p * 100.0),
            None => format!("{name}, m = {}", self.particles),
        }
    }

    /// Whether the line has a point at this noise level (the fixed-model line only where the model is noisier).
    fn covers(&self, noise: f64) -> bool {
        self.model_noise.is_none_or(|p| noise <= p + 1e-12)
    }

    fn is(&self, algorithm: Algorithm, particles: usize) -> bool {
        self.algorithm == algorithm && self.particles == particles && self.model_noise.is_none()
    }
}

/// A line at one noise level.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoisePoint {
    /// The line.
    pub line: Line,
    /// The true noise level of the camera.
    pub noise: f64,
}

impl Point for NoisePoint {
    fn key(&self) -> String {
        let Line { algorithm, particles, model_noise } = self.line;
        match model_noise {
            Some(p) => format!("{}/{particles}/{}/model{p}", algorithm.name(), self.noise),
            None => format!("{}/{particles}/{}", algorithm.name(), self.noise),
        }
    }
}

/// One run: the error after the last step.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Record {
    /// Distance between the estimate and the truth after the last step, cm.
    #[serde(with = "mcl_harness::journal::float")]
    pub error_cm: f64,
}

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
    scenario: LandmarkConfig,
    filter: FilterParams,
    lines: Vec<Line>,
    noise_levels: Vec<f64>,
    seed: u64,
    #[serde(skip)]
    runs: usize,
}

/// The noise sweep.
pub struct NoiseSweep {
    config: Config,
}

impl Experiment for NoiseSweep {
    const NAME: &'static str = "noise-sweep";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = NoisePoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        let (lines, noise_levels, runs) = plan(args);
        let filter = args.filter_params(&FilterParams::default())?;
        let algorithms: Vec<Algorithm> = lines.iter().map(|l| l.algorithm).collect();
        ExperimentArgs::check_filter(&filter, &algorithms)?;
        let scenario = LandmarkConfig::default();
        Ok(Self { config: Config { scenario, filter, lines, noise_levels, seed: args.seed, runs } })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    fn points(&self) -> Vec<NoisePoint> {
        let c = &self.config;
        c.lines
            .iter()
            .flat_map(|&line| {
                c.noise_levels.iter().filter(move |&&p| line.covers(p)).map(move |&noise| NoisePoint { line, noise })
            })
            .collect()
    }

    fn runs(&self, _point: &NoisePoint) -> usize {
        self.config.runs
    }

    fn run(&self, point: &NoisePoint, r: u64) -> Result<Record> {
        let c = &self.config;
        let scenario =
            LandmarkConfig { noise: point.noise, filter_noise: point.line.model_noise, ..c.scenario.clone() };
        let world = scenario.simulate(&mut seeded_for(c.seed, point_hash(&format!("world/{}", point.noise)), r))?;
        let params =
            FilterParams { algorithm: point.line.algorithm, particles: point.line.particles, ..c.filter.clone() };
        let errors = scenario.run_filter(&params, &world, seeded_for(c.seed, point_hash(&point.key()), r))?;
        let error_cm = *errors.last().ok_or_else(|| anyhow!("the scenario has no steps"))?;
        Ok(Record { error_cm })
    }

    fn report(&self, results: &Results<NoisePoint, Record>, out: &mut Report) -> Result<()> {
        let table = Table::of(&self.config, results);
        out.csv(None, &table.csv())?;
        table.figures(out)?;
        out.summary(&table.markdown());
        if let Some(ratios) = table.small_set_ratios() {
            out.summary(&ratios);
        }
        out.checks("The article's findings, checked on these runs", &table.checks());
        Ok(())
    }
}

fn plan(args: &ExperimentArgs) -> (Vec<Line>, Vec<f64>, usize) {
    let noise =
        args.noise.clone().unwrap_or_else(|| if args.quick { QUICK_NOISE.to_vec() } else { DEFAULT_NOISE.to_vec() });
    let runs = args.runs.unwrap_or(if args.quick { QUICK_RUNS } else { DEFAULT_RUNS });
    let line = |algorithm, particles| Line { algorithm, particles, model_noise: None };
    let lines = if args.particles.is_none() && args.algorithms.is_none() {
        let mut l: Vec<Line> = [Algorithm::Mcl, Algorithm::Dual, Algorithm::Mixture, Algorithm::Mixture2]
            .into_iter()
            .map(|a| line(a, 1000))
            .collect();
        l.push(Line { model_noise: Some(PESSIMISTIC_MODEL), ..line(Algorithm::Mcl, 1000) });
        l.push(line(Algorithm::Mcl, 50));
        l.push(line(Algorithm::Mixture, 50));
        l
    } else {
        let particles = args.particles.clone().unwrap_or_else(|| vec![1000, 50]);
        let algorithms = args
            .algorithms
            .clone()
            .unwrap_or_else(|| vec![Algorithm::Mcl, Algorithm::Dual, Algorithm::Mixture, Algorithm::Mixture2]);
        particles.iter().flat_map(|&m| algorithms.iter().map(move |&a| line(a, m))).collect()
    };
    (lines, noise, runs)
}

/// The summary of every point.
struct Table<'a> {
    config: &'a Config,
    cells: Vec<(NoisePoint, Summary)>,
}

impl<'a> Table<'a> {
    fn of(config: &'a Config, results: &Results<NoisePoint, Record>) -> Self {
        let cells = results
            .iter()
            .map(|(p, runs)| (*p, summarize(&runs.iter().map(|r| r.error_cm).collect::<Vec<f64>>())))
            .collect();
        Self { config, cells }
    }

    fn get(&self, line: &Line, noise: f64) -> Option<Summary> {
        self.cells.iter().find(|(p, _)| p.line == *line && p.noise == noise).map(|(_, s)| *s)
    }

    fn find(&self, algorithm: Algorithm, particles: usize) -> Option<&Line> {
        self.config.lines.iter().find(|l| l.is(algorithm, particles))
    }

    fn csv(&self) -> Csv {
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
        for (p, s) in &self.cells {
            csv.row(&[
                p.line.algorithm.name().to_string(),
                p.line.particles.to_string(),
                p.noise.to_string(),
                s.n.to_string(),
                fmt(s.mean, 2),
                fmt(s.ci95, 2),
                fmt(s.median, 2),
                p.line.model_noise.map_or_else(|| p.noise.to_string(), |m| m.to_string()),
            ]);
        }
        csv
    }

    /// The chart of `selected`, the lines for which `thick` holds drawn thick.
    fn chart(&self, title: &str, selected: &[&Line], thick: &dyn Fn(&Line) -> bool) -> LineChart {
        let series = selected
            .iter()
            .map(|line| Series {
                name: line.label(),
                points: self
                    .config
                    .noise_levels
                    .iter()
                    .filter_map(|&p| self.get(line, p).map(|s| (p * 100.0, s.mean, s.ci95)))
                    .collect(),
                thick: thick(line),
                dashed: line.model_noise.is_some(),
            })
            .collect();
        LineChart {
            title: title.to_string(),
            x_label: "sensor noise level [%]".into(),
            y_label: "error after 100 steps [cm]".into(),
            series,
            log_x: false,
            log_y: false,
            marker_x: None,
            note: bars_note(self.config.runs),
        }
    }

    fn figures(&self, out: &mut Report) -> Result<()> {
        let lines: Vec<&Line> = self.config.lines.iter().collect();
        let mixture = |l: &Line| l.algorithm == Algorithm::Mixture && l.model_noise.is_none();
        let title = "Error against sensor noise (landmark scenario)";
        out.figure(None, &self.chart(title, &lines, &mixture), (900, 600))?;
        let pick = |f: &dyn Fn(&Line) -> bool| lines.iter().copied().filter(|l| f(l)).collect::<Vec<_>>();
        // Fig. 13's caption: the thick line is the second approach, the thin line the third.
        let second = |l: &Line| l.algorithm == Algorithm::Mixture2;
        type Figure<'a> = (&'a str, &'a str, Vec<&'a Line>, &'a dyn Fn(&Line) -> bool);
        let figures: [Figure; 4] = [
            ("fig10", "Fig. 10: MCL", pick(&|l| l.algorithm == Algorithm::Mcl && l.particles == 1000), &mixture),
            ("fig12", "Fig. 12: dual MCL", pick(&|l| l.algorithm == Algorithm::Dual), &mixture),
            (
                "fig13",
                "Fig. 13: Mixture-MCL, approaches 2 (thick) and 3",
                pick(&|l| matches!(l.algorithm, Algorithm::Mixture | Algorithm::Mixture2) && l.particles == 1000),
                &second,
            ),
            ("fig15", "Fig. 15: MCL and Mixture-MCL with 50 samples", pick(&|l| l.particles == 50), &mixture),
        ];
        for (file, title, selected, thick) in figures {
            if !selected.is_empty() {
                out.png(file, &self.chart(title, &selected, thick), (800, 550))?;
            }
        }
        Ok(())
    }

    fn markdown(&self) -> String {
        let (lines, runs) = (&self.config.lines, self.config.runs);
        let mut s = String::new();
        let _ = writeln!(s, "# noise-sweep: error after 100 steps against sensor noise\n");
        let _ = writeln!(
            s,
            "Landmark scenario (docs/experiments.md), global localisation, {runs} runs per point; mean error in cm ± \
             95% confidence half-width. The article (§3, §6.1, 1000 runs per point) reports at 1% noise: \
             Mixture-MCL 24.6 cm, MCL 238 cm, dual MCL 293 cm, and about 19.5 cm for the optimal estimator with \
             noise-free sensors; Mixture-MCL beats both by a factor of 1.07 (high noise) to 9.7 (low noise); MCL \
             works best at 10–20% noise; with 50 samples Mixture-MCL is only slightly worse than with 1000.\n"
        );
        let _ = write!(s, "| noise |");
        for l in lines {
            let _ = write!(s, " {} |", l.label());
        }
        let _ = write!(s, "\n|---|{}\n", "---|".repeat(lines.len()));
        for &p in &self.config.noise_levels {
            let _ = write!(s, "| {:.0}% |", p * 100.0);
            for l in lines {
                let _ = match self.get(l, p) {
                    Some(v) => write!(s, " {:.1} ± {:.1} |", v.mean, v.ci95),
                    None => write!(s, " – |"),
                };
            }
            s.push('\n');
        }
        s
    }

    /// The noise levels (as `1%`, ...) at which `bad(a, b)` holds for the summaries of two lines.
    fn levels_where(&self, a: &Line, b: &Line, bad: impl Fn(Summary, Summary) -> bool) -> Vec<String> {
        let noise = &self.config.noise_levels;
        noise
            .iter()
            .filter(|&&p| matches!((self.get(a, p), self.get(b, p)), (Some(x), Some(y)) if bad(x, y)))
            .map(|p| format!("{:.0}%", p * 100.0))
            .collect()
    }

    fn checks(&self) -> Vec<Check> {
        let mut checks = Vec::new();
        let every = |what: String, failing: Vec<String>, verb: &str| Check {
            what,
            holds: failing.is_empty(),
            detail: if failing.is_empty() { "every level".into() } else { format!("{verb} {}", failing.join(", ")) },
        };
        if let (Some(mcl), Some(mix)) = (self.find(Algorithm::Mcl, 1000), self.find(Algorithm::Mixture, 1000)) {
            let worse = self.levels_where(mix, mcl, |a, b| a.mean > b.mean);
            checks.push(every(
                "m = 1000: Mixture-MCL's mean error is at most MCL's at every noise level".into(),
                worse,
                "exceeds MCL at",
            ));
            checks.extend(self.low_noise_checks(mcl, mix));
        }
        if let (Some(dual), Some(mix)) = (self.find(Algorithm::Dual, 1000), self.find(Algorithm::Mixture, 1000)) {
            let better = self.levels_where(dual, mix, |d, m| d.mean <= m.mean);
            checks.push(every(
                "dual MCL is worse than Mixture-MCL at every noise level".into(),
                better,
                "not worse at",
            ));
        }
        if let (Some(mcl), Some(mix)) = (self.find(Algorithm::Mcl, 50), self.find(Algorithm::Mixture, 50)) {
            let worse = self.levels_where(mix, mcl, |a, b| a.mean > b.mean);
            checks.push(every(
                "m = 50: Mixture-MCL's mean error is at most MCL's at every noise level".into(),
                worse,
                "exceeds MCL at",
            ));
        }
        checks
    }

    /// MCL's failure at 1% noise: far worse than Mixture-MCL, and worse than its own best at moderate noise.
    fn low_noise_checks(&self, mcl: &Line, mix: &Line) -> Vec<Check> {
        let (Some(a), Some(b)) = (self.get(mcl, 0.01), self.get(mix, 0.01)) else { return Vec::new() };
        let mut checks = vec![Check {
            what: "at 1% noise MCL's error is at least 5× Mixture-MCL's (article: 238 vs 24.6 cm, 9.7×)".into(),
            holds: a.mean >= 5.0 * b.mean,
            detail: format!("{:.1} vs {:.1} cm, {:.1}×", a.mean, b.mean, a.mean / b.mean),
        }];
        let best = self
            .config
            .noise_levels
            .iter()
            .filter(|&&p| (0.05..=0.3).contains(&p))
            .filter_map(|&p| self.get(mcl, p).map(|v| (p, v.mean)))
            .min_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((bp, bv)) = best {
            checks.push(Check {
                what: "MCL's error is not monotonic: at 1% it is at least twice its best over 5–30%".into(),
                holds: a.mean >= 2.0 * bv,
                detail: format!("{:.1} cm at 1% vs {:.1} cm at {:.0}%", a.mean, bv, bp * 100.0),
            });
        }
        checks
    }

    /// Mixture-MCL with 50 samples relative to 1000, as a sentence.
    fn small_set_ratios(&self) -> Option<String> {
        let (small, large) = (self.find(Algorithm::Mixture, 50)?, self.find(Algorithm::Mixture, 1000)?);
        let ratios: Vec<String> = self
            .config
            .noise_levels
            .iter()
            .filter_map(|&p| match (self.get(small, p), self.get(large, p)) {
                (Some(a), Some(b)) => Some(format!("{:.0}%: {:.2}×", p * 100.0, a.mean / b.mean)),
                _ => None,
            })
            .collect();
        Some(format!(
            "\nMixture-MCL with 50 samples relative to 1000 samples (error ratio; the article: only slightly worse): \
             {}.",
            ratios.join(", ")
        ))
    }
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
        let sweep = NoiseSweep::plan(&ExperimentArgs::default()).unwrap();
        let mut keys: Vec<String> = sweep.points().iter().map(Point::key).collect();
        let n = keys.len();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), n);
        assert_eq!(n, 6 * 9 + 4, "the fixed-model line covers the levels up to 10%");
    }
}
