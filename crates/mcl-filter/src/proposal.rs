//! Fixed proposals over poses that know their density: uniform over a box, and a Gaussian around a pose. They
//! initialise the filter (global localisation, or a known start) and draw recovery samples. Uniform over a map's
//! free space lives with the maps and sensors, outside this crate.

use crate::model::Proposal;
use crate::rng::Rng;
use mcl_density_tree::sample_in_box;
use mcl_geometry::PoseBox;
use mcl_geometry::{Pose2, wrap_angle};
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::{PI, TAU};
use thiserror::Error;

/// A proposal that could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ProposalError {
    /// The box is empty, inverted, not finite, or its heading range leaves [−π, π].
    #[error("uniform proposal box is degenerate or its heading range leaves [-pi, pi]: {0:?}")]
    BadBox(PoseBox),
    /// A standard deviation is not positive and finite.
    #[error("gaussian proposal: `{field}` = {value} must be positive and finite")]
    BadStd {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The mean pose is not finite.
    #[error("gaussian proposal: mean pose {0:?} is not finite")]
    BadMean(Pose2),
}

/// The uniform density over a box of poses, `1 / V` inside (V in m²·rad), 0 outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformBox {
    bounds: PoseBox,
    log_density: f64,
}

impl UniformBox {
    /// A uniform proposal over `bounds`; its heading range must lie within [−π, π] (the full circle is
    /// [`PoseBox::planar`]).
    pub fn new(bounds: PoseBox) -> Result<Self, ProposalError> {
        if !bounds.is_valid() || bounds.min[2] < -PI || bounds.max[2] > PI {
            return Err(ProposalError::BadBox(bounds));
        }
        Ok(Self { bounds, log_density: -bounds.volume().ln() })
    }

    /// The box.
    pub fn bounds(&self) -> &PoseBox {
        &self.bounds
    }
}

impl Proposal for UniformBox {
    fn sample(&self, rng: &mut Rng) -> Pose2 {
        let p = sample_in_box(&self.bounds, rng);
        Pose2::new(p[0], p[1], p[2])
    }

    fn log_density(&self, pose: &Pose2) -> f64 {
        if self.bounds.contains([pose.x, pose.y, wrap_angle(pose.theta)]) {
            self.log_density
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// A Gaussian around a pose: independent normals in x and y, and a wrapped normal in heading,
/// `N(x; μx, σx²) · N(y; μy, σy²) · Σₖ N(θ + 2πk; μθ, σθ²)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussianProposal {
    mean: Pose2,
    std: [f64; 3],
    log_norm: f64,
    wraps: i32,
}

impl GaussianProposal {
    /// A Gaussian with standard deviations `std = [σx, σy, σθ]` (metres, metres, radians).
    pub fn new(mean: Pose2, std: [f64; 3]) -> Result<Self, ProposalError> {
        if !mean.is_finite() {
            return Err(ProposalError::BadMean(mean));
        }
        for (field, value) in ["std_x", "std_y", "std_theta"].into_iter().zip(std) {
            if !(value.is_finite() && value > 0.0) {
                return Err(ProposalError::BadStd { field, value });
            }
        }
        let log_norm = -1.5 * TAU.ln() - std.iter().map(|s| s.ln()).sum::<f64>();
        // Enough images of the heading density that the ones left out are below e^-32 of the peak.
        let wraps = ((8.0 * std[2]) / TAU).ceil() as i32 + 1;
        Ok(Self { mean: Pose2::new(mean.x, mean.y, mean.theta), std, log_norm, wraps })
    }

    /// The mean pose.
    pub fn mean(&self) -> Pose2 {
        self.mean
    }

    /// The standard deviations `[σx, σy, σθ]`.
    pub fn std(&self) -> [f64; 3] {
        self.std
    }
}

impl Proposal for GaussianProposal {
    fn sample(&self, rng: &mut Rng) -> Pose2 {
        let mut n = || -> f64 { StandardNormal.sample(rng) };
        let (a, b, c) = (n(), n(), n());
        Pose2::new(self.mean.x + self.std[0] * a, self.mean.y + self.std[1] * b, self.mean.theta + self.std[2] * c)
    }

    fn log_density(&self, pose: &Pose2) -> f64 {
        let dx = (pose.x - self.mean.x) / self.std[0];
        let dy = (pose.y - self.mean.y) / self.std[1];
        let d0 = wrap_angle(pose.theta - self.mean.theta);
        let mut heading = 0.0;
        for k in -self.wraps..=self.wraps {
            let d = (d0 + TAU * k as f64) / self.std[2];
            heading += (-0.5 * d * d).exp();
        }
        self.log_norm - 0.5 * (dx * dx + dy * dy) + heading.ln()
    }
}

/// Draws from a proposal with an explicit generator; a convenience for tests and examples.
pub fn sample_many<P: Proposal + ?Sized>(proposal: &P, n: usize, rng: &mut Rng) -> Vec<Pose2> {
    (0..n).map(|_| proposal.sample(rng)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn uniform_box_density_and_support() {
        let u = UniformBox::new(PoseBox::planar(0.0, 2.0, 0.0, 5.0)).unwrap();
        assert!((u.log_density(&Pose2::new(1.0, 1.0, 3.0)) + (10.0 * TAU).ln()).abs() < 1e-12);
        assert_eq!(u.log_density(&Pose2::new(-1.0, 1.0, 0.0)), f64::NEG_INFINITY);
        let mut rng = seeded(1);
        assert!(sample_many(&u, 1000, &mut rng).iter().all(|p| u.log_density(p).is_finite()));
        let wide = PoseBox { min: [0.0, 0.0, -4.0], max: [1.0, 1.0, 4.0] };
        assert!(matches!(UniformBox::new(wide), Err(ProposalError::BadBox(_))));
    }

    #[test]
    fn gaussian_density_integrates_over_the_circle() {
        for s in [0.1, 1.0, 3.0] {
            let g = GaussianProposal::new(Pose2::new(0.0, 0.0, 3.0), [1.0, 1.0, s]).unwrap();
            // Integrate the heading part on a grid at x = y = 0: it must give the planar normalisation.
            let n = 2000;
            let mut sum = 0.0;
            for i in 0..n {
                let th = -PI + (i as f64 + 0.5) * TAU / n as f64;
                sum += g.log_density(&Pose2::new(0.0, 0.0, th)).exp();
            }
            let integral = sum * TAU / n as f64 * TAU; // × 2π = 1 / N(0;0,1)²
            assert!((integral - 1.0).abs() < 1e-9, "σθ = {s}: {integral}");
        }
        assert!(matches!(
            GaussianProposal::new(Pose2::IDENTITY, [1.0, 0.0, 1.0]),
            Err(ProposalError::BadStd { field: "std_y", .. })
        ));
    }
}
