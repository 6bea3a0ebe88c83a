//! Map files for mobile-robot localisation: ROS map_server YAML + PGM/PNG (every field: `image`, `resolution`,
//! `origin` with yaw, `negate`, `occupied_thresh`, `free_thresh`, `mode` trinary/scale/raw), the CMU `wean.dat` map,
//! ASCII fixture maps for tests, grey ceiling mosaics registered to a map (the article's §2.7 and Fig. 8), and the
//! workspace's built-in maps (a symmetric office and a museum hall with its ceiling).
//!
//! Every reader works on bytes or text (`parse_*`), with thin `load_*` wrappers that read files; writers
//! (`save_*`) write atomically. Maps come out as [`mcl_geometry::OccupancyGrid`]s (row 0 at the bottom, `origin` the
//! world pose of the lower-left corner of cell (0, 0), as in ROS), mosaics as `Grid<f32>` of brightness in [0, 1].
//! Bad input is a [`MapError`] naming the file, the line (and column where known) and the field, e.g.
//! `maps/x.yaml:3: field 'resolution': expected a positive number, got "-0.05"`; no input makes the parsers panic.
//!
//! ```
//! use mcl_geometry::{Occupancy, Point2};
//! use mcl_maps::{parse_ascii_map, require_free_space};
//!
//! let grid = parse_ascii_map("resolution: 0.5\norigin: 0 0 0\n####\n#..#\n#.?#\n####\n")?;
//! assert_eq!((grid.width(), grid.height()), (4, 4));
//! // Rows are written top first; cell (1, 1) is the bottom-left free cell, centred at (0.75, 0.75).
//! assert_eq!(grid[(1, 1)], Occupancy::Free);
//! assert!(grid.is_free_at(Point2::new(0.75, 0.75)));
//! assert_eq!(grid[(2, 1)], Occupancy::Unknown);
//! require_free_space(&grid)?;
//! # Ok::<(), mcl_maps::MapError>(())
//! ```

pub mod ascii;
pub mod builtin;
pub mod cmu;
pub mod error;
mod io;
pub mod mosaic;
pub mod raster;
pub mod ros;
pub mod spanned;
mod yaml;

pub use ascii::{load_ascii_map, parse_ascii_map, write_ascii_map};
pub use builtin::{museum, museum_ceiling, office, office_symmetric_pose};
pub use cmu::{CmuMap, CmuMapMeta, CmuThresholds, load_cmu_map, load_cmu_map_with, parse_cmu_map, parse_cmu_map_with};
pub use error::MapError;
pub use io::{ReadLimits, atomic_write, read_limited, require_regular_file};
pub use mosaic::{MosaicMeta, encode_mosaic, load_mosaic, parse_mosaic_yaml, save_mosaic};
pub use raster::{Raster, decode_image, decode_image_with, decode_png, parse_pgm, parse_pgm_with};
pub use ros::{
    MapMode, RosLoadOptions, RosMap, RosMapMeta, RosSaveOptions, encode_ros_map, load_ros_map, load_ros_map_with,
    parse_ros_yaml, parse_ros_yaml_with, ros_map_from_raster, save_ros_map, save_ros_map_with,
};
pub use yaml::UnknownFields;

use mcl_geometry::{Occupancy, OccupancyGrid};

/// Checks that a map can serve for localisation: it must have at least one free cell, since particles are spread
/// over the free space (global localisation and the Dirichlet prior of the belief trees both need it).
/// The error has no file name; attribute it with [`MapError::in_file`].
pub fn require_free_space(grid: &OccupancyGrid) -> Result<(), MapError> {
    if grid.free_count() > 0 {
        return Ok(());
    }
    let unknown = grid.data().iter().filter(|c| **c == Occupancy::Unknown).count();
    Err(MapError::NoFreeSpace {
        path: Default::default(),
        width: grid.width(),
        height: grid.height(),
        occupied: grid.occupied_count(),
        unknown,
    })
}
