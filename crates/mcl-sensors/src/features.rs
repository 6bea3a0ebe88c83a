//! Features of range scans for the learned dual samplers of the article's §5: a low-dimensional vector `f(o)` that
//! is treated as a sufficient statistic of the scan, `p(o | x) / π(o) ≈ p(f(o) | x) / π(f(o))` (eq. 27).
//!
//! - [`ArticleFeatures`]: the article's three numbers: the centre of gravity of the area enclosed by connecting the
//!   scan's end points, in the robot's frame, in polar coordinates (distance, bearing), and the mean range.
//! - [`RobustFeatures`]: the same centre of gravity from ranges clipped at a few metres (default 8 m), the median
//!   range instead of the mean, and optionally the minimum, the maximum and sector means (real ranges
//!   often exceed the map's, through glass and open doors, and a single long beam moves the mean and the centre of
//!   gravity a lot; clipping and the median bound its influence).
//! - [`Subsampled`]: any feature map computed on `n` evenly spaced beams of the scan, so that a sampler trained on
//!   simulated 60-beam scans is queried with the same 60 beams of a real 361-beam scan.
//!
//! # The centre of gravity
//!
//! The enclosed area is the polygon `S, e₀, e₁, …, e_{n−1}` where `S` is the sensor's position and `e_i` the end
//! point of beam `i`. Its area centroid is computed exactly with the shoelace formula: the polygon is the fan of
//! triangles `(S, e_i, e_{i+1})`, with signed areas `A_i = ½ (e_i × e_{i+1})` relative to `S` and centroids
//! `(S + e_i + e_{i+1}) / 3`; the centroid is `Σ A_i c_i / Σ A_i`. When the beams go all the way round (a sonar ring,
//! `n · |Δα| ≥ 2π − |Δα| / 2`) the closing triangle `(S, e_{n−1}, e₀)` is included. If the area is zero (one beam,
//! or every range zero) the centroid is the mean of the end points; with no end point at all it is NaN. The point
//! is then expressed in the robot frame (`sensor_in_robot` applied) and in polar coordinates
//! `(|c|, atan2(c_y, c_x))`.
//!
//! # Max-range beams ("no return", `r ≥ max_range` or `+∞`)
//!
//! - [`ArticleFeatures`]: a no-return beam has no end point, so it is left out of the polygon (the end points of
//!   the beams on either side are connected) and of the mean. A scan without any return has NaN features, which
//!   the samplers refuse. (Counting no-returns at the maximum range instead would let one failed beam of an 80 m
//!   laser dominate the polygon's area and the mean.)
//! - [`RobustFeatures`]: every range is clipped at `clip_range`. In the polygon, no-return beams are left out by
//!   default ([`RobustFeatureConfig::skip_no_returns`]; otherwise they read as `clip_range`), unless the scan has no
//!   return at all, in which case every beam reads as `clip_range`. In the median, the maximum and the sector means
//!   a no-return reads as `clip_range` ("far", like any range beyond the clip); the minimum is the smallest clipped
//!   range. So the robust features are defined for every scan with at least one beam.
//!
//! Features assume a valid scan ([`RangeScan::validate`]): a NaN range makes the features NaN, which the learned
//! samplers refuse (training drops such tuples, a query proposes nothing).

use crate::scan::RangeScan;
use mcl_filter::Either;
use mcl_filter::math::median_in_place;
use mcl_geometry::{Fnv1a64, Point2};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// A map from a range scan to a feature vector `f(o) ∈ ℝᵈ` (the article's §5, eq. 27).
pub trait ScanFeatures: Send + Sync {
    /// Number of features `d`.
    fn dim(&self) -> usize;

    /// A short name per feature, in order (for reports and file headers).
    fn names(&self) -> Vec<String>;

    /// Writes `f(scan)` into `out`.
    ///
    /// # Panics
    /// If `out.len() != self.dim()` (a caller bug, like `copy_from_slice`).
    fn compute(&self, scan: &RangeScan, out: &mut [f64]);

    /// A fingerprint of the feature map and its configuration (stable across platforms and releases), so that a
    /// sampler trained with one configuration refuses to serve another.
    fn fingerprint(&self) -> u64;
}

impl<F: ScanFeatures + ?Sized> ScanFeatures for &F {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn names(&self) -> Vec<String> {
        (**self).names()
    }
    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        (**self).compute(scan, out)
    }
    fn fingerprint(&self) -> u64 {
        (**self).fingerprint()
    }
}

impl<F: ScanFeatures + ?Sized> ScanFeatures for Box<F> {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn names(&self) -> Vec<String> {
        (**self).names()
    }
    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        (**self).compute(scan, out)
    }
    fn fingerprint(&self) -> u64 {
        (**self).fingerprint()
    }
}

/// One of two feature maps chosen at run time, as one feature map.
impl<L: ScanFeatures, R: ScanFeatures> ScanFeatures for Either<L, R> {
    fn dim(&self) -> usize {
        self.either(|f| f.dim(), |f| f.dim())
    }
    fn names(&self) -> Vec<String> {
        self.either(|f| f.names(), |f| f.names())
    }
    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        match self {
            Either::Left(f) => f.compute(scan, out),
            Either::Right(f) => f.compute(scan, out),
        }
    }
    fn fingerprint(&self) -> u64 {
        self.either(|f| f.fingerprint(), |f| f.fingerprint())
    }
}

/// The centre of gravity of the fan polygon of the beams `used` of a scan, whose ranges are given by `range(i)`, in
/// the sensor frame (module documentation). Beams not used are skipped: the polygon connects the end points of the
/// used beams in beam order.
pub(crate) fn fan_centroid(scan: &RangeScan, used: impl Fn(usize) -> bool, range: impl Fn(usize) -> f64) -> Point2 {
    let n = scan.len();
    let full_circle = n as f64 * scan.angle_increment.abs() >= TAU - 0.5 * scan.angle_increment.abs();
    let end = |i: usize| {
        let (s, c) = scan.angle(i).sin_cos();
        let r = range(i);
        Point2::new(r * c, r * s)
    };
    let (mut area2, mut cx, mut cy) = (0.0, 0.0, 0.0);
    let (mut mx, mut my, mut count) = (0.0, 0.0, 0usize);
    let mut add = |a: Point2, b: Point2| {
        // Twice the signed area of (S, a, b) with S at the origin; the centroid of the triangle is (a + b) / 3.
        let cross = a.x * b.y - a.y * b.x;
        area2 += cross;
        cx += cross * (a.x + b.x);
        cy += cross * (a.y + b.y);
    };
    let (mut first, mut prev) = (None, None);
    for i in (0..n).filter(|&i| used(i)) {
        let e = end(i);
        mx += e.x;
        my += e.y;
        count += 1;
        if let Some(p) = prev {
            add(p, e);
        }
        first.get_or_insert(e);
        prev = Some(e);
    }
    if let (true, Some(a), Some(b)) = (full_circle && count > 2, prev, first) {
        add(a, b);
    }
    if count == 0 || area2.is_nan() {
        return Point2::new(f64::NAN, f64::NAN);
    }
    if area2.abs() <= 1e-12 {
        return Point2::new(mx / count as f64, my / count as f64);
    }
    // Σ A_i c_i / Σ A_i with A_i = cross / 2 and c_i = (a + b) / 3.
    Point2::new(cx / (3.0 * area2), cy / (3.0 * area2))
}

/// The centroid in the robot frame, as `(distance, bearing)`.
pub(crate) fn polar_in_robot(scan: &RangeScan, c: Point2) -> (f64, f64) {
    let p = scan.sensor_in_robot.transform_point(c);
    (p.x.hypot(p.y), p.y.atan2(p.x))
}

/// The article's three features (§5): centre of gravity of the enclosed area in polar coordinates in the robot
/// frame (`cog_distance` in metres, `cog_bearing` in radians), and the mean range (metres). No-return beams have no
/// end point and are skipped; a scan without any return has NaN features (module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArticleFeatures;

impl ScanFeatures for ArticleFeatures {
    fn dim(&self) -> usize {
        3
    }

    fn names(&self) -> Vec<String> {
        ["cog_distance", "cog_bearing", "mean_range"].map(String::from).to_vec()
    }

    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        assert_eq!(out.len(), 3, "ArticleFeatures::compute: out must have 3 elements");
        // A NaN range is used, so that it makes the features NaN.
        let used = |i: usize| scan.ranges[i] < scan.max_range || scan.ranges[i].is_nan();
        let (d, b) = polar_in_robot(scan, fan_centroid(scan, used, |i| scan.ranges[i]));
        let (sum, count) =
            (0..scan.len()).filter(|&i| used(i)).fold((0.0, 0usize), |(s, c), i| (s + scan.ranges[i], c + 1));
        let mean = if count == 0 { f64::NAN } else { sum / count as f64 };
        out.copy_from_slice(&[d, b, mean]);
    }

    fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sensors/ArticleFeatures/v2");
        h.finish()
    }
}

/// Configuration of [`RobustFeatures`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustFeatureConfig {
    /// Ranges (no-returns included) are clipped at this many metres before anything is computed (default 8).
    pub clip_range: f64,
    /// Leave no-return beams out of the polygon (as [`ArticleFeatures`] does) instead of reading them as the clip;
    /// they still count as the clip in the median, maximum and sector means. Default true: on the real CSAIL scans
    /// (test `learned_csail`) it raised the mean enrichment of a grid sampler from 23× to 33× and the median from
    /// 6.6× to 17× (3 × 10⁵ training scans).
    pub skip_no_returns: bool,
    /// Append the smallest clipped range.
    pub min_range: bool,
    /// Append the largest clipped range.
    pub max_range: bool,
    /// Append the mean clipped range of this many equal sectors of consecutive beams (0 for none; the richer set
    /// uses 6). Beam `i` of `n` falls in sector `⌊i · k / n⌋`.
    pub sectors: u32,
}

impl Default for RobustFeatureConfig {
    /// The robust set: centre of gravity from ranges clipped at 8 m (no-returns left out), and the median range.
    fn default() -> Self {
        Self { clip_range: 8.0, skip_no_returns: true, min_range: false, max_range: false, sectors: 0 }
    }
}

impl RobustFeatureConfig {
    /// The richer set: the robust set plus minimum, maximum and six sector means (11 features).
    pub fn rich() -> Self {
        Self { min_range: true, max_range: true, sectors: 6, ..Self::default() }
    }

    /// Checks the fields and returns the feature map.
    pub fn validate(&self) -> Result<RobustFeatures, FeatureConfigError> {
        if !(self.clip_range.is_finite() && self.clip_range > 0.0) {
            return Err(FeatureConfigError { field: "clip_range", value: self.clip_range, expected: "> 0 and finite" });
        }
        if self.sectors > 64 {
            return Err(FeatureConfigError { field: "sectors", value: f64::from(self.sectors), expected: "<= 64" });
        }
        Ok(RobustFeatures { config: *self })
    }
}

/// A feature configuration field out of range.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("scan features: {field} = {value} is out of range ({expected})")]
pub struct FeatureConfigError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What was expected.
    pub expected: &'static str,
}

/// Robust scan features (module documentation): the centre of gravity of the polygon of ranges clipped at
/// `clip_range` (polar, robot frame), the median clipped range, then the optional minimum, maximum and sector means
/// of [`RobustFeatureConfig`], in that order.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustFeatures {
    config: RobustFeatureConfig,
}

impl RobustFeatures {
    /// The configuration.
    pub fn config(&self) -> &RobustFeatureConfig {
        &self.config
    }
}

impl ScanFeatures for RobustFeatures {
    fn dim(&self) -> usize {
        3 + usize::from(self.config.min_range) + usize::from(self.config.max_range) + self.config.sectors as usize
    }

    fn names(&self) -> Vec<String> {
        let mut v: Vec<String> =
            ["cog_distance_clipped", "cog_bearing_clipped", "median_range"].map(String::from).to_vec();
        if self.config.min_range {
            v.push("min_range".into());
        }
        if self.config.max_range {
            v.push("max_range_clipped".into());
        }
        v.extend((0..self.config.sectors).map(|k| format!("sector{k}_mean")));
        v
    }

    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        assert_eq!(out.len(), self.dim(), "RobustFeatures::compute: out has the wrong length");
        let clip = self.config.clip_range;
        let range = |i: usize| {
            let r = scan.ranges[i];
            if r >= scan.max_range || r > clip { clip } else { r }
        };
        let n = scan.len();
        // Without any return there is no end point to skip to: then every beam reads as the clip.
        let skip = self.config.skip_no_returns && scan.ranges.iter().any(|&r| r < scan.max_range || r.is_nan());
        let used = |i: usize| !(skip && scan.ranges[i] >= scan.max_range);
        let (d, b) = polar_in_robot(scan, fan_centroid(scan, used, range));
        out[0] = d;
        out[1] = b;
        if n == 0 {
            out[2..].iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let mut clipped: Vec<f64> = (0..n).map(range).collect();
        let mut k = 3;
        if self.config.min_range {
            out[k] = clipped.iter().copied().fold(f64::INFINITY, f64::min);
            k += 1;
        }
        if self.config.max_range {
            out[k] = clipped.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            k += 1;
        }
        let sectors = self.config.sectors as usize;
        if sectors > 0 {
            let (sums, counts) = (&mut [0.0f64; 64][..sectors], &mut [0usize; 64][..sectors]);
            for (i, &r) in clipped.iter().enumerate() {
                let s = i * sectors / n;
                sums[s] += r;
                counts[s] += 1;
            }
            for s in 0..sectors {
                // A sector without beams (fewer beams than sectors) takes the clip range, as if it saw nothing.
                out[k + s] = if counts[s] == 0 { clip } else { sums[s] / counts[s] as f64 };
            }
        }
        out[2] = if clipped.iter().any(|r| r.is_nan()) { f64::NAN } else { median_in_place(&mut clipped) };
    }

    fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sensors/RobustFeatures/v1");
        h.write_f64(self.config.clip_range);
        h.write(&[u8::from(self.config.min_range), u8::from(self.config.max_range)]);
        if self.config.skip_no_returns {
            h.write(b"skip-no-returns");
        }
        h.write_u64(u64::from(self.config.sectors));
        h.finish()
    }
}

/// A feature map computed on `beams` evenly spaced beams of the scan (beam `round(i · (n − 1) / (beams − 1))` for
/// `i = 0 … beams − 1`, so the first and last beams are kept). Scans with at most `beams` beams are used whole.
/// The article's laser model uses 60 beams spread over 180° (§6.4).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Subsampled<F> {
    inner: F,
    beams: usize,
}

impl<F: ScanFeatures> Subsampled<F> {
    /// `inner` on `beams` beams (at least 2).
    pub fn new(inner: F, beams: usize) -> Result<Self, FeatureConfigError> {
        if beams < 2 {
            return Err(FeatureConfigError { field: "beams", value: beams as f64, expected: ">= 2" });
        }
        Ok(Self { inner, beams })
    }

    /// The feature map applied to the subsampled scan.
    pub fn inner(&self) -> &F {
        &self.inner
    }

    /// The number of beams kept.
    pub fn beams(&self) -> usize {
        self.beams
    }

    /// The subsampled scan (a copy of `scan` when it has at most `beams` beams).
    pub fn subsample(&self, scan: &RangeScan) -> RangeScan {
        let n = scan.len();
        if n <= self.beams {
            return scan.clone();
        }
        let m = self.beams;
        let idx = |i: usize| ((i * (n - 1)) as f64 / (m - 1) as f64).round() as usize;
        // Evenly spaced in index: the angles stay evenly spaced when (n − 1) / (m − 1) is whole, and otherwise the
        // kept beams' own angles are what matters; the scan records the first angle and the mean increment.
        let ranges = (0..m).map(|i| scan.ranges[idx(i)]).collect();
        RangeScan {
            angle_min: scan.angle_min,
            angle_increment: scan.angle_increment * (n - 1) as f64 / (m - 1) as f64,
            max_range: scan.max_range,
            sensor_in_robot: scan.sensor_in_robot,
            ranges,
        }
    }
}

impl<F: ScanFeatures> ScanFeatures for Subsampled<F> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn names(&self) -> Vec<String> {
        self.inner.names()
    }

    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        if scan.len() <= self.beams {
            self.inner.compute(scan, out);
        } else {
            self.inner.compute(&self.subsample(scan), out);
        }
    }

    fn fingerprint(&self) -> u64 {
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sensors/Subsampled/v1");
        h.write_u64(self.beams as u64);
        h.write_u64(self.inner.fingerprint());
        h.finish()
    }
}
