//! The free space of a map as a set of grid cells, so that the Dirichlet prior of a learned sampler puts its mass on
//! poses the robot can occupy (the article's §6 opening: the prior keeps dual samples possible everywhere, and
//! "everywhere" should not include the inside of walls).
//!
//! The set is an axis-aligned grid (origin, resolution, width, height; cell `(ix, iy)` covers
//! `[ox + ix·r, ox + (ix+1)·r) × [oy + iy·r, oy + (iy+1)·r)`, linear index `iy · width + ix`, the ROS map_server
//! convention of `mcl_geometry::GridGeometry` without rotation) with one bit per cell. The uniform density over it,
//! times a uniform heading, is
//!
//! ```text
//! u(x, y, θ) = 1 / (n_free · r² · (θ_max − θ_min))   if (x, y) lies in a free cell, else 0.
//! ```
//!
//! Sampling picks the k-th free cell for a uniform k (a rank table over 64-cell words and a binary search), then a
//! uniform point in it. Memory: two bits per cell (the bit set and a 64-bit rank per 64 cells).

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a free-space set could not be made.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SupportError {
    /// The geometry was unusable.
    #[error("free-space grid: {0}")]
    Geometry(&'static str),
    /// A free-cell index was outside the grid.
    #[error("free-space grid: cell index {index} is outside a {width} x {height} grid")]
    IndexOutOfRange {
        /// The offending index.
        index: u64,
        /// Grid width in cells.
        width: u32,
        /// Grid height in cells.
        height: u32,
    },
    /// No cell is free.
    #[error("free-space grid has no free cell")]
    Empty,
}

/// A set of free grid cells with a uniform density over it; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FreeSpaceData")]
pub struct FreeSpace {
    origin: [f64; 2],
    resolution: f64,
    width: u32,
    height: u32,
    bits: Vec<u64>,
    #[serde(skip)]
    rank: Vec<u64>,
    #[serde(skip)]
    n_free: u64,
}

#[derive(Deserialize)]
struct FreeSpaceData {
    origin: [f64; 2],
    resolution: f64,
    width: u32,
    height: u32,
    bits: Vec<u64>,
}

impl TryFrom<FreeSpaceData> for FreeSpace {
    type Error = SupportError;
    fn try_from(d: FreeSpaceData) -> Result<Self, SupportError> {
        Self::from_bits(d.origin, d.resolution, d.width, d.height, d.bits)
    }
}

impl FreeSpace {
    /// The set of cells for which `free[iy · width + ix]` is true (`free.len() == width · height`).
    pub fn from_mask(
        origin: [f64; 2],
        resolution: f64,
        width: u32,
        height: u32,
        free: &[bool],
    ) -> Result<Self, SupportError> {
        let n = check_geometry(origin, resolution, width, height)?;
        if free.len() as u64 != n {
            return Err(SupportError::Geometry("mask length differs from width x height"));
        }
        let mut bits = vec![0u64; n.div_ceil(64) as usize];
        for (i, _) in free.iter().enumerate().filter(|(_, f)| **f) {
            bits[i / 64] |= 1 << (i % 64);
        }
        Self::from_bits(origin, resolution, width, height, bits)
    }

    /// The set of the listed cells (linear indices `iy · width + ix`, as `OccupancyGrid::free_cell_indices` gives).
    pub fn from_indices(
        origin: [f64; 2],
        resolution: f64,
        width: u32,
        height: u32,
        indices: &[u32],
    ) -> Result<Self, SupportError> {
        let n = check_geometry(origin, resolution, width, height)?;
        let mut bits = vec![0u64; n.div_ceil(64) as usize];
        for &i in indices {
            if u64::from(i) >= n {
                return Err(SupportError::IndexOutOfRange { index: u64::from(i), width, height });
            }
            bits[i as usize / 64] |= 1 << (i % 64);
        }
        Self::from_bits(origin, resolution, width, height, bits)
    }

    fn from_bits(
        origin: [f64; 2],
        resolution: f64,
        width: u32,
        height: u32,
        bits: Vec<u64>,
    ) -> Result<Self, SupportError> {
        let n = check_geometry(origin, resolution, width, height)?;
        if bits.len() as u64 != n.div_ceil(64) {
            return Err(SupportError::Geometry("bit set length differs from width x height"));
        }
        if n % 64 != 0 && bits[bits.len() - 1] >> (n % 64) != 0 {
            return Err(SupportError::Geometry("bits set beyond the last cell"));
        }
        let mut rank = Vec::with_capacity(bits.len() + 1);
        let mut total = 0u64;
        for w in &bits {
            rank.push(total);
            total += u64::from(w.count_ones());
        }
        rank.push(total);
        if total == 0 {
            return Err(SupportError::Empty);
        }
        Ok(Self { origin, resolution, width, height, bits, rank, n_free: total })
    }

    /// Lower-left corner of cell (0, 0) in world coordinates.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Side of a cell in metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Width and height in cells.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The world rectangle `(min, max)` covered by the grid.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let r = self.resolution;
        let (ox, oy) = (self.origin[0], self.origin[1]);
        ([ox, oy], [ox + f64::from(self.width) * r, oy + f64::from(self.height) * r])
    }

    /// Number of free cells.
    pub fn free_cells(&self) -> u64 {
        self.n_free
    }

    /// Free area in m².
    pub fn area(&self) -> f64 {
        self.n_free as f64 * self.resolution * self.resolution
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        (self.bits.capacity() + self.rank.capacity()) * 8
    }

    /// The cell holding a point, if it is inside the grid.
    #[inline]
    fn cell_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let gx = (x - self.origin[0]) / self.resolution;
        let gy = (y - self.origin[1]) / self.resolution;
        // For non-negative values truncation is the floor (and cheaper: no library call on baseline x86-64).
        if gx >= 0.0 && gy >= 0.0 && gx < f64::from(self.width) && gy < f64::from(self.height) {
            Some((gx as u32, gy as u32))
        } else {
            None
        }
    }

    #[inline]
    fn is_free_cell(&self, ix: u32, iy: u32) -> bool {
        let i = u64::from(iy) * u64::from(self.width) + u64::from(ix);
        self.bits[(i / 64) as usize] >> (i % 64) & 1 == 1
    }

    /// Whether cell `(ix, iy)` is free (false outside the grid).
    #[inline]
    pub fn is_free(&self, ix: u32, iy: u32) -> bool {
        ix < self.width && iy < self.height && self.is_free_cell(ix, iy)
    }

    /// Number of free cells `(ix, iy)` of row `iy` with `ix` in `columns` (clipped to the grid): a popcount over the
    /// bit set, 64 cells at a time.
    pub fn free_cells_in_row(&self, iy: u32, columns: std::ops::Range<u32>) -> u32 {
        let (a, b) = (columns.start.min(self.width), columns.end.min(self.width));
        if iy >= self.height || a >= b {
            return 0;
        }
        let row = u64::from(iy) * u64::from(self.width);
        let (mut i, end) = (row + u64::from(a), row + u64::from(b));
        let mut count = 0;
        while i < end {
            let (w, bit) = ((i / 64) as usize, i % 64);
            let take = (64 - bit).min(end - i);
            let mask = if take == 64 { u64::MAX } else { ((1u64 << take) - 1) << bit };
            count += (self.bits[w] & mask).count_ones();
            i += take;
        }
        count
    }

    /// Whether the point lies in a free cell.
    #[inline]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        self.cell_of(x, y).is_some_and(|(ix, iy)| self.is_free_cell(ix, iy))
    }

    /// A point drawn uniformly from the free cells.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; 2] {
        let k = rng.random_range(0..self.n_free);
        // The word holding the k-th free cell: the last word whose rank is at most k.
        let w = self.rank.partition_point(|&r| r <= k) - 1;
        let mut word = self.bits[w];
        for _ in 0..(k - self.rank[w]) {
            word &= word - 1; // clear the lowest set bit
        }
        let i = w as u64 * 64 + u64::from(word.trailing_zeros());
        let (ix, iy) = ((i % u64::from(self.width)) as u32, (i / u64::from(self.width)) as u32);
        let r = self.resolution;
        let mut x = self.origin[0] + (f64::from(ix) + rng.random::<f64>()) * r;
        let mut y = self.origin[1] + (f64::from(iy) + rng.random::<f64>()) * r;
        // Rounding can land a point on the far face, i.e. in the next cell: fall back to the centre.
        if self.cell_of(x, y) != Some((ix, iy)) {
            x = self.origin[0] + (f64::from(ix) + 0.5) * r;
            y = self.origin[1] + (f64::from(iy) + 0.5) * r;
        }
        [x, y]
    }
}

fn check_geometry(origin: [f64; 2], resolution: f64, width: u32, height: u32) -> Result<u64, SupportError> {
    if !(origin[0].is_finite() && origin[1].is_finite()) {
        return Err(SupportError::Geometry("origin must be finite"));
    }
    if !(resolution.is_finite() && resolution > 0.0) {
        return Err(SupportError::Geometry("resolution must be finite and positive"));
    }
    if width == 0 || height == 0 {
        return Err(SupportError::Geometry("width and height must be positive"));
    }
    Ok(u64::from(width) * u64::from(height))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn samples_are_uniform_over_free_cells() {
        // A 70 x 5 grid with an irregular free set crossing word boundaries of the bit set.
        let (w, h) = (70u32, 5u32);
        let free: Vec<bool> = (0..w * h).map(|i| i % 3 != 0 && i % 7 != 2).collect();
        let s = FreeSpace::from_mask([-1.0, 2.0], 0.5, w, h, &free).unwrap();
        let n_free = free.iter().filter(|f| **f).count();
        assert_eq!(s.free_cells(), n_free as u64);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let mut counts = vec![0usize; (w * h) as usize];
        let n = 200_000;
        for _ in 0..n {
            let [x, y] = s.sample(&mut rng);
            assert!(s.contains(x, y));
            let (ix, iy) = s.cell_of(x, y).unwrap();
            counts[(iy * w + ix) as usize] += 1;
        }
        let e = n as f64 / n_free as f64;
        let chi2: f64 = counts.iter().zip(&free).filter(|(_, f)| **f).map(|(&c, _)| (c as f64 - e).powi(2) / e).sum();
        let df = (n_free - 1) as f64;
        assert!(chi2 < df + 5.0 * (2.0 * df).sqrt(), "χ² {chi2} with {df} degrees of freedom");
        assert!(counts.iter().zip(&free).all(|(&c, &f)| f || c == 0));
        let same = FreeSpace::from_indices(
            [-1.0, 2.0],
            0.5,
            w,
            h,
            &(0..w * h).filter(|&i| free[i as usize]).collect::<Vec<_>>(),
        )
        .unwrap();
        assert_eq!(s, same);
    }

    #[test]
    fn free_cells_in_row_counts_like_cell_tests() {
        let (w, h) = (150u32, 3u32);
        let free: Vec<bool> = (0..w * h).map(|i| i % 5 != 1 && i % 11 != 4).collect();
        let s = FreeSpace::from_mask([0.0, 0.0], 1.0, w, h, &free).unwrap();
        for iy in 0..h + 1 {
            for (a, b) in [(0, 150), (3, 70), (63, 64), (64, 129), (10, 10), (140, 200), (5, 2)] {
                let want = (a..b.min(w)).filter(|&ix| s.is_free(ix, iy)).count() as u32;
                assert_eq!(s.free_cells_in_row(iy, a..b), want, "row {iy}, columns {a}..{b}");
            }
        }
        assert!(!s.is_free(w, 0) && !s.is_free(0, h));
    }

    #[test]
    fn bad_geometry_is_refused() {
        assert_eq!(FreeSpace::from_mask([0.0, 0.0], 1.0, 2, 2, &[false; 4]), Err(SupportError::Empty));
        assert!(FreeSpace::from_mask([0.0, 0.0], 0.0, 2, 2, &[true; 4]).is_err());
        assert!(FreeSpace::from_mask([0.0, 0.0], 1.0, 2, 2, &[true; 3]).is_err());
        assert!(matches!(
            FreeSpace::from_indices([0.0, 0.0], 1.0, 2, 2, &[4]),
            Err(SupportError::IndexOutOfRange { index: 4, .. })
        ));
    }
}
