//! Extreme parameters and hostile readings on the toy system, for every algorithm: parameters at the edges
//! of their ranges validate and run without a panic or a NaN (weights stay normalised, the set keeps its size
//! bounds), parameters past the edges are refused naming the field, and a robot outside the arena, readings no
//! particle explains (far away, ±∞, NaN) and a kidnapping are survived and recovered from where the algorithm can.

mod common;
use common::*;
use mcl_filter::{
    Algorithm, FilterParams, ParamsError, ParticleFilter, ResampleMethod, SensorModel, StepContext, StepReport,
    log_sum_exp, mean_and_covariance, seeded,
};
use mcl_geometry::Pose2;

const ALL: [Algorithm; 10] = [
    Algorithm::Mcl,
    Algorithm::Dual,
    Algorithm::Dual1,
    Algorithm::Dual2,
    Algorithm::Mixture,
    Algorithm::Mixture2,
    Algorithm::McLRandom,
    Algorithm::Augmented,
    Algorithm::SensorResetting,
    Algorithm::Kld,
];

const NOISE_Q: [f64; 3] = [0.05, 0.05, 0.02];
const NOISE_R: [f64; 3] = [0.2, 0.2, 0.1];

/// The set is finite, its log weights are normalised, and the report holds no NaN.
fn check(what: &str, filter: &ParticleFilter, r: &StepReport) {
    let set = filter.particles();
    let p = set.poses();
    assert!(p.x.iter().chain(p.y).chain(p.theta).all(|v| v.is_finite()), "{what}: a pose is not finite");
    let w = set.log_weights();
    assert!(w.iter().all(|w| !w.is_nan() && *w <= 1e-9), "{what}: a weight is NaN or above 1");
    let total = log_sum_exp(w);
    assert!(total.abs() < 1e-6, "{what}: weights sum to e^{total}");
    assert!(r.ess.is_finite() && r.ess >= 0.0 && r.ess <= set.len() as f64 * (1.0 + 1e-9), "{what}: {r:?}");
    assert!(!r.log_mean_weight.is_nan() && !r.injection_probability.is_nan(), "{what}: {r:?}");
    assert_eq!(r.n_particles, set.len(), "{what}");
}

/// Runs a filter through good readings, hostile ones, a kidnapping and good ones again; returns the final error.
fn ordeal(what: &str, params: &FilterParams, steps_after: usize) -> f64 {
    let toy = Toy::new(NOISE_Q, NOISE_R);
    let ctx = StepContext::new(&toy.motion, &toy.sensor, &toy.uniform, arena()).with_dual(&toy.dual);
    let config = params.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
    let mut filter = ParticleFilter::new(config, 21);
    let mut truth = Pose2::new(5.0, 5.0, 0.3);
    filter.init_gaussian(truth, 0.3, 0.1).unwrap();
    let mut rng = seeded(22);
    let bounds = |r: &StepReport| {
        if params.algorithm == Algorithm::Kld || params.kld {
            assert!(
                r.n_particles >= params.min_particles.min(params.max_particles)
                    && r.n_particles <= params.max_particles,
                "{what}: {} particles outside [{}, {}]",
                r.n_particles,
                params.min_particles,
                params.max_particles
            );
        } else {
            assert_eq!(r.n_particles, params.particles, "{what}");
        }
    };
    let step = |filter: &mut ParticleFilter, o: [f64; 3], phase: &str| {
        let r = filter.step(&ctx, &[0.0; 3], &o).unwrap_or_else(|e| panic!("{what}: {phase}: {e}"));
        check(&format!("{what}: {phase}"), filter, &r);
        bounds(&r);
    };
    for _ in 0..3 {
        step(&mut filter, toy.sensor.simulate(&truth, &mut rng), "tracking");
    }
    let hostile = [
        [1e6, -1e6, 0.0],
        [f64::INFINITY, 5.0, 0.3],
        [f64::NEG_INFINITY, f64::INFINITY, 0.0],
        [f64::NAN, f64::NAN, f64::NAN],
        [5.0, 5.0, f64::NAN],
        [1e300, 1e300, 1e300],
        [-1e-300, 1e-300, 0.0],
    ];
    for o in hostile {
        step(&mut filter, o, &format!("reading {o:?}"));
    }
    // The robot drives out of the arena (the uniform proposal cannot sample there) and back in.
    for k in 1..=6 {
        truth = Pose2::new(5.0 + 3.0 * k as f64, 5.0, 0.3);
        step(&mut filter, toy.sensor.simulate(&truth, &mut rng), "robot outside the arena");
    }
    // Kidnapped to the far corner, then good readings.
    truth = Pose2::new(10.0, 11.0, -2.0);
    for _ in 0..steps_after {
        step(&mut filter, toy.sensor.simulate(&truth, &mut rng), "after the kidnapping");
    }
    mean_and_covariance(filter.particles()).unwrap().0.distance(&truth)
}

fn base(algorithm: Algorithm) -> FilterParams {
    FilterParams {
        algorithm,
        particles: 800,
        random_fraction: 0.05,
        max_degenerate_steps: 2,
        sensor_reset_log_threshold: -6.0,
        min_particles: 200,
        max_particles: 3000,
        ..Default::default()
    }
}

#[test]
fn every_algorithm_survives_hostile_readings_and_those_that_can_recover_do() {
    for algorithm in ALL {
        let e = ordeal(&format!("{algorithm}"), &base(algorithm), 30);
        // Plain MCL and the pure dual filters have no way back from a kidnapping except re-initialisation after
        // degenerate steps, which the kidnapping does not cause; the others must find the robot again.
        let recovers = !matches!(algorithm, Algorithm::Mcl | Algorithm::Kld);
        if recovers {
            assert!(e < 0.5, "{algorithm}: error {e} after recovery");
        } else {
            assert!(e.is_finite(), "{algorithm}");
        }
    }
}

#[test]
fn parameters_at_the_edges_of_their_ranges_run() {
    let mut cases: Vec<(String, FilterParams)> = Vec::new();
    for algorithm in ALL {
        let b = base(algorithm);
        let mut add = |name: &str, p: FilterParams| cases.push((format!("{algorithm} {name}"), p));
        add("one particle", FilterParams { particles: 1, min_particles: 1, max_particles: 1, ..b.clone() });
        add("two particles", FilterParams { particles: 2, min_particles: 1, max_particles: 2, ..b.clone() });
        add("never resample", FilterParams { resample_threshold: 0.0, ..b.clone() });
        add("always resample", FilterParams { resample_threshold: 1.0, ..b.clone() });
        add("re-initialise after one degenerate step", FilterParams { max_degenerate_steps: 1, ..b.clone() });
        for method in [
            ResampleMethod::Multinomial,
            ResampleMethod::Stratified,
            ResampleMethod::ResidualSystematic,
            ResampleMethod::ResidualMultinomial,
        ] {
            add(&format!("{method:?}"), FilterParams { resample_method: method, particles: 7, ..b.clone() });
        }
        match algorithm {
            Algorithm::Mixture | Algorithm::Mixture2 => {
                add("phi 0", FilterParams { mixing_ratio: 0.0, ..b.clone() });
                add("phi 1", FilterParams { mixing_ratio: 1.0, ..b.clone() });
            }
            Algorithm::McLRandom => {
                add("random 0", FilterParams { random_fraction: 0.0, ..b.clone() });
                add("random 1", FilterParams { random_fraction: 1.0, ..b.clone() });
            }
            Algorithm::Augmented => {
                add(
                    "alphas tiny",
                    FilterParams { recovery_alpha_slow: 1e-12, recovery_alpha_fast: 2e-12, ..b.clone() },
                );
                add("alpha fast 1", FilterParams { recovery_alpha_slow: 0.5, recovery_alpha_fast: 1.0, ..b.clone() });
            }
            Algorithm::SensorResetting => {
                add("threshold huge", FilterParams { sensor_reset_log_threshold: 1e300, ..b.clone() });
                add("threshold tiny", FilterParams { sensor_reset_log_threshold: -1e300, ..b.clone() });
            }
            Algorithm::Kld => {
                add("epsilon tiny", FilterParams { pf_err: 1e-12, ..b.clone() });
                add("epsilon huge", FilterParams { pf_err: 1e12, ..b.clone() });
                add("confidence near 1", FilterParams { pf_z: 1.0 - 1e-15, ..b.clone() });
                add("confidence near 0", FilterParams { pf_z: 1e-15, ..b.clone() });
                add("bins tiny", FilterParams { kld_bin_xy: 1e-4, kld_bin_theta_deg: 1e-4, ..b.clone() });
                // So small that the bin count would not fit a u64: the histogram enlarges them until it does.
                add("bins tinier", FilterParams { kld_bin_xy: 1e-12, kld_bin_theta_deg: 1e-12, ..b.clone() });
                add("bins smallest", FilterParams { kld_bin_xy: 1e-300, kld_bin_theta_deg: 1e-300, ..b.clone() });
                add("bins huge", FilterParams { kld_bin_xy: 1e12, kld_bin_theta_deg: 1e12, ..b.clone() });
                add("min = max", FilterParams { min_particles: 300, max_particles: 300, ..b.clone() });
            }
            _ => {}
        }
    }
    let mut refused = Vec::new();
    for (name, p) in &cases {
        match p.validate() {
            Ok(_) => {
                let e = ordeal(name, p, 5);
                assert!(e.is_finite(), "{name}");
            }
            Err(e) => refused.push(format!("{name}: {e}")),
        }
    }
    // Every one of these is a legal value: none may be refused.
    assert!(refused.is_empty(), "legal extreme parameters refused:\n{}", refused.join("\n"));
}

#[test]
fn parameters_past_the_edges_are_refused_naming_the_field() {
    let b = base(Algorithm::Mixture);
    let bad: Vec<(&str, FilterParams)> = vec![
        ("particles", FilterParams { particles: 0, ..b.clone() }),
        ("max_degenerate_steps", FilterParams { max_degenerate_steps: 0, ..b.clone() }),
        ("mixing_ratio", FilterParams { mixing_ratio: 1.5, ..b.clone() }),
        ("mixing_ratio", FilterParams { mixing_ratio: -0.1, ..b.clone() }),
        ("mixing_ratio", FilterParams { mixing_ratio: f64::NAN, ..b.clone() }),
        ("resample_threshold", FilterParams { resample_threshold: 1.5, ..b.clone() }),
        ("resample_threshold", FilterParams { resample_threshold: f64::NAN, ..b.clone() }),
        ("random_fraction", FilterParams { algorithm: Algorithm::McLRandom, random_fraction: 2.0, ..b.clone() }),
        ("random_fraction", FilterParams { algorithm: Algorithm::McLRandom, random_fraction: -1.0, ..b.clone() }),
        (
            "recovery_alpha",
            FilterParams { algorithm: Algorithm::Augmented, recovery_alpha_slow: f64::NAN, ..b.clone() },
        ),
        ("recovery_alpha", FilterParams { algorithm: Algorithm::Augmented, recovery_alpha_fast: 1.5, ..b.clone() }),
        (
            "sensor_reset_log_threshold",
            FilterParams { algorithm: Algorithm::SensorResetting, sensor_reset_log_threshold: f64::NAN, ..b.clone() },
        ),
        ("pf_err", FilterParams { algorithm: Algorithm::Kld, pf_err: 0.0, ..b.clone() }),
        ("pf_err", FilterParams { algorithm: Algorithm::Kld, pf_err: f64::INFINITY, ..b.clone() }),
        ("pf_z", FilterParams { algorithm: Algorithm::Kld, pf_z: 1.0, ..b.clone() }),
        ("pf_z", FilterParams { algorithm: Algorithm::Kld, pf_z: 0.0, ..b.clone() }),
        ("kld_bin_xy", FilterParams { algorithm: Algorithm::Kld, kld_bin_xy: 0.0, ..b.clone() }),
        ("kld_bin_theta_deg", FilterParams { algorithm: Algorithm::Kld, kld_bin_theta_deg: -1.0, ..b.clone() }),
        ("particles", FilterParams { algorithm: Algorithm::Kld, min_particles: 0, max_particles: 0, ..b.clone() }),
    ];
    for (field, p) in bad {
        match p.validate() {
            Ok(_) => panic!("{field}: {p:?} validated"),
            Err(e) => {
                let text = e.to_string();
                let named = text.contains(field) || matches!(e, ParamsError::Combination(_));
                assert!(named, "{field}: the error does not name it: {text}");
            }
        }
    }
}

/// A sensor model that gives +∞ log-likelihood to a third of the poses (those with x above `split`) and a finite
/// value, or NaN, to the rest: what an overflowing density computation returns.
struct Overflowing {
    split: f64,
    rest: f64,
}

impl SensorModel for Overflowing {
    type Reading = ();
    type Prepared = ();
    fn prepare(&self, _r: &()) {}
    fn log_likelihoods(&self, _r: &(), poses: mcl_filter::Poses<'_>, out: &mut [f64]) {
        for (i, l) in out.iter_mut().enumerate() {
            *l = if poses.x[i] > self.split { f64::INFINITY } else { self.rest };
        }
    }
}

#[test]
fn a_sensor_that_gives_plus_infinity_is_not_a_nan() {
    // +∞ log-likelihoods must not become NaN weights (∞ − ∞) in the normalisation; the step either treats them as
    // invalid or keeps finite, normalised weights.
    let toy = Toy::new(NOISE_Q, NOISE_R);
    for rest in [-1.0, f64::NEG_INFINITY, f64::NAN] {
        for split in [5.1, f64::NEG_INFINITY] {
            let sensor = Overflowing { split, rest };
            let ctx = StepContext::new(&toy.motion, &sensor, &toy.uniform, arena());
            for algorithm in [Algorithm::Mcl, Algorithm::Augmented, Algorithm::McLRandom, Algorithm::Kld] {
                let mut filter = ParticleFilter::new(base(algorithm).validate().unwrap(), 31);
                filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
                for _ in 0..3 {
                    let r = filter.step(&ctx, &[0.0; 3], &()).unwrap();
                    check(&format!("{algorithm}: +inf above x = {split}, {rest} elsewhere"), &filter, &r);
                }
            }
        }
    }
}
