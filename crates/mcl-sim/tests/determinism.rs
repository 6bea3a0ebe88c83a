//! Determinism: the same seed gives byte-identical results on rayon pools of 1 and 2 threads in one
//! process (real-data localisation with MCL, Mixture-MCL with a freshly trained learned dual sampler, and KLD
//! sampling from a uniform start), and across two processes (`mcl localize` and `mcl experiment` run twice, every
//! output file compared byte for byte; of the manifest only the wall-clock fields may differ).

use clap::Parser;
use mcl_sim::commands::{LocalizeArgs, localize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-determinism-{name}-")).tempdir().unwrap()
}

/// `mcl localize`'s flags, parsed as the binary parses them.
#[derive(Parser)]
struct Localize {
    #[command(flatten)]
    args: LocalizeArgs,
}

/// The flags of a tracking (or, with `uniform`, global) run on the first 200 scans of MIT CSAIL.
fn csail_args(params: &Path, init: &str, out: &Path) -> Vec<String> {
    let f = fixtures();
    let init = if init == "reference" {
        format!("first-reference:{}", f.join("logs/mit-csail-406scans-raw-vs-corrected.txt").display())
    } else {
        init.to_string()
    };
    [
        "mcl",
        "--log",
        &f.join("logs/mit-csail-head200.clf").display().to_string(),
        "--map",
        &f.join("maps/csail.yaml").display().to_string(),
        "--params",
        &params.display().to_string(),
        "--init",
        &init,
        "--reference-frame",
        &format!("map-alignment:{}:csail", f.join("logs/ALIGNMENT_derived.txt").display()),
        "--seed",
        "5",
        "--quiet",
        "--out",
        &out.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn on_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool").install(f)
}

#[test]
fn localization_is_identical_on_one_and_two_threads() {
    let tmp = temp_dir("threads");
    let dir = tmp.path();
    // More particles than one random-stream chunk (512), so two threads really split the work.
    let cases = [
        ("mcl", "algorithm: mcl\nparticles: 1500\n", "reference"),
        ("mixture", "algorithm: mixture\nparticles: 1200\ndual_training_scans: 300\n", "reference"),
        ("kld", "algorithm: kld\nmax_particles: 3000\n", "uniform"),
    ];
    for (name, params, init) in cases {
        let params_path = dir.join(format!("{name}.yaml"));
        std::fs::write(&params_path, params).unwrap();
        let mut outputs = Vec::new();
        for threads in [1, 2] {
            let out = dir.join(format!("{name}-{threads}.traj"));
            let cli = Localize::try_parse_from(csail_args(&params_path, init, &out)).expect("flags parse");
            on_threads(threads, || localize(&cli.args)).unwrap_or_else(|e| panic!("{name} on {threads}: {e:#}"));
            outputs.push(std::fs::read(&out).expect("trajectory written"));
        }
        let lines = String::from_utf8_lossy(&outputs[0]).lines().filter(|l| !l.starts_with('#')).count();
        assert!(lines > 50, "{name}: only {lines} poses");
        assert!(outputs[0] == outputs[1], "{name}: the trajectories of 1 and 2 threads differ");
    }
    // The seed matters (so the equality above is not that of a constant output).
    let params_path = dir.join("mcl.yaml");
    let out = dir.join("mcl-seed.traj");
    let mut args = csail_args(&params_path, "reference", &out);
    let seed = args.iter().position(|a| a == "--seed").unwrap() + 1;
    args[seed] = "6".into();
    let cli = Localize::try_parse_from(args).unwrap();
    on_threads(2, || localize(&cli.args)).unwrap();
    assert_ne!(std::fs::read(&out).unwrap(), std::fs::read(dir.join("mcl-1.traj")).unwrap());
}

fn mcl(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).output().expect("run mcl");
    assert!(out.status.success(), "mcl {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

/// Every file under `dir` (relative path → bytes), but the folder lock `.lock` (it records process ids).
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.file_name().is_some_and(|n| n != ".lock") {
                out.insert(p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

/// The manifest without the fields that are wall-clock times.
fn manifest_without_times(bytes: &[u8]) -> serde_json::Value {
    let mut m: serde_json::Value = serde_json::from_slice(bytes).expect("manifest.json parses");
    let obj = m.as_object_mut().expect("manifest is an object");
    for wall_clock in ["elapsed_s", "finished_unix_s"] {
        assert!(obj.remove(wall_clock).is_some(), "manifest has {wall_clock}");
    }
    m
}

#[test]
fn two_processes_write_identical_files() {
    let tmp = temp_dir("processes");
    let dir = tmp.path();
    // localize: the trajectory, byte for byte.
    let params = dir.join("p.yaml");
    std::fs::write(&params, "algorithm: mixture\nparticles: 600\ndual_training_scans: 200\n").unwrap();
    let mut trajectories = Vec::new();
    for k in 0..2 {
        let out = dir.join(format!("run{k}.traj"));
        let args = csail_args(&params, "reference", &out);
        let args: Vec<&str> = args[1..].iter().map(String::as_str).collect();
        mcl(&[&["localize"], &args[..]].concat());
        trajectories.push(std::fs::read(&out).unwrap());
    }
    assert!(trajectories[0] == trajectories[1], "two processes wrote different trajectories");

    // An experiment: every file of its folder (CSV, figures, summary, journal, config), run twice into the same
    // folder name so that even the command line in the manifest is the same.
    let out = dir.join("exp");
    let out_s = out.display().to_string();
    let args = ["experiment", "noise-sweep", "--quick", "--threads", "2", "--out", &out_s];
    mcl(&args);
    let first = files(&out);
    std::fs::remove_dir_all(&out).unwrap();
    mcl(&args);
    let second = files(&out);
    assert_eq!(first.keys().collect::<Vec<_>>(), second.keys().collect::<Vec<_>>(), "the same files");
    assert!(first.len() >= 8, "only {} files: {:?}", first.len(), first.keys());
    for (name, a) in &first {
        let b = &second[name];
        if name == Path::new("manifest.json") {
            assert_eq!(manifest_without_times(a), manifest_without_times(b), "manifest.json differs");
        } else if name.starts_with("runs") && name.extension().is_some_and(|x| x == "jsonl") {
            // Runs are appended as they finish, so two threads may order the lines differently.
            let mut la: Vec<&[u8]> = a.split(|&c| c == b'\n').collect();
            let mut lb: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
            la.sort();
            lb.sort();
            assert!(la == lb, "{} holds different runs", name.display());
        } else {
            assert!(a == b, "{} differs between the two processes", name.display());
        }
    }
}
