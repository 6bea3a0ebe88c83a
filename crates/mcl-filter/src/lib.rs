//! Particle filters for mobile-robot localisation: regular MCL, dual MCL and Mixture-MCL (Thrun, Fox, Burgard and
//! Dellaert, "Robust Monte Carlo localization for mobile robots", Artificial Intelligence 128, 2001), with the usual
//! baselines (MCL with random samples, Augmented MCL, Sensor Resetting Localization, KLD-sampling) and an any-time
//! mode.
//!
//! The crate knows nothing about lasers, maps or files: it is written against the traits of [`model`], which other
//! crates implement. Particles are a structure-of-arrays [`ParticleSet`] with log weights; every per-particle loop
//! runs in parallel over chunks of [`CHUNK`] particles with one random stream per chunk, so a seed gives
//! bit-identical results for any number of threads.
//!
//! - [`filter`]: [`ParticleFilter`], its parameters ([`FilterParams`] → [`FilterConfig`]), the step context and
//!   the step report; the module documentation derives every importance weight.
//! - [`resample`](mod@resample): multinomial, systematic, stratified and residual resampling, in-place application of copy counts.
//! - [`kld`]: the KLD-sampling bound and the normal quantile it needs; [`math`]: small numerical helpers.
//! - [`estimate`]: weighted mean, covariance and the heaviest cluster's mean.
//! - [`either`]: [`Either`], one of two models chosen at run time, as one model.
//! - [`proposal`]: uniform-box and Gaussian proposals; [`toy`]: a linear-Gaussian system for tests and examples.
//! - [`pipeline`]: the parts of a step (propagate, reweight, normalise), usable alone.
//!
//! # Example
//!
//! Mixture-MCL on the toy system, localising globally from a uniform start:
//!
//! ```
//! use mcl_geometry::PoseBox;
//! use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
//! use mcl_filter::{Algorithm, Estimator, FilterParams, ParticleFilter, StepContext, UniformBox, seeded};
//! use mcl_geometry::Pose2;
//!
//! let motion = ToyMotion::new([0.05, 0.05, 0.02]).unwrap();
//! let sensor = ToySensor::new([0.1, 0.1, 0.05]).unwrap();
//! let dual = ToyDual::new([0.1, 0.1, 0.05]).unwrap();
//! let arena = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
//! let uniform = UniformBox::new(arena).unwrap();
//! let ctx = StepContext::new(&motion, &sensor, &uniform, arena).with_dual(&dual);
//!
//! let config = FilterParams { algorithm: Algorithm::Mixture, particles: 500, ..Default::default() }
//!     .validate()
//!     .unwrap();
//! let mut filter = ParticleFilter::new(config, 42);
//! filter.init_from_proposal(&uniform);
//!
//! let mut truth = Pose2::new(3.0, 4.0, 0.5);
//! let mut rng = seeded(7);
//! let u = [0.2, 0.1, 0.0];
//! for _ in 0..10 {
//!     truth = Pose2::new(truth.x + u[0], truth.y + u[1], truth.theta + u[2]);
//!     let reading = sensor.simulate(&truth, &mut rng);
//!     let report = filter.step(&ctx, &u, &reading).unwrap();
//!     assert_eq!(report.n_particles, 500);
//! }
//! let estimate = Estimator::default().estimate(filter.particles()).unwrap();
//! assert!(estimate.mean.distance(&truth) < 0.3);
//! ```

pub mod either;
pub mod estimate;
pub mod filter;
pub mod kld;
pub mod math;
pub mod model;
pub mod particles;
pub mod pipeline;
pub mod proposal;
pub mod resample;
pub mod rng;
pub mod toy;

/// The pose type of the state space, and the box of belief trees, re-exported so that a crate using only the filter
/// can name them.
pub use mcl_geometry::PoseBox;
pub use mcl_geometry::{Pose2, wrap_angle};

pub use either::Either;
pub use estimate::{ClusterConfig, Estimate, Estimator, mean_and_covariance};
pub use filter::{
    Algorithm, DualApproach, DualFactors, DualShare, DualWeighting, FilterConfig, FilterParams, InitError, MemoryUse,
    NoDual, ParamsError, ParticleFilter, Recovery, SampleKind, StepContext, StepError, StepReport, StepTiming,
    UsedWeighting, WeightDiagnostics,
};
pub use model::{BackwardMotion, DualSampler, MotionDensity, MotionModel, Proposal, SensorModel};
pub use particles::{ParticleSet, Poses, PosesMut, effective_sample_size, log_sum_exp};
pub use proposal::{GaussianProposal, ProposalError, UniformBox};
/// The random-number crate the [`Rng`] streams implement, re-exported so that models written against this crate
/// can draw without depending on `rand` themselves.
pub use rand;
pub use resample::{ResampleMethod, ResampleScratch, resample, resample_in_place, resample_in_place_with};
pub use rng::{CHUNK, Rng, chunk_streams, fill_chunk_streams, seeded, seeded_for};

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
