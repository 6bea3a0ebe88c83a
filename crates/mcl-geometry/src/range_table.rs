//! Precomputed range tables: the expected range g(x, α) of the beam model for every free cell and every heading
//! bin, cast once so that the sensor model reads a table instead of tracing rays.
//!
//! The article (§6.4) reports that precomputing these distances speeds up the integration of laser measurements by a
//! factor of 16.9, at a memory cost of 50–200 MB for its indoor maps. This table keeps one row of `angle_bins`
//! ranges for each free cell (cells are mapped to rows by a compact index, so occupied and unknown cells cost only
//! their index entry), quantised into `u16`.
//!
//! Quantisation: a range `r ∈ [0, max_range]` is stored as `round(r / q)` with step `q = max_range / 65535`, so the
//! look-up error is at most `q / 2` (0.076 mm for a 10 m range, 0.62 mm for nav2's 81.91 m) and the code `65535` is
//! exactly `max_range`.
//!
//! Bins: bin `b` is centred on the world heading `b · 2π / angle_bins` (bin 0 on heading 0) and covers the headings
//! within half a bin of it. Rows are cast from cell centres along bin centres, and a look-up snaps the query to the
//! cell containing it and to the nearest bin; the approximation error is therefore the ray-cast difference between
//! the query and the cell centre / bin centre, not the quantisation.

use crate::fingerprint::Fnv1a64;
use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::pose::Point2;
use crate::raycast::{BlockMask, RayCastConfig};
use rayon::prelude::*;
use std::f64::consts::TAU;
use thiserror::Error;

/// Largest stored code; it stands for exactly `max_range`.
const CODE_MAX: u16 = u16::MAX;
/// Row index of cells that have no row (not free).
const NO_ROW: u32 = u32::MAX;

/// What to precompute.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RangeTableConfig {
    /// Number of heading bins over the full circle (for example 360 for 1° bins). Must be at least 1.
    pub angle_bins: usize,
    /// The sensor's maximum range in metres (nav2_amcl's `laser_max_range`); longer ranges are stored as it. Must be
    /// positive and finite.
    pub max_range: f64,
    /// Which cells stop the rays.
    pub raycast: RayCastConfig,
}

impl Default for RangeTableConfig {
    fn default() -> Self {
        Self { angle_bins: 360, max_range: 10.0, raycast: RayCastConfig::default() }
    }
}

/// Why a range table could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RangeTableError {
    /// `angle_bins` was zero.
    #[error("range table: angle_bins must be at least 1, got {0}")]
    BadAngleBins(usize),
    /// `max_range` was not a positive finite number.
    #[error("range table: max_range must be a positive finite number of metres, got {0}")]
    BadMaxRange(f64),
    /// The map has no free cell.
    #[error("range table: the map has no free cell")]
    NoFreeCells,
    /// A deserialised table broke the table's invariant.
    #[error("range table: inconsistent stored table: {0}")]
    Inconsistent(&'static str),
    /// The table would not fit in memory (or in the address space).
    #[error(
        "range table: {free_cells} free cells × {angle_bins} bins needs {bytes} bytes, which could not be allocated"
    )]
    TooLarge {
        /// Free cells of the map.
        free_cells: usize,
        /// Heading bins asked for.
        angle_bins: usize,
        /// Bytes the ranges would take (saturated at `usize::MAX`).
        bytes: usize,
    },
}

/// Precomputed ray-cast ranges from every free cell centre along every heading bin, quantised into `u16`.
///
/// Invariant: `ranges.len() == n_rows × angle_bins`, row `r` holds the ranges of the `r`-th free cell in storage
/// order, bin by bin, and every cell's row index is below `n_rows` or marks it as having none. Deserialising checks
/// the invariant and the configuration (a saved table cannot be inconsistent); check [`RangeTable::is_for_map`]
/// against the map in use.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "RangeTableFields", into = "RangeTableFields"))]
pub struct RangeTable {
    geometry: GridGeometry,
    config: RangeTableConfig,
    /// Fingerprint of the map the table was built from (see [`OccupancyGrid::fingerprint`]).
    map_fingerprint: u64,
    /// For every cell, its row in `ranges`, or `NO_ROW` for cells that are not free.
    row_of_cell: Vec<u32>,
    /// `n_free × angle_bins` range codes.
    ranges: Vec<u16>,
    quantum: f64,
    bins_per_radian: f64,
}

/// The serialised form of a [`RangeTable`]: the derived constants are recomputed on the way in.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
struct RangeTableFields {
    geometry: GridGeometry,
    config: RangeTableConfig,
    map_fingerprint: u64,
    row_of_cell: Vec<u32>,
    ranges: Vec<u16>,
}

#[cfg(feature = "serde")]
impl From<RangeTable> for RangeTableFields {
    fn from(t: RangeTable) -> Self {
        Self {
            geometry: t.geometry,
            config: t.config,
            map_fingerprint: t.map_fingerprint,
            row_of_cell: t.row_of_cell,
            ranges: t.ranges,
        }
    }
}

#[cfg(feature = "serde")]
impl TryFrom<RangeTableFields> for RangeTable {
    type Error = RangeTableError;
    fn try_from(f: RangeTableFields) -> Result<Self, RangeTableError> {
        let bins = f.config.angle_bins;
        if bins == 0 {
            return Err(RangeTableError::BadAngleBins(bins));
        }
        if !(f.config.max_range.is_finite() && f.config.max_range > 0.0) {
            return Err(RangeTableError::BadMaxRange(f.config.max_range));
        }
        if f.row_of_cell.len() != f.geometry.len() {
            return Err(RangeTableError::Inconsistent("the cell index does not cover the grid"));
        }
        if !f.ranges.len().is_multiple_of(bins) {
            return Err(RangeTableError::Inconsistent("the ranges are not a whole number of rows"));
        }
        let n_rows = f.ranges.len() / bins;
        if f.row_of_cell.iter().any(|&r| r != NO_ROW && r as usize >= n_rows) {
            return Err(RangeTableError::Inconsistent("a cell points past the last row"));
        }
        Ok(RangeTable {
            geometry: f.geometry,
            config: f.config,
            map_fingerprint: f.map_fingerprint,
            row_of_cell: f.row_of_cell,
            ranges: f.ranges,
            quantum: f.config.max_range / f64::from(CODE_MAX),
            bins_per_radian: bins as f64 / TAU,
        })
    }
}

impl RangeTable {
    /// Casts the table for `grid`: for every free cell, `cfg.angle_bins` rays from the cell centre along the bin
    /// centres, exactly as [`BlockMask::cast`] with `cfg.raycast`. Built in parallel with rayon; every row depends
    /// only on the map, so the table is identical for any number of threads.
    pub fn build(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> Result<RangeTable, RangeTableError> {
        check_build(grid, cfg)?;
        let free = grid.free_count();
        let bins = cfg.angle_bins;
        let too_large = || RangeTableError::TooLarge {
            free_cells: free,
            angle_bins: bins,
            bytes: free.saturating_mul(bins).saturating_mul(2),
        };
        if free >= NO_ROW as usize {
            return Err(too_large());
        }
        let n = free.checked_mul(bins).ok_or_else(too_large)?;
        let mut ranges: Vec<u16> = Vec::new();
        ranges.try_reserve_exact(n).map_err(|_| too_large())?;
        ranges.resize(n, 0);

        let mut row_of_cell = vec![NO_ROW; grid.geometry().len()];
        let mut free_cells = Vec::with_capacity(free);
        for (i, c) in grid.data().iter().enumerate() {
            if *c == Occupancy::Free {
                row_of_cell[i] = free_cells.len() as u32;
                free_cells.push(i as u32);
            }
        }

        let geometry = *grid.geometry();
        let mask = BlockMask::new(grid, &cfg.raycast);
        let bins_per_radian = bins as f64 / TAU;
        // Bin directions in the grid frame, shared by every cell. They and the cell centres below are computed exactly
        // as `BlockMask::cast(geometry.cell_center(ix, iy), bin_center(b), _)` computes them, so every entry is
        // bit-for-bit that cast, quantised.
        let dirs: Vec<Point2> = (0..bins)
            .map(|b| {
                let (s, c) = geometry.world_to_grid_angle(bin_center(b, bins_per_radian)).sin_cos();
                Point2::new(c, s)
            })
            .collect();
        let quantum = cfg.max_range / f64::from(CODE_MAX);
        let inv_quantum = 1.0 / quantum;
        let max_range = cfg.max_range;
        ranges.par_chunks_mut(bins).zip(free_cells.par_iter()).for_each(|(row, &cell)| {
            let (ix, iy) = geometry.cell_of_index(cell as usize);
            let g = geometry.world_to_grid(geometry.cell_center(ix, iy));
            for (code, d) in row.iter_mut().zip(&dirs) {
                let r = mask.cast_grid(g, *d, max_range);
                *code = quantise(r, inv_quantum);
            }
        });

        Ok(RangeTable {
            geometry,
            config: *cfg,
            map_fingerprint: grid.fingerprint(),
            row_of_cell,
            ranges,
            quantum,
            bins_per_radian,
        })
    }

    /// The configuration the table was built with.
    #[inline]
    pub fn config(&self) -> &RangeTableConfig {
        &self.config
    }

    /// The geometry of the map the table was built from.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Fingerprint of the map the table was built from.
    #[inline]
    pub fn map_fingerprint(&self) -> u64 {
        self.map_fingerprint
    }

    /// Whether the table was built from `grid` (same fingerprint), so a loaded table can refuse a stale map.
    pub fn is_for_map(&self, grid: &OccupancyGrid) -> bool {
        self.map_fingerprint == grid.fingerprint()
    }

    /// Number of heading bins.
    #[inline]
    pub fn angle_bins(&self) -> usize {
        self.config.angle_bins
    }

    /// Number of rows (free cells).
    #[inline]
    pub fn n_rows(&self) -> usize {
        self.ranges.len() / self.config.angle_bins
    }

    /// The quantisation step in metres, `max_range / 65535`: a stored code `c` decodes to `c · quantum`.
    #[inline]
    pub fn quantum(&self) -> f64 {
        self.quantum
    }

    /// The range in metres of a stored code.
    #[inline]
    pub fn decode(&self, code: u16) -> f64 {
        f64::from(code) * self.quantum
    }

    /// The bin nearest to a world heading (ties go to the next bin counter-clockwise; a non-finite heading maps to
    /// bin 0).
    #[inline]
    pub fn bin_of(&self, angle: f64) -> usize {
        nearest_bin(angle, self.bins_per_radian, self.config.angle_bins)
    }

    /// The world heading of the centre of bin `bin`.
    #[inline]
    pub fn bin_center(&self, bin: usize) -> f64 {
        bin_center(bin, self.bins_per_radian)
    }

    /// The code stored for a range `r` in metres: `round(r / quantum)`, saturated at 65535 (= `max_range`).
    #[inline]
    pub fn encode(&self, r: f64) -> u16 {
        quantise(r, 1.0 / self.quantum)
    }

    /// The row of ranges (one code per bin) of the cell containing `origin`, or `None` if that cell is not free or
    /// `origin` is outside the map. The index-level API for hot loops: look the row up once per pose, then read
    /// `row[bin_of(heading)]` per beam.
    #[inline]
    pub fn cell_row(&self, origin: Point2) -> Option<&[u16]> {
        let (ix, iy) = self.geometry.world_to_cell(origin)?;
        self.row_of_cell_index(self.geometry.index(ix, iy))
    }

    /// The row of ranges of cell `cell_index` (storage order), or `None` for a cell that is not free or out of range.
    #[inline]
    pub fn row_of_cell_index(&self, cell_index: usize) -> Option<&[u16]> {
        let row = *self.row_of_cell.get(cell_index)?;
        if row == NO_ROW {
            return None;
        }
        let bins = self.config.angle_bins;
        let start = row as usize * bins;
        self.ranges.get(start..start + bins)
    }

    /// The precomputed range in metres from the centre of the cell containing `origin` along the bin nearest to the
    /// world heading `angle`; 0 when that cell is not free or `origin` is outside the map (a pose that is not in free
    /// space sees its own wall).
    #[inline]
    pub fn range(&self, origin: Point2, angle: f64) -> f64 {
        match self.cell_row(origin) {
            Some(row) => self.decode(row[self.bin_of(angle)]),
            None => 0.0,
        }
    }

    /// Memory held by the table in bytes: the ranges (2 bytes per free cell and bin), the cell index (4 bytes per
    /// cell) and the struct itself.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.ranges.capacity() * 2 + self.row_of_cell.capacity() * 4
    }

    /// The memory a table would take for a map of `n_cells` cells of which `n_free` are free, at `angle_bins` bins,
    /// without building it (the same accounting as [`RangeTable::memory_bytes`]).
    pub fn memory_bytes_for(n_cells: usize, n_free: usize, angle_bins: usize) -> usize {
        std::mem::size_of::<Self>() + n_free * angle_bins * 2 + n_cells * 4
    }

    /// A hash of the stored ranges, for checking that two builds agree.
    pub fn content_hash(&self) -> u64 {
        let mut h = Fnv1a64::new();
        for c in &self.ranges {
            h.write(&c.to_le_bytes());
        }
        h.finish()
    }
}

/// The checks every range table makes before building: at least one bin, a positive finite maximum range and a
/// map with a free cell.
pub(crate) fn check_build(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> Result<(), RangeTableError> {
    if cfg.angle_bins == 0 {
        return Err(RangeTableError::BadAngleBins(cfg.angle_bins));
    }
    if !(cfg.max_range.is_finite() && cfg.max_range > 0.0) {
        return Err(RangeTableError::BadMaxRange(cfg.max_range));
    }
    if grid.free_count() == 0 {
        return Err(RangeTableError::NoFreeCells);
    }
    Ok(())
}

/// The bin of `n` nearest to a world heading (bin `b` centred on `b / bins_per_radian`; ties go to the next bin
/// counter-clockwise; a non-finite heading maps to bin 0).
#[inline]
pub(crate) fn nearest_bin(angle: f64, bins_per_radian: f64, n: usize) -> usize {
    let nf = n as f64;
    // floor(angle · bins / 2π + ½) mod n. Headings in [−2π, 4π) take the fast path: shifted by n bins they are
    // non-negative, so truncation is the floor, and at most two subtractions bring them into 0..n.
    let y = angle * bins_per_radian + 0.5 + nf;
    if y >= 0.0 && y < 3.0 * nf {
        let mut b = y as usize;
        if b >= n {
            b -= n;
        }
        if b >= n {
            b -= n;
        }
        return b;
    }
    if !y.is_finite() {
        return 0;
    }
    let b = (y.floor() % nf + nf) % nf;
    (b as usize).min(n - 1)
}

/// The world heading of the centre of bin `bin`, wrapped into (−π, π].
#[inline]
pub(crate) fn bin_center(bin: usize, bins_per_radian: f64) -> f64 {
    crate::pose::wrap_angle(bin as f64 / bins_per_radian)
}

/// `round(r / q)` saturated into `0..=65535`, given `1 / q`.
#[inline]
fn quantise(r: f64, inv_quantum: f64) -> u16 {
    // `as` saturates and maps NaN to 0; ranges are never negative.
    (r * inv_quantum).round().min(f64::from(CODE_MAX)) as u16
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::Pose2;

    fn box_map() -> OccupancyGrid {
        let geo = GridGeometry::new(20, 10, 0.1, Pose2::new(-1.0, 0.5, 0.0)).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        for ix in 0..20 {
            g[(ix, 0)] = Occupancy::Occupied;
            g[(ix, 9)] = Occupancy::Occupied;
        }
        for iy in 0..10 {
            g[(0, iy)] = Occupancy::Occupied;
            g[(19, iy)] = Occupancy::Occupied;
        }
        g[(5, 5)] = Occupancy::Unknown;
        g
    }

    #[test]
    fn bad_config_is_an_error() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 0, ..Default::default() };
        assert_eq!(RangeTable::build(&g, &cfg), Err(RangeTableError::BadAngleBins(0)));
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let cfg = RangeTableConfig { max_range: r, ..Default::default() };
            assert!(matches!(RangeTable::build(&g, &cfg), Err(RangeTableError::BadMaxRange(_))));
        }
        let full = OccupancyGrid::filled(*g.geometry(), Occupancy::Occupied);
        assert_eq!(RangeTable::build(&full, &RangeTableConfig::default()), Err(RangeTableError::NoFreeCells));
    }

    #[test]
    fn look_ups_match_casts_and_non_free_cells_give_zero() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 8, max_range: 1.0, raycast: RayCastConfig::default() };
        let t = RangeTable::build(&g, &cfg).unwrap();
        assert_eq!(t.n_rows(), g.free_count());
        assert!(t.is_for_map(&g));
        let c = g.geometry().cell_center(3, 4);
        // Heading 0 from cell (3, 4): wall column 19 at 15.5 cells = 1.55 m, capped at 1.0.
        assert!((t.range(c, 0.0) - 1.0).abs() < 1e-12);
        // Heading π: wall column 0 ends at x = 1 → 2.5 cells.
        assert!((t.range(c, std::f64::consts::PI) - 0.25).abs() <= t.quantum() / 2.0 + 1e-12);
        // Heading π/2: the top wall row 9 at 4.5 cells.
        assert!((t.range(c, std::f64::consts::FRAC_PI_2) - 0.45).abs() <= t.quantum() / 2.0 + 1e-12);
        // Heading 0 from (3, 5) hits the unknown cell (5, 5) after 1.5 cells.
        let c5 = g.geometry().cell_center(3, 5);
        assert!((t.range(c5, 0.01) - 0.15).abs() <= t.quantum() / 2.0 + 1e-12);
        assert_eq!(t.range(g.geometry().cell_center(0, 0), 0.0), 0.0);
        assert_eq!(t.range(g.geometry().cell_center(5, 5), 0.0), 0.0);
        assert_eq!(t.range(Point2::new(-50.0, 0.0), 0.0), 0.0);
        assert!(t.cell_row(g.geometry().cell_center(0, 0)).is_none());
        assert_eq!(t.cell_row(c).map(<[u16]>::len), Some(8));
    }

    #[test]
    fn bins_wrap_and_round_to_nearest() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 4, max_range: 1.0, raycast: RayCastConfig::default() };
        let t = RangeTable::build(&g, &cfg).unwrap();
        let q = std::f64::consts::FRAC_PI_4;
        for (angle, bin) in [
            (0.0, 0),
            (q * 0.99, 0),
            (q * 1.01, 1),
            (std::f64::consts::PI, 2),
            (-std::f64::consts::PI, 2),
            (-q * 0.99, 0),
            (-q * 1.01, 3),
            (-3.0 * q * 1.01, 2),
            (7.0 * std::f64::consts::PI, 2),
            (-100.0 * std::f64::consts::PI + 0.1, 0),
            (f64::NAN, 0),
            (f64::INFINITY, 0),
        ] {
            assert_eq!(t.bin_of(angle), bin, "angle {angle}");
        }
        assert!(t.bin_of(1e300) < 4 && t.bin_of(-1e300) < 4);
        assert_eq!(t.bin_center(2), std::f64::consts::PI);
    }

    #[test]
    fn build_is_identical_for_any_number_of_threads() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 90, max_range: 3.0, raycast: RayCastConfig::default() };
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| RangeTable::build(&g, &cfg).unwrap())
        };
        let (one, two) = (build(1), build(2));
        assert_eq!(one.content_hash(), two.content_hash());
        assert_eq!(one, two);
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 12, max_range: 2.0, raycast: RayCastConfig::default() };
        let t = RangeTable::build(&g, &cfg).unwrap();
        let json = serde_json::to_string(&t).unwrap();
        let back: RangeTable = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
        let mut fields = RangeTableFields::from(t.clone());
        fields.ranges.pop();
        assert!(matches!(RangeTable::try_from(fields), Err(RangeTableError::Inconsistent(_))));
        let mut fields = RangeTableFields::from(t.clone());
        fields.row_of_cell[25] = t.n_rows() as u32;
        assert!(matches!(RangeTable::try_from(fields), Err(RangeTableError::Inconsistent(_))));
        let mut fields = RangeTableFields::from(t);
        fields.config.angle_bins = 0;
        assert_eq!(RangeTable::try_from(fields).unwrap_err(), RangeTableError::BadAngleBins(0));
    }

    #[test]
    fn memory_accounting() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 36, max_range: 2.0, raycast: RayCastConfig::default() };
        let t = RangeTable::build(&g, &cfg).unwrap();
        assert_eq!(t.memory_bytes(), RangeTable::memory_bytes_for(200, g.free_count(), 36));
        assert!(t.memory_bytes() >= g.free_count() * 36 * 2 + 200 * 4);
    }
}
