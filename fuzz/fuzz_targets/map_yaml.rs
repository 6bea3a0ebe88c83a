//! Fuzzes the ROS map_server YAML reader (`mcl_maps::parse_ros_yaml_with`) and the ceiling-mosaic YAML reader: any
//! text is either a validated `RosMapMeta` / `MosaicMeta` or an `Err`, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_maps::{RosLoadOptions, UnknownFields, parse_mosaic_yaml, parse_ros_yaml_with};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("fuzz/map.yaml");
    for unknown_fields in [UnknownFields::Error, UnknownFields::Warn] {
        if let Ok(meta) = parse_ros_yaml_with(text, path, &RosLoadOptions { unknown_fields, ..Default::default() }) {
            assert!(meta.resolution > 0.0 && meta.resolution.is_finite());
            assert!(meta.origin.is_finite());
            assert!(0.0 <= meta.free_thresh && meta.free_thresh <= meta.occupied_thresh && meta.occupied_thresh <= 1.0);
        }
    }
    let _ = parse_mosaic_yaml(text, path);
});
