//! The cells of a Markov grid: a regular spatial grid over a region, times heading bins, with the set of cells that
//! may hold probability.
//!
//! Spatial cells follow [`GridGeometry`] (ROS conventions: the origin is the world pose of the lower-left corner of
//! cell (0, 0)). Heading bin `j` covers `[θ₀ + j·Δθ, θ₀ + (j + 1)·Δθ)` and its centre `θ₀ + (j + ½)·Δθ` (wrapped into
//! (−π, π]) is the heading of every cell in it. A cell `(ix, iy, j)` has the linear index
//! `j · n_xy + iy · width + ix`, with `n_xy = width · height`: heading-major, so the cells of one heading bin form a
//! contiguous slab in which the motion kernel runs along rows.
//!
//! A spatial cell is **free** when it may hold probability: for a region given by an occupancy grid, when the map
//! cell containing its centre is [`Occupancy::Free`](mcl_geometry::Occupancy::Free); for a plain box, always.
//! Non-free cells hold zero and are skipped by every update.

use mcl_geometry::PoseBox;
use mcl_geometry::{GridGeometry, OccupancyGrid, Point2, Pose2, wrap_angle};
use std::f64::consts::{PI, TAU};
use thiserror::Error;

/// The region a grid covers.
#[derive(Clone, Copy, Debug)]
pub enum Region<'a> {
    /// An axis-aligned box over (x, y, θ); every spatial cell is free. The heading range is the box's: the whole
    /// circle when it spans 2π, otherwise an interval of headings (then mass turning out of it is lost).
    Box(PoseBox),
    /// The extent of an occupancy grid (in its frame, with its origin's yaw), restricted to its free cells, over
    /// the whole circle of headings.
    Map(&'a OccupancyGrid),
    /// A box as in [`Region::Box`], restricted to the cells whose centre is free in the occupancy grid.
    BoxInMap(PoseBox, &'a OccupancyGrid),
}

/// Why a grid's cells could not be laid out.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LayoutError {
    /// The region has no extent (or a non-finite bound) along one axis.
    #[error("region field `{field}` spans [{min}, {max}]: it must be finite with max > min")]
    EmptyRegion {
        /// `region.x`, `region.y` or `region.theta`.
        field: &'static str,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// The heading range of a box is wider than the circle.
    #[error("region field `region.theta` spans {span} rad, more than 2π")]
    HeadingRangeTooWide {
        /// The span, radians.
        span: f64,
    },
    /// No spatial cell of the region is free.
    #[error("the region has no free cell at resolution {resolution} m")]
    NoFreeCells {
        /// The grid's resolution, metres.
        resolution: f64,
    },
    /// The grid would need more memory than allowed, or more cells than an index can hold.
    #[error(
        "a grid of {width} × {height} cells × {headings} headings needs about {bytes} bytes, more than \
         `memory_limit_bytes` = {limit} (or too many cells to index)"
    )]
    TooLarge {
        /// Width in cells.
        width: usize,
        /// Height in cells.
        height: usize,
        /// Heading bins.
        headings: usize,
        /// Estimated bytes.
        bytes: u128,
        /// The limit, bytes.
        limit: usize,
    },
}

/// Heading bins: `n` equal bins of width `Δθ` from `θ₀`, periodic when they cover the circle.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadingBins {
    min: f64,
    width: f64,
    periodic: bool,
    centres: Vec<f64>,
}

impl HeadingBins {
    /// `⌈span / max_width⌉` bins over `[min, min + span]`; periodic when `span` is the whole circle.
    fn new(min: f64, span: f64, max_width: f64) -> Self {
        let periodic = span >= TAU - 1e-9;
        let span = if periodic { TAU } else { span };
        let n = ((span / max_width) - 1e-9).ceil().max(1.0) as usize;
        let width = span / n as f64;
        let centres = (0..n).map(|j| wrap_angle(min + (j as f64 + 0.5) * width)).collect();
        Self { min, width, periodic, centres }
    }

    /// Number of bins.
    #[inline]
    pub fn len(&self) -> usize {
        self.centres.len()
    }

    /// Always false: there is at least one bin.
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Width of a bin, radians.
    #[inline]
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Lower edge of bin 0, radians.
    #[inline]
    pub fn min(&self) -> f64 {
        self.min
    }

    /// Whether the bins cover the whole circle (bin offsets then wrap around).
    #[inline]
    pub fn is_periodic(&self) -> bool {
        self.periodic
    }

    /// Centre headings of the bins, radians in (−π, π].
    #[inline]
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }

    /// The bin holding heading `theta`, or `None` outside a non-periodic range.
    pub fn bin_of(&self, theta: f64) -> Option<usize> {
        if !theta.is_finite() {
            return None;
        }
        let offset = (theta - self.min).rem_euclid(TAU);
        let j = (offset / self.width).floor() as usize;
        if self.periodic {
            Some(j % self.len())
        } else if j < self.len() {
            Some(j)
        } else {
            None
        }
    }
}

/// The cells of a Markov grid (module documentation): spatial geometry, heading bins and the free cells, whose
/// centres are also kept as a structure of arrays for batched sensor evaluation.
#[derive(Clone, Debug)]
pub struct CellLayout {
    geometry: GridGeometry,
    headings: HeadingBins,
    free_mask: Vec<bool>,
    free_index: Vec<u32>,
    blocked_index: Vec<u32>,
    free_x: Vec<f64>,
    free_y: Vec<f64>,
}

fn check_axis(field: &'static str, min: f64, max: f64) -> Result<(), LayoutError> {
    if min.is_finite() && max.is_finite() && max > min {
        Ok(())
    } else {
        Err(LayoutError::EmptyRegion { field, min, max })
    }
}

/// Bytes per cell of the belief and its scratch (two `f64`).
pub(crate) const BYTES_PER_CELL: usize = 16;
/// Bytes per spatial cell: the free mask and one index.
pub(crate) const BYTES_PER_SPATIAL_CELL: usize = 5;
/// Bytes per free spatial cell: its centre (two `f64`).
pub(crate) const BYTES_PER_FREE_CELL: usize = 16;

impl CellLayout {
    /// Lays out cells of `resolution` metres and headings bins at most `angular_resolution` radians wide over
    /// `region`; fails when the region is empty, has no free cell, or the grid would need more than `memory_limit`
    /// bytes.
    pub fn new(
        region: Region<'_>,
        resolution: f64,
        angular_resolution: f64,
        memory_limit: usize,
    ) -> Result<Self, LayoutError> {
        let (origin, width_m, height_m, theta_min, theta_span, map) = match region {
            Region::Box(b) | Region::BoxInMap(b, _) => {
                check_axis("region.x", b.min[0], b.max[0])?;
                check_axis("region.y", b.min[1], b.max[1])?;
                check_axis("region.theta", b.min[2], b.max[2])?;
                let span = b.max[2] - b.min[2];
                if span > TAU + 1e-9 {
                    return Err(LayoutError::HeadingRangeTooWide { span });
                }
                let map = if let Region::BoxInMap(_, m) = region { Some(m) } else { None };
                (
                    Pose2 { x: b.min[0], y: b.min[1], theta: 0.0 },
                    b.max[0] - b.min[0],
                    b.max[1] - b.min[1],
                    b.min[2],
                    span,
                    map,
                )
            }
            Region::Map(m) => {
                let g = m.geometry();
                let (w, h) = (g.width() as f64 * g.resolution(), g.height() as f64 * g.resolution());
                (g.origin(), w, h, -PI, TAU, Some(m))
            }
        };
        let width = ((width_m / resolution) - 1e-9).ceil().max(1.0) as usize;
        let height = ((height_m / resolution) - 1e-9).ceil().max(1.0) as usize;
        let headings = HeadingBins::new(theta_min, theta_span, angular_resolution);
        let n_xy = width as u128 * height as u128;
        let bytes = n_xy * headings.len() as u128 * BYTES_PER_CELL as u128
            + n_xy * (BYTES_PER_SPATIAL_CELL + BYTES_PER_FREE_CELL) as u128;
        if bytes > memory_limit as u128 || n_xy >= u32::MAX as u128 {
            return Err(LayoutError::TooLarge { width, height, headings: headings.len(), bytes, limit: memory_limit });
        }
        // The box's bounds and the resolution are finite and positive, so the geometry is valid.
        let geometry = GridGeometry::new(width, height, resolution, origin).map_err(|_| LayoutError::EmptyRegion {
            field: "region.x",
            min: origin.x,
            max: origin.x + width_m,
        })?;
        let mut free_mask = vec![false; width * height];
        let (mut free_index, mut blocked_index, mut free_x, mut free_y) = (vec![], vec![], vec![], vec![]);
        for iy in 0..height {
            for ix in 0..width {
                let c = geometry.cell_center(ix, iy);
                let free = map.is_none_or(|m| m.is_free_at(c));
                let i = geometry.index(ix, iy);
                free_mask[i] = free;
                if free {
                    free_index.push(i as u32);
                    free_x.push(c.x);
                    free_y.push(c.y);
                } else {
                    blocked_index.push(i as u32);
                }
            }
        }
        if free_index.is_empty() {
            return Err(LayoutError::NoFreeCells { resolution });
        }
        Ok(Self { geometry, headings, free_mask, free_index, blocked_index, free_x, free_y })
    }

    /// The spatial grid.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The heading bins.
    #[inline]
    pub fn headings(&self) -> &HeadingBins {
        &self.headings
    }

    /// Number of spatial cells, `width · height`.
    #[inline]
    pub fn n_xy(&self) -> usize {
        self.free_mask.len()
    }

    /// Number of heading bins.
    #[inline]
    pub fn n_theta(&self) -> usize {
        self.headings.len()
    }

    /// Number of cells, `n_xy · n_theta` (the length of the belief array).
    #[inline]
    pub fn n_cells(&self) -> usize {
        self.n_xy() * self.n_theta()
    }

    /// Number of free spatial cells.
    #[inline]
    pub fn n_free_xy(&self) -> usize {
        self.free_index.len()
    }

    /// Number of free cells (free spatial cells × heading bins): the cells that may hold probability.
    #[inline]
    pub fn n_free_cells(&self) -> usize {
        self.n_free_xy() * self.n_theta()
    }

    /// Whether spatial cell `xy` (index `iy · width + ix`) is free.
    #[inline]
    pub fn is_free_xy(&self, xy: usize) -> bool {
        self.free_mask.get(xy).copied().unwrap_or(false)
    }

    /// Spatial indices of the free cells, in storage order.
    #[inline]
    pub fn free_xy(&self) -> &[u32] {
        &self.free_index
    }

    /// Spatial indices of the cells that are not free, in storage order.
    #[inline]
    pub(crate) fn blocked_xy(&self) -> &[u32] {
        &self.blocked_index
    }

    /// World x of the centres of the free cells (same order as [`CellLayout::free_xy`]).
    #[inline]
    pub fn free_centres_x(&self) -> &[f64] {
        &self.free_x
    }

    /// World y of the centres of the free cells.
    #[inline]
    pub fn free_centres_y(&self) -> &[f64] {
        &self.free_y
    }

    /// The pose at the centre of cell `index` (`None` past the end).
    pub fn cell_pose(&self, index: usize) -> Option<Pose2> {
        if index >= self.n_cells() {
            return None;
        }
        let (j, xy) = (index / self.n_xy(), index % self.n_xy());
        let (ix, iy) = self.geometry.cell_of_index(xy);
        let c = self.geometry.cell_center(ix, iy);
        Some(Pose2 { x: c.x, y: c.y, theta: self.headings.centres[j] })
    }

    /// Whether cell `index` is free.
    #[inline]
    pub fn is_free(&self, index: usize) -> bool {
        index < self.n_cells() && self.free_mask[index % self.n_xy()]
    }

    /// The index of the cell containing `pose`, or `None` outside the region.
    pub fn cell_index(&self, pose: &Pose2) -> Option<usize> {
        let (ix, iy) = self.geometry.world_to_cell(Point2::new(pose.x, pose.y))?;
        let j = self.headings.bin_of(pose.theta)?;
        Some(j * self.n_xy() + self.geometry.index(ix, iy))
    }

    /// Heap bytes held by the layout.
    pub fn memory_bytes(&self) -> usize {
        self.free_mask.capacity()
            + 4 * (self.free_index.capacity() + self.blocked_index.capacity())
            + 8 * (self.free_x.capacity() + self.free_y.capacity() + self.headings.centres.capacity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_geometry::Occupancy;

    #[test]
    fn heading_bins_cover_the_circle_and_wrap() {
        let h = HeadingBins::new(-PI, TAU, 5f64.to_radians());
        assert_eq!(h.len(), 72);
        assert!(h.is_periodic());
        assert_eq!(h.bin_of(-PI), Some(0));
        assert_eq!(h.bin_of(PI), Some(0));
        assert_eq!(h.bin_of(PI - 1e-9), Some(71));
        assert!((h.centres()[0] - (-PI + 2.5f64.to_radians())).abs() < 1e-12);
        // 7° does not divide the circle: 52 bins of 6.92°.
        let h7 = HeadingBins::new(-PI, TAU, 7f64.to_radians());
        assert_eq!(h7.len(), 52);
        assert!(h7.width() <= 7f64.to_radians());
        // A partial range is not periodic and has no bin outside it.
        let part = HeadingBins::new(0.0, 1.0, 0.25);
        assert_eq!(part.len(), 4);
        assert!(!part.is_periodic());
        assert_eq!(part.bin_of(0.9), Some(3));
        assert_eq!(part.bin_of(1.1), None);
        assert_eq!(part.bin_of(-0.1), None);
    }

    #[test]
    fn map_cells_are_free_where_their_centre_is() {
        let g = GridGeometry::new(10, 4, 0.1, Pose2::IDENTITY).unwrap();
        let mut map = OccupancyGrid::filled(g, Occupancy::Free);
        for iy in 0..4 {
            for ix in 5..10 {
                map[(ix, iy)] = Occupancy::Occupied;
            }
        }
        let l = CellLayout::new(Region::Map(&map), 0.2, 90f64.to_radians(), usize::MAX).unwrap();
        assert_eq!((l.geometry().width(), l.geometry().height(), l.n_theta()), (5, 2, 4));
        // Centres at x = 0.1, 0.3, 0.5 (cell 5 of the map: occupied), 0.7, 0.9.
        assert_eq!(l.n_free_xy(), 4);
        assert!(l.is_free_xy(1) && !l.is_free_xy(2));
        let p = l.cell_pose(l.cell_index(&Pose2::new(0.25, 0.35, 0.1)).unwrap()).unwrap();
        assert!((p.x - 0.3).abs() < 1e-12 && (p.y - 0.3).abs() < 1e-12 && (p.theta - PI / 4.0).abs() < 1e-12);
    }

    #[test]
    fn empty_regions_and_oversized_grids_are_errors() {
        let bad = PoseBox { min: [0.0, 0.0, -PI], max: [0.0, 1.0, PI] };
        let e = CellLayout::new(Region::Box(bad), 0.1, 0.1, usize::MAX).unwrap_err();
        assert!(matches!(e, LayoutError::EmptyRegion { field: "region.x", .. }), "{e}");
        let bad_t = PoseBox { min: [0.0, 0.0, 1.0], max: [1.0, 1.0, 1.0] };
        let e = CellLayout::new(Region::Box(bad_t), 0.1, 0.1, usize::MAX).unwrap_err();
        assert!(matches!(e, LayoutError::EmptyRegion { field: "region.theta", .. }), "{e}");
        let big = PoseBox::planar(0.0, 100.0, 0.0, 100.0);
        let e = CellLayout::new(Region::Box(big), 0.01, 1f64.to_radians(), 1 << 30).unwrap_err();
        assert!(e.to_string().contains("memory_limit_bytes"), "{e}");
        let g = GridGeometry::new(4, 4, 0.1, Pose2::IDENTITY).unwrap();
        let walls = OccupancyGrid::filled(g, Occupancy::Occupied);
        let e = CellLayout::new(Region::Map(&walls), 0.1, 0.5, usize::MAX).unwrap_err();
        assert!(matches!(e, LayoutError::NoFreeCells { .. }));
    }
}
