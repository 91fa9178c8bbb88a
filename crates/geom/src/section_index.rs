//! Many plane sections of one mesh: faces grouped in runs of consecutive faces with their
//! bounding boxes, so a cut skips every run that lies wholly on one side of the plane.
//!
//! [`SectionIndex::section`] gives exactly [`crate::section::plane_section`]'s loops (the same cuts, in
//! face order, chained the same way); it only avoids the signed distance of every vertex and
//! the test of every face per plane, which dominated the support layers and the station checks
//! of a large mesh (issue 12).

use crate::mesh::Mesh;
use crate::section::{chain, face_cut, Cut, SectionLoop};
use nalgebra::{Point3, Unit, Vector3};

/// Faces per run: small enough that a run of an exporter's (spatially coherent) face order is
/// compact, large enough that the runs are few.
const RUN_FACES: usize = 64;

/// Margin of the run test, mm: a run is skipped only when its box is farther than this from
/// the plane, far above the rounding of a vertex's signed distance.
const SLACK_MM: f64 = 1e-7;

/// Bounding boxes of runs of [`RUN_FACES`] consecutive faces of a mesh.
#[derive(Debug, Clone)]
pub struct SectionIndex {
    /// Per run: box centre, half extents.
    runs: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl SectionIndex {
    /// The index of `mesh` (a checked mesh: every face's indices in range).
    pub fn new(mesh: &Mesh) -> SectionIndex {
        let runs = mesh
            .faces
            .chunks(RUN_FACES)
            .map(|run| {
                let mut lo = Vector3::repeat(f64::INFINITY);
                let mut hi = Vector3::repeat(f64::NEG_INFINITY);
                for f in run {
                    for &i in f {
                        if let Some(v) = mesh.vertices.get(i) {
                            lo = lo.inf(&v.coords);
                            hi = hi.sup(&v.coords);
                        }
                    }
                }
                if lo.x.is_finite() && hi.x.is_finite() {
                    (0.5 * (lo + hi), 0.5 * (hi - lo))
                } else {
                    // nothing usable: never skipped
                    (Vector3::zeros(), Vector3::repeat(f64::INFINITY))
                }
            })
            .collect();
        SectionIndex { runs }
    }

    /// [`crate::section::plane_section`] of `mesh` (the mesh this index was made of) by the plane
    /// through `origin` with normal `normal`.
    pub fn section(
        &self,
        mesh: &Mesh,
        origin: &Point3<f64>,
        normal: &Unit<Vector3<f64>>,
    ) -> Vec<SectionLoop> {
        let n = normal.as_ref();
        let na = n.abs();
        let sd = |i: usize| (mesh.vertices[i] - origin).dot(normal);
        let mut cuts: Vec<Cut> = Vec::new();
        for (run, (c, e)) in mesh.faces.chunks(RUN_FACES).zip(&self.runs) {
            // the box's signed distances lie within d ± reach
            let d = (c - origin.coords).dot(n);
            let reach = na.dot(e);
            if d - reach > SLACK_MM || d + reach < -SLACK_MM {
                continue;
            }
            cuts.extend(run.iter().filter_map(|f| face_cut(mesh, f, normal, sd)));
        }
        chain(&cuts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::section::plane_section;
    use proptest::prelude::*;

    /// A closed tube of `n` segments around and `m` rings along a wavy axis.
    fn tube(n: usize, m: usize) -> Mesh {
        let mut vertices = Vec::new();
        for j in 0..m {
            let t = j as f64 / (m - 1) as f64;
            let cx = 3.0 * (2.0 * t).sin();
            for i in 0..n {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                vertices.push(Point3::new(cx + 5.0 * a.cos(), 4.0 * a.sin(), 40.0 * t));
            }
        }
        let idx = |j: usize, i: usize| j * n + i % n;
        let mut faces = Vec::new();
        for j in 0..m - 1 {
            for i in 0..n {
                faces.push([idx(j, i), idx(j, i + 1), idx(j + 1, i + 1)]);
                faces.push([idx(j, i), idx(j + 1, i + 1), idx(j + 1, i)]);
            }
        }
        // end caps as fans
        let c0 = vertices.len();
        vertices.push(Point3::new(0.0, 0.0, 0.0));
        let c1 = vertices.len();
        vertices.push(Point3::new(3.0 * 2f64.sin(), 0.0, 40.0));
        for i in 0..n {
            faces.push([c0, idx(0, i + 1), idx(0, i)]);
            faces.push([c1, idx(m - 1, i), idx(m - 1, i + 1)]);
        }
        Mesh { vertices, faces }
    }

    proptest! {
        #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(12), cases: 64, ..ProptestConfig::default() })]
        /// The indexed section is the full scan's, loop for loop and bit for bit, for planes of
        /// any tilt, through ring vertices too.
        #[test]
        fn same_loops_as_the_full_scan(
            z in -2.0..42.0f64, tx in -1.0..1.0f64, ty in -1.0..1.0f64, on_ring in 0usize..40,
        ) {
            let mesh = tube(24, 40);
            let index = SectionIndex::new(&mesh);
            for (origin, normal) in [
                (Point3::new(0.0, 0.0, z), Vector3::new(tx, ty, 1.0)),
                (Point3::new(0.0, 0.0, z), Vector3::z()),
                // exactly through a ring of vertices
                (Point3::new(0.0, 0.0, 40.0 * on_ring as f64 / 39.0), Vector3::z()),
                (Point3::new(1.0, 0.5, z), Vector3::new(1.0, tx, ty)),
            ] {
                let normal = Unit::new_normalize(normal);
                let full = plane_section(&mesh, &origin, &normal);
                let fast = index.section(&mesh, &origin, &normal);
                prop_assert_eq!(fast, full);
            }
        }
    }

    #[test]
    fn a_plane_past_the_mesh_cuts_nothing_and_one_through_it_cuts() {
        let mesh = tube(16, 10);
        let index = SectionIndex::new(&mesh);
        let n = Unit::new_normalize(Vector3::z());
        assert!(index
            .section(&mesh, &Point3::new(0.0, 0.0, 50.0), &n)
            .is_empty());
        let loops = index.section(&mesh, &Point3::new(0.0, 0.0, 20.0), &n);
        assert_eq!(loops.len(), 1);
        assert!(loops[0].closed);
    }
}
