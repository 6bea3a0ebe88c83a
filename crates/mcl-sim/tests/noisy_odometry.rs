//! `noisy-odometry`: the datasets it builds from the data folder (the dense CSAIL log holds the join file's corrected
//! poses at its keyframes, the simulated odometry errs by the stated law on the real trajectory), and its quick run
//! (tracking within physical bounds, the figures it reports are the runs' own, one and two threads agree).

use mcl_geometry::{Pose2, angle_diff};
use mcl_scenarios::odometry_noise::OdometryNoise;
use mcl_sim::experiments::noisy_odometry::{load_corrected, noisy_odometry};
use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-noisy-{name}-")).tempdir().unwrap()
}

/// The data folder built into the program, written under `dir`.
fn data(dir: &Path) -> PathBuf {
    mcl_sim::datasets::data_dir(dir).expect("the embedded data folder")
}

#[test]
fn the_dense_csail_log_passes_through_the_corrected_keyframes() {
    let dir = temp("dense");
    let data = data(dir.path());
    let (dense, mapped) = load_corrected("csail-dense", &data, false).unwrap();
    let join = mcl_logs::read_join_file(data.join("mit_csail/mit-csail-406scans-raw-vs-corrected.txt")).unwrap();
    // Every raw scan from the first keyframe (raw scan 61) to the last (1916), at 0-based raw indices.
    let first = join.rows[0].raw_index.unwrap();
    assert_eq!((first, join.rows.last().unwrap().raw_index), (61, Some(1916)));
    assert_eq!(dense.truth.len(), 1916 - 61 + 1);
    assert_eq!(dense.map, "csail");
    // At each keyframe: the join file's corrected pose, the raw scan's time, and the corrected log's scan (the same
    // ranges, which is how the join file matched them).
    let corrected: Vec<_> = mapped.scans().collect();
    let scans: Vec<_> = dense.log.scans().collect();
    for (k, row) in join.rows.iter().enumerate() {
        let j = row.raw_index.unwrap() - first;
        assert!(dense.truth[j].distance(&row.corrected) < 1e-9, "keyframe {k}");
        assert_eq!(dense.times[j], row.timestamp, "keyframe {k}");
        assert_eq!(scans[j].ranges, corrected[k].ranges, "keyframe {k}");
    }
    // Between keyframes the truth is raw odometry plus a share of what odometry misses over the interval, so it is
    // off by at most that miss: below 0.46 m and 24° on every CSAIL interval (docs/experiments.md).
    let raw: Vec<Pose2> = join.rows.iter().map(|r| r.raw_odometry).collect();
    for (w, r) in join.rows.windows(2).zip(raw.windows(2)) {
        let miss = w[0].corrected.compose(&r[0].between(&r[1])).between(&w[1].corrected);
        assert!(miss.x.hypot(miss.y) < 0.46 && miss.theta.abs() < 24f64.to_radians(), "{miss:?}");
    }
    // The CSAIL log's times come from the join file (its own timestamps have 6 significant digits).
    let (csail, _) = load_corrected("csail", &data, false).unwrap();
    assert_eq!(csail.times, join.rows.iter().map(|r| r.timestamp).collect::<Vec<_>>());
    dir.close().unwrap();
}

#[test]
fn the_simulated_odometry_errs_by_the_stated_law_on_the_real_trajectories() {
    let dir = temp("law");
    let data = data(dir.path());
    let noise = OdometryNoise::default();
    for name in ["csail", "freiburg-101", "intel"] {
        let (c, _) = load_corrected(name, &data, false).unwrap();
        // Standardised increment errors are N(0, 1): over the 3(n − 1) of runs 0 and 1, Σz² is χ²(ν); the bounds
        // are the Wilson–Hilferty quantiles at ±4.9 standard deviations.
        let mut sum_sq = 0.0;
        let mut nu = 0.0f64;
        for r in 0..2 {
            let odom = noisy_odometry(&c, &noise, 1, name, r).unwrap();
            assert_eq!(odom[0], c.truth[0]);
            for (t, o) in c.truth.windows(2).zip(odom.windows(2)) {
                let (rel, got) = (t[0].between(&t[1]), o[0].between(&o[1]));
                let (st, sr) = noise.spreads(&rel);
                let z = [(got.x - rel.x) / st, (got.y - rel.y) / st, angle_diff(got.theta, rel.theta) / sr];
                sum_sq += z.iter().map(|z| z * z).sum::<f64>();
                nu += 3.0;
            }
        }
        let q = |z: f64| nu * (1.0 - 2.0 / (9.0 * nu) + z * (2.0 / (9.0 * nu)).sqrt()).powi(3);
        assert!((q(-4.9)..=q(4.9)).contains(&sum_sq), "{name}: Σz² = {sum_sq} over {nu}");
        // Runs differ, and the same run is the same.
        assert_ne!(noisy_odometry(&c, &noise, 1, name, 0).unwrap(), noisy_odometry(&c, &noise, 1, name, 1).unwrap());
        assert_eq!(noisy_odometry(&c, &noise, 1, name, 3).unwrap(), noisy_odometry(&c, &noise, 1, name, 3).unwrap());
    }
    dir.close().unwrap();
}

fn run_quick(out: &Path, threads: &str) {
    let status = Command::new(env!("CARGO_BIN_EXE_mcl"))
        .args(["experiment", "noisy-odometry", "--quick", "--threads", threads, "--out"])
        .arg(out)
        .output()
        .expect("run mcl");
    assert!(status.status.success(), "noisy-odometry --quick failed:\n{}", String::from_utf8_lossy(&status.stderr));
}

fn table(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines().map(|l| l.split(',').map(str::to_string).collect()).collect()
}

fn value(rows: &[Vec<String>], dataset: &str, algorithm: &str, column: &str) -> f64 {
    let c = rows[0].iter().position(|h| h == column).unwrap_or_else(|| panic!("no column {column}"));
    let row = rows.iter().find(|r| r[0] == dataset && r[1] == algorithm).unwrap_or_else(|| panic!("no {dataset}"));
    row[c].parse().unwrap()
}

#[test]
fn the_quick_run_tracks_and_reproduces_on_one_and_two_threads() {
    let dir = temp("quick");
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    run_quick(&one, "1");
    run_quick(&two, "2");
    for file in ["noisy-odometry.csv", "noisy-odometry-kidnap.csv"] {
        let a = std::fs::read_to_string(one.join(file)).unwrap();
        assert_eq!(a, std::fs::read_to_string(two.join(file)).unwrap(), "{file} differs between 1 and 2 threads");
    }
    let track = table(&one.join("noisy-odometry.csv"));
    let kidnap = table(&one.join("noisy-odometry-kidnap.csv"));
    // 4 datasets × 5 algorithms in each stage, 2 runs each.
    assert_eq!((track.len(), kidnap.len()), (21, 21));
    // Tracking from the true start on a map built from the same corrected scans (5 cm cells), with an update at
    // (nearly) every scan: MCL's RMS error stays below the likelihood field's σ_hit = 0.2 m, the spread the sensor
    // model allows each beam's end point (a filter that loses track is off by metres, not decimetres), and it is
    // never 1 m off.
    for ds in ["csail", "csail-dense", "freiburg-101", "intel"] {
        let ate = value(&track, ds, "mcl", "median_ate_m");
        assert!(ate > 0.0 && ate < 0.2, "{ds}: MCL's median ATE {ate} m");
        assert_eq!(value(&track, ds, "mcl", "runs_over_1m"), 0.0, "{ds}");
        // Without help, the simulated odometry drifts well beyond the filter's error.
        assert!(value(&track, ds, "mcl", "median_odometry_rmse_m") > 2.0 * ate, "{ds}");
    }
    // The odometry figure the experiment reports is that of the simulated odometry of runs 0 and 1.
    let cached = data(&dir.path().join("cache"));
    let noise = OdometryNoise::default();
    let (c, _) = load_corrected("csail", &cached, true).unwrap();
    let rmse = |r: u64| {
        let odom = noisy_odometry(&c, &noise, 1, "csail", r).unwrap();
        let s: f64 = odom.iter().zip(&c.truth).map(|(o, t): (&Pose2, &Pose2)| o.distance(t).powi(2)).sum();
        (s / odom.len() as f64).sqrt()
    };
    let median = 0.5 * (rmse(0) + rmse(1));
    assert!((value(&track, "csail", "mcl", "median_odometry_rmse_m") - median).abs() < 1e-3, "{median}");
    // Kidnapping: shares of time are percentages.
    for row in &kidnap[1..] {
        let pct: f64 = row[4].parse().unwrap();
        assert!((0.0..=100.0).contains(&pct), "{row:?}");
    }
    let summary = std::fs::read_to_string(one.join("summary.md")).unwrap();
    assert!(summary.contains("## Kidnapping") && summary.contains("## Checks") && summary.contains("| csail-dense |"));
    assert!(one.join("noisy-odometry.png").exists() && one.join("maps/intel-corrected.yaml").exists());
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["runs"], 2);
    dir.close().unwrap();
}
