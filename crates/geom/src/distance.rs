//! Signed distance to a closed triangle mesh: a bounding-volume hierarchy for the nearest
//! triangle, angle-weighted pseudo-normals for the sign (Bærentzen & Aanæs 2005).
//!
//! A query descends the hierarchy nearer child first and skips a node whose box, or whose
//! oriented box (nodes of up to 1024 triangles: a slab along its triangles' mean normal and two
//! along tangents), lies beyond the best distance so far; skipping never changes the answer,
//! only the work.

use crate::mesh::Mesh;
use crate::query::closest_on_triangle;
use crate::{fmax, fmin};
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
    /// The root's box (lower, upper corner).
    root: [Vector3<f64>; 2],
    /// Per node (same index), its slab: apart from `nodes`, which the box tests read.
    slabs: Vec<Slab>,
    /// Per node (same index), the rest of its oriented box ([`Tangents`]): read only where the
    /// slab alone does not put the node beyond the bound.
    tangents: Vec<Tangents>,
    order: Vec<usize>,
    /// Per triangle: its mesh face (index into `Mesh::faces`) and its vertex indices.
    faces: Vec<(u32, [u32; 3])>,
}

/// A subset of a [`MeshDistance`]'s triangles (made by [`MeshDistance::subset`]), answered as a
/// [`MeshDistance`] built on a mesh of only those faces would answer: the nearest kept triangle
/// ([`MeshDistance::nearest_in`]) and the smooth normal there ([`MeshDistance::normal_at_in`]),
/// whose vertex normals sum the kept faces only. Saves building a second hierarchy for part of
/// a mesh (check's support overhang measures against the wall without the end faces).
pub struct Subset {
    /// Per triangle (index as in [`Nearest`]): kept.
    keep: Vec<bool>,
    /// Per node of the hierarchy: whether it holds a kept triangle (a node that holds none is
    /// not searched: near an end face, the wall's search met the end face's nodes first).
    node_kept: Vec<bool>,
    /// Per vertex a left-out triangle touches: (vertex, its angle-weighted normal over the kept
    /// faces), sorted by vertex. Every other vertex's normal is the full mesh's (all its faces
    /// are kept).
    vnorm: Vec<(u32, Vector3<f64>)>,
}

impl Subset {
    /// Whether the subset keeps triangle `t` (index as in [`Nearest`]).
    pub fn keeps(&self, t: usize) -> bool {
        self.keep.get(t).copied().unwrap_or(false)
    }
}

/// Reusable working memory of [`MeshDistance::nearest_hinted_with`] (its traversal stack), so
/// a run of queries allocates once.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    stack: Vec<(usize, f64)>,
}

/// The squared distance from `p` to the box `b` (lo x y z, hi x y z), as the search computes
/// it: the same sum, in the same order, as a loop over the three axes. With `fmax` it is the
/// value `f64::max` gives, for a NaN point too (0: both maxima take the 0).
#[inline(always)]
fn box_d2(p: &Point3<f64>, b: &[f64; 6]) -> f64 {
    let vx = fmax(fmax(b[0] - p.x, p.x - b[3]), 0.0);
    let vy = fmax(fmax(b[1] - p.y, p.y - b[4]), 0.0);
    let vz = fmax(fmax(b[2] - p.z, p.z - b[5]), 0.0);
    0.0 + vx * vx + vy * vy + vz * vz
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
/// inside. `lo` and `hi` are the vertices' extremes widened by 1e-9 of the larger magnitude
/// (the node's share of the margin of the search's slab test, computed once).
#[derive(Clone, Copy, Debug, PartialEq)]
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

/// The two other sides of a node's oriented box, with its [`Slab`]: slabs along unit axes `t1`
/// and `t2` orthogonal to the slab's axis and to each other, holding every vertex of the node's
/// triangles (widened as the slab is). The three slabs meet in a box around the node's patch,
/// so the squared distance from a point to that box (the sum of the squares of how far it lies
/// outside each slab) bounds the distance to every triangle in the node. Inside a solid rod a
/// patch of the wall lies far closer to its oriented box than to its axis-aligned one, whose
/// corners reach inside, or to its slab, which is unbounded along the wall: a query at depth,
/// nearly as far from a whole ring of the wall as from its nearest point, skips most of the
/// ring's nodes. `t1` is the axis of the node's longest box side, less its component along the
/// normal (the axis least along the normal where that is nearly parallel to it); `t2` their
/// cross product: orthonormal to the rounding, far below the margins of the test. Infinite
/// slabs (no test) where the node has no slab.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tangents {
    t1: Vector3<f64>,
    t2: Vector3<f64>,
    lo1: f64,
    hi1: f64,
    lo2: f64,
    hi2: f64,
}

const NO_TANGENTS: Tangents = Tangents {
    t1: Vector3::new(0.0, 0.0, 0.0),
    t2: Vector3::new(0.0, 0.0, 0.0),
    lo1: f64::NEG_INFINITY,
    hi1: f64::INFINITY,
    lo2: f64::NEG_INFINITY,
    hi2: f64::INFINITY,
};

/// Whether node `n`'s oriented box ([`Slab`] and [`Tangents`]) lies at least √bound from `p`,
/// by `margin` per side (far above the rounding of the dot products, as the slab test's): the
/// slab alone first, the tangents only where it does not decide.
#[inline(always)]
fn box_beyond(p: &Point3<f64>, n: &Slab, t: &Tangents, margin: f64, bound: f64) -> bool {
    let d = n.axis.dot(&p.coords);
    let out = fmax(d - n.hi, n.lo - d) - margin;
    if out > 0.0 && out * out >= bound {
        return true;
    }
    let out = fmax(out, 0.0);
    let d1 = t.t1.dot(&p.coords);
    let out1 = fmax(fmax(d1 - t.hi1, t.lo1 - d1) - margin, 0.0);
    let d2 = t.t2.dot(&p.coords);
    let out2 = fmax(fmax(d2 - t.hi2, t.lo2 - d2) - margin, 0.0);
    let sum = out * out + out1 * out1 + out2 * out2;
    sum > 0.0 && sum >= bound
}

/// A node of the hierarchy as it is built: its box, and its triangles or children.
struct BuildNode {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    /// Leaf: (start, count) into `order`; inner: (left, right) with count = 0.
    a: usize,
    b: usize,
    leaf: bool,
}

/// A node as the search reads it: an inner node holds its two children's boxes side by side
/// (`lo[axis][child]`, child 0 the left), so one pass computes both children's distances
/// without loading the children (a leaf's boxes are unused, zero).
#[derive(Debug, PartialEq)]
struct Node {
    lo: [[f64; 2]; 3],
    hi: [[f64; 2]; 3],
    /// Leaf: (start, count) into `order`; inner: (left, right).
    a: u32,
    b: u32,
    leaf: bool,
}

impl Node {
    /// Child `j`'s box (0 the left), as lo x y z, hi x y z.
    #[inline(always)]
    fn kid(&self, j: usize) -> [f64; 6] {
        [
            self.lo[0][j],
            self.lo[1][j],
            self.lo[2][j],
            self.hi[0][j],
            self.hi[1][j],
            self.hi[2][j],
        ]
    }

    /// The search nodes of built ones (the same ids).
    fn of(nodes: &[BuildNode]) -> Vec<Node> {
        nodes
            .iter()
            .map(|n| {
                let (mut lo, mut hi) = ([[0.0; 2]; 3], [[0.0; 2]; 3]);
                if !n.leaf {
                    for (j, c) in [n.a, n.b].into_iter().enumerate() {
                        for k in 0..3 {
                            lo[k][j] = nodes[c].lo[k];
                            hi[k][j] = nodes[c].hi[k];
                        }
                    }
                }
                Node {
                    lo,
                    hi,
                    a: n.a as u32,
                    b: n.b as u32,
                    leaf: n.leaf,
                }
            })
            .collect()
    }
}

impl MeshDistance {
    /// Builds the acceleration structure; degenerate faces and bad indices are skipped.
    pub fn new(mesh: &Mesh) -> MeshDistance {
        MeshDistance::with_threads(mesh, 1)
    }

    /// [`MeshDistance::new`], the pseudo-normals computed on a second thread beside the
    /// hierarchy when `threads` > 1 (the same structure either way: the two parts share no
    /// state until they are joined).
    pub fn with_threads(mesh: &Mesh, threads: usize) -> MeshDistance {
        let mut tris = Vec::new();
        let mut faces = Vec::new();
        for (fi, f) in mesh.faces.iter().enumerate() {
            if f.iter().all(|&i| i < mesh.vertices.len()) {
                let t = [
                    mesh.vertices[f[0]],
                    mesh.vertices[f[1]],
                    mesh.vertices[f[2]],
                ];
                if (t[1] - t[0]).cross(&(t[2] - t[0])).norm() > 1e-14 {
                    tris.push(t);
                    faces.push((fi as u32, f.map(|i| i as u32)));
                }
            }
        }
        let nv = mesh.vertices.len();
        let normals_of = || pseudo_normals(&tris, &faces, nv);
        let hierarchy_of = || {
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
                tangents: Vec::new(),
                normals: Vec::new(),
                nodes: Vec::new(),
                root: [Vector3::zeros(); 2],
                faces: Vec::new(),
            };
            let built = if tris.is_empty() {
                Vec::new()
            } else {
                md.build(&key, &tris, threads)
            };
            md.pos = vec![0; tris.len()];
            for (i, &t) in md.order.iter().enumerate() {
                md.pos[t] = i as u32;
            }
            md.tris = md
                .order
                .iter()
                .map(|&t| (tris[t], face_normal(&tris[t])))
                .collect();
            md.slabs(&built, threads);
            md.nodes = Node::of(&built);
            if let Some(r) = built.first() {
                md.root = [r.lo, r.hi];
            }
            md
        };
        let (normals, mut md) =
            crate::par::join(threads > 1 && tris.len() > 4096, normals_of, hierarchy_of);
        md.normals = normals;
        md.faces = faces;
        md
    }

    /// Sets the slab and the tangents ([`Tangents`]) of every node of at most
    /// [`SLAB_MAX_TRIANGLES`] triangles. A node's triangles are a contiguous run of `tris` (leaf
    /// order), so each node reads its run in sequence, once for its three ranges: its axis is
    /// the sum of its children's normal sums (a leaf's: of its face normals), its ranges the
    /// extents of its run's vertices along the three axes. With `threads` > 1 the root's two
    /// subtrees (ids `1..b` and `b..`, preorder) are passed on two threads: each node depends
    /// on its own subtree alone, so the values are the same.
    fn slabs(&mut self, nodes: &[BuildNode], threads: usize) {
        let n = nodes.len();
        let mut slabs = vec![NO_SLAB; n];
        let mut tangents = vec![NO_TANGENTS; n];
        let mut run = vec![(0usize, 0usize); n];
        let mut nsum = vec![Vector3::zeros(); n];
        let tris = &self.tris;
        match nodes.first() {
            Some(root) if threads > 1 && !root.leaf && n >= SPLIT_SLAB_NODES && root.a == 1 => {
                let b = root.b;
                let (slabs_l, slabs_r) = slabs[1..].split_at_mut(b - 1);
                let (tangents_l, tangents_r) = tangents[1..].split_at_mut(b - 1);
                let (run_l, run_r) = run[1..].split_at_mut(b - 1);
                let (nsum_l, nsum_r) = nsum[1..].split_at_mut(b - 1);
                crate::par::join(
                    true,
                    || slab_pass(tris, nodes, b..n, slabs_r, tangents_r, run_r, nsum_r),
                    || slab_pass(tris, nodes, 1..b, slabs_l, tangents_l, run_l, nsum_l),
                );
                slab_pass(
                    tris,
                    nodes,
                    0..1,
                    &mut slabs[..1],
                    &mut tangents[..1],
                    &mut [(run[1].0, run[b].1)],
                    &mut [nsum[1] + nsum[b]],
                );
            }
            _ => slab_pass(
                tris,
                nodes,
                0..n,
                &mut slabs,
                &mut tangents,
                &mut run,
                &mut nsum,
            ),
        }
        self.slabs = slabs;
        self.tangents = tangents;
    }

    /// Triangle `t` (index as in [`Nearest`]), if there is one.
    fn tri(&self, t: usize) -> Option<&[Point3<f64>; 3]> {
        let i = *self.pos.get(t)? as usize;
        self.tris.get(i).map(|x| &x.0)
    }

    /// Builds the hierarchy over all of `order` (see [`build_node`]); with `threads` > 1 the
    /// root's two subtrees are built on two threads, each into its own node list, and joined in
    /// the order one thread would have made them (left subtree, then right), so the structure
    /// is the same either way.
    fn build(
        &mut self,
        key: &[[f64; 3]],
        tris: &[[Point3<f64>; 3]],
        threads: usize,
    ) -> Vec<BuildNode> {
        let n = self.order.len();
        let mut nodes = Vec::with_capacity(n / 2 + 1);
        if threads <= 1 || n < 8192 {
            build_node(&mut nodes, 0, &mut self.order, 0, key, tris);
            return nodes;
        }
        let (lo, hi, clo, chi) = bounds(&self.order, tris);
        let mid = split(&mut self.order, key, clo, chi);
        let (left, right) = self.order.split_at_mut(mid);
        let (r_nodes, mut l_nodes) = crate::par::join(
            true,
            || {
                let mut r = Vec::with_capacity(right.len() / 2 + 1);
                build_node(&mut r, 0, right, mid, key, tris);
                r
            },
            || {
                let mut l = Vec::with_capacity(left.len() / 2 + 1);
                build_node(&mut l, 1, left, 0, key, tris);
                l
            },
        );
        // the root first (id 0), then the left subtree (ids from 1), then the right one
        let off = 1 + l_nodes.len();
        nodes.push(BuildNode {
            lo,
            hi,
            a: 1,
            b: off,
            leaf: false,
        });
        nodes.append(&mut l_nodes);
        nodes.extend(r_nodes.into_iter().map(|mut nd| {
            if !nd.leaf {
                nd.a += off;
                nd.b += off;
            }
            nd
        }));
        nodes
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
        self.search(p, hint, scratch, |_| true, |_| true)
    }

    /// The nearest of the triangles a [`Subset`] keeps, as [`MeshDistance::nearest_hinted_with`]
    /// finds it (the same traversal, the left-out triangles passed over); a hint the subset
    /// leaves out is not used.
    pub fn nearest_in(
        &self,
        sub: &Subset,
        p: &Point3<f64>,
        hint: Option<usize>,
        scratch: &mut Scratch,
    ) -> Option<Nearest> {
        let hint = hint.filter(|&t| sub.keeps(t));
        let node_kept = |ni: usize| sub.node_kept.get(ni).copied().unwrap_or(true);
        self.search(p, hint, scratch, |t| sub.keeps(t), node_kept)
    }

    /// The root's box as lo x y z, hi x y z.
    fn root_box(&self) -> [f64; 6] {
        let [lo, hi] = self.root;
        [lo.x, lo.y, lo.z, hi.x, hi.y, hi.z]
    }

    /// The one BVH traversal of every query: the nearest triangle `t` with `keep(t)`, the
    /// nodes `in_reach(node)` denies (they hold no such triangle) not searched.
    #[inline(always)]
    fn search(
        &self,
        p: &Point3<f64>,
        hint: Option<usize>,
        scratch: &mut Scratch,
        keep: impl Fn(usize) -> bool,
        in_reach: impl Fn(usize) -> bool,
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
        // an inner node's two children's, each lane as box_d2 computes it
        let kids_d2 = |n: &Node| -> [f64; 2] { std::array::from_fn(|j| box_d2(p, &n.kid(j))) };
        // Whether a node's oriented box lies at least √bound from p ([`box_beyond`]), by a
        // margin far above the rounding of the dot products ([`margin_at`] here, and 1e-9 of
        // the box's, in its ranges), so no triangle it holds could be taken.
        let margin = margin_at(p);
        // (node, its box's squared distance from p), computed once per node
        let stack = &mut scratch.stack;
        stack.clear();
        // The node being expanded: the root, then the nearer child of the last inner node
        // expanded while that child passes the tests (the node a stack would pop next, so the
        // same order, without its push and pop), else the next node popped that lies nearer
        // than the bound.
        let mut cur = (box_d2(p, &self.root_box()) < hint_bound).then_some(0usize);
        loop {
            let ni = match cur.take() {
                Some(ni) => ni,
                None => {
                    let bound = best.map_or(hint_bound, |b| fmin(b.3, hint_bound));
                    let mut next = None;
                    while let Some((ni, node_d2)) = stack.pop() {
                        if node_d2 < bound {
                            next = Some(ni);
                            break;
                        }
                    }
                    match next {
                        Some(ni) => ni,
                        None => break,
                    }
                }
            };
            let node = &self.nodes[ni];
            if node.leaf {
                let range = node.a as usize..(node.a + node.b) as usize;
                for (&t, (tri, face_n)) in self.order[range.clone()].iter().zip(&self.tris[range]) {
                    if !keep(t) {
                        continue;
                    }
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
                let bound = best.map_or(hint_bound, |b| fmin(b.3, hint_bound));
                let (l, r) = (node.a as usize, node.b as usize);
                let [dl, dr] = kids_d2(node);
                // the nearer child first (the right one where both are as near). A child whose
                // box or oriented box lies at least the bound away would be reached only to be
                // dropped (the bound only shrinks): it is not pushed or expanded at all. A child
                // pushed is not tested by its oriented box again when popped, though the bound
                // may have shrunk since: skipping a node only saves work, and so does testing
                // it once (half the slab tests of a query inside a solid rod were of nodes the
                // box test at the pop dropped anyway). (Written out for both children: as a
                // closure the test was not inlined, which cost more than it saved.)
                let (far, near) = if dl < dr {
                    ((r, dr), (l, dl))
                } else {
                    ((l, dl), (r, dr))
                };
                if far.1 < bound
                    && in_reach(far.0)
                    && !box_beyond(p, &self.slabs[far.0], &self.tangents[far.0], margin, bound)
                {
                    stack.push(far);
                }
                if near.1 < bound
                    && in_reach(near.0)
                    && !box_beyond(
                        p,
                        &self.slabs[near.0],
                        &self.tangents[near.0],
                        margin,
                        bound,
                    )
                {
                    cur = Some(near.0);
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
        let n = &self.normals[t];
        smooth_normal(tri, &c, [n[4], n[5], n[6]]).or(Some(n[0]))
    }

    /// The mesh face (index into the `Mesh::faces` it was built from) of triangle `t` (index as
    /// in [`Nearest`]).
    pub fn face_of(&self, t: usize) -> Option<usize> {
        self.faces.get(t).map(|f| f.0 as usize)
    }

    /// The subset of the triangles whose mesh face `keep_face` keeps (see [`Subset`]).
    pub fn subset(&self, keep_face: impl Fn(usize) -> bool) -> Subset {
        let keep: Vec<bool> = self.faces.iter().map(|f| keep_face(f.0 as usize)).collect();
        // the vertices a left-out triangle touches: their normals sum the kept faces only
        let nv = self
            .faces
            .iter()
            .flat_map(|f| f.1)
            .max()
            .map_or(0, |m| m as usize + 1);
        let mut slot = vec![u32::MAX; nv];
        let mut vnorm: Vec<(u32, Vector3<f64>)> = Vec::new();
        for (f, _) in self.faces.iter().zip(&keep).filter(|(_, k)| !**k) {
            for v in f.1 {
                if slot[v as usize] == u32::MAX {
                    slot[v as usize] = 0;
                    vnorm.push((v, Vector3::zeros()));
                }
            }
        }
        vnorm.sort_by_key(|x| x.0);
        for (i, x) in vnorm.iter().enumerate() {
            slot[x.0 as usize] = i as u32;
        }
        // in face order, as `pseudo_normals` sums them
        for (t, f) in self.faces.iter().enumerate() {
            if !keep[t] || f.1.iter().all(|&v| slot[v as usize] == u32::MAX) {
                continue;
            }
            let Some(tri) = self.tri(t) else { continue };
            let (n, ang) = corner_weights(tri);
            for k in 0..3 {
                if let Some(x) = vnorm.get_mut(slot[f.1[k] as usize] as usize) {
                    x.1 += n * ang[k];
                }
            }
        }
        // children come after their parent (preorder ids): in reverse, children first
        let mut node_kept = vec![false; self.nodes.len()];
        for ni in (0..self.nodes.len()).rev() {
            let n = &self.nodes[ni];
            node_kept[ni] = if n.leaf {
                self.order[n.a as usize..(n.a + n.b) as usize]
                    .iter()
                    .any(|&t| keep[t])
            } else {
                node_kept[n.a as usize] || node_kept[n.b as usize]
            };
        }
        Subset {
            keep,
            node_kept,
            vnorm,
        }
    }

    /// [`MeshDistance::normal_at`] with the subset's vertex normals.
    pub fn normal_at_in(&self, sub: &Subset, nearest: Nearest) -> Option<Vector3<f64>> {
        let (t, c, _, _) = nearest;
        let tri = self.tri(t)?;
        let n = &self.normals[t];
        let f = self.faces.get(t)?.1;
        let vn = |k: usize| {
            sub.vnorm
                .binary_search_by_key(&f[k], |x| x.0)
                .map_or(n[4 + k], |i| sub.vnorm[i].1)
        };
        smooth_normal(tri, &c, [vn(0), vn(1), vn(2)]).or(Some(n[0]))
    }
}

/// The vertex normals `vn` interpolated (Phong) at `c`, by its barycentric coordinates in
/// `tri`; `None` for a degenerate triangle or a zero sum.
fn smooth_normal(
    tri: &[Point3<f64>; 3],
    c: &Point3<f64>,
    vn: [Vector3<f64>; 3],
) -> Option<Vector3<f64>> {
    let (v0, v1, v2) = (tri[1] - tri[0], tri[2] - tri[0], c - tri[0]);
    let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
    let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() > 1e-300 {
        let v = (d11 * d20 - d01 * d21) / den;
        let w = (d00 * d21 - d01 * d20) / den;
        let u = 1.0 - v - w;
        (vn[0] * u + vn[1] * v + vn[2] * w).try_normalize(1e-12)
    } else {
        None
    }
}

/// The box of `order`'s triangles and the box of their centroids.
fn bounds(
    order: &[usize],
    tris: &[[Point3<f64>; 3]],
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    let mut clo = lo;
    let mut chi = hi;
    // componentwise fmin/fmax: the values `inf`/`sup` (f64::min/max) give for the finite
    // coordinates of the triangles kept, a third of the instructions
    let inf = |a: &mut Vector3<f64>, b: &Vector3<f64>| {
        for k in 0..3 {
            a[k] = fmin(b[k], a[k]);
        }
    };
    let sup = |a: &mut Vector3<f64>, b: &Vector3<f64>| {
        for k in 0..3 {
            a[k] = fmax(b[k], a[k]);
        }
    };
    for &t in order {
        let mut c = Vector3::zeros();
        for p in &tris[t] {
            inf(&mut lo, &p.coords);
            sup(&mut hi, &p.coords);
            c += p.coords / 3.0;
        }
        inf(&mut clo, &c);
        sup(&mut chi, &c);
    }
    (lo, hi, clo, chi)
}

/// Nodes below which [`MeshDistance`]'s slabs are set on one thread.
const SPLIT_SLAB_NODES: usize = 4096;

/// The slab and the tangents of the nodes `ids` (one subtree's, in preorder; a node whose
/// children lie outside `ids` is given its run and normal sum in `run[0]` and `nsum[0]`, the
/// root's case) in reverse, children first; `slabs`, `tangents`, `run` and `nsum` are the
/// entries of `ids` (see [`MeshDistance::slabs`]).
fn slab_pass(
    tris: &[([Point3<f64>; 3], Vector3<f64>)],
    nodes: &[BuildNode],
    ids: std::ops::Range<usize>,
    slabs: &mut [Slab],
    tangents: &mut [Tangents],
    run: &mut [(usize, usize)],
    nsum: &mut [Vector3<f64>],
) {
    let base = ids.start;
    let inside = |i: usize| ids.contains(&i);
    for id in ids.clone().rev() {
        let node = &nodes[id];
        let at = id - base;
        let (range, sum) = if node.leaf {
            let range = (node.a, node.a + node.b);
            let sum = tris[range.0..range.1]
                .iter()
                .fold(Vector3::zeros(), |acc, (_, fnorm)| acc + fnorm);
            (range, sum)
        } else if inside(node.a) && inside(node.b) {
            let (l, r) = (node.a - base, node.b - base);
            ((run[l].0, run[r].1), nsum[l] + nsum[r])
        } else {
            // the root of a split pass: given
            (run[at], nsum[at])
        };
        run[at] = range;
        nsum[at] = sum;
        if range.1 - range.0 > SLAB_MAX_TRIANGLES {
            // a large node keeps its infinite slab (see SLAB_MAX_TRIANGLES)
            continue;
        }
        if let Some(axis) = sum.try_normalize(1e-9) {
            let (t1, t2) = tangent_axes(&axis, &(node.hi - node.lo));
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for (tri, _) in &tris[range.0..range.1] {
                for p in tri {
                    // fmin/fmax: f64::min/max's values for these finite dot products
                    for (k, a) in [&axis, &t1, &t2].into_iter().enumerate() {
                        let d = a.dot(&p.coords);
                        lo[k] = fmin(d, lo[k]);
                        hi[k] = fmax(d, hi[k]);
                    }
                }
            }
            let widen = |k: usize| 1e-9 * fmax(lo[k].abs(), hi[k].abs());
            slabs[at] = Slab {
                axis,
                lo: lo[0] - widen(0),
                hi: hi[0] + widen(0),
            };
            tangents[at] = Tangents {
                t1,
                t2,
                lo1: lo[1] - widen(1),
                hi1: hi[1] + widen(1),
                lo2: lo[2] - widen(2),
                hi2: hi[2] + widen(2),
            };
        }
    }
}

/// The axis (0 x, 1 y, 2 z) of the largest of `ext`'s components, the first where they tie.
fn longest_axis(ext: &Vector3<f64>) -> usize {
    if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    }
}

/// The search's margin at `p`: 1e-9 of its largest coordinate plus one, far above the rounding
/// of the dot products its box tests take. The maxima are `fmax`: for numbers that are not NaN,
/// `f64::max`'s, and where p is NaN the tests' comparisons fail either way.
#[inline(always)]
fn margin_at(p: &Point3<f64>) -> f64 {
    1e-9 * (fmax(fmax(p.x.abs(), p.y.abs()), p.z.abs()) + 1.0)
}

/// The tangent axes of a node's oriented box ([`Tangents`]) whose slab is along the unit
/// `axis`, the node's box of extents `ext`: the world axis of the longest extent less its
/// component along `axis` (the world axis least along `axis` where the longest is within about
/// 25° of it), normalized, and the cross product of `axis` with it.
fn tangent_axes(axis: &Vector3<f64>, ext: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let longest = longest_axis(ext);
    let k = if axis[longest].abs() < 0.9 {
        longest
    } else {
        // |axis| = 1: its smallest component is at most 1/√3
        (0..3)
            .min_by(|&i, &j| axis[i].abs().total_cmp(&axis[j].abs()))
            .unwrap_or(0)
    };
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    // |e − (e·axis) axis|² = 1 − axis_k² ≥ 0.19
    let t1 = (e - axis * axis[k]).normalize();
    (t1, axis.cross(&t1))
}

/// Splits `order` (a node of more than 4 triangles) at the median of the key along the longest
/// axis of its centroids (ties by triangle index); a half of at most 4 triangles (a leaf to be)
/// is sorted in that order. Returns the split position.
fn split(order: &mut [usize], key: &[[f64; 3]], clo: Vector3<f64>, chi: Vector3<f64>) -> usize {
    let axis = longest_axis(&(chi - clo));
    let cmp = |a: &usize, b: &usize| key[*a][axis].total_cmp(&key[*b][axis]).then(a.cmp(b));
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, cmp);
    // children that will be leaves get the order the full sort gave them
    let (left, right) = order.split_at_mut(mid);
    for half in [left, right] {
        if half.len() <= 4 {
            half.sort_unstable_by(cmp);
        }
    }
    mid
}

/// Builds the node of `order` (the triangles at `start..start + order.len()` of the whole
/// order) and below it into `nodes`, numbering nodes from `base` (ids `base + nodes.len()`,
/// children after their parent: preorder); returns its id. A node of more than 4 triangles
/// splits as [`split`] says, into halves of `len / 2` and the rest.
fn build_node(
    nodes: &mut Vec<BuildNode>,
    base: usize,
    order: &mut [usize],
    start: usize,
    key: &[[f64; 3]],
    tris: &[[Point3<f64>; 3]],
) -> usize {
    let (lo, hi, clo, chi) = bounds(order, tris);
    let id = base + nodes.len();
    let len = order.len();
    nodes.push(BuildNode {
        lo,
        hi,
        a: start,
        b: len,
        leaf: true,
    });
    if len <= 4 {
        return id;
    }
    let half = split(order, key, clo, chi);
    let (left, right) = order.split_at_mut(half);
    let l = build_node(nodes, base, left, start, key, tris);
    let r = build_node(nodes, base, right, start + half, key, tris);
    nodes[id - base] = BuildNode {
        lo,
        hi,
        a: l,
        b: r,
        leaf: false,
    };
    id
}

/// A triangle's unit face normal (right-handed in its corner order).
fn face_normal(t: &[Point3<f64>; 3]) -> Vector3<f64> {
    (t[1] - t[0]).cross(&(t[2] - t[0])).normalize()
}

/// A triangle's unit normal and its three corner angles, rad: the weights of the angle-weighted
/// vertex normals (one expression for the full mesh's and a [`Subset`]'s, so both sums are the
/// same to the bit where they cover the same faces).
fn corner_weights(t: &[Point3<f64>; 3]) -> (Vector3<f64>, [f64; 3]) {
    let n = face_normal(t);
    let ang = std::array::from_fn(|k| {
        let p = t[k];
        let e1 = (t[(k + 1) % 3] - p).normalize();
        let e2 = (t[(k + 2) % 3] - p).normalize();
        e1.dot(&e2).clamp(-1.0, 1.0).acos()
    });
    (n, ang)
}

/// Per triangle: face normal, 3 edge pseudo-normals (edges 01, 12, 20: the sum of the normals
/// of the faces sharing the edge, in face order), 3 angle-weighted vertex normals.
///
/// The edges are found without a hash map: every half-edge is filed under its lower vertex
/// (a compressed row per vertex, filled in face order), and an edge's faces are the entries of
/// its lower vertex's row with the same upper vertex, summed in that order.
fn pseudo_normals(
    tris: &[[Point3<f64>; 3]],
    faces: &[(u32, [u32; 3])],
    nv: usize,
) -> Vec<[Vector3<f64>; 7]> {
    let mut vnorm = vec![Vector3::zeros(); nv];
    let mut fnorm = Vec::with_capacity(tris.len());
    // row starts per lower vertex
    let mut start = vec![0u32; nv + 1];
    for (t, (_, f)) in tris.iter().zip(faces) {
        let (n, ang) = corner_weights(t);
        fnorm.push(n);
        for k in 0..3 {
            vnorm[f[k] as usize] += n * ang[k];
            let lo = f[k].min(f[(k + 1) % 3]) as usize;
            start[lo + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    // (upper vertex, triangle) per half-edge, each row in face order
    let mut fill = start.clone();
    let mut rows = vec![(0u32, 0u32); 3 * faces.len()];
    for (t, (_, f)) in faces.iter().enumerate() {
        for k in 0..3 {
            let (i, j) = (f[k], f[(k + 1) % 3]);
            let lo = i.min(j) as usize;
            let slot = &mut fill[lo];
            rows[*slot as usize] = (i.max(j), t as u32);
            *slot += 1;
        }
    }
    let edge = |i: u32, j: u32| -> Vector3<f64> {
        let (lo, hi) = (i.min(j) as usize, i.max(j));
        rows[start[lo] as usize..start[lo + 1] as usize]
            .iter()
            .filter(|r| r.0 == hi)
            .fold(Vector3::zeros(), |acc, r| acc + fnorm[r.1 as usize])
    };
    faces
        .iter()
        .zip(&fnorm)
        .map(|((_, f), n)| {
            [
                *n,
                edge(f[0], f[1]),
                edge(f[1], f[2]),
                edge(f[2], f[0]),
                vnorm[f[0] as usize],
                vnorm[f[1] as usize],
                vnorm[f[2] as usize],
            ]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    /// A closed cylinder (radius 5, height 20, `n` facets round, `m` rings), caps as fans from
    /// their centres (the last 2n faces), outward winding.
    fn cylinder(n: usize, m: usize) -> Mesh {
        let mut vertices = Vec::new();
        for j in 0..=m {
            for i in 0..n {
                let t = i as f64 * std::f64::consts::TAU / n as f64;
                vertices.push(Point3::new(
                    5.0 * t.cos(),
                    5.0 * t.sin(),
                    20.0 * j as f64 / m as f64,
                ));
            }
        }
        let mut faces = Vec::new();
        for j in 0..m {
            for i in 0..n {
                let (a, b) = (j * n + i, j * n + (i + 1) % n);
                faces.push([a, b, b + n]);
                faces.push([a, b + n, a + n]);
            }
        }
        let (bot, top) = (vertices.len(), vertices.len() + 1);
        vertices.push(Point3::new(0.0, 0.0, 0.0));
        vertices.push(Point3::new(0.0, 0.0, 20.0));
        for i in 0..n {
            faces.push([bot, (i + 1) % n, i]);
            faces.push([top, m * n + i, m * n + (i + 1) % n]);
        }
        Mesh { vertices, faces }
    }

    fn runner() -> TestRunner {
        TestRunner::new_with_rng(
            Config::with_cases(64),
            TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]),
        )
    }

    /// Per node, the range of `tris` (leaf order) its triangles take.
    fn node_ranges(md: &MeshDistance) -> Vec<(usize, usize)> {
        let mut r = vec![(0, 0); md.nodes.len()];
        // children come after their parent: in reverse, children first
        for ni in (0..md.nodes.len()).rev() {
            let n = &md.nodes[ni];
            let (a, b) = (n.a as usize, n.b as usize);
            r[ni] = if n.leaf { (a, a + b) } else { (r[a].0, r[b].1) };
        }
        r
    }

    /// The least squared distance from `p` to the triangles `tris[a..b]`.
    fn least_d2(md: &MeshDistance, p: &Point3<f64>, (a, b): (usize, usize)) -> f64 {
        md.tris[a..b]
            .iter()
            .map(|(t, _)| (p - closest_on_triangle(p, t).0).norm_squared())
            .fold(f64::INFINITY, f64::min)
    }

    /// Where the cylinders' tests draw `(x, y, z)`: a box around and inside both test
    /// cylinders (radius 5, 0 ≤ z ≤ 20), 3 mm past their walls and end faces.
    fn around_cylinders() -> (
        std::ops::Range<f64>,
        std::ops::Range<f64>,
        std::ops::Range<f64>,
    ) {
        (-8.0..8.0, -8.0..8.0, -3.0..23.0)
    }

    /// The test points of kind `kind` (0..4) of a cylinder's tests: `(x, y, z)` anywhere, the
    /// mesh's vertex `v` (where the faces sharing it tie exactly), the axis at height `z`
    /// (where every facet round is nearly as near), and 0.01 × `(x, y, z)` off vertex `v`.
    fn test_point(mesh: &Mesh, (x, y, z): (f64, f64, f64), kind: usize, v: usize) -> Point3<f64> {
        match kind {
            0 => Point3::new(x, y, z),
            1 => mesh.vertices[v],
            2 => Point3::new(0.0, 0.0, z),
            _ => mesh.vertices[v] + Vector3::new(x, y, z) * 0.01,
        }
    }

    /// Every node's oriented box holds its triangles: at no point does [`box_beyond`] put a node
    /// beyond a bound its nearest triangle lies within, for any node of two cylinders and
    /// points anywhere around and inside them, on their axes, at and near their vertices.
    #[test]
    fn an_oriented_box_never_puts_a_triangle_within_the_bound_beyond_it() {
        for mesh in [cylinder(24, 6), cylinder(64, 24)] {
            let md = MeshDistance::new(&mesh);
            let ranges = node_ranges(&md);
            assert!(md.tangents.iter().any(|t| t.t1 != Vector3::zeros()));
            let nv = mesh.vertices.len();
            runner()
                .run(&(around_cylinders(), 0..4usize, 0..nv), |(xyz, kind, v)| {
                    let p = test_point(&mesh, xyz, kind, v);
                    for (ni, &range) in ranges.iter().enumerate() {
                        let m = least_d2(&md, &p, range);
                        let bound = m * (1.0 + 1e-12) + 1e-15;
                        let (slab, tangents) = (&md.slabs[ni], &md.tangents[ni]);
                        prop_assert!(
                            !box_beyond(&p, slab, tangents, margin_at(&p), bound),
                            "node {} puts its nearest triangle ({}) beyond it at {}",
                            ni,
                            m.sqrt(),
                            p
                        );
                    }
                    Ok(())
                })
                .unwrap();
        }
    }

    /// The tangents decide where the slab alone does not: near the axis of a cylinder (every
    /// facet round nearly as near as the nearest), many nodes whose slabs lie within the
    /// nearest distance lie beyond it by their oriented boxes, so the search skips them.
    #[test]
    fn the_tangents_rule_out_nodes_their_slabs_keep() {
        let mesh = cylinder(64, 24);
        let md = MeshDistance::new(&mesh);
        let p = Point3::new(0.5, 0.3, 9.0);
        let best = least_d2(&md, &p, (0, md.tris.len()));
        let (mut slab_keeps, mut box_drops) = (0, 0);
        for ni in 0..md.nodes.len() {
            let slab = &md.slabs[ni];
            if box_beyond(&p, slab, &NO_TANGENTS, margin_at(&p), best) {
                continue;
            }
            slab_keeps += 1;
            if box_beyond(&p, slab, &md.tangents[ni], margin_at(&p), best) {
                box_drops += 1;
            }
        }
        assert!(
            box_drops * 2 > slab_keeps,
            "of {slab_keeps} nodes the slabs keep, the oriented boxes drop {box_drops}"
        );
    }

    /// `box_d2` by `fmax` is the sum by `f64::max` it replaced, bit for bit, for points and
    /// boxes of any sign, infinite points and NaN points.
    #[test]
    fn box_distance_is_the_f64_max_sum() {
        let by_max = |p: &Point3<f64>, b: &[f64; 6]| {
            let v = |k: usize| (b[k] - p[k]).max(p[k] - b[k + 3]).max(0.0);
            let (vx, vy, vz) = (v(0), v(1), v(2));
            0.0 + vx * vx + vy * vy + vz * vz
        };
        let special = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -0.0];
        runner()
            .run(
                &(
                    proptest::array::uniform3(-10.0..10.0f64),
                    proptest::array::uniform3(-10.0..10.0f64),
                    proptest::array::uniform3(0.0..5.0f64),
                    0..8usize,
                ),
                |(p, lo, ext, sp)| {
                    let mut p = Point3::from(p);
                    if sp < special.len() {
                        p[sp % 3] = special[sp];
                    }
                    let b = [
                        lo[0],
                        lo[1],
                        lo[2],
                        lo[0] + ext[0],
                        lo[1] + ext[1],
                        lo[2] + ext[2],
                    ];
                    prop_assert_eq!(box_d2(&p, &b).to_bits(), by_max(&p, &b).to_bits());
                    Ok(())
                },
            )
            .unwrap();
        for (a, b) in [
            (1.0, 2.0),
            (2.0, 1.0),
            (-0.0, 0.0),
            (f64::INFINITY, 3.0),
            (f64::NAN, 1.0),
        ] {
            assert_eq!(fmax(a, b), a.max(b));
            assert_eq!(fmin(a, b), a.min(b));
        }
    }

    /// The first triangle `keep` keeps, in the hierarchy's order (the nearer child first, the
    /// right one where both are as near), among those at the least squared distance from `p`:
    /// every triangle visited, nothing skipped. What the search must answer, whatever its
    /// bounds, slabs, plane tests and hints skip on the way.
    fn in_order_nearest(
        md: &MeshDistance,
        p: &Point3<f64>,
        keep: impl Fn(usize) -> bool,
    ) -> Option<Nearest> {
        let mut best: Option<Nearest> = None;
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &md.nodes[ni];
            let (a, b) = (n.a as usize, n.b as usize);
            if n.leaf {
                for i in a..a + b {
                    let t = md.order[i];
                    if keep(t) {
                        let (c, region) = closest_on_triangle(p, &md.tris[i].0);
                        let d2 = (p - c).norm_squared();
                        if best.is_none_or(|x| d2 < x.3) {
                            best = Some((t, c, region, d2));
                        }
                    }
                }
            } else if box_d2(p, &n.kid(0)) < box_d2(p, &n.kid(1)) {
                stack.extend([b, a]);
            } else {
                stack.extend([a, b]);
            }
        }
        best
    }

    /// The search's answer is [`in_order_nearest`]'s, bit for bit, with or without a hint (any
    /// triangle), of the whole mesh and of a subset: on a mesh small enough for a slab at every
    /// node and on one with slabless nodes at the top; for points anywhere, on the axis (where
    /// every facet round is nearly as near) and at the vertices (where the faces sharing one tie
    /// exactly).
    #[test]
    fn the_search_answers_the_first_nearest_in_the_hierarchys_order() {
        let bits = |n: Option<Nearest>| n.map(|n| (n.0, n.1.map(f64::to_bits), n.2, n.3.to_bits()));
        for mesh in [cylinder(24, 6), cylinder(64, 24)] {
            let md = MeshDistance::new(&mesh);
            let walls = mesh.faces.len() - 2 * if mesh.faces.len() > 1000 { 64 } else { 24 };
            let sub = md.subset(|f| f < walls);
            let nt = mesh.faces.len();
            let nv = mesh.vertices.len();
            runner()
                .run(
                    &(
                        around_cylinders(),
                        0..4usize,
                        0..nv,
                        proptest::option::of(0..nt),
                    ),
                    |(xyz, kind, v, hint)| {
                        let p = test_point(&mesh, xyz, kind, v);
                        let mut scratch = Scratch::default();
                        let want = bits(in_order_nearest(&md, &p, |_| true));
                        prop_assert_eq!(bits(md.nearest(&p)), want);
                        prop_assert_eq!(bits(md.nearest_hinted_with(&p, hint, &mut scratch)), want);
                        let want_in = bits(in_order_nearest(&md, &p, |t| sub.keeps(t)));
                        prop_assert_eq!(bits(md.nearest_in(&sub, &p, hint, &mut scratch)), want_in);
                        Ok(())
                    },
                )
                .unwrap();
        }
    }

    #[test]
    fn two_threads_build_the_same_structure() {
        // above the sizes a two-thread build splits at
        let mesh = cylinder(128, 40);
        assert!(mesh.faces.len() > 8192);
        let (one, two) = (
            MeshDistance::new(&mesh),
            MeshDistance::with_threads(&mesh, 2),
        );
        assert_eq!(one.order, two.order);
        assert_eq!(one.pos, two.pos);
        assert_eq!(one.nodes, two.nodes);
        assert_eq!(one.root, two.root);
        // the slabs and tangents too, passed on two threads above SPLIT_SLAB_NODES nodes
        assert!(one.nodes.len() >= SPLIT_SLAB_NODES);
        assert_eq!(one.slabs, two.slabs);
        assert_eq!(one.tangents, two.tangents);
        for (a, b) in one.normals.iter().zip(&two.normals) {
            assert_eq!(a, b);
        }
        runner()
            .run(&around_cylinders(), |(x, y, z)| {
                let p = Point3::new(x, y, z);
                let (a, b) = (one.nearest(&p), two.nearest(&p));
                prop_assert_eq!(a.map(|n| (n.0, n.2, n.3)), b.map(|n| (n.0, n.2, n.3)));
                prop_assert_eq!(one.signed_distance(&p), two.signed_distance(&p));
                prop_assert_eq!(one.closest_normal(&p), two.closest_normal(&p));
                Ok(())
            })
            .unwrap();
    }

    /// A subset answers as a structure built on the kept faces alone: the same nearest point
    /// and distance, the same smooth normal (the rim's vertex normals without the caps).
    #[test]
    fn a_subset_answers_as_the_mesh_of_its_faces() {
        let mesh = cylinder(96, 40);
        let walls = 2 * 96 * 40;
        let wall = Mesh {
            vertices: mesh.vertices.clone(),
            faces: mesh.faces[..walls].to_vec(),
        };
        let full = MeshDistance::new(&mesh);
        let sub = full.subset(|f| f < walls);
        let alone = MeshDistance::new(&wall);
        let mut scratch = Scratch::default();
        runner()
            .run(&around_cylinders(), |(x, y, z)| {
                let p = Point3::new(x, y, z);
                let a = full
                    .nearest_in(&sub, &p, None, &mut Scratch::default())
                    .unwrap();
                let b = alone.nearest(&p).unwrap();
                // the same face (indices agree: the wall faces come first in both), or
                // where the point is on an edge or a corner, one of the faces sharing it
                if a.2 == 0 || b.2 == 0 {
                    prop_assert_eq!(full.face_of(a.0), alone.face_of(b.0));
                }
                prop_assert!((a.3 - b.3).abs() <= 1e-12 * (1.0 + b.3));
                prop_assert!((a.1 - b.1).norm() < 1e-9);
                let (na, nb) = (
                    full.normal_at_in(&sub, a).unwrap(),
                    alone.normal_at(b).unwrap(),
                );
                prop_assert!((na - nb).norm() < 1e-9, "{:?} {:?}", na, nb);
                if full.face_of(a.0) == alone.face_of(b.0) {
                    prop_assert_eq!(na, nb);
                }
                Ok(())
            })
            .unwrap();
        // near a rim the wall's normal is horizontal, the full mesh's leans toward the cap
        let p = Point3::new(5.2, 0.0, 19.99);
        let a = full.nearest_in(&sub, &p, None, &mut scratch).unwrap();
        let n = full.normal_at_in(&sub, a).unwrap();
        assert!(n.z.abs() < 1e-6, "{n:?}");
        let leaning = full.normal_at(a).unwrap();
        assert!(leaning.z > 0.1, "{leaning:?}");
        // a cap's triangle is never the subset's answer, even with it as the hint
        let cap = (0..full.faces.len()).find(|&t| !sub.keeps(t)).unwrap();
        let on_cap = Point3::new(0.0, 0.0, 20.5);
        let a = full
            .nearest_in(&sub, &on_cap, Some(cap), &mut scratch)
            .unwrap();
        assert!(sub.keeps(a.0));
        assert!(!sub.keeps(full.nearest(&on_cap).unwrap().0));
    }
}
