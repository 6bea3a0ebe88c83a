//! Running `mcl` under an address-space limit of 8 GB with a kill timeout, and checking that it was refused cleanly:
//! shared by the tests of hostile counts (`limits.rs`) and hostile input files (`input_bounds.rs`).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longest time a refused command may take.
pub const TIMEOUT: Duration = Duration::from_secs(30);

pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures")
}

pub fn path(p: &Path) -> String {
    p.display().to_string()
}

pub fn csail_map() -> String {
    path(&fixtures().join("maps/csail.yaml"))
}

/// Whether `sh` can run the program under an address-space limit; prints a note when it cannot.
pub fn shell_available() -> bool {
    let ok = Command::new("sh").args(["-c", "ulimit -v 8000000"]).status().is_ok_and(|s| s.success());
    if !ok {
        eprintln!("note: no `sh` with `ulimit -v` here; the tests under an address-space limit are skipped");
    }
    ok
}

/// What a finished run of `mcl` gave.
pub struct Run {
    pub code: Option<i32>,
    pub stderr: String,
    pub elapsed: Duration,
}

/// Runs `mcl args` under `ulimit -v 8000000` (8 GB of address space) with the environment `env` (and no inherited
/// `MCL_LIMITS`), killing it and failing after [`TIMEOUT`], so that a blocked read fails the test instead of hanging
/// it.
pub fn mcl_limited(args: &[&str], env: &[(&str, &str)]) -> Run {
    let mut cmd = Command::new("sh");
    cmd.args(["-c", "ulimit -v 8000000; exec \"$0\" \"$@\"", env!("CARGO_BIN_EXE_mcl")]).args(args);
    cmd.env_remove("MCL_LIMITS").envs(env.iter().copied());
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("run sh");
    let mut pipe = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = pipe.read_to_string(&mut s);
        s
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for mcl") {
            break status;
        }
        if t0.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("mcl {args:?} ran for more than {TIMEOUT:?}: killed");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let elapsed = t0.elapsed();
    Run { code: status.code(), stderr: reader.join().expect("stderr reader"), elapsed }
}

/// Runs `mcl args` and checks it was refused cleanly: a non-zero exit that is neither a panic's (101) nor a
/// signal, stderr starting with `error` and holding every one of `expected`, no panic, within [`TIMEOUT`]; returns
/// the message.
pub fn refused(args: &[&str], env: &[(&str, &str)], expected: &[&str]) -> String {
    let run = mcl_limited(args, env);
    let err = &run.stderr;
    match run.code {
        None => panic!("mcl {args:?} was ended by a signal:\n{err}"),
        Some(0) => panic!("mcl {args:?} succeeded:\n{err}"),
        Some(101) => panic!("mcl {args:?} exited as a panic does (101):\n{err}"),
        Some(_) => {}
    }
    assert!(!err.contains("panicked"), "mcl {args:?} panicked:\n{err}");
    assert!(err.starts_with("error"), "mcl {args:?}: stderr does not start with `error`:\n{err}");
    for e in expected {
        assert!(err.contains(e), "mcl {args:?}: expected `{e}` in:\n{err}");
    }
    assert!(run.elapsed < TIMEOUT, "mcl {args:?} took {:?}", run.elapsed);
    err.clone()
}
