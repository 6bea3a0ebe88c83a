//! `ceiling`: the article's Figs. 19 and 20 in simulation — vision-only localisation under a ceiling mosaic, with
//! occluded images and an injected odometry jump, for MCL, MCL with random samples and Mixture-MCL (and the other
//! baselines). Reported like the kidnap experiments ([`super::kidnap`]), with a `time_s` column.

use super::ExperimentArgs;
use super::kidnap::{KidnapSetup, run_kidnap};
use crate::runner::point_hash;
use anyhow::{Result, bail};
use mcl_filter::seeded_for;
use mcl_scenarios::ceiling::{self, CeilingScenarioConfig};

/// Runs the ceiling experiment.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    args.validate()?;
    let mut cfg = CeilingScenarioConfig::default();
    if let Some(map) = &args.map {
        if map != "museum" {
            bail!("--map for the ceiling experiment needs a mosaic registered to it; only the built-in museum has one");
        }
        cfg.map = map.clone();
    }
    if args.noise.is_some() {
        bail!("the ceiling experiment has no noise level; its camera noise is fixed (σ = {})", cfg.camera.sigma);
    }
    if let Some(start) = args.start {
        cfg.run.start = start;
    }
    if args.quick {
        cfg.run.steps = 120;
        cfg.run.odometry_jump = Some((60, [3.0, 1.0, 60f64.to_radians()]));
        cfg.route.waypoints = 6;
    }
    let jump_after = cfg.run.odometry_jump.map_or(cfg.run.steps / 2, |(t, _)| t);
    let world = ceiling::build(&cfg)?;
    let mut algorithms_note = String::new();
    if args.algorithms.is_none() {
        algorithms_note = " (MCL, MCL + random samples, Mixture-MCL, Augmented MCL, Sensor Resetting)".into();
    }
    let dt = cfg.seconds_per_step;
    let setup = KidnapSetup {
        name: "ceiling",
        heading: "vision-only localisation under a ceiling, with an odometry jump",
        title: format!("Ceiling camera, odometry jump at {:.0} s (museum, simulated)", jump_after as f64 * dt),
        description: format!(
            "A robot on a {:.0} m route under the museum ceiling mosaic, one image every {dt} s, seeing only the mean \
             brightness of a {}×{}-pixel window (σ = {}, {:.0}% occluded images); it starts {}. After {:.0} s the \
             odometry reports a spurious jump of 3 m and 60° (§6.3). The article (Fig. 20, one real run of 4,000 s): \
             plain MCL does not recover from the jump, Mixture-MCL does, and MCL with random samples does about as \
             well as Mixture-MCL{algorithms_note}.",
            world.route.length(),
            cfg.camera.window_px,
            cfg.camera.window_px,
            cfg.camera.sigma,
            cfg.camera.z_occlusion * 100.0,
            match cfg.run.start {
                mcl_scenarios::map_world::StartKind::Uniform => "uniform over the free space",
                mcl_scenarios::map_world::StartKind::Known => "at its true pose",
            },
            jump_after as f64 * dt
        ),
        steps: cfg.run.steps,
        kidnap_after: jump_after,
        default_runs: 100,
        quick_runs: 3,
        default_tuning_runs: Some(10),
        scenario: serde_json::to_value(&cfg)?,
        // A localised filter's mean likelihood is p(o | x) ≈ 1/(σ√2π) ≈ e²; thresholds below it.
        reset_log_thresholds: vec![-4.0, -2.0, -1.0, 0.0, 0.5, 1.0, 1.5],
        seconds_per_step: Some(dt),
    };
    run_kidnap(args, &setup, |params, key, r, master| {
        let w = world.simulate(&mut seeded_for(master, point_hash("world"), r))?;
        Ok(world.run_filter(params, &w, seeded_for(master, point_hash(key), r))?)
    })
}
