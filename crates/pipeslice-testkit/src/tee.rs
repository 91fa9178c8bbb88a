//! A tee: a straight tube with a perpendicular branch, sharing the seam's vertices exactly; three
//! planar end faces (or a cone-ended branch), the fixture of a branch the slicer must refuse.

use nalgebra::{Point3, Vector3};
use std::f64::consts::TAU;

/// An equal tee: a main tube along X (x ∈ [−half_len, half_len]) and a branch along +Y
/// (y up to `half_len`), both of outer radius `r_out` and bore `r_in` (0 for solid), as a
/// closed, outward triangle soup with `n` segments around (rounded up to a multiple of 4).
///
/// Two equal cylinders meet in two planar half-ellipses (x = ±y), so the tee is meshed
/// exactly: the main wall is a grid in (angle, x) sheared to stop at the seam, the branch wall
/// a grid in (angle, y) starting at it, with the same angles, so the seam's vertices are shared.
/// It has three planar end faces: the fixture of a branch, which the slicer must refuse. With
/// `cone_branch` (solid tees only, `r_in` = 0) the branch ends in a cone of height `r_out`
/// instead, so only two planar end faces remain and the branch shows in the skeleton alone.
pub fn tee_triangles(
    r_out: f64,
    r_in: f64,
    half_len: f64,
    n: usize,
    cone_branch: bool,
) -> Vec<[Point3<f64>; 3]> {
    let cone_branch = cone_branch && r_in <= 0.0;
    let n = n.max(8).div_ceil(4) * 4;
    let rows = 24;
    let ang = |k: usize| TAU * (k % n) as f64 / n as f64;
    let mut out = Vec::new();
    // `sign` +1: outer surface (normals away from the axis), −1: bore
    let surface = |r: f64, sign: f64, out: &mut Vec<[Point3<f64>; 3]>| {
        // main wall, right (x > 0) and left halves: x from the seam s(φ) = r·max(cos φ, 0)
        for side in [1.0, -1.0] {
            let v = |k: usize, j: usize| {
                let phi = ang(k);
                let s = r * phi.cos().max(0.0);
                let t = j as f64 / rows as f64;
                Point3::new(
                    side * (s + t * (half_len - s)),
                    r * phi.cos(),
                    r * phi.sin(),
                )
            };
            for k in 0..n {
                for j in 0..rows {
                    let q = [v(k, j), v(k + 1, j), v(k + 1, j + 1), v(k, j + 1)];
                    quad(out, q, |p| Vector3::new(0.0, p.y, p.z) * sign);
                }
            }
        }
        // branch wall: y from the seam r·|cos ψ| to half_len
        let v = |k: usize, j: usize| {
            let psi = ang(k);
            let b = r * psi.cos().abs();
            let t = j as f64 / rows as f64;
            Point3::new(r * psi.cos(), b + t * (half_len - b), r * psi.sin())
        };
        for k in 0..n {
            for j in 0..rows {
                let q = [v(k, j), v(k + 1, j), v(k + 1, j + 1), v(k, j + 1)];
                quad(out, q, |p| Vector3::new(p.x, 0.0, p.z) * sign);
            }
        }
    };
    surface(r_out, 1.0, &mut out);
    if r_in > 0.0 {
        surface(r_in, -1.0, &mut out);
    }
    // end faces: annuli (or discs) at x = ±half_len and y = half_len
    // (outward normal, in-plane axes); the face's centre is normal · half_len
    let ends = [
        (Vector3::x(), Vector3::y(), Vector3::z()),
        (-Vector3::x(), Vector3::y(), Vector3::z()),
        (Vector3::y(), Vector3::x(), Vector3::z()),
    ];
    for (e, (normal, e1, e2)) in ends.iter().enumerate() {
        let at =
            |r: f64, a: f64| Point3::from(normal * half_len + (e1 * a.cos() + e2 * a.sin()) * r);
        for k in 0..n {
            if e == 2 && cone_branch {
                let apex = Point3::new(0.0, half_len + r_out, 0.0);
                let (a0, a1) = (ang(k), ang(k + 1));
                let t = [apex, at(r_out, a0), at(r_out, a1)];
                let c = Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0);
                orient(&mut out, t, &Vector3::new(c.x, r_out, c.z));
                continue;
            }
            let (a0, a1) = (ang(k), ang(k + 1));
            if r_in > 0.0 {
                let q = [at(r_in, a0), at(r_out, a0), at(r_out, a1), at(r_in, a1)];
                quad(&mut out, q, |_| *normal);
            } else {
                orient(
                    &mut out,
                    [at(0.0, 0.0), at(r_out, a0), at(r_out, a1)],
                    normal,
                );
            }
        }
    }
    out
}

/// Two triangles of the quad `q`, each wound so its normal agrees with `outward` at its centre.
pub(crate) fn quad(
    out: &mut Vec<[Point3<f64>; 3]>,
    q: [Point3<f64>; 4],
    outward: impl Fn(&Point3<f64>) -> Vector3<f64>,
) {
    for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
        let c = Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0);
        orient(out, t, &outward(&c));
    }
}

/// Pushes `t`, wound so its normal agrees with `outward`; drops zero-area triangles.
fn orient(out: &mut Vec<[Point3<f64>; 3]>, t: [Point3<f64>; 3], outward: &Vector3<f64>) {
    let nrm = (t[1] - t[0]).cross(&(t[2] - t[0]));
    if nrm.norm() <= 1e-12 {
        return;
    }
    if nrm.dot(outward) >= 0.0 {
        out.push(t);
    } else {
        out.push([t[0], t[2], t[1]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn tee_is_closed_and_has_the_exact_volume() {
        for (r_in, cone) in [(6.0, false), (0.0, false), (0.0, true)] {
            let (r, l) = (8.0, 30.0);
            let soup = tee_triangles(r, r_in, l, 96, cone);
            // every edge used exactly twice, once each way (closed, consistently wound)
            let key = |p: &Point3<f64>| [p.x, p.y, p.z].map(|c| (c * 1e9).round() as i64);
            let mut edges = std::collections::BTreeMap::new();
            let mut vol = 0.0;
            for t in &soup {
                for k in 0..3 {
                    *edges.entry((key(&t[k]), key(&t[(k + 1) % 3]))).or_insert(0) += 1;
                }
                vol += t[0].coords.dot(&t[1].coords.cross(&t[2].coords)) / 6.0;
            }
            for (&(a, b), &c) in &edges {
                assert_eq!(c, 1, "edge used {c} times one way");
                assert_eq!(edges.get(&(b, a)), Some(&1), "open edge");
            }
            // union of two equal cylinders: main + branch − half a Steinmetz solid (16 r³/3),
            // for each of the outer surface and the bore; plus the cone
            let tee = |r: f64| PI * r * r * 3.0 * l - 8.0 * r.powi(3) / 3.0;
            let exact = tee(r) - tee(r_in) + if cone { PI * r * r * r / 3.0 } else { 0.0 };
            assert!((vol - exact).abs() < 3e-3 * exact, "{vol} vs {exact}");
        }
    }
}
