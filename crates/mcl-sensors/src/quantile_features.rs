//! Order-statistic scan features for the nearest-neighbour dual sampler ([`crate::neighbour_dual`]): a scan is
//! summarised by where its enclosed area lies and by quantiles of its ranges, overall and per sector.
//!
//! Real scans differ from the map in ways a simulator does not reproduce: beams pass through glass and open doors
//! and return long ranges or nothing, people and furniture return short ranges. Means move with every such beam;
//! quantiles move only when a large share of the beams change. [`QuantileFeatures`] therefore computes
//!
//! 1. the centre of gravity of the polygon of the ranges clipped at [`QuantileFeatureConfig::cog_clip`] (the
//!    article's first two features, as [`crate::RobustFeatures`] computes them, in polar form in the robot frame);
//! 2. quantiles of all ranges clipped at [`QuantileFeatureConfig::range_clip`]
//!    ([`QuantileFeatureConfig::quantiles`], by default the 10th, 50th and 90th percentiles);
//! 3. one quantile ([`QuantileFeatureConfig::sector_quantile`], by default the median) of the clipped ranges of each
//!    of [`QuantileFeatureConfig::sectors`] equal sectors of consecutive beams (beam `i` of `n` falls in sector
//!    `⌊i · k / n⌋`).
//!
//! A quantile `p` of `m` sorted values `v₀ ≤ … ≤ v_{m−1}` interpolates linearly at position `p (m − 1)` (so the
//! median of an even count is the mean of the two middle values). A no-return beam (`r ≥ max_range`, or beyond
//! [`QuantileFeatureConfig::no_return_range`]) counts as the
//! clip ("far") in the quantiles; in the polygon it is left out when
//! [`QuantileFeatureConfig::skip_no_returns`] is set (unless the scan has no return at all), else it reads as the
//! clip. A scan without beams has NaN features, which the samplers refuse.

use crate::features::{FeatureConfigError, ScanFeatures, fan_centroid, polar_in_robot};
use crate::scan::RangeScan;
use mcl_geometry::Fnv1a64;
use serde::{Deserialize, Serialize};

/// Configuration of [`QuantileFeatures`]; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QuantileFeatureConfig {
    /// Ranges are clipped at this many metres for the centre of gravity (default 8).
    pub cog_clip: f64,
    /// Leave no-return beams out of the polygon (default true).
    pub skip_no_returns: bool,
    /// Beams at or beyond this range, metres, count as no-returns, as those at the scan's `max_range` do (default
    /// `+∞`: only those). Nothing about a beam beyond it then matters, so training scans need rays cast no
    /// farther.
    pub no_return_range: f64,
    /// Ranges are clipped at this many metres for the quantiles (default 20).
    pub range_clip: f64,
    /// Quantiles of all clipped ranges, each in [0, 1] (default 0.1, 0.5, 0.9).
    pub quantiles: Vec<f64>,
    /// Number of equal sectors of consecutive beams (0 for none; default 12).
    pub sectors: u32,
    /// The quantile taken in each sector, in [0, 1] (default 0.5, the median).
    pub sector_quantile: f64,
}

impl Default for QuantileFeatureConfig {
    /// Seventeen features: the clipped centre of gravity (2), the 10th, 50th and 90th percentiles (3) and twelve
    /// sector medians (12), so that 60 beams give sectors of five beams, 15° wide for a 180° laser.
    fn default() -> Self {
        Self {
            cog_clip: 8.0,
            skip_no_returns: true,
            no_return_range: f64::INFINITY,
            range_clip: 20.0,
            quantiles: vec![0.1, 0.5, 0.9],
            sectors: 12,
            sector_quantile: 0.5,
        }
    }
}

impl QuantileFeatureConfig {
    /// Checks the fields and returns the feature map.
    pub fn validate(&self) -> Result<QuantileFeatures, FeatureConfigError> {
        let bad = |field, value, expected| Err(FeatureConfigError { field, value, expected });
        if !(self.cog_clip.is_finite() && self.cog_clip > 0.0) {
            return bad("cog_clip", self.cog_clip, "> 0 and finite");
        }
        if self.no_return_range.is_nan() || self.no_return_range <= 0.0 {
            return bad("no_return_range", self.no_return_range, "> 0");
        }
        if !(self.range_clip.is_finite() && self.range_clip > 0.0) {
            return bad("range_clip", self.range_clip, "> 0 and finite");
        }
        if self.quantiles.len() > 32 {
            return bad("quantiles", self.quantiles.len() as f64, "at most 32 quantiles");
        }
        if let Some(&p) = self.quantiles.iter().find(|p| !(0.0..=1.0).contains(*p)) {
            return bad("quantiles", p, "each in [0, 1]");
        }
        if self.sectors > 64 {
            return bad("sectors", f64::from(self.sectors), "<= 64");
        }
        if !(0.0..=1.0).contains(&self.sector_quantile) {
            return bad("sector_quantile", self.sector_quantile, "in [0, 1]");
        }
        Ok(QuantileFeatures { config: self.clone() })
    }
}

/// The order-statistic features of the module documentation, in the order: centre-of-gravity distance and
/// bearing, the quantiles of all ranges, the sector quantiles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QuantileFeatures {
    config: QuantileFeatureConfig,
}

impl QuantileFeatures {
    /// The configuration.
    pub fn config(&self) -> &QuantileFeatureConfig {
        &self.config
    }
}

/// Quantile `p` of sorted values (linear interpolation at `p (m − 1)`); NaN for no values.
fn quantile_sorted(v: &[f64], p: f64) -> f64 {
    match v.len() {
        0 => f64::NAN,
        1 => v[0],
        m => {
            let t = p * (m - 1) as f64;
            let i = (t.floor() as usize).min(m - 2);
            let f = t - i as f64;
            v[i] + f * (v[i + 1] - v[i])
        }
    }
}

impl ScanFeatures for QuantileFeatures {
    fn dim(&self) -> usize {
        2 + self.config.quantiles.len() + self.config.sectors as usize
    }

    fn names(&self) -> Vec<String> {
        let mut v: Vec<String> = vec!["cog_distance_clipped".into(), "cog_bearing_clipped".into()];
        v.extend(self.config.quantiles.iter().map(|p| format!("range_q{:.0}", 100.0 * p)));
        let q = 100.0 * self.config.sector_quantile;
        v.extend((0..self.config.sectors).map(|k| format!("sector{k}_q{q:.0}")));
        v
    }

    fn compute(&self, scan: &RangeScan, out: &mut [f64]) {
        assert_eq!(out.len(), self.dim(), "QuantileFeatures::compute: out has the wrong length");
        let c = &self.config;
        let n = scan.len();
        if n == 0 {
            out.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let limit = scan.max_range.min(c.no_return_range);
        let cog_range = |i: usize| {
            let r = scan.ranges[i];
            if r >= limit || r > c.cog_clip { c.cog_clip } else { r }
        };
        let skip = c.skip_no_returns && scan.ranges.iter().any(|&r| r < limit || r.is_nan());
        let used = |i: usize| !(skip && scan.ranges[i] >= limit);
        let (d, b) = polar_in_robot(scan, fan_centroid(scan, used, cog_range));
        out[0] = d;
        out[1] = b;
        let clipped = |r: f64| if r >= limit || r > c.range_clip { c.range_clip } else { r };
        // NaN ranges make the features NaN (the samplers then refuse the scan).
        if scan.ranges.iter().any(|r| r.is_nan()) {
            out[2..].iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let mut all: Vec<f64> = scan.ranges.iter().map(|&r| clipped(r)).collect();
        let k = c.sectors as usize;
        let mut sector = Vec::with_capacity(n / k.max(1) + 1);
        for s in 0..k {
            sector.clear();
            // Beams i with ⌊i k / n⌋ = s.
            let lo = (s * n).div_ceil(k);
            let hi = ((s + 1) * n).div_ceil(k);
            sector.extend(all[lo..hi].iter().copied());
            sector.sort_unstable_by(f64::total_cmp);
            // A sector without beams (fewer beams than sectors) reads as the clip, as if it saw nothing.
            out[2 + c.quantiles.len() + s] =
                if sector.is_empty() { c.range_clip } else { quantile_sorted(&sector, c.sector_quantile) };
        }
        all.sort_unstable_by(f64::total_cmp);
        for (j, &p) in c.quantiles.iter().enumerate() {
            out[2 + j] = quantile_sorted(&all, p);
        }
    }

    fn fingerprint(&self) -> u64 {
        let c = &self.config;
        let mut h = Fnv1a64::new();
        h.write(b"mcl-sensors/QuantileFeatures/v1");
        h.write_f64(c.cog_clip);
        h.write(&[u8::from(c.skip_no_returns)]);
        if c.no_return_range.is_finite() {
            h.write(b"no-return-range");
            h.write_f64(c.no_return_range);
        }
        h.write_f64(c.range_clip);
        h.write_u64(c.quantiles.len() as u64);
        for &p in &c.quantiles {
            h.write_f64(p);
        }
        h.write_u64(u64::from(c.sectors));
        h.write_f64(c.sector_quantile);
        h.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_geometry::Pose2;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn scan(ranges: Vec<f64>) -> RangeScan {
        let n = ranges.len();
        RangeScan {
            angle_min: -FRAC_PI_2,
            angle_increment: PI / (n - 1) as f64,
            max_range: 30.0,
            sensor_in_robot: Pose2::IDENTITY,
            ranges,
        }
    }

    #[test]
    fn quantiles_and_sectors_of_a_known_scan() {
        let f = QuantileFeatureConfig { sectors: 3, quantiles: vec![0.0, 0.5, 1.0], ..Default::default() }
            .validate()
            .unwrap();
        // Twelve beams: 1..=12 m, the last two are a far wall (25 m, clipped at 20) and a no-return.
        let mut r: Vec<f64> = (1..=10).map(f64::from).collect();
        r.extend([25.0, 40.0]);
        let mut out = vec![0.0; f.dim()];
        f.compute(&scan(r), &mut out);
        assert_eq!(f.dim(), 8);
        assert_eq!(&out[2..5], &[1.0, 6.5, 20.0]);
        // Sectors of four beams: medians of (1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 20, 20).
        assert_eq!(&out[5..8], &[2.5, 6.5, 15.0]);
        assert_eq!(f.names()[7], "sector2_q50");
    }

    #[test]
    fn beams_beyond_the_no_return_range_read_as_no_returns() {
        let f = QuantileFeatureConfig { no_return_range: 20.0, ..Default::default() }.validate().unwrap();
        let mut r: Vec<f64> = (0..60).map(|i| 1.0 + 0.1 * f64::from(i)).collect();
        let (mut a, mut b, mut c) = (vec![0.0; f.dim()], vec![0.0; f.dim()], vec![0.0; f.dim()]);
        r[7] = 25.0;
        f.compute(&scan(r.clone()), &mut a);
        r[7] = 30.0; // the scan's max range: a no-return
        f.compute(&scan(r.clone()), &mut b);
        assert_eq!(a, b);
        r[7] = 19.0;
        f.compute(&scan(r), &mut c);
        assert_ne!(a[..2], c[..2], "a return below the range is in the polygon");
        assert!(QuantileFeatureConfig { no_return_range: 0.0, ..Default::default() }.validate().is_err());
    }

    #[test]
    fn a_few_long_beams_barely_move_the_quantiles() {
        let f = QuantileFeatureConfig { sectors: 6, ..Default::default() }.validate().unwrap();
        let base: Vec<f64> = (0..60).map(|i| 2.0 + (i as f64 * 0.37).sin().abs() * 3.0).collect();
        let mut long = base.clone();
        for i in [3, 17, 31, 45] {
            long[i] = 29.0;
        }
        let (mut a, mut b) = (vec![0.0; 11], vec![0.0; 11]);
        f.compute(&scan(base), &mut a);
        f.compute(&scan(long), &mut b);
        for k in 2..11 {
            if k == 4 {
                continue; // the 90th percentile may move to the next order statistic
            }
            assert!((a[k] - b[k]).abs() < 0.6, "feature {k}: {} vs {}", a[k], b[k]);
        }
    }
}
