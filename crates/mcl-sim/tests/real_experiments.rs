//! The real-data experiments in quick mode (the data built into mcl, as on a clean clone): each writes its CSV with
//! the columns docs/experiments.md describes, the figure, summary.md and manifest.json, caches what it trained or
//! built, and resumes.

use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

/// A fresh output folder `…/out` (not yet created) inside a folder of its own, so that the experiment's `cache/`
/// (beside its output folder) is this test's too. Returns the folder of its own, which removes both when dropped
/// (also when the test fails), and the output folder.
fn out_dir(name: &str) -> (TempDir, PathBuf) {
    let root = tempfile::Builder::new().prefix(&format!("mcl-real-exp-{name}-")).tempdir().unwrap();
    let out = root.path().join("out");
    (root, out)
}

fn run_quick(name: &str, dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl"))
        .args(["experiment", name, "--quick", "--out"])
        .arg(dir)
        // No data folder: the quick versions run on the data built into mcl, as on a clean clone or an installed
        // program.
        .env_remove("MCL_DATA_DIR")
        .output()
        .expect("run mcl");
    assert!(out.status.success(), "mcl experiment {name} --quick failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The CSV rows (header first) after checking the common files.
fn check_files(name: &str, dir: &Path, columns: &[&str]) -> Vec<Vec<String>> {
    let csv = std::fs::read_to_string(dir.join(format!("{name}.csv"))).expect("csv written");
    let rows: Vec<Vec<String>> = csv.lines().map(|l| l.split(',').map(str::to_string).collect()).collect();
    for c in columns {
        assert!(rows[0].iter().any(|h| h == c), "{name}.csv lacks column {c}: {:?}", rows[0]);
    }
    assert!(rows.len() > 1, "{name}.csv has no rows");
    assert!(rows.iter().all(|r| r.len() == rows[0].len()), "ragged {name}.csv");
    let png = image::open(dir.join(format!("{name}.png"))).expect("png figure");
    assert!(png.width() >= 600 && png.height() >= 400);
    assert!(std::fs::read_to_string(dir.join(format!("{name}.svg"))).expect("svg").contains("<svg"));
    let summary = std::fs::read_to_string(dir.join("summary.md")).expect("summary.md");
    assert!(summary.contains(name));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).expect("manifest")).unwrap();
    for field in ["git_revision", "config", "seed", "runs", "machine", "points"] {
        assert!(manifest.get(field).is_some(), "manifest lacks {field}");
    }
    rows
}

fn col(rows: &[Vec<String>], name: &str) -> usize {
    rows[0].iter().position(|h| h == name).unwrap()
}

fn value(rows: &[Vec<String>], dataset: &str, algorithm: &str, column: &str) -> f64 {
    let (d, a, c) = (col(rows, "dataset"), col(rows, "algorithm"), col(rows, column));
    rows.iter().find(|r| r[d] == dataset && r[a] == algorithm).unwrap_or_else(|| panic!("no row {dataset} {algorithm}"))
        [c]
        .parse()
        .unwrap()
}

#[test]
fn real_tracking_quick() {
    let (_root, dir) = out_dir("tracking");
    run_quick("real-tracking", &dir);
    let rows = check_files(
        "real-tracking",
        &dir,
        &["dataset", "algorithm", "particles", "runs", "ate_rmse_m", "ate_max_m", "rot_rmse_deg", "relations_used"],
    );
    for ds in ["csail", "intel"] {
        for alg in ["mcl", "mixture"] {
            // Tracking from the first reference pose on the fixtures stays within a few decimetres.
            let ate = value(&rows, ds, alg, "ate_rmse_m");
            assert!(ate < 0.3, "{ds} {alg}: ATE RMSE {ate} m");
        }
    }
    assert!(value(&rows, "intel", "mcl", "relations_used") > 0.0);
    // The learned samplers were cached beside the output folder and the Intel map written into it.
    // (The cache also holds the built-in data, unpacked.)
    let cached: Vec<_> = std::fs::read_dir(dir.parent().unwrap().join("cache"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "tree"))
        .collect();
    assert_eq!(cached.len(), 2, "{cached:?}");
    assert!(dir.join("maps/intel-built.yaml").exists() && dir.join("maps/intel-built.pgm").exists());
    // A second run resumes: same CSV, nothing retrained.
    let before = std::fs::read_to_string(dir.join("real-tracking.csv")).unwrap();
    run_quick("real-tracking", &dir);
    assert_eq!(before, std::fs::read_to_string(dir.join("real-tracking.csv")).unwrap());
}

#[test]
fn real_global_quick() {
    let (_root, dir) = out_dir("global");
    run_quick("real-global", &dir);
    let rows = check_files(
        "real-global",
        &dir,
        &["dataset", "algorithm", "particles", "runs", "successes", "median_converge_s", "in_best_cluster"],
    );
    for ds in ["csail", "wean1"] {
        for alg in ["mcl", "mcl-random", "augmented", "mixture"] {
            let s = value(&rows, ds, alg, "successes");
            assert!((0.0..=2.0).contains(&s), "{ds} {alg}: {s} successes of 2");
            // A median time to converge exactly when some run succeeded.
            assert_eq!(value(&rows, ds, alg, "median_converge_s").is_finite(), s > 0.0, "{ds} {alg}");
        }
    }
    // Wean has no reference: the runs that end at the place where most runs end with a good fit. Some run fits
    // well (Mixture-MCL's do on this log), so the place exists; CSAIL, with a reference, has none.
    let in_cluster: Vec<f64> = ["mcl", "mcl-random", "augmented", "mixture"]
        .iter()
        .map(|a| value(&rows, "wean1", a, "in_best_cluster"))
        .collect();
    assert!(in_cluster.iter().all(|n| (0.0..=2.0).contains(n)), "{in_cluster:?}");
    assert!(in_cluster.iter().sum::<f64>() >= 1.0, "{in_cluster:?}");
    let (d, c) = (col(&rows, "dataset"), col(&rows, "in_best_cluster"));
    assert!(rows.iter().filter(|r| r[d] == "csail").all(|r| r[c].is_empty()));
    // Even on the 139 scans of the CSAIL fixture, Mixture-MCL localises from a uniform start.
    assert!(value(&rows, "csail", "mixture", "successes") >= 1.0);
    assert!(dir.join("real-global-wean.png").exists());
}

#[test]
fn real_kidnap_quick() {
    let (_root, dir) = out_dir("kidnap");
    run_quick("real-kidnap", &dir);
    let rows = check_files("real-kidnap", &dir, &["dataset", "algorithm", "particles", "runs", "pct_time_over_2m"]);
    for ds in ["csail", "intel"] {
        for alg in ["mcl", "mcl-random", "mixture"] {
            let p = value(&rows, ds, alg, "pct_time_over_2m");
            assert!((0.0..=100.0).contains(&p), "{ds} {alg}: {p}%");
        }
    }
    let summary = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(summary.contains("Fig. 18") && summary.contains("70%"));
}
