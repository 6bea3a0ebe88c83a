//! Bad input to the real-data commands: every broken file gives an error naming the file and the line (or the
//! field), and a non-zero exit, never a panic; every subcommand's `--help` is complete enough to follow.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-cli-errors-{name}-")).tempdir().unwrap()
}

fn mcl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl")
}

/// Runs `mcl`, expects failure, and returns stderr after checking it is an error message and not a panic.
fn fails(args: &[&str]) -> String {
    let out = mcl(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "mcl {args:?} succeeded:\n{}", String::from_utf8_lossy(&out.stdout));
    assert!(!stderr.contains("panicked"), "mcl {args:?} panicked:\n{stderr}");
    assert!(stderr.starts_with("error") || stderr.contains("\nerror"), "no error message for {args:?}:\n{stderr}");
    stderr
}

fn csail_map() -> String {
    fixtures().join("maps/csail.yaml").display().to_string()
}

/// A valid CSAIL scan line (three beams) with a token replaced.
fn flaser(ranges: &str) -> String {
    format!("FLASER 3 {ranges} 1.0 2.0 0.5 1.0 2.0 0.5 100.0 b21 0.1\n")
}

#[test]
fn malformed_logs_name_the_file_and_line() {
    let tmp = temp_dir("logs");
    let dir = tmp.path();
    let cases = [
        ("nan-token.clf", format!("# header\n{}{}", flaser("1.0 1.5 2.0"), flaser("1.0 abc 2.0")), ":3", "range[1]"),
        ("negative.clf", format!("{}{}", flaser("1.0 1.5 2.0"), flaser("1.0 -1.5 2.0")), ":2", "negative"),
        ("truncated.clf", format!("{}FLASER 3 1.0 1.5 2.0 1.0 2.0\n", flaser("1.0 1.5 2.0")), ":2", "truncated"),
        ("beams.clf", "FLASER 5 1.0 1.5 2.0 1.0 2.0 0.5 1.0 2.0 0.5 100.0 b21 0.1\n".to_string(), ":1", ""),
        ("cmu.log", "O 100 200 0.5 0.1\nL 100 200 0.5 125 200 0.5 300 300 1.0\n".to_string(), ":2", ""),
        ("garbage.log", "\n\nhello world 1 2 3\n".to_string(), ":3", "format"),
    ];
    for (name, text, line, what) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let p = path.display().to_string();
        let err = fails(&["localize", "--log", &p, "--map", &csail_map(), "--quiet"]);
        assert!(err.contains(&format!("{name}{line}")), "{name}: the error does not name the file and line:\n{err}");
        assert!(err.contains(what), "{name}: the error does not say `{what}`:\n{err}");
    }
    // A log without laser scans is an error too.
    let path = dir.join("odom-only.clf");
    std::fs::write(&path, "ODOM 1 2 0.5 0 0 0 100.0 b21 0.1\n").unwrap();
    let err = fails(&["localize", "--log", &path.display().to_string(), "--map", &csail_map(), "--quiet"]);
    assert!(err.contains("odom-only.clf") && err.contains("no laser scans"), "{err}");
    // A missing file is named.
    let err = fails(&["localize", "--log", "/nonexistent/x.clf", "--map", &csail_map()]);
    assert!(err.contains("/nonexistent/x.clf"), "{err}");
}

#[test]
fn malformed_maps_name_the_file_and_field() {
    let tmp = temp_dir("maps");
    let dir = tmp.path();
    let log = fixtures().join("logs/mit-csail-head200.clf").display().to_string();
    let pgm = "P5\n4 3\n255\n".to_string();
    let mut bytes = pgm.into_bytes();
    bytes.extend_from_slice(&[254u8; 12]);
    std::fs::write(dir.join("ok.pgm"), &bytes).unwrap();
    std::fs::write(dir.join("short.pgm"), &bytes[..bytes.len() - 5]).unwrap();
    let yaml = |image: &str, resolution: &str| {
        format!(
            "image: {image}\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
        )
    };
    let cases = [
        ("bad-resolution.yaml", yaml("ok.pgm", "-0.05"), "bad-resolution.yaml:2", "resolution"),
        ("unknown-key.yaml", format!("{}colour: red\n", yaml("ok.pgm", "0.05")), "unknown-key.yaml:7", "colour"),
        ("truncated-image.yaml", yaml("short.pgm", "0.05"), "short.pgm", "PGM"),
        ("missing-image.yaml", yaml("nowhere.pgm", "0.05"), "nowhere.pgm", ""),
        ("syntax.yaml", "image: [ok.pgm\nresolution: 0.05\n".to_string(), "syntax.yaml:", "YAML"),
    ];
    for (name, text, at, what) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        // --strict: a key map_server does not define is an error (by default a warning; tests/trust_warnings.rs).
        let err = fails(&["localize", "--log", &log, "--map", &path.display().to_string(), "--quiet", "--strict"]);
        assert!(err.contains(at), "{name}: the error does not name `{at}`:\n{err}");
        assert!(err.contains(what), "{name}: the error does not say `{what}`:\n{err}");
    }
    // A map without free space cannot be localised in.
    let mut occupied = b"P5\n4 3\n255\n".to_vec();
    occupied.extend_from_slice(&[0u8; 12]);
    std::fs::write(dir.join("walls.pgm"), &occupied).unwrap();
    std::fs::write(dir.join("walls.yaml"), yaml("walls.pgm", "0.05")).unwrap();
    let err = fails(&["localize", "--log", &log, "--map", &dir.join("walls.yaml").display().to_string(), "--quiet"]);
    assert!(err.contains("walls.yaml") && err.contains("free"), "{err}");
    let err = fails(&["localize", "--log", &log, "--map", &dir.join("ok.png").display().to_string()]);
    assert!(err.contains("ok.png"), "{err}");
}

#[test]
fn bad_parameter_files_name_the_line_and_key() {
    let tmp = temp_dir("params");
    let dir = tmp.path();
    let log = fixtures().join("logs/mit-csail-head200.clf").display().to_string();
    let cases = [
        ("unknown.yaml", "alpha1: 0.2\nsigma_hitt: 0.2\n", "unknown.yaml:2", "sigma_hitt"),
        ("nested.yaml", "amcl:\n  ros__parameters:\n    max_beams: 60\n    z_rand: 1.5\n", "nested.yaml:4", "z_rand"),
        ("negative.yaml", "sigma_hit: -1\n", "negative.yaml:1", "sigma_hit"),
        ("type.yaml", "max_particles: lots\n", "type.yaml:1", "max_particles"),
        ("sum.yaml", "laser_model_type: beam\n", "sum.yaml", "z_hit"),
        ("zero.yaml", "particles: 0\n", "zero.yaml:1", "particles"),
        ("far.yaml", "set_initial_pose: true\ninitial_pose: {x: 1e308, y: 0, yaw: 0}\n", "far.yaml:2", "±1e8 m"),
    ];
    for (name, text, at, key) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--params", &path.display().to_string()]);
        assert!(err.contains(at) && err.contains(key), "{name}: expected `{at}` and `{key}` in:\n{err}");
    }
    let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--particles", "0", "--quiet"]);
    assert!(err.contains("particles"), "{err}");
    let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--init", "known:1,2"]);
    assert!(err.contains("known:X,Y,THETA"), "{err}");
    let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--init", "known:1e308,0,0"]);
    assert!(err.contains("within ±1e8 m"), "{err}");
    let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--algorithm", "grid-markov"]);
    assert!(err.contains("unknown algorithm"), "{err}");
}

#[test]
fn messages_name_the_parameter_and_stay_short() {
    let tmp = temp_dir("messages");
    let dir = tmp.path();
    let log = fixtures().join("logs/mit-csail-head200.clf").display().to_string();
    let long = "x".repeat(10_000);
    let cases = [
        // A value the YAML parser refuses by position is named by the key on its line, flat or nested.
        ("nan.yaml", "alpha1: 0.2\nsigma_hit: .nan\n".to_string(), "nan.yaml:2: parameter 'sigma_hit'", "finite"),
        ("inf.yaml", "amcl:\n  ros__parameters:\n    z_hit: 1e400\n".into(), "inf.yaml:3: parameter 'z_hit'", "finite"),
        // Numbers far from one are shown in scientific form, long strings cut with their length.
        ("tiny.yaml", "alpha1: -1e-300\n".into(), "parameter 'alpha1': -1e-300 is out of range", ""),
        ("long.yaml", format!("laser_model_type: {long}\n"), "parameter 'laser_model_type': \"xxxxx", "(10000 bytes)"),
    ];
    for (name, text, at, more) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let err = fails(&["localize", "--log", &log, "--map", &csail_map(), "--params", &path.display().to_string()]);
        assert!(err.contains(at) && err.contains(more), "{name}: expected `{at}` and `{more}` in:\n{err}");
        assert!(err.len() < 400, "{name}: a message of {} bytes:\n{err}", err.len());
    }
    // An experiment's --filter names the key whose value does not fit, and a negative number is a value.
    let err = fails(&["experiment", "noise-sweep", "--quick", "--filter", "particles=nan"]);
    assert!(err.contains("--filter `particles=nan`: not a valid `particles`"), "{err}");
    let err = fails(&["experiment", "noise-sweep", "--quick", "--seed", "-1"]);
    assert!(err.contains("invalid value '-1' for '--seed"), "{err}");
}

#[test]
fn bad_trajectories_and_references_name_the_file_and_line() {
    let tmp = temp_dir("traj");
    let dir = tmp.path();
    let good = dir.join("good.traj");
    std::fs::write(&good, "# t x y theta\n1.0 0 0 0\n2.0 1 0 0\n").unwrap();
    let bad = dir.join("bad.traj");
    std::fs::write(&bad, "1.0 0 0 0\n2.0 1 zero 0\n").unwrap();
    let err =
        fails(&["evaluate", "--estimate", &bad.display().to_string(), "--reference", &good.display().to_string()]);
    assert!(err.contains("bad.traj:2") && err.contains("'y'"), "{err}");
    let ragged = dir.join("ragged.traj");
    std::fs::write(&ragged, "1.0 0 0 0\n2.0 1 0\n").unwrap();
    let err =
        fails(&["evaluate", "--estimate", &good.display().to_string(), "--reference", &ragged.display().to_string()]);
    assert!(err.contains("ragged.traj:2"), "{err}");
    let far = dir.join("far.traj");
    std::fs::write(&far, "100.0 0 0 0\n").unwrap();
    let err =
        fails(&["evaluate", "--estimate", &far.display().to_string(), "--reference", &good.display().to_string()]);
    assert!(err.contains("no pose pairs"), "{err}");
    let rel = dir.join("bad.relations");
    std::fs::write(&rel, "1.0 2.0 0 0 0 0 0\n").unwrap();
    let err = fails(&[
        "evaluate",
        "--estimate",
        &good.display().to_string(),
        "--reference",
        &good.display().to_string(),
        "--relations",
        &rel.display().to_string(),
    ]);
    assert!(err.contains("bad.relations:1"), "{err}");
    let err = fails(&[
        "evaluate",
        "--estimate",
        &good.display().to_string(),
        "--reference",
        &good.display().to_string(),
        "--align",
        &format!("map-alignment:{}:mars", fixtures().join("logs/ALIGNMENT_derived.txt").display()),
    ]);
    assert!(err.contains("mars") && err.contains("csail.pgm"), "{err}");
    let bad_tree = dir.join("x.tree");
    std::fs::write(&bad_tree, b"not a tree").unwrap();
    let err = fails(&["tree", "--inspect", &bad_tree.display().to_string()]);
    assert!(err.contains("x.tree"), "{err}");
    // The neighbour sampler (the default) is trained for a log's laser: without --log, `mcl tree` says so.
    let out_tree = dir.join("n.tree").display().to_string();
    let map = fixtures().join("maps/csail.yaml").display().to_string();
    let err = fails(&["tree", "--map", &map, "--out", &out_tree]);
    assert!(err.contains("--log") && err.contains("dual_sampler: neighbour"), "{err}");
    assert!(!std::path::Path::new(&out_tree).exists(), "nothing is written");
}

#[test]
fn an_output_that_names_an_input_is_refused_and_the_input_kept() {
    let tmp = temp_dir("overwrite");
    let dir = tmp.path();
    let log = dir.join("run.clf");
    std::fs::write(&log, flaser("1.0 2.0 3.0").repeat(3)).unwrap();
    // A copy of the map, so that a regression overwrites nothing of the repository's.
    for f in ["csail.yaml", "csail.pgm"] {
        std::fs::copy(fixtures().join("maps").join(f), dir.join(f)).unwrap();
    }
    let (log_s, map) = (log.display().to_string(), dir.join("csail.yaml").display().to_string());
    let map_before = std::fs::read(dir.join("csail.yaml")).unwrap();
    let before = std::fs::read(&log).unwrap();
    let pgm = dir.join("run.pgm");
    std::fs::copy(&log, &pgm).unwrap();
    // The same file under another spelling (`dir/./run.clf`) is the same file.
    let dotted = dir.join(".").join("run.clf").display().to_string();
    let yaml = dir.join("run.yaml").display().to_string();
    let cases: Vec<Vec<&str>> = vec![
        vec!["localize", "--log", &log_s, "--map", &map, "--quiet", "--out", &dotted],
        vec!["localize", "--log", &log_s, "--map", &map, "--quiet", "--gif", &map],
        vec!["tree", "--map", &map, "--log", &log_s, "--out", &map],
        // `map --out run.yaml` would write run.pgm beside it, and run.pgm is the log here.
        vec!["map", "--log", pgm.to_str().unwrap(), "--out", &yaml],
        vec!["evaluate", "--estimate", &log_s, "--reference", &log_s, "--json", &log_s],
    ];
    for args in cases {
        let err = fails(&args);
        assert!(err.contains("is also an input"), "{args:?}: {err}");
    }
    // The image the map YAML names is an input too.
    let image = dir.join("csail.pgm");
    let image_before = std::fs::read(&image).unwrap();
    let err = fails(&["localize", "--log", &log_s, "--map", &map, "--quiet", "--out", image.to_str().unwrap()]);
    assert!(err.contains("is the image of the input map"), "{err}");
    // An output whose folder is missing is refused before anything is computed.
    let missing = dir.join("no-such-folder/run.traj").display().to_string();
    let err = fails(&["localize", "--log", &log_s, "--map", &map, "--quiet", "--out", &missing]);
    assert!(err.contains("no-such-folder does not exist"), "{err}");
    assert_eq!(std::fs::read(&log).unwrap(), before);
    assert_eq!(std::fs::read(&pgm).unwrap(), before);
    assert_eq!(std::fs::read(dir.join("csail.yaml")).unwrap(), map_before);
    assert_eq!(std::fs::read(&image).unwrap(), image_before);
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().contains(".probe-"))
        .collect();
    assert!(left.is_empty(), "probe files left: {left:?}");
}

#[test]
fn a_map_being_written_by_another_process_is_refused() {
    let tmp = temp_dir("map-lock");
    let dir = tmp.path();
    let log = fixtures().join("logs/mit-csail-head200.clf").display().to_string();
    let out = dir.join("same.yaml");
    // Another writer holds the output's lock (as a concurrent `mcl map --out same.yaml` does while it maps).
    let held = mcl_harness::lock::OutputLock::acquire(&out).unwrap();
    let err = fails(&["map", "--log", &log, "--out", out.to_str().unwrap()]);
    assert!(err.contains("same.yaml is being written by another process"), "{err}");
    assert!(!out.exists() && !dir.join("same.pgm").exists(), "nothing written");
    drop(held);
    let ok = mcl(&["map", "--log", &log, "--out", out.to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(out.exists() && dir.join("same.pgm").exists());
    assert!(!dir.join(".same.yaml.lock").exists(), "the lock file goes with the lock");
}

#[test]
fn every_subcommand_explains_itself() {
    for (cmd, must) in [
        (
            "localize",
            &[
                "--log",
                "--map",
                "--params",
                "--algorithm",
                "--particles",
                "--init",
                "--out",
                "--render",
                "--gif",
                "--seed",
                "Example",
            ][..],
        ),
        ("evaluate", &["--estimate", "--reference", "--align", "--relations", "--json", "best-fit", "Example"][..]),
        ("map", &["--log", "--out", "--resolution", "Example"][..]),
        ("tree", &["--map", "--params", "--out", "--inspect", "Example"][..]),
        ("render", &["--map", "--trajectory", "--out", "--gif", "Example"][..]),
        ("experiment", &["real-tracking", "real-global", "real-kidnap", "--data", "--quick"][..]),
    ] {
        let out = mcl(&[cmd, "--help"]);
        assert!(out.status.success(), "mcl {cmd} --help failed");
        let text = String::from_utf8_lossy(&out.stdout);
        for m in must {
            assert!(text.contains(m), "mcl {cmd} --help lacks `{m}`:\n{text}");
        }
    }
    let top = String::from_utf8_lossy(&mcl(&["--help"]).stdout).into_owned();
    for cmd in ["localize", "evaluate", "map", "tree", "render", "experiment"] {
        assert!(top.contains(cmd), "mcl --help lacks {cmd}:\n{top}");
    }
}

#[test]
fn experiments_refuse_scenario_flags_they_do_not_read() {
    let tmp = temp_dir("scenario_flags");
    let out = tmp.path().to_str().unwrap();
    for (args, expected) in [
        (vec!["noise-sweep", "--map", "museum"], "noise-sweep takes no --map (only laser-kidnap"),
        (vec!["kidnap", "--start", "known"], "kidnap takes no --start"),
        (vec!["ceiling", "--kidnap", "teleport"], "ceiling takes no --kidnap (only laser-kidnap and sonar-kidnap do)"),
        (vec!["real-global", "--kidnap", "failures"], "real-global takes no --kidnap"),
        (vec!["timing", "--kidnap", "failures"], "timing takes no --kidnap"),
    ] {
        let mut all = vec!["experiment"];
        all.extend(&args);
        all.extend(["--quick", "--out", out]);
        let e = fails(&all);
        assert!(e.contains(expected), "{args:?}: {e}");
    }
    let e = fails(&["experiment", "all", "--quick", "--map", "museum"]);
    assert!(e.contains("all takes no --map"), "{e}");
    // Nothing was written for the refused runs.
    assert!(std::fs::read_dir(out).map_or(true, |mut d| d.next().is_none()));
}
