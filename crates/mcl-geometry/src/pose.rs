//! Rigid motions of the plane, SE(2): poses, points and angle arithmetic.

use std::f64::consts::{PI, TAU};

/// Wraps an angle into the half-open interval (−π, π].
///
/// Every heading stored by this workspace is kept in that interval, so that two equal headings compare equal.
#[inline]
pub fn wrap_angle(angle: f64) -> f64 {
    if angle > -PI && angle <= PI {
        return angle;
    }
    let mut a = angle.rem_euclid(TAU); // [0, 2π)
    if a > PI {
        a -= TAU;
    }
    a
}

/// The signed smallest rotation that takes heading `b` to heading `a`, in (−π, π].
#[inline]
pub fn angle_diff(a: f64, b: f64) -> f64 {
    wrap_angle(a - b)
}

/// A point (or free vector) in the plane, in metres.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Point2 {
    /// x coordinate in metres.
    pub x: f64,
    /// y coordinate in metres.
    pub y: f64,
}

impl Point2 {
    /// A point from its coordinates.
    #[inline]
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean norm of the vector from the origin to this point (`sqrt(x² + y²)`: for metre-scale coordinates
    /// the overflow protection of `hypot` is not needed, and `hypot` costs several times as much).
    #[inline]
    pub fn norm(self) -> f64 {
        (self.x * self.x + self.y * self.y).sqrt()
    }

    /// Euclidean distance to another point.
    #[inline]
    pub fn distance(self, other: Point2) -> f64 {
        self.distance_squared(other).sqrt()
    }

    /// Squared Euclidean distance to another point.
    #[inline]
    pub fn distance_squared(self, other: Point2) -> f64 {
        let (dx, dy) = (self.x - other.x, self.y - other.y);
        dx * dx + dy * dy
    }
}

/// A pose in SE(2): position `(x, y)` in metres and heading `theta` in radians, kept in (−π, π].
///
/// A pose `a` read as a transform maps points given in its own frame into the frame it is expressed in:
/// `a.transform_point(p_in_a)` is the same point in the parent frame. Composition follows that reading:
/// `map_from_robot.compose(&robot_from_sensor)` is `map_from_sensor`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose2 {
    /// x position in metres.
    pub x: f64,
    /// y position in metres.
    pub y: f64,
    /// Heading in radians, in (−π, π].
    pub theta: f64,
}

impl Pose2 {
    /// The identity transform.
    pub const IDENTITY: Pose2 = Pose2 { x: 0.0, y: 0.0, theta: 0.0 };

    /// A pose from its components; the heading is wrapped into (−π, π].
    #[inline]
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta: wrap_angle(theta) }
    }

    /// The position part of the pose.
    #[inline]
    pub fn position(&self) -> Point2 {
        Point2::new(self.x, self.y)
    }

    /// `self ⊕ other`: the transform that applies `other` first, then `self`.
    #[inline]
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(self.x + c * other.x - s * other.y, self.y + s * other.x + c * other.y, self.theta + other.theta)
    }

    /// The inverse transform: `self.compose(&self.inverse())` is the identity.
    #[inline]
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2::new(-c * self.x - s * self.y, s * self.x - c * self.y, -self.theta)
    }

    /// `self⁻¹ ⊕ other`: `other` expressed in the frame of `self` (the relative motion from `self` to `other`).
    #[inline]
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Maps a point given in this pose's frame into the parent frame.
    #[inline]
    pub fn transform_point(&self, p: Point2) -> Point2 {
        let (s, c) = self.theta.sin_cos();
        Point2::new(self.x + c * p.x - s * p.y, self.y + s * p.x + c * p.y)
    }

    /// Maps a point given in the parent frame into this pose's frame (the inverse of [`Pose2::transform_point`]).
    #[inline]
    pub fn inverse_transform_point(&self, p: Point2) -> Point2 {
        let (s, c) = self.theta.sin_cos();
        let dx = p.x - self.x;
        let dy = p.y - self.y;
        Point2::new(c * dx + s * dy, -s * dx + c * dy)
    }

    /// Distance between the positions of two poses, in metres.
    #[inline]
    pub fn distance(&self, other: &Pose2) -> f64 {
        self.position().distance(other.position())
    }

    /// Whether every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        for (input, expected) in [
            (0.0, 0.0),
            (PI, PI),
            (-PI, PI),
            (3.0 * PI, PI),
            (-3.0 * PI, PI),
            (TAU + 0.5, 0.5),
            (-TAU - 0.5, -0.5),
            (1e9, wrap_angle(1e9)),
        ] {
            let w = wrap_angle(input);
            assert!(w > -PI && w <= PI, "{input} wrapped to {w}");
            assert!((w - expected).abs() < 1e-9, "{input} wrapped to {w}, expected {expected}");
        }
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let i = a.compose(&a.inverse());
        assert!(i.x.abs() < 1e-12 && i.y.abs() < 1e-12 && i.theta.abs() < 1e-12);
    }

    #[test]
    fn transform_point_round_trip() {
        let a = Pose2::new(3.0, 1.0, -2.0);
        let p = Point2::new(0.3, 4.0);
        let q = a.inverse_transform_point(a.transform_point(p));
        assert!(p.distance(q) < 1e-12);
    }
}
