//! Stable fuzzing of the log and table readers inside `cargo test` (the `carmen_log`, `cmu_log` and `text_tables`
//! targets of `fuzz/` need a nightly toolchain): structure-aware mutations of the repository's logs and tables,
//! plain and gzip-compressed, each of which must be refused with an error or accepted with the readers' invariants
//! (finite poses and timestamps, ranges finite, non-negative and below the maximum or +∞), never a panic. See
//! `fuzz/stable.rs` for the mutations and the environment variables (`MCL_FUZZ_CASES`, `MCL_FUZZ_SEED`,
//! `MCL_FUZZ_REPLAY`).

#[path = "../../../fuzz/stable.rs"]
mod stable;

use flate2::Compression;
use flate2::write::GzEncoder;
use mcl_logs::{
    CarmenConfig, CmuConfig, Log, parse_carmen_bytes, parse_cmu, parse_join_table, parse_map_alignments,
    parse_relations, parse_trajectory, parse_tum,
};
use stable::{Rng, Verdict, bad_files, excerpt, fixture, mutate};
use std::io::{Read, Write};

/// Cases per reader in `cargo test`.
const CASES: usize = 20_000;

fn gzip(data: &[u8]) -> Vec<u8> {
    let mut e = GzEncoder::new(Vec::new(), Compression::fast());
    e.write_all(data).expect("writing to memory");
    e.finish().expect("writing to memory")
}

fn gunzip(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(data).read_to_end(&mut out).expect("a fixture's gzip stream");
    out
}

/// The mutations of `stable::mutate`, and in one case of eight the mutated text gzip-compressed, so that the
/// readers' decompression path is fuzzed with streams that decompress.
fn mutate_log(rng: &mut Rng, seed: &[u8], donors: &[Vec<u8>]) -> Vec<u8> {
    let text = mutate(rng, seed, donors);
    if rng.one_in(8) { gzip(&text) } else { text }
}

/// The invariants of a parsed log (those of the `carmen_log` and `cmu_log` targets), then the scan steps the filter
/// consumes.
fn check_log(log: &Log) -> Verdict {
    for scan in log.scans() {
        assert!(
            scan.ranges.iter().all(|&r| r == f64::INFINITY || (r >= 0.0 && r < scan.max_range)),
            "a range outside [0, max) and not +inf: {:?} (max {})",
            scan.ranges,
            scan.max_range
        );
        assert!(scan.odom_pose.is_finite() && scan.timestamp.is_finite(), "{:?} at {}", scan.odom_pose, scan.timestamp);
        assert!(scan.max_range > 0.0, "maximum range {}", scan.max_range);
        assert!(scan.angle_min.is_finite() && scan.angle_increment.is_finite(), "beam angles of {scan:?}");
        assert!(scan.laser_pose_in_robot.is_finite(), "laser mount {:?}", scan.laser_pose_in_robot);
    }
    let _ = log.steps().count();
    Verdict::Accepted
}

fn carmen_seeds() -> Vec<Vec<u8>> {
    let mut seeds = bad_files("", ".clf");
    let keywords = ["PARAM", "ODOM", "FLASER", "RLASER", "ROBOTLASER1"];
    seeds.push(excerpt(&fixture("fixtures/logs/csail-corrected-head300.log"), 3, &keywords, 3));
    seeds.push(excerpt(&fixture("fixtures/logs/mit-csail-head200.clf"), 3, &keywords, 3));
    seeds.push(excerpt(&gunzip(&fixture("fixtures/logs/intel-corrected-head400.log.gz")), 3, &keywords, 3));
    seeds.push(gzip(&fixture("fixtures/bad/good.clf")));
    seeds
}

#[test]
fn carmen_logs_are_refused_or_keep_their_invariants() {
    let config = CarmenConfig::default();
    stable::run("carmen_log", &carmen_seeds(), CASES, mutate_log, |data| {
        match parse_carmen_bytes(data, "fuzz.clf", &config) {
            Ok(log) => check_log(&log),
            Err(_) => Verdict::Refused,
        }
    });
}

#[test]
fn cmu_logs_are_refused_or_keep_their_invariants() {
    let mut seeds = bad_files("cmu-", ".log");
    seeds.push(excerpt(&fixture("fixtures/logs/robotdata1-head300.log"), 0, &["O", "L"], 4));
    seeds.push(gzip(seeds.last().expect("the excerpt")));
    let config = CmuConfig::default();
    stable::run("cmu_log", &seeds, CASES, mutate_log, |data| match parse_cmu(data, "fuzz.log", &config) {
        Ok(log) => check_log(&log),
        Err(_) => Verdict::Refused,
    });
}

/// The readers of `text_tables`: the first byte of a case picks one (as in the nightly target), so that every seed
/// is fed to every reader.
fn check_table(data: &[u8]) -> Verdict {
    let Some((&which, text)) = data.split_first() else { return Verdict::Refused };
    let finite_poses = |t: &mcl_logs::Trajectory| {
        for p in &t.points {
            assert!(p.timestamp.is_finite() && p.pose.is_finite(), "{p:?}");
        }
        let _ = (t.path_length(), t.duration(), t.is_time_ordered());
        Verdict::Accepted
    };
    match which % 5 {
        0 => parse_trajectory(text, "fuzz.traj").map_or(Verdict::Refused, |t| finite_poses(&t)),
        1 => parse_tum(text, "fuzz.tum").map_or(Verdict::Refused, |t| finite_poses(&t)),
        2 => parse_join_table(text, "fuzz.txt").map_or(Verdict::Refused, |j| {
            finite_poses(&j.corrected());
            finite_poses(&j.raw_odometry())
        }),
        3 => parse_relations(text, "fuzz.relations").map_or(Verdict::Refused, |rs| {
            for r in &rs {
                assert!(r.t1.is_finite() && r.t2.is_finite() && r.delta.is_finite(), "{r:?}");
                assert!(r.z.is_finite() && r.roll.is_finite() && r.pitch.is_finite(), "{r:?}");
            }
            Verdict::Accepted
        }),
        _ => parse_map_alignments(text, "ALIGNMENT.txt").map_or(Verdict::Refused, |a| {
            for m in &a {
                assert!(m.map_from_log().is_finite(), "{m:?}");
            }
            Verdict::Accepted
        }),
    }
}

#[test]
fn text_tables_are_refused_or_hold_finite_values() {
    let mut files = Vec::new();
    for suffix in [".traj", ".relations", ".txt"] {
        files.extend(bad_files("", suffix));
    }
    files.push(fixture("fixtures/logs/ALIGNMENT_derived.txt"));
    files.push(excerpt(&fixture("fixtures/logs/intel.relations"), 6, &[], 0));
    files.push(excerpt(&fixture("fixtures/logs/intel-910scans-raw-vs-corrected.txt"), 8, &[], 0));
    files.push(excerpt(&fixture("fixtures/logs/mit-csail-406scans-raw-vs-corrected.txt"), 8, &[], 0));
    // Each file once per reader: the reader byte, then the file.
    let seeds: Vec<Vec<u8>> = files.iter().flat_map(|f| (0..5u8).map(move |k| [&[k][..], f].concat())).collect();
    stable::run(
        "text_tables",
        &seeds,
        CASES,
        |rng, seed, donors| {
            // Keep the reader byte most of the time; the rest of the case is the mutated file.
            let mut out = vec![seed[0]];
            out.extend(mutate(rng, &seed[1..], donors));
            if rng.one_in(16) {
                out[0] = rng.next_u64() as u8;
            }
            out
        },
        check_table,
    );
}

/// The runner itself: a check that panics on some inputs fails the run, and the message names a saved file that
/// holds the input that panicked.
#[test]
fn a_panicking_case_fails_the_run_and_its_input_is_saved() {
    let seeds = vec![b"ODOM 1 2 3 0 0 0 100.0 h 100.0\n".to_vec()];
    let outcome = std::panic::catch_unwind(|| {
        stable::run("runner_self_test", &seeds, 200, mutate, |data| {
            assert!(!data.contains(&b'\n') || data.len() < 25, "a planted failure");
            Verdict::Refused
        })
    });
    let message = match outcome {
        Ok(report) => panic!("the run passed: {report:?}"),
        Err(payload) => payload.downcast_ref::<String>().cloned().expect("a formatted message"),
    };
    assert!(message.contains("a planted failure"), "{message}");
    let paths: Vec<&str> = message.split("input saved to ").skip(1).filter_map(|rest| rest.lines().next()).collect();
    assert!(!paths.is_empty(), "no saved file in: {message}");
    for path in paths {
        let saved = std::fs::read(path).expect("the saved input");
        assert!(saved.contains(&b'\n') && saved.len() >= 25, "{saved:?}");
        let _ = std::fs::remove_file(path);
    }
}
