//! `grid-vs-mcl`: the article's Fig. 7 — the accuracy of grid-based Markov localisation against the grid's spatial
//! resolution (a), beside MCL's accuracy against the number of samples (b), with the time per update of each, for
//! the laser and sonar scenarios on the built-in office map.
//!
//! Both track the robot from its known start pose (the position-tracking setting of the article's comparison, in
//! which grids were run without a time limit), with the same motion and sensor models. The grid uses Fox et al.'s
//! selective update (the cells holding 1 − 10⁻⁴ of the mass), as the article's real-time attempts did. The accuracy
//! of a run is its mean position error over the steps after the first ten. Times per update are measured inside the
//! runs, which execute in parallel (one core each, unless the filter's own parallelism takes the other).

use super::common::ExperimentArgs;
use anyhow::{Context, Result, bail};
use mcl_filter::{Algorithm, FilterParams, seeded_for};
use mcl_harness::experiment::{Check, Csv, Experiment, Report, fmt};
use mcl_harness::plot::{LineChart, Series};
use mcl_harness::runner::{Point, Results, point_hash};
use mcl_harness::stats::summarize;
use mcl_markov::{MarkovGrid, MarkovParams, SelectiveUpdate};
use mcl_scenarios::map_world::{StartKind, odometry_model};
use mcl_scenarios::range::{RangeScenarioConfig, RangeSensor, RangeWorld};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::time::Instant;

/// Steps after which the error counts (the first ones measure the start, not the method).
const BURN_IN: usize = 10;

/// What the runs depend on.
#[derive(Clone, Debug, Serialize)]
pub struct Config {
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

/// The localiser of a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Grid Markov localisation with cells of this size.
    Grid {
        /// Cell size, cm.
        resolution_cm: f64,
    },
    /// MCL with this many samples.
    Mcl {
        /// m.
        particles: usize,
    },
}

/// A method on one of the scenarios.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridPoint {
    /// Index of the scenario (laser, sonar).
    pub scenario: usize,
    /// Its sensor.
    pub sensor: RangeSensor,
    /// The localiser.
    pub method: Method,
}

fn sensor_name(s: RangeSensor) -> &'static str {
    match s {
        RangeSensor::Laser => "laser",
        RangeSensor::Sonar => "sonar",
    }
}

impl Point for GridPoint {
    fn key(&self) -> String {
        match self.method {
            Method::Grid { resolution_cm } => format!("{}/grid/{resolution_cm}", sensor_name(self.sensor)),
            Method::Mcl { particles } => format!("{}/mcl/{particles}", sensor_name(self.sensor)),
        }
    }
}

/// One tracking run of a localiser.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Record {
    /// Mean position error after the burn-in steps, cm.
    pub error_cm: f64,
    /// Milliseconds per update.
    pub update_ms: f64,
}

/// The grid-versus-MCL experiment.
pub struct GridVsMcl {
    config: Config,
    worlds: Vec<RangeWorld>,
    noise: f64,
}

impl Experiment for GridVsMcl {
    const NAME: &'static str = "grid-vs-mcl";
    type Args = ExperimentArgs;
    type Config = Config;
    type Point = GridPoint;
    type Record = Record;

    fn plan(args: &ExperimentArgs) -> Result<Self> {
        if args.algorithms.is_some() {
            bail!("grid-vs-mcl compares the grid with MCL; it takes no --algorithms");
        }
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
            Some(_) => bail!("{} takes one noise level (--noise P)", Self::NAME),
        };
        let filter = args.filter_params(&FilterParams::default())?;
        ExperimentArgs::check_filter(&filter, &[Algorithm::Mcl])?;
        let scenarios: Vec<RangeScenarioConfig> = sensors.iter().map(|&s| scenario(args, s, noise)).collect();
        let worlds = scenarios
            .iter()
            .map(|c| super::common::range_world(c, &args.cache_dir(Self::NAME)))
            .collect::<Result<_>>()?;
        let config = Config {
            scenarios,
            resolutions_cm,
            angular_resolution_deg: if args.quick { 10.0 } else { 5.0 },
            selective_epsilon: 1e-4,
            particles,
            grid_runs,
            mcl_runs,
            filter,
            seed: args.seed,
        };
        Ok(Self { config, worlds, noise })
    }

    fn config(&self) -> &Config {
        &self.config
    }

    /// As the tables list them: per sensor, grids from coarse to fine, then MCL by m.
    fn points(&self) -> Vec<GridPoint> {
        let c = &self.config;
        let mut points = Vec::new();
        for (scenario, s) in c.scenarios.iter().enumerate() {
            let mut res = c.resolutions_cm.clone();
            res.sort_by(|a, b| b.total_cmp(a));
            let mut ms = c.particles.clone();
            ms.sort_unstable();
            ms.dedup();
            let point = |method| GridPoint { scenario, sensor: s.sensor, method };
            points.extend(res.into_iter().map(|resolution_cm| point(Method::Grid { resolution_cm })));
            points.extend(ms.into_iter().map(|particles| point(Method::Mcl { particles })));
        }
        points
    }

    fn runs(&self, point: &GridPoint) -> usize {
        match point.method {
            Method::Grid { .. } => self.config.grid_runs,
            Method::Mcl { .. } => self.config.mcl_runs,
        }
    }

    fn run(&self, p: &GridPoint, r: u64) -> Result<Record> {
        let c = &self.config;
        let world = &self.worlds[p.scenario];
        let w = world.simulate(&mut seeded_for(c.seed, point_hash(&format!("world/{}", sensor_name(p.sensor))), r))?;
        let steps = w.readings.len();
        let t = Instant::now();
        let errors = match p.method {
            Method::Mcl { particles } => {
                let params = FilterParams { algorithm: Algorithm::Mcl, particles, ..c.filter.clone() };
                world.run_filter(&params, &w, seeded_for(c.seed, point_hash(&p.key()), r))?
            }
            Method::Grid { resolution_cm } => self.grid_errors(world, &w, resolution_cm)?,
        };
        let update_ms = 1e3 * t.elapsed().as_secs_f64() / steps.max(1) as f64;
        let after = &errors[BURN_IN.min(errors.len())..];
        Ok(Record { error_cm: after.iter().sum::<f64>() / after.len().max(1) as f64, update_ms })
    }

    fn report(&self, results: &Results<GridPoint, Record>, out: &mut Report) -> Result<()> {
        let rows: Vec<Row> = results.iter().map(|(p, runs)| Row::of(p, runs)).collect();
        out.csv(None, &csv(&rows))?;
        out.figure(None, &self.chart(&rows, true), (900, 600))?;
        out.png("fig7b", &self.chart(&rows, false), (900, 600))?;
        out.summary(&self.markdown(&rows));
        out.checks("The article's findings, checked on these runs", &self.checks(&rows));
        Ok(())
    }
}

fn scenario(args: &ExperimentArgs, sensor: RangeSensor, noise: f64) -> RangeScenarioConfig {
    let mut c = RangeScenarioConfig::new(sensor, noise);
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
}

/// One point's summary.
struct Row {
    point: GridPoint,
    runs: usize,
    error: f64,
    ci95: f64,
    median_ms: f64,
}

impl Row {
    fn of(point: &GridPoint, runs: &[Record]) -> Self {
        let err = summarize(&runs.iter().map(|x| x.error_cm).collect::<Vec<_>>());
        let time = summarize(&runs.iter().map(|x| x.update_ms).collect::<Vec<_>>());
        Row { point: *point, runs: runs.len(), error: err.mean, ci95: err.ci95, median_ms: time.median }
    }
}

fn csv(rows: &[Row]) -> Csv {
    let mut csv =
        Csv::new(&["method", "resolution_cm", "particles", "runs", "mean_error_cm", "ci95_cm", "update_ms", "sensor"]);
    for r in rows {
        let (method, res, m) = match r.point.method {
            Method::Grid { resolution_cm } => ("grid", fmt(resolution_cm, 0), String::new()),
            Method::Mcl { particles } => ("mcl", String::new(), particles.to_string()),
        };
        csv.row(&[
            method.into(),
            res,
            m,
            r.runs.to_string(),
            fmt(r.error, 2),
            fmt(r.ci95, 2),
            fmt(r.median_ms, 3),
            sensor_name(r.point.sensor).to_string(),
        ]);
    }
    csv
}

impl GridVsMcl {
    fn grid_errors(
        &self,
        world: &RangeWorld,
        w: &mcl_scenarios::map_world::RunWorld<mcl_sensors::RangeScan>,
        resolution_cm: f64,
    ) -> Result<Vec<f64>> {
        let c = &self.config;
        let cfg = MarkovParams {
            resolution: resolution_cm / 100.0,
            angular_resolution_deg: c.angular_resolution_deg,
            selective: SelectiveUpdate::Mass { epsilon: c.selective_epsilon },
            ..Default::default()
        }
        .validate()
        .context("grid parameters")?;
        let mut grid = MarkovGrid::over_map(&world.map, &cfg).context("grid layout")?;
        grid.init_gaussian(&w.truth[0], [0.1, 0.1, 3f64.to_radians()]).context("grid start")?;
        let motion = odometry_model(world.run.odometry_alphas)?;
        let mut errors = Vec::with_capacity(w.readings.len());
        for k in 0..w.readings.len() {
            grid.step(&motion, &world.sensor, &w.odometry[k], &w.readings[k])
                .with_context(|| format!("grid step {}", k + 1))?;
            errors.push(100.0 * grid.estimate().mean.distance(&w.truth[k + 1]));
        }
        Ok(errors)
    }

    /// Fig. 7(a), the grid against cell size (`grid`), or Fig. 7(b), MCL against the number of samples.
    fn chart(&self, rows: &[Row], grid: bool) -> LineChart {
        let series = self
            .config
            .scenarios
            .iter()
            .map(|sc| Series {
                name: format!("{}, {}", if grid { "grid" } else { "MCL" }, sensor_name(sc.sensor)),
                points: rows
                    .iter()
                    .filter(|r| r.point.sensor == sc.sensor)
                    .filter_map(|r| match (r.point.method, grid) {
                        (Method::Grid { resolution_cm }, true) => Some((resolution_cm, r.error, r.ci95)),
                        (Method::Mcl { particles }, false) => Some((particles as f64, r.error, r.ci95)),
                        _ => None,
                    })
                    .collect(),
                thick: sc.sensor == RangeSensor::Laser,
                dashed: sc.sensor == RangeSensor::Sonar,
            })
            .collect();
        let (title, x_label) = if grid {
            ("Fig. 7(a): grid Markov localisation against cell size (office, tracking)", "cell size [cm] (log scale)")
        } else {
            ("Fig. 7(b): MCL against the number of samples (office, tracking)", "number of samples (log scale)")
        };
        LineChart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "mean error [cm]".into(),
            series,
            log_x: true,
            log_y: false,
            marker_x: None,
            note: format!(
                "bars: 95% confidence intervals of the mean (Student's t), n = {} runs per grid point, {} per MCL point",
                self.config.grid_runs, self.config.mcl_runs
            ),
        }
    }

    fn markdown(&self, rows: &[Row]) -> String {
        let c = &self.config;
        let mut s = String::new();
        let _ = writeln!(s, "# grid-vs-mcl: grid Markov localisation beside MCL (Fig. 7)\n");
        let _ = writeln!(
            s,
            "Laser and sonar scenarios on the `{}` map at {:.0}% noise, tracking from the known start over {} steps; \
             mean position error after step {BURN_IN} ± 95% confidence, and the median time per update. The grid \
             has {}° heading bins and Fox et al.'s selective update (1 − {} of the mass). The article (Fig. 7): the \
             grid's accuracy improves with finer cells; grids finer than 8 cm do not update in real time; MCL is \
             best between 1,000 and 5,000 samples, and grids need 4 cm to match it.\n",
            c.scenarios[0].map,
            self.noise * 100.0,
            c.scenarios[0].run.steps,
            c.angular_resolution_deg,
            c.selective_epsilon
        );
        let _ = writeln!(s, "| sensor | method | cells / samples | runs | mean error [cm] | time per update [ms] |");
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for r in rows {
            let what = match r.point.method {
                Method::Grid { resolution_cm } => format!("grid | {resolution_cm} cm"),
                Method::Mcl { particles } => format!("MCL | {particles}"),
            };
            let name = sensor_name(r.point.sensor);
            let _ =
                writeln!(s, "| {name} | {what} | {} | {:.1} ± {:.1} | {:.2} |", r.runs, r.error, r.ci95, r.median_ms);
        }
        s
    }

    /// Fig. 7's findings, per sensor: finer grids are more accurate and slower, and MCL with 1,000 samples (or the m
    /// nearest to it) is at least as accurate as the finest grid while updating faster.
    fn checks(&self, rows: &[Row]) -> Vec<Check> {
        let c = &self.config;
        let mut checks = Vec::new();
        let (Some(fine), Some(coarse), Some(&m)) = (
            c.resolutions_cm.iter().copied().min_by(f64::total_cmp),
            c.resolutions_cm.iter().copied().max_by(f64::total_cmp),
            c.particles.iter().min_by_key(|&&m| m.abs_diff(1000)),
        ) else {
            return checks;
        };
        for sc in &c.scenarios {
            let name = sensor_name(sc.sensor);
            let find = |method: Method| rows.iter().find(|r| r.point.sensor == sc.sensor && r.point.method == method);
            let (Some(f), Some(co), Some(mcl)) = (
                find(Method::Grid { resolution_cm: fine }),
                find(Method::Grid { resolution_cm: coarse }),
                find(Method::Mcl { particles: m }),
            ) else {
                continue;
            };
            if fine < coarse {
                checks.push(Check {
                    what: format!("{name}: the {fine} cm grid is more accurate than the {coarse} cm grid"),
                    holds: f.error < co.error,
                    detail: format!("{:.1} vs {:.1} cm", f.error, co.error),
                });
                checks.push(Check {
                    what: format!("{name}: the {fine} cm grid takes longer per update than the {coarse} cm grid"),
                    holds: f.median_ms > co.median_ms,
                    detail: format!("{:.2} vs {:.2} ms", f.median_ms, co.median_ms),
                });
            }
            checks.push(Check {
                what: format!("{name}: MCL with {m} samples is at least as accurate as the {fine} cm grid"),
                holds: mcl.error <= f.error,
                detail: format!("{:.1} vs {:.1} cm", mcl.error, f.error),
            });
            checks.push(Check {
                what: format!("{name}: MCL with {m} samples updates faster than the {fine} cm grid"),
                holds: mcl.median_ms < f.median_ms,
                detail: format!("{:.2} vs {:.2} ms", mcl.median_ms, f.median_ms),
            });
        }
        checks
    }
}
