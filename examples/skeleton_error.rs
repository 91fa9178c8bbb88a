//! How close the skeleton comes to the exact centreline, and how long it takes, on the paper
//! fixtures at a given triangle count: `cargo run --release --example skeleton_error -- [N]
//! [NAME…]` (default 1 000 000, every paper fixture). For each fixture prints the extraction's
//! wall time after placing (the exact placed part, [`pipeslice_testkit::PipeSpec::part`]) and the
//! refined curve's largest and mean distance from the exact centreline, mm: what a change to the
//! skeleton's speed must not cost in accuracy (issue 12).

use pipeslice::skeleton::{extract, SkeletonOptions};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().map_or(Ok(1_000_000), |s| s.parse())?;
    let names: Vec<String> = args.collect();
    for spec in pipeslice_testkit::paper_fixtures() {
        if !names.is_empty() && !names.contains(&spec.name) {
            continue;
        }
        let spec = spec.with_triangle_count(n);
        let part = spec.part();
        let t0 = Instant::now();
        let r = extract(&part, &SkeletonOptions::default(), &mut |_, _| {})?;
        let dt = t0.elapsed().as_secs_f64();
        let d: Vec<f64> = r
            .refined
            .points
            .iter()
            .map(|p| spec.distance_from_centreline(p))
            .collect();
        let max = d.iter().copied().fold(0.0, f64::max);
        let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
        println!(
            "{:<14} {:>8} faces  skeleton {dt:.3} s  error max {max:.5} mean {mean:.5} mm",
            spec.name,
            part.mesh.faces.len()
        );
    }
    Ok(())
}
