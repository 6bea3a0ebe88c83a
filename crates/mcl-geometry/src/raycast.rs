//! Exact ray casting through occupancy-grid cells.
//!
//! A ray is transformed into continuous grid coordinates (cells, with the grid origin's yaw removed) and walked cell
//! by cell with the traversal of Amanatides & Woo ("A fast voxel traversal algorithm for ray tracing", Eurographics
//! 1987): at every step it crosses whichever of the next vertical or horizontal cell boundary is nearer, so it visits
//! exactly the cells the ray passes through and the returned range is exact (the distance to the boundary where the ray
//! enters the first blocking cell), not a multiple of a step. This is the expected range g(x, α) of the laser beam
//! model (article §2.2, Fig. 3; Probabilistic Robotics §6.3) computed on line; [`crate::RangeTable`] precomputes it.
//!
//! Two entry points share one traversal:
//! - [`OccupancyGrid::cast_ray`] / [`OccupancyGrid::cast_rays`] read the grid directly (no set-up cost);
//! - [`BlockMask`] is built once from a grid and a [`RayCastConfig`] (one byte per cell with a one-cell border that
//!   stops every ray, so the inner loop is an index increment, a compare and one load) and is what hot paths such as
//!   the beam model use. [`RayFan`] precomputes the directions of a fixed set of beam angles.
//!
//! [`OccupancyGrid::cast_ray_marching`] is a naive fine-step marcher kept as a test oracle.
//!
//! Cell membership follows [`crate::grid`]: cell `(ix, iy)` is `[ix, ix + 1) × [iy, iy + 1)` in grid units. A ray
//! passing exactly through a cell corner steps along x first, then along y, so it visits the x-side neighbour.

use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::pose::{Point2, Pose2};

/// Which cells stop a ray.
///
/// Occupied cells always block. The defaults follow nav2_amcl's `map_calc_range`: unknown cells stop the ray, and a
/// ray that leaves the grid returns the maximum range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RayCastConfig {
    /// Whether unknown cells block rays (default `true`, as nav2_amcl's `map_calc_range`).
    pub unknown_blocks: bool,
    /// Whether the outside of the grid blocks rays (default `false`: a ray leaving the grid returns `max_range`, and
    /// a ray starting outside may enter the grid and hit something there). When `true`, a ray leaving the grid stops
    /// at the grid boundary and a ray starting outside has range 0.
    pub outside_blocks: bool,
}

impl Default for RayCastConfig {
    fn default() -> Self {
        Self { unknown_blocks: true, outside_blocks: false }
    }
}

impl RayCastConfig {
    /// Whether a cell in state `cell` stops rays under this configuration.
    #[inline]
    pub fn blocks(&self, cell: Occupancy) -> bool {
        match cell {
            Occupancy::Free => false,
            Occupancy::Occupied => true,
            Occupancy::Unknown => self.unknown_blocks,
        }
    }
}

/// Cell codes seen by the traversal: the ray passes, stops at the cell's boundary, or has left the grid without
/// hitting anything.
const PASS: u8 = 0;
const BLOCK: u8 = 1;
const LEAVE: u8 = 2;

/// Walks the ray `g + t·d` (grid units; `d` a unit vector) from `t = 0` and returns the `t` at which it enters the
/// first cell that `classify` reports as [`BLOCK`], or `None` when it reaches `max_t` or a [`LEAVE`] cell first.
///
/// `classify(ix, iy, padded_index)` is called for every visited cell, in order, including the first one; cells
/// outside the grid are visited once (the first one the ray reaches) and must not report [`PASS`].
/// `padded_index` is `(iy + 1) * (width + 2) + (ix + 1)`, the index into a grid with a one-cell border.
/// A ray starting outside the grid is clipped to it first; `outside_blocks` then decides whether it stops at once.
#[inline(always)]
fn traverse<F: FnMut(isize, isize, usize) -> u8>(
    width: usize,
    height: usize,
    g: Point2,
    d: Point2,
    max_t: f64,
    outside_blocks: bool,
    mut classify: F,
) -> Option<f64> {
    if !(g.x.is_finite() && g.y.is_finite() && d.x.is_finite() && d.y.is_finite()) {
        return None;
    }
    if max_t.is_nan() || max_t <= 0.0 {
        // Zero (or negative, or NaN) range: nothing can be hit beyond the origin, and the origin itself is reported
        // by the caller's clamp as range 0.
        return Some(0.0);
    }
    let w = width as f64;
    let h = height as f64;
    // Inside the grid truncation is the floor (see `GridGeometry::grid_to_cell`).
    let (ix, iy, t_start) = if g.x >= 0.0 && g.y >= 0.0 && g.x < w && g.y < h {
        (g.x as isize, g.y as isize, 0.0)
    } else {
        if outside_blocks {
            return Some(0.0);
        }
        // Slab clipping against [0, w) × [0, h).
        let (mut t_enter, mut t_exit) = (0.0f64, f64::INFINITY);
        for (o, dir, size) in [(g.x, d.x, w), (g.y, d.y, h)] {
            if dir != 0.0 {
                let t1 = (0.0 - o) / dir;
                let t2 = (size - o) / dir;
                t_enter = t_enter.max(t1.min(t2));
                t_exit = t_exit.min(t1.max(t2));
            } else if !(o >= 0.0 && o < size) {
                return None;
            }
        }
        if t_enter >= t_exit || t_enter >= max_t {
            return None;
        }
        let px = g.x + d.x * t_enter;
        let py = g.y + d.y * t_enter;
        // The entry point lies on the boundary; clamping picks the cell on the inside of it.
        let cx = (px.floor() as isize).clamp(0, width as isize - 1);
        let cy = (py.floor() as isize).clamp(0, height as isize - 1);
        (cx, cy, t_enter)
    };
    let stride = width as isize + 2;
    let mut idx = ((iy + 1) * stride + ix + 1) as usize;
    let (mut ix, mut iy) = (ix, iy);
    match classify(ix, iy, idx) {
        PASS => {}
        BLOCK => return Some(t_start),
        _ => return None,
    }
    // Next boundary on each axis and the ray parameter at which it is crossed. The parameter is recomputed from the
    // boundary coordinate at every step (rather than accumulated) so it carries no accumulated rounding.
    let (sx, step_x, mut bx, inv_dx) =
        if d.x > 0.0 { (1isize, 1isize, (ix + 1) as f64, 1.0 / d.x) } else { (-1, -1, ix as f64, 1.0 / d.x) };
    let (sy, step_y, mut by, inv_dy) =
        if d.y > 0.0 { (1isize, stride, (iy + 1) as f64, 1.0 / d.y) } else { (-1, -stride, iy as f64, 1.0 / d.y) };
    let mut tx = if d.x != 0.0 { (bx - g.x) * inv_dx } else { f64::INFINITY };
    let mut ty = if d.y != 0.0 { (by - g.y) * inv_dy } else { f64::INFINITY };
    if tx.is_nan() {
        tx = f64::INFINITY;
    }
    if ty.is_nan() {
        ty = f64::INFINITY;
    }
    // A branch-free step (conditional moves instead of the `if`) measured 2–3× slower: it puts the compare on the
    // loop-carried dependency chain, while the branch lets the processor run ahead.
    loop {
        let t;
        if tx <= ty {
            t = tx;
            bx += sx as f64;
            tx = (bx - g.x) * inv_dx;
            ix += sx;
            idx = idx.wrapping_add_signed(step_x);
        } else {
            t = ty;
            by += sy as f64;
            ty = (by - g.y) * inv_dy;
            iy += sy;
            idx = idx.wrapping_add_signed(step_y);
        }
        if t >= max_t {
            return None;
        }
        match classify(ix, iy, idx) {
            PASS => {}
            BLOCK => return Some(t.max(t_start)),
            _ => return None,
        }
    }
}

/// Classifies a cell of `grid` (possibly outside it) for [`traverse`].
#[inline(always)]
fn classify_grid(grid: &OccupancyGrid, cfg: &RayCastConfig, ix: isize, iy: isize) -> u8 {
    let (w, h) = (grid.width() as isize, grid.height() as isize);
    if ix < 0 || iy < 0 || ix >= w || iy >= h {
        return if cfg.outside_blocks { BLOCK } else { LEAVE };
    }
    if cfg.blocks(grid.data()[(iy * w + ix) as usize]) { BLOCK } else { PASS }
}

/// Converts a traversal result in grid units into metres, capped at `max_range` (0 for a non-positive range).
#[inline(always)]
fn to_range(hit: Option<f64>, resolution: f64, max_range: f64) -> f64 {
    let max_range = if max_range > 0.0 { max_range } else { 0.0 };
    match hit {
        Some(t) => (t * resolution).min(max_range),
        None => max_range,
    }
}

impl OccupancyGrid {
    /// Distance in metres from `origin` (world frame) along the world heading `angle` to the boundary of the first
    /// cell that blocks under `cfg`, capped at `max_range`; 0 if the origin's own cell blocks (or, with
    /// `outside_blocks`, if the origin is outside the grid). This is the expected range g(x, α) of the beam model
    /// (article §2.2), computed exactly by cell traversal.
    ///
    /// A non-positive or NaN `max_range` gives 0; a non-finite origin or angle gives `max_range` (nothing is hit).
    /// It reads the grid directly; for many rays on one grid build a [`BlockMask`] once.
    pub fn cast_ray(&self, origin: Point2, angle: f64, max_range: f64, cfg: &RayCastConfig) -> f64 {
        let geo = self.geometry();
        let g = geo.world_to_grid(origin);
        let (s, c) = geo.world_to_grid_angle(angle).sin_cos();
        let max_t = max_range / geo.resolution();
        let hit =
            traverse(self.width(), self.height(), g, Point2::new(c, s), max_t, cfg.outside_blocks, |ix, iy, _| {
                classify_grid(self, cfg, ix, iy)
            });
        to_range(hit, geo.resolution(), max_range)
    }

    /// [`OccupancyGrid::cast_ray`] for every heading in `angles` from one origin, written to `out`.
    ///
    /// # Panics
    /// If `out.len() != angles.len()` (a caller bug, like `copy_from_slice`).
    pub fn cast_rays(&self, origin: Point2, angles: &[f64], max_range: f64, cfg: &RayCastConfig, out: &mut [f64]) {
        assert_eq!(out.len(), angles.len(), "cast_rays: out and angles differ in length");
        for (o, &a) in out.iter_mut().zip(angles) {
            *o = self.cast_ray(origin, a, max_range, cfg);
        }
    }

    /// A naive ray marcher, kept as a test oracle for [`OccupancyGrid::cast_ray`]: samples the ray at `t = 0, step,
    /// 2·step, …` (metres) and returns the first sample that lies in a blocking cell (or outside the grid when
    /// `outside_blocks`), capped at `max_range`.
    ///
    /// It overestimates the exact range by less than `step`, and misses blocking cells the ray crosses over a chord
    /// shorter than `step` (grazed corners). A non-positive or NaN `step` is replaced by a thousandth of a cell.
    /// Its cost is `max_range / step` cell look-ups: test use only.
    pub fn cast_ray_marching(&self, origin: Point2, angle: f64, max_range: f64, cfg: &RayCastConfig, step: f64) -> f64 {
        let geo = self.geometry();
        let max_range = if max_range > 0.0 { max_range } else { return 0.0 };
        let step = if step > 0.0 { step } else { geo.resolution() * 1e-3 };
        let (s, c) = angle.sin_cos();
        // Beyond this distance the ray can no longer be inside the grid, so an infinite range still terminates.
        let (lo, hi) = geo.world_bounds();
        let reach = origin.distance(Point2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y))) + lo.distance(hi);
        let limit = max_range.min(reach + step);
        let mut k = 0u64;
        loop {
            let t = k as f64 * step;
            if t > limit {
                return max_range;
            }
            let p = Point2::new(origin.x + c * t, origin.y + s * t);
            let blocked = match self.at_world(p) {
                Some(cell) => cfg.blocks(*cell),
                None => cfg.outside_blocks,
            };
            if blocked {
                return t.min(max_range);
            }
            k += 1;
        }
    }

    /// The precomputed blocking mask of this grid under `cfg`, for fast repeated ray casting.
    pub fn block_mask(&self, cfg: &RayCastConfig) -> BlockMask {
        BlockMask::new(self, cfg)
    }
}

/// A grid's blocking cells under a [`RayCastConfig`], precomputed for fast ray casting.
///
/// One byte per cell plus a one-cell border: 0 where rays pass, 1 where they stop, and on the border 1 (outside
/// blocks) or 2 (the ray left the grid: `max_range`). The border means the traversal's inner loop needs no bounds
/// logic beyond the slice's own check. Casts agree exactly with [`OccupancyGrid::cast_ray`] under the same config.
/// It is cheap to rebuild from its grid, so it is not serialisable.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockMask {
    geometry: GridGeometry,
    config: RayCastConfig,
    /// `(height + 2) × (width + 2)` cell codes, row by row from the bottom border.
    cells: Vec<u8>,
}

impl BlockMask {
    /// The mask of `grid` under `cfg`.
    pub fn new(grid: &OccupancyGrid, cfg: &RayCastConfig) -> Self {
        let (w, h) = (grid.width(), grid.height());
        let stride = w + 2;
        let border = if cfg.outside_blocks { BLOCK } else { LEAVE };
        let mut cells = vec![border; stride * (h + 2)];
        for (iy, row) in grid.data().chunks_exact(w).enumerate() {
            let dst = &mut cells[(iy + 1) * stride + 1..(iy + 1) * stride + 1 + w];
            for (d, c) in dst.iter_mut().zip(row) {
                *d = if cfg.blocks(*c) { BLOCK } else { PASS };
            }
        }
        Self { geometry: *grid.geometry(), config: *cfg, cells }
    }

    /// The geometry of the grid this mask was built from.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The configuration this mask was built with.
    #[inline]
    pub fn config(&self) -> &RayCastConfig {
        &self.config
    }

    /// Whether cell `(ix, iy)` stops rays; cells outside the grid block only with `outside_blocks`.
    #[inline]
    pub fn is_blocking(&self, ix: isize, iy: isize) -> bool {
        let (w, h) = (self.geometry.width() as isize, self.geometry.height() as isize);
        if ix < 0 || iy < 0 || ix >= w || iy >= h {
            return self.config.outside_blocks;
        }
        self.cells.get(((iy + 1) * (w + 2) + ix + 1) as usize) == Some(&BLOCK)
    }

    /// Memory held by the mask, in bytes.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.cells.capacity()
    }

    /// The exact range along a ray given in grid coordinates: `g` in cells, `d` a unit direction in the grid frame,
    /// `max_range` in metres. The building block of the other casts and of [`crate::RangeTable`].
    #[inline]
    pub fn cast_grid(&self, g: Point2, d: Point2, max_range: f64) -> f64 {
        let res = self.geometry.resolution();
        let cells = self.cells.as_slice();
        let hit = traverse(
            self.geometry.width(),
            self.geometry.height(),
            g,
            d,
            max_range / res,
            self.config.outside_blocks,
            // Every visited index is inside the padded grid: the traversal stops at the first border cell.
            |_, _, i| cells.get(i).copied().unwrap_or(LEAVE),
        );
        to_range(hit, res, max_range)
    }

    /// Distance in metres from `origin` along the world heading `angle` to the first blocking cell, capped at
    /// `max_range`; identical to [`OccupancyGrid::cast_ray`] with this mask's grid and config.
    #[inline]
    pub fn cast(&self, origin: Point2, angle: f64, max_range: f64) -> f64 {
        let g = self.geometry.world_to_grid(origin);
        let (s, c) = self.geometry.world_to_grid_angle(angle).sin_cos();
        self.cast_grid(g, Point2::new(c, s), max_range)
    }

    /// [`BlockMask::cast`] for every world heading in `angles` from one origin, written to `out`; the origin is
    /// converted into grid coordinates once.
    ///
    /// # Panics
    /// If `out.len() != angles.len()` (a caller bug, like `copy_from_slice`).
    pub fn cast_rays(&self, origin: Point2, angles: &[f64], max_range: f64, out: &mut [f64]) {
        assert_eq!(out.len(), angles.len(), "cast_rays: out and angles differ in length");
        let g = self.geometry.world_to_grid(origin);
        let yaw = self.geometry.origin().theta;
        for (o, &a) in out.iter_mut().zip(angles) {
            let (s, c) = (a - yaw).sin_cos();
            *o = self.cast_grid(g, Point2::new(c, s), max_range);
        }
    }

    /// The ranges of a fan of rays from a sensor pose: ray `i` leaves `sensor_pose`'s position along the world
    /// heading `sensor_pose.theta + fan.angles()[i]`. No trigonometry per ray: the fan's directions are rotated by the
    /// pose heading (minus the grid yaw) with one 2 × 2 rotation.
    ///
    /// # Panics
    /// If `out.len() != fan.len()` (a caller bug, like `copy_from_slice`).
    pub fn cast_fan(&self, sensor_pose: &Pose2, fan: &RayFan, max_range: f64, out: &mut [f64]) {
        assert_eq!(out.len(), fan.len(), "cast_fan: out and fan differ in length");
        let g = self.geometry.world_to_grid(sensor_pose.position());
        let (s, c) = (sensor_pose.theta - self.geometry.origin().theta).sin_cos();
        for ((o, &fc), &fs) in out.iter_mut().zip(&fan.cos).zip(&fan.sin) {
            let d = Point2::new(c * fc - s * fs, s * fc + c * fs);
            *o = self.cast_grid(g, d, max_range);
        }
    }
}

/// A fixed set of ray headings relative to a sensor (for example the beams of a laser scan), with their cosines and
/// sines precomputed so that casting a fan from a pose needs one `sin_cos` per pose instead of one per ray.
/// Serialised as its list of angles.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(from = "Vec<f64>", into = "Vec<f64>"))]
pub struct RayFan {
    angles: Vec<f64>,
    cos: Vec<f64>,
    sin: Vec<f64>,
}

impl RayFan {
    /// A fan of the given headings in radians, relative to the sensor's heading.
    pub fn new(angles: &[f64]) -> Self {
        let (sin, cos) = angles.iter().map(|a| a.sin_cos()).unzip();
        Self { angles: angles.to_vec(), cos, sin }
    }

    /// `n` headings evenly spread over `[first, last]` (both included; a single ray at `first` when `n == 1`).
    pub fn evenly_spaced(first: f64, last: f64, n: usize) -> Self {
        let angles: Vec<f64> = match n {
            0 => Vec::new(),
            1 => vec![first],
            _ => (0..n).map(|i| first + (last - first) * i as f64 / (n - 1) as f64).collect(),
        };
        Self::new(&angles)
    }

    /// The relative headings, in radians.
    #[inline]
    pub fn angles(&self) -> &[f64] {
        &self.angles
    }

    /// Number of rays.
    #[inline]
    pub fn len(&self) -> usize {
        self.angles.len()
    }

    /// Whether the fan has no rays.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.angles.is_empty()
    }
}

impl From<Vec<f64>> for RayFan {
    fn from(angles: Vec<f64>) -> Self {
        Self::new(&angles)
    }
}

impl From<RayFan> for Vec<f64> {
    fn from(fan: RayFan) -> Self {
        fan.angles
    }
}

/// Marks every cell of a `width × height` grid that the segment from `a` to `b` (grid coordinates, cells) passes
/// through, in traversal order, by calling `mark(ix, iy)`; parts outside the grid are skipped.
#[cfg(feature = "vector")]
pub(crate) fn for_each_cell_on_segment(
    width: usize,
    height: usize,
    a: Point2,
    b: Point2,
    mut mark: impl FnMut(usize, usize),
) {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let len = dx.hypot(dy);
    if !(len.is_finite() && a.x.is_finite() && a.y.is_finite()) {
        return;
    }
    let (w, h) = (width as isize, height as isize);
    let mut visit = |ix: isize, iy: isize| {
        if ix < 0 || iy < 0 || ix >= w || iy >= h {
            return LEAVE;
        }
        mark(ix as usize, iy as usize);
        PASS
    };
    if len == 0.0 {
        visit(a.x.floor() as isize, a.y.floor() as isize);
        return;
    }
    let d = Point2::new(dx / len, dy / len);
    // The end point itself belongs to the segment: extend the walk by a hair so its cell is visited even when the
    // segment ends exactly on a cell boundary.
    let max_t = len * (1.0 + 1e-12) + 1e-12;
    traverse(width, height, a, d, max_t, false, |ix, iy, _| visit(ix, iy));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Grid, GridGeometry};

    fn grid_from_rows(rows: &[&str], resolution: f64, origin: Pose2) -> OccupancyGrid {
        let h = rows.len();
        let w = rows[0].len();
        let geo = GridGeometry::new(w, h, resolution, origin).unwrap();
        let mut g = Grid::filled(geo, Occupancy::Free);
        for (r, line) in rows.iter().enumerate() {
            let iy = h - 1 - r; // first text row is the top of the map
            for (ix, ch) in line.chars().enumerate() {
                g[(ix, iy)] = match ch {
                    '#' => Occupancy::Occupied,
                    '?' => Occupancy::Unknown,
                    _ => Occupancy::Free,
                };
            }
        }
        g
    }

    fn check(grid: &OccupancyGrid, origin: Point2, angle: f64, max_range: f64, cfg: RayCastConfig, expected: f64) {
        let got = grid.cast_ray(origin, angle, max_range, &cfg);
        assert!(
            got == expected || (got - expected).abs() < 1e-9,
            "ray from {origin:?} at {angle}: got {got}, expected {expected}"
        );
        let mask = grid.block_mask(&cfg);
        let got_mask = mask.cast(origin, angle, max_range);
        assert_eq!(got.to_bits(), got_mask.to_bits(), "mask and grid casts differ");
    }

    fn room() -> OccupancyGrid {
        grid_from_rows(
            &["##########", "#........#", "#........#", "#...#....#", "#........#", "##########"],
            1.0,
            Pose2::IDENTITY,
        )
    }

    #[test]
    fn axis_aligned_rays() {
        let g = room();
        let cfg = RayCastConfig::default();
        let o = Point2::new(1.5, 1.5);
        check(&g, o, 0.0, 100.0, cfg, 7.5); // wall column 9 starts at x = 9
        check(&g, o, std::f64::consts::FRAC_PI_2, 100.0, cfg, 3.5); // top wall row 5 starts at y = 5
        check(&g, o, std::f64::consts::PI, 100.0, cfg, 0.5);
        check(&g, o, -std::f64::consts::FRAC_PI_2, 100.0, cfg, 0.5);
        // The obstacle at (4, 2) seen from the left along y = 2.5.
        check(&g, Point2::new(1.5, 2.5), 0.0, 100.0, cfg, 2.5);
    }

    #[test]
    fn rays_along_cell_edges() {
        let g = room();
        let cfg = RayCastConfig::default();
        // Along the line y = 2 (an edge between rows 1 and 2): points on it belong to row 2, whose cell (4, 2) blocks.
        check(&g, Point2::new(1.5, 2.0), 0.0, 100.0, cfg, 2.5);
        // Along x = 4 upwards from row 1: points belong to column 4, which holds the obstacle at row 2.
        check(&g, Point2::new(4.0, 1.5), std::f64::consts::FRAC_PI_2, 100.0, cfg, 0.5);
        // Along x = 5 upwards: column 5 is free up to the top wall.
        check(&g, Point2::new(5.0, 1.5), std::f64::consts::FRAC_PI_2, 100.0, cfg, 3.5);
    }

    #[test]
    fn diagonal_ray_is_exact() {
        let g = room();
        let cfg = RayCastConfig::default();
        // From (1.5, 1.5) at 45°: passes through cell corners (2,2), (3,3): enters (4, 4)? Row 4 is free; the top wall
        // row 5 is reached at y = 5 after 3.5·√2.
        let angle = std::f64::consts::FRAC_PI_4;
        let got = g.cast_ray(Point2::new(1.5, 1.5), angle, 100.0, &cfg);
        assert!((got - 3.5 * 2f64.sqrt()).abs() < 1e-9, "{got}");
        // A slope of 1/2 from (1.25, 1.5) reaches the obstacle cell (4, 2) at x = 4.
        let angle = 0.5f64.atan();
        let got = g.cast_ray(Point2::new(1.25, 1.5), angle, 100.0, &cfg);
        let expected = (4.0 - 1.25) / angle.cos();
        assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
    }

    #[test]
    fn origin_in_blocking_cell_gives_zero() {
        let g = room();
        let cfg = RayCastConfig::default();
        check(&g, Point2::new(4.5, 2.5), 0.3, 100.0, cfg, 0.0);
        check(&g, Point2::new(0.5, 0.5), 0.3, 100.0, cfg, 0.0);
    }

    #[test]
    fn zero_and_bad_max_range() {
        let g = room();
        let cfg = RayCastConfig::default();
        check(&g, Point2::new(1.5, 1.5), 0.0, 0.0, cfg, 0.0);
        check(&g, Point2::new(1.5, 1.5), 0.0, -3.0, cfg, 0.0);
        assert_eq!(g.cast_ray(Point2::new(1.5, 1.5), 0.0, f64::NAN, &cfg), 0.0);
        check(&g, Point2::new(1.5, 1.5), 0.0, 2.0, cfg, 2.0); // capped before the wall at 7.5
        // Non-finite input hits nothing.
        check(&g, Point2::new(f64::NAN, 1.5), 0.0, 4.0, cfg, 4.0);
        check(&g, Point2::new(1.5, 1.5), f64::INFINITY, 4.0, cfg, 4.0);
    }

    #[test]
    fn unknown_cells_block_by_default() {
        let g = grid_from_rows(&["..?..#"], 1.0, Pose2::IDENTITY);
        let o = Point2::new(0.5, 0.5);
        check(&g, o, 0.0, 100.0, RayCastConfig::default(), 1.5);
        check(&g, o, 0.0, 100.0, RayCastConfig { unknown_blocks: false, outside_blocks: false }, 4.5);
    }

    #[test]
    fn leaving_the_grid() {
        let g = grid_from_rows(&["....", "...."], 0.5, Pose2::IDENTITY);
        let o = Point2::new(0.25, 0.25);
        check(&g, o, 0.0, 10.0, RayCastConfig::default(), 10.0);
        check(&g, o, 0.0, 10.0, RayCastConfig { unknown_blocks: true, outside_blocks: true }, 1.75);
        // Infinite range still terminates.
        check(&g, o, 0.3, f64::INFINITY, RayCastConfig::default(), f64::INFINITY);
    }

    #[test]
    fn rays_starting_outside_the_grid() {
        let g = grid_from_rows(&["...#", "...."], 1.0, Pose2::IDENTITY);
        let cfg = RayCastConfig::default();
        // From the left, along row 1: enters at x = 0, hits (3, 1) at x = 3.
        check(&g, Point2::new(-2.0, 1.5), 0.0, 100.0, cfg, 5.0);
        // Pointing away from the grid.
        check(&g, Point2::new(-2.0, 1.5), std::f64::consts::PI, 100.0, cfg, 100.0);
        // Entering from above (y = 2) down column 3, whose top cell blocks: hit at the entry.
        check(&g, Point2::new(3.5, 7.0), -std::f64::consts::FRAC_PI_2, 100.0, cfg, 5.0);
        // Entering from the right at x = 4 along row 1: hits (3, 1) at once.
        check(&g, Point2::new(9.0, 1.5), std::f64::consts::PI, 100.0, cfg, 5.0);
        // Range too short to reach the grid.
        check(&g, Point2::new(-2.0, 1.5), 0.0, 1.5, cfg, 1.5);
        // Outside blocks: zero.
        check(
            &g,
            Point2::new(-2.0, 1.5),
            0.0,
            100.0,
            RayCastConfig { unknown_blocks: true, outside_blocks: true },
            0.0,
        );
    }

    #[test]
    fn yawed_grid_origin() {
        // The grid's x axis points along the world's y axis.
        let g = grid_from_rows(&["....#"], 0.1, Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
        let cfg = RayCastConfig::default();
        let o = g.geometry().cell_center(0, 0);
        check(&g, o, std::f64::consts::FRAC_PI_2, 10.0, cfg, 0.35);
        check(&g, o, 0.0, 10.0, cfg, 10.0); // across the single row: leaves the grid
    }

    #[test]
    fn fan_and_batch_match_single_casts() {
        let g = room();
        let cfg = RayCastConfig::default();
        let mask = g.block_mask(&cfg);
        let pose = Pose2::new(2.3, 2.7, 0.4);
        let fan = RayFan::evenly_spaced(-1.5, 1.5, 7);
        let mut out = vec![0.0; 7];
        mask.cast_fan(&pose, &fan, 20.0, &mut out);
        let angles: Vec<f64> = fan.angles().iter().map(|a| pose.theta + a).collect();
        let mut out2 = vec![0.0; 7];
        mask.cast_rays(pose.position(), &angles, 20.0, &mut out2);
        let mut out3 = vec![0.0; 7];
        g.cast_rays(pose.position(), &angles, 20.0, &cfg, &mut out3);
        for i in 0..7 {
            assert!((out[i] - out2[i]).abs() < 1e-9, "{i}: {} vs {}", out[i], out2[i]);
            assert_eq!(out2[i], out3[i]);
        }
    }

    #[test]
    fn segment_cells_are_contiguous() {
        let mut cells = Vec::new();
        for_each_cell_on_segment(10, 10, Point2::new(0.5, 0.5), Point2::new(3.5, 1.5), |x, y| cells.push((x, y)));
        assert_eq!(cells.first(), Some(&(0, 0)));
        assert_eq!(cells.last(), Some(&(3, 1)));
        for w in cells.windows(2) {
            let d = (w[0].0 as isize - w[1].0 as isize).abs() + (w[0].1 as isize - w[1].1 as isize).abs();
            assert_eq!(d, 1, "{cells:?}");
        }
        // A segment ending exactly on a boundary includes the cell of its end point.
        let mut cells = Vec::new();
        for_each_cell_on_segment(10, 10, Point2::new(0.5, 0.5), Point2::new(2.0, 0.5), |x, y| cells.push((x, y)));
        assert_eq!(cells, vec![(0, 0), (1, 0), (2, 0)]);
    }
}
