//! Fuzzes the CMU 16-831 log reader (`O` and `L` records in centimetres, plain or gzip): any bytes are a log whose
//! ranges keep the reader's invariant (finite, non-negative and below the maximum, or +inf for no return), or an
//! `Err`, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_logs::{CmuConfig, parse_cmu};

fuzz_target!(|data: &[u8]| {
    if let Ok(log) = parse_cmu(data, "fuzz.log", &CmuConfig::default()) {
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
