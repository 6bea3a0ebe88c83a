//! Grid-based Markov localisation: a histogram filter over (x, y, θ) cells, the baseline the article compares MCL
//! against (Thrun, Fox, Burgard and Dellaert, "Robust Monte Carlo localization for mobile robots", Artificial
//! Intelligence 128, 2001, §2.6 and Fig. 7; the method of Fox, Burgard and Thrun, "Markov localization for mobile
//! robots in dynamic environments", JAIR 11, 1999).
//!
//! The belief is a probability per cell of a regular grid: spatial cells of a given resolution over a region (a
//! box of poses or an occupancy grid's extent, restricted to its free cells) times heading bins of a given angular
//! resolution. It is updated by the Bayes filter of the article's §2.1 with the **same motion and sensor models as
//! MCL**, through the [`mcl_filter::MotionDensity`] (a motion model with its closed-form density) and
//! [`mcl_filter::SensorModel`] traits:
//!
//! - prediction convolves the belief with the motion model, discretised per action into a kernel over cell
//!   offsets for each heading bin ([`kernel`]);
//! - correction multiplies every cell by `p(o | x)` at its centre, with one batched, parallel call of
//!   [`mcl_filter::SensorModel::log_likelihoods`] over the cell centres, normalised in log space ([`grid`]);
//! - optionally, the selective update of Fox et al. touches only the cells above a probability threshold
//!   ([`SelectiveUpdate`]).
//!
//! Results are bit-identical for any number of threads. Memory is 16 bytes per cell (probability and scratch, both
//! `f64`) plus 21 bytes per spatial cell; [`MarkovGrid::memory`] reports it and construction refuses grids larger
//! than [`MarkovParams::memory_limit_bytes`].
//!
//! - [`params`]: [`MarkovParams`] → [`MarkovConfig`] (resolution, `angular_resolution_deg`, selective update,
//!   kernel discretisation);
//! - [`layout`]: [`CellLayout`], the cells, their indexing and the [`Region`] they cover;
//! - [`kernel`]: [`MotionKernel`], the discretised motion model;
//! - [`grid`]: [`MarkovGrid`] with `init_uniform`, `init_gaussian`, `predict`, `correct`, `step` and `estimate`.
//!
//! # Example
//!
//! Global localisation in a small room with a pillar, with the toy motion and sensor models of `mcl-filter`:
//!
//! ```
//! use mcl_filter::seeded;
//! use mcl_filter::toy::{ToyMotion, ToySensor};
//! use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Pose2};
//! use mcl_markov::{MarkovGrid, MarkovParams};
//!
//! // A 4 m × 3 m room at 10 cm with a 0.4 m × 0.5 m pillar.
//! let geometry = GridGeometry::new(40, 30, 0.1, Pose2::IDENTITY)?;
//! let mut map = OccupancyGrid::filled(geometry, Occupancy::Free);
//! for iy in 10..15 {
//!     for ix in 18..22 {
//!         map[(ix, iy)] = Occupancy::Occupied;
//!     }
//! }
//!
//! // 20 cm cells and 30° heading bins: 20 × 15 × 12 cells.
//! let config = MarkovParams { resolution: 0.2, angular_resolution_deg: 30.0, ..Default::default() }.validate()?;
//! let mut grid = MarkovGrid::over_map(&map, &config)?;
//! assert_eq!(grid.layout().n_cells(), 20 * 15 * 12);
//!
//! let motion = ToyMotion::new([0.05, 0.05, 0.05])?;
//! let sensor = ToySensor::new([0.3, 0.3, 0.5])?;
//! let mut truth = Pose2::new(1.0, 1.0, 0.0);
//! let u = [0.2, 0.1, 0.0];
//! let mut rng = seeded(3);
//! for _ in 0..6 {
//!     truth = Pose2::new(truth.x + u[0], truth.y + u[1], truth.theta + u[2]);
//!     let reading = sensor.simulate(&truth, &mut rng);
//!     let report = grid.step(&motion, &sensor, &u, &reading)?;
//!     assert!(report.correct.applied && report.predict.retained_mass > 0.9);
//! }
//! let total: f64 = grid.probabilities().iter().sum();
//! assert!((total - 1.0).abs() < 1e-12);
//! let estimate = grid.estimate();
//! assert!(estimate.mean.distance(&truth) < 0.3);
//! println!("{} bytes", grid.memory_bytes());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod grid;
pub mod kernel;
pub mod layout;
pub mod params;

pub use grid::{CorrectReport, GridEstimate, InitError, MarkovGrid, MemoryUse, PredictReport, StepError, StepReport};
pub use kernel::{KernelError, MotionKernel};
pub use layout::{CellLayout, HeadingBins, LayoutError, Region};
pub use params::{KernelParams, MarkovConfig, MarkovParams, ParamsError, SelectiveUpdate};

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
