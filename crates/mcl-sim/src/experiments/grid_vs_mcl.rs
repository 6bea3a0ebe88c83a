//! `grid-vs-mcl`: the article's Fig. 7 — the accuracy of grid-based Markov localisation against the grid's spatial
//! resolution (a), beside MCL's accuracy against the number of samples (b), with the time per update of each, for
//! the laser and sonar scenarios on the built-in office map.
//!
//! Both track the robot from its known start pose (the position-tracking setting of the article's comparison, in
//! which grids were run without a time limit), with the same motion and sensor models. The grid uses Fox et al.'s
//! selective update (the cells holding 1 − 10⁻⁴ of the mass), as the article's real-time attempts did. The accuracy
//! of a run is its mean position error over the steps after the first ten. Times per update are measured inside the
//! runs, which execute in parallel (one core each, unless the filter's own parallelism takes the other).

use super::common::{
    Check, Csv, ExperimentArgs, checks_markdown, finish_manifest, fmt, init_threads, prepare_out_dir, print_summary,
};
use crate::output::atomic_write;
use crate::plot::{LineChart, Series};
use crate::runner::{self, Stopwatch, point_hash};
use crate::stats::summarize;
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_markov::{MarkovGrid, MarkovParams, SelectiveUpdate};
use mcl_scenarios::map_world::{StartKind, odometry_model};
use mcl_scenarios::range::{RangeScenarioConfig, RangeSensor, RangeWorld};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Instant;

const NAME: &str = "grid-vs-mcl";
/// Steps after which the error counts (the first ones measure the start, not the method).
const BURN_IN: usize = 10;

#[derive(Clone, Debug, Serialize)]
struct Config {
    scenarios: Vec<RangeScenarioConfig>,
    resolutions_cm: Vec<f64>,
    angular_resolution_deg: f64,
    selective_epsilon: f64,
    particles: Vec<usize>,
    grid_runs: usize,
    mcl_runs: usize,
    filter: FilterParams,
    seed: u64,
}

#[derive(Clone, Copy, Debug)]
enum Method {
    Grid { resolution_cm: f64 },
    Mcl { particles: usize },
}

fn sensor_name(s: RangeSensor) -> &'static str {
    match s {
        RangeSensor::Laser => "laser",
        RangeSensor::Sonar => "sonar",
    }
}

/// Runs the grid-vs-mcl experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    init_threads(args.threads);
    if args.algorithms.is_some() {
        bail!("grid-vs-mcl compares the grid with MCL; it takes no --algorithms");
    }
    let clock = Stopwatch::start();
    let sensors = if args.quick { vec![RangeSensor::Laser] } else { vec![RangeSensor::Laser, RangeSensor::Sonar] };
    let resolutions_cm: Vec<f64> = if args.quick { vec![64.0, 32.0] } else { vec![64.0, 32.0, 16.0, 8.0, 4.0] };
    let particles = args
        .particles
        .clone()
        .unwrap_or_else(|| if args.quick { vec![100, 1000] } else { vec![100, 300, 1000, 3000, 10_000] });
    let (grid_runs, mcl_runs) = match args.runs {
        Some(n) => (n, n),
        None if args.quick => (2, 3),
        None => (5, 20),
    };
    let noise = match args.noise.as_deref() {
        None => 0.1,
        Some([p]) => *p,
        Some(_) => bail!("{NAME} takes one noise level (--noise P)"),
    };
    let angular_resolution_deg = if args.quick { 10.0 } else { 5.0 };
    let selective_epsilon = 1e-4;
    let filter = args.filter_params(&FilterParams::default())?;
    ExperimentArgs::check_filter(&filter, &[Algorithm::Mcl])?;
    let scenarios: Vec<RangeScenarioConfig> = sensors
        .iter()
        .map(|&s| {
            let mut c = RangeScenarioConfig::new(s, noise);
            if let Some(map) = &args.map {
                c.map = map.clone();
            }
            c.run.steps = if args.quick { 20 } else { 60 };
            c.run.start = StartKind::Known;
            if args.quick {
                c.training_scans = 20_000;
                c.table_bins = 90;
                c.route.waypoints = 6;
            }
            c
        })
        .collect();
    let config = Config {
        scenarios: scenarios.clone(),
        resolutions_cm: resolutions_cm.clone(),
        angular_resolution_deg,
        selective_epsilon,
        particles: particles.clone(),
        grid_runs,
        mcl_runs,
        filter: filter.clone(),
        seed: args.seed,
    };
    let dir = args.out_dir(NAME);
    prepare_out_dir(&dir, &config, args.fresh)?;
    let worlds: Vec<RangeWorld> =
        scenarios.iter().map(|c| super::common::range_world(c, &args.cache_dir(NAME))).collect::<Result<_>>()?;

    // Points: (sensor, method); grid points and MCL points have their own run counts.
    // `order` lists them as the tables show them: per sensor, grids from coarse to fine, then MCL by m.
    let mut points: BTreeMap<String, (usize, Method)> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for (si, &s) in sensors.iter().enumerate() {
        let mut sorted_res = resolutions_cm.clone();
        sorted_res.sort_by(|a, b| b.total_cmp(a));
        for &r in &sorted_res {
            let key = format!("{}/grid/{r}", sensor_name(s));
            points.insert(key.clone(), (si, Method::Grid { resolution_cm: r }));
            order.push(key);
        }
        let mut sorted_m = particles.clone();
        sorted_m.sort_unstable();
        sorted_m.dedup();
        for &m in &sorted_m {
            let key = format!("{}/mcl/{m}", sensor_name(s));
            points.insert(key.clone(), (si, Method::Mcl { particles: m }));
            order.push(key);
        }
    }
    let seed = args.seed;
    let run_point = |key: &str, r: u64| -> Result<Vec<f64>> {
        let (si, method) = *points.get(key).ok_or_else(|| anyhow!("unknown point {key}"))?;
        let world = &worlds[si];
        let w = world.simulate(&mut seeded_for(seed, point_hash(&format!("world/{}", sensor_name(sensors[si]))), r))?;
        let steps = w.readings.len();
        let mut errors = Vec::with_capacity(steps);
        let t = Instant::now();
        match method {
            Method::Mcl { particles } => {
                let params = FilterParams { algorithm: Algorithm::Mcl, particles, ..filter.clone() };
                errors = world.run_filter(&params, &w, seeded_for(seed, point_hash(key), r))?;
            }
            Method::Grid { resolution_cm } => {
                let cfg = MarkovParams {
                    resolution: resolution_cm / 100.0,
                    angular_resolution_deg,
                    selective: SelectiveUpdate::Mass { epsilon: selective_epsilon },
                    ..Default::default()
                }
                .validate()
                .context("grid parameters")?;
                let mut grid = MarkovGrid::over_map(&world.map, &cfg).context("grid layout")?;
                grid.init_gaussian(&w.truth[0], [0.1, 0.1, 3f64.to_radians()]).context("grid start")?;
                let motion = odometry_model(world.run.odometry_alphas)?;
                for k in 0..steps {
                    grid.step(&motion, &world.sensor, &w.odometry[k], &w.readings[k])
                        .with_context(|| format!("grid step {}", k + 1))?;
                    errors.push(100.0 * grid.estimate().mean.distance(&w.truth[k + 1]));
                }
            }
        }
        let update_ms = 1e3 * t.elapsed().as_secs_f64() / steps.max(1) as f64;
        let after = &errors[BURN_IN.min(errors.len())..];
        Ok(vec![after.iter().sum::<f64>() / after.len().max(1) as f64, update_ms])
    };
    let grid_keys: Vec<String> =
        points.iter().filter(|(_, (_, m))| matches!(m, Method::Grid { .. })).map(|(k, _)| k.clone()).collect();
    let mcl_keys: Vec<String> =
        points.iter().filter(|(_, (_, m))| matches!(m, Method::Mcl { .. })).map(|(k, _)| k.clone()).collect();
    eprintln!(
        "{NAME}: {} grid points × {grid_runs} runs, {} MCL points × {mcl_runs} runs",
        grid_keys.len(),
        mcl_keys.len()
    );
    let mut table = runner::execute(&dir, &mcl_keys, mcl_runs, args.shard, run_point)?;
    table.extend(runner::execute(&dir, &grid_keys, grid_runs, args.shard, run_point)?);
    if args.shard.is_some() {
        eprintln!("{NAME}: shard done; run again without --shard once every shard has run to write the results");
        return Ok(());
    }

    let mut csv =
        Csv::new(&["method", "resolution_cm", "particles", "runs", "mean_error_cm", "ci95_cm", "update_ms", "sensor"]);
    let mut results: BTreeMap<String, (f64, f64, f64, usize)> = BTreeMap::new();
    for key in &order {
        let (si, method) = &points[key];
        let runs = match method {
            Method::Grid { .. } => grid_runs,
            Method::Mcl { .. } => mcl_runs,
        };
        let v = runner::runs_of(&table, key, runs)?;
        let err = summarize(&v.iter().map(|x| x[0]).collect::<Vec<_>>());
        let time = summarize(&v.iter().map(|x| x[1]).collect::<Vec<_>>());
        results.insert(key.clone(), (err.mean, err.ci95, time.median, runs));
        let (res, m) = match method {
            Method::Grid { resolution_cm } => (fmt(*resolution_cm, 0), String::new()),
            Method::Mcl { particles } => (String::new(), particles.to_string()),
        };
        csv.row(&[
            match method {
                Method::Grid { .. } => "grid".into(),
                Method::Mcl { .. } => "mcl".into(),
            },
            res,
            m,
            runs.to_string(),
            fmt(err.mean, 2),
            fmt(err.ci95, 2),
            fmt(time.median, 3),
            sensor_name(sensors[*si]).to_string(),
        ]);
    }
    csv.write(&dir.join(format!("{NAME}.csv")))?;

    let grid_series: Vec<Series> = sensors
        .iter()
        .map(|&s| Series {
            name: format!("grid, {}", sensor_name(s)),
            points: resolutions_cm
                .iter()
                .filter_map(|&r| results.get(&format!("{}/grid/{r}", sensor_name(s))).map(|v| (r, v.0, v.1)))
                .collect(),
            thick: s == RangeSensor::Laser,
            dashed: s == RangeSensor::Sonar,
        })
        .collect();
    let chart_a = LineChart {
        title: "Fig. 7(a): grid Markov localisation against cell size (office, tracking)".into(),
        x_label: "cell size [cm] (log scale)".into(),
        y_label: "mean error [cm]".into(),
        series: grid_series,
        log_x: true,
        log_y: false,
        marker_x: None,
    };
    chart_a.save_png(&dir.join(format!("{NAME}.png")), 900, 600)?;
    chart_a.save_svg(&dir.join(format!("{NAME}.svg")), 900, 600)?;
    let mcl_series: Vec<Series> = sensors
        .iter()
        .map(|&s| Series {
            name: format!("MCL, {}", sensor_name(s)),
            points: particles
                .iter()
                .filter_map(|&m| results.get(&format!("{}/mcl/{m}", sensor_name(s))).map(|v| (m as f64, v.0, v.1)))
                .collect(),
            thick: s == RangeSensor::Laser,
            dashed: s == RangeSensor::Sonar,
        })
        .collect();
    LineChart {
        title: "Fig. 7(b): MCL against the number of samples (office, tracking)".into(),
        x_label: "number of samples (log scale)".into(),
        y_label: "mean error [cm]".into(),
        series: mcl_series,
        log_x: true,
        log_y: false,
        marker_x: None,
    }
    .save_png(&dir.join("fig7b.png"), 900, 600)?;

    let mut s = String::new();
    let _ = writeln!(s, "# grid-vs-mcl: grid Markov localisation beside MCL (Fig. 7)\n");
    let _ = writeln!(
        s,
        "Laser and sonar scenarios on the `{}` map at {:.0}% noise, tracking from the known start over {} steps; \
         mean position error after step {BURN_IN} ± 95% confidence, and the median time per update. The grid has \
         {angular_resolution_deg}° heading bins and Fox et al.'s selective update (1 − {selective_epsilon} of the \
         mass). The article (Fig. 7): the grid's accuracy improves with finer cells; grids finer than 8 cm do not \
         update in real time; MCL is best between 1,000 and 5,000 samples, and grids need 4 cm to match it.\n",
        scenarios[0].map,
        noise * 100.0,
        scenarios[0].run.steps
    );
    let _ = writeln!(s, "| sensor | method | cells / samples | runs | mean error [cm] | time per update [ms] |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for key in &order {
        let (si, method) = &points[key];
        let (e, ci, ms, n) = results[key];
        let what = match method {
            Method::Grid { resolution_cm } => format!("grid | {resolution_cm} cm"),
            Method::Mcl { particles } => format!("MCL | {particles}"),
        };
        let _ = writeln!(s, "| {} | {what} | {n} | {e:.1} ± {ci:.1} | {ms:.2} |", sensor_name(sensors[*si]));
    }
    let checks = article_checks(&sensors, &resolutions_cm, &particles, &results);
    if !checks.is_empty() {
        let _ = writeln!(s, "\n## The article's findings, checked on these runs\n");
        s.push_str(&checks_markdown(&checks));
    }
    atomic_write(&dir.join("summary.md"), s.as_bytes()).context("writing summary.md")?;
    let mut keys: Vec<String> = mcl_keys;
    keys.extend(grid_keys);
    finish_manifest(&dir, NAME, &config, seed, mcl_runs, keys, &clock)?;
    print_summary(&dir, NAME, &clock)
}

/// Fig. 7's findings, per sensor: finer grids are more accurate and slower, and MCL with 1,000 samples (or the m
/// nearest to it) is at least as accurate as the finest grid while updating faster.
fn article_checks(
    sensors: &[RangeSensor],
    resolutions_cm: &[f64],
    particles: &[usize],
    results: &BTreeMap<String, (f64, f64, f64, usize)>,
) -> Vec<Check> {
    let mut checks = Vec::new();
    let (Some(fine), Some(coarse)) =
        (resolutions_cm.iter().copied().min_by(f64::total_cmp), resolutions_cm.iter().copied().max_by(f64::total_cmp))
    else {
        return checks;
    };
    let Some(&m) = particles.iter().min_by_key(|&&m| m.abs_diff(1000)) else {
        return checks;
    };
    for &s in sensors {
        let name = sensor_name(s);
        let (Some(f), Some(c), Some(mcl)) = (
            results.get(&format!("{name}/grid/{fine}")),
            results.get(&format!("{name}/grid/{coarse}")),
            results.get(&format!("{name}/mcl/{m}")),
        ) else {
            continue;
        };
        if fine < coarse {
            checks.push(Check {
                what: format!("{name}: the {fine} cm grid is more accurate than the {coarse} cm grid"),
                holds: f.0 < c.0,
                detail: format!("{:.1} vs {:.1} cm", f.0, c.0),
            });
            checks.push(Check {
                what: format!("{name}: the {fine} cm grid takes longer per update than the {coarse} cm grid"),
                holds: f.2 > c.2,
                detail: format!("{:.2} vs {:.2} ms", f.2, c.2),
            });
        }
        checks.push(Check {
            what: format!("{name}: MCL with {m} samples is at least as accurate as the {fine} cm grid"),
            holds: mcl.0 <= f.0,
            detail: format!("{:.1} vs {:.1} cm", mcl.0, f.0),
        });
        checks.push(Check {
            what: format!("{name}: MCL with {m} samples updates faster than the {fine} cm grid"),
            holds: mcl.2 < f.2,
            detail: format!("{:.2} vs {:.2} ms", mcl.2, f.2),
        });
    }
    checks
}
