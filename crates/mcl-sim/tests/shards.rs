//! Sharded experiments give the results of a single process: three `--shard K/3` processes, run at the same time,
//! then one run without `--shard`, write the same CSV, figures and summary as one uninterrupted run, both when the
//! shards write into separate folders whose `runs/` are copied together (machines without a shared file system)
//! and when they share one folder (a shared file system). `kidnap` has a preparation stage (tuning the baselines),
//! so its shards run twice: the first round tunes, the second runs, as docs/experiments.md describes.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use tempfile::TempDir;

/// A fresh output folder under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-shards-{name}-")).tempdir().unwrap()
}

fn mcl(name: &str, out: &Path, shard: Option<usize>) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mcl"));
    c.args(["experiment", name, "--quick", "--runs", "3", "--threads", "1", "--out"]).arg(out);
    if let Some(k) = shard {
        c.arg("--shard").arg(format!("{k}/3"));
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// Runs the three shards of `name` as simultaneous processes, shard `k` into `out(k)`.
fn run_shards(name: &str, out: &dyn Fn(usize) -> PathBuf) {
    let children: Vec<_> = (0..3).map(|k| mcl(name, &out(k), Some(k)).spawn().expect("start mcl")).collect();
    for (k, child) in children.into_iter().enumerate() {
        let o = child.wait_with_output().expect("wait for mcl");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "shard {k}/3 of {name} failed:\n{stderr}");
        assert!(stderr.contains("shard done"), "shard {k}/3 of {name} did not stop at its shard:\n{stderr}");
    }
}

fn finish(name: &str, out: &Path) {
    let o = mcl(name, out, None).output().expect("run mcl");
    assert!(o.status.success(), "the final run of {name} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

/// The final files of a finished experiment (name → bytes), without the manifest (it holds wall-clock times and
/// the command line).
fn final_files(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out)
        .expect("output folder")
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).expect("read")))
        // `.lock` records the process ids of the folder's writers.
        .filter(|(n, _)| n != "manifest.json" && n != ".lock")
        .collect();
    v.sort();
    v
}

fn assert_same(name: &str, reference: &Path, merged: &Path) {
    let expected = final_files(reference);
    assert!(expected.iter().any(|(n, _)| n == &format!("{name}.csv")), "the single run wrote its CSV");
    let got = final_files(merged);
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&got), names(&expected), "the merged folder holds the same files");
    for ((n, a), (_, b)) in expected.iter().zip(&got) {
        assert!(a == b, "{n} differs between the single run and the merged shards");
    }
}

fn copy_runs(from: &Path, to: &Path) {
    for e in std::fs::read_dir(from.join("runs")).expect("runs folder").flatten() {
        std::fs::copy(e.path(), to.join("runs").join(e.file_name())).expect("copy a journal");
    }
}

#[test]
fn shards_in_separate_folders_merge_into_the_single_run() {
    let name = "noise-sweep";
    let reference_tmp = temp_dir("noise-reference");
    let reference = reference_tmp.path();
    finish(name, reference);
    let base_tmp = temp_dir("noise-sharded");
    let base = base_tmp.path();
    let folder = |k: usize| base.join(format!("shard{k}"));
    run_shards(name, &folder);
    for k in 0..3 {
        let journal = folder(k).join("runs").join(format!("journal-shard{k}of3.jsonl"));
        assert!(journal.exists(), "shard {k} journalled its runs in {}", journal.display());
        assert!(!folder(k).join(format!("{name}.csv")).exists(), "shard {k} wrote no results of its own");
    }
    for k in 1..3 {
        copy_runs(&folder(k), &folder(0));
    }
    finish(name, &folder(0));
    assert_same(name, reference, &folder(0));
}

#[test]
fn shards_sharing_a_folder_prepare_run_and_merge_into_the_single_run() {
    let name = "kidnap";
    let reference_tmp = temp_dir("kidnap-reference");
    let reference = reference_tmp.path();
    finish(name, reference);
    let shared_tmp = temp_dir("kidnap-shared");
    let shared = shared_tmp.path();
    // Round one tunes the baselines (each shard its share of the tuning runs), round two runs the experiment.
    run_shards(name, &|_| shared.to_path_buf());
    assert!(!shared.join(format!("{name}.csv")).exists(), "no results before every shard has run");
    run_shards(name, &|_| shared.to_path_buf());
    finish(name, shared);
    assert_same(name, reference, shared);
}
