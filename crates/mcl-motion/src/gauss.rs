//! One-dimensional Gaussians conditioned once per motion: fast standard-normal draws, the log density on the line
//! and the log density of the wrapped normal on the circle.
//!
//! A motion parameter of the odometry model (a rotation or a translation) is `N(mean, σ²)` on the real line. A
//! rotation parameter reaches the pose only modulo 2π, so the density of the resulting heading is the wrapped
//! normal `Σ_j N(e + 2πj; 0, σ²)`; [`Gaussian::log_density_wrapped`] sums every term that can matter in `f64`.

use mcl_geometry::wrap_angle;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::{PI, TAU};

/// `ln √(2π)`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// `ln 2π`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Standard deviation from which the wrapped normal is the uniform density on the circle in `f64`.
const WRAPPED_UNIFORM_STDDEV: f64 = 10.0;

/// One standard-normal draw (rand_distr's Ziggurat: one 64-bit word and a table look-up in ~99 % of draws).
#[inline(always)]
pub(crate) fn standard_normal<R: rand::Rng + ?Sized>(rng: &mut R) -> f64 {
    <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
}

/// Wraps an angle that is at most one turn outside (−π, π] with one comparison, falling back to the general wrap.
#[inline(always)]
pub(crate) fn wrap_near(a: f64) -> f64 {
    let w = if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        a
    };
    if w > -PI && w <= PI { w } else { wrap_angle(a) }
}

/// A Gaussian `N(mean, stddev²)` on the real line with its normalising constant precomputed.
///
/// Invariant: `stddev` is finite and positive (the model's noise floor guarantees it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gaussian {
    /// Mean (metres or radians).
    pub mean: f64,
    /// Standard deviation, > 0.
    pub stddev: f64,
    inv_stddev: f64,
    /// `1 / σ²`.
    inv_var: f64,
    /// `−ln σ − ln √(2π)`.
    log_norm: f64,
}

/// More 2π shifts than any σ below [`WRAPPED_UNIFORM_STDDEV`] needs; bounds the loop of
/// [`Gaussian::log_density_wrapped`].
const MAX_WRAPS: u32 = 32;

/// Log ratio below which a term of a sum is dropped: e^−40 ≈ 4e−18, below half an ulp of the sum's largest term.
const NEGLIGIBLE_LOG_RATIO: f64 = -40.0;

impl Gaussian {
    /// A Gaussian with the given mean and a positive standard deviation.
    pub(crate) fn new(mean: f64, stddev: f64) -> Self {
        let inv_stddev = 1.0 / stddev;
        Self { mean, stddev, inv_stddev, inv_var: inv_stddev * inv_stddev, log_norm: -stddev.ln() - LN_SQRT_2PI }
    }

    /// One draw `mean + stddev · z`, `z ~ N(0, 1)`.
    #[inline(always)]
    pub(crate) fn sample<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        self.mean + self.stddev * standard_normal(rng)
    }

    /// `ln N(v; mean, σ²)` on the real line.
    #[inline]
    pub fn log_density(&self, v: f64) -> f64 {
        let z = (v - self.mean) * self.inv_stddev;
        -0.5 * z * z + self.log_norm
    }

    /// `ln Σ_j N(v + 2πj; mean, σ²)`: the log density at the angle `v` of the wrapped normal on the circle, a
    /// proper density over any interval of length 2π. Every term above e^−40 of the largest is summed; from
    /// σ = 10 on the result is the uniform density `−ln 2π`, which the wrapped normal then equals to within
    /// exp(−σ²/2) < 1e−21 relative (its Fourier series is (1/2π)(1 + 2 Σ_n exp(−n²σ²/2) cos(n e))).
    #[inline]
    pub fn log_density_wrapped(&self, v: f64) -> f64 {
        if self.stddev >= WRAPPED_UNIFORM_STDDEV {
            return -LN_2PI;
        }
        let e0 = wrap_near(v - self.mean);
        let z0 = e0 * self.inv_stddev;
        let base = -0.5 * z0 * z0 + self.log_norm;
        // With e0 in (−π, π] the j = 0 term is the largest. Relative to it, the shifts ±2πj have log ratios
        // −2πj (πj ∓ |e0|) / σ², the nearer one (with −) decreasing in j: stop when it is negligible.
        // For σ < 10 that happens by j = 15 (2π²j²/σ² > 40); NaN input also stops the loop at once.
        let a = e0.abs();
        let mut rest = 0.0;
        for j in 1..=MAX_WRAPS {
            let shift = TAU * f64::from(j);
            let near = -shift * (0.5 * shift - a) * self.inv_var;
            if near.is_nan() || near < NEGLIGIBLE_LOG_RATIO {
                break;
            }
            rest += near.exp();
            let far = -shift * (0.5 * shift + a) * self.inv_var;
            if far >= NEGLIGIBLE_LOG_RATIO {
                rest += far.exp();
            }
        }
        if rest == 0.0 { base } else { base + rest.ln_1p() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wrapped density integrates to one over a turn, also when σ is large enough for many wraps to matter.
    #[test]
    fn wrapped_normal_integrates_to_one_over_a_turn() {
        for &(mean, sd) in &[(0.3, 0.05), (3.0, 0.8), (-2.0, 2.5), (1.0, 9.0), (0.5, 30.0)] {
            let g = Gaussian::new(mean, sd);
            let n = 20_000;
            let h = TAU / n as f64;
            let total: f64 = (0..n).map(|i| (g.log_density_wrapped(-PI + (i as f64 + 0.5) * h)).exp() * h).sum();
            assert!((total - 1.0).abs() < 1e-9, "σ = {sd}: ∫ = {total}");
        }
    }

    /// For a narrow Gaussian far from ±π the wrapped density equals the line density.
    #[test]
    fn wrapped_normal_matches_line_density_when_narrow() {
        let g = Gaussian::new(0.2, 0.1);
        for v in [-0.3, 0.0, 0.2, 0.55] {
            assert!((g.log_density_wrapped(v) - g.log_density(v)).abs() < 1e-12);
        }
        // Far in the tail the log density stays finite (no underflow to −∞).
        assert!(g.log_density_wrapped(3.0).is_finite());
    }

    #[test]
    fn wrapped_normal_of_non_finite_angles_is_nan() {
        let g = Gaussian::new(0.1, 0.7);
        assert!(g.log_density_wrapped(f64::NAN).is_nan());
        assert!(g.log_density_wrapped(f64::INFINITY).is_nan());
    }

    #[test]
    fn wrap_near_agrees_with_wrap_angle() {
        for a in [-10.0, -3.5, -PI, -1.0, 0.0, PI, 3.5, 7.0, 40.0] {
            assert!((wrap_near(a) - wrap_angle(a)).abs() < 1e-12, "{a}");
        }
    }
}
