//! Writes the built-in maps (`office`, `museum`, `museum_ceiling`) into a folder, by default the workspace's `maps/`:
//! `cargo run -p mcl-maps --example write_builtin_maps [-- FOLDER]`. The crate's tests check that the committed files
//! equal what the code generates, so run this after changing `builtin.rs` and commit the result.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../maps"));
    std::fs::create_dir_all(&dir)?;
    for file in mcl_maps::builtin::builtin_files()? {
        let path = dir.join(&file.name);
        mcl_maps::atomic_write(&path, &file.bytes)?;
        println!("wrote {} ({} bytes)", path.display(), file.bytes.len());
    }
    Ok(())
}
