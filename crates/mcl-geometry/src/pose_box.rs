//! Axis-aligned boxes over poses `(x, y, θ)`: the domain of belief trees, learned samplers, uniform proposals and
//! grid histograms.

use std::f64::consts::PI;

/// An axis-aligned box over poses `(x, y, θ)`; θ usually spans the whole circle `[−π, π]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseBox {
    /// Lower corner `(x, y, θ)`.
    pub min: [f64; 3],
    /// Upper corner `(x, y, θ)`.
    pub max: [f64; 3],
}

impl PoseBox {
    /// The box `[x0, x1] × [y0, y1] × [−π, π]`.
    pub fn planar(x0: f64, x1: f64, y0: f64, y1: f64) -> Self {
        Self { min: [x0, y0, -PI], max: [x1, y1, PI] }
    }

    /// Volume in m²·rad.
    pub fn volume(&self) -> f64 {
        (0..3).map(|d| self.max[d] - self.min[d]).product()
    }

    /// Whether the box is non-degenerate and finite.
    pub fn is_valid(&self) -> bool {
        (0..3).all(|d| self.min[d].is_finite() && self.max[d].is_finite() && self.max[d] > self.min[d])
    }

    /// Whether a point (θ already wrapped) lies in the box (closed).
    #[inline]
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|d| p[d] >= self.min[d] && p[d] <= self.max[d])
    }

    /// The point at fractions `u` of the way from the lower to the upper corner along each axis: a uniform draw
    /// from the box when each `u[d]` is uniform in [0, 1).
    #[inline]
    pub fn point_at(&self, u: [f64; 3]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (d, v) in p.iter_mut().enumerate() {
            *v = self.min[d] + u[d] * (self.max[d] - self.min[d]);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volume_containment_and_interpolation() {
        let b = PoseBox { min: [0.0, 1.0, -1.0], max: [2.0, 4.0, 1.0] };
        assert!(b.is_valid());
        assert_eq!(b.volume(), 12.0);
        assert!(b.contains([2.0, 1.0, 0.0]) && !b.contains([2.1, 1.0, 0.0]));
        assert_eq!(b.point_at([0.5, 0.0, 1.0]), [1.0, 1.0, 1.0]);
        assert!(!PoseBox::planar(1.0, 1.0, 0.0, 1.0).is_valid());
        assert!(!PoseBox { min: [0.0, 0.0, 0.0], max: [f64::INFINITY, 1.0, 1.0] }.is_valid());
    }
}
