//! Writes `fixtures/<name>.stl` (binary STL) for every paper fixture.
//!
//! Run from the repository root: `cargo run --release --example gen_fixtures [OUT_DIR [TRIANGLES]]`;
//! with TRIANGLES, each fixture is remeshed to about that many triangles (e.g. the 50k and 1M
//! models of the speed targets, issue 12).

use pipeslice::fixtures::paper_fixtures;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("fixtures"), PathBuf::from);
    let triangles: Option<usize> = std::env::args().nth(2).map(|n| n.parse()).transpose()?;
    std::fs::create_dir_all(&dir)?;
    for spec in paper_fixtures() {
        let spec = match triangles {
            Some(n) => spec.with_triangle_count(n),
            None => spec,
        };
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
