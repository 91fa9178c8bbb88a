//! A small editable triangle mesh (vertex → face lists) with the local operations that isotropic
//! remeshing and mean-curvature-flow contraction need: edge collapse (with the link condition),
//! edge split and edge flip. Faces keep their counter-clockwise orientation through every
//! operation. Everything is index based and deterministic.

use nalgebra::{Point3, Vector3};

/// Scratch one-rings for [`DynMesh::can_collapse_in`], reused across calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct Rings {
    /// The ring of the edge's first vertex.
    pub a: Vec<u32>,
    /// The ring of the edge's second vertex.
    pub b: Vec<u32>,
    /// The rings of the opposite vertices, one after the other.
    other: Vec<u32>,
}

/// Editable triangle mesh. Dead faces and vertices stay in the arrays, flagged.
#[derive(Debug, Clone, Default)]
pub(crate) struct DynMesh {
    pub pos: Vec<Point3<f64>>,
    pub faces: Vec<[u32; 3]>,
    pub face_alive: Vec<bool>,
    pub vfaces: Vec<Vec<u32>>,
    pub v_alive: Vec<bool>,
}

impl DynMesh {
    /// Builds from vertices and faces (all alive).
    pub fn new(pos: Vec<Point3<f64>>, faces: Vec<[u32; 3]>) -> Self {
        let mut vfaces = vec![Vec::new(); pos.len()];
        for (fi, f) in faces.iter().enumerate() {
            for &v in f {
                vfaces[v as usize].push(fi as u32);
            }
        }
        let v_alive = vfaces.iter().map(|l| !l.is_empty()).collect();
        DynMesh {
            face_alive: vec![true; faces.len()],
            pos,
            faces,
            vfaces,
            v_alive,
        }
    }

    /// Unnormalised face normal (twice the area).
    pub fn face_normal(&self, f: u32) -> Vector3<f64> {
        let [a, b, c] = self.faces[f as usize];
        let (pa, pb, pc) = (
            self.pos[a as usize],
            self.pos[b as usize],
            self.pos[c as usize],
        );
        (pb - pa).cross(&(pc - pa))
    }

    /// Total area of the live faces.
    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .filter(|&f| self.face_alive[f])
            .map(|f| 0.5 * self.face_normal(f as u32).norm())
            .sum()
    }

    /// Area-weighted vertex normal (unit, or zero).
    pub fn vertex_normal(&self, v: u32) -> Vector3<f64> {
        let mut n = Vector3::zeros();
        for &f in &self.vfaces[v as usize] {
            n += self.face_normal(f);
        }
        let l = n.norm();
        if l > 0.0 {
            n / l
        } else {
            n
        }
    }

    /// Sorted one-ring neighbours of `v`.
    pub fn neighbours(&self, v: u32) -> Vec<u32> {
        let mut out = Vec::with_capacity(8);
        self.neighbours_into(v, &mut out);
        out
    }

    /// [`DynMesh::neighbours`] of `v` written into `out` (cleared first): no allocation once
    /// `out` is large enough, for the loops that ask for millions of rings (issue 12).
    pub fn neighbours_into(&self, v: u32, out: &mut Vec<u32>) {
        out.clear();
        for &f in &self.vfaces[v as usize] {
            for &w in &self.faces[f as usize] {
                if w != v {
                    out.push(w);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// The face where a→b appears (ccw) and the one where b→a appears, with their third vertices.
    pub fn edge_faces(&self, a: u32, b: u32) -> Option<(u32, u32, u32, u32)> {
        let mut f1 = None;
        let mut f2 = None;
        for &f in &self.vfaces[a as usize] {
            let t = self.faces[f as usize];
            for k in 0..3 {
                if t[k] == a && t[(k + 1) % 3] == b {
                    f1 = Some((f, t[(k + 2) % 3]));
                }
                if t[k] == b && t[(k + 1) % 3] == a {
                    f2 = Some((f, t[(k + 2) % 3]));
                }
            }
        }
        match (f1, f2) {
            (Some((f1, c)), Some((f2, d))) => Some((f1, c, f2, d)),
            _ => None,
        }
    }

    /// All live edges (a < b), sorted.
    pub fn edges(&self) -> Vec<(u32, u32)> {
        // (a, b) as the integer a·2³² + b: the same order, sorted with one comparison a pair
        let mut e: Vec<u64> = Vec::with_capacity(self.faces.len() * 3 / 2 + 8);
        for (fi, t) in self.faces.iter().enumerate() {
            if !self.face_alive[fi] {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a < b {
                    e.push((u64::from(a) << 32) | u64::from(b));
                }
            }
        }
        e.sort_unstable();
        e.dedup();
        e.into_iter()
            .map(|k| ((k >> 32) as u32, k as u32))
            .collect()
    }

    fn remove_vf(&mut self, v: u32, f: u32) {
        let l = &mut self.vfaces[v as usize];
        if let Some(i) = l.iter().position(|&x| x == f) {
            l.swap_remove(i);
        }
    }

    /// True when collapsing edge (a, b) keeps the mesh a manifold (link condition, closed mesh)
    /// and does not create a tetrahedron-like degenerate configuration.
    ///
    /// `rings` are scratch lists; when it gets as far as the link condition (always when it
    /// says yes) it leaves the rings of `a` and `b` in `rings.a` and `rings.b`.
    pub fn can_collapse_in(
        &self,
        a: u32,
        b: u32,
        rings: &mut Rings,
    ) -> Option<(u32, u32, u32, u32)> {
        let ef = self.edge_faces(a, b)?;
        self.neighbours_into(a, &mut rings.a);
        self.neighbours_into(b, &mut rings.b);
        let (na, nb) = (&rings.a, &rings.b);
        if na.len() <= 3 || nb.len() <= 3 {
            return None;
        }
        let mut common = 0;
        let (mut i, mut j) = (0, 0);
        while i < na.len() && j < nb.len() {
            match na[i].cmp(&nb[j]) {
                std::cmp::Ordering::Less => i += 1,
                std::cmp::Ordering::Greater => j += 1,
                std::cmp::Ordering::Equal => {
                    common += 1;
                    i += 1;
                    j += 1;
                }
            }
        }
        if common != 2 || ef.1 == ef.3 {
            return None;
        }
        // the two opposite vertices must not both have valence 3 after the collapse
        for c in [ef.1, ef.3] {
            self.neighbours_into(c, &mut rings.other);
            if rings.other.len() <= 3 {
                return None;
            }
        }
        Some(ef)
    }

    /// Collapses b into a, moving a to `p`. Call only after [`DynMesh::can_collapse_in`].
    pub fn collapse(&mut self, a: u32, b: u32, ef: (u32, u32, u32, u32), p: Point3<f64>) {
        let (f1, _, f2, _) = ef;
        for f in [f1, f2] {
            self.face_alive[f as usize] = false;
            let t = self.faces[f as usize];
            for v in t {
                self.remove_vf(v, f);
            }
        }
        let moved = std::mem::take(&mut self.vfaces[b as usize]);
        for &f in &moved {
            let t = &mut self.faces[f as usize];
            for v in t.iter_mut() {
                if *v == b {
                    *v = a;
                }
            }
            self.vfaces[a as usize].push(f);
        }
        self.v_alive[b as usize] = false;
        self.pos[a as usize] = p;
    }

    /// Faces around `a` and `b` would keep their orientation (within ~`min_cos`) if both moved to `p`.
    pub fn collapse_keeps_normals(&self, a: u32, b: u32, p: &Point3<f64>, min_cos: f64) -> bool {
        for v in [a, b] {
            for &f in &self.vfaces[v as usize] {
                let t = self.faces[f as usize];
                if t.contains(&a) && t.contains(&b) {
                    continue;
                }
                let before = self.face_normal(f);
                let q: [Point3<f64>; 3] = t.map(|w| {
                    if w == a || w == b {
                        *p
                    } else {
                        self.pos[w as usize]
                    }
                });
                let after = (q[1] - q[0]).cross(&(q[2] - q[0]));
                let (lb, la) = (before.norm(), after.norm());
                if la <= 1e-300 || lb <= 1e-300 {
                    return false;
                }
                if before.dot(&after) < min_cos * la * lb {
                    return false;
                }
            }
        }
        true
    }

    /// Splits edge (a, b) at `p`; returns the new vertex.
    pub fn split(&mut self, a: u32, b: u32, p: Point3<f64>) -> Option<u32> {
        let (f1, c, f2, d) = self.edge_faces(a, b)?;
        let m = self.pos.len() as u32;
        self.pos.push(p);
        self.v_alive.push(true);
        self.vfaces.push(Vec::new());
        let g1 = self.faces.len() as u32;
        let g2 = g1 + 1;
        self.faces[f1 as usize] = [a, m, c];
        self.faces[f2 as usize] = [b, m, d];
        self.faces.push([m, b, c]);
        self.faces.push([m, a, d]);
        self.face_alive.push(true);
        self.face_alive.push(true);
        self.remove_vf(b, f1);
        self.remove_vf(a, f2);
        self.vfaces[m as usize].extend([f1, f2, g1, g2]);
        self.vfaces[b as usize].push(g1);
        self.vfaces[c as usize].push(g1);
        self.vfaces[a as usize].push(g2);
        self.vfaces[d as usize].push(g2);
        Some(m)
    }

    /// Flips edge (a, b) to (c, d). Returns false (and does nothing) when impossible.
    pub fn flip(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, c, f2, d)) = self.edge_faces(a, b) else {
            return false;
        };
        if c == d || self.neighbours(c).contains(&d) {
            return false;
        }
        self.faces[f1 as usize] = [c, a, d];
        self.faces[f2 as usize] = [d, b, c];
        self.remove_vf(b, f1);
        self.vfaces[d as usize].push(f1);
        self.remove_vf(a, f2);
        self.vfaces[c as usize].push(f2);
        true
    }

    /// Drops the dead vertices and faces from the arrays, in place, renumbering the live ones
    /// in their order (issue 12: after the first decimation of a million-triangle input the
    /// arrays are mostly dead slots, which every later pass would walk). Order-preserving, so
    /// every later edge list, loop and tie comes out as it would have without it; each vertex
    /// keeps its face list in its order.
    pub fn drop_dead(&mut self) {
        let mut vmap = vec![u32::MAX; self.pos.len()];
        let mut nv = 0u32;
        for (i, m) in vmap.iter_mut().enumerate() {
            if self.v_alive[i] {
                *m = nv;
                nv += 1;
            }
        }
        let mut fmap = vec![u32::MAX; self.faces.len()];
        let mut nf = 0u32;
        for (i, m) in fmap.iter_mut().enumerate() {
            if self.face_alive[i] {
                *m = nf;
                nf += 1;
            }
        }
        let mut w = 0;
        for i in 0..self.pos.len() {
            if self.v_alive[i] {
                self.pos[w] = self.pos[i];
                let mut l = std::mem::take(&mut self.vfaces[i]);
                for f in &mut l {
                    *f = fmap[*f as usize];
                }
                self.vfaces[w] = l;
                w += 1;
            }
        }
        self.pos.truncate(w);
        self.vfaces.truncate(w);
        self.v_alive = vec![true; w];
        let mut w = 0;
        for i in 0..self.faces.len() {
            if self.face_alive[i] {
                self.faces[w] = self.faces[i].map(|v| vmap[v as usize]);
                w += 1;
            }
        }
        self.faces.truncate(w);
        self.face_alive = vec![true; w];
    }

    /// Renumbers to live vertices/faces only.
    pub fn compact(&self) -> (Vec<Point3<f64>>, Vec<[u32; 3]>, Vec<u32>) {
        let mut map = vec![u32::MAX; self.pos.len()];
        let mut pos = Vec::new();
        for (i, p) in self.pos.iter().enumerate() {
            if self.v_alive[i] && !self.vfaces[i].is_empty() {
                map[i] = pos.len() as u32;
                pos.push(*p);
            }
        }
        let faces = self
            .faces
            .iter()
            .enumerate()
            .filter(|(i, _)| self.face_alive[*i])
            .map(|(_, t)| [map[t[0] as usize], map[t[1] as usize], map[t[2] as usize]])
            .collect();
        (pos, faces, map)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed tube (capped with fans) of `rings` × `around` vertices.
    fn tube(rings: usize, around: usize) -> DynMesh {
        let (pos, faces) = crate::skeleton::cluster::tests::tube(rings, around, 1.0, 0.1);
        DynMesh::new(pos, faces)
    }

    /// Dropping the dead slots renumbers in order: the same live faces and positions, every
    /// vertex's face list in its order, and the same edges in the same order.
    #[test]
    fn dropping_the_dead_keeps_the_mesh_and_its_orders() {
        let mut m = tube(30, 24);
        let mut rings = Rings::default();
        let mut done = 0;
        for (a, b) in m.edges() {
            if done == 150 || !m.v_alive[a as usize] || !m.v_alive[b as usize] {
                continue;
            }
            if let Some(ef) = m.can_collapse_in(a, b, &mut rings) {
                let mid = Point3::from((m.pos[a as usize].coords + m.pos[b as usize].coords) * 0.5);
                m.collapse(a, b, ef, mid);
                done += 1;
            }
        }
        assert_eq!(done, 150);
        let vmap: Vec<u32> = {
            let mut k = 0;
            m.v_alive
                .iter()
                .map(|&a| {
                    k += u32::from(a);
                    if a {
                        k - 1
                    } else {
                        u32::MAX
                    }
                })
                .collect()
        };
        let live_faces: Vec<usize> = (0..m.faces.len()).filter(|&f| m.face_alive[f]).collect();
        let mut d = m.clone();
        d.drop_dead();
        assert!(d.v_alive.iter().all(|a| *a) && d.face_alive.iter().all(|a| *a));
        assert_eq!(d.faces.len(), live_faces.len());
        for (nf, &f) in live_faces.iter().enumerate() {
            assert_eq!(d.faces[nf], m.faces[f].map(|v| vmap[v as usize]));
        }
        let fmap = |f: u32| live_faces.binary_search(&(f as usize)).map(|i| i as u32);
        for v in (0..m.pos.len()).filter(|&v| m.v_alive[v]) {
            let nv = vmap[v] as usize;
            assert_eq!(d.pos[nv], m.pos[v]);
            let want: Vec<u32> = m.vfaces[v].iter().map(|&f| fmap(f).unwrap()).collect();
            assert_eq!(d.vfaces[nv], want);
        }
        let want: Vec<(u32, u32)> = m
            .edges()
            .iter()
            .map(|&(a, b)| (vmap[a as usize], vmap[b as usize]))
            .collect();
        assert_eq!(d.edges(), want);
        assert!((d.area() - m.area()).abs() < 1e-12);
    }
}
