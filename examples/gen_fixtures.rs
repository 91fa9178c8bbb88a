//! Writes `fixtures/<name>.stl` (binary STL) for every paper fixture.
//!
//! Run from the repository root: `cargo run --release --example gen_fixtures [OUT_DIR [TRIANGLES
//! [fan]]]`; with TRIANGLES, each fixture is remeshed to about that many triangles (e.g. the 50k
//! and 1M models of the speed targets, issue 12); with `fan`, as solid rods (no bore) whose end
//! caps are fans from the centre, written as `<name>_solid_fan.stl`.

use pipeslice_testkit::paper_fixtures;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("fixtures"), PathBuf::from);
    let triangles: Option<usize> = std::env::args().nth(2).map(|n| n.parse()).transpose()?;
    let fan = std::env::args().nth(3).as_deref() == Some("fan");
    std::fs::create_dir_all(&dir)?;
    for mut spec in paper_fixtures() {
        if fan {
            spec.bore = None;
        }
        let spec = match triangles {
            Some(n) => spec.with_triangle_count(n),
            None => spec,
        };
        let (name, tris) = if fan {
            (
                format!("{}_solid_fan", spec.name),
                spec.triangles_fan_caps(),
            )
        } else {
            (spec.name.to_string(), spec.triangles())
        };
        let path = dir.join(format!("{name}.stl"));
        let mut bytes = Vec::new();
        pipeslice::stl::write_binary_stl(&mut bytes, &format!("pipeslice fixture {name}"), &tris)?;
        std::fs::write(&path, &bytes)?;
        println!(
            "{}: {} triangles",
            path.display(),
            bytes.len().saturating_sub(84) / 50
        );
    }
    Ok(())
}
