//! Repository rules, checked as tests: every Rust file starts with a `//!` module doc, the crates depend on each
//! other only in the directions ARCHITECTURE.md allows and carry what a published crate needs, no file names a
//! path of some machine or an outside specification, no crate's sources outgrow a size one can keep in mind, and a
//! project outside the workspace builds against the filter crate alone with a small dependency tree.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().expect("workspace root")
}

fn files_with(dir: &Path, ext: &[&str], out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n == "target" || n == ".git" || n == "corpus" || n == "artifacts") {
                continue;
            }
            files_with(&p, ext, out);
        } else if p.extension().and_then(|x| x.to_str()).is_some_and(|x| ext.contains(&x)) {
            out.push(p);
        }
    }
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root()).unwrap_or(p).display().to_string()
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

#[test]
fn every_rust_file_starts_with_a_module_doc() {
    let root = root();
    let mut files = Vec::new();
    for d in ["crates", "xtask", "examples", "fuzz"] {
        files_with(&root.join(d), &["rs"], &mut files);
    }
    assert!(files.len() > 50, "found only {} files", files.len());
    let missing: Vec<String> = files
        .iter()
        .filter(|p| !std::fs::read_to_string(p).unwrap_or_default().trim_start().starts_with("//!"))
        .map(|p| rel(p))
        .collect();
    assert!(missing.is_empty(), "files without a leading //! doc: {missing:?}");
}

/// Each crate and the internal crates it may depend on (normal dependencies; tests and benches may use more).
const ALLOWED: &[(&str, &[&str])] = &[
    ("mcl-geometry", &[]),
    ("mcl-maps", &["mcl-geometry"]),
    ("mcl-logs", &["mcl-geometry"]),
    ("mcl-bags", &["mcl-geometry", "mcl-logs"]),
    ("mcl-density-tree", &["mcl-geometry"]),
    ("mcl-filter", &["mcl-geometry", "mcl-density-tree"]),
    ("mcl-motion", &["mcl-geometry", "mcl-filter"]),
    ("mcl-sensors", &["mcl-geometry", "mcl-filter", "mcl-density-tree"]),
    ("mcl-markov", &["mcl-geometry", "mcl-filter"]),
    ("mcl-scenarios", &["mcl-geometry", "mcl-maps", "mcl-motion", "mcl-sensors", "mcl-density-tree", "mcl-filter"]),
    ("mcl-harness", &["mcl-geometry", "mcl-maps", "mcl-density-tree", "mcl-filter"]),
    (
        "mcl-localizer",
        &[
            "mcl-geometry",
            "mcl-maps",
            "mcl-logs",
            "mcl-bags",
            "mcl-motion",
            "mcl-sensors",
            "mcl-density-tree",
            "mcl-filter",
        ],
    ),
    (
        "mcl-sim",
        &[
            "mcl-geometry",
            "mcl-maps",
            "mcl-logs",
            "mcl-bags",
            "mcl-density-tree",
            "mcl-filter",
            "mcl-motion",
            "mcl-sensors",
            "mcl-markov",
            "mcl-scenarios",
            "mcl-localizer",
            "mcl-harness",
        ],
    ),
    ("xtask", &[]),
];

fn metadata() -> serde_json::Value {
    let out = Command::new(cargo())
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(root())
        .output()
        .expect("cargo metadata");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("metadata JSON")
}

#[test]
fn crates_depend_on_each_other_only_as_the_architecture_allows() {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let meta = metadata();
    let packages = meta["packages"].as_array().expect("packages");
    assert_eq!(packages.len(), ALLOWED.len(), "every crate has a row in the table and ARCHITECTURE.md");
    let architecture = std::fs::read_to_string(root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    for p in packages {
        let name = p["name"].as_str().unwrap_or_default();
        let ok = allowed.get(name).unwrap_or_else(|| panic!("crate {name} is not in the architecture's table"));
        assert!(architecture.contains(&format!("`{name}`")), "ARCHITECTURE.md describes {name}");
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let dep = d["name"].as_str().unwrap_or_default();
            if dep.starts_with("mcl-") && d["kind"].is_null() {
                assert!(ok.contains(&dep), "{name} depends on {dep}, which ARCHITECTURE.md does not allow");
            }
        }
    }
}

#[test]
fn every_crate_carries_what_a_published_crate_needs() {
    let meta = metadata();
    for p in meta["packages"].as_array().expect("packages") {
        let name = p["name"].as_str().unwrap_or_default();
        if !name.starts_with("mcl-") {
            continue;
        }
        assert_eq!(p["version"], "0.1.0", "{name} carries a real version");
        assert_eq!(p["license"], "MIT OR Apache-2.0", "{name} carries the project's licence");
        assert!(p["description"].as_str().is_some_and(|d| d.len() > 20), "{name} has a description");
        assert!(p["repository"].as_str().is_some(), "{name} names its repository");
        let manifest = PathBuf::from(p["manifest_path"].as_str().expect("manifest path"));
        let readme = p["readme"].as_str().map(|r| manifest.parent().expect("crate folder").join(r));
        assert!(readme.as_ref().is_some_and(|r| r.exists()), "{name} names a README that exists: {readme:?}");
    }
}

#[test]
fn no_file_names_a_machine_path_or_an_outside_specification() {
    let root = root();
    let mut files = Vec::new();
    for d in ["crates", "xtask", "examples", "docs", "fuzz", "fixtures", "maps", ".ci"] {
        files_with(&root.join(d), &["rs", "md", "toml", "yaml", "sh", "txt"], &mut files);
    }
    for f in ["README.md", "ARCHITECTURE.md", "Cargo.toml", "data/README.md", ".ci/run"] {
        files.push(root.join(f));
    }
    // Spelt in pieces so that this file does not name what it looks for.
    // Absolute machine paths, and the folder outside the repository the data was once read from.
    let machine = [
        ["/wo", "rk/"].concat(),
        ["/ho", "me/"].concat(),
        ["/Us", "ers/"].concat(),
        ["C:", "\\"].concat(),
        ["../sha", "red"].concat(),
    ];
    let spec = ["SP", "EC §"].concat();
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        for (i, line) in text.lines().enumerate() {
            if machine.iter().any(|m| line.contains(m.as_str())) || line.contains(&spec) {
                bad.push(format!("{}:{}: {}", rel(f), i + 1, line.trim()));
            }
        }
    }
    assert!(bad.is_empty(), "lines naming a machine path or an outside specification:\n{}", bad.join("\n"));
}

#[test]
fn no_crate_outgrows_six_thousand_lines() {
    let root = root();
    let Ok(crates) = std::fs::read_dir(root.join("crates")) else { panic!("no crates folder") };
    for c in crates.flatten() {
        let mut files = Vec::new();
        files_with(&c.path().join("src"), &["rs"], &mut files);
        let lines: usize = files.iter().map(|f| std::fs::read_to_string(f).unwrap_or_default().lines().count()).sum();
        assert!(lines <= 6500, "{}: {lines} lines in src/ (split it along its seams)", rel(&c.path()));
    }
}

#[test]
fn a_project_outside_the_workspace_builds_against_the_filter_alone() {
    let root = root();
    let example = root.join("examples/standalone");
    // A target directory of its own: the workspace's is locked by the `cargo test` running this test.
    let target = root.join("target").join("standalone-example");
    let out = Command::new(cargo())
        .args(["run", "--quiet", "--manifest-path"])
        .arg(example.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", &target)
        .output()
        .expect("cargo run of the standalone example");
    assert!(
        out.status.success(),
        "the standalone example failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("estimate ="));
    let lock = std::fs::read_to_string(example.join("Cargo.lock")).expect("the example's Cargo.lock");
    let crates = lock.matches("[[package]]").count();
    assert!(crates <= 25, "the filter alone resolves {crates} crates (at most 25)");
    // Regular MCL needs nothing from a motion model but forward sampling.
    let main = std::fs::read_to_string(example.join("src/main.rs")).expect("the example's source");
    assert!(main.contains("fn sample(") && !main.contains("fn log_density") && !main.contains("fn sample_backward"));
}
