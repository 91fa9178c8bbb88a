//! Signed distance to a closed triangle mesh: a bounding-volume hierarchy for the nearest
//! triangle, angle-weighted pseudo-normals for the sign (Bærentzen & Aanæs 2005).
//!
//! A query descends the hierarchy nearer child first and skips a node whose box, or whose slab
//! along its triangles' mean normal (nodes of up to 1024 triangles), lies
//! beyond the best distance so far; skipping never changes the answer, only the work.

use crate::mesh::Mesh;
use crate::query::closest_on_triangle;
use nalgebra::{Point3, Vector3};

// ---------------------------------------------------------------------------------------------
// Distance to the model

/// Signed distances from points to a closed triangle mesh (BVH, pseudo-normals for the sign:
/// Bærentzen & Aanæs 2005).
pub struct MeshDistance {
    /// The triangles in the leaves' order (`order`), each with its face normal: a leaf's
    /// triangles lie side by side in memory.
    tris: Vec<([Point3<f64>; 3], Vector3<f64>)>,
    /// Per triangle (index as in [`Nearest`]): its position in `tris` and `order`.
    pos: Vec<u32>,
    /// Per triangle: face normal, 3 edge pseudo-normals (edges 01, 12, 20), 3 vertex normals.
    normals: Vec<[Vector3<f64>; 7]>,
    nodes: Vec<Node>,
    /// Per node (same index), its slab: apart from `nodes`, which the box tests read.
    slabs: Vec<Slab>,
    order: Vec<usize>,
}

/// Reusable working memory of [`MeshDistance::nearest_hinted_with`] (its traversal stack), so
/// a run of queries allocates once.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    stack: Vec<(usize, f64)>,
}

/// A [`MeshDistance::nearest`] answer: (triangle, closest point, region of
/// [`closest_on_triangle`], squared distance).
pub type Nearest = (usize, Point3<f64>, usize, f64);

/// Nodes of more triangles than this keep an infinite slab: each level of slabs costs a pass
/// over the mesh (at 1M triangles the full set cost about 0.15 s per build), and on a 50k solid
/// rod the nodes up to this size gave all of the slabs' gain.
const SLAB_MAX_TRIANGLES: usize = 1024;

/// A slab holding a node's triangles: `lo ≤ axis · v ≤ hi` for every vertex, `axis` the unit
/// mean of their face normals (zero, with an infinite slab, when they cancel or the node is
/// large). On a curved wall it bounds a patch much closer than its box, whose corners reach
/// inside.
#[derive(Clone, Copy)]
struct Slab {
    axis: Vector3<f64>,
    lo: f64,
    hi: f64,
}

const NO_SLAB: Slab = Slab {
    axis: Vector3::new(0.0, 0.0, 0.0),
    lo: f64::NEG_INFINITY,
    hi: f64::INFINITY,
};

struct Node {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    /// Leaf: (start, count) into `order`; inner: (left, right) with count = 0.
    a: usize,
    b: usize,
    leaf: bool,
}

impl MeshDistance {
    /// Builds the acceleration structure; degenerate faces and bad indices are skipped.
    pub fn new(mesh: &Mesh) -> MeshDistance {
        let mut tris = Vec::new();
        let mut idx = Vec::new();
        for f in &mesh.faces {
            if f.iter().all(|&i| i < mesh.vertices.len()) {
                let t = [
                    mesh.vertices[f[0]],
                    mesh.vertices[f[1]],
                    mesh.vertices[f[2]],
                ];
                if (t[1] - t[0]).cross(&(t[2] - t[0])).norm() > 1e-14 {
                    tris.push(t);
                    idx.push(*f);
                }
            }
        }
        let nv = mesh.vertices.len();
        let mut vnorm = vec![Vector3::zeros(); nv];
        // lookups only (each edge's sum is accumulated in face order whatever the map)
        let mut enorm: rustc_hash::FxHashMap<(usize, usize), Vector3<f64>> =
            rustc_hash::FxHashMap::default();
        enorm.reserve(3 * tris.len() / 2 + 1);
        let mut fnorm = Vec::with_capacity(tris.len());
        for (t, f) in tris.iter().zip(&idx) {
            let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
            fnorm.push(n);
            for k in 0..3 {
                let p = t[k];
                let e1 = (t[(k + 1) % 3] - p).normalize();
                let e2 = (t[(k + 2) % 3] - p).normalize();
                let ang = e1.dot(&e2).clamp(-1.0, 1.0).acos();
                vnorm[f[k]] += n * ang;
                let (i, j) = (f[k], f[(k + 1) % 3]);
                *enorm
                    .entry((i.min(j), i.max(j)))
                    .or_insert_with(Vector3::zeros) += n;
            }
        }
        let normals = idx
            .iter()
            .zip(&fnorm)
            .map(|(f, n)| {
                let e =
                    |i: usize, j: usize| enorm.get(&(i.min(j), i.max(j))).copied().unwrap_or(*n);
                [
                    *n,
                    e(f[0], f[1]),
                    e(f[1], f[2]),
                    e(f[2], f[0]),
                    vnorm[f[0]],
                    vnorm[f[1]],
                    vnorm[f[2]],
                ]
            })
            .collect();
        // per triangle, the sum of its corners' coordinates: the split key of `build`
        let key: Vec<[f64; 3]> = tris
            .iter()
            .map(|t| std::array::from_fn(|k| t[0][k] + t[1][k] + t[2][k]))
            .collect();
        let mut md = MeshDistance {
            order: (0..tris.len()).collect(),
            tris: Vec::new(),
            pos: Vec::new(),
            slabs: Vec::new(),
            normals,
            nodes: Vec::with_capacity(key.len() / 2 + 1),
        };
        if !tris.is_empty() {
            md.build(0, tris.len(), &key, &tris);
        }
        md.pos = vec![0; tris.len()];
        for (i, &t) in md.order.iter().enumerate() {
            md.pos[t] = i as u32;
        }
        md.tris = md
            .order
            .iter()
            .map(|&t| (tris[t], md.normals[t][0]))
            .collect();
        md.slabs();
        md
    }

    /// Sets the slab of every node of at most [`SLAB_MAX_TRIANGLES`] triangles. A node's
    /// triangles are a contiguous run of `tris` (leaf order), so each node reads its run in
    /// sequence: its axis is the sum of its children's normal sums (a leaf's: of its face
    /// normals), its range the extent of its run's vertices.
    fn slabs(&mut self) {
        let n = self.nodes.len();
        self.slabs = vec![NO_SLAB; n];
        let mut run = vec![(0usize, 0usize); n];
        let mut nsum = vec![Vector3::zeros(); n];
        // children come after their parent (preorder ids): in reverse, children first
        for id in (0..n).rev() {
            let node = &self.nodes[id];
            let (range, sum) = if node.leaf {
                let range = (node.a, node.a + node.b);
                let sum = self.tris[range.0..range.1]
                    .iter()
                    .fold(Vector3::zeros(), |acc, (_, fnorm)| acc + fnorm);
                (range, sum)
            } else {
                let (l, r) = (node.a, node.b);
                ((run[l].0, run[r].1), nsum[l] + nsum[r])
            };
            run[id] = range;
            nsum[id] = sum;
            if range.1 - range.0 > SLAB_MAX_TRIANGLES {
                // a large node keeps its infinite slab (see SLAB_MAX_TRIANGLES)
                continue;
            }
            if let Some(axis) = sum.try_normalize(1e-9) {
                let (mut slo, mut shi) = (f64::INFINITY, f64::NEG_INFINITY);
                for (tri, _) in &self.tris[range.0..range.1] {
                    for p in tri {
                        let d = axis.dot(&p.coords);
                        slo = slo.min(d);
                        shi = shi.max(d);
                    }
                }
                self.slabs[id] = Slab {
                    axis,
                    lo: slo,
                    hi: shi,
                };
            }
        }
    }

    /// Triangle `t` (index as in [`Nearest`]), if there is one.
    fn tri(&self, t: usize) -> Option<&[Point3<f64>; 3]> {
        let i = *self.pos.get(t)? as usize;
        self.tris.get(i).map(|x| &x.0)
    }

    /// Builds the node of `order[start..end]` and below it; returns its index. A node of more
    /// than 4 triangles splits at the median of the key along the longest axis of its
    /// centroids (ties by triangle index), a leaf keeps its triangles in that order of its
    /// parent's axis: `select_nth_unstable` for the split, a sort only in the leaves.
    fn build(
        &mut self,
        start: usize,
        end: usize,
        key: &[[f64; 3]],
        tris: &[[Point3<f64>; 3]],
    ) -> usize {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut clo = lo;
        let mut chi = hi;
        for &t in &self.order[start..end] {
            let mut c = Vector3::zeros();
            for p in &tris[t] {
                lo = lo.inf(&p.coords);
                hi = hi.sup(&p.coords);
                c += p.coords / 3.0;
            }
            clo = clo.inf(&c);
            chi = chi.sup(&c);
        }
        let id = self.nodes.len();
        self.nodes.push(Node {
            lo,
            hi,
            a: start,
            b: end - start,
            leaf: true,
        });
        if end - start <= 4 {
            return id;
        }
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let cmp = |a: &usize, b: &usize| key[*a][axis].total_cmp(&key[*b][axis]).then(a.cmp(b));
        let mid = (start + end) / 2;
        let range = &mut self.order[start..end];
        range.select_nth_unstable_by(mid - start, cmp);
        // children that will be leaves get the order the full sort gave them
        let (left, right) = range.split_at_mut(mid - start);
        for half in [left, right] {
            if half.len() <= 4 {
                half.sort_unstable_by(cmp);
            }
        }
        let l = self.build(start, mid, key, tris);
        let r = self.build(mid, end, key, tris);
        self.nodes[id] = Node {
            lo,
            hi,
            a: l,
            b: r,
            leaf: false,
        };
        id
    }

    /// The nearest surface point to `p`: (triangle, point, region of [`closest_on_triangle`],
    /// squared distance); `None` for an empty mesh. The one BVH traversal of every query.
    pub fn nearest(&self, p: &Point3<f64>) -> Option<Nearest> {
        self.nearest_hinted(p, None)
    }

    /// [`MeshDistance::nearest`], with the search bounded from the start by the distance to
    /// triangle `hint` (the previous query's, for a nearby point), so it skips the subtrees a
    /// cold search visits before it gets that close. Same answer as without the hint: the bound
    /// is the hint's squared distance plus a relative 1e-9, so it never cuts off a triangle
    /// the cold search could return; the traversal order and the rule for taking a triangle
    /// (strictly nearer than the best so far) are unchanged, and once a triangle nearer than
    /// the bound is found both searches hold the same best.
    pub fn nearest_hinted(&self, p: &Point3<f64>, hint: Option<usize>) -> Option<Nearest> {
        self.nearest_hinted_with(p, hint, &mut Scratch::default())
    }

    /// [`MeshDistance::nearest_hinted`] with its working memory from `scratch` (the same
    /// answer; a run of queries reuses one `Scratch`).
    pub fn nearest_hinted_with(
        &self,
        p: &Point3<f64>,
        hint: Option<usize>,
        scratch: &mut Scratch,
    ) -> Option<Nearest> {
        if self.nodes.is_empty() {
            return None;
        }
        let hint_bound = hint
            .and_then(|t| self.tri(t))
            .map(|tri| (p - closest_on_triangle(p, tri).0).norm_squared() * (1.0 + 1e-9) + 1e-18)
            .filter(|b| b.is_finite())
            .unwrap_or(f64::INFINITY);
        let mut best: Option<Nearest> = None;
        let (px, py, pz) = (p.x, p.y, p.z);
        // the same sum, in the same order, as a loop over the three axes
        let box_d2 = |n: &Node| {
            let vx = (n.lo.x - px).max(px - n.hi.x).max(0.0);
            let vy = (n.lo.y - py).max(py - n.hi.y).max(0.0);
            let vz = (n.lo.z - pz).max(pz - n.hi.z).max(0.0);
            0.0 + vx * vx + vy * vy + vz * vz
        };
        // Whether a node's slab lies at least √bound from p, by a margin far above the rounding
        // of the dot products (so no triangle it holds could be taken: the node is skipped as
        // one beyond the bound by its box is; the traversal order of the others is unchanged).
        let scale = px.abs().max(py.abs()).max(pz.abs()) + 1.0;
        let slab_beyond = |n: &Slab, bound: f64| {
            let d = n.axis.dot(&p.coords);
            let out = (d - n.hi).max(n.lo - d) - 1e-9 * (scale + n.lo.abs().max(n.hi.abs()));
            out > 0.0 && out * out >= bound
        };
        // (node, its box's squared distance from p), computed once per node
        let stack = &mut scratch.stack;
        stack.clear();
        stack.push((0, box_d2(&self.nodes[0])));
        while let Some((ni, node_d2)) = stack.pop() {
            let node = &self.nodes[ni];
            let bound = best.map_or(hint_bound, |b| b.3.min(hint_bound));
            if node_d2 >= bound || slab_beyond(&self.slabs[ni], bound) {
                continue;
            }
            if node.leaf {
                let range = node.a..node.a + node.b;
                for (&t, (tri, face_n)) in self.order[range.clone()].iter().zip(&self.tris[range]) {
                    // a triangle whose plane is farther than the best so far (by a margin far
                    // above the rounding of both distances) cannot be taken: skip the closest
                    // point (inside a solid rod most wall triangles are that far)
                    if let Some(b) = best {
                        let a = tri[0];
                        let pl = face_n.dot(&(p - a));
                        if pl * pl > b.3 * (1.0 + 1e-9) + 1e-9 * (p - a).norm_squared() + 1e-18 {
                            continue;
                        }
                    }
                    let (c, region) = closest_on_triangle(p, tri);
                    let d2 = (p - c).norm_squared();
                    if best.is_none_or(|b| d2 < b.3) {
                        best = Some((t, c, region, d2));
                    }
                }
            } else {
                let (l, r) = (node.a, node.b);
                let (dl, dr) = (box_d2(&self.nodes[l]), box_d2(&self.nodes[r]));
                // a child at least the bound away would be popped only to be dropped (the
                // bound only shrinks): not pushed at all, the same traversal
                let (first, second) = if dl < dr {
                    ((r, dr), (l, dl))
                } else {
                    ((l, dl), (r, dr))
                };
                for c in [first, second] {
                    if c.1 < bound {
                        stack.push(c);
                    }
                }
            }
        }
        best
    }

    /// Signed distance of `p` from the surface (negative inside); +inf for an empty mesh.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.signed(p, self.nearest(p))
    }

    /// The signed distance of `p` given its [`MeshDistance::nearest`] answer.
    pub fn signed(&self, p: &Point3<f64>, nearest: Option<Nearest>) -> f64 {
        match nearest {
            None => f64::INFINITY,
            Some((t, c, region, d2)) => {
                let n = self.normals[t][region];
                let sign = if (p - c).dot(&n) < 0.0 { -1.0 } else { 1.0 };
                sign * d2.sqrt()
            }
        }
    }

    /// The smooth outward surface normal at the point of the surface nearest `p`: the
    /// angle-weighted vertex normals interpolated over the nearest triangle (Phong), so a
    /// faceted pipe's normal is not off by half a facet angle; `None` for an empty mesh.
    pub fn closest_normal(&self, p: &Point3<f64>) -> Option<Vector3<f64>> {
        self.normal_at(self.nearest(p)?)
    }

    /// The smooth normal at a [`MeshDistance::nearest`] answer.
    pub fn normal_at(&self, nearest: Nearest) -> Option<Vector3<f64>> {
        let (t, c, _, _) = nearest;
        let tri = self.tri(t)?;
        // barycentric coordinates of c
        let (v0, v1, v2) = (tri[1] - tri[0], tri[2] - tri[0], c - tri[0]);
        let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
        let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
        let den = d00 * d11 - d01 * d01;
        let n = &self.normals[t];
        let smooth = if den.abs() > 1e-300 {
            let v = (d11 * d20 - d01 * d21) / den;
            let w = (d00 * d21 - d01 * d20) / den;
            let u = 1.0 - v - w;
            (n[4] * u + n[5] * v + n[6] * w).try_normalize(1e-12)
        } else {
            None
        };
        smooth.or(Some(n[0]))
    }
}
