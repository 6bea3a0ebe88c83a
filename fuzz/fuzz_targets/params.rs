//! Fuzzes the localisation parameter-file reader (`LocalizationParams::parse`, YAML with nav2_amcl names, flat or
//! nested) and its validation: any text is either parameters that validate or an `Err` naming the line or key, and
//! the models are built from validated parameters without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_localizer::params::LocalizationParams;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(file) = LocalizationParams::parse(text, "fuzz.yaml") else { return };
    if file.params.validate().is_ok() {
        let _ = file.params.filter_params();
        let _ = file.params.likelihood_field(30.0);
        let _ = file.params.beam(30.0);
    }
});
