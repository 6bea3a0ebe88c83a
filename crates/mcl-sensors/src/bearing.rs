//! The bearing camera of the article's simulations (§2.5, Figs. 4, 5, 10–16), as reconstructed in docs/experiments.md.
//!
//! A camera with a narrow field of view (half-angle `half_fov`, range `max_range`) looks for landmarks of known
//! identity. For each landmark `j` and robot pose `x`, let `β_j(x)` be the landmark's bearing in the robot frame and
//! `v_j(x)` be 1 if the landmark is within range and `|β_j| ≤ half_fov`, else 0. The reading holds, per landmark,
//! either a bearing or nothing, generated as follows:
//!
//! - a landmark in view is detected with probability `p_detect`, its bearing `β_j + N(0, σ²)`;
//! - a landmark that was not detected (out of view or missed) produces a phantom with probability `p_false`, its
//!   bearing uniform in the field of view.
//!
//! Landmarks are conditionally independent given the pose, so with `d_j = v_j · p_detect`
//!
//! ```text
//! p(o | x) = Π_j  { d_j · N(b_j − β_j; σ) + (1 − d_j) · p_false · U(b_j)   if landmark j reported bearing b_j
//!                 { (1 − d_j) · (1 − p_false)                              if landmark j reported nothing
//! ```
//!
//! with `U(b) = 1 / (2 · half_fov)` inside the field of view and 0 outside. At noise level `p`:
//! `p_detect = 1 − p`, `p_false = p`, `σ = p · 50°`.
//!
//! The dual sampler ([`BearingDualSampler`]) draws from the detection term of one reported landmark, normalised over
//! the state space: it picks one reported landmark uniformly, a position uniformly in the part of the arena within
//! range of it, and the heading that puts the landmark at the reported bearing plus noise truncated to the field of
//! view. Its density is known in closed form, so the filter can weight its samples by `p(o | x) / q̄(x)`.

use mcl_filter::math::normal_cdf;
use mcl_filter::{DualSampler, Poses, Rng, SensorModel};
use mcl_geometry::{Point2, Pose2, fastmath, wrap_angle};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use thiserror::Error;

/// An axis-aligned rectangle of the plane, in metres (the landmark arena).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    /// Lower-left corner.
    pub min: Point2,
    /// Upper-right corner.
    pub max: Point2,
}

impl Rect {
    /// The rectangle `[x0, x1] × [y0, y1]`.
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Self { min: Point2::new(x0, y0), max: Point2::new(x1, y1) }
    }

    /// Area in m².
    pub fn area(&self) -> f64 {
        (self.max.x - self.min.x) * (self.max.y - self.min.y)
    }

    /// Whether the point lies inside (closed).
    #[inline]
    pub fn contains(&self, p: Point2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// Area of the intersection with the disc of radius `r` around `c`, exactly: the integrand over x is the clipped
    /// chord length, which between breakpoints is a sum of constants and `±sqrt(r² − (x − cx)²)`, integrated with
    /// its antiderivative `(u·sqrt(r² − u²) + r²·asin(u/r)) / 2`.
    pub fn disc_intersection_area(&self, c: Point2, r: f64) -> f64 {
        let x0 = self.min.x.max(c.x - r);
        let x1 = self.max.x.min(c.x + r);
        if r.is_nan() || r <= 0.0 || x1 <= x0 {
            return 0.0;
        }
        let half = |x: f64| (r * r - (x - c.x) * (x - c.x)).max(0.0).sqrt();
        // Antiderivative of sqrt(r² − u²).
        let f = |u: f64| {
            let u = u.clamp(-r, r);
            0.5 * (u * (r * r - u * u).max(0.0).sqrt() + r * r * (u / r).asin())
        };
        let mut cuts = vec![x0, x1];
        for d in [self.max.y - c.y, c.y - self.min.y] {
            let d = d.abs();
            if d < r {
                let w = (r * r - d * d).sqrt();
                cuts.extend([c.x - w, c.x + w].into_iter().filter(|&x| x > x0 && x < x1));
            }
        }
        cuts.sort_by(f64::total_cmp);
        let mut area = 0.0;
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if b <= a {
                continue;
            }
            let m = 0.5 * (a + b);
            let h = half(m);
            // On (a, b) the top is either the arc (cy + h) or the rectangle's top, and likewise the bottom.
            let top_is_arc = c.y + h < self.max.y;
            let bottom_is_arc = c.y - h > self.min.y;
            let top = if top_is_arc { c.y + h } else { self.max.y };
            let bottom = if bottom_is_arc { c.y - h } else { self.min.y };
            if top <= bottom {
                continue;
            }
            let arc = f(b - c.x) - f(a - c.x);
            let mut piece = 0.0;
            piece += if top_is_arc { c.y * (b - a) + arc } else { self.max.y * (b - a) };
            piece -= if bottom_is_arc { c.y * (b - a) - arc } else { self.min.y * (b - a) };
            area += piece;
        }
        area
    }
}

/// Why bearing-camera parameters were refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BearingParamsError {
    /// A field was out of range.
    #[error("bearing camera: {field} = {value} is out of range ({expected})")]
    OutOfRange {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// No landmark was given.
    #[error("bearing camera: at least one landmark is needed")]
    NoLandmarks,
    /// A reading had the wrong number of entries.
    #[error("bearing reading has {got} entries, the camera knows {expected} landmarks")]
    ReadingLength {
        /// Number of landmarks.
        expected: usize,
        /// Entries in the reading.
        got: usize,
    },
}

/// Parameters of the bearing camera; see the module documentation for the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BearingCameraParams {
    /// Landmark positions in the world frame, in metres; the index is the landmark's identity.
    pub landmarks: Vec<Point2>,
    /// Half-angle of the field of view, degrees (the landmark scenario: 30).
    pub half_fov_deg: f64,
    /// Detection range, metres (the landmark scenario: 8).
    pub max_range: f64,
    /// Probability that a landmark in view is detected (at noise level p: 1 − p).
    pub p_detect: f64,
    /// Probability that an undetected landmark produces a phantom bearing (at noise level p: p).
    pub p_false: f64,
    /// Standard deviation of the bearing noise, degrees (at noise level p: p · 50).
    pub sigma_deg: f64,
}

impl BearingCameraParams {
    /// The camera at noise level `p` (a fraction, 0.01 = 1%): `p_detect = 1 − p`, `p_false = p`,
    /// `σ = p · 50°`, ±30° field of view, 8 m range.
    pub fn at_noise_level(landmarks: Vec<Point2>, p: f64) -> Self {
        Self { landmarks, half_fov_deg: 30.0, max_range: 8.0, p_detect: 1.0 - p, p_false: p, sigma_deg: p * 50.0 }
    }

    /// Checks every field and returns the model.
    pub fn validate(&self) -> Result<BearingCamera, BearingParamsError> {
        let bad = |field, value: f64, expected| Err(BearingParamsError::OutOfRange { field, value, expected });
        if self.landmarks.is_empty() {
            return Err(BearingParamsError::NoLandmarks);
        }
        if let Some(l) = self.landmarks.iter().find(|l| !(l.x.is_finite() && l.y.is_finite())) {
            return bad("landmarks", if l.x.is_finite() { l.y } else { l.x }, "finite coordinates");
        }
        if !(self.half_fov_deg > 0.0 && self.half_fov_deg <= 180.0) {
            return bad("half_fov_deg", self.half_fov_deg, "in (0, 180]");
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad("max_range", self.max_range, "> 0");
        }
        if !(0.0..=1.0).contains(&self.p_detect) {
            return bad("p_detect", self.p_detect, "in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.p_false) {
            return bad("p_false", self.p_false, "in [0, 1]");
        }
        if !(self.sigma_deg.is_finite() && self.sigma_deg > 0.0) {
            return bad("sigma_deg", self.sigma_deg, "> 0");
        }
        let half_fov = self.half_fov_deg.to_radians();
        let sigma = self.sigma_deg.to_radians();
        Ok(BearingCamera {
            landmarks: self.landmarks.clone(),
            half_fov,
            max_range: self.max_range,
            max_range_sq: self.max_range * self.max_range,
            p_detect: self.p_detect,
            p_false: self.p_false,
            sigma,
            tan_half_fov: half_fov.tan(),
            phantom_density: 1.0 / (2.0 * half_fov),
            gauss_norm: 1.0 / (sigma * TAU.sqrt()),
            inv_two_sigma_sq: 1.0 / (2.0 * sigma * sigma),
        })
    }
}

/// One camera reading: per landmark (by identity), the reported bearing in radians in the robot frame, or `None`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BearingReading {
    /// `bearings[j]` is landmark `j`'s reported bearing.
    pub bearings: Vec<Option<f64>>,
}

impl BearingReading {
    /// Number of reported bearings.
    pub fn detections(&self) -> usize {
        self.bearings.iter().filter(|b| b.is_some()).count()
    }
}

/// The validated bearing-camera model; see the module documentation for `p(o | x)`.
#[derive(Clone, Debug)]
pub struct BearingCamera {
    landmarks: Vec<Point2>,
    half_fov: f64,
    max_range: f64,
    max_range_sq: f64,
    p_detect: f64,
    p_false: f64,
    sigma: f64,
    tan_half_fov: f64,
    phantom_density: f64,
    gauss_norm: f64,
    inv_two_sigma_sq: f64,
}

impl BearingCamera {
    /// The landmarks, by identity.
    pub fn landmarks(&self) -> &[Point2] {
        &self.landmarks
    }

    /// Half-angle of the field of view in radians.
    pub fn half_fov(&self) -> f64 {
        self.half_fov
    }

    /// Detection range in metres.
    pub fn max_range(&self) -> f64 {
        self.max_range
    }

    /// Bearing noise standard deviation in radians.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Bearing of landmark `j` seen from `pose`, and whether it is in view.
    #[inline]
    pub fn bearing_of(&self, pose: &Pose2, j: usize) -> (f64, bool) {
        let (s, c) = fastmath::sin_cos(pose.theta);
        let (fx, fy, d2) = self.in_robot_frame(pose.x, pose.y, s, c, j);
        (fastmath::atan2(fy, fx), self.in_view(fx, fy, d2))
    }

    /// Landmark `j` in the frame of a robot at `(x, y)` with heading sine `s` and cosine `c`: forward and left
    /// components and squared distance.
    #[inline]
    fn in_robot_frame(&self, x: f64, y: f64, s: f64, c: f64, j: usize) -> (f64, f64, f64) {
        let l = self.landmarks[j];
        let dx = l.x - x;
        let dy = l.y - y;
        (c * dx + s * dy, -s * dx + c * dy, dx * dx + dy * dy)
    }

    /// Whether a landmark at `(fx, fy)` in the robot frame, `d2` away squared, is in view; for fields of view
    /// narrower than a half turn this needs no angle: |β| ≤ half_fov ⇔ fx > 0 and |fy| ≤ tan(half_fov) · fx.
    #[inline]
    fn in_view(&self, fx: f64, fy: f64, d2: f64) -> bool {
        d2 <= self.max_range_sq
            && if self.half_fov < FRAC_PI_2 {
                fx > 0.0 && fy.abs() <= self.tan_half_fov * fx
            } else {
                fastmath::atan2(fy, fx).abs() <= self.half_fov
            }
    }

    /// `p(o_j | x)` for a landmark at `(fx, fy)` in the robot frame (module documentation).
    #[inline]
    fn factor(&self, fx: f64, fy: f64, d2: f64, reading: Option<f64>) -> f64 {
        let in_view = self.in_view(fx, fy, d2);
        match reading {
            None => {
                if in_view {
                    (1.0 - self.p_detect) * (1.0 - self.p_false)
                } else {
                    1.0 - self.p_false
                }
            }
            Some(b) => {
                let phantom = if b.abs() <= self.half_fov { self.p_false * self.phantom_density } else { 0.0 };
                if in_view {
                    let e = wrap_angle(b - fastmath::atan2(fy, fx));
                    let gauss = self.gauss_norm * (-e * e * self.inv_two_sigma_sq).exp();
                    self.p_detect * gauss + (1.0 - self.p_detect) * phantom
                } else {
                    phantom
                }
            }
        }
    }

    /// The per-landmark likelihood `p(o_j | x)` of one entry of a reading (module documentation).
    #[inline]
    pub fn landmark_likelihood(&self, pose: &Pose2, j: usize, reading: Option<f64>) -> f64 {
        let (s, c) = fastmath::sin_cos(pose.theta);
        let (fx, fy, d2) = self.in_robot_frame(pose.x, pose.y, s, c, j);
        self.factor(fx, fy, d2, reading)
    }

    /// Draws a reading `o ~ p(o | x)` (module documentation).
    pub fn simulate(&self, pose: &Pose2, rng: &mut Rng) -> BearingReading {
        let bearings = (0..self.landmarks.len())
            .map(|j| {
                let (beta, in_view) = self.bearing_of(pose, j);
                if in_view && rng.random::<f64>() < self.p_detect {
                    let n: f64 = StandardNormal.sample(rng);
                    Some(wrap_angle(beta + self.sigma * n))
                } else if rng.random::<f64>() < self.p_false {
                    Some((2.0 * rng.random::<f64>() - 1.0) * self.half_fov)
                } else {
                    None
                }
            })
            .collect();
        BearingReading { bearings }
    }

    /// Checks that a reading matches the camera (one entry per landmark, finite bearings).
    pub fn check_reading(&self, reading: &BearingReading) -> Result<(), BearingParamsError> {
        if reading.bearings.len() != self.landmarks.len() {
            return Err(BearingParamsError::ReadingLength {
                expected: self.landmarks.len(),
                got: reading.bearings.len(),
            });
        }
        Ok(())
    }
}

/// A bearing reading conditioned for evaluation: entries with non-finite bearings count as "nothing reported",
/// entries beyond the camera's landmarks are ignored.
#[derive(Clone, Debug)]
pub struct PreparedBearings {
    entries: Vec<Option<f64>>,
}

impl SensorModel for BearingCamera {
    type Reading = BearingReading;
    type Prepared = PreparedBearings;

    fn prepare(&self, reading: &BearingReading) -> PreparedBearings {
        let mut entries: Vec<Option<f64>> = reading
            .bearings
            .iter()
            .take(self.landmarks.len())
            .map(|b| b.filter(|v| v.is_finite()).map(wrap_angle))
            .collect();
        entries.resize(self.landmarks.len(), None);
        PreparedBearings { entries }
    }

    fn log_likelihoods(&self, prepared: &PreparedBearings, poses: Poses<'_>, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate().take(poses.len()) {
            let (s, c) = fastmath::sin_cos(poses.theta[i]);
            let mut lik = 1.0;
            for (j, entry) in prepared.entries.iter().enumerate() {
                let (fx, fy, d2) = self.in_robot_frame(poses.x[i], poses.y[i], s, c, j);
                lik *= self.factor(fx, fy, d2, *entry);
            }
            *o = lik.ln();
        }
    }
}

/// The dual sampler of the bearing camera (module documentation), over a rectangular arena.
#[derive(Clone, Debug)]
pub struct BearingDualSampler {
    camera: BearingCamera,
    arena: Rect,
    /// Area of the arena within range of each landmark.
    reach_area: Vec<f64>,
}

/// One reported landmark as the dual sampler uses it.
#[derive(Clone, Copy, Debug)]
struct Detection {
    landmark: usize,
    bearing: f64,
    /// Probability that the truncated heading noise keeps the bearing in the field of view.
    fov_mass: f64,
}

/// A reading conditioned for dual sampling.
#[derive(Clone, Debug)]
pub struct PreparedDual {
    detections: Vec<Detection>,
}

impl BearingDualSampler {
    /// A dual sampler for `camera` over `arena`.
    pub fn new(camera: BearingCamera, arena: Rect) -> Self {
        let reach_area = camera.landmarks.iter().map(|&l| arena.disc_intersection_area(l, camera.max_range)).collect();
        Self { camera, arena, reach_area }
    }

    /// The arena the sampler draws positions from.
    pub fn arena(&self) -> Rect {
        self.arena
    }

    fn uniform_log_density(&self) -> f64 {
        -(self.arena.area() * TAU).ln()
    }

    /// Density of one detection's component at a pose whose heading has the given sine and cosine.
    fn component_density(&self, det: &Detection, pose: &Pose2, sin: f64, cos: f64) -> f64 {
        let l = self.camera.landmarks[det.landmark];
        let p = pose.position();
        if !self.arena.contains(p)
            || p.distance_squared(l) > self.camera.max_range_sq
            || self.reach_area[det.landmark] <= 0.0
        {
            return 0.0;
        }
        let (fx, fy, _) = self.camera.in_robot_frame(pose.x, pose.y, sin, cos, det.landmark);
        let beta = fastmath::atan2(fy, fx);
        if beta.abs() > self.camera.half_fov {
            return 0.0;
        }
        let e = wrap_angle(beta - det.bearing);
        let s = self.camera.sigma;
        let gauss = (-0.5 * (e / s) * (e / s)).exp() / (s * TAU.sqrt());
        gauss / det.fov_mass / self.reach_area[det.landmark]
    }
}

impl DualSampler for BearingDualSampler {
    type Reading = BearingReading;
    type Prepared = PreparedDual;

    fn prepare(&self, reading: &BearingReading) -> Option<PreparedDual> {
        let s = self.camera.sigma;
        let fov = self.camera.half_fov;
        let detections = reading
            .bearings
            .iter()
            .take(self.camera.landmarks.len())
            .enumerate()
            .filter_map(|(landmark, b)| {
                let b = wrap_angle((*b)?);
                if !b.is_finite() || self.reach_area[landmark] <= 0.0 {
                    return None;
                }
                let fov_mass = normal_cdf((fov - b) / s) - normal_cdf((-fov - b) / s);
                (fov_mass > 1e-12).then_some(Detection { landmark, bearing: b, fov_mass })
            })
            .collect();
        // With no usable detection the proposal is uniform over the arena.
        Some(PreparedDual { detections })
    }

    fn sample(&self, prepared: &PreparedDual, rng: &mut Rng) -> Pose2 {
        let a = self.arena;
        if prepared.detections.is_empty() {
            return Pose2::new(
                a.min.x + rng.random::<f64>() * (a.max.x - a.min.x),
                a.min.y + rng.random::<f64>() * (a.max.y - a.min.y),
                PI * (2.0 * rng.random::<f64>() - 1.0),
            );
        }
        let det = prepared.detections[rng.random_range(0..prepared.detections.len())];
        let l = self.camera.landmarks[det.landmark];
        let r = self.camera.max_range;
        // Position: uniform over the part of the arena within range of the landmark, by rejection from the
        // bounding box of that part (`prepare` keeps only landmarks whose part has a positive area).
        let (x0, x1) = ((l.x - r).max(a.min.x), (l.x + r).min(a.max.x));
        let (y0, y1) = ((l.y - r).max(a.min.y), (l.y + r).min(a.max.y));
        let pos = loop {
            let p = Point2::new(x0 + rng.random::<f64>() * (x1 - x0), y0 + rng.random::<f64>() * (y1 - y0));
            if p.distance_squared(l) <= r * r {
                break p;
            }
        };
        // Heading: the landmark's bearing is the reported one plus noise, truncated to the field of view.
        let fov = self.camera.half_fov;
        let beta = loop {
            let n: f64 = StandardNormal.sample(rng);
            let beta = det.bearing + self.camera.sigma * n;
            if beta.abs() <= fov {
                break beta;
            }
        };
        Pose2::new(pos.x, pos.y, fastmath::atan2(l.y - pos.y, l.x - pos.x) - beta)
    }

    fn log_density(&self, prepared: &PreparedDual, pose: &Pose2) -> Option<f64> {
        if prepared.detections.is_empty() {
            return Some(if self.arena.contains(pose.position()) {
                self.uniform_log_density()
            } else {
                f64::NEG_INFINITY
            });
        }
        // The heading's sine and cosine once per pose, not once per detection.
        let (sin, cos) = fastmath::sin_cos(pose.theta);
        let sum: f64 = prepared.detections.iter().map(|d| self.component_density(d, pose, sin, cos)).sum();
        Some((sum / prepared.detections.len() as f64).ln())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn landmarks() -> Vec<Point2> {
        vec![Point2::new(2.0, 8.0), Point2::new(8.0, 8.5), Point2::new(5.0, 1.5)]
    }

    #[test]
    fn disc_intersection_area_matches_geometry() {
        let r = Rect::new(0.0, 0.0, 10.0, 10.0);
        // A disc fully inside.
        assert!((r.disc_intersection_area(Point2::new(5.0, 5.0), 2.0) - PI * 4.0).abs() < 1e-6);
        // A disc centred on an edge: half of it.
        assert!((r.disc_intersection_area(Point2::new(5.0, 0.0), 2.0) - PI * 2.0).abs() < 1e-6);
        // A disc centred on a corner: a quarter.
        assert!((r.disc_intersection_area(Point2::new(0.0, 0.0), 3.0) - PI * 9.0 / 4.0).abs() < 1e-6);
        // A disc covering the whole arena.
        assert!((r.disc_intersection_area(Point2::new(5.0, 5.0), 20.0) - 100.0).abs() < 1e-6);
        // A general position against a fine brute-force count.
        let (c, rad) = (Point2::new(8.0, 8.5), 8.0);
        let n = 2000;
        let mut inside = 0usize;
        for i in 0..n {
            for j in 0..n {
                let p = Point2::new((i as f64 + 0.5) * 10.0 / n as f64, (j as f64 + 0.5) * 10.0 / n as f64);
                inside += usize::from(p.distance(c) <= rad);
            }
        }
        let brute = inside as f64 * 100.0 / (n * n) as f64;
        assert!(
            (r.disc_intersection_area(c, rad) - brute).abs() < 0.01,
            "{} vs {brute}",
            r.disc_intersection_area(c, rad)
        );
    }

    #[test]
    fn invalid_parameters_are_refused() {
        let mut p = BearingCameraParams::at_noise_level(landmarks(), 0.1);
        p.sigma_deg = 0.0;
        assert!(matches!(p.validate(), Err(BearingParamsError::OutOfRange { field: "sigma_deg", .. })));
        let p = BearingCameraParams::at_noise_level(vec![], 0.1);
        assert_eq!(p.validate().unwrap_err(), BearingParamsError::NoLandmarks);
        let p = BearingCameraParams::at_noise_level(landmarks(), 1.5);
        assert!(matches!(p.validate(), Err(BearingParamsError::OutOfRange { field: "p_detect", .. })));
    }

    #[test]
    fn reading_probability_sums_to_one_per_landmark() {
        // P(nothing) + ∫ p(b) db = 1 for a landmark in view and one out of view, by quadrature over bearings.
        let cam = BearingCameraParams::at_noise_level(landmarks(), 0.2).validate().unwrap();
        let in_view = Pose2::new(2.0, 4.0, std::f64::consts::FRAC_PI_2);
        let out_of_view = Pose2::new(2.0, 4.0, -std::f64::consts::FRAC_PI_2);
        for pose in [in_view, out_of_view] {
            let n = 200_000;
            let h = TAU / n as f64;
            let integral: f64 =
                (0..n).map(|k| cam.landmark_likelihood(&pose, 0, Some(-PI + (k as f64 + 0.5) * h)) * h).sum();
            let total = integral + cam.landmark_likelihood(&pose, 0, None);
            // The phantom density's edges cost O(h · density) = O(1e-5) with the midpoint rule.
            assert!((total - 1.0).abs() < 1e-4, "total probability {total}");
        }
    }
}
