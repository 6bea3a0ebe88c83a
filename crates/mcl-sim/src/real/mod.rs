//! Localisation on real robot data (SPEC §6): replaying CARMEN and CMU logs against ROS maps, parameter files with
//! nav2_amcl's names, learned dual samplers for real maps, occupancy mapping from corrected logs, evaluation
//! against reference trajectories and pictures of runs; the `mcl localize`, `evaluate`, `map`, `tree` and `render`
//! commands ([`cli`]) and the data the `real-*` experiments read ([`datasets`]).
//!
//! - [`params`]: the parameter file (flat or nav2's `amcl: ros__parameters:`), validated with errors naming the
//!   file, line and key.
//! - [`inputs`]: logs (format sniffed), maps, reference trajectories, frame transforms, initial poses.
//! - [`laser`]: log scans to [`mcl_sensors::RangeScan`], the laser model behind one `SensorModel`, the scan-to-map
//!   fit.
//! - [`dual`]: training, saving and loading the learned dual sampler of a map.
//! - [`localize`]: the replay loop (nav2's `update_min_d` / `update_min_a`, injected odometry errors).
//! - [`mapping`]: occupancy-grid mapping with known poses.
//! - [`evaluate`]: ATE, RPE, relations, time within, convergence.
//! - [`render`]: PNG and GIF pictures.
//! - [`datasets`]: where the CSAIL, Intel and Wean data live (full data folder or the small fixtures).

pub mod cli;
pub mod datasets;
pub mod dual;
pub mod evaluate;
pub mod inputs;
pub mod laser;
pub mod localize;
pub mod mapping;
pub mod params;
pub mod render;
pub mod runs;
