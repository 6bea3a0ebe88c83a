//! The frame and laser-mounting conventions of the real data, checked against the maps: at the reference poses
//! (SLAM-corrected, mapped into the map by the data folder's alignment), the scans fit the map best with the laser at
//! the robot's centre, as the logs' `robot_frontlaser_offset 0.0` says (the FLASER lines of the raw logs carry the
//! same pose twice, so they cannot tell). CSAIL runs on the repository's fixtures, Intel on its data folder.

use mcl_geometry::Pose2;
use mcl_localizer::inputs::{FrameSpec, read_log, read_map, read_reference};
use mcl_localizer::laser::{ScanConversion, scan_fit};
use mcl_logs::Trajectory;
use std::path::{Path, PathBuf};

/// The repository the tests run in.
fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..")
}

/// Mean scan fit (share of returns within 10 cm of an occupied cell) of the log's scans at the reference poses,
/// with the laser `dx` metres ahead of the robot's centre.
fn mean_fit(log: &Path, map: &Path, reference: &Trajectory, dx: f64) -> f64 {
    let (log, _) = read_log(log, None).unwrap();
    let map = read_map(map).unwrap().grid;
    let conv = ScanConversion { laser_pose: Some(Pose2::new(dx, 0.0, 0.0)), min_range: None };
    let (mut sum, mut n) = (0.0, 0usize);
    for s in log.scans() {
        let Some(r) = reference.points.iter().find(|p| (p.timestamp - s.timestamp).abs() < 1e-4) else { continue };
        if let Some(f) = scan_fit(&map, &conv.convert(s), &r.pose, 0.1) {
            sum += f;
            n += 1;
        }
    }
    assert!(n > 20, "only {n} scans have a reference pose");
    sum / n as f64
}

/// The fits for laser offsets −0.3 … +0.3 m; returns them with the best offset.
fn fits(log: &Path, map: &Path, reference: &Trajectory) -> (Vec<(f64, f64)>, f64) {
    let v: Vec<(f64, f64)> =
        (-3..=3).map(|k| k as f64 * 0.1).map(|dx| (dx, mean_fit(log, map, reference, dx))).collect();
    let best = v.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    (v, best)
}

#[test]
fn csail_scans_fit_the_map_with_the_laser_at_the_centre() {
    let fx = repo().join("fixtures");
    let align = FrameSpec::MapAlignment { file: fx.join("logs/ALIGNMENT_derived.txt"), name: "csail".into() };
    let reference = read_reference(&fx.join("logs/mit-csail-406scans-raw-vs-corrected.txt"))
        .unwrap()
        .transformed(&align.resolve().unwrap().unwrap());
    let (v, best) = fits(&fx.join("logs/mit-csail-head200.clf"), &fx.join("maps/csail.yaml"), &reference);
    println!("CSAIL mean fit by laser offset: {v:?}");
    assert_eq!(best, 0.0, "{v:?}");
    let at_zero = v.iter().find(|(dx, _)| *dx == 0.0).unwrap().1;
    assert!(at_zero > 0.8, "the corrected poses and the map agree: {at_zero}");
    // Without the alignment the scans land anywhere: the frames differ by 130°.
    let raw = read_reference(&fx.join("logs/mit-csail-406scans-raw-vs-corrected.txt")).unwrap();
    let unaligned = mean_fit(&fx.join("logs/mit-csail-head200.clf"), &fx.join("maps/csail.yaml"), &raw, 0.0);
    assert!(unaligned < 0.3, "{unaligned}");
}

#[test]
fn intel_scans_fit_the_independent_map_best_with_the_laser_at_the_centre() {
    let data = repo().join("data");
    let (log, map, join, align_file) = (
        data.join("intel_lab/intel-910scans-raw-odometry.flaser.log.gz"),
        data.join("maps/intel.yaml"),
        data.join("intel_lab/intel-910scans-raw-vs-corrected.txt"),
        data.join("maps/ALIGNMENT_derived.txt"),
    );
    let align = FrameSpec::MapAlignment { file: align_file, name: "intel".into() };
    let reference = read_reference(&join).unwrap().transformed(&align.resolve().unwrap().unwrap());
    let (v, best) = fits(&log, &map, &reference);
    println!("Intel (intel.pgm) mean fit by laser offset: {v:?}");
    assert_eq!(best, 0.0, "{v:?}");
}
