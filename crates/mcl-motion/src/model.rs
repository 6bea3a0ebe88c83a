//! The odometry model conditioned on one reading, and its [`MotionModel`], [`MotionDensity`] and [`BackwardMotion`] implementations.

use crate::action::Odometry;
use crate::differential::DifferentialMotion;
use crate::omni::OmniMotion;
use crate::params::{Drive, OdometryModel};
use mcl_filter::{BackwardMotion, MotionDensity, MotionModel, Poses, PosesMut, Rng};
use mcl_geometry::Pose2;

/// One odometry reading conditioned for a given drive: the decomposition of the motion and the Gaussians of its
/// noisy parameters, computed once per reading and then used for every particle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PreparedOdometry {
    /// Differential drive: rot1, trans, rot2 (Probabilistic Robotics table 5.6).
    Differential(DifferentialMotion),
    /// Omnidirectional drive: trans, strafe, rot (nav2_amcl's omni model).
    Omni(OmniMotion),
}

impl OdometryModel {
    /// Conditions the model on one reading. Callers that evaluate [`PreparedOdometry::log_density`] or draw
    /// backward samples many times for the same reading should prepare once; the [`MotionModel`] methods that
    /// take a single pose prepare on every call.
    pub fn prepare(&self, action: &Odometry) -> PreparedOdometry {
        let relative = action.relative();
        match self.params().drive {
            Drive::Differential => PreparedOdometry::Differential(DifferentialMotion::new(self.params(), relative)),
            Drive::Omni => PreparedOdometry::Omni(OmniMotion::new(self.params(), relative)),
        }
    }

    /// Replaces every pose `x′` in `poses` by a predecessor `x ~ p(x′ | x, a) / π(x′ | a)`, the batched form of
    /// [`BackwardMotion::sample_backward`] (the article's eq. 22; `π(x′ | a) = 1`, see the crate documentation).
    pub fn sample_backward_poses(&self, action: &Odometry, poses: PosesMut<'_>, rng: &mut Rng) {
        self.prepare(action).sample_backward_poses(poses, rng);
    }
}

impl PreparedOdometry {
    /// Replaces every pose `x` by a sample `x′ ~ p(x′ | x, a)`: `x′ = x ⊕ m̂` with independent noisy motion
    /// parameters per pose.
    pub fn sample_poses<R: rand::Rng + ?Sized>(&self, poses: PosesMut<'_>, rng: &mut R) {
        match self {
            PreparedOdometry::Differential(m) => m.sample_poses(poses, rng),
            PreparedOdometry::Omni(m) => m.sample_poses(poses, rng),
        }
    }

    /// One noisy relative motion `m̂`, so that `x′ = x ⊕ m̂ ~ p(x′ | x, a)` for any `x`.
    pub fn sample_relative<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> Pose2 {
        match self {
            PreparedOdometry::Differential(m) => DifferentialMotion::relative_motion(m.sample_parameters(rng)),
            PreparedOdometry::Omni(m) => m.relative_motion(m.sample_parameters(rng)),
        }
    }

    /// `ln p(x′ | x, a)`: a proper density over (x′, y′, θ′) ∈ ℝ² × (−π, π] (see
    /// [`DifferentialMotion::log_density`] and [`OmniMotion::log_density`] for what exactly is computed).
    pub fn log_density(&self, to: &Pose2, from: &Pose2) -> f64 {
        match self {
            PreparedOdometry::Differential(m) => m.log_density(to, from),
            PreparedOdometry::Omni(m) => m.log_density(to, from),
        }
    }

    /// A predecessor `x = x′ ⊕ m̂⁻¹ ~ p(x′ | x, a) / π(x′ | a)` of `to`, with `π(x′ | a) = 1`.
    pub fn sample_backward<R: rand::Rng + ?Sized>(&self, to: &Pose2, rng: &mut R) -> Pose2 {
        match self {
            PreparedOdometry::Differential(m) => m.sample_backward(to, rng),
            PreparedOdometry::Omni(m) => m.sample_backward(to, rng),
        }
    }

    /// Replaces every pose `x′` by a predecessor drawn as in [`PreparedOdometry::sample_backward`].
    pub fn sample_backward_poses<R: rand::Rng + ?Sized>(&self, poses: PosesMut<'_>, rng: &mut R) {
        match self {
            PreparedOdometry::Differential(m) => m.sample_backward_poses(poses, rng),
            PreparedOdometry::Omni(m) => m.sample_backward_poses(poses, rng),
        }
    }
}

impl MotionModel for OdometryModel {
    type Action = Odometry;

    /// `x′ ~ p(x′ | x, a)` for every pose; the reading is decomposed once for the whole batch.
    fn sample(&self, action: &Odometry, poses: PosesMut<'_>, rng: &mut Rng) {
        self.prepare(action).sample_poses(poses, rng);
    }
}

impl MotionDensity for OdometryModel {
    /// `ln p(x′ | x, a)` in closed form (dual approach 1, the article's eq. 18).
    fn log_density(&self, to: &Pose2, from: &Pose2, action: &Odometry) -> f64 {
        self.prepare(action).log_density(to, from)
    }
}

impl BackwardMotion for OdometryModel {
    /// `x ~ p(x′ | x, a) / π(x′ | a)` (dual approach 3, the article's eqs. 22–23), exact with `π(x′ | a) = 1`.
    fn sample_backward(&self, to: &Pose2, action: &Odometry, rng: &mut Rng) -> Pose2 {
        self.prepare(action).sample_backward(to, rng)
    }

    /// Batched backward sampling with the reading decomposed once for the batch.
    fn sample_backward_batch(&self, action: &Odometry, to: Poses<'_>, mut from: PosesMut<'_>, rng: &mut Rng) {
        let prepared = self.prepare(action);
        for i in 0..to.len().min(from.len()) {
            from.set(i, prepared.sample_backward(&to.get(i), rng));
        }
    }
}
