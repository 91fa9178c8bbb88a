use super::*;
use crate::stl::Triangle;
use approx::assert_relative_eq;
use proptest::prelude::*;
use std::f64::consts::PI;

fn tri(a: Point3<f64>, b: Point3<f64>, c: Point3<f64>) -> Triangle {
    Triangle {
        vertices: [a, b, c],
    }
}

/// A tube swept along `centre(s)`, s ∈ [0, 1], with frame (u, v, t), u × v = t; outer radius
/// `ro`, bore `ri` (0 = solid bar), `nseg` around, `nsl` along. Outward triangle soup.
fn sweep(
    frame: &dyn Fn(f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>),
    ro: f64,
    ri: f64,
    nseg: usize,
    nsl: usize,
) -> Vec<Triangle> {
    let ring = |i: usize, r: f64| -> Vec<Point3<f64>> {
        let (c, u, v) = frame(i as f64 / nsl as f64);
        (0..nseg)
            .map(|j| {
                let phi = 2.0 * PI * j as f64 / nseg as f64;
                c + r * (phi.cos() * u + phi.sin() * v)
            })
            .collect()
    };
    let mut out = Vec::new();
    for i in 0..nsl {
        let (p0, p1) = (ring(i, ro), ring(i + 1, ro));
        for j in 0..nseg {
            let k = (j + 1) % nseg;
            out.push(tri(p0[j], p0[k], p1[k]));
            out.push(tri(p0[j], p1[k], p1[j]));
            if ri > 0.0 {
                let (q0, q1) = (ring(i, ri), ring(i + 1, ri));
                out.push(tri(q0[j], q1[k], q0[k]));
                out.push(tri(q0[j], q1[j], q1[k]));
            }
        }
    }
    for (i, top) in [(0, false), (nsl, true)] {
        let p = ring(i, ro);
        let c = frame(i as f64 / nsl as f64).0;
        for j in 0..nseg {
            let k = (j + 1) % nseg;
            let mut t = if ri > 0.0 {
                let q = ring(i, ri);
                vec![[p[j], p[k], q[j]], [q[j], p[k], q[k]]]
            } else {
                vec![[c, p[j], p[k]]]
            };
            for t in &mut t {
                if !top {
                    t.swap(1, 2);
                }
                out.push(tri(t[0], t[1], t[2]));
            }
        }
    }
    out
}

/// Straight tube along +Z from z = 0 to `len`.
fn straight(len: f64, ro: f64, ri: f64) -> Vec<Triangle> {
    let f = move |s: f64| (Point3::new(0.0, 0.0, s * len), Vector3::x(), Vector3::y());
    sweep(&f, ro, ri, 24, 4)
}

/// Tube bent by `angle_rad` with bend radius `rb` in the XZ plane, starting at the origin
/// going +Z and turning towards +X.
fn bent(rb: f64, angle_rad: f64, ro: f64, ri: f64) -> Vec<Triangle> {
    let f = move |s: f64| {
        let a = s * angle_rad;
        (
            Point3::new(rb * (1.0 - a.cos()), 0.0, rb * a.sin()),
            Vector3::new(a.cos(), 0.0, -a.sin()),
            Vector3::y(),
        )
    };
    sweep(&f, ro, ri, 24, 12)
}

fn cube(o: Vector3<f64>, s: f64) -> Vec<Triangle> {
    let m = super::Mesh::cuboid(o, Vector3::repeat(s));
    m.faces
        .iter()
        .map(|f| tri(m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]))
        .collect()
}

fn moved(t: &[Triangle], iso: &Isometry3<f64>) -> Vec<Triangle> {
    t.iter()
        .map(|t| Triangle {
            vertices: t.vertices.map(|p| iso * p),
        })
        .collect()
}

fn ok(t: &[Triangle]) -> Part {
    prepare(t, &PrepareOptions::default()).unwrap()
}

/// Exact area of the 24-gon annulus.
fn annulus(ro: f64, ri: f64) -> f64 {
    let n = 24.0;
    0.5 * n * (2.0 * PI / n).sin() * (ro * ro - ri * ri)
}

#[test]
fn straight_tube_end_faces_and_frame() {
    let t = straight(40.0, 10.0, 8.0);
    let iso = Isometry3::new(Vector3::new(5.0, -3.0, 7.0), Vector3::new(0.3, -1.1, 0.4));
    let p = ok(&moved(&t, &iso));
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    assert!(p.is_hollow());
    assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
    assert_eq!(p.mesh.faces.len(), t.len());
    assert_relative_eq!(p.bottom.centre, Point3::origin(), epsilon = 1e-9);
    assert_relative_eq!(p.bottom.normal.into_inner(), -Vector3::z(), epsilon = 1e-9);
    assert_relative_eq!(p.top.centre, Point3::new(0.0, 0.0, 40.0), epsilon = 1e-9);
    assert_relative_eq!(p.top.normal.into_inner(), Vector3::z(), epsilon = 1e-9);
    for e in [&p.bottom, &p.top] {
        assert_relative_eq!(e.area, annulus(10.0, 8.0), epsilon = 1e-9);
        assert_eq!(e.outer.len(), 24);
        assert_eq!(e.holes.len(), 1);
        assert_eq!(e.holes[0].len(), 24);
        let lp = |l: &Vec<Point3<f64>>| SectionLoop {
            points: l.clone(),
            closed: true,
        };
        // outer counter-clockwise, bore clockwise, seen from outside
        assert_relative_eq!(
            lp(&e.outer).signed_area(&e.normal),
            annulus(10.0, 0.0),
            epsilon = 1e-9
        );
        assert_relative_eq!(
            lp(&e.holes[0]).signed_area(&e.normal),
            -annulus(8.0, 0.0),
            epsilon = 1e-9
        );
    }
    let (lo, hi) = p.bbox();
    assert_relative_eq!(lo.z, 0.0, epsilon = 1e-9);
    assert_relative_eq!(hi.z, 40.0, epsilon = 1e-9);
    let [b, tp] = p.end_face_faces();
    assert_eq!((b.len(), tp.len()), (48, 48));
    for &f in b {
        for &v in &p.mesh.faces[f] {
            assert!(p.mesh.vertices[v].z.abs() < 1e-9);
        }
    }
    // to_part maps the file's vertices onto the part's
    let back = p.to_part * (iso * t[0].vertices[0]);
    assert!(p.mesh.vertices.iter().any(|v| (v - back).norm() < 1e-9));
    // solid bar: not hollow
    let bar = ok(&straight(30.0, 5.0, 0.0));
    assert!(!bar.is_hollow());
    assert_relative_eq!(bar.bottom.area, annulus(5.0, 0.0), epsilon = 1e-9);
}

#[test]
fn base_choice_and_scale() {
    // flipped upside down: the lowest end in file Z is the former top
    let t = moved(
        &straight(40.0, 10.0, 8.0),
        &Isometry3::new(Vector3::zeros(), Vector3::new(PI, 0.0, 0.0)),
    );
    let p = ok(&t);
    let inv = p.to_part.inverse();
    assert_relative_eq!((inv * p.bottom.centre).z, -40.0, epsilon = 1e-9);
    let opts = PrepareOptions {
        base: BaseEnd::Other,
        scale: Some(2.0),
    };
    let q = prepare(&t, &opts).unwrap();
    assert_relative_eq!(
        (q.to_part.inverse() * q.bottom.centre).z,
        0.0,
        epsilon = 1e-9
    );
    assert_relative_eq!(q.top.centre.z, 80.0, epsilon = 1e-9);
    assert_relative_eq!(q.bottom.area, 4.0 * annulus(10.0, 8.0), epsilon = 1e-8);
    for s in [0.0, -1.0, f64::NAN] {
        let o = PrepareOptions {
            scale: Some(s),
            ..Default::default()
        };
        assert!(matches!(prepare(&t, &o), Err(MeshError::BadScale(_))));
    }
    assert!(matches!(
        prepare(&[], &PrepareOptions::default()),
        Err(MeshError::Empty)
    ));
}

#[test]
fn bent_tube_is_placed_canonically() {
    let t = bent(30.0, PI / 2.0, 6.0, 4.0);
    let p = ok(&t);
    // top end centre at (30, 0, 30) from the base centre, normal +X; in the part frame it
    // lies in the +X half of the XZ plane
    assert_relative_eq!(p.top.centre, Point3::new(30.0, 0.0, 30.0), epsilon = 1e-9);
    assert_relative_eq!(p.top.normal.into_inner(), Vector3::x(), epsilon = 1e-9);
    // the same from a rotated and translated copy, base chosen the other way round
    let iso = Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(2.0, 0.5, -0.7));
    let q = prepare(
        &moved(&t, &iso),
        &PrepareOptions {
            base: if (iso * Point3::new(30.0, 0.0, 30.0)).z < 3.0 {
                BaseEnd::Other
            } else {
                BaseEnd::Lowest
            },
            scale: None,
        },
    )
    .unwrap();
    assert_relative_eq!(q.top.centre, Point3::new(30.0, 0.0, 30.0), epsilon = 1e-9);
}

proptest! {
    #![proptest_config(crate::proptest_config(24))]
    #[test]
    fn straight_polygon_tube_placement_ignores_file_orientation(
        ax in -PI..PI, ay in -PI..PI, az in -PI..PI, sides in 13usize..40,
    ) {
        // a straight tube of regular `sides`-gons (13 or more, so the wall is smooth across
        // its facet edges and the ends are found): no top-centre offset and no principal
        // axis, so the turn about Z comes from the outline's harmonic; the placed vertex set
        // must not depend on the file's orientation
        let f = move |s: f64| (Point3::new(0.0, 0.0, s * 30.0), Vector3::x(), Vector3::y());
        let t = sweep(&f, 9.0, 6.0, sides, 3);
        let reference = ok(&t);
        let iso = Isometry3::new(Vector3::new(3.0, -7.0, 11.0), Vector3::new(ax, ay, az));
        let tm = moved(&t, &iso);
        let base = if (iso * Point3::origin()).z <= (iso * Point3::new(0.0, 0.0, 30.0)).z {
            BaseEnd::Lowest
        } else {
            BaseEnd::Other
        };
        let p = prepare(&tm, &PrepareOptions { base, scale: None }).unwrap();
        let key = |v: &Point3<f64>| [v.x, v.y, v.z].map(|c| (c * 1e5).round() as i64);
        let mut a: Vec<_> = p.mesh.vertices.iter().map(key).collect();
        let mut b: Vec<_> = reference.mesh.vertices.iter().map(key).collect();
        a.sort();
        b.sort();
        for (x, y) in a.iter().zip(&b) {
            for k in 0..3 {
                prop_assert!((x[k] - y[k]).abs() <= 1, "{:?} vs {:?}", x, y);
            }
        }
    }

    #[test]
    fn placement_ignores_file_orientation(
        ax in -PI..PI, ay in -PI..PI, az in -PI..PI,
        tx in -100.0..100.0f64, ty in -100.0..100.0f64, tz in -100.0..100.0f64,
    ) {
        let t = bent(25.0, 1.2, 5.0, 3.5);
        let reference = ok(&t);
        let iso = Isometry3::new(Vector3::new(tx, ty, tz), Vector3::new(ax, ay, az));
        let tm = moved(&t, &iso);
        // pick the same physical end as base
        let base_z = (iso * Point3::origin()).z;
        let top_z = (iso * Point3::new(25.0 * (1.0 - 1.2f64.cos()), 0.0, 25.0 * 1.2f64.sin())).z;
        let base = if base_z <= top_z { BaseEnd::Lowest } else { BaseEnd::Other };
        let p = prepare(&tm, &PrepareOptions { base, scale: None }).unwrap();
        prop_assert_eq!(p.mesh.vertices.len(), reference.mesh.vertices.len());
        let mut a: Vec<_> = p.mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
        let mut b: Vec<_> = reference.mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
        // same vertex order (file order is kept) ...
        for (x, y) in a.iter().zip(&b) {
            for k in 0..3 {
                prop_assert!((x[k] - y[k]).abs() < 1e-6, "{:?} vs {:?} top {} vs {}", x, y, p.top.centre, reference.top.centre);
            }
        }
        // ... and the same sets after sorting
        let key = |p: &[f64; 3]| p.map(|c| (c * 1e6).round() as i64);
        a.sort_by_key(key);
        b.sort_by_key(key);
        for (x, y) in a.iter().zip(&b) {
            for k in 0..3 {
                prop_assert!((x[k] - y[k]).abs() < 1e-6);
            }
        }
    }
}

#[test]
fn weld_with_jitter() {
    let t = straight(40.0, 10.0, 8.0);
    // jitter every corner by up to ~2e-8 mm (the diagonal is ~49 mm: tolerance 4.9e-5)
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4e-8
    };
    let j: Vec<Triangle> = t
        .iter()
        .map(|t| Triangle {
            vertices: t.vertices.map(|p| p + Vector3::new(rnd(), rnd(), rnd())),
        })
        .collect();
    let p = ok(&j);
    assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    assert_relative_eq!(p.top.centre.z, 40.0, epsilon = 1e-6);
}

#[test]
fn degenerate_triangles_dropped_and_t_junction_split() {
    let mut t = straight(40.0, 10.0, 8.0);
    let n = t.len();
    // a needle (two equal corners)
    let a = t[0].vertices[0];
    t.push(tri(a, a, t[0].vertices[1]));
    // replace face 0 (a, b, c) by two halves at the midpoint m of a-b plus the collapsed
    // triangle (a, b, m): the neighbour across a-b must be split at m
    let [a, b, c] = t[0].vertices;
    let m = nalgebra::center(&a, &b);
    t[0] = tri(a, m, c);
    t.push(tri(m, b, c));
    t.push(tri(a, b, m));
    let p = ok(&t);
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].contains("dropped 2 degenerate"));
    assert!(p.warnings[0].contains("1 neighbouring face(s) split"));
    assert_eq!(p.mesh.faces.len(), n + 2);
    assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5 + 1);
    assert_relative_eq!(
        p.mesh.signed_volume(),
        annulus(10.0, 8.0) * 40.0,
        epsilon = 1e-6
    );
}

#[test]
fn duplicates_removed() {
    let mut t = straight(40.0, 10.0, 8.0);
    t.push(t[5]);
    t.push(t[7]);
    let p = ok(&t);
    assert_eq!(p.warnings, vec!["removed 2 duplicate face(s)".to_string()]);
    assert_eq!(p.mesh.faces.len(), t.len() - 2);
}

#[test]
fn flipped_faces_repaired() {
    let t = straight(40.0, 10.0, 8.0);
    let reference = ok(&t);
    let mut f = t.clone();
    for i in [3, 10, 50, 51, 200] {
        f[i].vertices.swap(1, 2);
    }
    let p = ok(&f);
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].starts_with("5 face(s) had a winding"));
    assert_eq!(p.mesh.faces.len(), reference.mesh.faces.len());
    for (f, g) in p.mesh.faces.iter().zip(&reference.mesh.faces) {
        let pf = f.map(|v| p.mesh.vertices[v]);
        let pg = g.map(|v| reference.mesh.vertices[v]);
        assert!((0..3).any(|r| (0..3).all(|k| pf[(k + r) % 3] == pg[k])));
    }
    assert_relative_eq!(
        p.mesh.signed_volume(),
        reference.mesh.signed_volume(),
        epsilon = 1e-9
    );
}

#[test]
fn inward_normals_flipped() {
    let t = straight(40.0, 10.0, 8.0);
    let reference = ok(&t);
    let inv: Vec<Triangle> = t
        .iter()
        .map(|t| tri(t.vertices[0], t.vertices[2], t.vertices[1]))
        .collect();
    let p = ok(&inv);
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].contains("inwards"));
    assert!(p.mesh.signed_volume() > 0.0);
    assert_relative_eq!(
        p.mesh.signed_volume(),
        reference.mesh.signed_volume(),
        epsilon = 1e-9
    );
    assert_relative_eq!(p.top.centre, reference.top.centre, epsilon = 1e-9);
}

#[test]
fn small_hole_closed_large_hole_refused() {
    let t = straight(40.0, 10.0, 8.0);
    let reference = ok(&t);
    // one wall triangle missing: a 3-edge hole, closed by one triangle
    let mut h = t.clone();
    h.remove(1);
    let p = ok(&h);
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].starts_with("closed 1 small hole"));
    assert_eq!(p.mesh.faces.len(), t.len());
    assert_relative_eq!(
        p.mesh.signed_volume(),
        reference.mesh.signed_volume(),
        epsilon = 1e-9
    );
    // one wall quad missing (two triangles, 4 edges, perimeter 25 mm on a 49 mm model):
    // flat, so the fan restores the wall exactly
    let quad = |j: usize| 4 * (24 + j); // outer quad (slice 1, segment j): 2 triangles
    let h: Vec<Triangle> = (0..t.len())
        .filter(|&f| f != quad(3) && f != quad(3) + 1)
        .map(|f| t[f])
        .collect();
    let p = ok(&h);
    assert!(
        p.warnings[0].starts_with("closed 1 small hole"),
        "{:?}",
        p.warnings
    );
    assert_relative_eq!(
        p.mesh.signed_volume(),
        reference.mesh.signed_volume(),
        epsilon = 1e-9
    );
    // two neighbouring quads missing: 6 edges, bent by 15° across the facet edge between
    // them, so a fan would not restore the wall: refused, although it has only 6 edges
    let h: Vec<Triangle> = (0..t.len())
        .filter(|&f| ![quad(3), quad(3) + 1, quad(4), quad(4) + 1].contains(&f))
        .map(|f| t[f])
        .collect();
    match prepare(&h, &PrepareOptions::default()) {
        Err(MeshError::LargeHoles {
            count: 1, edges: 6, ..
        }) => {}
        other => panic!("{other:?}"),
    }
    // a whole end cap missing: a hole with perimeter of 2 × 24 edges
    let cap_start = t.len() - 48;
    let open: Vec<Triangle> = t[..cap_start].to_vec();
    match prepare(&open, &PrepareOptions::default()) {
        Err(e @ MeshError::LargeHoles { count: 2, .. }) => {
            // the two loops of the open end (outer and bore), at z = 40
            let MeshError::LargeHoles { at, perimeter, .. } = &e else {
                unreachable!()
            };
            assert_relative_eq!(at.z, 40.0, epsilon = 1e-9);
            assert_relative_eq!(
                *perimeter,
                24.0 * 2.0 * 10.0 * (PI / 24.0).sin(),
                epsilon = 1e-9
            );
            assert!(e.to_string().contains("close it in your CAD tool"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_manifold_refused() {
    let mut t = straight(40.0, 10.0, 8.0);
    let [a, b, _] = t[0].vertices;
    t.push(tri(a, b, Point3::new(30.0, 30.0, 30.0)));
    match prepare(&t, &PrepareOptions::default()) {
        Err(MeshError::NonManifold {
            edges: 1,
            faces: 3,
            at,
        }) => {
            assert_relative_eq!(at, nalgebra::center(&a, &b), epsilon = 1e-12);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn debris_dropped_two_bodies_refused_overlap_refused() {
    let t = straight(40.0, 10.0, 8.0);
    let mut d = t.clone();
    d.extend(cube(Vector3::new(50.0, 0.0, 0.0), 1.0));
    let p = ok(&d);
    assert_eq!(p.warnings.len(), 1, "{:?}", p.warnings);
    assert!(p.warnings[0].starts_with("dropped 1 small separate body (12 triangles"));
    assert_eq!(p.mesh.faces.len(), t.len());
    assert_eq!(p.mesh.vertices.len(), 2 * 24 * 5);
    // a second tube beside the first
    let mut two = t.clone();
    two.extend(moved(&t, &Isometry3::translation(30.0, 0.0, 0.0)));
    match prepare(&two, &PrepareOptions::default()) {
        Err(e @ MeshError::MultipleBodies { .. }) => {
            let MeshError::MultipleBodies { bodies } = &e else {
                unreachable!()
            };
            assert_eq!(bodies.len(), 2);
            assert_eq!(bodies[0].triangles, t.len());
            let xs = [bodies[0].max.x, bodies[1].max.x];
            assert!(xs.iter().any(|x| (x - 40.0).abs() < 1e-9), "{xs:?}");
            assert!(e.to_string().contains("2 separate bodies"));
        }
        other => panic!("{other:?}"),
    }
    // a second tube crossing the first: never merged
    let mut over = t.clone();
    over.extend(moved(&t, &Isometry3::translation(5.0, 0.0, 10.0)));
    assert!(matches!(
        prepare(&over, &PrepareOptions::default()),
        Err(MeshError::OverlappingBodies { count: 2, .. })
    ));
}

#[test]
fn not_pipes_refused() {
    let e = prepare(&cube(Vector3::zeros(), 10.0), &PrepareOptions::default()).unwrap_err();
    assert!(matches!(e, MeshError::NoEndFaces { .. }));
    assert!(e
        .to_string()
        .starts_with("no two planar end faces found: 6 planar region(s)"));
    // a closed ring (torus): no planar region at all
    let ring = |s: f64| {
        let a = 2.0 * PI * s;
        (
            Point3::new(20.0 * a.cos(), 20.0 * a.sin(), 0.0),
            Vector3::new(a.cos(), a.sin(), 0.0),
            Vector3::z(),
        )
    };
    let t = sweep(&ring, 5.0, 0.0, 24, 36);
    // drop the end caps and the closing ring (the sweep's last ring coincides with the first)
    let walls: Vec<Triangle> = t[..t.len() - 48].to_vec();
    let e = prepare(&walls, &PrepareOptions::default()).unwrap_err();
    assert!(e.to_string().contains("none is planar"), "{e}");
    // a flat blade: planar ends but a slender section
    let blade = |s: f64| {
        (
            Point3::new(0.0, 0.0, 40.0 * s),
            Vector3::x(),
            0.15 * Vector3::y(),
        )
    };
    let e = prepare(&sweep(&blade, 10.0, 0.0, 96, 4), &PrepareOptions::default()).unwrap_err();
    assert!(e.to_string().contains("slender"), "{e}");
    // all degenerate
    let p = Point3::new(1.0, 1.0, 1.0);
    assert!(matches!(
        prepare(&[tri(p, p, p)], &PrepareOptions::default()),
        Err(MeshError::AllDegenerate { count: 1 })
    ));
    assert!(matches!(
        prepare(
            &[tri(Point3::origin(), p, Point3::new(2.0, 2.0, 2.0))],
            &PrepareOptions::default()
        ),
        Err(MeshError::AllDegenerate { count: 1 })
    ));
}

/// Through a binary STL file (f32 rounding) at an awkward orientation and back.
#[test]
fn bent_tube_survives_f32_round_trip() {
    let t = bent(30.0, 1.3, 6.0, 4.5);
    let iso = Isometry3::new(
        Vector3::new(120.0, -40.0, 7.5),
        Vector3::new(0.7, 1.9, -0.4),
    );
    let soup: Vec<[Point3<f64>; 3]> = moved(&t, &iso).iter().map(|t| t.vertices).collect();
    let mut bytes = Vec::new();
    crate::stl::write_binary_stl(&mut bytes, "solid bent", &soup).unwrap();
    let d = crate::stl::read_stl(&bytes[..]).unwrap();
    assert_eq!(d.format, crate::stl::StlFormat::Binary);
    let base_low = iso.translation.vector.z
        <= (iso * Point3::new(30.0 * (1.0 - 1.3f64.cos()), 0.0, 30.0 * 1.3f64.sin())).z;
    let opts = PrepareOptions {
        base: if base_low {
            BaseEnd::Lowest
        } else {
            BaseEnd::Other
        },
        scale: None,
    };
    let p = prepare(&d.triangles, &opts).unwrap();
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let reference = ok(&t);
    assert_relative_eq!(p.top.centre, reference.top.centre, epsilon = 1e-4);
    assert_relative_eq!(
        p.top.normal.into_inner(),
        reference.top.normal.into_inner(),
        epsilon = 1e-5
    );
    assert_eq!(p.mesh.vertices.len(), reference.mesh.vertices.len());
    for (a, b) in p.mesh.vertices.iter().zip(&reference.mesh.vertices) {
        assert!((a - b).norm() < 1e-4, "{a} vs {b}");
    }
}

/// The weld as it was first written (a direct walk over the `tol` grid, 27 look-ups per new
/// point): the reference [`weld::weld_on`] must match bit for bit.
fn weld_direct(pts: &[Point3<f64>], tol: f64) -> (Vec<Point3<f64>>, Vec<usize>) {
    // HashMaps used for lookups only: their iteration order never reaches the output.
    // sized for a closed mesh (about one vertex per six corners), so they never rehash there
    let unique = pts.len() / 6 + 16;
    let mut exact: FxHashMap<[u64; 3], usize> =
        FxHashMap::with_capacity_and_hasher(unique, Default::default());
    // per cell the last representative put there; `next` chains each to the one before it in
    // its cell (no list allocated per cell: with cells of the weld tolerance most hold one)
    let mut grid: FxHashMap<[i64; 3], usize> =
        FxHashMap::with_capacity_and_hasher(unique, Default::default());
    let mut next: Vec<usize> = Vec::with_capacity(unique);
    let mut reps: Vec<Point3<f64>> = Vec::with_capacity(unique);
    let mut idx = Vec::with_capacity(pts.len());
    let cell = |p: &Point3<f64>| {
        [
            (p.x / tol).floor() as i64,
            (p.y / tol).floor() as i64,
            (p.z / tol).floor() as i64,
        ]
    };
    for p in pts {
        let bits = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        if let Some(&r) = exact.get(&bits) {
            idx.push(r);
            continue;
        }
        let k = cell(p);
        let mut best: Option<usize> = None;
        for kk in pipeslice_geom::grid::cells_around(k) {
            let mut at = grid.get(&kk).copied().unwrap_or(usize::MAX);
            while at != usize::MAX {
                if (reps[at] - p).norm() <= tol && best.is_none_or(|b| at < b) {
                    best = Some(at);
                }
                at = next[at];
            }
        }
        let r = match best {
            Some(r) => r,
            None => {
                let r = reps.len();
                reps.push(*p);
                next.push(grid.insert(k, r).unwrap_or(usize::MAX));
                r
            }
        };
        exact.insert(bits, r);
        idx.push(r);
    }
    (reps, idx)
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(7), cases: 48, ..ProptestConfig::default() })]
    /// The phased, parallel weld gives the direct walk's representatives and indices, for
    /// clusters of points closer than, about and farther than the tolerance (chains where the
    /// earliest representative matters), exact repeats, and any thread count.
    #[test]
    fn weld_matches_the_direct_walk(
        seed in 0u64..1_000_000, n in 1usize..4000, spread in 0.1f64..40.0, tol in 1e-4f64..1e-2,
        offset in -1e4f64..1e4,
    ) {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts: Vec<Point3<f64>> = Vec::with_capacity(n);
        for _ in 0..n {
            let r = rnd();
            if r < 0.3 && !pts.is_empty() {
                // an exact repeat
                let k = (rnd() * pts.len() as f64) as usize % pts.len();
                pts.push(pts[k]);
            } else if r < 0.7 && !pts.is_empty() {
                // a point near an earlier one, within a few tolerances
                let k = (rnd() * pts.len() as f64) as usize % pts.len();
                let d = Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * (3.0 * tol);
                pts.push(pts[k] + d);
            } else {
                let c = Vector3::new(rnd(), rnd(), rnd()) * (spread * tol * 10.0);
                pts.push(Point3::new(offset, -offset, 0.5 * offset) + c);
            }
        }
        let want = weld_direct(&pts, tol);
        for threads in [1, 2, 3] {
            // below the parallel threshold weld_on runs on one thread: call the phases
            // through a copy large enough to go parallel too
            prop_assert_eq!(&weld::weld_on(&pts, tol, threads), &want);
        }
        let big: Vec<Point3<f64>> = pts.iter().cycle().take(40_000.max(n)).copied().collect();
        let want_big = weld_direct(&big, tol);
        prop_assert_eq!(&weld::weld_on(&big, tol, 2), &want_big);
    }
}

/// The adjacency through the vertex stars is the sorted one wherever it answers: on a closed
/// tube, a tube with a missing face (open edges), and it declines a fin on an edge (three faces)
/// and a face with a repeated corner, which the sorted path then reports.
#[test]
fn adjacency_by_stars_matches_the_sorted_one() {
    let mesh = ok(&bent(30.0, 1.2, 10.0, 8.0)).mesh;
    let sorted = adjacency_sorted(&mesh).expect("manifold");
    assert_eq!(adjacency_by_stars(&mesh), Some(sorted));
    let mut open = mesh.clone();
    open.faces.remove(17);
    let sorted = adjacency_sorted(&open).expect("manifold");
    assert!(sorted.iter().flatten().any(Option::is_none));
    assert_eq!(adjacency_by_stars(&open), Some(sorted));
    let mut fin = mesh.clone();
    let [a, b, _] = fin.faces[0];
    fin.vertices.push(Point3::new(100.0, 0.0, 0.0));
    fin.faces.push([a, b, fin.vertices.len() - 1]);
    assert_eq!(adjacency_by_stars(&fin), None);
    assert!(matches!(
        adjacency_sorted(&fin),
        Err(MeshError::NonManifold { .. })
    ));
    let mut bad = mesh;
    bad.faces[3][1] = bad.faces[3][0];
    assert_eq!(adjacency_by_stars(&bad), None);
}
