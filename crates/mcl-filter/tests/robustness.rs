//! Degenerate data is reported, not a panic: zero, NaN and −∞ likelihoods, a dual sampler with nothing to propose,
//! particles off the map, extreme likelihood scales. And the filter recovers afterwards.

mod common;
use common::*;
use mcl_filter::toy::{ToyDual, ToySensor};
use mcl_filter::{
    Algorithm, DualSampler, DualWeighting, FilterParams, ParticleFilter, Poses, Recovery, Rng, SensorModel,
    StepContext, StepError, mean_and_covariance, seeded,
};
use mcl_geometry::Pose2;

/// A reading that may be broken.
#[derive(Clone, Copy, Debug)]
enum Reading {
    Good([f64; 3]),
    /// The model returns −∞ for every pose (a reading it cannot explain).
    Impossible,
    /// The model returns NaN for every pose.
    Garbage,
}

/// The toy sensor, shifted by `offset` in log space (laser likelihoods are e^-300 and below), with broken readings,
/// and returning −∞ for poses off the "map" x ≥ `map_min_x`.
struct Faulty {
    toy: ToySensor,
    offset: f64,
    map_min_x: f64,
}

impl SensorModel for Faulty {
    type Reading = Reading;
    type Prepared = Reading;
    fn prepare(&self, r: &Reading) -> Reading {
        *r
    }
    fn log_likelihoods(&self, r: &Reading, poses: Poses<'_>, out: &mut [f64]) {
        match r {
            Reading::Good(o) => {
                self.toy.log_likelihoods(o, poses, out);
                for (i, l) in out.iter_mut().enumerate() {
                    *l = if poses.x[i] < self.map_min_x { f64::NEG_INFINITY } else { *l + self.offset };
                }
            }
            Reading::Impossible => out.fill(f64::NEG_INFINITY),
            Reading::Garbage => out.fill(f64::NAN),
        }
    }
}

/// The exact toy dual for good readings; nothing to propose for broken ones.
struct FaultyDual(ToyDual);

impl DualSampler for FaultyDual {
    type Reading = Reading;
    type Prepared = [f64; 3];
    fn prepare(&self, r: &Reading) -> Option<[f64; 3]> {
        match r {
            Reading::Good(o) => self.0.prepare(o),
            _ => None,
        }
    }
    fn sample(&self, o: &[f64; 3], rng: &mut Rng) -> Pose2 {
        self.0.sample(o, rng)
    }
    fn log_density(&self, o: &[f64; 3], pose: &Pose2) -> Option<f64> {
        self.0.log_density(o, pose)
    }
}

/// A dual sampler that does not know its density.
struct Densityless(ToyDual);

impl DualSampler for Densityless {
    type Reading = Reading;
    type Prepared = [f64; 3];
    fn prepare(&self, r: &Reading) -> Option<[f64; 3]> {
        FaultyDual(self.0).prepare(r)
    }
    fn sample(&self, o: &[f64; 3], rng: &mut Rng) -> Pose2 {
        self.0.sample(o, rng)
    }
    fn log_density(&self, _o: &[f64; 3], _pose: &Pose2) -> Option<f64> {
        None
    }
}

const NOISE_Q: [f64; 3] = [0.05, 0.05, 0.02];
const NOISE_R: [f64; 3] = [0.2, 0.2, 0.1];

struct World {
    toy: Toy,
    sensor: Faulty,
    dual: FaultyDual,
}

fn world(offset: f64) -> World {
    let toy = Toy::new(NOISE_Q, NOISE_R);
    let sensor = Faulty { toy: toy.sensor, offset, map_min_x: -1.0 };
    let dual = FaultyDual(toy.dual);
    World { toy, sensor, dual }
}

fn error_to(filter: &ParticleFilter, truth: &Pose2) -> f64 {
    mean_and_covariance(filter.particles()).unwrap().0.distance(truth)
}

#[test]
fn broken_readings_are_reported_and_the_filter_recovers() {
    for algorithm in [Algorithm::Mcl, Algorithm::Mixture, Algorithm::SensorResetting, Algorithm::Augmented] {
        let w = world(0.0);
        let ctx = StepContext::new(&w.toy.motion, &w.sensor, &w.toy.uniform, arena()).with_dual(&w.dual);
        let params = FilterParams {
            algorithm,
            particles: 2000,
            max_degenerate_steps: 3,
            sensor_reset_log_threshold: -5.0,
            ..Default::default()
        };
        let mut filter = ParticleFilter::new(params.validate().unwrap(), 1);
        let truth = Pose2::new(5.0, 5.0, 0.3);
        filter.init_gaussian(truth, 0.3, 0.1).unwrap();
        let mut rng = seeded(2);
        let good = |rng: &mut Rng| Reading::Good(w.toy.sensor.simulate(&truth, rng));
        // Tracking works.
        for _ in 0..3 {
            let r = filter.step(&ctx, &[0.0; 3], &good(&mut rng)).unwrap();
            assert!(!r.degenerate);
        }
        // Two broken readings: degenerate, the prior weights are kept, and the set is not re-initialised yet.
        for bad in [Reading::Impossible, Reading::Garbage] {
            let r = filter.step(&ctx, &[0.0; 3], &bad).unwrap();
            assert!(r.degenerate, "{algorithm}: {bad:?}");
            assert_eq!(r.recovery, Recovery::KeptPrior, "{algorithm}: {bad:?}");
            assert_eq!(r.log_mean_weight, f64::NEG_INFINITY);
            assert_eq!(r.n_zero_weights, r.n_particles);
            if matches!(bad, Reading::Garbage) {
                assert_eq!(r.n_invalid_likelihoods, r.n_particles);
            }
            if algorithm.default_dual_approach().is_some() {
                assert!(r.dual_unavailable && r.n_dual == 0);
            }
            assert!(filter.particles().log_weights().iter().all(|w| w.is_finite()));
            assert!(error_to(&filter, &truth) < 0.3, "{algorithm}: kept prior is still near the truth");
        }
        // The third consecutive one re-initialises from the uniform proposal.
        let r = filter.step(&ctx, &[0.0; 3], &Reading::Impossible).unwrap();
        assert_eq!(r.recovery, Recovery::Reinitialized, "{algorithm}");
        assert!(error_to(&filter, &truth) > 1.0, "{algorithm}: the set is spread again");
        // Good readings bring it back.
        for _ in 0..25 {
            let r = filter.step(&ctx, &[0.0; 3], &good(&mut rng)).unwrap();
            assert!(r.ess > 0.0);
        }
        let e = error_to(&filter, &truth);
        assert!(e < 0.3, "{algorithm}: error {e} after recovery");
    }
}

#[test]
fn particles_off_the_map_get_zero_weight() {
    let w = world(0.0);
    let sensor = Faulty { toy: w.toy.sensor, offset: 0.0, map_min_x: 5.0 };
    let ctx = StepContext::new(&w.toy.motion, &sensor, &w.toy.uniform, arena());
    let params = FilterParams { particles: 1000, resample_threshold: 0.0, ..Default::default() };
    let mut filter = ParticleFilter::new(params.validate().unwrap(), 3);
    filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.5, 0.1).unwrap();
    let r = filter.step(&ctx, &[0.0; 3], &Reading::Good([5.5, 5.0, 0.0])).unwrap();
    assert!(!r.degenerate);
    let set = filter.particles();
    for i in 0..set.len() {
        if set.pose(i).x < 5.0 {
            assert_eq!(set.log_weights()[i], f64::NEG_INFINITY);
        }
    }
    assert!(r.n_zero_weights > 200 && r.n_zero_weights < 800, "{}", r.n_zero_weights);
    assert_eq!(r.n_invalid_likelihoods, 0);
}

#[test]
fn tiny_likelihoods_are_handled_in_log_space() {
    // e^-2000 underflows any linear computation; the filter must give the same posterior as without the offset.
    let shifted = world(-2000.0);
    let plain = world(0.0);
    let run = |w: &World| {
        let ctx = StepContext::new(&w.toy.motion, &w.sensor, &w.toy.uniform, arena()).with_dual(&w.dual);
        let params = FilterParams { algorithm: Algorithm::Augmented, particles: 1000, ..Default::default() };
        let mut filter = ParticleFilter::new(params.validate().unwrap(), 4);
        filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
        let mut rng = seeded(5);
        let mut reports = Vec::new();
        for _ in 0..5 {
            let o = w.toy.sensor.simulate(&Pose2::new(5.0, 5.0, 0.0), &mut rng);
            reports.push(filter.step(&ctx, &[0.0; 3], &Reading::Good(o)).unwrap());
        }
        (mean_and_covariance(filter.particles()).unwrap().0, reports)
    };
    let (a, ra) = run(&shifted);
    let (b, rb) = run(&plain);
    assert!(a.distance(&b) < 1e-9, "{a:?} vs {b:?}");
    for (x, y) in ra.iter().zip(&rb) {
        assert!(!x.degenerate);
        assert!((x.log_mean_weight - (y.log_mean_weight - 2000.0)).abs() < 1e-6);
        assert!((x.injection_probability - y.injection_probability).abs() < 1e-9);
    }
}

#[test]
fn weights_carry_over_without_resampling() {
    // With selective resampling and an uninformative sensor the ESS stays high, so no resampling happens and each
    // weight is the old one plus the log-likelihood.
    let toy = Toy::new(NOISE_Q, [50.0, 50.0, 3.0]);
    let ctx = StepContext::new(&toy.motion, &toy.sensor, &toy.uniform, arena());
    let params = FilterParams { particles: 600, resample_threshold: 0.5, ..Default::default() };
    let mut filter = ParticleFilter::new(params.validate().unwrap(), 6);
    filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
    let o1 = [5.0, 5.0, 0.0];
    filter.step(&ctx, &[0.0; 3], &o1).unwrap();
    let before = filter.particles().clone();
    let o2 = [6.0, 5.0, 0.0];
    let r = filter.step(&ctx, &[0.0; 3], &o2).unwrap();
    assert!(!r.resampled);
    assert!(r.ess_before_resampling > 300.0);
    // Recompute the posterior weights by hand from the propagated poses.
    let after = filter.particles();
    let mut ll = vec![0.0; after.len()];
    toy.sensor.log_likelihoods(&o2, after.poses(), &mut ll);
    let raw: Vec<f64> = before.log_weights().iter().zip(&ll).map(|(w, l)| w + l).collect();
    let lse = mcl_filter::log_sum_exp(&raw);
    for (got, want) in after.log_weights().iter().zip(&raw) {
        assert!((got - (want - lse)).abs() < 1e-9);
    }
}

#[test]
fn a_dual_sampler_with_nothing_to_propose_falls_back_to_regular_samples() {
    let w = world(0.0);
    let ctx = StepContext::new(&w.toy.motion, &w.sensor, &w.toy.uniform, arena()).with_dual(&w.dual);
    let params = FilterParams { algorithm: Algorithm::Dual, particles: 500, ..Default::default() };
    let mut filter = ParticleFilter::new(params.validate().unwrap(), 7);
    filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
    let r = filter.step(&ctx, &[0.0; 3], &Reading::Good([5.0, 5.0, 0.0])).unwrap();
    assert_eq!((r.n_dual, r.n_regular, r.dual_unavailable), (500, 0, false));
    // A NaN reading: the toy dual proposes nothing, the sensor gives NaN: regular samples, degenerate.
    let r = filter.step(&ctx, &[0.0; 3], &Reading::Good([f64::NAN, 5.0, 0.0])).unwrap();
    assert!(r.dual_unavailable);
    assert_eq!((r.n_dual, r.n_regular), (0, 500));
    assert!(r.degenerate);
    assert_eq!(r.n_invalid_likelihoods, 500);
}

#[test]
fn misuse_is_an_error_and_leaves_the_set_unchanged() {
    let w = world(0.0);
    let no_dual = StepContext::new(&w.toy.motion, &w.sensor, &w.toy.uniform, arena());
    let good = Reading::Good([5.0, 5.0, 0.0]);
    let mixture = FilterParams { algorithm: Algorithm::Mixture, particles: 100, ..Default::default() };
    let mut filter = ParticleFilter::new(mixture.validate().unwrap(), 8);
    assert_eq!(filter.step(&no_dual, &[0.0; 3], &good), Err(StepError::NotInitialized));
    filter.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
    let before = filter.particles().clone();
    assert_eq!(filter.step(&no_dual, &[0.0; 3], &good), Err(StepError::MissingDualSampler("mixture")));
    let flat = mcl_geometry::PoseBox::planar(0.0, 0.0, 0.0, 1.0);
    let bad_root = StepContext { root: flat, ..no_dual };
    assert!(matches!(filter.step(&bad_root, &[0.0; 3], &good), Err(StepError::BadRootBox(_))));
    let densityless = Densityless(w.dual.0);
    let ctx = no_dual.with_dual(&densityless);
    let per_sample = FilterParams { dual_weighting: DualWeighting::PerSample, ..mixture.clone() };
    let mut strict = ParticleFilter::new(per_sample.validate().unwrap(), 8);
    strict.init_gaussian(Pose2::new(5.0, 5.0, 0.0), 0.3, 0.1).unwrap();
    assert_eq!(strict.step(&ctx, &[0.0; 3], &good), Err(StepError::UnknownDualDensity));
    assert_eq!(filter.particles(), &before);
    // The default weighting falls back to the constant factor for such a sampler.
    let r = filter.step(&ctx, &[0.0; 3], &good).unwrap();
    assert_eq!(r.weighting, Some(mcl_filter::UsedWeighting::Constant(0.0)));
    assert!(matches!(filter.init_from_poses(&[]), Err(mcl_filter::InitError::Empty)));
    assert!(matches!(
        filter.init_from_poses(&[Pose2::IDENTITY, Pose2 { x: f64::NAN, y: 0.0, theta: 0.0 }]),
        Err(mcl_filter::InitError::NotFinite { index: 1, .. })
    ));
}
