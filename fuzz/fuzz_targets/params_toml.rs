//! Simulation parameter overrides: never panic, and whatever is accepted passes the
//! model's own check.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(v) = toml_value(text) {
            let base = tanglekit::sim::params::Params::tangling();
            if let Ok(p) = base.apply_value(&v) {
                assert!(p.check().is_ok());
            }
        }
    }
});

/// TOML to the JSON value `Params::apply_value` takes, as `apply_file` does.
fn toml_value(text: &str) -> Result<serde_json::Value, ()> {
    let v: toml::Value = toml::from_str(text).map_err(|_| ())?;
    serde_json::to_value(v).map_err(|_| ())
}
