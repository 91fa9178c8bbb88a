//! Skeleton extraction on exact fixture pipes (5k meshes, to stay fast): one open curve from end
//! face to end face, within 0.05 mm of the exact centreline, refusals with reasons, determinism.

use pipeslice::skeleton::{extract, SkeletonError, SkeletonOptions, SkeletonResult};
use pipeslice_testkit::{paper_fixtures, skeleton_tubes, Centreline, Piece, PipeSpec, Section};

fn dist(spec: &PipeSpec, p: &nalgebra::Point3<f64>) -> f64 {
    spec.distance_from_centreline(p)
}

fn max_err(spec: &PipeSpec, pts: &[nalgebra::Point3<f64>]) -> f64 {
    pts.iter().map(|p| dist(spec, p)).fold(0.0, f64::max)
}

fn run(spec: &PipeSpec) -> SkeletonResult {
    extract(&spec.part(), &SkeletonOptions::default(), &mut |_, _| {})
        .unwrap_or_else(|e| panic!("{}: {e}", spec.name))
}

fn straight(name: &str, length: f64, bore: Option<f64>, tris: usize) -> PipeSpec {
    PipeSpec {
        name: name.into(),
        centreline: Centreline {
            pieces: vec![Piece::Line { length }],
        },
        outer: Section::Circle { radius: 10.0 },
        bore: bore.map(|radius| Section::Circle { radius }),
        n_around: 32,
        ring_spacing: 1.0,
    }
    .with_triangle_count(tris)
}

/// Checks the refined curve: exact end points, within `tol` of the centreline, monotone.
fn check_refined(spec: &PipeSpec, r: &SkeletonResult, tol: f64) {
    let part = spec.part();
    let p = &r.refined.points;
    assert_eq!(p[0], part.bottom.centre, "{}", spec.name);
    assert_eq!(*p.last().unwrap(), part.top.centre, "{}", spec.name);
    let e = max_err(spec, p);
    assert!(e < tol, "{}: refined error {e} mm", spec.name);
    // one open curve: arc-length positions of consecutive samples increase
    let s: Vec<f64> = p.iter().map(|q| spec.project(q).0).collect();
    for w in s.windows(2) {
        assert!(w[1] > w[0] - 1e-6, "{}: the curve turns back", spec.name);
    }
    let len = r.refined.length();
    let exact = spec.centreline.length();
    assert!(
        (len - exact).abs() < 0.01 * exact,
        "{}: length {len} vs {exact}",
        spec.name
    );
}

#[test]
fn the_eight_5k_tubes_give_one_curve_within_0_05_mm() {
    for spec in skeleton_tubes().iter().filter(|s| s.name.ends_with("_5k")) {
        let r = run(spec);
        check_refined(spec, &r, 0.05);
        // raw MCF path: one open curve from near one end to near the other
        let part = spec.part();
        let raw = &r.raw.points;
        assert!(raw.len() >= 3, "{}", spec.name);
        let (s0, s1) = (spec.project(&raw[0]).0, spec.project(raw.last().unwrap()).0);
        let l = spec.centreline.length();
        assert!(
            s0 < 2.0 * 10.0 && s1 > l - 2.0 * 10.0,
            "{}: raw {s0}..{s1} of {l}",
            spec.name
        );
        assert!((raw[0] - part.bottom.centre).norm() < 25.0, "{}", spec.name);
        let e = max_err(spec, raw);
        assert!(e < 5.0, "{}: raw error {e}", spec.name);
    }
}

#[test]
fn stubby_pipe_two_diameters_long() {
    for bore in [None, Some(8.0)] {
        let spec = straight("stubby", 40.0, bore, 3000);
        let r = run(&spec);
        check_refined(&spec, &r, 0.05);
    }
}

#[test]
fn very_coarse_and_fine_meshes() {
    let bend = skeleton_tubes()
        .into_iter()
        .find(|s| s.name == "bend90_solid_5k")
        .unwrap();
    let coarse = bend.clone().with_triangle_count(200);
    assert!(coarse.part().mesh.faces.len() < 400);
    let r = run(&coarse);
    // the coarse polygonal sections themselves are off the circle by ~1 mm; the centroids of
    // their sections stay close to the centreline
    check_refined(&coarse, &r, 0.5);
    let fine = bend.with_triangle_count(20_000);
    let r = run(&fine);
    check_refined(&fine, &r, 0.01);
}

#[test]
fn elliptic_section() {
    let spec = paper_fixtures()
        .into_iter()
        .find(|s| s.name == "arc_ellipse")
        .unwrap();
    let r = run(&spec);
    check_refined(&spec, &r, 0.05);
}

#[test]
fn radius_larger_than_length_is_refused() {
    let spec = straight("disc", 8.0, None, 2000);
    let err = extract(&spec.part(), &SkeletonOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(matches!(err, SkeletonError::TooShort { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("larger than its length"), "{msg}");
}

#[test]
fn same_pipe_at_5k_and_50k_agrees_within_0_05_mm() {
    let tubes = skeleton_tubes();
    let a = tubes.iter().find(|s| s.name == "sbend_hollow_5k").unwrap();
    let b = tubes.iter().find(|s| s.name == "sbend_hollow_50k").unwrap();
    let (ra, rb) = (run(a), run(b));
    // distance from every 5k sample to the 50k polyline
    let seg_dist = |p: &nalgebra::Point3<f64>, q: &[nalgebra::Point3<f64>]| {
        q.windows(2)
            .map(|w| {
                let ab = w[1] - w[0];
                let t = ((p - w[0]).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                (w[0] + ab * t - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let worst = ra
        .refined
        .points
        .iter()
        .map(|p| seg_dist(p, &rb.refined.points))
        .fold(0.0, f64::max);
    assert!(worst < 0.05, "5k vs 50k differ by {worst} mm");
}

#[test]
fn deterministic_bits() {
    let spec = skeleton_tubes()
        .into_iter()
        .find(|s| s.name == "helix_hollow_5k")
        .unwrap();
    let (a, b) = (run(&spec), run(&spec));
    assert_eq!(a.raw.points, b.raw.points);
    assert_eq!(a.refined.points, b.refined.points);
}

#[test]
fn progress_is_reported() {
    let spec = straight("p", 60.0, None, 3000);
    let mut stages = Vec::new();
    extract(&spec.part(), &SkeletonOptions::default(), &mut |s, f| {
        assert!((0.0..=1.0).contains(&f));
        stages.push(s.to_string());
    })
    .unwrap();
    for want in ["skeleton: remesh", "skeleton: contract", "skeleton: refine"] {
        assert!(stages.iter().any(|s| s == want), "no progress for {want}");
    }
}
