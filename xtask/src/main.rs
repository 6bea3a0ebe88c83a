//! Developer tasks, run as `cargo xtask TASK [ARGS]` (the alias lives in `.cargo/config.toml`).
//!
//! `cargo xtask experiment NAME [FLAGS]` builds the `mcl` program of `mcl-sim` in release mode and runs
//! `mcl experiment NAME [FLAGS]`; everything after the task name is passed through unchanged. This crate has no
//! dependencies and only calls cargo through `$CARGO`, so it compiles in a second.

use std::process::{Command, ExitCode};

const HELP: &str = "\
cargo xtask: developer tasks for robust-mcl

USAGE:
    cargo xtask experiment NAME [FLAGS]   run one of the article's experiments (release build of `mcl`)
    cargo xtask experiment --help         list the experiments and their flags
    cargo xtask mcl [ARGS]                run the `mcl` program itself (release build)
    cargo xtask help                      this message

EXAMPLES:
    cargo xtask experiment noise-sweep            the article's Figs. 10, 12, 13 and 15
    cargo xtask experiment kidnap --quick         a small version of Fig. 16 in seconds
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (task, rest) = match args.split_first() {
        Some((t, r)) => (t.as_str(), r),
        None => {
            eprint!("{HELP}");
            return ExitCode::from(2);
        }
    };
    let mcl_args: Vec<String> = match task {
        "experiment" => std::iter::once("experiment".to_string()).chain(rest.iter().cloned()).collect(),
        "mcl" => rest.to_vec(),
        "help" | "--help" | "-h" => {
            print!("{HELP}");
            return ExitCode::SUCCESS;
        }
        other => {
            eprintln!("error: unknown task `{other}`\n\n{HELP}");
            return ExitCode::from(2);
        }
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    eprintln!(
        "xtask: building the mcl program (release; the first build compiles every dependency and takes a few minutes)"
    );
    let status = Command::new(cargo)
        .args(["run", "--release", "--quiet", "--package", "mcl-sim", "--bin", "mcl", "--"])
        .args(&mcl_args)
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => ExitCode::from(s.code().map_or(1, |c| c.clamp(1, 255) as u8)),
        Err(e) => {
            eprintln!("error: could not run cargo: {e}");
            ExitCode::FAILURE
        }
    }
}
