//! Fuzzes the CARMEN log reader (`FLASER`, `RLASER`, `ROBOTLASER1`, `ODOM`, `PARAM` lines, plain or gzip): any bytes
//! are a log whose ranges keep the reader's invariant (finite, non-negative and below the maximum, or +inf for no
//! return) and whose poses and timestamps are finite, or an `Err`, never a panic. The scan steps are walked too,
//! since the filter consumes the log through them.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_logs::{CarmenConfig, parse_carmen_bytes};

fuzz_target!(|data: &[u8]| {
    if let Ok(log) = parse_carmen_bytes(data, "fuzz.clf", &CarmenConfig::default()) {
        for scan in log.scans() {
            // The reader's invariant: each range is finite, non-negative and below the maximum, or +inf (no return).
            assert!(
                scan.ranges.iter().all(|&r| r == f64::INFINITY || (r >= 0.0 && r < scan.max_range)),
                "{:?} (max {})",
                scan.ranges,
                scan.max_range
            );
            assert!(scan.odom_pose.is_finite() && scan.timestamp.is_finite());
        }
        let _ = log.steps().count();
    }
});
