//! `laser-kidnap` and `sonar-kidnap`: §6.2 in simulation — a laser (or sonar) robot on a route through a map, with
//! learned dual samplers, localising globally and then kidnapped to a random point of its route, for MCL, MCL with
//! random samples, Mixture-MCL, Augmented MCL and Sensor Resetting. Reported as the landmark `kidnap` experiment
//! is ([`super::kidnap`]).

use super::ExperimentArgs;
use super::kidnap::{KidnapSetup, run_kidnap};
use crate::runner::point_hash;
use anyhow::{Result, bail};
use mcl_filter::seeded_for;
use mcl_scenarios::map_world::StartKind;
use mcl_scenarios::range::{RangeScenarioConfig, RangeSensor};

const STEPS: usize = 200;
const KIDNAP_AFTER: usize = 100;
const DEFAULT_NOISE: f64 = 0.1;

/// Runs `laser-kidnap` (`sensor` = laser) or `sonar-kidnap`.
pub fn run(args: &ExperimentArgs, sensor: RangeSensor) -> Result<()> {
    args.validate()?;
    let name = match sensor {
        RangeSensor::Laser => "laser-kidnap",
        RangeSensor::Sonar => "sonar-kidnap",
    };
    let noise = match args.noise.as_deref() {
        None => DEFAULT_NOISE,
        Some([p]) => *p,
        Some(_) => bail!("{name} takes one noise level (--noise P)"),
    };
    let mut cfg = RangeScenarioConfig::new(sensor, noise);
    if let Some(map) = &args.map {
        cfg.map = map.clone();
    }
    let (steps, kidnap_after) = if args.quick { (80, 40) } else { (STEPS, KIDNAP_AFTER) };
    cfg.run.steps = steps;
    cfg.run.kidnap_after = Some(kidnap_after);
    if let Some(start) = args.start {
        cfg.run.start = start;
    }
    if args.quick {
        cfg.training_scans = 20_000;
        cfg.table_bins = 90;
        cfg.route.waypoints = 6;
    }
    let world = super::common::range_world(&cfg, &args.cache_dir(name))?;
    // Sensor resetting's thresholds on this sensor's likelihood scale: below the median log mean likelihood of a
    // localised filter by 2 … 160 nats.
    let localised = world.localised_log_likelihood(2, args.seed)?;
    let reset_log_thresholds = [2.0, 5.0, 10.0, 20.0, 40.0, 80.0, 160.0].iter().map(|d| localised - d).collect();
    let what = match sensor {
        RangeSensor::Laser => format!("a {}-beam laser", cfg.laser_beams),
        RangeSensor::Sonar => "a ring of 12 sonars".to_string(),
    };
    let setup = KidnapSetup {
        name,
        heading: "the kidnapped robot problem",
        title: format!(
            "Kidnapped {} robot after step {kidnap_after} (map {}, {:.0}% noise)",
            match sensor {
                RangeSensor::Laser => "laser",
                RangeSensor::Sonar => "sonar",
            },
            cfg.map,
            noise * 100.0
        ),
        description: format!(
            "A robot with {what} at {:.0}% noise (σ_hit = {:.0} cm) on a {:.0} m route through the `{}` map, \
             starting {} with a learned dual sampler ({:?} features, {} training scans); after step {kidnap_after} it is teleported to a uniformly random point of its route. \
             The article (§6.2, the Minerva laser data): Mixture-MCL recovers from kidnapping faster than MCL, even \
             with random samples.",
            noise * 100.0,
            noise * 100.0,
            world.route.length(),
            cfg.map,
            match cfg.run.start {
                StartKind::Uniform => "from uniform over the free space (global localisation)",
                StartKind::Known => "from the true pose (tracking)",
            },
            cfg.features,
            cfg.training_scans
        ),
        steps,
        kidnap_after,
        default_runs: 200,
        quick_runs: 3,
        default_tuning_runs: Some(20),
        scenario: serde_json::to_value(&cfg)?,
        reset_log_thresholds,
        seconds_per_step: None,
    };
    run_kidnap(args, &setup, |params, key, r, master| {
        let w = world.simulate(&mut seeded_for(master, point_hash("world"), r))?;
        Ok(world.run_filter(params, &w, seeded_for(master, point_hash(key), r))?)
    })
}
