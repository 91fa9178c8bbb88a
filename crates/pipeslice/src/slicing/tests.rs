use super::*;
use approx::assert_relative_eq;
use proptest::prelude::*;

proptest! {
    #![proptest_config(crate::proptest_config(256))]
    #[test]
    fn paper_rotation_takes_z_onto_the_tangent(x in -1.0..1.0f64, y in -1.0..1.0f64, z in 0.05..1.0f64) {
        let d = Vector3::new(x, y, z);
        let (th, de) = theta_delta(&d);
        let r = paper_rotation(th, de);
        prop_assert!((r * Vector3::z() - d.normalize()).norm() < 1e-12);
        let m = r.matrix();
        prop_assert!((m * m.transpose() - nalgebra::Matrix3::identity()).norm() < 1e-12);
        prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
    }
}

/// A pipe of outer radius 10, bore 8, along a vertical leg of `leg` mm, an arc of `deg`
/// degrees and radius `radius` in the XZ plane and a straight leg of `leg` mm.
fn elbow_model(radius: f64, leg: f64, deg: f64) -> PipeModel {
    let arc = deg.to_radians();
    use crate::curve::{fit_contour, fit_skeleton, EndConstraints};
    let mut pts = Vec::new();
    let n_leg = (leg / 0.5).ceil() as usize;
    for i in 0..n_leg {
        pts.push(Point3::new(0.0, 0.0, leg * i as f64 / n_leg as f64));
    }
    let n_arc = (radius * arc / 0.5).ceil() as usize;
    for i in 0..=n_arc {
        let a = arc * i as f64 / n_arc as f64;
        pts.push(Point3::new(
            radius * (1.0 - a.cos()),
            0.0,
            leg + radius * a.sin(),
        ));
    }
    let (top, dir) = (pts[pts.len() - 1], Vector3::new(arc.sin(), 0.0, arc.cos()));
    for i in 1..=n_leg {
        pts.push(top + dir * (leg * i as f64 / n_leg as f64));
    }
    let ends = EndConstraints {
        start: pts[0],
        start_dir: Vector3::z_axis(),
        end: pts[pts.len() - 1],
        end_dir: Unit::new_normalize(dir),
    };
    let skeleton = fit_skeleton(&pts, &ends, 0.005).unwrap();
    let circle = |r: f64| -> Vec<Point2<f64>> {
        (0..256)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 256.0;
                Point2::new(r * t.cos(), r * t.sin())
            })
            .collect()
    };
    PipeModel {
        skeleton,
        outer: fit_contour(&circle(10.0)).unwrap(),
        bore: Some(fit_contour(&circle(8.0)).unwrap()),
    }
}

fn params(overhang_deg: f64) -> SliceParams {
    SliceParams {
        layer_height: 0.2,
        path_width: 0.4,
        support_wall: 1.0,
        slice_spacing: 1.0,
        support_layer_height: 0.2,
        standoff: 5.0,
        support_overhang_deg: overhang_deg,
        threads: 1,
    }
}

#[test]
fn tilted_support_layers_follow_the_tangent_within_the_band() {
    let model = elbow_model(40.0, 8.0, 90.0);
    let p = params(45.0);
    let tp = plan(&model, &p).unwrap();
    let hs = p.support_layer_height;
    let planar = tp.support.iter().filter(|l| !l.is_tilted()).count();
    let tilted: Vec<&SupportLayer> = tp.support.iter().filter(|l| l.is_tilted()).collect();
    assert!(
        planar > 20 && tilted.len() > 100,
        "{planar} planar, {}",
        tilted.len()
    );
    // planar first, then tilted: never back
    assert!(tp.support[..planar].iter().all(|l| !l.is_tilted()));
    let total = model.skeleton.length();
    let mut prev = &tp.support[planar - 1];
    for l in &tilted {
        // every point on the layer's plane, its thickness in the band and what it says
        for lp in &l.loops {
            for (q, t) in lp.points.iter().zip(&lp.thickness) {
                assert!((q - l.origin).dot(&l.normal).abs() < 1e-9);
                let want = (q - prev.origin).dot(&prev.normal) / l.normal.dot(&prev.normal);
                assert_relative_eq!(*t, want, epsilon = 1e-9);
                assert!(
                    *t >= SUPPORT_BAND[0] * hs - 1e-9 && *t <= SUPPORT_BAND[1] * hs + 1e-9,
                    "layer {}: thickness {t}",
                    l.index
                );
            }
        }
        // the build direction within support_overhang of the fitted tangent
        let s = l.s.unwrap();
        let (o, t) = skeleton_at(&model.skeleton, total, s);
        assert!((o - l.origin).norm() < 1e-9);
        assert!(l.normal.angle(&t).to_degrees() <= p.support_overhang_deg + 1e-9);
        // s rises, and the normal turns little from layer to layer
        if let Some(ps) = prev.s {
            assert!(s > ps);
        }
        assert!(l.normal.angle(&prev.normal).to_degrees() < 1.0);
        prev = l;
    }
    // the last layer is the top end face
    let last = tilted[tilted.len() - 1];
    assert_relative_eq!(last.s.unwrap(), total, epsilon = 1e-9);
    assert!(last.normal.angle(&Vector3::x()).to_degrees() < 0.1);
    assert!(
        !tp.warnings.iter().any(|w| w.contains("tilted")),
        "{:?}",
        tp.warnings
    );
}

#[test]
fn a_gentle_bend_stays_planar_and_a_tight_bend_is_refused() {
    // 30° of bend: the tangent stays below support_overhang minus the margin: planar layers
    // only, every one support_layer_height thick, up to the top
    let gentle = elbow_model(40.0, 8.0, 30.0);
    let tp = plan(&gentle, &params(45.0)).unwrap();
    assert!(tp.support.len() > 100);
    assert!(tp.support.iter().all(|l| !l.is_tilted()
        && l.normal.into_inner() == Vector3::z()
        && l.loops
            .iter()
            .all(|lp| lp.thickness.iter().all(|t| *t == 0.2))));
    // with 20° allowed it is tilted
    let tp = plan(&gentle, &params(20.0)).unwrap();
    assert!(tp.support.iter().any(|l| l.is_tilted()));
    // a bend of radius 12 on a support tube of radius 9: the tangent turns about 1° per
    // layer, the band lets the layers turn about 0.5°: the lag passes 20°
    let tight = elbow_model(12.0, 8.0, 90.0);
    match plan(&tight, &params(20.0)) {
        Err(SlicingError::SupportTooTight {
            s_to_mm, lag_deg, ..
        }) => {
            assert!(lag_deg > 20.0);
            let arc_end = 8.0 + 12.0 * std::f64::consts::FRAC_PI_2;
            assert!(s_to_mm > 8.0 && s_to_mm < arc_end + 8.0, "{s_to_mm}");
        }
        other => panic!("{:?}", other.map(|t| t.support.len())),
    }
}

#[test]
fn turn_toward_is_limited_and_lands_on_the_target() {
    let z = Vector3::z();
    let t = Vector3::new(1.0, 0.0, 1.0).normalize();
    let n = turn_toward(&z, &t, 0.1);
    assert_relative_eq!(n.angle(&z), 0.1, epsilon = 1e-12);
    assert_relative_eq!(
        n.angle(&t),
        std::f64::consts::FRAC_PI_4 - 0.1,
        epsilon = 1e-12
    );
    assert_eq!(turn_toward(&z, &t, 1.0), t);
}

#[test]
fn delta_keeps_the_quadrant() {
    let (_, d) = theta_delta(&Vector3::new(-1.0, -1.0, 1.0));
    assert_relative_eq!(d, -0.75 * std::f64::consts::PI, epsilon = 1e-12);
    // eq. 13's arctan would give +45°, the opposite direction
}

/// A support section of fine edges (0.1 mm, as a finely tessellated pipe's) is filled with
/// perimeters whose vertices lie on the eroded circles and whose chords stay within
/// [`SUPPORT_DEVIATION_MM`] of them, with moves of at least 0.5 mm (the AVR planner stutters
/// on floods of shorter ones): at 0.005 mm they were the section's own edges.
#[test]
fn support_perimeters_are_simplified_within_their_deviation() {
    let circle = |r: f64, ccw: bool| -> Ring {
        let n = (std::f64::consts::TAU * r / 0.1).round() as usize;
        (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let t = if ccw { t } else { -t };
                [r * t.cos(), r * t.sin()]
            })
            .collect()
    };
    let (outer, bore, bead) = (5.0, 3.0, 0.4);
    let rings = vec![circle(outer, true), circle(bore, false)];
    let loops = support::fill_section(&rings, false, 2, 2, outer - bore, bead);
    // the erosions by ½ and 1½ beads: circles of radius 4.8, 4.4 (outer), 3.2, 3.6 (bore)
    let radii = [4.8, 4.4, 3.2, 3.6];
    assert_eq!(loops.len(), 4, "{} perimeters", loops.len());
    let mut chords = Vec::new();
    for ring in &loops {
        let r0 = ring[0][0].hypot(ring[0][1]);
        let Some(&r) = radii.iter().find(|&&r| (r - r0).abs() < 0.01) else {
            panic!("a perimeter at radius {r0}");
        };
        for (i, p) in ring.iter().enumerate() {
            let q = ring[(i + 1) % ring.len()];
            // vertices on the eroded polygon (inscribed in its circle within 0.001 mm)
            assert!((p[0].hypot(p[1]) - r).abs() < 0.002, "vertex off {r}");
            let mid = [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])];
            let dev = r - mid[0].hypot(mid[1]);
            assert!(
                dev <= SUPPORT_DEVIATION_MM + 0.002,
                "chord {dev} mm inside the circle of {r}"
            );
            chords.push((q[0] - p[0]).hypot(q[1] - p[1]));
        }
    }
    chords.sort_by(f64::total_cmp);
    let median = chords[chords.len() / 2];
    assert!(median >= 0.5, "median move {median:.3} mm");
    assert!(chords[0] > 0.1, "shortest move {:.3} mm", chords[0]);
}
