//! The real-data commands on the repository's fixtures: `mcl localize` tracks CSAIL from the first reference pose
//! and `mcl evaluate` scores it; `mcl map` builds a map of the Intel lab from corrected scans that the raw scans
//! then localise in; `mcl tree` trains, saves and inspects a sampler that `mcl localize --tree` uses; `mcl render`
//! and `--render`/`--gif` write pictures; a nav2 parameter file is read as is.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

fn fx(p: &str) -> String {
    fixtures().join(p).display().to_string()
}

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-cli-commands-{name}-")).tempdir().unwrap()
}

fn ok(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl");
    assert!(
        out.status.success(),
        "mcl {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The value after `label` in the evaluation table (`ATE position RMSE   0.083 m ...` gives 0.083).
fn table_value(table: &str, label: &str) -> f64 {
    let line = table.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no `{label}` in\n{table}"));
    line[label.len()..].split_whitespace().next().unwrap().trim_end_matches('%').parse().unwrap()
}

/// The CSAIL join file and the `--reference-frame` / `--align` value that puts its poses in the map's frame.
fn csail_reference() -> (String, String) {
    (
        fx("logs/mit-csail-406scans-raw-vs-corrected.txt"),
        format!("map-alignment:{}:csail", fx("logs/ALIGNMENT_derived.txt")),
    )
}

/// `mcl localize` over the first 200 CSAIL scans from the first reference pose, seed 7, with a parameter file.
fn localize_csail_head(params: &str, out: &str) -> Output {
    let (join, align) = csail_reference();
    ok(&[
        "localize",
        "--log",
        &fx("logs/mit-csail-head200.clf"),
        "--map",
        &fx("maps/csail.yaml"),
        "--params",
        params,
        "--init",
        &format!("first-reference:{join}"),
        "--reference-frame",
        &align,
        "--out",
        out,
        "--seed",
        "7",
        "--quiet",
    ])
}

#[test]
fn csail_tracking_from_the_first_reference_pose_is_accurate_and_deterministic() {
    let tmp = temp_dir("csail");
    let dir = tmp.path();
    let traj = dir.join("csail.traj").display().to_string();
    let (join, align) = csail_reference();
    let run = |out: &str| localize_csail_head(&fx("real/params/nav2-default.yaml"), out);
    let out = run(&traj);
    assert!(String::from_utf8_lossy(&out.stdout).contains("filter updates"));
    // The trajectory starts at the scan of the first reference pose (scan 61 of the log) and has one line per
    // scan from there, with particle count, ESS and covariance.
    let text = std::fs::read_to_string(&traj).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(lines.len(), 200 - 61);
    assert_eq!(lines[0].split_whitespace().count(), 12);
    let json = dir.join("eval.json");
    let eval = ok(&[
        "evaluate",
        "--estimate",
        &traj,
        "--reference",
        &join,
        "--align",
        &align,
        "--json",
        &json.display().to_string(),
    ]);
    let table = String::from_utf8_lossy(&eval.stdout).into_owned();
    let rmse = table_value(&table, "ATE position RMSE");
    // The reference is accurate to a few centimetres; tracking on the first 139 scans stays well within 0.3 m.
    assert!(rmse < 0.3, "{table}");
    assert!(table_value(&table, "time within 0.25 m") > 80.0, "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!((report["evaluation"]["ate"]["position"]["rmse"].as_f64().unwrap() - rmse).abs() < 1e-3);
    // Without the alignment the reference is in another frame, tens of metres away.
    let unaligned = ok(&["evaluate", "--estimate", &traj, "--reference", &join]);
    assert!(table_value(&String::from_utf8_lossy(&unaligned.stdout), "ATE position RMSE") > 10.0);
    // The same seed gives the same trajectory.
    let again = dir.join("again.traj").display().to_string();
    run(&again);
    assert_eq!(text, std::fs::read_to_string(&again).unwrap());
    // The same run written as TUM (for evo) holds the same poses and scores the same.
    let tum = dir.join("csail.tum").display().to_string();
    run(&tum);
    let tum_text = std::fs::read_to_string(&tum).unwrap();
    let rows: Vec<&str> = tum_text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rows.len(), lines.len());
    assert!(rows.iter().all(|r| r.split_whitespace().count() == 8), "{}", rows[0]);
    assert!(rows[0].split_whitespace().next().unwrap().contains('.'), "a TUM timestamp has a decimal point");
    let scored = ok(&["evaluate", "--estimate", &tum, "--reference", &join, "--align", &align]);
    let tum_rmse = table_value(&String::from_utf8_lossy(&scored.stdout), "ATE position RMSE");
    assert!((tum_rmse - rmse).abs() < 1e-3, "TUM {tum_rmse} against {rmse}");
}

/// The beam model on the CSAIL map with the compressed range table (`beam_raycast: compressed_table`; the full
/// table would take 257 MB there): tracking stays as accurate as with the likelihood field.
#[test]
fn csail_tracking_with_the_beam_model_on_a_compressed_table() {
    let tmp = temp_dir("compressed");
    let dir = tmp.path();
    let params = dir.join("beam.yaml");
    std::fs::write(
        &params,
        "laser_model_type: beam\nz_hit: 0.8\nz_short: 0.1\nz_max: 0.05\nz_rand: 0.05\nbeam_raycast: compressed_table\n",
    )
    .unwrap();
    let traj = dir.join("beam.traj").display().to_string();
    let (join, align) = csail_reference();
    localize_csail_head(&params.display().to_string(), &traj);
    let eval = ok(&["evaluate", "--estimate", &traj, "--reference", &join, "--align", &align]);
    let table = String::from_utf8_lossy(&eval.stdout).into_owned();
    assert!(table_value(&table, "ATE position RMSE") < 0.3, "{table}");
    assert!(table_value(&table, "time within 0.25 m") > 80.0, "{table}");
}

#[test]
fn a_map_built_from_corrected_scans_serves_the_raw_scans() {
    let tmp = temp_dir("intel");
    let dir = tmp.path();
    let map = dir.join("intel.yaml").display().to_string();
    let out = ok(&["map", "--log", &fx("real/intel-corrected-first300scans.log.gz"), "--out", &map]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("300 scans"));
    let pgm = std::fs::read(dir.join("intel.pgm")).unwrap();
    assert!(pgm.starts_with(b"P5"));
    let traj = dir.join("intel.traj").display().to_string();
    let join = fx("logs/intel-910scans-raw-vs-corrected.txt");
    ok(&[
        "localize",
        "--log",
        &fx("real/intel-910scans-raw-odometry-first300.flaser.log.gz"),
        "--map",
        &map,
        "--init",
        &format!("first-reference:{join}"),
        "--out",
        &traj,
        "--quiet",
    ]);
    let eval = ok(&["evaluate", "--estimate", &traj, "--reference", &join, "--relations", &fx("logs/intel.relations")]);
    let table = String::from_utf8_lossy(&eval.stdout).into_owned();
    assert!(table_value(&table, "ATE position RMSE") < 0.3, "{table}");
    assert!(table.contains("relations (Kümmerle et al. 2009)") && table.contains(" used: "), "{table}");
}

#[test]
fn trees_train_save_inspect_and_serve_mixture_mcl() {
    let tmp = temp_dir("tree");
    let dir = tmp.path();
    let params = dir.join("p.yaml");
    std::fs::write(&params, "dual_training_scans: 5000\nalgorithm: mixture\nparticles: 300\n").unwrap();
    let tree = dir.join("csail.tree").display().to_string();
    let log = fx("logs/mit-csail-head200.clf");
    ok(&[
        "tree",
        "--map",
        &fx("maps/csail.yaml"),
        "--params",
        &params.display().to_string(),
        "--log",
        &log,
        "--out",
        &tree,
    ]);
    let inspect = ok(&["tree", "--inspect", &tree, "--map", &fx("maps/csail.yaml")]);
    let text = String::from_utf8_lossy(&inspect.stdout).into_owned();
    assert!(text.contains("5000") && text.contains("yes"), "{text}");
    let png_dir = dir.join("frames");
    let gif = dir.join("run.gif");
    let out = ok(&[
        "localize",
        "--log",
        &log,
        "--map",
        &fx("maps/csail.yaml"),
        "--params",
        &params.display().to_string(),
        "--tree",
        &tree,
        "--init",
        "uniform",
        "--render",
        &png_dir.display().to_string(),
        "--gif",
        &gif.display().to_string(),
        "--render-every",
        "40",
        "--render-size",
        "300",
        "--quiet",
    ]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("algorithm mixture"));
    let frames: Vec<_> = std::fs::read_dir(&png_dir).unwrap().filter_map(|e| e.ok()).collect();
    assert!(!frames.is_empty());
    let first = image::open(frames[0].path()).unwrap();
    assert_eq!(first.width().max(first.height()), 300);
    assert!(std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
    // A tree trained for other parameters is refused.
    let other = dir.join("q.yaml");
    std::fs::write(&other, "dual_training_scans: 6000\nalgorithm: mixture\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mcl"))
        .args(["localize", "--log", &log, "--map", &fx("maps/csail.yaml"), "--params", &other.display().to_string()])
        .args(["--tree", &tree, "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("csail.tree"));
}

#[test]
fn render_draws_a_trajectory_with_its_scans() {
    let tmp = temp_dir("render");
    let dir = tmp.path();
    let traj = dir.join("t.traj");
    // Three poses of the CSAIL fixture's scans 61.. (map frame) from the first reference pose onwards.
    std::fs::write(
        &traj,
        "1134864642.914187 49.62 43.30 -0.35\n1134864643.553180 49.60 43.10 0.43\n1134864644.193187 49.50 42.95 1.10\n",
    )
    .unwrap();
    let png = dir.join("t.png");
    let gif = dir.join("t.gif");
    ok(&[
        "render",
        "--map",
        &fx("maps/csail.yaml"),
        "--trajectory",
        &traj.display().to_string(),
        "--log",
        &fx("logs/mit-csail-head200.clf"),
        "--out",
        &png.display().to_string(),
        "--gif",
        &gif.display().to_string(),
        "--size",
        "400",
    ]);
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.width(), 400);
    // Scan end points are drawn in blue.
    assert!(img.pixels().any(|p| p.0 == [20, 90, 230]));
    assert!(std::fs::read(&gif).unwrap().starts_with(b"GIF89a"));
}
