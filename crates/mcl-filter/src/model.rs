//! The model traits the filter is written against. The filter knows nothing about lasers, maps or files: motion
//! and sensor models implement these traits in their own crates, and the tests use toy models.
//!
//! All per-particle work is batched (`&[..]` in, `&mut [..]` out) so that models condition once per control or
//! reading and then run a tight loop over poses. Random draws take an explicit [`Rng`]; the filter hands each
//! chunk of particles its own stream (see [`crate::rng`]).

use crate::particles::{Poses, PosesMut};
use crate::rng::Rng;
use mcl_geometry::Pose2;

/// A motion model p(x′ | x, a) (the article's §2.2; Probabilistic Robotics ch. 5): all that regular MCL and its
/// baselines need. Dual approach 1 also needs [`MotionDensity`], approach 3 [`BackwardMotion`].
pub trait MotionModel: Sync {
    /// The control or odometry reading `a` that drives one prediction.
    type Action: Sync;

    /// Replaces every pose `x` in `poses` by a sample `x′ ~ p(x′ | x, a)`.
    fn sample(&self, action: &Self::Action, poses: PosesMut<'_>, rng: &mut Rng);
}

/// The closed-form density of a motion model, `p(x′ | x, a)`: needed by dual approach 1 (eq. 18) and by grid
/// Markov localisation, not by regular MCL.
pub trait MotionDensity: MotionModel {
    /// `log p(x′ | x, a)` in closed form. Returns −∞ where the density is zero.
    fn log_density(&self, to: &Pose2, from: &Pose2, action: &Self::Action) -> f64;
}

/// Backward sampling through a motion model: needed by dual approach 3 (eqs. 22–23), not by regular MCL.
pub trait BackwardMotion: MotionModel {
    /// A predecessor `x ~ p(x′ | x, a) / π(x′ | a)` of `to`.
    fn sample_backward(&self, to: &Pose2, action: &Self::Action, rng: &mut Rng) -> Pose2;

    /// The batched form of [`BackwardMotion::sample_backward`]: `from[i]` becomes a predecessor of `to[i]`. Models
    /// override it to condition on the action once per batch; the default calls `sample_backward` per pose.
    fn sample_backward_batch(&self, action: &Self::Action, to: Poses<'_>, mut from: PosesMut<'_>, rng: &mut Rng) {
        for i in 0..to.len().min(from.len()) {
            from.set(i, self.sample_backward(&to.get(i), action, rng));
        }
    }
}

/// A measurement model p(o | x) (the article's §2.2, eqs. 10–11).
///
/// A reading is first conditioned once ([`SensorModel::prepare`]): whatever depends on the reading alone (beam
/// angles, clipped ranges, per-beam constants) is computed there. Evaluation over poses then allocates nothing.
pub trait SensorModel: Sync {
    /// One sensor reading `o`.
    type Reading: Sync;
    /// A reading conditioned for fast evaluation.
    type Prepared: Sync;

    /// Conditions the model on one reading.
    fn prepare(&self, reading: &Self::Reading) -> Self::Prepared;

    /// Writes `log p(o | xᵢ)` for every pose into `out` (same length as `poses`). Values may be −∞; they must not
    /// be NaN for finite poses (the filter treats NaN as −∞ and reports it).
    fn log_likelihoods(&self, prepared: &Self::Prepared, poses: Poses<'_>, out: &mut [f64]);
}

/// A sampler of poses from the most recent reading: the dual proposal `q̄(x) ≈ p(o | x) / π(o)` of eq. (16).
pub trait DualSampler: Sync {
    /// The reading type; the same as the sensor model's.
    type Reading: Sync;
    /// A reading conditioned for sampling.
    type Prepared: Sync;

    /// Conditions the sampler on one reading, or `None` when this reading proposes nothing (the filter then draws
    /// no dual samples this step and says so in its report).
    fn prepare(&self, reading: &Self::Reading) -> Option<Self::Prepared>;

    /// One pose `x ~ q̄(x | o)`.
    fn sample(&self, prepared: &Self::Prepared, rng: &mut Rng) -> Pose2;

    /// `log q̄(x | o)`, normalised over the state space, if the sampler knows its own density; `None` otherwise.
    /// Samplers that return `Some` for one pose return `Some` for every pose.
    fn log_density(&self, prepared: &Self::Prepared, pose: &Pose2) -> Option<f64>;
}

/// A fixed proposal over poses that knows its density: used to initialise global localisation and to inject
/// recovery samples (uniform over the free space, a Gaussian around a known pose, ...).
pub trait Proposal: Sync {
    /// One pose from the proposal.
    fn sample(&self, rng: &mut Rng) -> Pose2;

    /// The proposal's log density at `pose`, normalised over the state space (−∞ outside its support).
    fn log_density(&self, pose: &Pose2) -> f64;
}

/// Proposals by reference are proposals.
impl<P: Proposal + ?Sized> Proposal for &P {
    fn sample(&self, rng: &mut Rng) -> Pose2 {
        (**self).sample(rng)
    }
    fn log_density(&self, pose: &Pose2) -> f64 {
        (**self).log_density(pose)
    }
}
