//! The surface that is contracted: the pipe's OUTER WALL closed at its ends. The faces lying in
//! the two end planes (end discs or annuli) are dropped, the connected piece of wall that carries
//! the outer boundary is kept (so the bore of a hollow pipe goes away), and its two boundary
//! loops are capped with fans. The result is a closed genus-0 surface even for hollow pipes, so
//! the contraction gives a curve, never a loop.

use crate::mesh::{EndFace, Part};
use nalgebra::Point3;
use std::collections::BTreeMap;

/// Closed outer surface of the pipe: vertices and ccw faces.
pub(crate) struct OuterSurface {
    pub pos: Vec<Point3<f64>>,
    pub faces: Vec<[u32; 3]>,
}

impl OuterSurface {
    /// Total area of the faces, mm² (in face order).
    pub fn area(&self) -> f64 {
        self.faces
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| self.pos[v as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}

fn on_end(part_pos: &[Point3<f64>], t: &[usize; 3], face: &EndFace, tol: f64) -> bool {
    let n = face.normal.into_inner();
    let all_on = t
        .iter()
        .all(|&v| ((part_pos[v] - face.centre).dot(&n)).abs() <= tol);
    if !all_on {
        return false;
    }
    let (a, b, c) = (part_pos[t[0]], part_pos[t[1]], part_pos[t[2]]);
    let fnrm = (b - a).cross(&(c - a));
    let l = fnrm.norm();
    l > 0.0 && fnrm.dot(&n) > 0.9 * l
}

/// Builds the closed outer surface. Falls back to the whole mesh when no end-face triangles are
/// found (the mesh is then used as it is).
pub(crate) fn outer_surface(part: &Part) -> OuterSurface {
    let mesh = &part.mesh;
    let pos = &mesh.vertices;
    let mut lo = Point3::new(f64::MAX, f64::MAX, f64::MAX);
    let mut hi = Point3::new(f64::MIN, f64::MIN, f64::MIN);
    for p in pos {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let diag = (hi - lo).norm().max(1e-9);
    let tol = 1e-6 * diag + 1e-9;
    let keep: Vec<bool> = if part.bottom_faces.is_empty() && part.top_faces.is_empty() {
        mesh.faces
            .iter()
            .map(|t| !on_end(pos, t, &part.bottom, tol) && !on_end(pos, t, &part.top, tol))
            .collect()
    } else {
        let mut k = vec![true; mesh.faces.len()];
        for &f in part.bottom_faces.iter().chain(&part.top_faces) {
            if let Some(x) = k.get_mut(f) {
                *x = false;
            }
        }
        k
    };
    let whole = || OuterSurface {
        pos: pos.clone(),
        faces: mesh
            .faces
            .iter()
            .map(|t| [t[0] as u32, t[1] as u32, t[2] as u32])
            .collect(),
    };
    if keep.iter().all(|k| *k) {
        return whole();
    }
    // connected components of the kept faces (through shared vertices)
    let nv = pos.len();
    let mut parent: Vec<usize> = (0..nv).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for (t, k) in mesh.faces.iter().zip(&keep) {
        if !*k {
            continue;
        }
        for e in 0..2 {
            let (ra, rb) = (find(&mut parent, t[e]), find(&mut parent, t[e + 1]));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    // the vertex nearest the bottom outer loop's first point marks the outer wall
    let Some(anchor_pt) = part.bottom.outer.first().copied() else {
        return whole();
    };
    let mut used = vec![false; nv];
    for (t, k) in mesh.faces.iter().zip(&keep) {
        if *k {
            for &v in t {
                used[v] = true;
            }
        }
    }
    let mut anchor = None;
    let mut best = f64::MAX;
    for (i, p) in pos.iter().enumerate() {
        if !used[i] {
            continue;
        }
        let d = (p - anchor_pt).norm_squared();
        if d < best {
            best = d;
            anchor = Some(i);
        }
    }
    let Some(anchor) = anchor else {
        return whole();
    };
    let root = find(&mut parent, anchor);
    // compact the kept component
    let mut map = vec![u32::MAX; nv];
    let mut out_pos = Vec::new();
    let mut out_faces = Vec::new();
    for (t, k) in mesh.faces.iter().zip(&keep) {
        if !*k || find(&mut parent, t[0]) != root {
            continue;
        }
        let mut f = [0u32; 3];
        for (slot, &v) in f.iter_mut().zip(t) {
            if map[v] == u32::MAX {
                map[v] = out_pos.len() as u32;
                out_pos.push(pos[v]);
            }
            *slot = map[v];
        }
        out_faces.push(f);
    }
    // boundary half-edges: a→b present, b→a absent; only edges between vertices that also
    // touch a dropped face can be on the boundary
    let mut touched = vec![false; out_pos.len()];
    for (t, k) in mesh.faces.iter().zip(&keep) {
        if !*k {
            for &v in t {
                if map[v] != u32::MAX {
                    touched[map[v] as usize] = true;
                }
            }
        }
    }
    let mut half: Vec<(u32, u32)> = Vec::new();
    for f in &out_faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if touched[a as usize] && touched[b as usize] {
                half.push((a, b));
            }
        }
    }
    half.sort_unstable();
    let mut next: BTreeMap<u32, u32> = BTreeMap::new();
    for &(a, b) in &half {
        if half.binary_search(&(b, a)).is_err() {
            next.insert(a, b);
        }
    }
    // chain into loops and cap each with a fan (cap faces use b→a)
    let mut visited = std::collections::BTreeSet::new();
    let starts: Vec<u32> = next.keys().copied().collect();
    for s in starts {
        if visited.contains(&s) {
            continue;
        }
        let mut lp = vec![s];
        visited.insert(s);
        let mut cur = s;
        let mut ok = false;
        while let Some(&n) = next.get(&cur) {
            if n == s {
                ok = true;
                break;
            }
            if !visited.insert(n) {
                break;
            }
            lp.push(n);
            cur = n;
        }
        if !ok || lp.len() < 3 {
            continue;
        }
        let c = lp.iter().fold(nalgebra::Vector3::zeros(), |s, &v| {
            s + out_pos[v as usize].coords
        }) / lp.len() as f64;
        let ci = out_pos.len() as u32;
        out_pos.push(Point3::from(c));
        for i in 0..lp.len() {
            let a = lp[i];
            let b = lp[(i + 1) % lp.len()];
            out_faces.push([b, a, ci]);
        }
    }
    OuterSurface {
        pos: out_pos,
        faces: out_faces,
    }
}
