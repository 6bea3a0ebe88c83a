//! The same seed gives bit-identical particle sets and reports with 1 and 2 rayon threads, for every algorithm and
//! resampling scheme (random streams per chunk of particles, never per thread; reductions in chunk
//! order).

mod common;
use common::*;
use mcl_filter::{
    Algorithm, DualApproach, FilterParams, ParticleFilter, ResampleMethod, StepContext, StepReport, StepTiming, seeded,
};
use mcl_geometry::Pose2;

/// Runs 8 steps (with a kidnapping after the fourth, so recovery paths run) and returns the final set's bits and
/// the reports without their timing.
fn run(params: &FilterParams) -> (Vec<[u64; 4]>, Vec<StepReport>) {
    run_seeded(params, 17)
}

fn run_seeded(params: &FilterParams, seed: u64) -> (Vec<[u64; 4]>, Vec<StepReport>) {
    let toy = Toy::new([0.05, 0.05, 0.02], [0.1, 0.1, 0.05]);
    let ctx = StepContext::new(&toy.motion, &toy.sensor, &toy.uniform, arena()).with_dual(&toy.dual);
    let mut filter = ParticleFilter::new(params.validate().unwrap(), seed);
    filter.init_gaussian(Pose2::new(3.0, 3.0, 0.0), 0.5, 0.2).unwrap();
    let mut world = seeded(18);
    let mut truth = Pose2::new(3.0, 3.0, 0.0);
    let u = [0.2, 0.1, 0.01];
    let mut reports = Vec::new();
    for step in 0..8 {
        truth = Pose2::new(truth.x + u[0], truth.y + u[1], truth.theta + u[2]);
        if step == 4 {
            truth = Pose2::new(9.0, 8.0, 2.0);
        }
        let o = toy.sensor.simulate(&truth, &mut world);
        let mut r = filter.step(&ctx, &u, &o).unwrap();
        r.timing = StepTiming::default();
        reports.push(r);
    }
    let set = filter.particles();
    (pose_bits(set.poses(), set.log_weights()), reports)
}

fn with_threads<T: Send>(k: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(k).build().unwrap().install(f)
}

fn check(name: &str, params: FilterParams) {
    let one = with_threads(1, || run(&params));
    let two = with_threads(2, || run(&params));
    assert_eq!(one.0.len(), two.0.len(), "{name}: particle counts differ");
    assert!(one.0 == two.0, "{name}: particle sets differ between 1 and 2 threads");
    assert_eq!(one.1, two.1, "{name}: reports differ");
}

fn base(algorithm: Algorithm) -> FilterParams {
    FilterParams {
        algorithm,
        particles: 3000, // six chunks of 512
        min_particles: 600,
        max_particles: 4000,
        sensor_reset_log_threshold: 3.0,
        random_fraction: 0.1,
        ..Default::default()
    }
}

#[test]
fn every_algorithm_is_identical_on_one_and_two_threads() {
    for a in Algorithm::ALL {
        check(a.name(), base(a));
    }
    check("mixture, approach 1", FilterParams { dual_approach: Some(DualApproach::One), ..base(Algorithm::Mixture) });
    check("mixture + kld", FilterParams { kld: true, ..base(Algorithm::Mixture) });
    check("mixture, selective resampling", FilterParams { resample_threshold: 0.5, ..base(Algorithm::Mixture) });
    check("mixture2, selective resampling", FilterParams { resample_threshold: 0.5, ..base(Algorithm::Mixture2) });
    // The any-time mode is reproducible only when the budget is not what stops it: here min = max.
    check(
        "any-time at its maximum",
        FilterParams {
            anytime_budget_us: Some(1.0),
            min_particles: 3000,
            max_particles: 3000,
            ..base(Algorithm::Mixture)
        },
    );
}

#[test]
fn every_resampling_scheme_is_identical_on_one_and_two_threads() {
    for m in ResampleMethod::ALL {
        check(m.name(), FilterParams { resample_method: m, ..base(Algorithm::Mcl) });
    }
}

#[test]
fn the_seed_matters() {
    // The comparison above is not trivially true: another filter seed gives another set.
    let p = base(Algorithm::Mixture);
    assert_ne!(run_seeded(&p, 17).0, run_seeded(&p, 99).0);
}
