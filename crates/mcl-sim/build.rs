//! Build script of `mcl`: records the git revision the program is built from, and embeds the repository's data
//! folder (`data/`, compressed), so that an installed `mcl` runs the real-data experiments without a data folder.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    git_revision(&manifest);
    embed_data(&manifest.join("..").join("..").join("data"), &out);
}

/// `MCL_GIT_REVISION`: `git rev-parse HEAD` of the source tree, `-dirty` when tracked files changed, `unknown`
/// outside a git checkout (a packaged crate).
fn git_revision(manifest: &Path) {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .current_dir(manifest)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let revision = match git(&["rev-parse", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-dirty") } else { rev }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo:rustc-env=MCL_GIT_REVISION={revision}");
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        let dir = PathBuf::from(dir);
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={}", dir.join(f).display());
        }
        if let Some(head) = std::fs::read_to_string(dir.join("HEAD"))
            .ok()
            .and_then(|h| h.strip_prefix("ref: ").map(|r| r.trim().to_string()))
        {
            println!("cargo:rerun-if-changed={}", dir.join(head).display());
        }
    }
}

/// Writes `embedded_data.rs`: every file of `data` (except its README) as `(path, gzip bytes)`, files that are not
/// gzip already compressed here. Without a data folder (a packaged crate) the table is empty.
fn embed_data(data: &Path, out: &Path) {
    println!("cargo:rerun-if-changed={}", data.display());
    let mut files = Vec::new();
    collect(data, data, &mut files);
    files.sort();
    let mut table = String::from("/// The embedded data folder: `(path relative to data/, gzip bytes)`.\n");
    table.push_str("pub static FILES: &[(&str, &[u8])] = &[\n");
    for rel in &files {
        let src = data.join(rel);
        println!("cargo:rerun-if-changed={}", src.display());
        let bytes = std::fs::read(&src).unwrap_or_else(|e| panic!("reading {}: {e}", src.display()));
        let gz = if bytes.starts_with(&[0x1f, 0x8b]) {
            bytes
        } else {
            let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
            enc.write_all(&bytes).expect("compressing into memory");
            enc.finish().expect("compressing into memory")
        };
        let target = out.join("data").join(format!("{rel}.embedded"));
        std::fs::create_dir_all(target.parent().expect("a file has a folder")).expect("creating OUT_DIR/data");
        std::fs::write(&target, gz).expect("writing OUT_DIR/data");
        table.push_str(&format!("    ({rel:?}, include_bytes!({:?})),\n", target.display().to_string()));
    }
    table.push_str("];\n");
    std::fs::write(out.join("embedded_data.rs"), table).expect("writing embedded_data.rs");
}

fn collect(root: &Path, dir: &Path, files: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(root, &p, files);
        } else if p.file_name().is_some_and(|n| n != "README.md") {
            let rel = p.strip_prefix(root).expect("under the root").to_string_lossy().replace('\\', "/");
            files.push(rel);
        }
    }
}
