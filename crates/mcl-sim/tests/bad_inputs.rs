//! The bad-input corpus (`fixtures/bad/`, docs/reliability.md): every broken file gives a clear error naming the file, the line
//! or the field, and a non-zero exit from `mcl`, never a panic. The expected messages are the table of
//! `fixtures/bad/README.md`, which this test reads; every file of the folder must be listed there, and the valid
//! companions (`good.*`) must work with every command that takes them.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bad_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad")
}

/// One row of the README's table.
#[derive(Debug)]
struct Case {
    file: String,
    kind: String,
    expected: String,
}

/// The text of a table cell: without its surrounding backticks or double quotes.
fn cell(text: &str) -> String {
    let t = text.trim();
    for q in ['`', '"'] {
        if t.len() >= 2 && t.starts_with(q) && t.ends_with(q) {
            return t[1..t.len() - 1].to_string();
        }
    }
    t.to_string()
}

/// The rows of the corpus table (the one whose header starts with `| file | kind |`).
fn cases() -> Vec<Case> {
    let readme = std::fs::read_to_string(bad_dir().join("README.md")).expect("fixtures/bad/README.md");
    let mut rows = Vec::new();
    let mut in_table = false;
    for line in readme.lines() {
        if line.starts_with("| file | kind |") {
            in_table = true;
            continue;
        }
        if !in_table || line.starts_with("| ---") {
            continue;
        }
        if !line.starts_with('|') {
            break;
        }
        let cols: Vec<&str> = line.trim().trim_matches('|').split(" | ").collect();
        assert_eq!(cols.len(), 4, "README row with {} columns: {line}", cols.len());
        rows.push(Case { file: cell(cols[0]), kind: cell(cols[1]), expected: cell(cols[3]) });
    }
    assert!(rows.len() > 100, "only {} rows read from the README table", rows.len());
    rows
}

/// Runs `mcl` in the corpus folder.
fn mcl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mcl")).args(args).current_dir(bad_dir()).output().expect("run mcl")
}

/// The `mcl` arguments of a command kind (see the README), or `None` for the in-process kinds.
fn command(kind: &str, file: &str) -> Option<Vec<String>> {
    let alignment = format!("map-alignment:{file}:csail");
    let args: Vec<&str> = match kind {
        "log" | "warn-log" => vec!["localize", "--log", file, "--map", "good.yaml", "--quiet"],
        "map" => vec!["localize", "--log", "good.clf", "--map", file, "--quiet", "--strict"],
        "warn-map" => vec!["localize", "--log", "good.clf", "--map", file, "--quiet"],
        "params" => vec!["localize", "--log", "good.clf", "--map", "good.yaml", "--params", file, "--quiet"],
        "tree" => vec![
            "localize",
            "--log",
            "good.clf",
            "--map",
            "good.yaml",
            "--params",
            "good-dual.yaml",
            "--tree",
            file,
            "--quiet",
        ],
        "tree-inspect" => vec!["tree", "--inspect", file, "--map", "good.yaml"],
        "estimate" => vec!["evaluate", "--estimate", file, "--reference", "good.traj"],
        "reference" => vec!["evaluate", "--estimate", "good.traj", "--reference", file],
        "relations" => vec!["evaluate", "--estimate", "good.traj", "--reference", "good.traj", "--relations", file],
        "alignment" => vec!["evaluate", "--estimate", "good.traj", "--reference", "good.traj", "--align", &alignment],
        "image" | "join" | "good" => return None,
        other => panic!("unknown kind `{other}` in fixtures/bad/README.md"),
    };
    Some(args.into_iter().map(String::from).collect())
}

/// The error of an in-process kind, or `None` when the file is accepted.
fn in_process_error(kind: &str, file: &str) -> Option<String> {
    let path = bad_dir().join(file);
    match kind {
        "image" => {
            let bytes = std::fs::read(&path).expect("read the image");
            mcl_maps::decode_image(&bytes).err().map(|e| e.to_string())
        }
        "join" => mcl_logs::read_join_file(&path).err().map(|e| e.to_string()),
        other => panic!("`{other}` is not an in-process kind"),
    }
}

#[test]
fn every_bad_file_gives_its_error_and_a_nonzero_exit() {
    let mut failures = Vec::new();
    for case in cases().iter().filter(|c| c.kind != "good") {
        let Some(args) = command(&case.kind, &case.file) else {
            match in_process_error(&case.kind, &case.file) {
                Some(e) if !case.expected.is_empty() && !e.contains(&case.expected) => {
                    failures.push(format!("{}: error `{e}` does not contain `{}`", case.file, case.expected))
                }
                Some(e) if case.expected.is_empty() => {
                    failures.push(format!("{}: listed as valid, but: {e}", case.file))
                }
                None if !case.expected.is_empty() => {
                    failures.push(format!("{}: accepted, expected `{}`", case.file, case.expected))
                }
                _ => {}
            }
            continue;
        };
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = mcl(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        let what = format!("{} ({}): mcl {}", case.file, case.kind, args.join(" "));
        if stderr.contains("panicked") {
            failures.push(format!("{what}: panicked:\n{stderr}"));
            continue;
        }
        if case.kind.starts_with("warn-") {
            if !out.status.success() || !stderr.contains(&case.expected) {
                failures.push(format!(
                    "{what}: expected success and the warning `{}`, got {}:\n{stderr}",
                    case.expected, out.status
                ));
            }
            continue;
        }
        if out.status.success() || out.status.code().is_none() {
            failures.push(format!("{what}: exit {} (expected a non-zero exit code)", out.status));
        }
        if !stderr.starts_with("error") {
            failures.push(format!("{what}: stderr does not start with `error`:\n{stderr}"));
        }
        if !stderr.contains(&case.expected) {
            failures.push(format!("{what}: stderr does not contain `{}`:\n{stderr}", case.expected));
        }
    }
    assert!(failures.is_empty(), "{} of the corpus cases failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn every_file_of_the_corpus_is_listed() {
    let listed: BTreeSet<String> = cases().into_iter().map(|c| c.file).collect();
    let present: BTreeSet<String> = std::fs::read_dir(bad_dir())
        .expect("fixtures/bad")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n != "README.md")
        .collect();
    let unlisted: Vec<_> = present.difference(&listed).collect();
    let missing: Vec<_> = listed.difference(&present).collect();
    assert!(unlisted.is_empty(), "files of fixtures/bad/ not in its README table: {unlisted:?}");
    assert!(missing.is_empty(), "README rows for files that do not exist: {missing:?}");
}

#[test]
fn the_valid_companions_work_with_every_command() {
    let tmp = tempfile::Builder::new().prefix("mcl-bad-inputs-good-").tempdir().unwrap();
    let dir = tmp.path();
    let out_traj = dir.join("out.traj").display().to_string();
    let tree = dir.join("good.tree").display().to_string();
    // The default sampler (the neighbour sampler) with the same small training as good-dual.yaml.
    let neighbour_params = dir.join("neighbour.yaml");
    std::fs::write(&neighbour_params, "algorithm: mixture\nparticles: 200\ndual_training_scans: 100\n").unwrap();
    let neighbour_params = neighbour_params.display().to_string();
    let neighbour_tree = dir.join("good-neighbour.tree").display().to_string();
    let runs: Vec<Vec<&str>> = vec![
        vec!["localize", "--log", "good.clf", "--map", "good.yaml", "--quiet", "--out", &out_traj],
        vec!["evaluate", "--estimate", "good.traj", "--reference", "good.traj"],
        vec!["tree", "--map", "good.yaml", "--params", "good-dual.yaml", "--log", "good.clf", "--out", &tree],
        vec!["tree", "--inspect", &tree, "--map", "good.yaml"],
        vec!["localize", "--log", "good.clf", "--map", "good.yaml", "--params", "good-dual.yaml", "--tree", &tree],
        vec![
            "tree",
            "--map",
            "good.yaml",
            "--params",
            &neighbour_params,
            "--log",
            "good.clf",
            "--out",
            &neighbour_tree,
        ],
        vec!["tree", "--inspect", &neighbour_tree, "--map", "good.yaml"],
        vec![
            "localize",
            "--log",
            "good.clf",
            "--map",
            "good.yaml",
            "--params",
            &neighbour_params,
            "--tree",
            &neighbour_tree,
        ],
    ];
    for args in runs {
        let out = mcl(&args);
        assert!(out.status.success(), "mcl {} failed:\n{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    }
    // The estimate written by localize has one pose per scan of good.clf.
    let traj = mcl_logs::read_trajectory_file(&out_traj).expect("the estimate reads back");
    assert_eq!(traj.len(), 3);
}
