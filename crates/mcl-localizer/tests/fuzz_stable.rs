//! Stable fuzzing of the localisation parameter-file reader inside `cargo test` (the `params` target of `fuzz/`
//! needs a nightly toolchain): structure-aware mutations of the parameter files of the repository (valid and
//! broken, flat and nested nav2 layout), each of which must be refused with an error or give parameters; those that
//! validate must give filter parameters that validate too, and the laser model they choose is built on a small map
//! without a panic. See `fuzz/stable.rs` for the mutations and the environment variables (`MCL_FUZZ_CASES`,
//! `MCL_FUZZ_SEED`, `MCL_FUZZ_REPLAY`).

#[path = "../../../fuzz/stable.rs"]
mod stable;

use mcl_localizer::laser::laser_model;
use mcl_localizer::params::LocalizationParams;
use stable::{Verdict, bad_files, fixture, mutate};
use std::path::Path;

/// Cases in `cargo test`.
const CASES: usize = 20_000;

#[test]
fn parameter_files_are_refused_or_validate_into_models() {
    let mut seeds = bad_files("params-", ".yaml");
    seeds.extend(bad_files("good-dual", ".yaml"));
    seeds.push(fixture("fixtures/real/params/beam-flat.yaml"));
    seeds.push(fixture("fixtures/real/params/nav2-default.yaml"));
    let map = mcl_maps::load_ros_map(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bad/good.yaml"))
        .expect("fixtures/bad/good.yaml loads")
        .grid;
    stable::run("params", &seeds, CASES, mutate, |data| {
        let Ok(text) = std::str::from_utf8(data) else { return Verdict::Refused };
        let Ok(file) = LocalizationParams::parse(text, "fuzz.yaml") else { return Verdict::Refused };
        if file.params.validate().is_err() {
            return Verdict::Refused;
        }
        let filter = file.params.filter_params();
        if let Err(e) = filter.validate() {
            panic!("parameters that validate give filter parameters that do not: {e}\n{filter:?}");
        }
        let _ = laser_model(&file.params, &map, 30.0);
        Verdict::Accepted
    });
}
