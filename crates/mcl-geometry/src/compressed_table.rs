//! Compressed directional range tables: the expected ranges of [`crate::RangeTable`] for every heading bin, stored
//! as the obstacles met along parallel lanes instead of one range per free cell, so that the beam model's look-ups
//! stay table look-ups on maps where the full table would not fit in memory.
//!
//! The idea is the compressed directional distance transform of Walsh and Karaman (CDDT, "CDDT: Fast Approximate
//! 2D Ray Casting for Accelerated Localization", ICRA 2018). For one heading, cut the grid into lanes one cell wide
//! parallel to that heading. The range from a point in a lane depends only on where, along the lane, the blocking
//! cells are: so for each lane the table stores the sorted intervals (in the lane's along-coordinate) where its
//! centre line crosses blocking cells, merged where they touch. A query projects the point onto its lane's centre
//! line, finds the next interval ahead by binary search and returns the distance to it. A heading and its opposite
//! share the lanes (the interval ahead of the point, or behind it), so an even number of bins stores half as many
//! lane sets.
//!
//! What is stored grows with the number of times the lanes cross a wall, not with the free area: on a building map
//! most of the full table's rows repeat the same few walls.
//!
//! **What a look-up returns.** For a point `p` and heading `θ`, with `θ_b` the centre of the bin nearest `θ` and
//! `p′` the foot of `p` on its lane's centre line (at most half a cell from `p`, across the heading), the range is
//! the exact cast from `p′` along `θ_b` ([`crate::BlockMask::cast_grid`] under the table's ray-cast configuration)
//! up to the along-lane quantisation, capped at `max_range`. The quantum is the map's diagonal over 65 534 codes,
//! at least 1/64 of a cell (0.03 cells on a map 2000 cells across); a look-up is within a quantum of the exact
//! cast from `p′`, or, where `p′` lies within half a quantum of a wall's face, from the point on its other side. Like the full table, a point whose cell is not free (or outside
//! the map) sees range 0 in every direction. Unlike the full table the point is not snapped to its cell's centre
//! along the heading, so casts from within one cell differ as they should.
//!
//! **Pruning.** Blocking cells whose eight neighbours all block can never be where a ray from the free space first
//! enters an obstacle; they are left out, and a gap between two intervals whose middle lies in a blocking cell is
//! closed, so a thick wall or the unknown outside of a building costs one interval per lane, not one per cell.
//! No point of a free cell projects into such a gap (it is more than half a cell from every free cell), so pruning
//! changes no look-up.
//!
//! Built in parallel over the lane sets; every lane set depends only on the map, so the table is identical for any
//! number of threads.

use crate::fingerprint::Fnv1a64;
use crate::grid::{GridGeometry, Occupancy, OccupancyGrid};
use crate::pose::Point2;
use crate::range_table::{RangeTableConfig, RangeTableError, bin_center, check_build, nearest_bin};
use crate::raycast::BlockMask;
use rayon::prelude::*;
use std::f64::consts::TAU;

/// Largest along-lane code.
const CODE_MAX: f64 = u16::MAX as f64;
/// The finest along-lane quantum, in cells.
const FINEST_QUANTUM: f64 = 1.0 / 64.0;

/// One family of parallel lanes: unit direction `d` in the grid frame, lanes one cell wide across it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LaneSet {
    /// The direction, grid frame.
    dx: f64,
    dy: f64,
    /// The smallest cross-coordinate `p · n` (with `n = (−d_y, d_x)`) over the grid: lane `k` covers
    /// `[s_min + k, s_min + k + 1)`, its centre line at `s_min + k + ½`.
    s_min: f64,
    /// The smallest along-coordinate `p · d` over the grid: code `c` stands for `a_min + c · quantum`.
    a_min: f64,
    /// Number of lanes.
    n_lanes: u32,
    /// Index of the set's first lane in `lane_start`.
    first_lane: u32,
    /// For a bin: whether it looks against the set's direction (the bin half a turn from the set's own).
    reversed: bool,
}

/// A compressed directional range table (module documentation).
///
/// Invariant: `lane_start` holds, set after set, `n_lanes + 1` non-decreasing interval offsets per set; the lane
/// of intervals `lo..hi` keeps their start codes at `codes[2·lo..lo + hi]` and their end codes right after, at
/// `codes[lo + hi..2·hi]` (one lane's data in adjacent cache lines); within a lane the intervals are sorted,
/// `start ≤ end` and each starts after the previous one ends.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedRangeTable {
    geometry: GridGeometry,
    config: RangeTableConfig,
    map_fingerprint: u64,
    /// One bit per cell (storage order): whether the cell is free.
    free: Vec<u64>,
    bins_per_radian: f64,
    /// For every bin, a copy of its lane set with `reversed` set for the bins that look against the set's
    /// direction: one load per look-up.
    bins: Vec<LaneSet>,
    lane_start: Vec<u32>,
    codes: Vec<u16>,
    /// Along-lane quantum in cells, and its inverse.
    quantum: f64,
    inv_quantum: f64,
    /// Metres per along-lane code (`quantum · resolution`).
    metres_per_code: f64,
}

impl CompressedRangeTable {
    /// Builds the table for `grid`: `cfg.angle_bins` headings (bin `b` centred on the world heading
    /// `b · 2π / angle_bins`, as [`crate::RangeTable`]), the rays stopped as `cfg.raycast` says, ranges capped at
    /// `cfg.max_range`.
    ///
    /// Errors: zero bins, a maximum range that is not positive and finite, a map without free cells, or a map so
    /// large (more than 65 535 cells across its diagonal) that a lane's coordinates would need a quantum above one
    /// cell, or whose intervals would not fit in memory ([`RangeTableError::TooLarge`]).
    pub fn build(grid: &OccupancyGrid, cfg: &RangeTableConfig) -> Result<Self, RangeTableError> {
        check_build(grid, cfg)?;
        let bins = cfg.angle_bins;
        let geometry = *grid.geometry();
        let (w, h) = (geometry.width(), geometry.height());
        let too_large = || RangeTableError::TooLarge {
            free_cells: grid.free_count(),
            angle_bins: bins,
            bytes: grid.free_count().saturating_mul(bins).saturating_mul(2),
        };
        let diagonal = (w as f64).hypot(h as f64);
        let quantum = (diagonal / (CODE_MAX - 1.0)).max(FINEST_QUANTUM);
        if quantum > 1.0 {
            return Err(too_large());
        }
        let bins_per_radian = bins as f64 / TAU;

        // Lane sets: bin b and the bin half a turn away share one (an even number of bins), otherwise every bin
        // has its own. The set's direction is the first bin's, exactly as the full table computes it.
        let mut bin_set = vec![0u32; bins];
        let mut bin_reversed = vec![false; bins];
        let mut set_bins = Vec::new();
        for b in 0..bins {
            if bins.is_multiple_of(2) && b >= bins / 2 {
                bin_set[b] = bin_set[b - bins / 2];
                bin_reversed[b] = true;
            } else {
                bin_set[b] = set_bins.len() as u32;
                set_bins.push(b);
            }
        }

        let mask = BlockMask::new(grid, &cfg.raycast);
        let boundary = boundary_cells(&mask);
        let corners = [(0.0, 0.0), (w as f64, 0.0), (0.0, h as f64), (w as f64, h as f64)];
        let lanes_of: Vec<(LaneSet, Vec<u32>, Vec<u16>)> = set_bins
            .par_iter()
            .map(|&b| {
                let (dy, dx) = geometry.world_to_grid_angle(bin_center(b, bins_per_radian)).sin_cos();
                let (mut s_min, mut s_max, mut a_min) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
                for (x, y) in corners {
                    let s = y * dx - x * dy;
                    s_min = s_min.min(s);
                    s_max = s_max.max(s);
                    a_min = a_min.min(x * dx + y * dy);
                }
                let n_lanes = ((s_max - s_min).ceil() as u32).max(1);
                let set = LaneSet { dx, dy, s_min, a_min, n_lanes, first_lane: 0, reversed: false };
                let (offsets, codes) = build_lanes(&set, &boundary, &mask, cfg.raycast.outside_blocks, quantum);
                (set, offsets, codes)
            })
            .collect();

        let n_intervals: usize = lanes_of.iter().map(|l| l.2.len() / 2).sum();
        let n_offsets: usize = lanes_of.iter().map(|l| l.1.len()).sum();
        if n_intervals > u32::MAX as usize || n_offsets > u32::MAX as usize {
            return Err(too_large());
        }
        let mut sets = Vec::with_capacity(lanes_of.len());
        let mut lane_start = Vec::new();
        let mut codes = Vec::new();
        lane_start.try_reserve_exact(n_offsets).map_err(|_| too_large())?;
        codes.try_reserve_exact(2 * n_intervals).map_err(|_| too_large())?;
        for (mut set, offsets, c) in lanes_of {
            set.first_lane = lane_start.len() as u32;
            let base = (codes.len() / 2) as u32;
            lane_start.extend(offsets.iter().map(|o| o + base));
            codes.extend_from_slice(&c);
            sets.push(set);
        }
        let bins = bin_set
            .iter()
            .zip(&bin_reversed)
            .map(|(&set, &reversed)| LaneSet { reversed, ..sets[set as usize] })
            .collect();

        let mut free = vec![0u64; geometry.len().div_ceil(64)];
        for (i, c) in grid.data().iter().enumerate() {
            if *c == Occupancy::Free {
                free[i >> 6] |= 1 << (i & 63);
            }
        }
        Ok(Self {
            geometry,
            config: *cfg,
            map_fingerprint: grid.fingerprint(),
            free,
            bins_per_radian,
            bins,
            lane_start,
            codes,
            quantum,
            inv_quantum: 1.0 / quantum,
            metres_per_code: quantum * geometry.resolution(),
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

    /// Whether the table was built from `grid` (same fingerprint).
    pub fn is_for_map(&self, grid: &OccupancyGrid) -> bool {
        self.map_fingerprint == grid.fingerprint()
    }

    /// Number of heading bins.
    #[inline]
    pub fn angle_bins(&self) -> usize {
        self.config.angle_bins
    }

    /// The along-lane quantum in cells: a look-up is within one quantum of the exact cast from the lane's centre
    /// line (module documentation).
    #[inline]
    pub fn quantum_cells(&self) -> f64 {
        self.quantum
    }

    /// Number of stored intervals (over all lanes of all lane sets).
    pub fn n_intervals(&self) -> usize {
        self.codes.len() / 2
    }

    /// The bin nearest to a world heading, as [`crate::RangeTable::bin_of`] (a non-finite heading maps to bin 0).
    #[inline]
    pub fn bin_of(&self, angle: f64) -> usize {
        nearest_bin(angle, self.bins_per_radian, self.config.angle_bins)
    }

    /// The world heading of the centre of bin `bin`.
    #[inline]
    pub fn bin_center(&self, bin: usize) -> f64 {
        bin_center(bin, self.bins_per_radian)
    }

    /// Whether the cell containing the world point `origin` is free (a look-up from anywhere else is 0).
    #[inline]
    pub fn is_free_at(&self, origin: Point2) -> bool {
        self.free_grid_point(origin).is_some()
    }

    /// The world point `origin` in grid coordinates (cells), for [`CompressedRangeTable::range_grid`], when its
    /// cell is free; `None` otherwise (where every look-up is 0).
    #[inline]
    pub fn free_grid_point(&self, origin: Point2) -> Option<Point2> {
        let g = self.geometry.world_to_grid(origin);
        let (ix, iy) = self.geometry.grid_to_cell(g)?;
        self.is_free_cell(self.geometry.index(ix, iy)).then_some(g)
    }

    #[inline]
    fn is_free_cell(&self, i: usize) -> bool {
        self.free.get(i >> 6).is_some_and(|w| (w >> (i & 63)) & 1 == 1)
    }

    /// The range in metres from the world point `origin` along the bin nearest to the world heading `angle` (module
    /// documentation); 0 when the cell of `origin` is not free or `origin` is outside the map.
    #[inline]
    pub fn range(&self, origin: Point2, angle: f64) -> f64 {
        self.free_grid_point(origin).map_or(0.0, |g| self.range_grid(g, self.bin_of(angle)))
    }

    /// The range in metres from the point `g` in grid coordinates (cells) along bin `bin`, without the free-cell
    /// check of [`CompressedRangeTable::range`]: the hot-loop form, for a caller that checked the cell once per pose.
    /// A bin out of range reads as the maximum range.
    #[inline(always)]
    pub fn range_grid(&self, g: Point2, bin: usize) -> f64 {
        self.finish(self.locate(g, bin))
    }

    /// [`CompressedRangeTable::range_grid`] from one point along several bins, `out[i]` along `bins[i]`: the lane
    /// offsets of a batch of bins are read before any of their lanes is searched, so that the cache misses of the
    /// look-ups overlap instead of following one another. The values are those of `range_grid`, bin by bin.
    ///
    /// # Panics
    /// If `bins` and `out` differ in length (a caller bug).
    #[inline]
    pub fn ranges_grid(&self, g: Point2, bins: &[usize], out: &mut [f64]) {
        assert_eq!(bins.len(), out.len(), "ranges_grid: bins and out differ in length");
        const BATCH: usize = 16;
        let mut found = [Lookup::MaxRange; BATCH];
        for (bins, out) in bins.chunks(BATCH).zip(out.chunks_mut(BATCH)) {
            for (f, &bin) in found.iter_mut().zip(bins) {
                *f = self.locate(g, bin);
            }
            for (o, &f) in out.iter_mut().zip(&found) {
                *o = self.finish(f);
            }
        }
    }

    /// The first half of a look-up: the point's lane for the bin (its interval offsets) and its along-lane
    /// position.
    #[inline(always)]
    fn locate(&self, g: Point2, bin: usize) -> Lookup {
        let Some(set) = self.bins.get(bin) else { return Lookup::MaxRange };
        let s = g.y * set.dx - g.x * set.dy - set.s_min;
        // Points of the grid have 0 ≤ s < n_lanes; truncation is the floor there, and the clamp keeps points on
        // the last edge in the last lane.
        let lane = if s > 0.0 { (s as u32).min(set.n_lanes - 1) } else { 0 };
        let k = (set.first_lane + lane) as usize;
        let (Some(&lo), Some(&hi)) = (self.lane_start.get(k), self.lane_start.get(k + 1)) else {
            return Lookup::MaxRange;
        };
        let a = ((g.x * set.dx + g.y * set.dy - set.a_min) * self.inv_quantum).clamp(0.0, CODE_MAX);
        Lookup::Lane { lo, hi, a, reversed: set.reversed }
    }

    /// The second half of a look-up: the search of the lane and the range in metres.
    #[inline(always)]
    fn finish(&self, found: Lookup) -> f64 {
        let max_range = self.config.max_range;
        let Lookup::Lane { lo, hi, a, reversed } = found else { return max_range };
        let (lo, hi) = (lo as usize, hi as usize);
        let Some(lane) = self.codes.get(2 * lo..2 * hi) else { return max_range };
        let (starts, ends) = lane.split_at(hi - lo);
        // ⌊a⌋ (truncation, a ≥ 0).
        let t = a as u16;
        let codes = if !reversed {
            // The first interval that ends beyond a: end > a ⟺ end > ⌊a⌋ for integer ends.
            match starts.get(count_at_most(ends, t)) {
                Some(&st) => (f64::from(st) - a).max(0.0),
                None => return max_range,
            }
        } else {
            // The last interval that starts before a: start < a ⟺ start ≤ ⌈a⌉ − 1 for integer starts.
            let n = if f64::from(t) < a { count_at_most(starts, t) } else { count_below(starts, t) };
            match n.checked_sub(1).and_then(|j| ends.get(j)) {
                Some(&e) => (a - f64::from(e)).max(0.0),
                None => return max_range,
            }
        };
        (codes * self.metres_per_code).min(max_range)
    }

    /// The foot of the grid point `g` on the centre line of its lane for bin `bin`: the point whose exact cast a
    /// look-up from `g` reproduces (module documentation). For tests and diagnostics.
    pub fn lane_foot(&self, g: Point2, bin: usize) -> Point2 {
        let Some(set) = self.bins.get(bin) else { return g };
        let s = g.y * set.dx - g.x * set.dy - set.s_min;
        let lane = if s > 0.0 { (s as u32).min(set.n_lanes - 1) } else { 0 };
        let shift = f64::from(lane) + 0.5 - s;
        // n = (−d_y, d_x).
        Point2::new(g.x - shift * set.dy, g.y + shift * set.dx)
    }

    /// Memory held by the table in bytes: 4 bytes per interval, 4 per lane, a bit per cell, the per-bin and
    /// per-lane-set entries and the struct itself.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self.codes.capacity() * 2
            + self.lane_start.capacity() * 4
            + self.free.capacity() * 8
            + self.bins.capacity() * std::mem::size_of::<LaneSet>()
    }

    /// A hash of the stored intervals and lanes, for checking that two builds agree.
    pub fn content_hash(&self) -> u64 {
        let mut h = Fnv1a64::new();
        for v in &self.lane_start {
            h.write(&v.to_le_bytes());
        }
        for c in &self.codes {
            h.write(&c.to_le_bytes());
        }
        h.finish()
    }
}

/// A look-up between its two halves: the lane's interval offsets and the along-lane position, or the maximum range
/// (a bin or lane outside the table).
#[derive(Clone, Copy, Debug)]
enum Lookup {
    MaxRange,
    Lane { lo: u32, hi: u32, a: f64, reversed: bool },
}

/// How many of the sorted `codes` are at most `t`.
#[inline(always)]
fn count_at_most(codes: &[u16], t: u16) -> usize {
    count_sorted(codes, |c| c <= t)
}

/// How many of the sorted `codes` are below `t`.
#[inline(always)]
fn count_below(codes: &[u16], t: u16) -> usize {
    count_sorted(codes, |c| c < t)
}

/// The length of the prefix of the sorted `codes` where `pred` holds: the standard library's binary search, which
/// measured faster than a branch-free count over the lane or a halving search ending in a short count.
#[inline(always)]
fn count_sorted(codes: &[u16], pred: impl Fn(u16) -> bool) -> usize {
    codes.partition_point(|&c| pred(c))
}

/// The blocking cells of the grid with at least one of their eight neighbours not blocking (the outside of the
/// grid counts as blocking here: no ray starts there), in storage order.
fn boundary_cells(mask: &BlockMask) -> Vec<(u32, u32)> {
    let g = mask.geometry();
    let (w, h) = (g.width() as isize, g.height() as isize);
    let blocks = |x: isize, y: isize| x < 0 || y < 0 || x >= w || y >= h || mask.is_blocking(x, y);
    let mut out = Vec::new();
    for iy in 0..h {
        for ix in 0..w {
            if !mask.is_blocking(ix, iy) {
                continue;
            }
            let open = (-1..=1).any(|oy| (-1..=1).any(|ox| (ox, oy) != (0, 0) && !blocks(ix + ox, iy + oy)));
            if open {
                out.push((ix as u32, iy as u32));
            }
        }
    }
    out
}

/// The lanes of one set: per lane the offset of its first interval (and one past the last lane), and the codes of
/// each lane in turn, its start codes followed by its end codes.
fn build_lanes(
    set: &LaneSet,
    boundary: &[(u32, u32)],
    mask: &BlockMask,
    outside_blocks: bool,
    quantum: f64,
) -> (Vec<u32>, Vec<u16>) {
    let (dx, dy) = (set.dx, set.dy);
    let (nx, ny) = (-dy, dx);
    let (w, h) = (mask.geometry().width() as f64, mask.geometry().height() as f64);
    // The cross-coordinate extent of a unit square relative to its lower-left corner's.
    let (lo_off, hi_off) = (nx.min(0.0) + ny.min(0.0), nx.max(0.0) + ny.max(0.0));
    let n_lanes = set.n_lanes as usize;
    // (lane, along-entry, along-exit) of every boundary cell a lane's centre line crosses.
    let mut hits: Vec<(u32, f64, f64)> = Vec::with_capacity(boundary.len() * 2);
    for &(ix, iy) in boundary {
        let (x0, y0) = (f64::from(ix), f64::from(iy));
        let s0 = x0 * nx + y0 * ny - set.s_min;
        // Centre lines s = k + ½ strictly inside (s0 + lo_off, s0 + hi_off).
        let k_first = (s0 + lo_off - 0.5).floor() as i64 + 1;
        let k_last = (s0 + hi_off - 0.5).ceil() as i64 - 1;
        for k in k_first.max(0)..=k_last.min(n_lanes as i64 - 1) {
            if let Some((a0, a1)) = centre_line_through_box(set, k as f64 + 0.5, x0, y0, x0 + 1.0, y0 + 1.0) {
                hits.push((k as u32, a0, a1));
            }
        }
    }
    hits.sort_unstable_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));

    let code = |a: f64| ((a - set.a_min) / quantum).round().clamp(0.0, CODE_MAX) as u16;
    // Whether the centre line of lane k, at along-coordinate a, lies in a blocking cell.
    let blocking_at = |k: u32, a: f64| {
        let c = set.s_min + f64::from(k) + 0.5;
        let (x, y) = (c * nx + a * dx, c * ny + a * dy);
        x >= 0.0 && y >= 0.0 && x < w && y < h && mask.is_blocking(x as isize, y as isize)
    };
    let mut offsets = Vec::with_capacity(n_lanes + 1);
    let mut codes = Vec::new();
    let mut starts = Vec::new();
    let mut ends = Vec::new();
    let mut next = 0;
    for k in 0..set.n_lanes {
        offsets.push((codes.len() / 2) as u32);
        let mut lane: Vec<(f64, f64)> = Vec::new();
        if outside_blocks && let Some((a0, a1)) = centre_line_through_box(set, f64::from(k) + 0.5, 0.0, 0.0, w, h) {
            lane.push((f64::NEG_INFINITY, a0));
            lane.push((a1, f64::INFINITY));
        }
        while next < hits.len() && hits[next].0 == k {
            lane.push((hits[next].1, hits[next].2));
            next += 1;
        }
        if outside_blocks {
            lane.sort_unstable_by(|p, q| p.0.total_cmp(&q.0));
        }
        // Merge intervals that touch or overlap, and close gaps through pruned (interior) blocking cells.
        let mut merged: Vec<(f64, f64)> = Vec::with_capacity(lane.len());
        for (a0, a1) in lane {
            if let Some(last) = merged.last_mut()
                && (a0 <= last.1 || blocking_at(k, 0.5 * (last.1 + a0)))
            {
                last.1 = last.1.max(a1);
                continue;
            }
            merged.push((a0, a1));
        }
        starts.clear();
        ends.clear();
        for (a0, a1) in merged {
            let (c0, c1) = (code(a0), code(a1));
            // Intervals whose codes touch merge as well (the gap is below the quantum).
            match ends.last_mut() {
                Some(e) if c0 <= *e => *e = (*e).max(c1),
                _ => {
                    starts.push(c0);
                    ends.push(c1);
                }
            }
        }
        codes.extend_from_slice(&starts);
        codes.extend_from_slice(&ends);
    }
    offsets.push((codes.len() / 2) as u32);
    (offsets, codes)
}

/// The along-coordinates `(entry, exit)` where the centre line at cross-coordinate `c` (relative to the set's
/// `s_min`) crosses the box `[x0, x1] × [y0, y1]` (grid frame), or `None` if it misses it or only touches it.
fn centre_line_through_box(set: &LaneSet, c: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<(f64, f64)> {
    let c = c + set.s_min;
    let (dx, dy) = (set.dx, set.dy);
    // Points of the line: (c · n_x + a · d_x, c · n_y + a · d_y) with n = (−d_y, d_x).
    let (px, py) = (-c * dy, c * dx);
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for (p, d, b0, b1) in [(px, dx, x0, x1), (py, dy, y0, y1)] {
        if d.abs() < 1e-12 {
            if p <= b0 || p >= b1 {
                return None;
            }
        } else {
            let (t0, t1) = ((b0 - p) / d, (b1 - p) / d);
            lo = lo.max(t0.min(t1));
            hi = hi.min(t0.max(t1));
        }
    }
    (hi - lo > 1e-9).then_some((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose2;
    use crate::range_table::RangeTable;
    use crate::raycast::RayCastConfig;

    fn box_map() -> OccupancyGrid {
        let geo = GridGeometry::new(40, 24, 0.1, Pose2::new(-1.0, 0.5, 0.3)).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        for ix in 0..40 {
            g[(ix, 0)] = Occupancy::Occupied;
            g[(ix, 23)] = Occupancy::Occupied;
        }
        for iy in 0..24 {
            g[(0, iy)] = Occupancy::Occupied;
            g[(39, iy)] = Occupancy::Occupied;
        }
        // A thick block, a diagonal wall one cell wide and an unknown cell.
        for ix in 10..16 {
            for iy in 5..11 {
                g[(ix, iy)] = Occupancy::Occupied;
            }
        }
        for i in 0..8 {
            g[(22 + i, 4 + i)] = Occupancy::Occupied;
        }
        g[(5, 18)] = Occupancy::Unknown;
        g
    }

    #[test]
    fn bad_config_is_an_error() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 0, ..Default::default() };
        assert_eq!(CompressedRangeTable::build(&g, &cfg), Err(RangeTableError::BadAngleBins(0)));
        for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let cfg = RangeTableConfig { max_range: r, ..Default::default() };
            assert!(matches!(CompressedRangeTable::build(&g, &cfg), Err(RangeTableError::BadMaxRange(_))));
        }
        let full = OccupancyGrid::filled(*g.geometry(), Occupancy::Occupied);
        assert_eq!(CompressedRangeTable::build(&full, &RangeTableConfig::default()), Err(RangeTableError::NoFreeCells));
    }

    #[test]
    fn batched_look_ups_equal_single_ones() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 90, max_range: 3.0, ..Default::default() };
        let t = CompressedRangeTable::build(&g, &cfg).unwrap();
        let mut walls = 0;
        // Every bin, bins outside the table, and batches of no multiple of the batch size, from points inside and
        // outside the grid.
        let bins: Vec<usize> = (0..90).chain([90, 1000, usize::MAX]).chain((0..90).rev()).collect();
        for i in 0..200u64 {
            let u = (i as f64 * 0.618_033_988_749_895).fract() * 1.2 - 0.1;
            let v = (i as f64 * 0.754_877_666_246_693).fract() * 1.2 - 0.1;
            let p = Point2::new(u * 40.0, v * 24.0);
            for len in [0, 1, 15, 16, 17, 63, bins.len()] {
                let mut out = vec![f64::NAN; len];
                t.ranges_grid(p, &bins[..len], &mut out);
                for (&b, &r) in bins[..len].iter().zip(&out) {
                    assert_eq!(r.to_bits(), t.range_grid(p, b).to_bits(), "bin {b} from {p:?}");
                    walls += usize::from(r > 0.0 && r < 3.0);
                }
            }
        }
        // Most of these look-ups meet a wall (neither zero nor the maximum range).
        assert!(walls > 30_000, "{walls}");
    }

    /// Every look-up is the exact cast from the point's foot on its lane's centre line (or from a point within half
    /// a quantum of it along the heading), up to a quantum, for odd and even bin counts and every ray-cast
    /// configuration; points not in free cells give 0.
    #[test]
    fn look_ups_are_exact_casts_from_the_lane_foot() {
        let g = box_map();
        for (bins, unknown_blocks, outside_blocks) in
            [(360, true, false), (7, true, false), (90, false, false), (64, true, true)]
        {
            let raycast = RayCastConfig { unknown_blocks, outside_blocks };
            let cfg = RangeTableConfig { angle_bins: bins, max_range: 3.0, raycast };
            let t = CompressedRangeTable::build(&g, &cfg).unwrap();
            let mask = g.block_mask(&raycast);
            let geo = g.geometry();
            let tol = 1.01 * t.quantum_cells() * geo.resolution() + 1e-9;
            let mut checked = 0;
            for i in 0..4000u64 {
                // A deterministic spread of points and headings.
                let u = (i as f64 * 0.618_033_988_749_895).fract();
                let v = (i as f64 * 0.754_877_666_246_693).fract();
                let p = geo.grid_to_world(Point2::new(u * 40.0, v * 24.0));
                let heading = (i as f64 * 0.569_840_290_998).fract() * TAU - std::f64::consts::PI;
                let r = t.range(p, heading);
                if !g.is_free_at(p) {
                    assert_eq!(r, 0.0);
                    continue;
                }
                let b = t.bin_of(heading);
                let foot = t.lane_foot(geo.world_to_grid(p), b);
                let (s, c) = geo.world_to_grid_angle(t.bin_center(b)).sin_cos();
                // A foot within half a quantum of a wall's face may be coded on either side of it.
                let nudge = 0.51 * t.quantum_cells();
                let exact = [0.0, -nudge, nudge]
                    .map(|e| mask.cast_grid(Point2::new(foot.x + e * c, foot.y + e * s), Point2::new(c, s), 3.0));
                assert!(
                    exact.iter().any(|x| (r - x).abs() <= tol),
                    "bins {bins}: {r} against {exact:?} from {p:?} at {heading}"
                );
                checked += 1;
            }
            assert!(checked > 2000, "{checked}");
        }
    }

    /// At cell centres along bin centres (where the full table is the exact cast), most look-ups are within a
    /// cell of the full table's: off-axis lanes pass up to half a cell beside a cell's centre, so rays that graze a
    /// wall or pass a corner can differ by more (the oracle for every look-up is the test above).
    #[test]
    fn mostly_agrees_with_the_full_table_within_a_cell() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 72, max_range: 5.0, raycast: RayCastConfig::default() };
        let full = RangeTable::build(&g, &cfg).unwrap();
        let t = CompressedRangeTable::build(&g, &cfg).unwrap();
        let (mut n, mut within) = (0, 0);
        for i in g.free_cell_indices() {
            let (ix, iy) = g.geometry().cell_of_index(i as usize);
            let c = g.geometry().cell_center(ix, iy);
            for b in 0..72 {
                let h = full.bin_center(b);
                n += 1;
                if (t.range(c, h) - full.range(c, h)).abs() <= g.resolution() + 1e-9 {
                    within += 1;
                }
            }
        }
        // Measured: 93.2% on this small map of a diagonal wall and a block's corners.
        assert!(within as f64 > 0.9 * n as f64, "{within} of {n}");
    }

    #[test]
    fn pruning_keeps_one_interval_per_lane_through_a_thick_block() {
        // A 40 × 40 map, free but for a 20 × 20 occupied square in the middle.
        let geo = GridGeometry::new(40, 40, 0.05, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        for ix in 10..30 {
            for iy in 10..30 {
                g[(ix, iy)] = Occupancy::Occupied;
            }
        }
        let cfg = RangeTableConfig { angle_bins: 4, max_range: 10.0, raycast: RayCastConfig::default() };
        let t = CompressedRangeTable::build(&g, &cfg).unwrap();
        // Two lane sets (0° and 90°) of 40 lanes; 20 of each cross the square, once.
        assert_eq!(t.n_intervals(), 40);
        // 7.5 cells to the square's near side, 5.5 cells back to its far side, nothing ahead above it.
        let from = geo.cell_center(2, 15);
        assert!((t.range(from, 0.0) - 0.375).abs() < 1e-3, "{}", t.range(from, 0.0));
        let beyond = geo.cell_center(35, 15);
        assert!((t.range(beyond, std::f64::consts::PI) - 0.275).abs() < 1e-3);
        assert_eq!(t.range(geo.cell_center(35, 35), 0.0), 10.0);
        // Inside the square: 0.
        assert_eq!(t.range(geo.cell_center(20, 20), 0.0), 0.0);
    }

    #[test]
    fn build_is_identical_for_any_number_of_threads() {
        let g = box_map();
        let cfg = RangeTableConfig { angle_bins: 90, max_range: 3.0, raycast: RayCastConfig::default() };
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| CompressedRangeTable::build(&g, &cfg).unwrap())
        };
        let (one, two) = (build(1), build(2));
        assert_eq!(one.content_hash(), two.content_hash());
        assert_eq!(one, two);
    }
}
