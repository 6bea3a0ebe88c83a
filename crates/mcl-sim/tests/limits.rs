//! Hostile counts and sizes (docs/reliability.md, "Limits"): `mcl` given a particle count, a number of training
//! scans, beams, runs, steps, threads or a picture size far above its documented limit, from a flag or from a
//! parameter file, stops at once with an error naming the value, the limit and how to raise it — under an address
//! space of 8 GB, within seconds, never with a panic, an abort or a signal. A limit raised with `MCL_LIMITS` lets a
//! value above the default through, and a malformed `MCL_LIMITS` is refused by every command.

#[path = "support/limited.rs"]
mod limited;
use limited::{csail_map, fixtures, path, refused, shell_available};
use tempfile::TempDir;

/// A fresh folder of its own under the system's temporary folder, removed when dropped (also when the test fails).
fn temp_dir(name: &str) -> TempDir {
    tempfile::Builder::new().prefix(&format!("mcl-limits-{name}-")).tempdir().unwrap()
}

/// [`refused`] for a value above its limit: the message names the flag or key, the value, the limit and the
/// `MCL_LIMITS` setting that raises it.
fn above(args: &[&str], given_by: &str, value: &str, max: &str, name: &str) {
    let raise = format!("MCL_LIMITS={name}=N");
    let err = refused(args, &[], &[given_by, value, &format!("above the limit of {max}"), &raise]);
    assert!(err.lines().count() <= 2, "mcl {args:?}: a short message expected:\n{err}");
}

fn csail_log() -> String {
    path(&fixtures().join("logs/mit-csail-head200.clf"))
}

#[test]
fn picture_sizes_above_the_limit_or_zero_are_refused() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("pictures");
    let dir = tmp.path();
    let traj = dir.join("t.traj");
    std::fs::write(&traj, "# t x y theta\n1.0 0 0 0\n2.0 1 0 0\n").unwrap();
    let (map, out) = (csail_map(), path(&dir.join("out.png")));
    let render = |size: &str| {
        ["render", "--map", &map, "--trajectory", &path(&traj), "--out", &out, "--size", size].map(String::from)
    };
    for size in ["4294967295", "1000000", "16385"] {
        let args = render(size);
        above(&args.iter().map(String::as_str).collect::<Vec<_>>(), "--size", size, "16384", "picture_side");
    }
    let args = render("0");
    refused(&args.iter().map(String::as_str).collect::<Vec<_>>(), &[], &["--size must be at least 1"]);
    let (log, frames) = (csail_log(), path(&dir.join("frames")));
    let localize = ["localize", "--log", &log, "--map", &map, "--quiet", "--render", &frames, "--render-size"];
    above(&[&localize[..], &["1000000"]].concat(), "--render-size", "1000000", "16384", "picture_side");
    refused(&[&localize[..], &["0"]].concat(), &[], &["--render-size must be at least 1"]);
    let snapshot = ["snapshot", "--out", &frames, "--size"];
    above(&[&snapshot[..], &["1000000"]].concat(), "--size", "1000000", "16384", "picture_side");
    refused(&[&snapshot[..], &["0"]].concat(), &[], &["--size must be at least 1"]);
    assert!(!dir.join("out.png").exists() && !dir.join("frames").exists(), "a refused command wrote");
}

#[test]
fn particle_counts_above_the_limit_are_refused_from_flags_and_parameter_files() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("particles");
    let dir = tmp.path();
    let (log, map, out) = (csail_log(), csail_map(), path(&dir.join("out")));
    let localize = ["localize", "--log", log.as_str(), "--map", map.as_str(), "--quiet"];
    above(
        &[&localize[..], &["--particles", "1000000000"]].concat(),
        "--particles",
        "1000000000",
        "10000000",
        "particles",
    );
    // From a flat parameter file and from a nav2 one, naming the file, the line and the key.
    for (name, text, at, key) in [
        ("flat.yaml", "alpha1: 0.2\nparticles: 1e9\n", "flat.yaml:2", "'particles'"),
        (
            "nav2.yaml",
            "amcl:\n  ros__parameters:\n    algorithm: kld\n    max_particles: 1000000000\n",
            "nav2.yaml:4",
            "'max_particles'",
        ),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let p = path(&p);
        let args = [&localize[..], &["--params", &p]].concat();
        refused(
            &args,
            &[],
            &[at, key, "1000000000", "above the limit of 10000000 particles", "MCL_LIMITS=particles=N"],
        );
    }
    above(
        &["snapshot", "--out", &out, "--particles", "1000000000"],
        "--particles",
        "1000000000",
        "10000000",
        "particles",
    );
    let experiment = ["experiment", "noise-sweep", "--quick", "--out", out.as_str()];
    above(
        &[&experiment[..], &["--particles", "100,1000000000"]].concat(),
        "--particles",
        "1000000000",
        "10000000",
        "particles",
    );
    above(
        &[&experiment[..], &["--filter", "max_particles=1000000000"]].concat(),
        "--filter max_particles",
        "1000000000",
        "10000000",
        "particles",
    );
    assert!(!dir.join("out").join("runs").exists(), "a refused experiment ran");
}

#[test]
fn training_scans_and_beams_above_the_limit_are_refused() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("training");
    let dir = tmp.path();
    let (log, map, out) = (csail_log(), csail_map(), path(&dir.join("s.tree")));
    let tree = ["tree", "--map", map.as_str(), "--log", log.as_str(), "--out", out.as_str()];
    above(
        &[&tree[..], &["--scans", "1000000000000"]].concat(),
        "--scans",
        "1000000000000",
        "10000000",
        "training_scans",
    );
    for (name, text, key, value, max, limit) in [
        (
            "scans.yaml",
            "dual_training_scans: 1e12\n",
            "'dual_training_scans'",
            "1000000000000",
            "10000000",
            "training_scans",
        ),
        ("beams.yaml", "dual_sampler: grid\ndual_beams: 1e9\n", "'dual_beams'", "1000000000", "10000", "beams"),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let at = format!("{name}:{}", text.lines().count());
        let path_p = path(&p);
        for cmd in [&tree[..], &["localize", "--log", &log, "--map", &map, "--quiet", "--algorithm", "mixture"]] {
            let args = [cmd, &["--params", &path_p]].concat();
            refused(
                &args,
                &[],
                &[&at, key, value, &format!("above the limit of {max}"), &format!("MCL_LIMITS={limit}=N")],
            );
        }
    }
    assert!(!dir.join("s.tree").exists(), "a refused training wrote a sampler");
}

#[test]
fn runs_steps_and_threads_above_the_limit_are_refused() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("runs");
    let dir = tmp.path();
    let out = path(&dir.join("out"));
    let experiment = ["experiment", "noise-sweep", "--quick", "--out", out.as_str()];
    above(&[&experiment[..], &["--runs", "4294967296"]].concat(), "--runs", "4294967296", "1000000", "runs");
    above(&[&experiment[..], &["--threads", "1000000"]].concat(), "--threads", "1000000", "1024", "threads");
    refused(&[&experiment[..], &["--runs", "0"]].concat(), &[], &["--runs must be at least 1"]);
    let snapshot = ["snapshot", "--out", out.as_str(), "--length"];
    above(&[&snapshot[..], &["1000000000000"]].concat(), "--length", "1000000000000", "1000000", "steps");
    for scenario in ["laser", "ceiling"] {
        let args = ["snapshot", "--scenario", scenario, "--out", &out, "--length", "1000000000000"];
        above(&args, "--length", "1000000000000", "1000000", "steps");
    }
    assert!(!dir.join("out").join("runs").exists(), "a refused experiment ran");
}

#[test]
fn mcl_limits_raises_and_lowers_limits_and_a_malformed_setting_is_refused() {
    if !shell_available() {
        return;
    }
    let tmp = temp_dir("override");
    let dir = tmp.path();
    let (log, map) = (csail_log(), csail_map());
    let missing = path(&dir.join("missing.yaml"));
    // Raised: a count above the default passes the limit and the command goes on to its next check (here, a map
    // that does not exist), which is cheap.
    let err = refused(
        &["localize", "--log", &log, "--map", &missing, "--quiet", "--particles", "20000000"],
        &[("MCL_LIMITS", "particles=1e8")],
        &["missing.yaml"],
    );
    assert!(!err.contains("above the limit"), "{err}");
    let params = dir.join("scans.yaml");
    std::fs::write(&params, "dual_training_scans: 20000000\n").unwrap();
    let out = path(&dir.join("s.tree"));
    let err = refused(
        &["tree", "--map", &missing, "--log", &log, "--params", &path(&params), "--out", &out],
        &[("MCL_LIMITS", " training_scans = 2e7 , picture_side=20000")],
        &["missing.yaml"],
    );
    assert!(!err.contains("above the limit"), "{err}");
    // The same without the setting is refused by the limit.
    refused(
        &["tree", "--map", &missing, "--log", &log, "--params", &path(&params), "--out", &out],
        &[],
        &["'dual_training_scans'", "20000000", "above the limit of 10000000 training scans"],
    );
    // Lowered.
    refused(
        &["localize", "--log", &log, "--map", &map, "--quiet", "--particles", "11"],
        &[("MCL_LIMITS", "particles=10")],
        &["--particles 11 is above the limit of 10 particles"],
    );
    // Malformed: refused by every command, naming the variable and the syntax, whether or not it checks a limit.
    let traj = dir.join("t.traj");
    std::fs::write(&traj, "# t x y theta\n1.0 0 0 0\n").unwrap();
    for (spec, what) in
        [("particle=5", "unknown limit `particle`"), ("particles=lots", "`lots`"), ("particles", "NAME=N")]
    {
        for args in [
            &["evaluate", "--estimate", &path(&traj), "--reference", &path(&traj)][..],
            &["localize", "--log", &log, "--map", &map, "--quiet"][..],
        ] {
            refused(args, &[("MCL_LIMITS", spec)], &[&format!("MCL_LIMITS=`{spec}`"), what, "NAME=N"]);
        }
    }
}
