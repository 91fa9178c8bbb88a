//! Issue 4: real exports with coarse walls. OpenSCAD's defaults ($fa = 12°, $fs = 2 mm) make a
//! cylinder of radius r a polygon of ceil(max(min(30, πr), 5)) sides: a Ø4 bore is a 7-gon
//! whose facet edges (51°) are sharper than a smooth wall's. Such pipes must still be found and
//! sliced.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;

/// OpenSCAD's fragment count for radius `r` with the default $fa, $fs.
fn fragments(r: f64) -> usize {
    (r * TAU / 2.0).clamp(5.0, 30.0).ceil() as usize
}

/// A tube along `centre(s)`, s ∈ [0, 1] (frame u, v, t with u × v = t), outer radius `ro` with
/// OpenSCAD's fragment count, bore `ri` with its own; `rings` rings. Outward triangle soup.
fn openscad_tube(
    centre: &dyn Fn(f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>),
    ro: f64,
    ri: f64,
    rings: usize,
) -> Vec<[Point3<f64>; 3]> {
    let (no, ni) = (fragments(ro), fragments(ri));
    let ring = |i: usize, r: f64, n: usize| -> Vec<Point3<f64>> {
        let (c, u, v) = centre(i as f64 / rings as f64);
        (0..n)
            .map(|j| {
                let a = TAU * j as f64 / n as f64;
                c + (u * a.cos() + v * a.sin()) * r
            })
            .collect()
    };
    let mut out = Vec::new();
    let mut push = |t: [Point3<f64>; 3], outward: Vector3<f64>| {
        let nrm = (t[1] - t[0]).cross(&(t[2] - t[0]));
        out.push(if nrm.dot(&outward) >= 0.0 {
            t
        } else {
            [t[0], t[2], t[1]]
        });
    };
    for i in 0..rings {
        for (r, n, sign) in [(ro, no, 1.0), (ri, ni, -1.0)] {
            let (p0, p1) = (ring(i, r, n), ring(i + 1, r, n));
            let (c0, _, _) = centre(i as f64 / rings as f64);
            for j in 0..n {
                let k = (j + 1) % n;
                let out_dir = (p0[j] - c0) * sign;
                push([p0[j], p0[k], p1[k]], out_dir);
                push([p0[j], p1[k], p1[j]], out_dir);
            }
        }
    }
    // end annuli: zip the two polygons by angle
    for (i, sign) in [(0, -1.0), (rings, 1.0)] {
        let (po, pi) = (ring(i, ro, no), ring(i, ri, ni));
        let t = centre(i as f64 / rings as f64).2 * sign;
        let (mut a, mut b) = (0, 0);
        while a < no || b < ni {
            let next_a = (a + 1) as f64 / no as f64;
            let next_b = (b + 1) as f64 / ni as f64;
            if b >= ni || (a < no && next_a <= next_b) {
                push([po[a % no], po[(a + 1) % no], pi[b % ni]], t);
                a += 1;
            } else {
                push([po[a % no], pi[(b + 1) % ni], pi[b % ni]], t);
                b += 1;
            }
        }
    }
    out
}

#[test]
fn openscad_pipes_with_polygon_bores_slice() {
    assert_eq!(
        (fragments(8.0), fragments(2.0), fragments(3.0)),
        (26, 7, 10)
    );
    let dir = tmpdir("coarse");
    let straight = |s: f64| (Point3::new(0.0, 0.0, 50.0 * s), Vector3::x(), Vector3::y());
    // a 10° bend of radius 200 in XZ, as rotate_extrude makes it
    let bent = |s: f64| {
        let a = s * 10f64.to_radians();
        (
            Point3::new(200.0 * (1.0 - a.cos()), 0.0, 200.0 * a.sin()),
            Vector3::new(a.cos(), 0.0, -a.sin()),
            Vector3::y(),
        )
    };
    for (name, soup) in [
        (
            "scad_straight_bore4",
            openscad_tube(&straight, 8.0, 2.0, 50),
        ),
        (
            "scad_straight_bore6",
            openscad_tube(&straight, 8.0, 3.0, 50),
        ),
        ("scad_bent_bore4", openscad_tube(&bent, 8.0, 2.0, 36)),
    ] {
        let stl = write_stl(&dir, name, &soup);
        let part = pipeslice::mesh::prepare(
            &pipeslice::stl::read_stl(&std::fs::read(&stl).unwrap()[..])
                .unwrap()
                .triangles,
            &Default::default(),
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(part.is_hollow(), "{name}");
        assert!((part.top.centre.coords.norm() - 50.0).abs() < 1.0 || name.contains("bent"));
        let out = dir.join(format!("{name}.gcode"));
        let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
        assert_eq!(code, 0, "{name}: {err}");
        assert!(read(&out).contains("; end of pipeslice G-code"));
    }
}
