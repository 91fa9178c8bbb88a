//! Isotropic remeshing to a target edge length (Botsch & Kobbelt 2004, "A remeshing approach to
//! multiresolution modeling"): split long edges, collapse short ones, flip towards valence 6,
//! tangential relaxation, projection back onto the input surface. The target length comes from
//! the pipe's size, so the cost of the contraction that follows depends on the pipe, not on the
//! tessellation of the STL file.

use super::dynmesh::{DynMesh, Rings};
use nalgebra::Point3;
use pipeslice_geom::grid::TriGrid;

/// Remeshes the closed triangle mesh (`pos`, `faces`) to edges of about `target` length.
pub(crate) fn remesh(
    pos: &[Point3<f64>],
    faces: &[[u32; 3]],
    target: f64,
    iterations: usize,
    progress: &mut dyn FnMut(&str, f64),
) -> DynMesh {
    progress("skeleton: remesh", 0.0);
    // cells of a third of the target: a relaxed vertex stays within a cell of the surface
    let grid = TriGrid::new(pos.to_vec(), faces.to_vec(), target / 3.0);
    let mut m = DynMesh::new(pos.to_vec(), faces.to_vec());
    let hi = 4.0 / 3.0 * target;
    let lo = 4.0 / 5.0 * target;
    // a dense input first loses most of its vertices: collapse before anything else
    collapse_short(&mut m, lo, hi);
    // the dead slots of that first collapse would be walked by every pass from here on (and
    // by the contraction): drop them (order-preserving, so every later pass is the same)
    m.drop_dead();
    for it in 0..iterations {
        progress("skeleton: remesh", it as f64 / iterations as f64);
        split_long(&mut m, hi);
        collapse_short(&mut m, lo, hi);
        equalize_valences(&mut m);
        relax_and_project(&mut m, &grid);
    }
    progress("skeleton: remesh", 1.0);
    m
}

fn split_long(m: &mut DynMesh, hi: f64) {
    let hi2 = hi * hi;
    for _pass in 0..8 {
        let mut changed = false;
        for (a, b) in m.edges() {
            let (pa, pb) = (m.pos[a as usize], m.pos[b as usize]);
            if (pb - pa).norm_squared() > hi2 {
                let mid = Point3::from((pa.coords + pb.coords) * 0.5);
                if m.split(a, b, mid).is_some() {
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

fn collapse_short(m: &mut DynMesh, lo: f64, hi: f64) {
    let lo2 = lo * lo;
    let hi2 = hi * hi;
    let mut rings = Rings::default();
    for _pass in 0..20 {
        let mut count = 0;
        for (a, b) in m.edges() {
            if !m.v_alive[a as usize] || !m.v_alive[b as usize] {
                continue;
            }
            let (pa, pb) = (m.pos[a as usize], m.pos[b as usize]);
            if (pb - pa).norm_squared() >= lo2 {
                continue;
            }
            let Some(ef) = m.can_collapse_in(a, b, &mut rings) else {
                continue;
            };
            let mid = Point3::from((pa.coords + pb.coords) * 0.5);
            // the rings of a and b, as can_collapse_in left them
            let long = rings
                .a
                .iter()
                .chain(&rings.b)
                .any(|&w| w != a && w != b && (m.pos[w as usize] - mid).norm_squared() > hi2);
            if long || !m.collapse_keeps_normals(a, b, &mid, 0.3) {
                continue;
            }
            m.collapse(a, b, ef, mid);
            count += 1;
        }
        if count == 0 {
            break;
        }
        // a pass that left most slots dead: drop them before the next pass lists the edges
        // (order-preserving, so the next pass is the same)
        let live = m.face_alive.iter().filter(|a| **a).count();
        if 2 * live < m.faces.len() {
            m.drop_dead();
        }
    }
}

fn equalize_valences(m: &mut DynMesh) {
    let mut val: Vec<i64> = m.vfaces.iter().map(|l| l.len() as i64).collect();
    for (a, b) in m.edges() {
        let Some((f1, c, f2, d)) = m.edge_faces(a, b) else {
            continue;
        };
        let dev = |x: i64| (x - 6) * (x - 6);
        let (va, vb, vc, vd) = (
            val[a as usize],
            val[b as usize],
            val[c as usize],
            val[d as usize],
        );
        let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
        let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
        if after >= before || va <= 4 || vb <= 4 {
            continue;
        }
        // geometric sanity: the new faces must face the way the old ones did
        let n_old = m.face_normal(f1) + m.face_normal(f2);
        let (pa, pb, pc, pd) = (
            m.pos[a as usize],
            m.pos[b as usize],
            m.pos[c as usize],
            m.pos[d as usize],
        );
        let n1 = (pa - pc).cross(&(pd - pc));
        let n2 = (pb - pd).cross(&(pc - pd));
        let ok = |n: &nalgebra::Vector3<f64>| n.dot(&n_old) > 0.5 * n.norm() * n_old.norm();
        if !ok(&n1) || !ok(&n2) {
            continue;
        }
        if m.flip(a, b) {
            val[a as usize] -= 1;
            val[b as usize] -= 1;
            val[c as usize] += 1;
            val[d as usize] += 1;
        }
    }
}

/// Vertices per parallel task of [`relax_and_project`] (fixed: the split does not depend on
/// the thread count, and neither do the positions).
const RELAX_CHUNK: usize = 128;

/// Tangential relaxation and projection (Jacobi: every vertex moves from the old positions
/// alone, so the vertices run in tasks on every core; a vertex's projection onto the input
/// surface is most of the work, about 3 µs).
fn relax_and_project(m: &mut DynMesh, grid: &TriGrid) {
    let mut new_pos = m.pos.clone();
    let mesh = &*m;
    crate::par::map_chunks_into(&mesh.pos, &mut new_pos, RELAX_CHUNK, 0, |first, _, out| {
        for (k, np) in out.iter_mut().enumerate() {
            let v = first + k;
            if !mesh.v_alive[v] || mesh.vfaces[v].is_empty() {
                continue;
            }
            let nb = mesh.neighbours(v as u32);
            if nb.is_empty() {
                continue;
            }
            let mut q = nalgebra::Vector3::zeros();
            for &w in &nb {
                q += mesh.pos[w as usize].coords;
            }
            q /= nb.len() as f64;
            let p = mesh.pos[v];
            let nrm = mesh.vertex_normal(v as u32);
            let d = q - p.coords;
            let t = d - nrm * nrm.dot(&d);
            let moved = p + t;
            *np = grid.closest(&moved).unwrap_or(moved);
        }
    });
    m.pos = new_pos;
}
