//! Writes `<OUT_DIR>/<name>.stl` (binary STL) for every bent fixture
//! ([`pipeslice_testkit::bent_fixtures`]); the tests build them in memory.
//!
//! `cargo run --release --example gen_bent -- OUT_DIR [TRIANGLES]` (TRIANGLES: about that
//! many triangles each, as `gen_fixtures` does; default the fixtures' own tessellation)

use pipeslice_testkit::bent_fixtures;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("bent"), PathBuf::from);
    let count: Option<usize> = std::env::args().nth(2).map(|s| s.parse()).transpose()?;
    std::fs::create_dir_all(&dir)?;
    for spec in bent_fixtures() {
        let spec = match count {
            Some(n) => spec.with_triangle_count(n),
            None => spec,
        };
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
