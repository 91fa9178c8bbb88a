//! Skeleton benchmark on the 16 skeleton tubes of `fixtures::skeleton_tubes()`: prints, per
//! mesh, curve or loop, raw and refined max/mean distance to the exact centreline, and the
//! median time of `skeleton::extract` over several runs (release build, single thread).
//!
//! `cargo bench --bench skeleton` (optionally `-- FILTER` to run only matching names).

use pipeslice::skeleton::{extract, SkeletonOptions};
use pipeslice_testkit::{skeleton_tubes, PipeSpec};
use std::time::Instant;

/// The binary's allocator, so the jobs run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn errors(spec: &PipeSpec, pts: &[nalgebra::Point3<f64>]) -> (f64, f64) {
    let d: Vec<f64> = pts
        .iter()
        .map(|p| spec.distance_from_centreline(p))
        .collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (max, d.iter().sum::<f64>() / d.len().max(1) as f64)
}

/// Largest second difference of the error vectors p_k − C(s_k): the jitter a Bezier fit sees.
fn jitter(spec: &PipeSpec, pts: &[nalgebra::Point3<f64>]) -> f64 {
    let e: Vec<nalgebra::Vector3<f64>> = pts
        .iter()
        .map(|p| p - spec.centreline.point(spec.project(p).0))
        .collect();
    e.windows(3)
        .map(|w| (w[0] - 2.0 * w[1] + w[2]).norm())
        .fold(0.0, f64::max)
}

fn dist1(spec: &PipeSpec, p: &nalgebra::Point3<f64>) -> f64 {
    (p - spec.centreline.point(spec.project(p).0)).norm()
}

fn env_f(k: &str, d: f64) -> f64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn main() {
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    println!(
        "{:<22} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "mesh", "tris", "shape", "raw max", "raw mean", "ref max", "ref mean", "jitter", "median s"
    );
    println!("(raw short = how far the raw MCF path stops from the bottom / top end face, mm)");
    for spec in skeleton_tubes() {
        if filter
            .as_ref()
            .is_some_and(|f| !spec.name.contains(f.as_str()))
        {
            continue;
        }
        let part = spec.part();
        let d = SkeletonOptions::default();
        let opts = SkeletonOptions {
            w_l: env_f("SKEL_WL", d.w_l),
            w_h: env_f("SKEL_WH", d.w_h),
            w_m: env_f("SKEL_WM", d.w_m),
            edge_per_radius: env_f("SKEL_EDGE", d.edge_per_radius),
            smooth_mm: env_f("SKEL_SMOOTH", d.smooth_mm),
            ..d
        };
        let runs = if part.mesh.faces.len() > 20_000 {
            7
        } else {
            11
        };
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let t = Instant::now();
            let r = extract(&part, &opts, &mut |_, _| {});
            times.push(t.elapsed().as_secs_f64());
            last = Some(r);
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        match last {
            Some(Ok(r)) => {
                let (rm, ra) = errors(&spec, &r.raw.points);
                let (fm, fa) = errors(&spec, &r.refined.points);
                if std::env::var_os("SKEL_DUMP").is_some() {
                    for q in &r.raw.points {
                        println!(
                            "  raw s {:7.2} err {:.3}",
                            spec.project(q).0,
                            dist1(&spec, q)
                        );
                    }
                }
                let l = spec.centreline.length();
                let s0 = spec.project(&r.raw.points[0]).0;
                let s1 = spec.project(&r.raw.points[r.raw.points.len() - 1]).0;
                println!(
                    "{:<22} {:>7} {:>6} {:>9.4} {:>9.4} {:>9.5} {:>9.5} {:>9.6} {:>9.4}  raw short {:.1}/{:.1}",
                    spec.name,
                    part.mesh.faces.len(),
                    "curve",
                    rm,
                    ra,
                    fm,
                    fa,
                    jitter(&spec, &r.refined.points),
                    median,
                    s0,
                    l - s1
                );
            }
            Some(Err(e)) => println!("{:<22} FAILED: {e}", spec.name),
            None => {}
        }
    }
}
