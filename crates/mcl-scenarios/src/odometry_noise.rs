//! Odometry simulated along a known trajectory: every relative motion between consecutive true poses is corrupted
//! by zero-mean Gaussian noise whose spread grows with the motion, as a differential-drive robot's wheel odometry
//! errs, and the noisy motions are composed into the odometry track. Replaying a SLAM-corrected log with this
//! odometry gives real scans, a known truth (the corrected poses) and odometry whose error law is known exactly.
//!
//! For consecutive true poses `c_{i−1}`, `c_i` with `rel = c_{i−1}⁻¹ ⊕ c_i = (dx, dy, dθ)`:
//!
//! - `s_t = trans_per_m · hypot(dx, dy) + trans_floor_m`, `s_r = rot_per_rad · |dθ| + rot_floor_rad`;
//! - `rel′ = (dx + s_t n₁, dy + s_t n₂, dθ + s_r n₃)` with `n₁, n₂, n₃` independent standard normal draws;
//! - `o_0 = c_0`, `o_i = o_{i−1} ⊕ rel′`.
//!
//! The default law is 5% of the distance + 2 cm per step in each of x and y, and 3% of the rotation + 1.5° per
//! step in heading: the size of the errors of a differential-drive robot's wheel encoders (wheel slip and
//! uncertain wheel base and radii), with a floor for the vibration and quantisation that err even when the robot
//! barely moves.

use crate::error::{Result, ScenarioError};
use mcl_filter::Rng;
use mcl_geometry::Pose2;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

/// The noise law (module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OdometryNoise {
    /// Translation spread per metre of the step's translation.
    pub trans_per_m: f64,
    /// Translation spread of every step, metres.
    pub trans_floor_m: f64,
    /// Heading spread per radian of the step's rotation.
    pub rot_per_rad: f64,
    /// Heading spread of every step, radians.
    pub rot_floor_rad: f64,
}

impl Default for OdometryNoise {
    fn default() -> Self {
        Self { trans_per_m: 0.05, trans_floor_m: 0.02, rot_per_rad: 0.03, rot_floor_rad: 1.5f64.to_radians() }
    }
}

impl OdometryNoise {
    /// No noise: the odometry is the truth.
    pub const NONE: Self = Self { trans_per_m: 0.0, trans_floor_m: 0.0, rot_per_rad: 0.0, rot_floor_rad: 0.0 };

    /// Checks that every spread is finite and non-negative.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("trans_per_m", self.trans_per_m),
            ("trans_floor_m", self.trans_floor_m),
            ("rot_per_rad", self.rot_per_rad),
            ("rot_floor_rad", self.rot_floor_rad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ScenarioError::Invalid(format!("odometry noise: `{name}` = {v} must be finite and >= 0")));
            }
        }
        Ok(())
    }

    /// The translation and heading spreads `(s_t, s_r)` of a step of relative motion `rel`.
    pub fn spreads(&self, rel: &Pose2) -> (f64, f64) {
        (
            self.trans_per_m * rel.x.hypot(rel.y) + self.trans_floor_m,
            self.rot_per_rad * rel.theta.abs() + self.rot_floor_rad,
        )
    }

    /// The odometry track along `truth` (one pose per true pose, starting at the first), drawing three standard
    /// normal numbers per step from `rng`, in step order.
    pub fn corrupt(&self, truth: &[Pose2], rng: &mut Rng) -> Result<Vec<Pose2>> {
        self.validate()?;
        if let Some((i, p)) = truth.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(ScenarioError::Invalid(format!("odometry noise: true pose {i} is not finite: {p:?}")));
        }
        let mut out = Vec::with_capacity(truth.len());
        let Some(&first) = truth.first() else { return Ok(out) };
        out.push(first);
        let mut o = first;
        for w in truth.windows(2) {
            let rel = w[0].between(&w[1]);
            let (st, sr) = self.spreads(&rel);
            let mut n = || -> f64 { StandardNormal.sample(rng) };
            let (n1, n2, n3) = (n(), n(), n());
            o = o.compose(&Pose2::new(rel.x + st * n1, rel.y + st * n2, rel.theta + sr * n3));
            out.push(o);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_filter::seeded;
    use mcl_geometry::angle_diff;

    /// A winding path of `n` poses with steps of 0 to 0.3 m and −0.4 to 0.4 rad, some of them standing still.
    fn path(n: usize) -> Vec<Pose2> {
        let mut p = Pose2::new(10.0, -4.0, 2.0);
        let mut out = vec![p];
        for i in 1..n {
            let f = i as f64;
            let d = if i % 7 == 0 { 0.0 } else { 0.15 + 0.15 * (0.37 * f).sin() };
            p = p.compose(&Pose2::new(d, 0.01 * (0.11 * f).cos(), 0.4 * (0.23 * f).sin()));
            out.push(p);
        }
        out
    }

    #[test]
    fn zero_noise_gives_the_truth_back() {
        let truth = path(2000);
        let odom = OdometryNoise::NONE.corrupt(&truth, &mut seeded(3)).unwrap();
        assert_eq!(odom.len(), truth.len());
        assert_eq!(odom[0], truth[0]);
        for (o, c) in odom.iter().zip(&truth) {
            assert!(o.distance(c) < 1e-9 && angle_diff(o.theta, c.theta).abs() < 1e-9, "{o:?} against {c:?}");
        }
    }

    /// The Wilson–Hilferty approximation of the `p` quantile of χ²(ν), with `z` the standard normal quantile of `p`.
    fn chi2_quantile(z: f64, nu: f64) -> f64 {
        let a = 2.0 / (9.0 * nu);
        nu * (1.0 - a + z * a.sqrt()).powi(3)
    }

    #[test]
    fn the_increments_have_the_stated_spreads() {
        // Standardised increment errors z = (rel′ − rel) / s are N(0, 1): Σ z² over n steps is χ²(n) per
        // component, and √n · mean(z) is standard normal. Bounds at z = ±4.9 (two-sided 1e-6 each; six of them).
        let truth = path(20_001);
        let noise = OdometryNoise::default();
        let odom = noise.corrupt(&truth, &mut seeded(11)).unwrap();
        let n = (truth.len() - 1) as f64;
        let mut sum = [0.0; 3];
        let mut sum_sq = [0.0; 3];
        for (c, o) in truth.windows(2).zip(odom.windows(2)) {
            let (rel, got) = (c[0].between(&c[1]), o[0].between(&o[1]));
            let (st, sr) = noise.spreads(&rel);
            let z = [(got.x - rel.x) / st, (got.y - rel.y) / st, angle_diff(got.theta, rel.theta) / sr];
            for k in 0..3 {
                sum[k] += z[k];
                sum_sq[k] += z[k] * z[k];
            }
        }
        let (lo, hi) = (chi2_quantile(-4.9, n), chi2_quantile(4.9, n));
        for k in 0..3 {
            assert!((lo..=hi).contains(&sum_sq[k]), "component {k}: Σz² = {} outside [{lo}, {hi}]", sum_sq[k]);
            assert!((sum[k] / n).abs() * n.sqrt() < 4.9, "component {k}: mean {}", sum[k] / n);
        }
        // The floor alone when the robot stands still; the share of the motion on top of it.
        assert_eq!(noise.spreads(&Pose2::IDENTITY), (0.02, 1.5f64.to_radians()));
        let (st, sr) = noise.spreads(&Pose2::new(0.3, 0.4, -0.5));
        assert!((st - 0.045).abs() < 1e-15 && (sr - (0.015 + 1.5f64.to_radians())).abs() < 1e-15);
    }

    #[test]
    fn a_seed_gives_one_track_and_bad_laws_are_refused() {
        let truth = path(50);
        let noise = OdometryNoise::default();
        let a = noise.corrupt(&truth, &mut seeded(5)).unwrap();
        assert_eq!(a, noise.corrupt(&truth, &mut seeded(5)).unwrap());
        assert_ne!(a, noise.corrupt(&truth, &mut seeded(6)).unwrap());
        assert!(noise.corrupt(&[], &mut seeded(5)).unwrap().is_empty());
        let bad = OdometryNoise { rot_floor_rad: -0.1, ..noise };
        assert!(bad.corrupt(&truth, &mut seeded(5)).unwrap_err().to_string().contains("rot_floor_rad"));
        let nan = [Pose2::IDENTITY, Pose2 { x: f64::NAN, y: 0.0, theta: 0.0 }];
        assert!(noise.corrupt(&nan, &mut seeded(5)).is_err());
    }
}
