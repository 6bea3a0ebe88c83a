//! Hostile input files (docs/reliability.md, "Limits"): a gzip log holding one line longer than the `line_bytes`
//! limit, a gzip log that decompresses to more than `input_bytes`, a PNG whose header claims 20000 × 20000 pixels,
//! `/dev/zero` and FIFOs given as a log, a parameter file, a map or a map's image. `mcl` stops with an error naming
//! the file and the limit (or saying that the file is not a regular file) under an address space of 8 GB, within
//! seconds, never with a panic, an abort, a signal or a blocked read. The files are generated here, in a temporary
//! folder; the limits are lowered with `MCL_LIMITS` so that the files stay small. A valid log behind 2500 comment
//! lines is recognised.

#[path = "support/limited.rs"]
mod limited;
use limited::{csail_map, fixtures, mcl_limited, path, refused, shell_available};
use std::io::Write;
use std::path::Path;
use std::process::Command;
use tempfile::TempDir;

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-input-bounds-{name}-")).tempdir().unwrap()
}

/// Writes `repeat` copies of `chunk` after `head` to a gzip file, streaming (nothing of that size is held).
fn write_gzip(file: &Path, head: &[u8], chunk: &[u8], repeat: usize) {
    let f = std::fs::File::create(file).unwrap();
    let mut gz = flate2::write::GzEncoder::new(std::io::BufWriter::new(f), flate2::Compression::fast());
    gz.write_all(head).unwrap();
    for _ in 0..repeat {
        gz.write_all(chunk).unwrap();
    }
    gz.finish().unwrap().flush().unwrap();
}

#[test]
fn a_line_longer_than_the_limit_is_refused_by_localize_and_map() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("line");
    let dir = tmp.path();
    let log = dir.join("one-line.clf.gz");
    // 16 MiB of one line ("FLASER 1 1 1 ..."), 16 times the lowered limit of 1 MiB.
    write_gzip(&log, b"FLASER ", &b"1 ".repeat(4096), 2048);
    assert!(std::fs::metadata(&log).unwrap().len() < 1 << 20);
    let (log, out) = (path(&log), path(&dir.join("out.yaml")));
    let env = [("MCL_LIMITS", "line_bytes=1048576")];
    let expected = ["one-line.clf.gz:1", "longer than the limit of 1048576 bytes per line", "MCL_LIMITS=line_bytes=N"];
    refused(&["localize", "--log", &log, "--map", &csail_map(), "--quiet"], &env, &expected);
    refused(&["map", "--log", &log, "--out", &out], &env, &expected);
    // Given the format, the reader (not the sniffer) refuses it the same way.
    refused(&["map", "--log", &log, "--out", &out, "--format", "carmen"], &env, &expected);
    assert!(!dir.join("out.yaml").exists(), "a refused command wrote");
}

#[test]
fn a_log_that_decompresses_beyond_the_limit_is_refused() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("size");
    let dir = tmp.path();
    let valid = std::fs::read(fixtures().join("logs/mit-csail-head200.clf")).unwrap();
    let log = dir.join("bomb.clf.gz");
    // Valid scans, 20 copies of the 200-line head of the CSAIL log: more than 4 MB against a limit of 2 MB.
    write_gzip(&log, b"", &valid, 20);
    assert!(valid.len() * 20 > 4_000_000);
    let (log, out) = (path(&log), path(&dir.join("out.yaml")));
    let env = [("MCL_LIMITS", "input_bytes=2e6")];
    let expected = ["bomb.clf.gz", "more than the limit of 2000000 bytes", "MCL_LIMITS=input_bytes=N"];
    refused(&["localize", "--log", &log, "--map", &csail_map(), "--quiet"], &env, &expected);
    refused(&["map", "--log", &log, "--out", &out], &env, &expected);
    assert!(!dir.join("out.yaml").exists(), "a refused command wrote");
}

/// A PNG whose header claims `width × height` grey pixels: a 1 × 1 image with its IHDR chunk patched and the
/// chunk's CRC recomputed, a few dozen bytes.
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    use image::ImageEncoder;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png).write_image(&[0], 1, 1, image::ExtendedColorType::L8).unwrap();
    assert_eq!(&png[12..16], b"IHDR");
    png[16..20].copy_from_slice(&width.to_be_bytes());
    png[20..24].copy_from_slice(&height.to_be_bytes());
    let mut crc = flate2::Crc::new();
    crc.update(&png[12..29]);
    png[29..33].copy_from_slice(&crc.sum().to_be_bytes());
    png
}

fn write_map_yaml(file: &Path, image: &str) {
    std::fs::write(
        file,
        format!("image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"),
    )
    .unwrap();
}

#[test]
fn an_image_claiming_more_pixels_than_the_limit_is_refused_from_its_header() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("png");
    let dir = tmp.path();
    let png = png_claiming(20_000, 20_000);
    assert!(png.len() < 400);
    std::fs::write(dir.join("big.png"), &png).unwrap();
    let yaml = dir.join("big.yaml");
    write_map_yaml(&yaml, "big.png");
    let log = path(&fixtures().join("logs/mit-csail-head200.clf"));
    refused(
        &["localize", "--log", &log, "--map", &path(&yaml), "--quiet"],
        &[],
        &[
            "big.png",
            "image of 20000 × 20000 pixels",
            "400000000 pixels is above the limit of 250000000 pixels",
            "MCL_LIMITS=image_pixels=N",
        ],
    );
    // A raised limit lets the header through; the decoder then finds the pixel data missing.
    let run = mcl_limited(
        &["localize", "--log", &log, "--map", &path(&yaml), "--quiet"],
        &[("MCL_LIMITS", "image_pixels=4e8")],
    );
    assert!(run.code.is_some_and(|c| c != 0 && c != 101), "{}", run.stderr);
    assert!(run.stderr.starts_with("error") && !run.stderr.contains("above the limit"), "{}", run.stderr);
}

#[test]
fn a_large_parameter_or_map_yaml_file_is_refused_by_text_bytes() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("text");
    let dir = tmp.path();
    let params = dir.join("params.yaml");
    std::fs::write(&params, format!("# {}\nalpha1: 0.2\n", "x".repeat(2000))).unwrap();
    let log = path(&fixtures().join("logs/mit-csail-head200.clf"));
    refused(
        &["localize", "--log", &log, "--map", &csail_map(), "--quiet", "--params", &path(&params)],
        &[("MCL_LIMITS", "text_bytes=1000")],
        &["params.yaml: file size: 2015 bytes is above the limit of 1000 bytes", "MCL_LIMITS=text_bytes=N"],
    );
    let yaml = dir.join("map.yaml");
    std::fs::write(&yaml, format!("# {}\n", "x".repeat(2000))).unwrap();
    refused(
        &["localize", "--log", &log, "--map", &path(&yaml), "--quiet"],
        &[("MCL_LIMITS", "text_bytes=1000")],
        &["map.yaml: file size:", "above the limit of 1000 bytes", "MCL_LIMITS=text_bytes=N"],
    );
}

#[test]
fn dev_zero_as_log_params_map_or_image_is_refused_as_not_a_regular_file() {
    let zero = Path::new("/dev/zero");
    if !zero.exists() {
        eprintln!("note: no /dev/zero here; skipped");
        return;
    }
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("zero");
    let dir = tmp.path();
    // A map is recognised by its extension: a link named `.yaml` to /dev/zero.
    let zero_yaml = dir.join("zero.yaml");
    #[cfg(unix)]
    std::os::unix::fs::symlink(zero, &zero_yaml).unwrap();
    let image_yaml = dir.join("image.yaml");
    write_map_yaml(&image_yaml, "/dev/zero");
    let log = path(&fixtures().join("logs/mit-csail-head200.clf"));
    let (map, out) = (csail_map(), path(&dir.join("out.yaml")));
    let what = "not a regular file (a character device)";
    refused(&["localize", "--log", "/dev/zero", "--map", &map, "--quiet"], &[], &["/dev/zero", what]);
    refused(&["map", "--log", "/dev/zero", "--out", &out], &[], &["/dev/zero", what]);
    refused(&["localize", "--log", &log, "--map", &map, "--quiet", "--params", "/dev/zero"], &[], &["/dev/zero", what]);
    refused(&["localize", "--log", &log, "--map", &path(&zero_yaml), "--quiet"], &[], &["zero.yaml", what]);
    refused(&["localize", "--log", &log, "--map", &path(&image_yaml), "--quiet"], &[], &["/dev/zero", what]);
    let traj = dir.join("t.traj");
    std::fs::write(&traj, "1.0 0 0 0\n").unwrap();
    refused(&["evaluate", "--estimate", &path(&traj), "--reference", "/dev/zero"], &[], &["/dev/zero", what]);
}

/// Makes a FIFO with `mkfifo`; `false` (with a note) where there is none.
fn mkfifo(file: &Path) -> bool {
    let ok = Command::new("mkfifo").arg(file).status().is_ok_and(|s| s.success());
    if !ok {
        eprintln!("note: cannot make a FIFO with `mkfifo` here; the FIFO case is skipped");
    }
    ok
}

#[test]
fn a_fifo_as_log_params_or_image_is_refused_without_blocking() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("fifo");
    let dir = tmp.path();
    let (fifo_log, fifo_png, fifo_params) = (dir.join("fifo.clf"), dir.join("fifo.png"), dir.join("fifo.yaml"));
    if !(mkfifo(&fifo_log) && mkfifo(&fifo_png) && mkfifo(&fifo_params)) {
        return;
    }
    let yaml = dir.join("map.yaml");
    write_map_yaml(&yaml, "fifo.png");
    let log = path(&fixtures().join("logs/mit-csail-head200.clf"));
    let (map, out) = (csail_map(), path(&dir.join("out.yaml")));
    let what = "not a regular file (a FIFO)";
    let fl = path(&fifo_log);
    refused(&["localize", "--log", &fl, "--map", &map, "--quiet"], &[], &[&format!("error: {fl}: {what}")]);
    refused(&["map", "--log", &fl, "--out", &out], &[], &["fifo.clf", what]);
    refused(&["map", "--log", &fl, "--out", &out, "--format", "cmu"], &[], &["fifo.clf", what]);
    refused(&["localize", "--log", &log, "--map", &path(&yaml), "--quiet"], &[], &["fifo.png", what]);
    let fp = path(&fifo_params);
    refused(&["localize", "--log", &log, "--map", &map, "--quiet", "--params", &fp], &[], &["fifo.yaml", what]);
}

#[test]
fn a_valid_log_behind_2500_comment_lines_is_recognised() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("comments");
    let dir = tmp.path();
    let valid = std::fs::read_to_string(fixtures().join("logs/csail-corrected-head300.log")).unwrap();
    let log = dir.join("commented.log");
    std::fs::write(&log, format!("{}\n{valid}", "# a comment line of the logger's header\n".repeat(2500))).unwrap();
    let out = dir.join("map.yaml");
    let run = mcl_limited(&["map", "--log", &path(&log), "--out", &path(&out)], &[]);
    assert_eq!(run.code, Some(0), "mcl map on a log behind 2500 comment lines:\n{}", run.stderr);
    assert!(out.exists());
    // A file of comments only says what was looked at.
    let comments = dir.join("comments.log");
    std::fs::write(&comments, "# nothing but comments\n".repeat(2500)).unwrap();
    refused(
        &["map", "--log", &path(&comments), "--out", &path(&dir.join("none.yaml"))],
        &[],
        &["comments.log: no log message: the file's 2500 lines are all blank or `#` comments"],
    );
}
