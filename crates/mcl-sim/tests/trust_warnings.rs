//! What a ROS user brings works as they expect, and a run that should not be trusted says so: nav2's own parameter
//! file runs unchanged as nav2 runs it (KLD-sampling within its particle bounds, the counts used printed), and
//! each warning of `mcl localize` and `mcl evaluate` is shown by an input that triggers it and one that must not.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn data(rel: &str) -> String {
    repo().join("data").join(rel).display().to_string()
}

fn fixture(rel: &str) -> String {
    repo().join("fixtures").join(rel).display().to_string()
}

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-trust-{name}-")).tempdir().unwrap()
}

/// Runs `mcl`, expects success, returns (stdout, stderr).
fn runs(args: &[&str]) -> (String, String) {
    let out: Output = Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl");
    let (stdout, stderr) =
        (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
    assert!(out.status.success(), "mcl {args:?} failed:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    (stdout, stderr)
}

fn fails(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && stderr.starts_with("error"), "mcl {args:?}:\n{stderr}");
    stderr
}

/// The CSAIL head of 200 scans, tracked from the first reference pose, with extra arguments.
fn track_csail(extra: &[&str]) -> (String, String) {
    let (log, map) = (data("quick/mit-csail-head200.clf.gz"), data("maps/csail.yaml"));
    let init = format!("first-reference:{}", data("mit_csail/mit-csail-406scans-raw-vs-corrected.txt"));
    let frame = format!("map-alignment:{}:csail", data("maps/ALIGNMENT_derived.txt"));
    let mut args = vec!["localize", "--log", &log, "--map", &map, "--init", &init, "--reference-frame", &frame];
    args.extend_from_slice(extra);
    runs(&args)
}

#[test]
fn the_nav2_parameter_file_runs_unchanged_with_kld_sampling_between_its_bounds() {
    let nav2 = data("nav2/nav2_params.yaml");
    let (stdout, stderr) = track_csail(&["--params", &nav2]);
    assert!(stdout.contains("algorithm kld (nav2's algorithm), 500 to 2000 particles"), "{stdout}");
    // The counts actually used: a KLD set starts at its maximum and shrinks to its minimum once it tracks.
    let line = stdout.lines().find(|l| l.starts_with("particles used per scan")).expect("particle counts");
    let counts: Vec<usize> =
        line.split(|c: char| !c.is_ascii_digit()).filter(|t| !t.is_empty()).map(|t| t.parse().unwrap()).collect();
    assert_eq!(counts.len(), 3, "{line}");
    assert!(counts[0] >= 500 && counts[2] <= 2000 && counts[0] < counts[2], "{line}");
    // nav2 keys without effect here are notes, not errors.
    for key in ["random_seed", "introspection_mode", "base_frame_id"] {
        assert!(stderr.contains(&format!("note: {nav2}:")) && stderr.contains(&format!("`{key}")), "{key}:\n{stderr}");
    }
    assert!(!stderr.contains("warning"), "{stderr}");
    // A fixed count from the command line is a fixed count, with a note.
    let (stdout, stderr) = track_csail(&["--params", &nav2, "--particles", "300", "--quiet"]);
    assert!(stdout.contains("algorithm mcl, 300 particles"), "{stdout}");
    assert!(!stdout.contains("particles used per scan"), "{stdout}");
    assert!(stderr.is_empty(), "{stderr}");
    let (_, stderr) = track_csail(&["--params", &nav2, "--particles", "300"]);
    assert!(stderr.contains("note: --particles 300 sets a fixed particle count"), "{stderr}");
}

#[test]
fn a_run_that_ends_off_the_map_structure_is_a_warning_and_a_tracked_one_is_not() {
    let (stdout, stderr) = track_csail(&["--quiet"]);
    assert!(stdout.contains("scan fit at the last 10 poses"), "{stdout}");
    assert!(!stderr.contains("warning"), "a tracked run warns:\n{stderr}");
    // The same log started 20 m from the truth: the filter does not recover within 200 scans.
    let (log, map) = (data("quick/mit-csail-head200.clf.gz"), data("maps/csail.yaml"));
    let (_, stderr) = runs(&["localize", "--log", &log, "--map", &map, "--init", "known:30,30,0", "--quiet"]);
    assert!(stderr.contains("warning: at the last 10 poses only"), "{stderr}");
    assert!(stderr.contains("does not fit the map"), "{stderr}");
}

#[test]
fn a_start_pose_outside_the_free_space_is_a_warning() {
    let (log, map) = (data("quick/mit-csail-head200.clf.gz"), data("maps/csail.yaml"));
    let start = |pose: &str| runs(&["localize", "--log", &log, "--map", &map, "--init", pose, "--quiet"]).1;
    let far = start("known:-500,3,0");
    assert!(far.contains("warning: the start pose (-500.000, 3.000) m is outside the map"), "{far}");
    let unknown = start("known:0,0,0");
    assert!(unknown.contains("is in an unknown cell of the map"), "{unknown}");
    // The first reference pose of the CSAIL log, mapped into the map: free space, no warning about it.
    let (_, tracked) = track_csail(&["--quiet"]);
    assert!(!tracked.contains("start pose"), "{tracked}");
}

/// The CSAIL map with its walls (black) drawn mid-grey, and a YAML for it.
fn grey_walls_map(dir: &Path) -> String {
    let pgm = std::fs::read(repo().join("data/maps/csail.pgm")).unwrap();
    // A binary PGM: three header lines ("P5", "W H", "255") then the pixels.
    let mut newlines = 0;
    let start = pgm.iter().position(|&b| {
        newlines += usize::from(b == b'\n');
        newlines == 3
    });
    let start = start.unwrap() + 1;
    let mut grey = pgm.clone();
    for b in &mut grey[start..] {
        if *b == 0 {
            *b = 128; // occupancy (255 - 128) / 255 = 0.50: between free_thresh 0.196 and occupied_thresh 0.65
        }
    }
    std::fs::write(dir.join("grey.pgm"), grey).unwrap();
    let yaml = dir.join("grey.yaml");
    std::fs::write(
        &yaml,
        "image: grey.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    yaml.display().to_string()
}

#[test]
fn a_map_without_walls_and_a_map_yaml_with_extra_keys_are_warnings() {
    let tmp = temp_dir("maps");
    let dir = tmp.path();
    let log = data("quick/mit-csail-head200.clf.gz");
    let grey = grey_walls_map(dir);
    let (_, stderr) = runs(&["localize", "--log", &log, "--map", &grey, "--init", "known:46.5,41,0", "--quiet"]);
    assert!(stderr.contains("occupied cells") && stderr.contains("are the walls drawn in grey"), "{stderr}");
    let (_, stderr) = track_csail(&["--quiet"]);
    assert!(!stderr.contains("occupied cells"), "{stderr}");
    // An extra key: a warning (map_server ignores it), an error with --strict.
    std::fs::copy(repo().join("data/maps/csail.pgm"), dir.join("csail.pgm")).unwrap();
    let yaml = dir.join("extra.yaml");
    std::fs::write(
        &yaml,
        "image: csail.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n\
         free_thresh: 0.196\nmap_name: csail\n",
    )
    .unwrap();
    let y = yaml.display().to_string();
    let (_, stderr) = runs(&["localize", "--log", &log, "--map", &y, "--init", "known:46.5,41,0", "--quiet"]);
    assert!(stderr.contains("extra.yaml:7: unknown field 'map_name'") && stderr.contains("ignored"), "{stderr}");
    let err = fails(&["localize", "--log", &log, "--map", &y, "--init", "known:46.5,41,0", "--quiet", "--strict"]);
    assert!(err.contains("unknown field 'map_name'"), "{err}");
}

#[test]
fn a_fixed_no_return_value_is_found_and_read_as_no_return() {
    let tmp = temp_dir("noreturn");
    let dir = tmp.path();
    let text = std::fs::read_to_string(fixture("logs/mit-csail-head200.clf")).unwrap();
    // The CSAIL log codes no return as 81.91; a driver that writes 50 m instead.
    let fifty: String = text
        .lines()
        .map(|l| if l.starts_with("FLASER") { l.replace(" 81.91 ", " 50.00 ") } else { l.to_string() } + "\n")
        .collect();
    let path = dir.join("fifty.clf");
    std::fs::write(&path, fifty).unwrap();
    let p = path.display().to_string();
    let map = data("maps/csail.yaml");
    let (_, stderr) = runs(&["localize", "--log", &p, "--map", &map, "--init", "known:46.5,41,0", "--quiet"]);
    assert!(stderr.contains("read exactly 50 m, the log's largest value") && stderr.contains("no return"), "{stderr}");
    let (_, stderr) = track_csail(&["--quiet"]);
    assert!(!stderr.contains("no return"), "{stderr}");
}

/// A trajectory file of `mcl localize`'s own format from (t, x, y, θ).
fn trajectory(path: &Path, poses: &[(f64, f64, f64, f64)]) -> String {
    let text: String = poses.iter().map(|(t, x, y, th)| format!("{t} {x} {y} {th}\n")).collect();
    std::fs::write(path, text).unwrap();
    path.display().to_string()
}

fn wiggle(n: usize, dt: f64, shift: f64) -> Vec<(f64, f64, f64, f64)> {
    (0..n).map(|i| (100.0 + dt * i as f64, shift + 0.1 * i as f64, (0.2 * i as f64).sin(), 0.05 * i as f64)).collect()
}

#[test]
fn an_ate_far_above_the_rpe_is_a_warning_in_the_output_and_the_json_report() {
    let tmp = temp_dir("frames");
    let dir = tmp.path();
    let reference = trajectory(&dir.join("ref.traj"), &wiggle(100, 0.1, 0.0));
    let shifted = trajectory(&dir.join("shifted.traj"), &wiggle(100, 0.1, 50.0));
    let json = dir.join("report.json").display().to_string();
    let (stdout, stderr) = runs(&["evaluate", "--estimate", &shifted, "--reference", &reference, "--json", &json]);
    assert!(stdout.contains("ATE position RMSE                50.000 m"), "{stdout}");
    assert!(stderr.contains("warning: ATE 50.000 m is") && stderr.contains("different frames"), "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(report["warnings"][0].as_str().unwrap().contains("different frames"), "{report}");
    // Aligned, or the same frame: no warning.
    let (_, stderr) = runs(&["evaluate", "--estimate", &shifted, "--reference", &reference, "--align", "best-fit"]);
    assert!(!stderr.contains("warning"), "{stderr}");
    let near = trajectory(&dir.join("near.traj"), &wiggle(100, 0.1, 0.3));
    let (_, stderr) = runs(&["evaluate", "--estimate", &near, "--reference", &reference]);
    assert!(!stderr.contains("warning"), "{stderr}");
}

#[test]
fn a_reference_with_repeated_timestamps_is_paired_by_scan_order_or_refused() {
    let tmp = temp_dir("coarse");
    let dir = tmp.path();
    // Timestamps printed with 6 significant digits: 1.13486e+09 for every pose.
    let coarse: Vec<_> = wiggle(50, 0.1, 0.0).into_iter().map(|(_, x, y, th)| (1.13486e9, x, y, th)).collect();
    let reference = trajectory(&dir.join("coarse.traj"), &coarse);
    let fine: Vec<_> = wiggle(50, 0.1, 0.0).into_iter().map(|(t, x, y, th)| (1.13486e9 + t, x + 0.05, y, th)).collect();
    let estimate = trajectory(&dir.join("fine.traj"), &fine);
    let (stdout, stderr) = runs(&["evaluate", "--estimate", &estimate, "--reference", &reference]);
    assert!(stderr.contains("cannot pair poses one to one") && stderr.contains("scan order"), "{stderr}");
    assert!(
        stdout.contains("by scan order") && stdout.contains("ATE position RMSE                0.050 m"),
        "{stdout}"
    );
    let shorter = trajectory(&dir.join("short.traj"), &fine[..40]);
    let err = fails(&["evaluate", "--estimate", &shorter, "--reference", &reference]);
    assert!(err.contains("cannot pair poses one to one") && err.contains("40 against 50"), "{err}");
    // Distinct timestamps: paired by time, without a word.
    let timed = trajectory(&dir.join("timed.traj"), &fine);
    let (stdout, stderr) = runs(&["evaluate", "--estimate", &estimate, "--reference", &timed]);
    assert!(stdout.contains("by timestamp") && !stderr.contains("warning"), "{stdout}\n{stderr}");
}

#[test]
fn evaluate_reports_the_map_alignment_it_applied_and_tracking_as_tracking() {
    let tmp = temp_dir("alignment");
    let dir = tmp.path();
    let out = dir.join("h.tum").display().to_string();
    track_csail(&["--quiet", "--out", &out]);
    let reference = data("mit_csail/mit-csail-406scans-raw-vs-corrected.txt");
    let frame = format!("map-alignment:{}:csail", data("maps/ALIGNMENT_derived.txt"));
    let (stdout, _) = runs(&["evaluate", "--estimate", &out, "--reference", &reference, "--align", &frame]);
    let line = stdout.lines().find(|l| l.starts_with("alignment")).unwrap();
    assert!(line.starts_with("alignment (reference → map)") && !line.contains("φ 0.000°"), "{line}");
    assert!(stdout.contains("tracking (error ≤ threshold)") && !stdout.contains("converged"), "{stdout}");
}

#[test]
fn corrected_logs_carry_no_time_warning_and_scans_that_go_back_do() {
    let map = data("maps/csail.yaml");
    for log in ["corrected_logs/csail-corrected.log.gz", "corrected_logs/freiburg-101-corrected.log.gz"] {
        let (_, stderr) =
            runs(&["localize", "--log", &data(log), "--map", &map, "--init", "known:46.5,41,0", "--quiet"]);
        assert!(!stderr.contains("earlier than") && !stderr.contains("back in time"), "{log}:\n{stderr}");
    }
    let tmp = temp_dir("order");
    let dir = tmp.path();
    let text = std::fs::read_to_string(fixture("logs/mit-csail-head200.clf")).unwrap();
    // Swap the timestamps of two scans: the second goes back in time by about 0.2 s.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let scans: Vec<usize> = (0..lines.len()).filter(|&i| lines[i].starts_with("FLASER")).take(12).collect();
    let (a, b) = (scans[10], scans[11]);
    let (ta, tb) = {
        let t = |l: &str| l.split_whitespace().rev().nth(2).unwrap().to_string();
        (t(&lines[a]), t(&lines[b]))
    };
    lines[a] = lines[a].replace(&ta, &tb);
    lines[b] = lines[b].replace(&tb, &ta);
    let path = dir.join("swapped.clf");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let p = path.display().to_string();
    let (_, stderr) = runs(&["localize", "--log", &p, "--map", &map, "--init", "known:46.5,41,0", "--quiet"]);
    assert!(stderr.contains("laser scan(s) are earlier than the scan before them"), "{stderr}");
}

#[test]
fn a_run_that_converges_later_is_reported_as_converged_not_as_tracking() {
    let tmp = temp_dir("converge");
    let dir = tmp.path();
    let reference = trajectory(&dir.join("ref.traj"), &wiggle(100, 0.1, 0.0));
    // 3 m off for the first 2 s, then on the reference.
    let late: Vec<_> = wiggle(100, 0.1, 0.0)
        .into_iter()
        .enumerate()
        .map(|(i, (t, x, y, th))| (t, x + if i < 20 { 3.0 } else { 0.0 }, y, th))
        .collect();
    let estimate = trajectory(&dir.join("late.traj"), &late);
    let (stdout, _) = runs(&["evaluate", "--estimate", &estimate, "--reference", &reference]);
    assert!(stdout.contains("converged (error stays ≤ threshold) at t = 102.000 s, 2.0 s after"), "{stdout}");
    assert!(!stdout.contains("tracking"), "{stdout}");
}
