//! Regular grids over the plane: their geometry (resolution, origin with yaw, world ↔ cell conversion), a generic
//! grid of values, and the occupancy grid built on it.
//!
//! Conventions follow ROS map_server: `origin` is the pose of the lower-left corner of cell `(0, 0)` in the world
//! frame; cell `(ix, iy)` covers `[ix, ix + 1) × [iy, iy + 1)` in grid units (one unit is `resolution` metres); `ix`
//! grows along the grid's x axis (image columns, left to right) and `iy` along its y axis (image rows, bottom to top).
//! Cells are stored row by row from the bottom: index `iy * width + ix`.

use crate::pose::{Point2, Pose2};
use thiserror::Error;

/// Why a grid could not be made.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GridError {
    /// Width or height was zero.
    #[error("grid has no cells ({width} × {height})")]
    Empty {
        /// Requested width in cells.
        width: usize,
        /// Requested height in cells.
        height: usize,
    },
    /// The resolution was not a finite number of at least [`MIN_RESOLUTION`].
    #[error("resolution must be a finite number of metres per cell of at least {MIN_RESOLUTION:e}, got {0:e}")]
    BadResolution(f64),
    /// The origin had a non-finite component.
    #[error("origin must be finite, got {0:?}")]
    BadOrigin(Pose2),
    /// The grid is wider or taller than twice [`MAX_COORDINATE`].
    #[error("{width} × {height} cells of {resolution:e} m span {span:.3e} m, more than the {:e} m a map may span", 2.0 * MAX_COORDINATE)]
    TooWide {
        /// Width in cells.
        width: usize,
        /// Height in cells.
        height: usize,
        /// Metres per cell.
        resolution: f64,
        /// The larger side, metres.
        span: f64,
    },
    /// A corner of the grid lies farther than [`MAX_COORDINATE`] from the world's origin along x or y.
    #[error(
        "the grid's corner ({x:.6e}, {y:.6e}) m lies beyond ±{MAX_COORDINATE:e} m (origin, resolution and size \
         together place the map outside the coordinates a map may use)"
    )]
    TooFar {
        /// World x of the corner, metres.
        x: f64,
        /// World y of the corner, metres.
        y: f64,
    },
    /// The number of values did not match width × height.
    #[error("grid of {width} × {height} cells needs {expected} values, got {got}")]
    WrongLength {
        /// Width in cells.
        width: usize,
        /// Height in cells.
        height: usize,
        /// width × height.
        expected: usize,
        /// Number of values supplied.
        got: usize,
    },
}

/// The finest resolution a grid may have, in metres per cell (0.1 mm).
///
/// The sensor models compute beam end points in single-precision cell coordinates: at 0.1 mm a 100 m beam spans
/// 10⁶ cells, where `f32` still resolves 0.06 cell; finer cells would make end points land in the wrong cell. The
/// finest occupancy maps in use are 1–2 cm, a hundred times coarser.
pub const MIN_RESOLUTION: f64 = 1e-4;

/// The largest absolute world coordinate, in metres, of any corner of a grid (10⁸ m).
///
/// This covers maps placed in UTM coordinates (northings up to 10⁷ m) with a margin of ten; at 10⁸ m an `f64`
/// still resolves 15 nm. Beyond it, sums of coordinates and ranges lose precision and, near `f64::MAX`, overflow.
pub const MAX_COORDINATE: f64 = 1e8;

/// The geometry of a grid: size, resolution and where it lies in the world.
///
/// Serialised as its four defining fields (`width`, `height`, `resolution`, `origin`); deserialising validates them
/// as [`GridGeometry::new`] does, so a stored geometry can never be invalid.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "GeometryFields", into = "GeometryFields"))]
pub struct GridGeometry {
    width: usize,
    height: usize,
    resolution: f64,
    origin: Pose2,
    // Cached sin/cos of the origin's yaw and 1 / resolution, for the world → grid conversion on hot paths.
    cos_yaw: f64,
    sin_yaw: f64,
    inv_resolution: f64,
}

/// The serialised form of a [`GridGeometry`].
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
struct GeometryFields {
    width: usize,
    height: usize,
    resolution: f64,
    origin: Pose2,
}

#[cfg(feature = "serde")]
impl TryFrom<GeometryFields> for GridGeometry {
    type Error = GridError;
    fn try_from(f: GeometryFields) -> Result<Self, GridError> {
        GridGeometry::new(f.width, f.height, f.resolution, f.origin)
    }
}

#[cfg(feature = "serde")]
impl From<GridGeometry> for GeometryFields {
    fn from(g: GridGeometry) -> Self {
        Self { width: g.width, height: g.height, resolution: g.resolution, origin: g.origin }
    }
}

impl GridGeometry {
    /// A grid geometry; `origin` is the world pose of the lower-left corner of cell (0, 0).
    pub fn new(width: usize, height: usize, resolution: f64, origin: Pose2) -> Result<Self, GridError> {
        if width == 0 || height == 0 {
            return Err(GridError::Empty { width, height });
        }
        if !(resolution.is_finite() && resolution >= MIN_RESOLUTION) {
            return Err(GridError::BadResolution(resolution));
        }
        if !origin.is_finite() {
            return Err(GridError::BadOrigin(origin));
        }
        let (sin_yaw, cos_yaw) = origin.theta.sin_cos();
        let geometry = Self { width, height, resolution, origin, cos_yaw, sin_yaw, inv_resolution: 1.0 / resolution };
        let (w, h) = (width as f64, height as f64);
        let span = w.max(h) * resolution;
        if span.is_nan() || span > 2.0 * MAX_COORDINATE {
            return Err(GridError::TooWide { width, height, resolution, span });
        }
        for corner in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)] {
            let p = geometry.grid_to_world(Point2::new(corner.0, corner.1));
            if !(p.x.abs() <= MAX_COORDINATE && p.y.abs() <= MAX_COORDINATE) {
                return Err(GridError::TooFar { x: p.x, y: p.y });
            }
        }
        Ok(geometry)
    }

    /// Width in cells (along the grid's x axis).
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in cells (along the grid's y axis).
    #[inline]
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells, width × height.
    #[inline]
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Always false: a grid has at least one cell.
    #[inline]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Metres per cell.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// World pose of the lower-left corner of cell (0, 0).
    #[inline]
    pub fn origin(&self) -> Pose2 {
        self.origin
    }

    /// Whether the grid's axes are the world's (origin yaw exactly zero).
    #[inline]
    pub fn is_axis_aligned(&self) -> bool {
        self.origin.theta == 0.0
    }

    /// Converts a world point into continuous grid coordinates, in cells (not metres): cell `(ix, iy)` covers
    /// `[ix, ix+1) × [iy, iy+1)`.
    #[inline]
    pub fn world_to_grid(&self, p: Point2) -> Point2 {
        let dx = p.x - self.origin.x;
        let dy = p.y - self.origin.y;
        let inv = self.inv_resolution;
        Point2::new((self.cos_yaw * dx + self.sin_yaw * dy) * inv, (-self.sin_yaw * dx + self.cos_yaw * dy) * inv)
    }

    /// Converts continuous grid coordinates (cells) into a world point.
    #[inline]
    pub fn grid_to_world(&self, g: Point2) -> Point2 {
        let gx = g.x * self.resolution;
        let gy = g.y * self.resolution;
        Point2::new(
            self.origin.x + self.cos_yaw * gx - self.sin_yaw * gy,
            self.origin.y + self.sin_yaw * gx + self.cos_yaw * gy,
        )
    }

    /// Converts a world heading into the grid frame.
    #[inline]
    pub fn world_to_grid_angle(&self, theta: f64) -> f64 {
        crate::pose::wrap_angle(theta - self.origin.theta)
    }

    /// The cell containing a world point, or `None` outside the grid.
    #[inline]
    pub fn world_to_cell(&self, p: Point2) -> Option<(usize, usize)> {
        let g = self.world_to_grid(p);
        self.grid_to_cell(g)
    }

    /// The cell containing a point in continuous grid coordinates, or `None` outside the grid.
    #[inline]
    pub fn grid_to_cell(&self, g: Point2) -> Option<(usize, usize)> {
        // For non-negative coordinates truncation is the floor, and `floor(x) < w` iff `x < w` for an integer `w`: no
        // call to `floor` on this hot path (it is a library call on baseline x86-64). NaN fails every comparison.
        if g.x >= 0.0 && g.y >= 0.0 && g.x < self.width as f64 && g.y < self.height as f64 {
            Some((g.x as usize, g.y as usize))
        } else {
            None
        }
    }

    /// World coordinates of the centre of cell `(ix, iy)`.
    #[inline]
    pub fn cell_center(&self, ix: usize, iy: usize) -> Point2 {
        self.grid_to_world(Point2::new(ix as f64 + 0.5, iy as f64 + 0.5))
    }

    /// Linear index of cell `(ix, iy)`; the caller guarantees it is inside the grid.
    #[inline]
    pub fn index(&self, ix: usize, iy: usize) -> usize {
        debug_assert!(ix < self.width && iy < self.height);
        iy * self.width + ix
    }

    /// Cell coordinates of a linear index.
    #[inline]
    pub fn cell_of_index(&self, index: usize) -> (usize, usize) {
        (index % self.width, index / self.width)
    }

    /// The axis-aligned bounding box of the grid in world coordinates, `(min, max)`.
    pub fn world_bounds(&self) -> (Point2, Point2) {
        let corners = [
            self.grid_to_world(Point2::new(0.0, 0.0)),
            self.grid_to_world(Point2::new(self.width as f64, 0.0)),
            self.grid_to_world(Point2::new(0.0, self.height as f64)),
            self.grid_to_world(Point2::new(self.width as f64, self.height as f64)),
        ];
        let mut lo = corners[0];
        let mut hi = corners[0];
        for c in &corners[1..] {
            lo.x = lo.x.min(c.x);
            lo.y = lo.y.min(c.y);
            hi.x = hi.x.max(c.x);
            hi.y = hi.y.max(c.y);
        }
        (lo, hi)
    }
}

/// A grid of values of type `T` over a [`GridGeometry`], stored row by row from the bottom.
///
/// Invariant: `data.len() == geometry.len()`; deserialising checks it (as [`Grid::from_vec`] does).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "GridFields<T>", bound(deserialize = "T: serde::Deserialize<'de>")))]
pub struct Grid<T> {
    geometry: GridGeometry,
    data: Vec<T>,
}

/// The serialised form of a [`Grid`], checked on the way in.
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct GridFields<T> {
    geometry: GridGeometry,
    data: Vec<T>,
}

#[cfg(feature = "serde")]
impl<T> TryFrom<GridFields<T>> for Grid<T> {
    type Error = GridError;
    fn try_from(f: GridFields<T>) -> Result<Self, GridError> {
        Grid::from_vec(f.geometry, f.data)
    }
}

impl<T> Grid<T> {
    /// A grid from its geometry and its values (row by row from the bottom).
    pub fn from_vec(geometry: GridGeometry, data: Vec<T>) -> Result<Self, GridError> {
        if data.len() != geometry.len() {
            return Err(GridError::WrongLength {
                width: geometry.width(),
                height: geometry.height(),
                expected: geometry.len(),
                got: data.len(),
            });
        }
        Ok(Self { geometry, data })
    }

    /// A grid from values the caller has produced for exactly this geometry (checked in debug builds only).
    pub(crate) fn from_vec_unchecked(geometry: GridGeometry, data: Vec<T>) -> Self {
        debug_assert_eq!(data.len(), geometry.len());
        Self { geometry, data }
    }

    /// A grid with every cell set to `value`.
    pub fn filled(geometry: GridGeometry, value: T) -> Self
    where
        T: Clone,
    {
        Self { data: vec![value; geometry.len()], geometry }
    }

    /// The grid's geometry.
    #[inline]
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Width in cells.
    #[inline]
    pub fn width(&self) -> usize {
        self.geometry.width
    }

    /// Height in cells.
    #[inline]
    pub fn height(&self) -> usize {
        self.geometry.height
    }

    /// Metres per cell.
    #[inline]
    pub fn resolution(&self) -> f64 {
        self.geometry.resolution
    }

    /// The value of cell `(ix, iy)`, or `None` outside the grid.
    #[inline]
    pub fn get(&self, ix: usize, iy: usize) -> Option<&T> {
        if ix < self.geometry.width && iy < self.geometry.height {
            Some(&self.data[iy * self.geometry.width + ix])
        } else {
            None
        }
    }

    /// A mutable reference to cell `(ix, iy)`, or `None` outside the grid.
    #[inline]
    pub fn get_mut(&mut self, ix: usize, iy: usize) -> Option<&mut T> {
        if ix < self.geometry.width && iy < self.geometry.height {
            Some(&mut self.data[iy * self.geometry.width + ix])
        } else {
            None
        }
    }

    /// The value of the cell containing a world point, or `None` outside the grid.
    #[inline]
    pub fn at_world(&self, p: Point2) -> Option<&T> {
        let (ix, iy) = self.geometry.world_to_cell(p)?;
        Some(&self.data[iy * self.geometry.width + ix])
    }

    /// All values, row by row from the bottom.
    #[inline]
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// All values, mutable, row by row from the bottom.
    #[inline]
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// A grid of the same geometry with `f` applied to every value.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Grid<U> {
        Grid { geometry: self.geometry, data: self.data.iter().map(f).collect() }
    }
}

impl<T> std::ops::Index<(usize, usize)> for Grid<T> {
    type Output = T;
    #[inline]
    fn index(&self, (ix, iy): (usize, usize)) -> &T {
        assert!(ix < self.geometry.width && iy < self.geometry.height, "cell ({ix}, {iy}) outside the grid");
        &self.data[iy * self.geometry.width + ix]
    }
}

impl<T> std::ops::IndexMut<(usize, usize)> for Grid<T> {
    #[inline]
    fn index_mut(&mut self, (ix, iy): (usize, usize)) -> &mut T {
        assert!(ix < self.geometry.width && iy < self.geometry.height, "cell ({ix}, {iy}) outside the grid");
        &mut self.data[iy * self.geometry.width + ix]
    }
}

/// The state of one occupancy-grid cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(u8)]
pub enum Occupancy {
    /// Known to be free space.
    Free = 0,
    /// Known to be occupied by an obstacle.
    Occupied = 1,
    /// Not observed.
    Unknown = 2,
}

/// An occupancy grid: each cell free, occupied or unknown.
pub type OccupancyGrid = Grid<Occupancy>;

impl Grid<Occupancy> {
    /// Whether the world point lies in a free cell (false outside the grid).
    #[inline]
    pub fn is_free_at(&self, p: Point2) -> bool {
        matches!(self.at_world(p), Some(Occupancy::Free))
    }

    /// Number of free cells.
    pub fn free_count(&self) -> usize {
        self.data.iter().filter(|c| **c == Occupancy::Free).count()
    }

    /// Number of occupied cells.
    pub fn occupied_count(&self) -> usize {
        self.data.iter().filter(|c| **c == Occupancy::Occupied).count()
    }

    /// Area of the free space in square metres.
    pub fn free_area(&self) -> f64 {
        self.free_count() as f64 * self.resolution() * self.resolution()
    }

    /// Linear indices of the free cells, in storage order.
    pub fn free_cell_indices(&self) -> Vec<u32> {
        self.data.iter().enumerate().filter(|(_, c)| **c == Occupancy::Free).map(|(i, _)| i as u32).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn world_cell_round_trip_with_yaw() {
        let g = GridGeometry::new(40, 30, 0.1, Pose2::new(-1.0, 2.0, 0.3)).unwrap();
        for (ix, iy) in [(0, 0), (39, 29), (10, 5), (20, 17)] {
            let c = g.cell_center(ix, iy);
            assert_eq!(g.world_to_cell(c), Some((ix, iy)));
        }
        let back = g.grid_to_world(g.world_to_grid(Point2::new(0.37, 4.2)));
        assert!(back.distance(Point2::new(0.37, 4.2)) < 1e-12);
    }

    #[test]
    fn outside_points_have_no_cell() {
        let g = GridGeometry::new(10, 10, 0.5, Pose2::IDENTITY).unwrap();
        assert_eq!(g.world_to_cell(Point2::new(-0.01, 1.0)), None);
        assert_eq!(g.world_to_cell(Point2::new(5.0, 1.0)), None);
        assert_eq!(g.world_to_cell(Point2::new(4.99, 4.99)), Some((9, 9)));
    }

    #[test]
    fn serde_round_trip_and_validation() {
        let geo = GridGeometry::new(3, 2, 0.25, Pose2::new(1.0, -2.0, 0.5)).unwrap();
        let grid = Grid::from_vec(geo, vec![1u8, 2, 3, 4, 5, 6]).unwrap();
        let json = serde_json::to_string(&grid).unwrap();
        assert!(!json.contains("cos_yaw"), "{json}");
        let back: Grid<u8> = serde_json::from_str(&json).unwrap();
        assert_eq!(back, grid);
        let short = json.replace("[1,2,3,4,5,6]", "[1,2,3]");
        assert!(serde_json::from_str::<Grid<u8>>(&short).unwrap_err().to_string().contains("needs 6 values"));
        let zero = json.replace("\"resolution\":0.25", "\"resolution\":0.0");
        assert!(serde_json::from_str::<Grid<u8>>(&zero).unwrap_err().to_string().contains("resolution"));
    }

    #[test]
    fn bad_geometry_is_an_error() {
        assert!(matches!(GridGeometry::new(0, 3, 1.0, Pose2::IDENTITY), Err(GridError::Empty { .. })));
        assert!(matches!(GridGeometry::new(3, 3, 0.0, Pose2::IDENTITY), Err(GridError::BadResolution(_))));
        assert!(matches!(GridGeometry::new(3, 3, f64::NAN, Pose2::IDENTITY), Err(GridError::BadResolution(_))));
        // Finer than 0.1 mm, or a corner beyond 10⁸ m (here: the origin, or a far corner of huge cells).
        assert!(GridGeometry::new(3, 3, 1e-4, Pose2::IDENTITY).is_ok());
        assert!(matches!(GridGeometry::new(3, 3, 0.9e-4, Pose2::IDENTITY), Err(GridError::BadResolution(_))));
        assert!(GridGeometry::new(10, 10, 0.05, Pose2::new(-1e8, 1e8 - 0.5, 0.0)).is_ok());
        let far = GridGeometry::new(10, 10, 0.05, Pose2::new(-1e8, 1e8 - 0.4, 0.0)).unwrap_err();
        assert!(matches!(far, GridError::TooFar { .. }), "{far:?}");
        assert!(far.to_string().contains("beyond ±1e8 m"), "{far}");
        let huge = GridGeometry::new(2, 2, 1e308, Pose2::IDENTITY).unwrap_err();
        assert!(matches!(huge, GridError::TooWide { span, .. } if span.is_infinite()), "{huge:?}");
        assert!(matches!(GridGeometry::new(2001, 1, 1e5, Pose2::IDENTITY), Err(GridError::TooWide { .. })));
        let rotated = GridGeometry::new(1001, 1, 1e5, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!(matches!(rotated, Err(GridError::TooFar { .. })), "{rotated:?}");
        let g = GridGeometry::new(3, 3, 1.0, Pose2::IDENTITY).unwrap();
        assert!(matches!(Grid::from_vec(g, vec![0u8; 8]), Err(GridError::WrongLength { expected: 9, got: 8, .. })));
    }
}
