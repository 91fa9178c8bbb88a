//! Issue 4: a pipe in any orientation gives the same toolpath as the upright one, once placed.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pipeslice::mesh::{BaseEnd, Part, PrepareOptions};
use pipeslice::profile::Profile;
use pipeslice::stl::Triangle;
use pipeslice::SliceOptions;
use pipeslice_testkit::paper_fixtures;
use proptest::prelude::*;

mod common;

/// Every axial tip and every path's contour parameter t_j (rad), in print order.
fn toolpath(part: Part) -> (Vec<Point3<f64>>, Vec<f64>) {
    let profile = Profile::embedded_default();
    let r =
        pipeslice::slice_part(part, &profile, &SliceOptions::default(), &mut |_, _| {}).unwrap();
    let paths = || r.toolpath.axial.iter().flat_map(|l| l.paths.iter());
    (
        paths()
            .flat_map(|p| p.points.iter().map(|q| q.tip))
            .collect(),
        paths().map(|p| p.t_rad).collect(),
    )
}

/// The file-frame point the part frame's origin (the base centre) came from.
fn base_in_file(p: &Part) -> Point3<f64> {
    p.to_part.inverse() * Point3::origin()
}

const NAMES: [&str; 4] = ["s_bend", "space_curve", "arc_ellipse", "straight"];

proptest! {
    #![proptest_config(common::seeded_proptest(12))]
    #[test]
    fn rotated_pipes_give_the_upright_toolpath(
        which in 0usize..4,
        ax in -1.0..1.0f64, ay in -1.0..1.0f64, az in -1.0..1.0f64, angle in 0.1..3.1f64,
        tx in -50.0..50.0f64, ty in -50.0..50.0f64, tz in -50.0..50.0f64,
    ) {
        prop_assume!(Vector3::new(ax, ay, az).norm() > 0.1);
        let spec = paper_fixtures()
            .into_iter()
            .find(|f| f.name == NAMES[which])
            .unwrap()
            .with_triangle_count(8000);
        let upright: Vec<Triangle> =
            spec.triangles().into_iter().map(|v| Triangle { vertices: v }).collect();
        let iso = Isometry3::from_parts(
            Translation3::new(tx, ty, tz),
            UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(Vector3::new(ax, ay, az)),
                angle,
            ),
        );
        // through a binary STL file, as a user's export would come: f32 coordinates
        let soup: Vec<[Point3<f64>; 3]> =
            upright.iter().map(|t| t.vertices.map(|p| iso * p)).collect();
        let mut bytes = Vec::new();
        pipeslice::stl::write_binary_stl(&mut bytes, "solid moved", &soup).unwrap();
        let moved = pipeslice::stl::read_stl(&bytes[..]).unwrap().triangles;
        let a = pipeslice::mesh::prepare(&upright, &PrepareOptions::default()).unwrap();
        // the automatic base is the end lowest in the file's Z, which a rotation may change:
        // take the same physical end as base
        let mut b = pipeslice::mesh::prepare(&moved, &PrepareOptions::default()).unwrap();
        if (base_in_file(&b) - iso * base_in_file(&a)).norm() > 1e-3 {
            let other = PrepareOptions { base: BaseEnd::Other, scale: None };
            b = pipeslice::mesh::prepare(&moved, &other).unwrap();
        }
        prop_assert!((base_in_file(&b) - iso * base_in_file(&a)).norm() < 1e-3);
        let (ta, ca) = toolpath(a);
        let (tb, cb) = toolpath(b);
        prop_assert_eq!(ta.len(), tb.len());
        prop_assert_eq!(ca.len(), cb.len());
        let worst = ta.iter().zip(&tb).map(|(p, q)| (p - q).norm()).fold(0.0f64, f64::max);
        let worst_c = ca.iter().zip(&cb).map(|(p, q)| (p - q).abs()).fold(0.0f64, f64::max);
        // issue 4: within 1e-3 mm once placed (measured ≤ 1.1e-5 mm, t_j ≤ 5e-7 rad)
        eprintln!("{}: {:.2e} mm {:.2e} rad", NAMES[which], worst, worst_c);
        prop_assert!(worst < 1e-3, "{}: worst tip difference {} mm", NAMES[which], worst);
        prop_assert!(worst_c < 1e-5, "{}: worst t_j difference {} rad", NAMES[which], worst_c);
    }
}

/// Deterministic pseudo-random numbers in [-1, 1) (no RNG dependency in the test's geometry).
fn noise(i: usize) -> f64 {
    let mut x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03;
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[test]
fn damaged_pipes_give_the_clean_toolpath() {
    // an export with everything at once: inward normals, a missing wall triangle (a small hole),
    // duplicated and degenerate triangles, every corner jittered by up to 1e-6 mm
    for name in ["s_bend", "arc_ellipse"] {
        let spec = paper_fixtures()
            .into_iter()
            .find(|f| f.name == name)
            .unwrap()
            .with_triangle_count(8000);
        let clean: Vec<Triangle> = spec
            .triangles()
            .into_iter()
            .map(|v| Triangle { vertices: v })
            .collect();
        let mut bad: Vec<Triangle> = Vec::new();
        let mut k = 0;
        for (i, t) in clean.iter().enumerate() {
            if i == 1001 {
                continue; // the hole
            }
            let [a, b, c] = t.vertices.map(|p| {
                k += 3;
                p + Vector3::new(noise(k), noise(k + 1), noise(k + 2)) * 1e-6
            });
            bad.push(Triangle {
                vertices: [a, c, b],
            }); // inward
            if i % 97 == 0 {
                bad.push(Triangle {
                    vertices: [a, c, b],
                }); // duplicate
                bad.push(Triangle {
                    vertices: [a, a, b],
                }); // degenerate
            }
        }
        let a = pipeslice::mesh::prepare(&clean, &PrepareOptions::default()).unwrap();
        let b = pipeslice::mesh::prepare(&bad, &PrepareOptions::default()).unwrap();
        let w = b.warnings.join(" | ");
        for what in ["degenerate", "duplicate", "hole", "inward"] {
            assert!(w.contains(what), "{name}: no {what} warning in {w}");
        }
        let (ta, ca) = toolpath(a);
        let (tb, cb) = toolpath(b);
        assert_eq!((ta.len(), ca.len()), (tb.len(), cb.len()), "{name}");
        let worst = ta
            .iter()
            .zip(&tb)
            .map(|(p, q)| (p - q).norm())
            .fold(0.0f64, f64::max);
        eprintln!("{name}: damaged vs clean {worst:.2e} mm");
        assert!(worst < 1e-3, "{name}: worst tip difference {worst} mm");
    }
}
