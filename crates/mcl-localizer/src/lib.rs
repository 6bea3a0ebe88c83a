//! Monte Carlo localisation on recorded robot data: what the `mcl localize`, `evaluate`, `map` and `tree` commands
//! do, as a library.
//!
//! - [`params`]: parameter files with the names of ROS nav2_amcl (flat, or nav2's `amcl: ros__parameters:`),
//!   validated with errors naming the file, the line and the key.
//! - [`inputs`]: logs (CARMEN or CMU, the format sniffed), maps (ROS map_server YAML or CMU `.dat`), reference
//!   trajectories, frame transforms, initial poses.
//! - [`laser`]: a log's scans as the sensor models read them, the laser model the parameters choose (beam model
//!   or likelihood field), and the scan-to-map fit that judges a pose without ground truth.
//! - [`dual`]: training, saving and loading the learned dual sampler of a map (the article's §5): by default the
//!   nearest-neighbour sampler trained for the log's laser, or a feature-grid or pool sampler.
//! - [`localize`]: the replay loop, updating the filter as nav2_amcl does (after `update_min_d` metres or
//!   `update_min_a` radians), with optional injected odometry errors; progress and every update reach a
//!   [`localize::RunObserver`].
//! - [`mapping`]: occupancy-grid mapping with known poses, from a corrected log.
//! - [`evaluate`]: ATE, RPE, the relations metric, time within a distance, time to converge, and the
//!   best-fitting cluster of the end poses of runs without a reference.
//! - [`limits`]: the documented upper bounds of counts and sizes (particles, training scans, beams, runs, steps,
//!   picture sides, threads), checked before anything is allocated, and raised with `MCL_LIMITS`.
//!
//! Errors are [`Error`]s naming the file, line, key or scan they are about.
//!
//! ```
//! use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Pose2};
//! use mcl_localizer::localize::{Init, Localizer, RunOptions};
//! use mcl_localizer::params::LocalizationParams;
//! use mcl_logs::{LaserScan, Log, LogEvent};
//!
//! // A 4 m × 4 m room and a robot standing in it, scanning four times.
//! let mut map = OccupancyGrid::filled(GridGeometry::new(40, 40, 0.1, Pose2::IDENTITY)?, Occupancy::Free);
//! for i in 0..40 {
//!     for (x, y) in [(i, 0), (i, 39), (0, i), (39, i)] {
//!         map[(x, y)] = Occupancy::Occupied;
//!     }
//! }
//! let pose = Pose2::new(1.0, 2.0, 0.0);
//! let n = 61;
//! let inc = std::f64::consts::PI / (n - 1) as f64;
//! let ranges: Vec<f64> = (0..n)
//!     .map(|i| map.cast_ray(pose.position(), -std::f64::consts::FRAC_PI_2 + i as f64 * inc, 20.0, &Default::default()))
//!     .collect();
//! let scan = |t: f64| LogEvent::Laser(LaserScan {
//!     timestamp: t,
//!     ranges: ranges.clone(),
//!     angle_min: -std::f64::consts::FRAC_PI_2,
//!     angle_increment: inc,
//!     max_range: 20.0,
//!     laser_pose_in_robot: Pose2::IDENTITY,
//!     odom_pose: Pose2::IDENTITY,
//! });
//! let log = Log { events: (0..4).map(|t| scan(t as f64)).collect(), ..Log::default() };
//!
//! let localizer = Localizer::new(&LocalizationParams::default(), &map, 20.0)?;
//! let options = RunOptions { init: Init::Known(Pose2::new(1.1, 2.1, 0.05)), ..RunOptions::default() };
//! let out = localizer.run(&log, None, &options, &mut ())?;
//! assert_eq!(out.trajectory.points.len(), 4);
//! assert!(out.trajectory.points[3].pose.distance(&pose) < 0.3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod dual;
pub mod error;
pub mod evaluate;
pub mod inputs;
pub mod laser;
pub mod limits;
pub mod localize;
pub mod mapping;
pub mod params;

pub use error::{Error, Result};

/// The README's example, compiled and run as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
