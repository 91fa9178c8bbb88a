//! Writes `<OUT_DIR>/<name>.stl` (binary STL) for every bent fixture
//! ([`pipeslice_testkit::bent_fixtures`]); the tests build them in memory.
//!
//! `cargo run --release --example gen_bent -- OUT_DIR`

use pipeslice_testkit::bent_fixtures;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("bent"), PathBuf::from);
    std::fs::create_dir_all(&dir)?;
    for spec in bent_fixtures() {
        let path = dir.join(format!("{}.stl", spec.name));
        let mut bytes = Vec::new();
        pipeslice::stl::write_binary_stl(
            &mut bytes,
            &format!("pipeslice bent fixture {}", spec.name),
            &spec.triangles(),
        )?;
        std::fs::write(&path, &bytes)?;
        println!("{}", path.display());
    }
    Ok(())
}
