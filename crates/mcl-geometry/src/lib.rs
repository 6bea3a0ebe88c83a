//! Geometry for mobile-robot localisation: SE(2) poses, occupancy grids with ROS map_server conventions, exact ray
//! casting through grid cells and against vector worlds, the Euclidean distance transform, precomputed range tables
//! and map fingerprints.
//!
//! - [`pose`]: [`Pose2`] (compose, inverse, `between`), [`Point2`], [`wrap_angle`] into (−π, π]; [`PoseBox`], an
//!   axis-aligned box of poses.
//! - [`grid`]: [`GridGeometry`] (resolution, origin with yaw), [`Grid<T>`], [`OccupancyGrid`].
//! - [`raycast`]: exact Amanatides–Woo cell traversal: [`OccupancyGrid::cast_ray`], the precomputed [`BlockMask`]
//!   for hot loops and [`RayFan`] for fixed beam sets; the expected range g(x, α) of the beam model (article §2.2).
//! - [`range_table`]: [`RangeTable`], the ranges of every free cell and heading bin cast once (article §6.4).
//! - [`compressed_table`]: [`CompressedRangeTable`], the same look-ups stored as the walls met along parallel lanes
//!   (a compressed directional distance table), for maps where the full table does not fit in memory.
//! - [`edt`]: [`distance_transform`], exact and linear-time (Felzenszwalb & Huttenlocher 2012), for the likelihood
//!   field model (Probabilistic Robotics §6.4).
//! - `vector` (cargo feature `vector`, off by default): `VectorWorld` of segments and solid polygons, ray cast
//!   through parry2d and rasterised into grids.
//! - [`fingerprint`]: FNV-1a 64 fingerprints of grids, so data derived from a map can refuse a different map.
//!
//! ```
//! use mcl_geometry::{
//!     distance_transform, GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2, RangeTable, RangeTableConfig,
//!     RayCastConfig,
//! };
//!
//! let map_from_robot = Pose2::new(2.0, 1.0, std::f64::consts::FRAC_PI_2);
//! let p = map_from_robot.transform_point(Point2::new(1.0, 0.0));
//! assert!((p.x - 2.0).abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12);
//!
//! // A 4 m × 2 m room at 10 cm with a wall along its right edge.
//! let geometry = GridGeometry::new(40, 20, 0.1, Pose2::IDENTITY).unwrap();
//! let mut map = OccupancyGrid::filled(geometry, Occupancy::Free);
//! for iy in 0..20 {
//!     map[(39, iy)] = Occupancy::Occupied;
//! }
//! let cfg = RayCastConfig::default();
//! let origin = Point2::new(1.05, 1.05);
//! let range = map.cast_ray(origin, 0.0, 10.0, &cfg);
//! assert!((range - 2.85).abs() < 1e-9); // the wall's cells start at x = 3.9 m
//!
//! // The same ray through the precomputed mask and the range table.
//! let mask = map.block_mask(&cfg);
//! assert_eq!(mask.cast(origin, 0.0, 10.0), range);
//! let table = RangeTable::build(&map, &RangeTableConfig { angle_bins: 360, max_range: 10.0, raycast: cfg }).unwrap();
//! assert!((table.range(origin, 0.0) - range).abs() <= table.quantum() / 2.0 + 1e-12);
//!
//! // Distance to the nearest obstacle, cell centre to cell centre.
//! let dist = distance_transform(&map);
//! assert!((dist[(10, 10)] - 2.9).abs() < 1e-6);
//! ```

pub mod compressed_table;
pub mod edt;
pub mod fastmath;
pub mod files;
pub mod fingerprint;
pub mod grid;
pub mod pose;
pub mod pose_box;
pub mod range_table;
pub mod raycast;
pub mod shown;
#[cfg(feature = "vector")]
pub mod vector;

pub use compressed_table::CompressedRangeTable;
pub use edt::{DistanceTransformConfig, distance_transform, distance_transform_with};
pub use fingerprint::Fnv1a64;
pub use grid::{Grid, GridError, GridGeometry, Occupancy, OccupancyGrid};
pub use pose::{Point2, Pose2, angle_diff, wrap_angle};
pub use pose_box::PoseBox;
pub use range_table::{RangeTable, RangeTableConfig, RangeTableError};
pub use raycast::{BlockMask, RayCastConfig, RayFan};
#[cfg(feature = "vector")]
pub use vector::{VectorWorld, VectorWorldBuilder, VectorWorldError};

/// The README's examples, compiled and run as doc tests so they stay true.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
