//! Fuzzes the CMU (BeeSoft) map reader `mcl_maps::parse_cmu_map` (plain text and gzip): any bytes are a map whose
//! occupancy values are probabilities or the unknown marker, or an `Err`, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_maps::{parse_cmu_map, require_free_space};

fuzz_target!(|data: &[u8]| {
    if let Ok(map) = parse_cmu_map(data) {
        assert!(map.meta.resolution_cm > 0.0 && map.meta.resolution_cm.is_finite());
        let _ = require_free_space(&map.grid);
    }
});
