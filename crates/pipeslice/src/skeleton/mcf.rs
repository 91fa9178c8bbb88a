//! Mean-curvature-flow contraction (Tagliasacchi, Alhashim, Olson, Zhang 2012, "Mean Curvature
//! Skeletons", section 4) and the connectivity surgery that turns the contracted mesh into a
//! skeleton graph.
//!
//! Each iteration minimises, for the new positions X (paper eq. 3),
//!
//! ‖W_L L X‖² + ‖W_H (X − X_t)‖² + ‖W_M (X − Φ)‖²
//!
//! with L the cotangent Laplacian of the current surface X_t and Φ the medial points (shrinking
//! balls along the inward normals, Ma, Bae, Choi 2012). The normal equations
//! (Lᵀ W_L² L + W_H² + W_M²) X = W_H² X_t + W_M² Φ are solved with faer's sparse Cholesky; the
//! symbolic factorisation is kept while the sparsity pattern does not change. After each solve,
//! edges shorter than the collapse length are collapsed (link condition), edges opposite an
//! obtuse angle are split, and vertices whose one-ring has become a line are fixed.

use super::dynmesh::DynMesh;
use faer::prelude::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Mat, Side};
use nalgebra::{Matrix3, Point3, Vector3};
use pipeslice_geom::grid::PointGrid;
use std::cmp::Reverse;
use std::collections::{BTreeSet, BinaryHeap};

/// Contraction parameters (CGAL's defaults where CGAL has one).
#[derive(Debug, Clone)]
pub(crate) struct McfParams {
    pub w_h: f64,
    pub w_m: f64,
    pub w_l: f64,
    pub max_angle_deg: f64,
    pub min_edge: f64,
    pub area_tol: f64,
    pub max_iter: usize,
    /// No obtuse-triangle splits once the mesh has this many vertices.
    pub max_vertices: usize,
    /// Initial shrinking-ball radius.
    pub ball_radius: f64,
}

/// Why the contraction failed.
#[derive(Debug)]
pub(crate) enum McfFailure {
    Solver(String),
}

/// The skeleton graph: node positions and undirected edges (a < b), sorted.
#[derive(Debug, Clone, Default)]
pub(crate) struct Graph {
    pub nodes: Vec<Point3<f64>>,
    pub edges: Vec<(u32, u32)>,
}

/// Medial points by shrinking balls along inward normals.
fn medial_points(m: &DynMesh, r_init: f64, cell: f64) -> Vec<Point3<f64>> {
    let live: Vec<u32> = (0..m.pos.len() as u32)
        .filter(|&v| m.v_alive[v as usize] && !m.vfaces[v as usize].is_empty())
        .collect();
    let mut slot = vec![u32::MAX; m.pos.len()];
    for (i, &v) in live.iter().enumerate() {
        slot[v as usize] = i as u32;
    }
    let live_pos: Vec<Point3<f64>> = live.iter().map(|&v| m.pos[v as usize]).collect();
    let grid = PointGrid::new(&live_pos, cell);
    let mut out = m.pos.clone();
    for v in 0..m.pos.len() {
        if !m.v_alive[v] || m.vfaces[v].is_empty() {
            continue;
        }
        let n = -m.vertex_normal(v as u32);
        let p = m.pos[v];
        let mut r = r_init;
        for _ in 0..40 {
            let c = p + n * r;
            let Some((qi, d)) = grid.nearest(&c, slot[v]) else {
                break;
            };
            let q = live[qi as usize];
            if d >= r * (1.0 - 1e-9) {
                break;
            }
            let pq = m.pos[q as usize] - p;
            let denom = 2.0 * n.dot(&pq);
            if denom <= 1e-12 {
                break;
            }
            let rn = pq.norm_squared() / denom;
            if rn >= r {
                break;
            }
            let done = (r - rn) < 1e-7 * r;
            r = rn;
            if done {
                break;
            }
        }
        out[v] = p + n * r;
    }
    out
}

struct SymCache {
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    sym: SymbolicLlt<usize>,
}

/// Contracts `m` in place; returns the number of iterations done.
/// `rest[v]` is (sum of rest positions, count) of the surface vertices that vertex v stands for
/// (for the embedding refinement of the skeleton nodes, paper section 5).
pub(crate) fn contract(
    m: &mut DynMesh,
    p: &McfParams,
    rest: &mut Vec<(Vector3<f64>, f64)>,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<usize, McfFailure> {
    let mut poles = medial_points(m, p.ball_radius, (p.ball_radius * 0.5).max(1e-6));
    let mut fixed = vec![false; m.pos.len()];
    let a0 = m.area();
    let mut prev_area = a0;
    let mut cache: Option<SymCache> = None;
    let mut iters = 0;
    for it in 0..p.max_iter {
        iters = it + 1;
        progress("skeleton: contract", it as f64 / p.max_iter as f64);
        // index of live vertices
        let mut idx = vec![u32::MAX; m.pos.len()];
        let mut live = Vec::new();
        for (v, slot) in idx.iter_mut().enumerate() {
            if m.v_alive[v] && !m.vfaces[v].is_empty() {
                *slot = live.len() as u32;
                live.push(v as u32);
            }
        }
        let n = live.len();
        if n < 4 {
            break;
        }
        // cotangent Laplacian rows
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::with_capacity(8); n];
        for (fi, t) in m.faces.iter().enumerate() {
            if !m.face_alive[fi] {
                continue;
            }
            for k in 0..3 {
                let (i, j, o) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
                let (pi, pj, po) = (m.pos[i as usize], m.pos[j as usize], m.pos[o as usize]);
                let (u, w) = (pi - po, pj - po);
                let cr = u.cross(&w).norm();
                let cot = if cr > 1e-300 {
                    (u.dot(&w) / cr).clamp(0.0, 1e2)
                } else {
                    0.0
                };
                let wij = 0.5 * cot;
                let (ii, jj) = (idx[i as usize] as usize, idx[j as usize] as usize);
                rows[ii].push((jj, wij));
                rows[jj].push((ii, wij));
            }
        }
        for (i, r) in rows.iter_mut().enumerate() {
            r.sort_unstable_by_key(|e| e.0);
            let mut merged: Vec<(usize, f64)> = Vec::with_capacity(r.len() + 1);
            let mut diag = 0.0;
            for &(c, w) in r.iter() {
                diag -= w;
                match merged.last_mut() {
                    Some(last) if last.0 == c => last.1 += w,
                    _ => merged.push((c, w)),
                }
            }
            let pos = merged.partition_point(|e| e.0 < i);
            merged.insert(pos, (i, diag));
            *r = merged;
        }
        let wl2: Vec<f64> = live
            .iter()
            .map(|&v| {
                if fixed[v as usize] {
                    0.0
                } else {
                    p.w_l * p.w_l
                }
            })
            .collect();
        let wh2: Vec<f64> = live
            .iter()
            .map(|&v| {
                if fixed[v as usize] {
                    1e8
                } else {
                    p.w_h * p.w_h
                }
            })
            .collect();
        let wm2: Vec<f64> = live
            .iter()
            .map(|&v| {
                if fixed[v as usize] {
                    0.0
                } else {
                    p.w_m * p.w_m
                }
            })
            .collect();
        // A = Lᵀ W_L² L + W_H² + W_M², upper triangle, column by column (L is symmetric)
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(n * 19);
        let mut vals = Vec::with_capacity(n * 19);
        let mut acc = vec![0.0; n];
        let mut mark = vec![false; n];
        let mut touched: Vec<usize> = Vec::with_capacity(64);
        col_ptr.push(0);
        for j in 0..n {
            touched.clear();
            for &(i, lij) in &rows[j] {
                let d = wl2[i] * lij;
                if d == 0.0 {
                    continue;
                }
                for &(k, lik) in &rows[i] {
                    if k > j {
                        break;
                    }
                    if !mark[k] {
                        mark[k] = true;
                        touched.push(k);
                    }
                    acc[k] += d * lik;
                }
            }
            if !mark[j] {
                mark[j] = true;
                touched.push(j);
            }
            acc[j] += wh2[j] + wm2[j];
            touched.sort_unstable();
            for &k in &touched {
                row_idx.push(k);
                vals.push(acc[k]);
                acc[k] = 0.0;
                mark[k] = false;
            }
            col_ptr.push(row_idx.len());
        }
        let same = cache
            .as_ref()
            .is_some_and(|c| c.col_ptr == col_ptr && c.row_idx == row_idx);
        let sym_ref = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        if !same {
            let sym = SymbolicLlt::try_new(sym_ref, Side::Upper)
                .map_err(|e| McfFailure::Solver(format!("{e:?}")))?;
            cache = Some(SymCache {
                col_ptr: col_ptr.clone(),
                row_idx: row_idx.clone(),
                sym,
            });
        }
        let Some(c) = cache.as_ref() else {
            return Err(McfFailure::Solver("no symbolic factorisation".into()));
        };
        let mat = SparseColMatRef::new(sym_ref, &vals);
        let llt = Llt::try_new_with_symbolic(c.sym.clone(), mat, Side::Upper)
            .map_err(|e| McfFailure::Solver(format!("{e:?}")))?;
        let mut rhs = Mat::<f64>::from_fn(n, 3, |r, col| {
            let v = live[r] as usize;
            wh2[r] * m.pos[v][col] + wm2[r] * poles[v][col]
        });
        llt.solve_in_place(rhs.as_mut());
        for (r, &v) in live.iter().enumerate() {
            let q = Point3::new(rhs[(r, 0)], rhs[(r, 1)], rhs[(r, 2)]);
            if q.coords.iter().all(|x| x.is_finite()) {
                m.pos[v as usize] = q;
            }
        }
        // topology
        collapse_short(m, p.min_edge, &mut fixed, rest);
        // splits keep the cotangent weights positive, but on a nearly contracted tube they
        // would multiply the vertices: allow them while the mesh has not grown too much
        if n < p.max_vertices {
            split_obtuse(m, p, &mut poles, &mut fixed, rest);
        }
        detect_degenerate(m, p.min_edge, &mut fixed);
        let area = m.area();
        if (prev_area - area).abs() < p.area_tol * a0 {
            break;
        }
        prev_area = area;
    }
    progress("skeleton: contract", 1.0);
    Ok(iters)
}

fn collapse_short(
    m: &mut DynMesh,
    min_edge: f64,
    fixed: &mut [bool],
    rest: &mut [(Vector3<f64>, f64)],
) {
    let e2 = min_edge * min_edge;
    let mut rings = super::dynmesh::Rings::default();
    for _pass in 0..10 {
        let mut count = 0;
        for (a, b) in m.edges() {
            if !m.v_alive[a as usize] || !m.v_alive[b as usize] {
                continue;
            }
            let (pa, pb) = (m.pos[a as usize], m.pos[b as usize]);
            if (pb - pa).norm_squared() >= e2 {
                continue;
            }
            let Some(ef) = m.can_collapse_in(a, b, &mut rings) else {
                continue;
            };
            let q = match (fixed[a as usize], fixed[b as usize]) {
                (true, false) => pa,
                (false, true) => pb,
                _ => Point3::from((pa.coords + pb.coords) * 0.5),
            };
            m.collapse(a, b, ef, q);
            fixed[a as usize] |= fixed[b as usize];
            let rb = rest[b as usize];
            rest[a as usize].0 += rb.0;
            rest[a as usize].1 += rb.1;
            count += 1;
        }
        if count == 0 {
            break;
        }
    }
}

fn split_obtuse(
    m: &mut DynMesh,
    p: &McfParams,
    poles: &mut Vec<Point3<f64>>,
    fixed: &mut Vec<bool>,
    rest: &mut Vec<(Vector3<f64>, f64)>,
) {
    let cos_max = p.max_angle_deg.to_radians().cos();
    for (a, b) in m.edges() {
        let Some((_, c, _, d)) = m.edge_faces(a, b) else {
            continue;
        };
        let (pa, pb) = (m.pos[a as usize], m.pos[b as usize]);
        let ab = pb - pa;
        let l2 = ab.norm_squared();
        if l2 < 4.0 * p.min_edge * p.min_edge {
            continue;
        }
        if fixed[a as usize] || fixed[b as usize] || fixed[c as usize] || fixed[d as usize] {
            continue;
        }
        let mut best: Option<f64> = None;
        for o in [c, d] {
            let po = m.pos[o as usize];
            let (u, w) = (pa - po, pb - po);
            let (lu, lw) = (u.norm(), w.norm());
            if lu <= 0.0 || lw <= 0.0 {
                continue;
            }
            if u.dot(&w) / (lu * lw) < cos_max {
                let t = (po - pa).dot(&ab) / l2;
                let height = (po - (pa + ab * t)).norm();
                if (0.05..=0.95).contains(&t) && height > p.min_edge {
                    best = Some(t);
                    break;
                }
            }
        }
        let Some(t) = best else {
            continue;
        };
        let q = pa + ab * t;
        if let Some(nv) = m.split(a, b, q) {
            let pole =
                Point3::from(poles[a as usize].coords * (1.0 - t) + poles[b as usize].coords * t);
            poles.push(pole);
            fixed.push(false);
            rest.push((Vector3::zeros(), 0.0));
            debug_assert_eq!(nv as usize + 1, poles.len());
        }
    }
}

fn detect_degenerate(m: &DynMesh, min_edge: f64, fixed: &mut [bool]) {
    let thresh = 0.1 * min_edge;
    for (v, fx) in fixed.iter_mut().enumerate().take(m.pos.len()) {
        if *fx || !m.v_alive[v] || m.vfaces[v].is_empty() {
            continue;
        }
        let nb = m.neighbours(v as u32);
        let pts: Vec<Point3<f64>> = std::iter::once(m.pos[v])
            .chain(nb.iter().map(|&w| m.pos[w as usize]))
            .collect();
        let c = pts.iter().fold(Vector3::zeros(), |s, q| s + q.coords) / pts.len() as f64;
        let mut cov = Matrix3::zeros();
        for q in &pts {
            let d = q.coords - c;
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let mut k = 0;
        for i in 1..3 {
            if eig.eigenvalues[i] > eig.eigenvalues[k] {
                k = i;
            }
        }
        let dir: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        let spread = pts
            .iter()
            .map(|q| {
                let d = q.coords - c;
                (d - dir * dir.dot(&d)).norm()
            })
            .fold(0.0, f64::max);
        if spread < thresh {
            *fx = true;
        }
    }
}

/// Connectivity surgery (Au et al. 2008, as used by Tagliasacchi et al. 2012 section 5):
/// collapse the shortest edge that still bounds a face until no face is left. Merged vertices
/// move to the centroid of the vertices they stand for.
pub(crate) fn surgery(m: &DynMesh, rest_in: &[(Vector3<f64>, f64)]) -> Graph {
    let (pos0, faces0, map0) = m.compact();
    let n = pos0.len();
    let mut pos = pos0;
    let mut weight = vec![1.0f64; n];
    let mut rest = vec![(Vector3::zeros(), 0.0); n];
    for (old, &new) in map0.iter().enumerate() {
        if new != u32::MAX {
            rest[new as usize] = rest_in[old];
        }
    }
    let mut alive = vec![true; n];
    let mut vedges: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); n];
    let mut vfaces: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); n];
    let mut faces: Vec<[u32; 3]> = faces0.clone();
    let mut face_alive = vec![true; faces.len()];
    for (fi, t) in faces0.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            vedges[a as usize].insert(b);
            vedges[b as usize].insert(a);
            vfaces[a as usize].insert(fi as u32);
        }
    }
    let key = |a: u32, b: u32, pos: &[Point3<f64>]| {
        let l = (pos[a as usize] - pos[b as usize]).norm();
        (Reverse(l.to_bits()), Reverse(a.min(b)), Reverse(a.max(b)))
    };
    let mut heap = BinaryHeap::new();
    for a in 0..n as u32 {
        for &b in &vedges[a as usize] {
            if a < b {
                heap.push(key(a, b, &pos));
            }
        }
    }
    let edge_has_face = |a: u32, b: u32, vfaces: &[BTreeSet<u32>], faces: &[[u32; 3]]| {
        vfaces[a as usize]
            .iter()
            .any(|&f| faces[f as usize].contains(&b))
    };
    while let Some((Reverse(lbits), Reverse(a), Reverse(b))) = heap.pop() {
        if !alive[a as usize] || !alive[b as usize] || !vedges[a as usize].contains(&b) {
            continue;
        }
        if (pos[a as usize] - pos[b as usize]).norm().to_bits() != lbits {
            continue;
        }
        if !edge_has_face(a, b, &vfaces, &faces) {
            continue;
        }
        // merge b into a
        let (wa, wb) = (weight[a as usize], weight[b as usize]);
        pos[a as usize] =
            Point3::from((pos[a as usize].coords * wa + pos[b as usize].coords * wb) / (wa + wb));
        weight[a as usize] = wa + wb;
        let rb = rest[b as usize];
        rest[a as usize].0 += rb.0;
        rest[a as usize].1 += rb.1;
        alive[b as usize] = false;
        let bf: Vec<u32> = vfaces[b as usize].iter().copied().collect();
        for f in bf {
            let t = faces[f as usize];
            for &w in &t {
                vfaces[w as usize].remove(&f);
            }
            if t.contains(&a) {
                face_alive[f as usize] = false;
                continue;
            }
            let nt = t.map(|w| if w == b { a } else { w });
            // duplicate of a face already at a?
            let mut s = nt;
            s.sort_unstable();
            let dup = vfaces[a as usize].iter().any(|&g| {
                let mut u = faces[g as usize];
                u.sort_unstable();
                u == s
            });
            if dup {
                face_alive[f as usize] = false;
                continue;
            }
            faces[f as usize] = nt;
            for &w in &nt {
                vfaces[w as usize].insert(f);
            }
        }
        let be: Vec<u32> = vedges[b as usize].iter().copied().collect();
        for w in be {
            vedges[w as usize].remove(&b);
            if w != a {
                vedges[w as usize].insert(a);
                vedges[a as usize].insert(w);
            }
        }
        vedges[b as usize].clear();
        vedges[a as usize].remove(&a);
        let nbrs: Vec<u32> = vedges[a as usize].iter().copied().collect();
        for w in nbrs {
            heap.push(key(a, w, &pos));
        }
        let _ = &face_alive;
    }
    let mut map = vec![u32::MAX; n];
    let mut nodes = Vec::new();
    for v in 0..n {
        if alive[v] {
            map[v] = nodes.len() as u32;
            // the paper's embedding refinement (centroid of the rest positions) is worse than
            // the contracted position on tubes whose clusters are uneven; keep the latter
            let _ = rest[v];
            nodes.push(pos[v]);
        }
    }
    let mut edges = Vec::new();
    for a in 0..n {
        if !alive[a] {
            continue;
        }
        for &b in &vedges[a] {
            if (a as u32) < b && alive[b as usize] {
                edges.push((map[a], map[b as usize]));
            }
        }
    }
    edges.sort_unstable();
    edges.dedup();
    Graph { nodes, edges }
}
