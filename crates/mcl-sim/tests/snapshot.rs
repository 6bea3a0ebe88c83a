//! `mcl snapshot` draws the particle set of a simulated run after the chosen steps, reproducibly, and refuses bad
//! flags with a clear error.

use std::path::Path;
use std::process::Command;
use tempfile::TempDir;

/// A fresh output folder under the system's temporary folder, removed when dropped (also when the test fails).
fn out_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-snapshot-{name}-")).tempdir().unwrap()
}

fn snapshot(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mcl")).arg("snapshot").args(args).arg("--out").arg(out).output().expect("run mcl")
}

#[test]
fn landmark_snapshots_are_written_for_the_chosen_steps_and_are_reproducible() {
    let a_tmp = out_dir("a");
    let a = a_tmp.path();
    let args =
        ["--scenario", "landmark", "--noise", "0.01", "--particles", "300", "--length", "20", "--steps", "1,5,20"];
    let out = snapshot(&args, a);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for t in [1, 5, 20] {
        let img = image::open(a.join(format!("step-{t:04}.png"))).expect("picture written");
        assert_eq!(img.width().max(img.height()), 800);
    }
    assert!(!a.join("step-0002.png").exists(), "only the chosen steps are drawn");
    let errors = std::fs::read_to_string(a.join("errors.csv")).unwrap();
    assert_eq!(errors.lines().count(), 21, "a header and one row per step");
    // The same flags give the same run.
    let b_tmp = out_dir("b");
    let b = b_tmp.path();
    assert!(snapshot(&args, b).status.success());
    assert_eq!(errors, std::fs::read_to_string(b.join("errors.csv")).unwrap());
    assert_eq!(std::fs::read(a.join("step-0020.png")).unwrap(), std::fs::read(b.join("step-0020.png")).unwrap());
}

#[test]
fn bad_snapshot_flags_are_refused_with_a_message() {
    let tmp = out_dir("bad");
    let dir = tmp.path();
    for (args, message) in [
        (vec!["--steps", "0"], "--steps"),
        (vec!["--length", "10", "--steps", "11"], "outside the run"),
        (vec!["--algorithm", "nope"], "unknown algorithm"),
        (vec!["--noise", "1.5"], "--noise"),
        (vec!["--scenario", "ceiling", "--noise", "0.1"], "takes no --noise"),
        (vec!["--scenario", "landmark", "--start", "known"], "takes no --start"),
    ] {
        let out = snapshot(&args, dir);
        assert!(!out.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(message), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
