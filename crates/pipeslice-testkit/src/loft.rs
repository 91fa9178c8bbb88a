//! Lofted tubes as a CAD exporter writes them: rings of any shape lofted face by face (each
//! triangle tagged with its B-rep face), circle and rounded-square rings, collared tubes, and
//! damaged exports: cracked faces (each face meshed apart) and split walls.

use crate::tee::quad;
use nalgebra::{Point3, Vector3};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Which face of a [`loft_triangles`] pipe a triangle belongs to (a CAD model's B-rep faces).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoftFace {
    /// The outer wall (with any shoulders between rings).
    Outer,
    /// The bore's wall.
    Bore,
    /// The end face at the first rings.
    Bottom,
    /// The end face at the last rings.
    Top,
    /// A second face of the outer wall (see [`split_wall_tube_triangles`]).
    OuterB,
}

/// A closed, outward pipe lofted through rings: `outer[i]` and `bore[i]` are closed loops
/// (counter-clockwise seen from +Z, all of the same vertex count), consecutive outer rings are
/// joined by quad strips (two rings at the same height with different sizes give a planar
/// shoulder: a collar or a flange), and the first and last outer/bore rings are joined by
/// planar end annuli. Each triangle comes with the face it belongs to.
pub fn loft_triangles(
    outer: &[Vec<Point3<f64>>],
    bore: &[Vec<Point3<f64>>],
) -> Vec<(LoftFace, [Point3<f64>; 3])> {
    let mut out = Vec::new();
    let (Some(n), Some(nb)) = (outer.first().map(Vec::len), bore.first().map(Vec::len)) else {
        return out;
    };
    let strip = |rings: &[Vec<Point3<f64>>], inward: bool, face: LoftFace, out: &mut Vec<_>| {
        for w in rings.windows(2) {
            let m = w[0].len().min(w[1].len());
            for k in 0..m {
                let (a, b) = (w[0][k], w[0][(k + 1) % m]);
                let (c, d) = (w[1][(k + 1) % m], w[1][k]);
                // counter-clockwise rings going up: (a, b, c) faces away from the axis
                for t in [[a, b, c], [a, c, d]] {
                    let t = if inward { [t[0], t[2], t[1]] } else { t };
                    if (t[1] - t[0]).cross(&(t[2] - t[0])).norm() > 1e-12 {
                        out.push((face, t));
                    }
                }
            }
        }
    };
    strip(outer, false, LoftFace::Outer, &mut out);
    strip(bore, true, LoftFace::Bore, &mut out);
    if n == nb {
        let (o0, b0) = (&outer[0], &bore[0]);
        let (o1, b1) = (&outer[outer.len() - 1], &bore[bore.len() - 1]);
        for k in 0..n {
            let k1 = (k + 1) % n;
            // bottom faces −Z: clockwise seen from +Z
            for t in [[o0[k], b0[k], b0[k1]], [o0[k], b0[k1], o0[k1]]] {
                out.push((LoftFace::Bottom, t));
            }
            for t in [[o1[k], o1[k1], b1[k1]], [o1[k], b1[k1], b1[k]]] {
                out.push((LoftFace::Top, t));
            }
        }
    }
    out
}

/// A ring of `n` points of a circle of radius `r` at height `z` (counter-clockwise), starting
/// at angle `phase_rad`.
pub fn circle_ring(r: f64, z: f64, n: usize, phase_rad: f64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|k| {
            let a = phase_rad + TAU * k as f64 / n as f64;
            Point3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// A CAD-style rounded square (side `side`, corner radius `corner`) at height `z`, as a
/// counter-clockwise ring: each straight side one segment, each corner `per_corner` segments.
pub fn rounded_square_ring(side: f64, corner: f64, per_corner: usize, z: f64) -> Vec<Point3<f64>> {
    let h = 0.5 * side - corner;
    let mut ring = Vec::new();
    for (q, (cx, cy)) in [(h, h), (-h, h), (-h, -h), (h, -h)].into_iter().enumerate() {
        for i in 0..=per_corner {
            let a = FRAC_PI_2 * (q as f64 + i as f64 / per_corner as f64);
            ring.push(Point3::new(cx + corner * a.cos(), cy + corner * a.sin(), z));
        }
    }
    ring
}

/// A straight tube (outer radius `r_out`, bore `r_in`) with coaxial collars: each `(z0, z1,
/// r_collar)` widens the outer wall to `r_collar` between heights z0 and z1, with planar
/// shoulders at both heights (tedsluis/3d-parts' filament-holder pipe is such a tube).
pub fn collar_tube_triangles(
    r_out: f64,
    r_in: f64,
    length: f64,
    collars: &[(f64, f64, f64)],
    n: usize,
) -> Vec<[Point3<f64>; 3]> {
    let mut outer = vec![circle_ring(r_out, 0.0, n, 0.0)];
    for &(z0, z1, rc) in collars {
        outer.push(circle_ring(r_out, z0, n, 0.0));
        outer.push(circle_ring(rc, z0, n, 0.0));
        outer.push(circle_ring(rc, z1, n, 0.0));
        outer.push(circle_ring(r_out, z1, n, 0.0));
    }
    outer.push(circle_ring(r_out, length, n, 0.0));
    let bore = vec![
        circle_ring(r_in, 0.0, n, 0.0),
        circle_ring(r_in, length, n, 0.0),
    ];
    loft_triangles(&outer, &bore)
        .into_iter()
        .map(|(_, t)| t)
        .collect()
}

/// `soup` as a CAD exporter that tessellates every B-rep face on its own writes it: the
/// vertices of each face are moved by a deterministic pseudo-random offset of up to `crack`
/// mm, different for every face, so the faces no longer share vertices along their common
/// edges (cracks up to 2·`crack` wide).
pub fn cracked(soup: &[(LoftFace, [Point3<f64>; 3])], crack: f64) -> Vec<[Point3<f64>; 3]> {
    let jitter = |p: &Point3<f64>, face: LoftFace| -> Point3<f64> {
        let key = [
            (p.x * 1e6).round() as i64,
            (p.y * 1e6).round() as i64,
            (p.z * 1e6).round() as i64,
            face as i64,
        ];
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for k in key {
            for b in k.to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        let mut unit = [0.0f64; 3];
        for u in &mut unit {
            h ^= h >> 33;
            h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
            h ^= h >> 33;
            *u = (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        }
        let v = Vector3::from(unit) / 3f64.sqrt();
        p + v * crack
    };
    soup.iter()
        .map(|(f, t)| [jitter(&t[0], *f), jitter(&t[1], *f), jitter(&t[2], *f)])
        .collect()
}

/// A straight tube whose outer wall is two B-rep faces, the half-cylinders y ≥ 0 and y ≤ 0,
/// tessellated on their own: rings every `dz_a` mm on the first, every `dz_b` on the second, so
/// along the two straight seams (x = ±r_out) the vertices of one face lie on the edges of the
/// other (T-junctions). `n` vertices around (even); the bore and the end annuli follow the
/// first half's rings; `length` should be a multiple of both spacings.
pub fn split_wall_tube_triangles(
    r_out: f64,
    r_in: f64,
    length: f64,
    n: usize,
    dz_a: f64,
    dz_b: f64,
) -> Vec<(LoftFace, [Point3<f64>; 3])> {
    let n = n.max(8) / 2 * 2;
    let half = n / 2;
    let at = |r: f64, k: usize, z: f64| {
        let a = TAU * k as f64 / n as f64;
        Point3::new(r * a.cos(), r * a.sin(), z)
    };
    let rings = |dz: f64| ((length / dz).round() as usize).max(1);
    let mut out: Vec<(LoftFace, [Point3<f64>; 3])> = Vec::new();
    let mut push =
        |face: LoftFace, q: [Point3<f64>; 4], outward: &dyn Fn(&Point3<f64>) -> Vector3<f64>| {
            let mut tris = Vec::new();
            quad(&mut tris, q, outward);
            out.extend(tris.into_iter().map(|t| (face, t)));
        };
    let radial = |p: &Point3<f64>| Vector3::new(p.x, p.y, 0.0);
    let inward = |p: &Point3<f64>| -Vector3::new(p.x, p.y, 0.0);
    for (face, k0, dz) in [(LoftFace::Outer, 0, dz_a), (LoftFace::OuterB, half, dz_b)] {
        let m = rings(dz);
        for i in 0..m {
            let (z0, z1) = (
                length * i as f64 / m as f64,
                length * (i + 1) as f64 / m as f64,
            );
            for k in k0..k0 + half {
                push(
                    face,
                    [
                        at(r_out, k, z0),
                        at(r_out, k + 1, z0),
                        at(r_out, k + 1, z1),
                        at(r_out, k, z1),
                    ],
                    &radial,
                );
            }
        }
    }
    let m = rings(dz_a);
    for i in 0..m {
        let (z0, z1) = (
            length * i as f64 / m as f64,
            length * (i + 1) as f64 / m as f64,
        );
        for k in 0..n {
            push(
                LoftFace::Bore,
                [
                    at(r_in, k, z0),
                    at(r_in, k + 1, z0),
                    at(r_in, k + 1, z1),
                    at(r_in, k, z1),
                ],
                &inward,
            );
        }
    }
    for k in 0..n {
        push(
            LoftFace::Bottom,
            [
                at(r_in, k, 0.0),
                at(r_out, k, 0.0),
                at(r_out, k + 1, 0.0),
                at(r_in, k + 1, 0.0),
            ],
            &|_| -Vector3::z(),
        );
        push(
            LoftFace::Top,
            [
                at(r_in, k, length),
                at(r_out, k, length),
                at(r_out, k + 1, length),
                at(r_in, k + 1, length),
            ],
            &|_| Vector3::z(),
        );
    }
    out
}
