//! Writes `fixtures/<name>.stl` (binary STL) for every paper fixture.
//!
//! Run from the repository root: `cargo run --release --example gen_fixtures [OUT_DIR]`.

use pipeslice::fixtures::paper_fixtures;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("fixtures"), PathBuf::from);
    std::fs::create_dir_all(&dir)?;
    for spec in paper_fixtures() {
        let path = dir.join(format!("{}.stl", spec.name));
        let mut bytes = Vec::new();
        pipeslice::stl::write_binary_stl(
            &mut bytes,
            &format!("pipeslice fixture {}", spec.name),
            &spec.triangles(),
        )?;
        std::fs::write(&path, &bytes)?;
        println!(
            "{}: {} triangles",
            path.display(),
            bytes.len().saturating_sub(84) / 50
        );
    }
    Ok(())
}
