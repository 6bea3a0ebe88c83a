//! Write → read round trips through real files: ROS YAML + PGM (with and without negate), ASCII maps and ceiling
//! mosaics, on random small grids with random resolutions and origins (yaw included).

use mcl_geometry::{Grid, GridGeometry, Occupancy, OccupancyGrid, Pose2};
use mcl_maps::{
    RosSaveOptions, load_mosaic, load_ros_map, parse_ascii_map, save_mosaic, save_ros_map, save_ros_map_with,
    write_ascii_map,
};
use proptest::prelude::*;
use tempfile::TempDir;

/// A fresh empty folder for one test case, removed when dropped (also when the case fails).
fn scratch_dir() -> TempDir {
    tempfile::Builder::new().prefix("mcl-maps-rt-").tempdir().unwrap()
}

fn geometry() -> impl Strategy<Value = GridGeometry> {
    (
        1usize..24,
        1usize..24,
        0.001f64..2.0,
        -100.0f64..100.0,
        -100.0f64..100.0,
        -std::f64::consts::PI..std::f64::consts::PI,
    )
        .prop_map(|(w, h, res, x, y, yaw)| GridGeometry::new(w, h, res, Pose2::new(x, y, yaw)).unwrap())
}

fn occupancy_grid() -> impl Strategy<Value = OccupancyGrid> {
    geometry().prop_flat_map(|g| {
        let cell = prop_oneof![Just(Occupancy::Free), Just(Occupancy::Occupied), Just(Occupancy::Unknown)];
        proptest::collection::vec(cell, g.len()).prop_map(move |cells| Grid::from_vec(g, cells).unwrap())
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn ros_map_round_trips(grid in occupancy_grid(), negate in any::<bool>()) {
        let dir = scratch_dir();
        let yaml = dir.path().join("m.yaml");
        save_ros_map_with(&grid, &yaml, &RosSaveOptions { negate, image_name: None }).unwrap();
        let map = load_ros_map(&yaml).unwrap();
        prop_assert_eq!(map.meta.negate, negate);
        prop_assert_eq!(&map.grid, &grid);
        // The PGM is binary P5 with map_saver's grey levels (negated when asked).
        let pgm = std::fs::read(dir.path().join("m.pgm")).unwrap();
        let header = format!("P5\n{} {}\n255\n", grid.width(), grid.height());
        prop_assert!(pgm.starts_with(header.as_bytes()));
        let levels = if negate { [255u8, 1, 50] } else { [0u8, 254, 205] };
        prop_assert!(pgm[header.len()..].iter().all(|v| levels.contains(v)));
        dir.close().unwrap();
    }

    #[test]
    fn ascii_map_round_trips(grid in occupancy_grid()) {
        prop_assert_eq!(parse_ascii_map(&write_ascii_map(&grid)).unwrap(), grid);
    }

    #[test]
    fn mosaic_round_trips_to_eight_bits(g in geometry(), seed in any::<u64>()) {
        // Brightness values from a simple hash of the seed and index; any value in [0, 1] will do.
        let data: Vec<f32> = (0..g.len() as u64)
            .map(|i| ((seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15)) % 1001) as f32 / 1000.0)
            .collect();
        let mosaic = Grid::from_vec(g, data).unwrap();
        let dir = scratch_dir();
        save_mosaic(&mosaic, dir.path().join("c.yaml")).unwrap();
        let back = load_mosaic(dir.path().join("c.yaml")).unwrap();
        prop_assert_eq!(back.geometry(), mosaic.geometry());
        for (a, b) in back.data().iter().zip(mosaic.data()) {
            prop_assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6, "{} vs {}", a, b);
        }
        dir.close().unwrap();
    }
}

#[test]
fn saving_overwrites_and_names_the_image_after_the_yaml_file() {
    let dir = scratch_dir();
    let grid = parse_ascii_map("resolution: 0.25\norigin: 1 2 0.5\n#.?\n").unwrap();
    save_ros_map(&grid, dir.path().join("first.yaml")).unwrap();
    save_ros_map(&grid, dir.path().join("first.yaml")).unwrap();
    let yaml = std::fs::read_to_string(dir.path().join("first.yaml")).unwrap();
    assert_eq!(
        yaml,
        "image: first.pgm\nmode: trinary\nresolution: 0.25\norigin: [1.0, 2.0, 0.5]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    );
    let mut names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    names.sort();
    assert_eq!(names, ["first.pgm", "first.yaml"]);
    dir.close().unwrap();
}
