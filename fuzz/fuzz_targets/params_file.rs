//! The TOML parameter-file parser (and the ground-station file importer) on arbitrary text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let base = cfbs::control::aircraft::AircraftSettings::default();
        let _ = cfbs::params::parse_onto(text, "fuzz.toml", &base);
        let _ = cfbs::params::import(text, "fuzz.params", &base);
    }
});
