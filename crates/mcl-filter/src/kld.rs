//! KLD-sampling (Fox 2003, "Adapting the sample size in particle filters through KLD-sampling"): choose the number
//! of particles so that, with probability `1 − δ`, the Kullback–Leibler divergence between the sample-based
//! maximum-likelihood estimate and the true posterior stays below `ε`, when the posterior is represented by a
//! histogram over `k` occupied bins.
//!
//! The bound (Fox 2003, eq. 12, by the Wilson–Hilferty approximation of the χ² quantile) is
//!
//! ```text
//! n = (k − 1) / (2ε) · (1 − 2 / (9(k − 1)) + sqrt(2 / (9(k − 1))) · z₁₋δ)³
//! ```
//!
//! where `z₁₋δ` is the upper `1 − δ` quantile of the standard normal distribution. In ROS `amcl`/nav2_amcl the
//! parameter `pf_z` is documented as that quantile but its default, 0.99, is the *confidence* `1 − δ`; passing it as
//! `z` (as amcl does) makes the bound far smaller than intended (z = 0.99 instead of 2.33). Here `pf_z` is the
//! confidence and `z` is computed from it with [`inverse_normal_cdf`].
//!
//! Bins are the cells of a regular grid over `(x, y, θ)` (default 0.5 m × 0.5 m × 10°, as nav2_amcl). [`BinSet`]
//! counts the occupied ones; its memory is fixed by the map's bounding box, not by the number of particles.

pub use crate::math::{inverse_normal_cdf, normal_cdf, normal_upper_tail};
use mcl_geometry::PoseBox;
use mcl_geometry::{Pose2, wrap_angle};
use std::collections::HashSet;
use std::f64::consts::{PI, TAU};

/// The KLD particle bound for `k` occupied bins, error bound `epsilon` (ε, nav2 `pf_err`) and standard-normal
/// quantile `z` (z₁₋δ), rounded up; 0 for `k ≤ 1` (a single bin needs no more samples than the minimum).
pub fn kld_bound(k: usize, epsilon: f64, z: f64) -> usize {
    if k <= 1 {
        return 0;
    }
    let km1 = (k - 1) as f64;
    let a = 2.0 / (9.0 * km1);
    let b = 1.0 - a + a.sqrt() * z;
    let n = km1 / (2.0 * epsilon) * b * b * b;
    if n.is_finite() && n > 0.0 { n.ceil().min(usize::MAX as f64) as usize } else { 0 }
}

/// The KLD histogram: a regular grid of bins over a root box, and the set of bins occupied so far.
///
/// The grid covers the root box (poses outside it count in the nearest edge bin); headings wrap, so the θ bins
/// cover the circle. When the grid has at most 2²⁸ bins the set is a bitset (one bit per bin, a fixed cost per map:
/// 1.44 Mbit = 180 KB for 100 m × 100 m at the default bin size); for larger grids it falls back to a hash set of
/// occupied bins.
#[derive(Clone, Debug, Default)]
pub struct BinSet {
    origin: [f64; 2],
    inv_size: [f64; 3],
    dims: [u64; 3],
    bits: Vec<u64>,
    sparse: HashSet<u64>,
    dense: bool,
    occupied: usize,
}

/// Grids with more bins than this use a hash set instead of a bitset.
const MAX_DENSE_BINS: u64 = 1 << 28;

/// The most bins a grid may have, so that every bin index fits a `u64` with room to spare.
const MAX_BINS: f64 = (1u64 << 62) as f64;

/// Bins along x, y and θ over `root` for bins of `xy` metres and `th` radians (at least one along each axis).
fn bin_counts(root: &PoseBox, xy: f64, th: f64) -> [f64; 3] {
    [
        ((root.max[0] - root.min[0]) / xy).ceil().max(1.0),
        ((root.max[1] - root.min[1]) / xy).ceil().max(1.0),
        (TAU / th).ceil().max(1.0),
    ]
}

/// The bin sizes actually used over `root`: the requested ones, or, when they would make more than 2⁶² bins (bins of
/// 10⁻¹² m and 10⁻¹²° over a room, say), both enlarged by the same factor until the count fits. Bins that small
/// hold one particle each either way, so the KLD bound sees the same number of occupied bins.
fn fitting_bin_sizes(root: &PoseBox, size_xy: f64, size_theta: f64) -> (f64, f64) {
    let total = |xy: f64, th: f64| bin_counts(root, xy, th).iter().product::<f64>();
    // A size that is not a positive number (refused by the parameter validation) means one bin along its axes.
    let positive = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
    let (mut xy, mut th) = (positive(size_xy), positive(size_theta));
    let mut count = total(xy, th);
    while count > MAX_BINS {
        // The count falls roughly as the cube of the factor; one step usually suffices, the loop covers the ceilings.
        let factor = if count.is_finite() { (count / MAX_BINS).cbrt() * 1.01 } else { 1e6 };
        xy *= factor.max(1.01);
        th *= factor.max(1.01);
        count = total(xy, th);
    }
    (xy, th)
}

impl BinSet {
    /// An empty set over `root` with bins of `size_xy` metres and `size_theta` radians (both positive).
    pub fn new(root: &PoseBox, size_xy: f64, size_theta: f64) -> Self {
        let mut s = Self::default();
        s.reset(root, size_xy, size_theta);
        s
    }

    /// Re-targets the set at a (possibly new) root box and bin size and empties it, reusing its storage.
    pub fn reset(&mut self, root: &PoseBox, size_xy: f64, size_theta: f64) {
        let (size_xy, size_theta) = fitting_bin_sizes(root, size_xy, size_theta);
        let [nx, ny, nt] = bin_counts(root, size_xy, size_theta).map(|n| n as u64);
        self.origin = [root.min[0], root.min[1]];
        self.inv_size = [1.0 / size_xy, 1.0 / size_xy, 1.0 / size_theta];
        self.dims = [nx, ny, nt];
        let total = nx * ny * nt;
        self.dense = total <= MAX_DENSE_BINS;
        if self.dense {
            let words = total.div_ceil(64) as usize;
            self.bits.clear();
            self.bits.resize(words, 0);
            self.sparse = HashSet::new();
        } else {
            self.bits = Vec::new();
            self.sparse.clear();
        }
        self.occupied = 0;
    }

    /// Empties the set, keeping its grid.
    pub fn clear(&mut self) {
        if self.dense {
            self.bits.iter_mut().for_each(|w| *w = 0);
        } else {
            self.sparse.clear();
        }
        self.occupied = 0;
    }

    /// The bin index of a pose.
    #[inline]
    pub fn bin_of(&self, pose: &Pose2) -> u64 {
        let cell = |v: f64, o: f64, inv: f64, n: u64| -> u64 {
            let c = ((v - o) * inv).floor();
            if c.is_nan() || c < 0.0 {
                0
            } else if c >= n as f64 {
                n - 1
            } else {
                c as u64
            }
        };
        let ix = cell(pose.x, self.origin[0], self.inv_size[0], self.dims[0]);
        let iy = cell(pose.y, self.origin[1], self.inv_size[1], self.dims[1]);
        let it = cell(wrap_angle(pose.theta), -PI, self.inv_size[2], self.dims[2]);
        (ix * self.dims[1] + iy) * self.dims[2] + it
    }

    /// Marks the bin of `pose` as occupied; returns whether it was new.
    #[inline]
    pub fn insert(&mut self, pose: &Pose2) -> bool {
        let b = self.bin_of(pose);
        let new = if self.dense {
            let (w, bit) = ((b / 64) as usize, 1u64 << (b % 64));
            let fresh = self.bits[w] & bit == 0;
            self.bits[w] |= bit;
            fresh
        } else {
            self.sparse.insert(b)
        };
        if new {
            self.occupied += 1;
        }
        new
    }

    /// Number of occupied bins.
    pub fn occupied(&self) -> usize {
        self.occupied
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.bits.capacity() * 8 + self.sparse.capacity() * 9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_wrap_heading_and_clamp_position() {
        let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
        let mut bins = BinSet::new(&root, 0.5, 10f64.to_radians());
        assert!(bins.insert(&Pose2::new(1.0, 1.0, PI - 1e-9)));
        assert!(!bins.insert(&Pose2::new(1.1, 1.1, PI)));
        assert!(bins.insert(&Pose2::new(1.1, 1.1, -PI + 0.2)));
        assert!(bins.insert(&Pose2::new(-5.0, 20.0, 0.0)));
        assert!(!bins.insert(&Pose2::new(-1.0, 11.0, 0.01)));
        assert_eq!(bins.occupied(), 3);
        bins.clear();
        assert_eq!(bins.occupied(), 0);
        assert!(bins.insert(&Pose2::new(1.0, 1.0, 0.0)));
    }

    #[test]
    fn bins_too_small_to_index_are_enlarged_until_the_index_fits() {
        // 10⁻¹² m and 10⁻¹²° over a 10 m × 10 m box would be ~3.6·10³⁹ bins: the index used to overflow.
        let root = PoseBox::planar(-5.0, 5.0, -5.0, 5.0);
        let mut bins = BinSet::new(&root, 1e-12, 1e-12f64.to_radians());
        let total: f64 = bins.dims.iter().map(|&d| d as f64).product();
        assert!(total <= MAX_BINS, "{:?}", bins.dims);
        assert!(!bins.dense);
        let corner = bins.bin_of(&Pose2::new(5.0, 5.0, PI));
        assert_eq!(corner, bins.dims[0] * bins.dims[1] * bins.dims[2] - 1);
        // Still fine enough that nearby distinct poses land in distinct bins.
        for i in 0..100 {
            let v = -4.0 + 0.08 * i as f64;
            assert!(bins.insert(&Pose2::new(v, -v, 0.03 * i as f64 - 1.5)));
        }
        assert_eq!(bins.occupied(), 100);
        // Sizes that fit are used unchanged.
        assert_eq!(fitting_bin_sizes(&root, 0.5, 0.1), (0.5, 0.1));
    }
}
