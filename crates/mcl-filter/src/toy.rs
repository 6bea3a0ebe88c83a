//! A linear-Gaussian toy system on poses (x, y, θ), for tests, examples and benchmarks: the filter's behaviour can be
//! checked against the exact posterior a Kalman filter gives.
//!
//! - Motion: `x′ = x + u + ε`, `ε ~ N(0, diag(q²))` per component (heading wrapped), so
//!   `p(x′ | x, u) = Πₖ N(x′ₖ − xₖ − uₖ; 0, qₖ²)` and `π(x′ | u) = ∫ p(x′ | x, u) dx = 1`.
//! - Sensor: `o = x + δ`, `δ ~ N(0, diag(r²))`, so `p(o | x) = Πₖ N(oₖ − xₖ; 0, rₖ²)` and `π(o) = 1`.
//! - Exact dual sampler: `q̄(x | o) = p(o | x) / π(o) = Πₖ N(xₖ; oₖ, rₖ²)`, which knows its density.
//!
//! Heading differences are wrapped into (−π, π]; with spreads far below π the densities are those of the linear
//! system (wrapping never matters).

use crate::model::{BackwardMotion, DualSampler, MotionDensity, MotionModel, SensorModel};
use crate::particles::{Poses, PosesMut};
use crate::rng::Rng;
use mcl_geometry::{Pose2, wrap_angle};
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::TAU;
use thiserror::Error;

/// A toy model with a standard deviation that is not positive and finite.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("toy model standard deviation {index} = {value} must be positive and finite")]
pub struct ToyError {
    /// Component index (0: x, 1: y, 2: θ).
    pub index: usize,
    /// Its value.
    pub value: f64,
}

fn check(std: [f64; 3]) -> Result<[f64; 3], ToyError> {
    for (index, value) in std.into_iter().enumerate() {
        if !(value.is_finite() && value > 0.0) {
            return Err(ToyError { index, value });
        }
    }
    Ok(std)
}

/// `Σₖ ln N(dₖ; 0, σₖ²)` with the heading difference wrapped.
#[inline]
fn log_gauss3(d: [f64; 3], inv_std: &[f64; 3], log_norm: f64) -> f64 {
    let a = d[0] * inv_std[0];
    let b = d[1] * inv_std[1];
    let c = wrap_angle(d[2]) * inv_std[2];
    log_norm - 0.5 * (a * a + b * b + c * c)
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Diag {
    std: [f64; 3],
    inv: [f64; 3],
    log_norm: f64,
}

impl Diag {
    fn new(std: [f64; 3]) -> Result<Self, ToyError> {
        let std = check(std)?;
        let log_norm = -1.5 * TAU.ln() - std.iter().map(|s| s.ln()).sum::<f64>();
        Ok(Self { std, inv: [1.0 / std[0], 1.0 / std[1], 1.0 / std[2]], log_norm })
    }

    #[inline]
    fn noise(&self, rng: &mut Rng) -> [f64; 3] {
        let a: f64 = StandardNormal.sample(rng);
        let b: f64 = StandardNormal.sample(rng);
        let c: f64 = StandardNormal.sample(rng);
        [a * self.std[0], b * self.std[1], c * self.std[2]]
    }
}

/// The toy motion model `x′ = x + u + N(0, diag(q²))`; the action is `u = [ux, uy, uθ]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToyMotion(Diag);

impl ToyMotion {
    /// A model with process noise standard deviations `q = [qx, qy, qθ]`.
    pub fn new(q: [f64; 3]) -> Result<Self, ToyError> {
        Diag::new(q).map(Self)
    }

    /// The standard deviations q.
    pub fn std(&self) -> [f64; 3] {
        self.0.std
    }
}

impl MotionModel for ToyMotion {
    type Action = [f64; 3];

    fn sample(&self, u: &[f64; 3], poses: PosesMut<'_>, rng: &mut Rng) {
        let PosesMut { x, y, theta } = poses;
        for i in 0..x.len() {
            let e = self.0.noise(rng);
            x[i] += u[0] + e[0];
            y[i] += u[1] + e[1];
            theta[i] = wrap_angle(theta[i] + u[2] + e[2]);
        }
    }
}

impl MotionDensity for ToyMotion {
    fn log_density(&self, to: &Pose2, from: &Pose2, u: &[f64; 3]) -> f64 {
        let d = [to.x - from.x - u[0], to.y - from.y - u[1], to.theta - from.theta - u[2]];
        log_gauss3(d, &self.0.inv, self.0.log_norm)
    }
}

impl BackwardMotion for ToyMotion {
    fn sample_backward(&self, to: &Pose2, u: &[f64; 3], rng: &mut Rng) -> Pose2 {
        let e = self.0.noise(rng);
        Pose2::new(to.x - u[0] - e[0], to.y - u[1] - e[1], to.theta - u[2] - e[2])
    }
}

/// The toy sensor `o = x + N(0, diag(r²))`; a reading is `o = [ox, oy, oθ]` (NaN components give NaN
/// likelihoods, which the filter must survive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToySensor(Diag);

impl ToySensor {
    /// A sensor with noise standard deviations `r = [rx, ry, rθ]`.
    pub fn new(r: [f64; 3]) -> Result<Self, ToyError> {
        Diag::new(r).map(Self)
    }

    /// The standard deviations r.
    pub fn std(&self) -> [f64; 3] {
        self.0.std
    }

    /// A simulated reading of the true pose.
    pub fn simulate(&self, truth: &Pose2, rng: &mut Rng) -> [f64; 3] {
        let e = self.0.noise(rng);
        [truth.x + e[0], truth.y + e[1], wrap_angle(truth.theta + e[2])]
    }
}

impl SensorModel for ToySensor {
    type Reading = [f64; 3];
    type Prepared = [f64; 3];

    fn prepare(&self, o: &[f64; 3]) -> [f64; 3] {
        *o
    }

    fn log_likelihoods(&self, o: &[f64; 3], poses: Poses<'_>, out: &mut [f64]) {
        for (i, l) in out.iter_mut().enumerate() {
            let d = [o[0] - poses.x[i], o[1] - poses.y[i], o[2] - poses.theta[i]];
            *l = log_gauss3(d, &self.0.inv, self.0.log_norm);
        }
    }
}

/// The exact dual sampler of [`ToySensor`]: `q̄(x | o) = N(x; o, diag(r²))`, with its density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToyDual(Diag);

impl ToyDual {
    /// The dual of a sensor with noise `r`.
    pub fn new(r: [f64; 3]) -> Result<Self, ToyError> {
        Diag::new(r).map(Self)
    }
}

impl DualSampler for ToyDual {
    type Reading = [f64; 3];
    type Prepared = [f64; 3];

    fn prepare(&self, o: &[f64; 3]) -> Option<[f64; 3]> {
        o.iter().all(|v| v.is_finite()).then_some(*o)
    }

    fn sample(&self, o: &[f64; 3], rng: &mut Rng) -> Pose2 {
        let e = self.0.noise(rng);
        Pose2::new(o[0] + e[0], o[1] + e[1], o[2] + e[2])
    }

    fn log_density(&self, o: &[f64; 3], pose: &Pose2) -> Option<f64> {
        let d = [pose.x - o[0], pose.y - o[1], pose.theta - o[2]];
        Some(log_gauss3(d, &self.0.inv, self.0.log_norm))
    }
}
