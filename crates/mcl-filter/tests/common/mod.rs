//! Shared helpers of the integration tests: the toy system's exact posterior (a Kalman filter per component) and a
//! driver that runs a filter against it.

#![allow(dead_code)]

use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
use mcl_filter::{
    Algorithm, BackwardMotion, DualApproach, FilterParams, MotionDensity, MotionModel, ParticleFilter, Poses, PosesMut,
    Rng, StepContext, UniformBox, mean_and_covariance, seeded_for,
};
use mcl_geometry::Pose2;
use mcl_geometry::PoseBox;

/// Process noise of the posterior tests: q = (0.3 m, 0.3 m, 0.1 rad).
pub const Q: [f64; 3] = [0.3, 0.3, 0.1];
/// Sensor noise: r = q / 3 (R = Q / 9), an informative sensor.
pub const R: [f64; 3] = [0.1, 0.1, 0.1 / 3.0];
/// Initial belief: N(μ₀, diag(P₀)).
pub const MU0: [f64; 3] = [3.0, 4.0, 0.2];
/// Initial standard deviations.
pub const STD0: [f64; 3] = [0.5, 0.5, 0.1];
/// The control of every step.
pub const U: [f64; 3] = [0.5, 0.2, 0.02];

/// The arena the trees and uniform proposals cover.
pub fn arena() -> PoseBox {
    PoseBox::planar(-2.0, 14.0, -2.0, 14.0)
}

/// The exact posterior of the toy system: independent scalar Kalman filters for x, y, θ.
#[derive(Clone, Copy, Debug)]
pub struct Kalman {
    pub mean: [f64; 3],
    pub var: [f64; 3],
}

impl Kalman {
    pub fn new(mean: [f64; 3], std: [f64; 3]) -> Self {
        Self { mean, var: std.map(|s| s * s) }
    }

    pub fn predict(&mut self, u: &[f64; 3], q: &[f64; 3]) {
        for k in 0..3 {
            self.mean[k] += u[k];
            self.var[k] += q[k] * q[k];
        }
    }

    pub fn correct(&mut self, o: &[f64; 3], r: &[f64; 3]) {
        for k in 0..3 {
            let gain = self.var[k] / (self.var[k] + r[k] * r[k]);
            self.mean[k] += gain * (o[k] - self.mean[k]);
            self.var[k] *= 1.0 - gain;
        }
    }
}

/// The toy models of the posterior tests.
pub struct Toy {
    pub motion: ToyMotion,
    pub sensor: ToySensor,
    pub dual: ToyDual,
    pub uniform: UniformBox,
}

impl Toy {
    pub fn new(q: [f64; 3], r: [f64; 3]) -> Self {
        Self {
            motion: ToyMotion::new(q).unwrap(),
            sensor: ToySensor::new(r).unwrap(),
            dual: ToyDual::new(r).unwrap(),
            uniform: UniformBox::new(arena()).unwrap(),
        }
    }
}

/// A motion model that forgets its density: `log p(x′ | x, a) = 0` everywhere. With dual approach 1 this drops the
/// prior factor of the dual weights, a deliberately wrong weighting.
pub struct ForgetfulMotion(pub ToyMotion);

impl MotionModel for ForgetfulMotion {
    type Action = [f64; 3];
    fn sample(&self, a: &[f64; 3], poses: PosesMut<'_>, rng: &mut Rng) {
        self.0.sample(a, poses, rng)
    }
}

impl MotionDensity for ForgetfulMotion {
    fn log_density(&self, _to: &Pose2, _from: &Pose2, _a: &[f64; 3]) -> f64 {
        0.0
    }
}

impl BackwardMotion for ForgetfulMotion {
    fn sample_backward(&self, to: &Pose2, a: &[f64; 3], rng: &mut Rng) -> Pose2 {
        self.0.sample_backward(to, a, rng)
    }
}

/// Normalised errors of one filter against the Kalman posterior, accumulated over components, steps and runs.
#[derive(Clone, Copy, Debug, Default)]
pub struct Errors {
    /// Σ ((m̂ − μ) / σ)².
    pub mean_sq: f64,
    /// Σ ((v̂ − σ²) / σ²)².
    pub var_sq: f64,
    /// Number of terms.
    pub count: usize,
    /// Smallest effective sample size seen.
    pub min_ess: f64,
}

impl Errors {
    pub fn rms_mean(&self) -> f64 {
        (self.mean_sq / self.count as f64).sqrt()
    }
    pub fn rms_var(&self) -> f64 {
        (self.var_sq / self.count as f64).sqrt()
    }
}

/// Parameters of `algorithm` with `m` particles (and an optional dual approach override).
pub fn params(algorithm: Algorithm, approach: Option<DualApproach>, m: usize) -> FilterParams {
    FilterParams { algorithm, dual_approach: approach, particles: m, ..Default::default() }
}

/// Runs `runs` independent runs of `steps` steps and compares every posterior with the Kalman filter's.
pub fn compare<M: MotionDensity<Action = [f64; 3]> + BackwardMotion>(
    params: &FilterParams,
    motion: &M,
    toy: &Toy,
    steps: usize,
    runs: u64,
    seed: u64,
) -> Errors {
    let config = params.validate().unwrap();
    let ctx = StepContext::new(motion, &toy.sensor, &toy.uniform, arena()).with_dual(&toy.dual);
    let mut errors = Errors { min_ess: f64::INFINITY, ..Default::default() };
    for run in 0..runs {
        let mut world = seeded_for(seed, 0, run);
        let mut filter = ParticleFilter::with_rng(config.clone(), seeded_for(seed, 1, run));
        let mut kf = Kalman::new(MU0, STD0);
        // The truth starts as a draw from the initial belief, as the Kalman filter assumes.
        let init = mcl_filter::GaussianProposal::new(Pose2::new(MU0[0], MU0[1], MU0[2]), STD0).unwrap();
        let mut truth = mcl_filter::Proposal::sample(&init, &mut world);
        filter.init_gaussian(Pose2::new(MU0[0], MU0[1], MU0[2]), STD0[0], STD0[2]).unwrap();
        for _ in 0..steps {
            let mut t = [truth.x];
            let mut ty = [truth.y];
            let mut tt = [truth.theta];
            toy.motion.sample(&U, PosesMut::new(&mut t, &mut ty, &mut tt), &mut world);
            truth = Pose2::new(t[0], ty[0], tt[0]);
            let o = toy.sensor.simulate(&truth, &mut world);
            kf.predict(&U, &toy.motion.std());
            kf.correct(&o, &toy.sensor.std());
            let report = filter.step(&ctx, &U, &o).unwrap();
            errors.min_ess = errors.min_ess.min(report.ess);
            let (mean, cov) = mean_and_covariance(filter.particles()).unwrap();
            let m = [mean.x, mean.y, mean.theta];
            for k in 0..3 {
                let sd = kf.var[k].sqrt();
                errors.mean_sq += ((m[k] - kf.mean[k]) / sd).powi(2);
                errors.var_sq += ((cov[k][k] - kf.var[k]) / kf.var[k]).powi(2);
                errors.count += 1;
            }
        }
    }
    errors
}

/// Poses of a set, for comparisons.
pub fn pose_bits(p: Poses<'_>, w: &[f64]) -> Vec<[u64; 4]> {
    (0..p.len()).map(|i| [p.x[i].to_bits(), p.y[i].to_bits(), p.theta[i].to_bits(), w[i].to_bits()]).collect()
}
