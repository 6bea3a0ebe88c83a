//! Experiment results are never lost or half-written: an experiment killed with SIGKILL part way resumes
//! from its journal and produces the same final files as an uninterrupted run, also when the kill tore the last
//! journal line; and a run killed at any moment while it writes its final files never leaves a partial file under a
//! final name (they are written to a temporary file and renamed); and a second process on a folder in use is refused
//! at once while the first finishes with whole results.

use std::io::Write;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tempfile::TempDir;

const NAME: &str = "noise-sweep";

/// A fresh output folder under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-resume-{name}-")).tempdir().unwrap()
}

fn command(out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mcl"));
    // One worker thread, so the kill lands part way even on an idle machine; 3 runs per point (60 runs) keep the
    // test short.
    c.args(["experiment", NAME, "--quick", "--runs", "3", "--threads", "1", "--out"]).arg(out);
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn run_to_completion(out: &Path) {
    let o = command(out).output().expect("run mcl");
    assert!(o.status.success(), "mcl experiment {NAME} failed:\n{}", String::from_utf8_lossy(&o.stderr));
}

/// An uninterrupted run in a fresh folder `name`: the folder (removed when dropped) and its final files.
fn reference_run(name: &str) -> (TempDir, Vec<(String, Vec<u8>)>) {
    let dir = temp_dir(name);
    run_to_completion(dir.path());
    let files = final_files(dir.path());
    (dir, files)
}

/// The journal files of an output folder.
fn journals(out: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(out.join("runs")) else { return Vec::new() };
    let mut v: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("journal-")))
        .collect();
    v.sort();
    v
}

/// Complete lines over all journals.
fn journal_lines(out: &Path) -> usize {
    journals(out).iter().map(|p| std::fs::read(p).map(|b| b.iter().filter(|&&c| c == b'\n').count()).unwrap_or(0)).sum()
}

/// Kills `child` with SIGKILL and checks it died of it (not by finishing first).
fn kill(mut child: Child) {
    child.kill().expect("SIGKILL");
    let status = child.wait().expect("wait");
    assert_eq!(status.signal(), Some(9), "the run ended before it was killed ({status})");
}

/// The final files of a finished run (name → bytes), without the manifest (it holds wall-clock times) and the
/// journals and configuration under `runs/`.
fn final_files(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(out)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
        .filter(|(n, _)| n != "manifest.json" && !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

#[test]
fn a_killed_experiment_resumes_to_the_same_results() {
    let (reference_tmp, expected) = reference_run("reference");
    let reference = reference_tmp.path();
    let total = journal_lines(reference);
    assert!(expected.iter().any(|(n, _)| n == &format!("{NAME}.csv")), "the CSV is written");
    assert!(total >= 20, "only {total} runs");

    let out_tmp = temp_dir("killed");
    let out = out_tmp.path();
    let child = command(out).spawn().expect("spawn mcl");
    // Wait (polling, not a fixed sleep) until a few runs are journaled, then kill.
    let deadline = Instant::now() + Duration::from_secs(300);
    while journal_lines(out) < 3 {
        assert!(Instant::now() < deadline, "no journal lines after 300 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    kill(child);
    let done = journal_lines(out);
    assert!(done < total, "the killed run had journaled every run ({done} of {total})");
    assert!(!out.join(format!("{NAME}.csv")).exists(), "no CSV before every run is done");
    // A kill in the middle of an append leaves a torn last line; the resumed run must drop it.
    let journal = journals(out).pop().expect("a journal");
    std::fs::OpenOptions::new().append(true).open(&journal).unwrap().write_all(b"{\"point\":\"mcl/1000/0.").unwrap();

    run_to_completion(out);
    assert_eq!(journal_lines(out), total, "every run journaled once");
    let got = final_files(out);
    assert_eq!(got.iter().map(|(n, _)| n).collect::<Vec<_>>(), expected.iter().map(|(n, _)| n).collect::<Vec<_>>());
    for ((name, a), (_, b)) in got.iter().zip(&expected) {
        assert!(a == b, "{name} of the resumed run differs from the uninterrupted run's");
    }
}

#[test]
fn a_second_process_on_a_folder_in_use_is_refused_and_the_first_finishes_whole() {
    let (reference_tmp, expected) = reference_run("lock-reference");
    let reference = reference_tmp.path();

    let out_tmp = temp_dir("locked");
    let out = out_tmp.path();
    let first = command(out).spawn().expect("spawn mcl");
    let deadline = Instant::now() + Duration::from_secs(300);
    while journal_lines(out) < 1 {
        assert!(Instant::now() < deadline, "no journal lines after 300 s");
        std::thread::sleep(Duration::from_millis(2));
    }
    // The folder is in use: another results-writing process and a shard are refused at once, writing nothing.
    for extra in [&[][..], &["--shard", "0/2"][..]] {
        let t = Instant::now();
        let o = command(out).args(extra).output().expect("run mcl");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {err}");
        assert!(err.starts_with("error: ") && err.contains("is in use by another process"), "{err}");
        assert!(err.contains(&format!("pid {} (results)", first.id())), "names the first process: {err}");
        assert!(t.elapsed() < Duration::from_secs(30), "refused after {:?}", t.elapsed());
    }
    let o = first.wait_with_output().expect("wait");
    assert!(o.status.success(), "the first run failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let got = final_files(out);
    assert_eq!(got, expected, "the folder holds the first run's results, whole");
    assert_eq!(journal_lines(out), journal_lines(reference), "every run journaled once");
}

/// Checks that every file under a final name in `out` is whole: equal to the reference run's, or for the manifest
/// a JSON document. Returns how many final files were present.
fn check_whole(out: &Path, expected: &[(String, Vec<u8>)]) -> usize {
    let mut present = 0;
    for (name, bytes) in final_files(out) {
        let want = &expected.iter().find(|(n, _)| n == &name).unwrap_or_else(|| panic!("unexpected file {name}")).1;
        assert!(&bytes == want, "{name} is not the whole file ({} of {} bytes)", bytes.len(), want.len());
        present += 1;
    }
    if let Ok(m) = std::fs::read(out.join("manifest.json")) {
        serde_json::from_slice::<serde_json::Value>(&m).expect("manifest.json is whole JSON");
    }
    present
}

#[test]
fn a_kill_while_final_files_are_written_leaves_no_partial_file() {
    let (reference_tmp, expected) = reference_run("whole-reference");
    let reference = reference_tmp.path();
    // Every run is journaled, so a rerun only rewrites the final files (CSV, figures, summary, manifest): kill it
    // after increasing delays, so that the kills land before, between and during those writes.
    let out_tmp = temp_dir("whole");
    let out = out_tmp.path();
    let copy = |from: &Path, to: &Path| {
        std::fs::create_dir_all(to.join("runs")).unwrap();
        for p in journals(from).into_iter().chain([from.join("runs/config.json")]) {
            std::fs::copy(&p, to.join("runs").join(p.file_name().unwrap())).unwrap();
        }
    };
    copy(reference, out);
    let started = Instant::now();
    let o = command(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rerun = started.elapsed();
    assert_eq!(check_whole(out, &expected), expected.len(), "a resumed run writes every final file");
    // Kills spread over 0 to 1.5 times the rerun's duration, until three landed between the first and the last
    // final file (so the check ran on a folder caught in the middle of writing).
    let mut caught_mid_write = 0;
    let mut kills = 0;
    for k in 0..48u32 {
        if caught_mid_write >= 3 {
            break;
        }
        let tmp = temp_dir(&format!("whole-{k}"));
        let dir = tmp.path();
        copy(reference, dir);
        let mut child = command(dir).spawn().unwrap();
        std::thread::sleep(rerun.mul_f64(1.5 * f64::from(k % 16) / 16.0));
        let _ = child.kill();
        let status = child.wait().unwrap();
        let present = check_whole(dir, &expected);
        if status.signal() == Some(9) {
            kills += 1;
            if present > 0 && present < expected.len() {
                caught_mid_write += 1;
            }
        }
    }
    assert!(
        caught_mid_write > 0,
        "no kill of {kills} landed between the final files' writes (a rerun takes {rerun:?}): the test checked nothing"
    );
}

#[test]
fn final_files_are_written_only_through_the_atomic_writer() {
    // Every write of a whole file in the library goes through output::atomic_write (or the GIF writer, which
    // streams into a temporary file and renames it): a direct fs::write or File::create elsewhere could leave a
    // half-written file under its final name.
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    let mut offenders = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let rel = f.strip_prefix(&src).unwrap().display().to_string();
        // Unit tests (after `#[cfg(test)]`) write fixtures directly; only library code counts.
        for (i, line) in text.lines().enumerate().take_while(|(_, l)| !l.starts_with("#[cfg(test)]")) {
            let direct = line.contains("fs::write(") || line.contains("File::create(");
            if direct && !line.trim_start().starts_with("//") {
                offenders.push(format!("src/{rel}:{}: {}", i + 1, line.trim()));
            }
        }
    }
    // The walk found the crate's sources (the experiments alone are a dozen files).
    assert!(files.len() > 15, "only {} source files found", files.len());
    assert!(offenders.is_empty(), "direct writes of final files:\n{}", offenders.join("\n"));
}
