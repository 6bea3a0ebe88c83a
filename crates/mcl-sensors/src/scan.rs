//! Range scans: the reading of a laser range finder or a sonar ring, in the sensor's own frame.

use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a scan is not usable.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ScanError {
    /// A scan geometry field is out of range.
    #[error("scan: {field} = {value} is out of range ({expected})")]
    Field {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A range is NaN or negative.
    #[error("scan: range {index} is {value}, expected a non-negative number or +inf (no return)")]
    BadRange {
        /// Beam index.
        index: usize,
        /// The value.
        value: f64,
    },
}

/// A scan of range beams at evenly spaced angles, in metres and radians.
///
/// Beam `i` points at `angle_min + i · angle_increment` in the sensor frame; the sensor sits at `sensor_in_robot`
/// in the robot frame. A range of `max_range` or more (or `+inf`) means "no return".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RangeScan {
    /// Angle of the first beam in the sensor frame, radians.
    pub angle_min: f64,
    /// Angle between consecutive beams, radians (negative for clockwise scans).
    pub angle_increment: f64,
    /// The sensor's maximum range, metres.
    pub max_range: f64,
    /// The sensor's pose in the robot frame.
    pub sensor_in_robot: Pose2,
    /// Ranges in metres.
    pub ranges: Vec<f64>,
}

impl RangeScan {
    /// The angle of beam `i` in the sensor frame.
    #[inline]
    pub fn angle(&self, i: usize) -> f64 {
        self.angle_min + i as f64 * self.angle_increment
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }

    /// Whether the scan has no beams.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }

    /// Whether beam `i` is a "no return" reading.
    #[inline]
    pub fn is_max(&self, i: usize) -> bool {
        self.ranges[i] >= self.max_range
    }

    /// The end points, in the frame of `pose`'s parent (the map for a pose in the map), of the beams that returned
    /// (finite and shorter than the maximum range), for a robot at `pose`.
    pub fn end_points(&self, pose: &Pose2) -> Vec<mcl_geometry::Point2> {
        let s = pose.compose(&self.sensor_in_robot);
        let returned = self.ranges.iter().enumerate().filter(|(_, r)| r.is_finite() && **r < self.max_range);
        returned
            .map(|(i, &r)| {
                let a = s.theta + self.angle(i);
                mcl_geometry::Point2::new(s.x + r * a.cos(), s.y + r * a.sin())
            })
            .collect()
    }

    /// Checks the geometry and the ranges: finite angles, positive finite `max_range`, finite sensor pose, and every
    /// range non-negative and not NaN (`+inf` is accepted as "no return").
    pub fn validate(&self) -> Result<(), ScanError> {
        let field = |field, value: f64, expected| Err(ScanError::Field { field, value, expected });
        if !self.angle_min.is_finite() {
            return field("angle_min", self.angle_min, "finite");
        }
        if !self.angle_increment.is_finite() {
            return field("angle_increment", self.angle_increment, "finite");
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return field("max_range", self.max_range, "> 0 and finite");
        }
        if !self.sensor_in_robot.is_finite() {
            return field("sensor_in_robot", f64::NAN, "finite");
        }
        for (index, &value) in self.ranges.iter().enumerate() {
            if value.is_nan() || value < 0.0 {
                return Err(ScanError::BadRange { index, value });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_points_are_the_returned_beams_in_the_parent_frame() {
        let scan = RangeScan {
            angle_min: 0.0,
            angle_increment: std::f64::consts::FRAC_PI_2,
            max_range: 10.0,
            sensor_in_robot: Pose2::new(0.5, 0.0, 0.0),
            ranges: vec![2.0, f64::INFINITY, 10.0, 1.0],
        };
        // Robot at (1, 1) facing +y: the sensor is at (1, 1.5); beam 0 points along +y, beam 3 along +x.
        let ends = scan.end_points(&Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2));
        assert_eq!(ends.len(), 2);
        assert!((ends[0].x - 1.0).abs() < 1e-12 && (ends[0].y - 3.5).abs() < 1e-12, "{:?}", ends[0]);
        assert!((ends[1].x - 2.0).abs() < 1e-12 && (ends[1].y - 1.5).abs() < 1e-12, "{:?}", ends[1]);
    }
}
