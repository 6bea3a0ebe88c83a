//! The likelihood scale of a localised filter, from which sensor resetting's thresholds are set, is measured on
//! runs without the scenario's kidnapping, odometry jump or failures.

use mcl_scenarios::ceiling::{self, CeilingScenarioConfig};
use mcl_scenarios::map_world::{OdometryFailures, RunConfig};

#[test]
fn the_localised_likelihood_ignores_kidnapping_jumps_and_failures() {
    let base = CeilingScenarioConfig {
        run: RunConfig { steps: 60, odometry_jump: None, ..RunConfig::default() },
        ..CeilingScenarioConfig::default()
    };
    let quiet = ceiling::build(&base).unwrap().localised_log_likelihood(2, 5).unwrap();
    assert!(quiet.is_finite());
    let failures = OdometryFailures { rate_per_m: 0.5, translation_m: [1.0, 3.0], max_rotation_deg: 180.0 };
    for run in [
        RunConfig { kidnap_after: Some(10), ..base.run.clone() },
        RunConfig { odometry_jump: Some((10, [3.0, 1.0, 1.0])), ..base.run.clone() },
        RunConfig { odometry_failures: Some(failures), ..base.run.clone() },
    ] {
        let world = ceiling::build(&CeilingScenarioConfig { run, ..base.clone() }).unwrap();
        assert_eq!(world.localised_log_likelihood(2, 5).unwrap(), quiet);
        // The runs themselves do have the disturbance: the odometry of some step departs from the truth's motion.
        let w = world.simulate(&mut mcl_filter::seeded(5)).unwrap();
        let off = (0..w.odometry.len()).any(|t| {
            let true_step = w.truth[t].between(&w.truth[t + 1]);
            let odom_step = w.odometry[t].relative();
            (true_step.x - odom_step.x).hypot(true_step.y - odom_step.y) > 0.5
        });
        assert!(off, "the disturbance shows in the simulated run");
    }
}
