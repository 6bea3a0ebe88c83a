//! Fuzzes the map image readers (`mcl_maps::decode_image`: binary and plain PGM/PPM/PAM, PNG) and the conversion of
//! a decoded raster into a ROS occupancy grid in every mode, followed by the free-space check the CLI makes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_maps::{decode_image, parse_ros_yaml, require_free_space, ros_map_from_raster};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(raster) = decode_image(data) else { return };
    assert_eq!(raster.samples().len(), raster.width() * raster.height() * raster.channels() as usize);
    let _ = raster.brightness();
    for mode in ["trinary", "scale", "raw"] {
        let yaml = format!(
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n\
             free_thresh: 0.196\nmode: {mode}\n"
        );
        let meta = parse_ros_yaml(&yaml, Path::new("fuzz/map.yaml")).expect("the fixed YAML is valid");
        if let Ok(map) = ros_map_from_raster(&raster, meta) {
            let _ = require_free_space(&map.grid);
        }
    }
});
