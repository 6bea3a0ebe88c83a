//! Fuzzes the readers of the text tables `mcl evaluate` and `mcl localize --init first-reference` take: trajectory
//! files, TUM files, join files (raw vs corrected poses), relations files and the map-alignment file. The first byte
//! picks the reader; the rest is the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_logs::{parse_join_table, parse_map_alignments, parse_relations, parse_trajectory, parse_tum};

fuzz_target!(|data: &[u8]| {
    let Some((&which, text)) = data.split_first() else { return };
    match which % 5 {
        0 => {
            if let Ok(t) = parse_trajectory(text, "fuzz.traj") {
                let _ = (t.path_length(), t.duration(), t.is_time_ordered());
            }
        }
        1 => {
            let _ = parse_tum(text, "fuzz.tum");
        }
        2 => {
            if let Ok(j) = parse_join_table(text, "fuzz.txt") {
                let _ = (j.corrected(), j.raw_odometry());
            }
        }
        3 => {
            let _ = parse_relations(text, "fuzz.relations");
        }
        _ => {
            if let Ok(a) = parse_map_alignments(text, "ALIGNMENT.txt") {
                for m in &a {
                    let _ = m.map_from_log();
                }
            }
        }
    }
});
