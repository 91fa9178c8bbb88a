//! Plane sections of a mesh: the closed loops where a plane cuts the surface.
//!
//! Vertices exactly on the plane count as lying above it, so every face is cut along exactly two
//! edges or not at all, and loops are chained by edge identity, not by comparing coordinates:
//! the topology of the result is exact whatever the rounding.

use super::Mesh;
use nalgebra::{Point3, Unit, Vector3};
use std::collections::BTreeMap;

/// One chain of a plane section.
#[derive(Debug, Clone, PartialEq)]
pub struct SectionLoop {
    /// Points in order. For an outward-oriented closed mesh, outer boundaries run
    /// counter-clockwise and holes clockwise, seen from the side the plane normal points to
    /// (material on the left).
    pub points: Vec<Point3<f64>>,
    /// False when the chain ran into an open or non-manifold edge.
    pub closed: bool,
}

impl SectionLoop {
    /// Signed area seen from `normal` (positive for counter-clockwise), mm².
    pub fn signed_area(&self, normal: &Unit<Vector3<f64>>) -> f64 {
        let n = self.points.len();
        if n < 3 {
            return 0.0;
        }
        let o = self.points[0];
        let mut sum = Vector3::zeros();
        for i in 1..n - 1 {
            sum += (self.points[i] - o).cross(&(self.points[i + 1] - o));
        }
        0.5 * sum.dot(normal)
    }

    /// Area centroid of the polygon (planar loops only).
    pub fn centroid(&self, normal: &Unit<Vector3<f64>>) -> Point3<f64> {
        let n = self.points.len();
        if n == 0 {
            return Point3::origin();
        }
        let o = self.points[0];
        let mut acc = Vector3::zeros();
        let mut area = 0.0;
        for i in 1..n.saturating_sub(1) {
            let a = self.points[i] - o;
            let b = self.points[i + 1] - o;
            let w = 0.5 * a.cross(&b).dot(normal);
            acc += w * (a + b) / 3.0;
            area += w;
        }
        if area.abs() < 1e-300 {
            let mean = self
                .points
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords)
                / n as f64;
            return Point3::from(mean);
        }
        o + acc / area
    }

    /// Length of the polyline (closing segment included when closed), mm.
    pub fn length(&self) -> f64 {
        let n = self.points.len();
        let mut l: f64 = self.points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if self.closed && n > 1 {
            l += (self.points[0] - self.points[n - 1]).norm();
        }
        l
    }
}

/// An undirected edge, as its two vertex indices in increasing order.
type EdgeKey = (usize, usize);

/// Cuts `mesh` with the plane through `origin` with normal `normal`.
///
/// Loops come out in a deterministic order (by their first edge).
pub fn plane_section(
    mesh: &Mesh,
    origin: &Point3<f64>,
    normal: &Unit<Vector3<f64>>,
) -> Vec<SectionLoop> {
    let sd: Vec<f64> = mesh
        .vertices
        .iter()
        .map(|v| (v - origin).dot(normal))
        .collect();
    let above = |i: usize| sd[i] >= 0.0;
    // segment start-edge -> (end-edge, start point)
    let mut next: BTreeMap<EdgeKey, (EdgeKey, Point3<f64>)> = BTreeMap::new();
    let crossing = |a: usize, b: usize| -> Point3<f64> {
        let (da, db) = (sd[a], sd[b]);
        let t = da / (da - db);
        let pa = mesh.vertices[a];
        let pb = mesh.vertices[b];
        pa + (pb - pa) * t
    };
    let key = |a: usize, b: usize| if a < b { (a, b) } else { (b, a) };
    for f in &mesh.faces {
        let ab = [above(f[0]), above(f[1]), above(f[2])];
        if ab[0] == ab[1] && ab[1] == ab[2] {
            continue;
        }
        let mut edges = Vec::with_capacity(2);
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if above(a) != above(b) {
                edges.push((a, b));
            }
        }
        if edges.len() != 2 {
            continue;
        }
        let p0 = crossing(edges[0].0, edges[0].1);
        let p1 = crossing(edges[1].0, edges[1].1);
        let fa = mesh.vertices[f[0]];
        let fnorm = (mesh.vertices[f[1]] - fa).cross(&(mesh.vertices[f[2]] - fa));
        let dir = normal.cross(&fnorm);
        let (s, e, ps) = if (p1 - p0).dot(&dir) >= 0.0 {
            (key(edges[0].0, edges[0].1), key(edges[1].0, edges[1].1), p0)
        } else {
            (key(edges[1].0, edges[1].1), key(edges[0].0, edges[0].1), p1)
        };
        next.insert(s, (e, ps));
    }
    // Chain. Start open chains at edges that are nobody's end.
    let ends: std::collections::BTreeSet<(usize, usize)> = next.values().map(|(e, _)| *e).collect();
    let mut starts: Vec<(usize, usize)> =
        next.keys().filter(|k| !ends.contains(k)).copied().collect();
    let mut loops = Vec::new();
    let mut used = std::collections::BTreeSet::new();
    let open_count = starts.len();
    starts.extend(next.keys().copied());
    for (idx, start) in starts.into_iter().enumerate() {
        if used.contains(&start) {
            continue;
        }
        let mut pts = Vec::new();
        let mut cur = start;
        let mut closed = false;
        while let Some((e, p)) = next.get(&cur) {
            if !used.insert(cur) {
                break;
            }
            pts.push(*p);
            cur = *e;
            if cur == start {
                closed = true;
                break;
            }
        }
        if idx < open_count || !closed {
            // an open chain: add its last point (on the end edge) when we know it
            closed = false;
        }
        if pts.len() >= 2 {
            loops.push(SectionLoop {
                points: pts,
                closed,
            });
        }
    }
    loops
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Axis-aligned box [0,1]×[0,1]×[0,2], outward.
    fn unit_box() -> Mesh {
        crate::mesh::test_box(Vector3::zeros(), Vector3::new(1.0, 1.0, 2.0))
    }

    #[test]
    fn box_section_is_one_ccw_square() {
        let m = unit_box();
        let n = Unit::new_normalize(Vector3::z());
        let loops = plane_section(&m, &Point3::new(0.0, 0.0, 0.7), &n);
        assert_eq!(loops.len(), 1);
        assert!(loops[0].closed);
        approx::assert_relative_eq!(loops[0].signed_area(&n), 1.0, epsilon = 1e-12);
        let c = loops[0].centroid(&n);
        approx::assert_relative_eq!(c, Point3::new(0.5, 0.5, 0.7), epsilon = 1e-12);
        approx::assert_relative_eq!(loops[0].length(), 4.0, epsilon = 1e-12);
    }

    #[test]
    fn plane_through_vertices_still_closes() {
        let m = unit_box();
        let n = Unit::new_normalize(Vector3::z());
        // z = 0 exactly hits the bottom vertices: they count as above, so no cut there
        assert!(plane_section(&m, &Point3::new(0.0, 0.0, 0.0), &n).is_empty());
        let n = Unit::new_normalize(Vector3::new(1.0, 0.0, 0.0));
        let loops = plane_section(&m, &Point3::new(0.5, 0.0, 0.0), &n);
        assert_eq!(loops.len(), 1);
        assert!(loops[0].closed);
        approx::assert_relative_eq!(loops[0].signed_area(&n), 2.0, epsilon = 1e-12);
    }

    #[test]
    fn missing_plane_gives_nothing() {
        let m = unit_box();
        let n = Unit::new_normalize(Vector3::z());
        assert!(plane_section(&m, &Point3::new(0.0, 0.0, 5.0), &n).is_empty());
    }
}
