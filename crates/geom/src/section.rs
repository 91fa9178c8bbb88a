//! Plane sections of a mesh: the closed loops where a plane cuts the surface.
//!
//! Vertices exactly on the plane count as lying above it, so every face is cut along exactly two
//! edges or not at all, and loops are chained by edge identity, not by comparing coordinates:
//! the topology of the result is exact whatever the rounding.

use crate::mesh::Mesh;
use nalgebra::{Point3, Unit, Vector3};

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
pub type EdgeKey = (usize, usize);

/// One face's piece of a plane section: (start edge, end edge, start point), oriented so that
/// the material is on the left seen from the side the plane normal points to.
pub type Cut = (EdgeKey, EdgeKey, Point3<f64>);

/// The cut of `face` by a plane, given each vertex's signed distance `sd` from it (vertices on
/// the plane count as above), or `None` when the plane misses the face.
pub fn face_cut(
    mesh: &Mesh,
    face: &[usize; 3],
    normal: &Unit<Vector3<f64>>,
    sd: impl Fn(usize) -> f64,
) -> Option<Cut> {
    let d = [sd(face[0]), sd(face[1]), sd(face[2])];
    let above = [d[0] >= 0.0, d[1] >= 0.0, d[2] >= 0.0];
    if above[0] == above[1] && above[1] == above[2] {
        return None;
    }
    let key = |a: usize, b: usize| if a < b { (a, b) } else { (b, a) };
    let mut edges = [(0usize, 0usize); 2];
    let mut pts = [Point3::origin(); 2];
    let mut m = 0;
    for k in 0..3 {
        let k2 = (k + 1) % 3;
        if above[k] != above[k2] && m < 2 {
            let (pa, pb) = (mesh.vertices[face[k]], mesh.vertices[face[k2]]);
            pts[m] = pa + (pb - pa) * (d[k] / (d[k] - d[k2]));
            edges[m] = key(face[k], face[k2]);
            m += 1;
        }
    }
    let fa = mesh.vertices[face[0]];
    let fnorm = (mesh.vertices[face[1]] - fa).cross(&(mesh.vertices[face[2]] - fa));
    let dir = normal.cross(&fnorm);
    Some(if (pts[1] - pts[0]).dot(&dir) >= 0.0 {
        (edges[0], edges[1], pts[0])
    } else {
        (edges[1], edges[0], pts[1])
    })
}

/// Chains cuts into loops by edge identity: open chains first (from edges that end no other
/// cut), then closed loops, each from its smallest start edge, in the order of those edges.
/// Of two cuts with the same start edge (a non-manifold edge) the later one counts.
///
/// Each cut's successor (the cut that starts at the edge it ends at) is found by merging the
/// cuts sorted by start edge with them sorted by end edge, so the cost is two sorts of
/// integer keys (issue 12: a search of the sorted cuts per step, and a stable sort of the cuts
/// themselves, took a sixteenth of a 50k hollow arc's whole job). The loops are those of
/// walking the cuts in start-edge order ([`tests::chain_by_search`], the former code, is the
/// property test's reference).
pub fn chain(cuts: &[Cut]) -> Vec<SectionLoop> {
    // an edge as one integer: (a, b) in the order of the pair
    let top = cuts
        .iter()
        .map(|c| c.0 .0.max(c.0 .1).max(c.1 .0).max(c.1 .1))
        .max()
        .unwrap_or(0);
    let vb = usize::BITS - top.leading_zeros();
    let key = |k: EdgeKey| ((k.0 as u128) << vb) | k.1 as u128;
    // cut indices by start edge, the last (latest) of each start edge kept
    let mut by_start: Vec<(u128, u32)> = cuts
        .iter()
        .enumerate()
        .map(|(i, c)| (key(c.0), i as u32))
        .collect();
    sort_pairs(&mut by_start, 2 * vb);
    let mut w = 0;
    for r in 0..by_start.len() {
        if r + 1 < by_start.len() && by_start[r + 1].0 == by_start[r].0 {
            continue;
        }
        by_start[w] = by_start[r];
        w += 1;
    }
    by_start.truncate(w);
    let m = by_start.len();
    // the kept cuts' end edges, sorted, with their positions in `by_start`
    let mut by_end: Vec<(u128, u32)> = by_start
        .iter()
        .enumerate()
        .map(|(p, &(_, i))| (key(cuts[i as usize].1), p as u32))
        .collect();
    sort_pairs(&mut by_end, 2 * vb);
    // merged: each position's successor, and whether a kept cut ends where it starts
    let mut next: Vec<u32> = vec![u32::MAX; m];
    let mut ended = vec![false; m];
    let mut q = 0;
    for &(k, p) in &by_end {
        while q < m && by_start[q].0 < k {
            q += 1;
        }
        if q < m && by_start[q].0 == k {
            next[p as usize] = q as u32;
            ended[q] = true;
        }
    }
    let open_count = ended.iter().filter(|e| !**e).count();
    let starts = (0..m).filter(|&p| !ended[p]).chain(0..m);
    let mut used = vec![false; m];
    let mut loops = Vec::new();
    for (idx, start) in starts.enumerate() {
        if used[start] {
            continue;
        }
        let mut pts = Vec::new();
        let mut cur = start;
        let mut closed = false;
        while !used[cur] {
            used[cur] = true;
            pts.push(cuts[by_start[cur].1 as usize].2);
            let nx = next[cur];
            if nx == u32::MAX {
                break;
            }
            if nx as usize == start {
                closed = true;
                break;
            }
            cur = nx as usize;
        }
        if idx < open_count || !closed {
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

/// Sorts `(key, index)` pairs (keys below 2^`key_bits`, indices below 2^32) by key, then
/// index: packed into one `u64` each when both fit (a section's edges and cuts do, up to a
/// mesh of 2^16 vertices with 2^32 cuts or one of 2^24 vertices with 2^16 cuts), else as they are.
fn sort_pairs(pairs: &mut [(u128, u32)], key_bits: u32) {
    let idx_bits = u32::BITS - (pairs.len() as u32).leading_zeros();
    if key_bits + idx_bits <= 64 && pairs.len() <= u32::MAX as usize {
        let mut packed: Vec<u64> = pairs
            .iter()
            .map(|&(k, i)| ((k as u64) << idx_bits) | i as u64)
            .collect();
        packed.sort_unstable();
        let mask = (1u64 << idx_bits) - 1;
        for (p, &x) in pairs.iter_mut().zip(&packed) {
            *p = ((x >> idx_bits) as u128, (x & mask) as u32);
        }
    } else {
        pairs.sort_unstable();
    }
}

/// Cuts `mesh` with the plane through `origin` with normal `normal`.
///
/// Loops come out in a deterministic order (by their first edge, see [`chain`]).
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
    let cuts: Vec<Cut> = mesh
        .faces
        .iter()
        .filter_map(|f| face_cut(mesh, f, normal, |i| sd[i]))
        .collect();
    chain(&cuts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    /// [`chain`] as it was written first: the cuts sorted (stably, later ones first) by start
    /// edge, each step a binary search of them.
    pub(super) fn chain_by_search(cuts: &mut Vec<Cut>) -> Vec<SectionLoop> {
        cuts.reverse();
        cuts.sort_by_key(|c| c.0);
        cuts.dedup_by_key(|c| c.0);
        let find = |k: EdgeKey| cuts.binary_search_by(|c| c.0.cmp(&k)).ok();
        let mut ends: Vec<EdgeKey> = cuts.iter().map(|c| c.1).collect();
        ends.sort_unstable();
        let mut starts: Vec<usize> = (0..cuts.len())
            .filter(|&i| ends.binary_search(&cuts[i].0).is_err())
            .collect();
        let open_count = starts.len();
        starts.extend(0..cuts.len());
        let mut used = vec![false; cuts.len()];
        let mut loops = Vec::new();
        for (idx, start) in starts.into_iter().enumerate() {
            if used[start] {
                continue;
            }
            let mut pts = Vec::new();
            let mut cur = start;
            let mut closed = false;
            while !used[cur] {
                used[cur] = true;
                pts.push(cuts[cur].2);
                let Some(next) = find(cuts[cur].1) else {
                    break;
                };
                if next == start {
                    closed = true;
                    break;
                }
                cur = next;
            }
            if idx < open_count || !closed {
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

    /// The merged successors chain every set of cuts as the search did: loops, open chains,
    /// non-manifold edges (a start edge or an end edge shared by several cuts), cuts that start
    /// where they end, in any input order (a few vertices, so edges repeat often).
    #[test]
    fn chain_is_the_search_of_the_sorted_cuts() {
        let edge = (0usize..9, 0usize..9).prop_map(|(a, b)| (a.min(b), a.max(b)));
        // vertex indices past 2^40 on some cases: the pairs too wide to pack in a u64
        let cuts = (
            prop::collection::vec((edge.clone(), edge, 0u16..1000), 0..40),
            prop::bool::ANY,
        );
        let mut runner = TestRunner::new_with_rng(
            Config::with_cases(2000),
            TestRng::from_seed(RngAlgorithm::ChaCha, &[5; 32]),
        );
        runner
            .run(&cuts, |(raw, wide)| {
                let far = if wide { 1usize << 40 } else { 0 };
                let cuts: Vec<Cut> = raw
                    .iter()
                    .map(|&(s, e, t)| {
                        let (s, e) = ((s.0 + far, s.1 + far), (e.0 + far, e.1 + far));
                        (s, e, Point3::new(t as f64, 0.5 * t as f64, 1.0))
                    })
                    .collect();
                let fast = chain(&cuts);
                let mut sorted = cuts.clone();
                prop_assert_eq!(fast, chain_by_search(&mut sorted));
                Ok(())
            })
            .unwrap();
        // and the sections of a real mesh, big enough for every code path
        let m = crate::mesh::Mesh::cuboid(Vector3::zeros(), Vector3::new(1.0, 1.0, 2.0));
        let n = Unit::new_normalize(Vector3::new(0.3, 0.2, 1.0));
        let sd: Vec<f64> = m
            .vertices
            .iter()
            .map(|v| (v - Point3::new(0.5, 0.5, 1.0)).dot(&n))
            .collect();
        let mut cuts: Vec<Cut> = m
            .faces
            .iter()
            .filter_map(|f| face_cut(&m, f, &n, |i| sd[i]))
            .collect();
        assert!(!cuts.is_empty());
        let fast = chain(&cuts);
        assert_eq!(fast, chain_by_search(&mut cuts));
    }

    /// Axis-aligned box [0,1]×[0,1]×[0,2], outward.
    fn unit_box() -> Mesh {
        Mesh::cuboid(Vector3::zeros(), Vector3::new(1.0, 1.0, 2.0))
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
