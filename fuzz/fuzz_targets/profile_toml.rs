//! Any text through `Profile::from_toml_str`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = pipeslice::profile::Profile::from_toml_str(text, "<fuzz>");
    }
});
