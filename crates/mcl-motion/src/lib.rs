//! The odometry motion model `p(x′ | x, a)` of mobile-robot localisation (Thrun, Fox, Burgard and Dellaert,
//! "Robust Monte Carlo localization for mobile robots", 2001, §2.2; Probabilistic Robotics §5.4), for
//! differential and omnidirectional drives, with ROS nav2_amcl's parameters `alpha1` … `alpha5`.
//!
//! [`OdometryModel`] implements [`mcl_filter::MotionModel`] for the action [`Odometry`] (two consecutive
//! odometry poses) and provides the three operations the filters need:
//!
//! * **forward sampling** `x′ ~ p(x′ | x, a)` for a batch of particles (regular MCL, Table 1);
//! * the **closed-form density** `ln p(x′ | x, a)` (dual approach 1, eq. 18);
//! * **backward sampling** of a predecessor `x ~ p(x′ | x, a) / π(x′ | a)` (dual approach 3, eqs. 22–23).
//!
//! # The model
//!
//! The reading is reduced to the relative motion `m = from⁻¹ ⊕ to` and decomposed once per reading
//! ([`OdometryModel::prepare`]):
//!
//! * **differential** ([`DifferentialMotion`], Probabilistic Robotics tables 5.5 and 5.6): a rotation `rot1`
//!   towards the direction of travel, a translation `trans`, a rotation `rot2`;
//! * **omnidirectional** ([`OmniMotion`], nav2_amcl's `OmniMotionModel`): a translation `trans` along the direction
//!   of travel, a strafe across it (mean zero) and a rotation `rot`.
//!
//! Each parameter gets independent Gaussian noise whose variance is nav2_amcl's (see [`OdometryParams`]:
//! alpha1 rotation noise from rotation, alpha2 rotation noise from translation, alpha3 translation noise from
//! translation, alpha4 translation noise from rotation, alpha5 strafe noise from translation), plus a small noise
//! floor (1 mm and 1 mrad by default) so that a zero motion still has a proper density. The noisy motion `m̂` is
//! applied on the right: `x′ = x ⊕ m̂`.
//!
//! Two heuristics are inherited from nav2_amcl's differential model and kept for compatibility:
//! the rotations entering the noise terms are `min(|r|, π − |r|)`, so that driving backwards (rot1 ≈ ±π) is as
//! certain as driving forwards; and translations below [`MIN_TRANS_FOR_BEARING`] (1 cm) are decomposed with
//! `rot1 = 0`.
//!
//! # The density
//!
//! [`PreparedOdometry::log_density`] is a proper density over (x′, y′, θ′) ∈ ℝ² × (−π, π] with respect to
//! dx′ dy′ dθ′: it integrates to one (the tests check this numerically). For the differential drive it is the
//! Gaussian density of the motion parameters (Probabilistic Robotics table 5.5) pushed through the map from
//! parameters to poses: that map is two-to-one (`(rot1, t, rot2)` and `(rot1 + π, −t, rot2 − π)` reach the same
//! pose), periodic in the rotations, and has Jacobian determinant `|t|`, so the density sums both preimages with
//! wrapped normals on the rotations and divides by the distance travelled. For the omnidirectional drive the
//! position part is a rotation of the (trans, strafe) Gaussian (Jacobian 1). Table 5.5 itself evaluates only the
//! density of one preimage, without the Jacobian, which is not a density over poses.
//!
//! # Why backward sampling is exact
//!
//! A backward sample draws `m̂` exactly as forward sampling does and returns `x = x′ ⊕ m̂⁻¹`. For a fixed `m`,
//! right multiplication `x ↦ x ⊕ m` maps (x, y, θ) to `(x + cos θ m_x − sin θ m_y, y + sin θ m_x + cos θ m_y,
//! θ + m_θ)`, whose Jacobian matrix is unit upper triangular: it preserves the measure dx dy dθ (SE(2) is
//! unimodular). Hence for any test function `f`, with `q` the law of `m̂` and the substitution `x′ = x ⊕ m`,
//!
//! `∫ E f(x′ ⊕ m̂⁻¹, x′) dx′ = ∫ q(m) ∫ f(x′ ⊕ m⁻¹, x′) dx′ dm = ∫ q(m) ∫ f(x, x ⊕ m) dx dm
//!  = ∫∫ f(x, x′) p(x′ | x, a) dx dx′`.
//!
//! So, given `x′`, the backward draw has density `p(x′ | x, a)` as a function of `x`, and the normaliser of
//! eq. (23) is `π(x′ | a) = ∫ p(x′ | x, a) dx = 1` for every `x′`: no importance correction is needed.
//!
//! # Performance
//!
//! Forward and backward sampling decompose the reading once per batch and then spend three Ziggurat normal draws
//! (rand_distr's `StandardNormal`) and one `sin_cos` per particle, with no allocation. `benches/motion.rs` measures
//! the cost per particle.
//!
//! # Example
//!
//! ```
//! use mcl_filter::{BackwardMotion, MotionDensity, MotionModel, ParticleSet, seeded};
//! use mcl_geometry::Pose2;
//! use mcl_motion::{Odometry, OdometryParams};
//!
//! let model = OdometryParams::default().validate()?;
//! // The odometry reported (1, 2, 0) and then (1.5, 2, 0.1): half a metre forward, a slight left turn.
//! let action = Odometry::new(Pose2::new(1.0, 2.0, 0.0), Pose2::new(1.5, 2.0, 0.1));
//! let start = Pose2::new(4.0, -1.0, std::f64::consts::FRAC_PI_2);
//! let mut particles = ParticleSet::from_poses(&[start; 1000]);
//! let mut rng = seeded(7);
//! model.sample(&action, particles.poses_mut(), &mut rng);
//!
//! // The robot faced +y, so it moved about half a metre along +y.
//! let mean_y = particles.poses().y.iter().sum::<f64>() / 1000.0;
//! assert!((mean_y - (-0.5)).abs() < 0.1);
//!
//! // Every sample has a finite log density, and a predecessor can be drawn back from it.
//! let moved = particles.pose(0);
//! assert!(model.log_density(&moved, &start, &action).is_finite());
//! let back = model.sample_backward(&moved, &action, &mut rng);
//! assert!(back.distance(&start) < 2.0);
//! # Ok::<(), mcl_motion::ParamsError>(())
//! ```

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctest;

mod action;
mod differential;
mod gauss;
mod model;
mod omni;
mod params;

pub use action::{ActionError, Odometry};
pub use differential::{DENSITY_MIN_DISTANCE, DifferentialMotion, MIN_TRANS_FOR_BEARING};
pub use gauss::Gaussian;
pub use model::PreparedOdometry;
pub use omni::OmniMotion;
pub use params::{
    DEFAULT_ALPHA, DEFAULT_MIN_ROT_STDDEV, DEFAULT_MIN_TRANS_STDDEV, Drive, OdometryModel, OdometryParams, ParamsError,
};
