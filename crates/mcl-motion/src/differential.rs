//! The differential-drive odometry model: Probabilistic Robotics §5.4 (tables 5.5 and 5.6) with nav2_amcl's
//! variance forms, conditioned once per odometry reading.
//!
//! A relative motion `m = from⁻¹ ⊕ to` is decomposed into a first rotation `rot1` (the direction of travel seen
//! from the start heading), a translation `trans = |m_xy|` and a second rotation `rot2 = m_θ − rot1`. Each is
//! perturbed by independent Gaussian noise, and the noisy motion `m̂ = (t̂ cos r̂1, t̂ sin r̂1, r̂1 + r̂2)` is applied
//! to each particle: `x′ = x ⊕ m̂`.

use crate::gauss::{Gaussian, wrap_near};
use crate::params::OdometryParams;
use mcl_filter::PosesMut;
use mcl_filter::math::log_add_exp;
use mcl_geometry::fastmath::sin_cos;
use mcl_geometry::{Pose2, wrap_angle};
use std::f64::consts::PI;

/// Translations shorter than this, in metres, are decomposed with `rot1 = 0` (all the rotation goes to `rot2`).
///
/// Inherited from nav2_amcl (`DifferentialMotionModel::odometryUpdate`): the bearing `atan2(Δy, Δx)` of a
/// near-zero translation is dominated by encoder jitter, and a bearing near ±π/2 would turn a standstill into two
/// large rotations with large noise. The price is that the mean motion of such a step points along the start
/// heading: the mean position differs from the odometry's by less than 2 cm.
pub const MIN_TRANS_FOR_BEARING: f64 = 0.01;

/// Positional distances below this, in metres, are evaluated at this distance by
/// [`DifferentialMotion::log_density`].
///
/// The density over poses carries the Jacobian `1/d` (see [`DifferentialMotion::log_density`]), which is infinite
/// at the start position itself. The singularity is integrable: the disc of radius `r` around the start holds a
/// probability of at most `2r / (σ_trans √(2π)) ≈ 0.8 r / σ_trans`, so clamping `d` at `r` = 1 nm keeps the value
/// finite and changes the total probability by less than 10⁻⁶ even at the default 1 mm noise floor.
pub const DENSITY_MIN_DISTANCE: f64 = 1.0e-9;

/// `min(|r|, π − |r|)` for `r` in (−π, π]: nav2_amcl's rotation magnitude for the noise terms, which treats a
/// backward motion (rot1 ≈ ±π) like a forward one rather than as a half turn.
#[inline]
fn folded_rotation(r: f64) -> f64 {
    let a = wrap_angle(r).abs();
    a.min(PI - a)
}

/// A differential-drive odometry step conditioned for sampling and density evaluation: the Gaussians of the
/// three motion parameters (Probabilistic Robotics table 5.6, nav2_amcl's variances).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DifferentialMotion {
    /// First rotation `N(rot1, σ²)`, radians; σ² = alpha1 · r̃ot1² + alpha2 · trans² + min_rot_stddev².
    pub rot1: Gaussian,
    /// Translation `N(trans, σ²)`, metres; σ² = alpha3 · trans² + alpha4 · (r̃ot1² + r̃ot2²) + min_trans_stddev².
    pub trans: Gaussian,
    /// Second rotation `N(rot2, σ²)`, radians; σ² = alpha1 · r̃ot2² + alpha2 · trans² + min_rot_stddev².
    pub rot2: Gaussian,
}

impl DifferentialMotion {
    /// Decomposes the relative motion `from⁻¹ ⊕ to` (Probabilistic Robotics table 5.6, lines 2–4) and computes the
    /// noise of each parameter. `r̃ = min(|r|, π − |r|)` (nav2_amcl): a backward step has rot1 ≈ ±π, and measuring
    /// its rotation from the nearer of forward and backward keeps a straight reverse as certain as a straight
    /// forward drive. Below [`MIN_TRANS_FOR_BEARING`] the bearing is not used (`rot1 = 0`).
    pub fn new(params: &OdometryParams, relative: Pose2) -> Self {
        let trans = relative.x.hypot(relative.y);
        let rot1 = if trans < MIN_TRANS_FOR_BEARING { 0.0 } else { relative.y.atan2(relative.x) };
        let rot2 = wrap_angle(relative.theta - rot1);
        let (r1n, r2n) = (folded_rotation(rot1), folded_rotation(rot2));
        let (t2, r1n2, r2n2) = (trans * trans, r1n * r1n, r2n * r2n);
        let rot_floor = params.min_rot_stddev * params.min_rot_stddev;
        let trans_floor = params.min_trans_stddev * params.min_trans_stddev;
        let var_rot1 = params.alpha1 * r1n2 + params.alpha2 * t2 + rot_floor;
        let var_trans = params.alpha3 * t2 + params.alpha4 * (r1n2 + r2n2) + trans_floor;
        let var_rot2 = params.alpha1 * r2n2 + params.alpha2 * t2 + rot_floor;
        Self {
            rot1: Gaussian::new(rot1, var_rot1.sqrt()),
            trans: Gaussian::new(trans, var_trans.sqrt()),
            rot2: Gaussian::new(rot2, var_rot2.sqrt()),
        }
    }

    /// One draw of the noisy parameters `(r̂1, t̂, r̂2)`, each from its Gaussian, independently.
    #[inline]
    pub fn sample_parameters<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> [f64; 3] {
        [self.rot1.sample(rng), self.trans.sample(rng), self.rot2.sample(rng)]
    }

    /// The relative motion `m̂ = (t̂ cos r̂1, t̂ sin r̂1, r̂1 + r̂2)` of parameters `[r̂1, t̂, r̂2]`, heading wrapped.
    #[inline]
    pub fn relative_motion(parameters: [f64; 3]) -> Pose2 {
        let [r1, t, r2] = parameters;
        let (s, c) = r1.sin_cos();
        Pose2::new(t * c, t * s, r1 + r2)
    }

    /// Replaces every pose `x` by `x′ = x ⊕ m̂` with fresh noisy parameters per pose (Probabilistic Robotics table
    /// 5.6): `x′ = x + t̂ cos(θ + r̂1)`, `y′ = y + t̂ sin(θ + r̂1)`, `θ′ = θ + r̂1 + r̂2`. Three normal draws and
    /// one `sin_cos` per pose; no allocation.
    pub fn sample_poses<R: rand::Rng + ?Sized>(&self, poses: PosesMut<'_>, rng: &mut R) {
        let PosesMut { x, y, theta } = poses;
        for ((px, py), pt) in x.iter_mut().zip(y.iter_mut()).zip(theta.iter_mut()) {
            let r1 = self.rot1.sample(rng);
            let t = self.trans.sample(rng);
            let r2 = self.rot2.sample(rng);
            let heading = *pt + r1;
            let (s, c) = sin_cos(heading);
            *px += t * c;
            *py += t * s;
            *pt = wrap_near(heading + r2);
        }
    }

    /// A predecessor `x = x′ ⊕ m̂⁻¹` of `to` with fresh noisy parameters: `θ = θ′ − r̂1 − r̂2` and
    /// `(x, y) = (x′, y′) − t̂ (cos(θ′ − r̂2), sin(θ′ − r̂2))`. Its density is exactly `p(x′ | x, a)` as a function
    /// of `x` (see the crate documentation: `π(x′ | a) = 1`).
    #[inline]
    pub fn sample_backward<R: rand::Rng + ?Sized>(&self, to: &Pose2, rng: &mut R) -> Pose2 {
        let [r1, t, r2] = self.sample_parameters(rng);
        let travel = to.theta - r2;
        let (s, c) = sin_cos(travel);
        Pose2 { x: to.x - t * c, y: to.y - t * s, theta: wrap_near(travel - r1) }
    }

    /// Replaces every pose `x′` by a predecessor drawn as in [`DifferentialMotion::sample_backward`].
    pub fn sample_backward_poses<R: rand::Rng + ?Sized>(&self, poses: PosesMut<'_>, rng: &mut R) {
        let PosesMut { x, y, theta } = poses;
        for ((px, py), pt) in x.iter_mut().zip(y.iter_mut()).zip(theta.iter_mut()) {
            let r1 = self.rot1.sample(rng);
            let t = self.trans.sample(rng);
            let r2 = self.rot2.sample(rng);
            let travel = *pt - r2;
            let (s, c) = sin_cos(travel);
            *px -= t * c;
            *py -= t * s;
            *pt = wrap_near(travel - r1);
        }
    }

    /// `ln p(x′ | x, a)`, a proper density over (x′, y′, θ′) ∈ ℝ² × (−π, π] with respect to dx′ dy′ dθ′.
    ///
    /// With `d = |(x′ − x, y′ − y)|`, `φ = atan2(y′ − y, x′ − x) − θ` and `Δθ = θ′ − θ`, the poses reached by
    /// parameters `(r1, t, r2)` are those with `(r1, t, r2) = (φ + kπ, (−1)ᵏ d, Δθ − φ − kπ + 2πj)` for integers
    /// `k`, `j`: the map is two-to-one modulo 2π (`(r1, t, r2)` and `(r1 + π, −t, r2 − π)` reach the same pose)
    /// and its Jacobian determinant is `|t| = d`. Summing the Gaussian parameter density (Probabilistic
    /// Robotics table 5.5) over all preimages, and grouping the 2π shifts into wrapped normals `WN`:
    ///
    /// `p = (1/d) · [WN(φ; rot1, σ1) N(d; trans, σt) WN(Δθ − φ; rot2, σ2)
    ///             + WN(φ + π; rot1, σ1) N(−d; trans, σt) WN(Δθ − φ − π; rot2, σ2)]`.
    ///
    /// Computed in log space, so it does not underflow in the tails (it is −∞ only where a squared standardised
    /// residual overflows `f64`); `d` is clamped below at [`DENSITY_MIN_DISTANCE`]. Non-finite poses give −∞.
    pub fn log_density(&self, to: &Pose2, from: &Pose2) -> f64 {
        let dx = to.x - from.x;
        let dy = to.y - from.y;
        let d = (dx * dx + dy * dy).sqrt();
        let phi = dy.atan2(dx) - from.theta;
        let dtheta = to.theta - from.theta;
        let forward = self.rot1.log_density_wrapped(phi)
            + self.trans.log_density(d)
            + self.rot2.log_density_wrapped(dtheta - phi);
        let backward = self.rot1.log_density_wrapped(phi + PI)
            + self.trans.log_density(-d)
            + self.rot2.log_density_wrapped(dtheta - phi - PI);
        let lp = log_add_exp(forward, backward) - d.max(DENSITY_MIN_DISTANCE).ln();
        if lp.is_nan() { f64::NEG_INFINITY } else { lp }
    }
}
