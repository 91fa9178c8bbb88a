//! A pipe spec's closed mesh: rings along the centreline on the exact surface, the bore or a solid
//! core, end caps zipped ring to ring (or fans), and the [`Part`] the slicer would place.

use crate::centreline::State;
use crate::PipeSpec;
use nalgebra::{Point2, Point3, Unit, Vector2, Vector3};
use pipeslice::mesh::{BaseEnd, EndFace, Mesh, Part};
use std::collections::BTreeMap;

/// Vertex layout of a mesh built by [`PipeSpec::mesh`].
struct Layout {
    /// s of every ring.
    s: Vec<f64>,
    /// Parameters of the outer and bore rings.
    outer_params: Vec<f64>,
    bore_params: Option<Vec<f64>>,
    /// Counts of the interior rings of a solid end cap, outermost first (excluding the wall
    /// ring), and whether there is a centre vertex.
    cap_rings: Vec<usize>,
}

impl PipeSpec {
    fn n_around(&self) -> usize {
        self.n_around.max(3)
    }

    fn n_segments(&self) -> usize {
        let l = self.centreline.length();
        let h = if self.ring_spacing > 0.0 {
            self.ring_spacing
        } else {
            1.0
        };
        ((l / h - 1e-9).ceil() as usize).max(1)
    }

    /// Ring counts of a solid end cap: concentric scaled copies of the outer section with about
    /// the same edge length, down to a ring of about 6 and one centre vertex (valence ≈ 6).
    fn cap_ring_counts(&self) -> Vec<usize> {
        let n = self.n_around();
        let (a, b) = self.outer.axes();
        let h = self.outer.perimeter() / n as f64;
        let m = ((0.5 * (a + b) / h).round() as usize).max(1);
        (1..m)
            .map(|j| {
                let lam = (m - j) as f64 / m as f64;
                ((n as f64 * lam).round() as usize).max(6).min(n)
            })
            .collect()
    }

    fn layout(&self) -> Layout {
        let k = self.n_segments();
        let l = self.centreline.length();
        let n = self.n_around();
        Layout {
            s: (0..=k).map(|i| l * i as f64 / k as f64).collect(),
            outer_params: self.outer.arc_length_params(n),
            bore_params: self.bore.map(|b| b.arc_length_params(n)),
            cap_rings: if self.bore.is_none() {
                self.cap_ring_counts()
            } else {
                Vec::new()
            },
        }
    }

    /// Number of triangles [`PipeSpec::mesh`] produces.
    pub fn triangle_count(&self) -> usize {
        let n = self.n_around();
        let k = self.n_segments();
        let wall = 2 * n * k;
        match self.bore {
            Some(_) => 2 * wall + 2 * 2 * n,
            None => {
                let rings = self.cap_ring_counts();
                let mut cap = 0;
                let mut prev = n;
                for &r in &rings {
                    cap += prev + r;
                    prev = r;
                }
                cap += prev;
                wall + 2 * cap
            }
        }
    }

    /// Closed, 2-manifold, outward-oriented (counter-clockwise seen from outside) indexed mesh:
    /// outer wall, bore wall (facing the axis), and end caps (an annulus between the outer and
    /// bore rings, or for a solid rod a disk of concentric rings with a valence-≈6 centre).
    /// Every vertex lies on the exact surface. Vertex order: outer rings (ring k, vertex i at
    /// index k·n + i), then bore rings likewise, then bottom-cap then top-cap interior vertices.
    pub fn mesh(&self) -> Mesh {
        self.mesh_with_caps(false)
    }

    /// As [`PipeSpec::mesh`], but a solid rod's end caps are fans from the centre vertex to every
    /// wall-ring vertex (one vertex of valence `n_around + 2`, long thin triangles), as many CAD
    /// exporters write them. Used by the benchmarks: the skeleton must not slow down on such caps.
    /// A hollow pipe's mesh is the same as [`PipeSpec::mesh`].
    pub fn mesh_fan_caps(&self) -> Mesh {
        self.mesh_with_caps(true)
    }

    /// [`PipeSpec::mesh_fan_caps`] as a triangle soup.
    pub fn triangles_fan_caps(&self) -> Vec<[Point3<f64>; 3]> {
        let m = self.mesh_fan_caps();
        m.faces
            .iter()
            .map(|f| [m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]])
            .collect()
    }

    fn mesh_with_caps(&self, fan: bool) -> Mesh {
        let mut lay = self.layout();
        if fan {
            lay.cap_rings.clear();
        }
        let n = lay.outer_params.len();
        let nr = lay.s.len();
        let starts = self.centreline.starts();
        let states: Vec<State> = lay
            .s
            .iter()
            .map(|&s| self.centreline.state_with(&starts, s))
            .collect();
        let place = |st: &State, q: Point2<f64>| st.point + st.frame * Vector3::new(q.x, q.y, 0.0);
        let mut vertices = Vec::new();
        for st in &states {
            for &th in &lay.outer_params {
                vertices.push(place(st, self.outer.point(th)));
            }
        }
        let bore_base = vertices.len();
        if let (Some(bore), Some(bp)) = (self.bore, &lay.bore_params) {
            for st in &states {
                for &th in bp {
                    vertices.push(place(st, bore.point(th)));
                }
            }
        }
        let o = |k: usize, i: usize| k * n + i % n;
        let bi = |k: usize, i: usize| bore_base + k * n + i % n;
        let mut faces = Vec::new();
        for k in 0..nr - 1 {
            for i in 0..n {
                faces.push([o(k, i), o(k, i + 1), o(k + 1, i + 1)]);
                faces.push([o(k, i), o(k + 1, i + 1), o(k + 1, i)]);
            }
        }
        if self.bore.is_some() {
            for k in 0..nr - 1 {
                for i in 0..n {
                    faces.push([bi(k, i), bi(k + 1, i + 1), bi(k, i + 1)]);
                    faces.push([bi(k, i), bi(k + 1, i), bi(k + 1, i + 1)]);
                }
            }
            for (k, flip) in [(0, true), (nr - 1, false)] {
                for i in 0..n {
                    let t1 = [o(k, i), o(k, i + 1), bi(k, i + 1)];
                    let t2 = [o(k, i), bi(k, i + 1), bi(k, i)];
                    for t in [t1, t2] {
                        faces.push(if flip { [t[0], t[2], t[1]] } else { t });
                    }
                }
            }
        } else {
            for (k, flip) in [(0, true), (nr - 1, false)] {
                let st = &states[k];
                let mut outer_ring: Vec<usize> = (0..n).map(|i| o(k, i)).collect();
                let mut outer_n = n;
                let m = lay.cap_rings.len() + 1;
                let mut tris = Vec::new();
                for (j, &cnt) in lay.cap_rings.iter().enumerate() {
                    let lam = (m - 1 - j) as f64 / m as f64;
                    let base = vertices.len();
                    for th in self.outer.arc_length_params(cnt) {
                        let q = self.outer.point(th);
                        vertices.push(place(st, Point2::new(q.x * lam, q.y * lam)));
                    }
                    let inner: Vec<usize> = (base..base + cnt).collect();
                    zipper(&outer_ring, &inner, &mut tris);
                    outer_ring = inner;
                    outer_n = cnt;
                }
                let centre = vertices.len();
                vertices.push(st.point);
                for i in 0..outer_n {
                    tris.push([outer_ring[i], outer_ring[(i + 1) % outer_n], centre]);
                }
                for t in tris {
                    faces.push(if flip { [t[0], t[2], t[1]] } else { t });
                }
            }
        }
        Mesh { vertices, faces }
    }

    /// The mesh as a triangle soup.
    pub fn triangles(&self) -> Vec<[Point3<f64>; 3]> {
        let m = self.mesh();
        m.faces
            .iter()
            .map(|f| [m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]])
            .collect()
    }

    /// The exact placed part: [`PipeSpec::mesh`], identity `to_part`, and both end faces from
    /// the mesh's end rings. Outer loops run counter-clockwise seen from outside the part, bore
    /// loops clockwise (material on the left, as in [`pipeslice::mesh::section`]). `area` and
    /// `centre` are those of the polygonal face of the mesh; the bottom centre is the origin.
    pub fn part(&self) -> Part {
        let mesh = self.mesh();
        let n = self.n_around();
        let nr = self.n_segments() + 1;
        let bore_base = nr * n;
        let ring = |base: usize, k: usize| -> Vec<Point3<f64>> {
            (0..n).map(|i| mesh.vertices[base + k * n + i]).collect()
        };
        let l = self.centreline.length();
        let make = |k: usize, bottom: bool| -> EndFace {
            let s = if bottom { 0.0 } else { l };
            let frame = self.centreline.frame(s);
            let c = self.centreline.point(s);
            let mut outer = ring(0, k);
            let mut holes = Vec::new();
            if self.bore.is_some() {
                let mut h = ring(bore_base, k);
                if !bottom {
                    h.reverse();
                }
                holes.push(h);
            }
            if bottom {
                outer.reverse();
            }
            // Area and centroid in the local (x, y) plane of the end.
            let loc = |p: &Point3<f64>| {
                let v = frame.inverse() * (p - c);
                Vector2::new(v.x, v.y)
            };
            let poly = |pts: &[Point3<f64>]| -> (f64, Vector2<f64>) {
                let mut a = 0.0;
                let mut m = Vector2::zeros();
                for i in 0..pts.len() {
                    let p = loc(&pts[i]);
                    let q = loc(&pts[(i + 1) % pts.len()]);
                    let cr = p.x * q.y - q.x * p.y;
                    a += 0.5 * cr;
                    m += (p + q) * (cr / 6.0);
                }
                (a, m)
            };
            let (mut area, mut mom) = poly(&ring(0, k));
            if self.bore.is_some() {
                let (ab, mb) = poly(&ring(bore_base, k));
                area -= ab;
                mom -= mb;
            }
            let cen = if bottom || area == 0.0 {
                c
            } else {
                let v = mom / area;
                c + frame * Vector3::new(v.x, v.y, 0.0)
            };
            let t = frame * Vector3::z();
            EndFace {
                centre: cen,
                normal: Unit::new_normalize(if bottom { -t } else { t }),
                outer,
                holes,
                area,
            }
        };
        let bottom = make(0, true);
        let top = make(nr - 1, false);
        // end-cap faces: all three corners in the end plane
        let on_plane = |f: &[usize; 3], c: &Point3<f64>, n: &Vector3<f64>| {
            f.iter()
                .all(|&v| (mesh.vertices[v] - c).dot(n).abs() < 1e-9)
        };
        let (cb, nb) = (
            self.centreline.point(0.0),
            self.centreline.tangent(0.0).into_inner(),
        );
        let (ct, nt) = (
            self.centreline.point(l),
            self.centreline.tangent(l).into_inner(),
        );
        let bottom_faces = (0..mesh.faces.len())
            .filter(|&i| on_plane(&mesh.faces[i], &cb, &nb))
            .collect();
        let top_faces = (0..mesh.faces.len())
            .filter(|&i| on_plane(&mesh.faces[i], &ct, &nt))
            .collect();
        Part {
            mesh,
            to_part: nalgebra::Isometry3::identity(),
            bottom,
            top,
            base: BaseEnd::Lowest,
            warnings: Vec::new(),
            bottom_faces,
            top_faces,
            weld_tolerance: 0.0,
        }
    }
}

/// Triangulates the band between an outer ring `a` and an inner ring `b` (both counter-clockwise,
/// both starting at parameter 0, uniform in arc fraction): triangles counter-clockwise.
fn zipper(a: &[usize], b: &[usize], out: &mut Vec<[usize; 3]>) {
    let (na, nb) = (a.len(), b.len());
    let (mut i, mut j) = (0, 0);
    while i < na || j < nb {
        let fa = (i + 1) as f64 / na as f64;
        let fb = (j + 1) as f64 / nb as f64;
        if j == nb || (i < na && fa <= fb) {
            out.push([a[i % na], a[(i + 1) % na], b[j % nb]]);
            i += 1;
        } else {
            out.push([a[i % na], b[(j + 1) % nb], b[j % nb]]);
            j += 1;
        }
    }
}

/// Checks that triangles `faces` (vertex indices) close a surface consistently oriented: no face
/// repeats a vertex and every undirected edge is used by exactly two faces, once in each
/// direction. Returns the number of edges (for the Euler characteristic V − E + F), or the first
/// fault.
pub fn closed_edge_count(faces: &[[usize; 3]]) -> Result<usize, String> {
    let mut edges: BTreeMap<(usize, usize), (usize, usize)> = BTreeMap::new();
    for f in faces {
        for e in 0..3 {
            let (a, b) = (f[e], f[(e + 1) % 3]);
            if a == b {
                return Err(format!("degenerate face {f:?}"));
            }
            let ent = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                ent.0 += 1;
            } else {
                ent.1 += 1;
            }
        }
    }
    match edges.iter().find(|(_, c)| **c != (1, 1)) {
        Some((e, c)) => Err(format!("edge {e:?} used {c:?} times (forward, backward)")),
        None => Ok(edges.len()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::*;
    use crate::{paper_fixtures, skeleton_tubes};
    use approx::assert_relative_eq;

    /// Every undirected edge in exactly 2 faces with opposite directions; returns the signed
    /// volume (the callers compare it with the exact volume).
    pub(crate) fn check_closed(mesh: &Mesh) -> f64 {
        if let Err(e) = closed_edge_count(&mesh.faces) {
            panic!("{e}");
        }
        mesh.signed_volume()
    }

    #[test]
    fn meshes_closed_outward_on_surface() {
        for spec in all_specs() {
            let mesh = spec.mesh();
            assert_eq!(mesh.faces.len(), spec.triangle_count(), "{}", spec.name);
            let vol = check_closed(&mesh);
            assert!(vol > 0.0);
            // Against the exact volume of the tube with the polygonal section (coarse tubes),
            // and against the exact smooth volume for the 96-gon paper fixtures.
            let poly = spec.centreline.length() * spec.part().bottom.area;
            assert!(
                (vol - poly).abs() < 0.01 * poly,
                "{}: {vol} vs {poly}",
                spec.name
            );
            if spec.n_around >= 96 {
                let exact = spec.exact_volume();
                assert!(
                    (vol - exact).abs() < 0.01 * exact,
                    "{}: {vol} vs {exact}",
                    spec.name
                );
            }
            // Every wall vertex is on the exact surface; caps in the end planes.
            let l = spec.centreline.length();
            for v in mesh.vertices.iter().step_by(7) {
                let (s, q) = spec.project(v);
                let on_outer = spec.outer.signed_distance(q).abs() < 1e-9;
                let on_bore = spec.bore.is_some_and(|b| b.signed_distance(q).abs() < 1e-9);
                let on_cap = s < 1e-9 || s > l - 1e-9;
                assert!(on_outer || on_bore || on_cap, "{} {v:?}", spec.name);
                if on_cap {
                    let st = spec.centreline.frame(s).inverse() * (v - spec.centreline.point(s));
                    assert!(st.z.abs() < 1e-9);
                }
            }
            // No degenerate face.
            for f in &mesh.faces {
                let [a, b, c] = f.map(|i| mesh.vertices[i]);
                let nrm = (b - a).cross(&(c - a));
                assert!(nrm.norm() > 1e-9, "{} degenerate face", spec.name);
            }
        }
    }

    #[test]
    fn triangle_counts() {
        for spec in paper_fixtures() {
            assert!(spec.triangle_count() <= 25_000, "{}", spec.name);
            assert_eq!(spec.n_around, 96);
        }
        let tubes = skeleton_tubes();
        assert_eq!(tubes.len(), 16);
        for t in &tubes {
            let want = if t.name.ends_with("_5k") {
                5000.0
            } else {
                50000.0
            };
            let got = t.triangle_count() as f64;
            assert!((got - want).abs() < 0.05 * want, "{}: {got}", t.name);
        }
        assert!(tubes.iter().any(|t| t.name == "straight_solid_5k"));
    }

    #[test]
    fn z_rises_along_centreline_and_generators() {
        for spec in paper_fixtures() {
            let cl = &spec.centreline;
            let l = cl.length();
            let n = 400;
            let params = spec.outer.arc_length_params(48);
            let mut prev_c = f64::NEG_INFINITY;
            let mut prev: Vec<f64> = vec![f64::NEG_INFINITY; params.len()];
            for i in 0..=n {
                let s = l * i as f64 / n as f64;
                let c = cl.point(s);
                assert!(c.z > prev_c, "{} centreline at s={s}", spec.name);
                assert!(cl.tangent(s).z > 0.1);
                prev_c = c.z;
                let f = cl.frame(s);
                for (j, &th) in params.iter().enumerate() {
                    let q = spec.outer.point(th);
                    let x = c + f * Vector3::new(q.x, q.y, 0.0);
                    assert!(x.z > prev[j], "{} generator {j} at s={s}", spec.name);
                    prev[j] = x.z;
                }
            }
        }
    }

    #[test]
    fn part_end_faces() {
        for spec in paper_fixtures().into_iter().take(3) {
            let part = spec.part();
            assert_relative_eq!(
                part.bottom.normal.into_inner(),
                -Vector3::z(),
                epsilon = 1e-15
            );
            assert!(part.bottom.centre.coords.norm() < 1e-12);
            let l = spec.centreline.length();
            assert!((part.top.centre - spec.centreline.point(l)).norm() < 1e-9);
            assert!(
                (part.top.normal.into_inner() - spec.centreline.tangent(l).into_inner()).norm()
                    < 1e-12
            );
            let exact = spec.outer.area() - spec.bore.map_or(0.0, |b| b.area());
            for face in [&part.bottom, &part.top] {
                assert!((face.area - exact).abs() < 0.01 * exact);
                // Outer loop CCW seen from outside, hole CW.
                let area = |pts: &[Point3<f64>]| {
                    let o = face.centre;
                    let mut s = Vector3::zeros();
                    for i in 0..pts.len() {
                        s += (pts[i] - o).cross(&(pts[(i + 1) % pts.len()] - o));
                    }
                    0.5 * s.dot(&face.normal)
                };
                assert!(area(&face.outer) > 0.0);
                assert_eq!(face.holes.len(), 1);
                assert!(area(&face.holes[0]) < 0.0);
                assert_relative_eq!(
                    area(&face.outer) + area(&face.holes[0]),
                    face.area,
                    epsilon = 1e-9
                );
            }
        }
    }
}
