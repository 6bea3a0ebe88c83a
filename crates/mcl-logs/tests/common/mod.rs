//! Paths shared by the integration tests: the fixtures and the data folder of the repository.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// `fixtures/logs/NAME` of the workspace.
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/logs").join(name)
}

/// A file of the data folder (`$MCL_DATA_DIR`, else the repository's `data/`), as it is or gzip-compressed
/// (`NAME.gz`), or `None` with a printed note when neither is there.
pub fn data_file(relative: &str) -> Option<PathBuf> {
    let root = std::env::var_os("MCL_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data"));
    let plain = root.join(relative);
    let path = if plain.is_file() { plain } else { root.join(format!("{relative}.gz")) };
    if path.is_file() {
        Some(path)
    } else {
        println!("note: {} not found, skipping this check (set MCL_DATA_DIR to the data folder)", path.display());
        None
    }
}
