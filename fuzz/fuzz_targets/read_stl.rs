//! Any bytes through `read_stl`; small successful reads also through `prepare`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pipeslice::mesh::{prepare, BaseEnd, PrepareOptions};

fuzz_target!(|data: &[u8]| {
    if let Ok(d) = pipeslice::stl::read_stl(data) {
        assert!(!d.triangles.is_empty());
        if d.triangles.len() <= 4096 {
            let base = if data.len() % 2 == 0 {
                BaseEnd::Lowest
            } else {
                BaseEnd::Other
            };
            let _ = prepare(&d.triangles, &PrepareOptions { base, scale: None });
        }
    }
});
