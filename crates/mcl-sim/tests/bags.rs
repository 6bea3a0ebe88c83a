//! ROS bags wherever a log is accepted: `mcl localize --bag` on the fixture bags (written by the `rosbags` Python
//! package from the CSAIL log, see crates/mcl-bags/fixtures) with nav2's parameter file unchanged. The three bag
//! formats give one trajectory, the same as the CARMEN log `mcl convert` makes of the bag; against the CARMEN log
//! the bag came from, the inputs differ by the float32 rounding of the bag's ranges and angles, and the ATE agrees
//! to a millimetre.

use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn path(rel: &str) -> String {
    repo().join(rel).display().to_string()
}

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-bags-cli-{name}-")).tempdir().unwrap()
}

fn mcl(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl");
    let (o, e) = (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
    assert!(!e.contains("panicked"), "{e}");
    (out.status.success(), o, e)
}

fn runs(args: &[&str]) -> String {
    let (ok, stdout, stderr) = mcl(args);
    assert!(ok, "mcl {args:?} failed:\n{stderr}");
    stdout
}

/// Tracks CSAIL from the first reference pose with nav2's file, the log given as `log`; returns the trajectory.
fn track(log: &str, out: &Path) -> String {
    let init = format!("first-reference:{}", path("data/mit_csail/mit-csail-406scans-raw-vs-corrected.txt"));
    let frame = format!("map-alignment:{}:csail", path("data/maps/ALIGNMENT_derived.txt"));
    let (map, params, o) =
        (path("data/maps/csail.yaml"), path("data/nav2/nav2_params.yaml"), out.display().to_string());
    let args = ["localize", "--bag", log, "--map", &map, "--params", &params, "--init", &init];
    let stdout = runs(&[&args[..], &["--reference-frame", &frame, "--out", &o, "--quiet"]].concat());
    assert!(stdout.contains("algorithm kld (nav2's algorithm), 500 to 2000 particles"), "{stdout}");
    std::fs::read_to_string(out).unwrap()
}

/// The ATE RMSE of a trajectory against the CSAIL join file, as `mcl evaluate` prints it.
fn ate(trajectory: &Path) -> f64 {
    let reference = path("data/mit_csail/mit-csail-406scans-raw-vs-corrected.txt");
    let frame = format!("map-alignment:{}:csail", path("data/maps/ALIGNMENT_derived.txt"));
    let t = trajectory.display().to_string();
    let stdout = runs(&["evaluate", "--estimate", &t, "--reference", &reference, "--align", &frame]);
    let line = stdout.lines().find(|l| l.starts_with("ATE position RMSE")).unwrap();
    line.split_whitespace().nth(3).unwrap().parse().unwrap()
}

#[test]
fn every_bag_format_gives_the_trajectory_of_the_carmen_log_it_holds() {
    let tmp = temp_dir("track");
    let dir = tmp.path();
    let fixtures = "crates/mcl-bags/fixtures";
    let ros1 = track(&path(&format!("{fixtures}/mit-csail.bag")), &dir.join("ros1.tum"));
    let mcap = track(&path(&format!("{fixtures}/mit-csail-ros2-mcap")), &dir.join("mcap.tum"));
    assert_eq!(ros1, mcap, "the ROS 1 and the MCAP bag give different trajectories");
    assert_eq!(ros1.lines().filter(|l| !l.starts_with('#')).count(), 1927);
    // The SQLite bag holds the first 200 scans: its trajectory is the start of the others'.
    let sqlite = track(&path(&format!("{fixtures}/mit-csail-ros2-sqlite")), &dir.join("sqlite.tum"));
    let head: Vec<&str> = sqlite.lines().filter(|l| !l.starts_with('#')).collect();
    let full: Vec<&str> = ros1.lines().filter(|l| !l.starts_with('#')).collect();
    assert!(head.len() > 100 && full.starts_with(&head), "{} poses", head.len());
    // The storage files themselves, not only their folders.
    let db3 = path(&format!("{fixtures}/mit-csail-ros2-sqlite/mit-csail-ros2-sqlite.db3"));
    assert_eq!(track(&db3, &dir.join("db3.tum")), sqlite);
    let file = path(&format!("{fixtures}/mit-csail-ros2-mcap/mit-csail-ros2-mcap.mcap"));
    assert_eq!(track(&file, &dir.join("file.tum")), mcap);
    // The CARMEN log `mcl convert` writes from the bag holds the same numbers: the same trajectory.
    let clf = dir.join("converted.clf");
    let c = clf.display().to_string();
    let said = runs(&["convert", "--bag", &path(&format!("{fixtures}/mit-csail.bag")), "--out", &c]);
    assert!(said.contains("1988 scans and 1988 odometry readings written"), "{said}");
    assert_eq!(track(&c, &dir.join("converted.tum")), ros1);
    // The original CARMEN log: ranges and angles differ by float32 rounding, and the ATE by at most a millimetre.
    let carmen = dir.join("carmen.tum");
    track(&path("data/mit_csail/mit-csail.clf.gz"), &carmen);
    let (a, b) = (ate(&carmen), ate(&dir.join("ros1.tum")));
    assert!((a - b).abs() <= 0.001 && a < 0.15, "ATE {a} m (CARMEN) against {b} m (bag)");
}

#[test]
fn a_bag_feeds_map_building_and_names_its_topics_when_one_is_missing() {
    let tmp = temp_dir("map");
    let dir = tmp.path();
    let bag = path("crates/mcl-bags/fixtures/intel-first300-ros2-mcap");
    let out = dir.join("intel.yaml").display().to_string();
    let said = runs(&["map", "--bag", &bag, "--out", &out]);
    assert!(said.contains("300 scans"), "{said}");
    assert!(dir.join("intel.pgm").exists());
    let (ok, _, stderr) = mcl(&["localize", "--bag", &bag, "--map", &out, "--scan-topic", "/base_scan", "--quiet"]);
    assert!(!ok && stderr.starts_with("error"), "{stderr}");
    assert!(
        stderr.contains("/base_scan") && stderr.contains("/scan (sensor_msgs/msg/LaserScan, 300 messages)"),
        "{stderr}"
    );
    // A file that is neither a log nor a bag is still refused by the log reader.
    let junk = dir.join("junk.bag");
    std::fs::write(&junk, "#ROSBAG V1.2\nnot really\n").unwrap();
    let (ok, _, stderr) = mcl(&["localize", "--bag", &junk.display().to_string(), "--map", &out, "--quiet"]);
    assert!(!ok && stderr.starts_with("error") && stderr.contains("junk.bag"), "{stderr}");
}
