//! Simulated robots and the scenarios of Thrun, Fox, Burgard and Dellaert, "Robust Monte Carlo localization for
//! mobile robots" (Artificial Intelligence 128, 2001), for testing Monte Carlo localisation where the truth is
//! known.
//!
//! - [`robot`]: a route, a robot that follows it with control error and reports noisy odometry, kidnapping.
//! - [`route_plan`]: closed routes through any map's free space, planned automatically.
//! - [`landmark`]: the article's object-localisation simulation (§2.5): a bearing camera and three landmarks.
//! - [`map_world`]: what every map scenario shares: the world of one run (true poses, odometry, readings),
//!   simulated once and replayed by every filter, and the filter run scored against the truth.
//! - [`range`]: a laser or sonar robot in a map, with a learned dual sampler (§5) trained and cached.
//! - [`odometry_noise`]: odometry simulated along a known trajectory (a corrected log replayed with wheel-odometry
//!   errors of a known law).
//! - [`ceiling`]: a robot under a ceiling mosaic seeing the brightness of the centre of an upward camera image
//!   (§2.7, §6.3), with an injected odometry jump.
//!
//! Everything is seeded: a run is a pure function of its random stream, so the same seed gives the same run for
//! any number of threads. Errors are [`ScenarioError`]s naming what was being done.
//!
//! ```
//! use mcl_filter::{Algorithm, FilterParams, seeded};
//! use mcl_scenarios::landmark::LandmarkConfig;
//!
//! let scenario = LandmarkConfig { steps: 20, ..LandmarkConfig::default() };
//! let world = scenario.simulate(&mut seeded(1))?;
//! let params = FilterParams { algorithm: Algorithm::Mixture, particles: 300, ..FilterParams::default() };
//! let errors_cm = scenario.run_filter(&params, &world, seeded(2))?;
//! assert_eq!(errors_cm.len(), 20);
//! # Ok::<(), mcl_scenarios::ScenarioError>(())
//! ```

pub mod ceiling;
pub mod error;
pub mod landmark;
pub mod map_world;
pub mod odometry_noise;
pub mod range;
pub mod robot;
pub mod route_plan;

pub use error::{Context, Result, ScenarioError};

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
