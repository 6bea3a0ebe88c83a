//! Laser range-finder models: the beam model of the article (§2.2, Fig. 3b; Probabilistic Robotics table 6.1) and
//! the likelihood field (Probabilistic Robotics §6.4, table 6.3; the model of nav2_amcl and beluga).
//!
//! - [`beam`]: [`BeamModel`], a four-part [`crate::mixture`] per beam around the ray-cast range, with on-line
//!   ray casting or a precomputed [`mcl_geometry::RangeTable`] (the article's 16.9× speed-up, §6.4).
//! - [`likelihood_field`]: [`LikelihoodField`], a Gaussian of each end point's distance to the nearest obstacle
//!   mixed with a uniform, evaluated from a per-cell table of log-likelihoods.
//!
//! Both read a [`RangeScan`] and share what this module defines: the scan geometry used by the simulators
//! ([`ScanGeometry`]), the choice of beams ([`select_beams`]: `max_beams` evenly spaced beams, the article's 60 over
//! 180°, §6.4), the ray-casting back-end ([`RaycastBackend`]), and the reading policy:
//!
//! - a NaN or negative range is skipped (the beam contributes nothing), as is a beam whose angle is not finite;
//! - `+∞`, and any range at or beyond the model's maximum range or the scan's own `max_range`, is a max-range
//!   reading ("no return");
//! - a scan whose sensor pose is not finite has no usable beam: every pose gets log-likelihood 0.
//!
//! So no reading makes a model panic or return NaN for a finite pose.
//!
//! ```
//! use mcl_filter::{SensorModel, seeded};
//! use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Pose2};
//! use mcl_sensors::{BeamModelParams, LikelihoodFieldParams, RaycastBackend, ScanGeometry};
//!
//! // A 6 m × 4 m room at 5 cm with a pillar.
//! let geometry = GridGeometry::new(120, 80, 0.05, Pose2::IDENTITY).unwrap();
//! let mut map = OccupancyGrid::filled(geometry, Occupancy::Free);
//! for i in 0..120 {
//!     map[(i, 0)] = Occupancy::Occupied;
//!     map[(i, 79)] = Occupancy::Occupied;
//! }
//! for j in 0..80 {
//!     map[(0, j)] = Occupancy::Occupied;
//!     map[(119, j)] = Occupancy::Occupied;
//! }
//! for (i, j) in [(80, 40), (81, 40), (80, 41), (81, 41)] {
//!     map[(i, j)] = Occupancy::Occupied;
//! }
//!
//! // The beam model (nav2_amcl names, validated into a model), a scan simulated from it, and the likelihood of
//! // the true pose against a pose 0.3 m away.
//! let beam = BeamModelParams { laser_max_range: 20.0, ..Default::default() }.validate(&map)?;
//! let truth = Pose2::new(2.0, 1.5, 0.3);
//! let scan = beam.simulate(&truth, &ScanGeometry::front_180(181), &mut seeded(7));
//! let prepared = beam.prepare(&scan);
//! assert_eq!(prepared.len(), 60); // 60 of the 181 beams, evenly spread
//! let off = Pose2::new(2.3, 1.5, 0.3);
//! assert!(beam.log_likelihood(&prepared, &truth) > beam.log_likelihood(&prepared, &off));
//!
//! // The same with a precomputed range table, and with the likelihood field.
//! let backend = RaycastBackend::RangeTable { angle_bins: 360 };
//! let params = BeamModelParams { laser_max_range: 20.0, backend, ..Default::default() };
//! let tabled = params.validate(&map)?;
//! let prepared = tabled.prepare(&scan);
//! assert!(tabled.log_likelihood(&prepared, &truth) > tabled.log_likelihood(&prepared, &off));
//! let field = LikelihoodFieldParams { laser_max_range: 20.0, ..Default::default() }.validate(&map)?;
//! let prepared = field.prepare(&scan);
//! assert!(field.log_likelihood(&prepared, &truth) > field.log_likelihood(&prepared, &off));
//! # Ok::<(), mcl_sensors::SensorParamsError>(())
//! ```

pub mod beam;
pub mod likelihood_field;

pub use beam::{BeamModel, BeamModelParams, PreparedBeams};
pub use likelihood_field::{LfBeamDensity, LikelihoodField, LikelihoodFieldParams, PreparedEndpoints};

use crate::scan::RangeScan;
use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// How a beam model obtains the expected range `g(x, α)` of each beam.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RaycastBackend {
    /// Exact cell traversal at every evaluation ([`mcl_geometry::BlockMask::cast_grid`]).
    #[default]
    Online,
    /// A precomputed [`mcl_geometry::RangeTable`] with `angle_bins` heading bins over the full circle: the pose
    /// snaps to its cell's centre and each beam to the nearest bin (the article's pre-computed distances, §6.4).
    RangeTable {
        /// Heading bins over 2π (360 gives 1° bins).
        angle_bins: usize,
    },
    /// A [`mcl_geometry::CompressedRangeTable`] with `angle_bins` heading bins: each beam snaps to the nearest bin,
    /// the pose keeps its position (it moves at most half a cell across the beam, onto its lane's centre line).
    /// A fraction of the full table's memory on building maps, for the laser beam model (the sonar refuses it).
    CompressedTable {
        /// Heading bins over 2π (360 gives 1° bins).
        angle_bins: usize,
    },
}

/// The geometry of a simulated scan: `n_beams` beams at `angle_min + i · angle_increment` in the sensor frame,
/// the sensor at `sensor_in_robot`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScanGeometry {
    /// Angle of the first beam in the sensor frame, radians.
    pub angle_min: f64,
    /// Angle between consecutive beams, radians.
    pub angle_increment: f64,
    /// Number of beams.
    pub n_beams: usize,
    /// The sensor's pose in the robot frame.
    pub sensor_in_robot: Pose2,
}

impl ScanGeometry {
    /// `n_beams` beams evenly spread over the 180° in front of the robot, −90° to +90° both included (a SICK
    /// laser at the robot's centre; 181 beams give 1° steps, 361 beams 0.5° steps as in the CSAIL log).
    pub fn front_180(n_beams: usize) -> Self {
        let angle_increment = if n_beams > 1 { 2.0 * FRAC_PI_2 / (n_beams - 1) as f64 } else { 0.0 };
        let angle_min = if n_beams > 1 { -FRAC_PI_2 } else { 0.0 };
        Self { angle_min, angle_increment, n_beams, sensor_in_robot: Pose2::IDENTITY }
    }

    /// The same geometry with the sensor at `sensor_in_robot`.
    pub fn with_sensor(self, sensor_in_robot: Pose2) -> Self {
        Self { sensor_in_robot, ..self }
    }

    /// The angle of beam `i` in the sensor frame.
    #[inline]
    pub fn angle(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// The geometry of an existing scan.
    pub fn of_scan(scan: &RangeScan) -> Self {
        Self {
            angle_min: scan.angle_min,
            angle_increment: scan.angle_increment,
            n_beams: scan.len(),
            sensor_in_robot: scan.sensor_in_robot,
        }
    }
}

impl Default for ScanGeometry {
    /// 181 beams over 180° (1° steps) at the robot's centre.
    fn default() -> Self {
        Self::front_180(181)
    }
}

/// The indices of the beams a model uses out of a scan of `n` beams: all of them when `n ≤ max_beams`, else
/// `max_beams` indices evenly spread over the whole scan, first and last beam included (`round(k · (n − 1) /
/// (max_beams − 1))`), or the middle beam when `max_beams == 1`.
///
/// nav2_amcl steps by the integer `(n − 1) / (max_beams − 1)` from the first beam, which for 361 beams and
/// `max_beams = 60` stops at +87°; spreading over the whole scan keeps the field of view symmetric.
pub fn select_beams(n: usize, max_beams: usize) -> impl Iterator<Item = usize> {
    let take = n.min(max_beams);
    (0..take).map(move |k| {
        if take == n {
            k
        } else if take == 1 {
            (n - 1) / 2
        } else {
            // k · (n − 1) / (take − 1), rounded to nearest, in integers.
            (2 * k * (n - 1) + (take - 1)) / (2 * (take - 1))
        }
    })
}

/// The range limit beyond which a reading of `scan` counts as "no return" for a model of maximum range
/// `model_max`: the smaller of the two when the scan's own limit is a positive number.
#[inline]
pub(crate) fn no_return_limit(scan: &RangeScan, model_max: f64) -> f64 {
    if scan.max_range > 0.0 { scan.max_range.min(model_max) } else { model_max }
}

/// The pose of the sensor in the robot frame if it is usable (finite).
#[inline]
pub(crate) fn usable_sensor(scan: &RangeScan) -> Option<Pose2> {
    scan.sensor_in_robot.is_finite().then_some(scan.sensor_in_robot)
}
