//! Every experiment runs in quick mode and writes its files: the CSV with its columns, the figure as PNG
//! and SVG, summary.md and manifest.json.

use std::path::Path;
use std::process::Command;
use tempfile::TempDir;

/// A fresh output folder under the system's temporary folder, removed when dropped (also when the test fails).
fn out_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-sim-exp-{name}-")).tempdir().unwrap()
}

fn run_quick(name: &str, dir: &Path) {
    run_quick_with(name, dir, &[]);
}

fn run_quick_with(name: &str, dir: &Path, extra: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl"))
        .args(["experiment", name, "--quick", "--out"])
        .arg(dir)
        .args(extra)
        .output()
        .expect("run mcl");
    assert!(out.status.success(), "mcl experiment {name} --quick failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

/// Checks the common files and returns the CSV rows (header first).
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
    let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).expect("svg figure");
    assert!(svg.contains("<svg"));
    let summary = std::fs::read_to_string(dir.join("summary.md")).expect("summary.md");
    assert!(summary.contains(name), "summary.md names the experiment");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).expect("manifest")).unwrap();
    for field in ["git_revision", "config", "seed", "runs", "machine", "points"] {
        assert!(manifest.get(field).is_some(), "manifest lacks {field}");
    }
    rows
}

fn column(rows: &[Vec<String>], name: &str) -> usize {
    rows[0].iter().position(|h| h == name).unwrap()
}

#[test]
fn noise_sweep_quick_writes_its_files_and_shows_the_low_noise_failure_of_mcl() {
    let tmp = out_dir("noise-sweep");
    let dir = tmp.path();
    run_quick("noise-sweep", dir);
    let rows = check_files(
        "noise-sweep",
        dir,
        &["algorithm", "particles", "noise", "runs", "mean_error_cm", "ci95_cm", "median_error_cm"],
    );
    let (a, m, p, e) = (
        column(&rows, "algorithm"),
        column(&rows, "particles"),
        column(&rows, "noise"),
        column(&rows, "mean_error_cm"),
    );
    let find = |alg: &str, particles: &str, noise: &str| -> f64 {
        rows.iter()
            .find(|r| r[a] == alg && r[m] == particles && r[p] == noise)
            .map(|r| r[e].parse().unwrap())
            .unwrap_or_else(|| panic!("no row {alg} {particles} {noise}"))
    };
    // The article's central effect is strong enough to show in quick mode: at 1% noise plain MCL fails where
    // Mixture-MCL localises.
    assert!(find("mcl", "1000", "0.01") > 2.0 * find("mixture", "1000", "0.01"));
    for f in ["fig10.png", "fig12.png", "fig13.png", "fig15.png"] {
        assert!(dir.join(f).exists(), "{f} written");
    }
    // Running again resumes: nothing is recomputed and the files are the same.
    let before = std::fs::read_to_string(dir.join("noise-sweep.csv")).unwrap();
    run_quick("noise-sweep", dir);
    assert_eq!(before, std::fs::read_to_string(dir.join("noise-sweep.csv")).unwrap());
}

/// Mean of `mean_error_cm` over steps `from..=to` of one algorithm in a per-step CSV (every step must be there).
fn step_window(rows: &[Vec<String>], alg: &str, from: usize, to: usize) -> f64 {
    let (a, s, e) = (column(rows, "algorithm"), column(rows, "step"), column(rows, "mean_error_cm"));
    let v: Vec<f64> = rows
        .iter()
        .skip(1)
        .filter(|r| r[a] == alg)
        .filter(|r| (from..=to).contains(&r[s].parse::<usize>().unwrap()))
        .map(|r| r[e].parse().unwrap())
        .collect();
    assert_eq!(v.len(), to - from + 1, "{alg} has every step {from}..={to}");
    assert!(v.iter().all(|x: &f64| x.is_finite() && *x >= 0.0), "{alg}: errors are finite");
    v.iter().sum::<f64>() / v.len() as f64
}

const KIDNAP_ALGORITHMS: [&str; 5] = ["mcl", "mcl-random", "mixture", "augmented", "sensor-resetting"];

#[test]
fn kidnap_quick_writes_per_step_errors_and_plain_mcl_does_not_recover() {
    let tmp = out_dir("kidnap");
    let dir = tmp.path();
    run_quick("kidnap", dir);
    let rows = check_files("kidnap", dir, &["algorithm", "particles", "step", "runs", "mean_error_cm", "ci95_cm"]);
    for alg in KIDNAP_ALGORITHMS {
        step_window(&rows, alg, 1, 200);
    }
    // Plain MCL is still lost at the end; Mixture-MCL is back near its pre-kidnap error.
    assert!(step_window(&rows, "mcl", 181, 200) > 2.0 * step_window(&rows, "mcl", 81, 100));
    assert!(step_window(&rows, "mixture", 181, 200) < step_window(&rows, "mcl", 181, 200));
}

#[test]
fn sample_size_quick_shows_mcl_needing_many_samples_at_low_noise() {
    let tmp = out_dir("sample-size");
    let dir = tmp.path();
    run_quick("sample-size", dir);
    let rows = check_files("sample-size", dir, &["algorithm", "particles", "step", "runs", "mean_error_cm", "noise"]);
    let (a, m, s, e, p) = (
        column(&rows, "algorithm"),
        column(&rows, "particles"),
        column(&rows, "step"),
        column(&rows, "mean_error_cm"),
        column(&rows, "noise"),
    );
    let last = rows.iter().skip(1).map(|r| r[s].parse::<usize>().unwrap()).max().unwrap();
    let final_error = |alg: &str, particles: &str| -> f64 {
        rows.iter()
            .find(|r| r[a] == alg && r[m] == particles && r[p] == "0.01" && r[s] == last.to_string())
            .map(|r| r[e].parse().unwrap())
            .unwrap_or_else(|| panic!("no row {alg} m={particles} at 1% step {last}"))
    };
    // At 1% noise plain MCL with 50 samples is lost where 2000 samples localise, and Mixture-MCL with 50 samples
    // does better than plain MCL with 50.
    assert!(final_error("mcl", "50") > 3.0 * final_error("mcl", "2000"));
    assert!(final_error("mixture", "50") < final_error("mcl", "50"));
}

#[test]
fn laser_kidnap_quick_tracks_from_a_known_start_and_the_kidnap_costs_accuracy() {
    let tmp = out_dir("laser-kidnap");
    let dir = tmp.path();
    run_quick_with("laser-kidnap", dir, &["--kidnap", "teleport", "--start", "known"]);
    let rows =
        check_files("laser-kidnap", dir, &["algorithm", "particles", "step", "runs", "mean_error_cm", "parameter"]);
    for alg in KIDNAP_ALGORITHMS {
        step_window(&rows, alg, 1, 80);
    }
    // Quick mode kidnaps after step 40: MCL tracks with the 60-beam laser before (well under half a metre) and is
    // far off after.
    let before = step_window(&rows, "mcl", 21, 40);
    assert!(before < 50.0, "MCL tracks before the kidnap: {before} cm");
    assert!(step_window(&rows, "mcl", 41, 80) > 3.0 * before);
}

/// The percentages of the time lost in a failures run's summary table, by algorithm label.
fn time_lost(dir: &Path) -> Vec<(String, f64)> {
    let summary = std::fs::read_to_string(dir.join("summary.md")).expect("summary.md");
    let header = summary.lines().position(|l| l.starts_with("| algorithm | time more than 200 cm off")).expect("table");
    let rows = summary.lines().skip(header + 2).take_while(|l| l.starts_with("| "));
    let cell = |l: &str, k: usize| l.split('|').nth(k).unwrap().trim().to_string();
    rows.map(|l| (cell(l, 1), cell(l, 2).split(' ').next().unwrap().parse().unwrap())).collect()
}

/// Runs a quick laser-kidnap or sonar-kidnap into `folder`, checks its files and that every algorithm has all 120
/// steps; the output folder (removed when dropped) and the CSV rows.
fn quick_map_kidnap(name: &str, folder: &str) -> (TempDir, Vec<Vec<String>>) {
    let dir = out_dir(folder);
    run_quick(name, dir.path());
    let rows = check_files(name, dir.path(), &["algorithm", "particles", "step", "runs", "mean_error_cm", "parameter"]);
    for alg in KIDNAP_ALGORITHMS {
        step_window(&rows, alg, 1, 120);
    }
    (dir, rows)
}

#[test]
fn laser_kidnap_quick_with_odometry_failures_scores_the_time_lost() {
    let (dir, rows) = quick_map_kidnap("laser-kidnap", "laser-kidnap-failures");
    // The runs start at the true pose, and MCL with nav2's likelihood field tracks it at first.
    assert!(step_window(&rows, "mcl", 1, 10) < 50.0);
    let lost = time_lost(dir.path());
    assert_eq!(lost.len(), KIDNAP_ALGORITHMS.len(), "{lost:?}");
    assert!(lost.iter().all(|(_, p)| (0.0..=100.0).contains(p)), "{lost:?}");
}

#[test]
fn sonar_kidnap_quick_writes_every_algorithm_and_step() {
    let (dir, rows) = quick_map_kidnap("sonar-kidnap", "sonar-kidnap");
    // 12 sonars are enough to track from the true start for the first steps.
    assert!(step_window(&rows, "mcl", 1, 10) < 100.0);
    assert_eq!(time_lost(dir.path()).len(), KIDNAP_ALGORITHMS.len());
}

#[test]
fn ceiling_quick_tracks_until_the_odometry_jump() {
    let tmp = out_dir("ceiling");
    let dir = tmp.path();
    run_quick("ceiling", dir);
    let rows = check_files("ceiling", dir, &["algorithm", "particles", "step", "runs", "mean_error_cm", "time_s"]);
    for alg in KIDNAP_ALGORITHMS {
        step_window(&rows, alg, 1, 120);
    }
    // The ceiling scenario starts at the true pose: plain MCL tracks to within a metre until the odometry jump after
    // step 60, and is lost after it.
    let before = step_window(&rows, "mcl", 41, 60);
    assert!(before < 100.0, "{before}");
    assert!(step_window(&rows, "mcl", 101, 120) > 2.0 * before);
}

#[test]
fn grid_vs_mcl_quick_finer_grids_are_more_accurate() {
    let tmp = out_dir("grid-vs-mcl");
    let dir = tmp.path();
    run_quick("grid-vs-mcl", dir);
    let rows = check_files(
        "grid-vs-mcl",
        dir,
        &["method", "resolution_cm", "particles", "runs", "mean_error_cm", "ci95_cm", "update_ms", "sensor"],
    );
    assert!(dir.join("fig7b.png").exists());
    let (method, res, m, e) = (
        column(&rows, "method"),
        column(&rows, "resolution_cm"),
        column(&rows, "particles"),
        column(&rows, "mean_error_cm"),
    );
    let error = |f: &dyn Fn(&Vec<String>) -> bool| -> f64 {
        rows.iter().skip(1).find(|r| f(r)).map(|r| r[e].parse().unwrap()).expect("row present")
    };
    let grid32 = error(&|r| r[method] == "grid" && r[res] == "32");
    let grid64 = error(&|r| r[method] == "grid" && r[res] == "64");
    let mcl1000 = error(&|r| r[method] == "mcl" && r[m] == "1000");
    assert!(grid32 < grid64, "32 cm grid {grid32} cm vs 64 cm grid {grid64} cm");
    assert!(mcl1000 < grid32, "MCL with 1000 samples {mcl1000} cm vs 32 cm grid {grid32} cm");
}

#[test]
fn timing_quick_measures_every_configuration() {
    let tmp = out_dir("timing");
    let dir = tmp.path();
    run_quick("timing", dir);
    let rows = check_files(
        "timing",
        dir,
        &["algorithm", "sensor", "raycast", "particles", "threads", "update_us_median", "tree_build_share"],
    );
    assert!(dir.join("fig21b.png").exists() && dir.join("fig22.png").exists());
    let (a, s, r, m, t, u, share) = (
        column(&rows, "algorithm"),
        column(&rows, "sensor"),
        column(&rows, "raycast"),
        column(&rows, "particles"),
        column(&rows, "threads"),
        column(&rows, "update_us_median"),
        column(&rows, "tree_build_share"),
    );
    // Times are measurements (never compared in a test); the experiment must measure every combination.
    for alg in ["mcl", "mixture"] {
        for (sensor, raycast) in
            [("bearing", "none"), ("laser", "table"), ("laser", "online"), ("laser", "compressed"), ("sonar", "table")]
        {
            for threads in ["1", "2"] {
                let row = rows
                    .iter()
                    .find(|x| x[a] == alg && x[s] == sensor && x[r] == raycast && x[m] == "1000" && x[t] == threads)
                    .unwrap_or_else(|| panic!("no timing row {alg} {sensor} {raycast} m=1000 {threads} threads"));
                let us: f64 = row[u].parse().unwrap();
                let tree: f64 = row[share].parse().unwrap();
                assert!(us > 0.0 && us.is_finite());
                assert!((0.0..1.0).contains(&tree));
                assert_eq!(alg == "mcl", tree == 0.0, "only Mixture-MCL builds a tree");
            }
        }
    }
}
