//! A first decimation of a surface far finer than the remesh needs: vertex clustering on a
//! grid (Rossignac & Borrel 1993, "Multi-resolution 3D approximations for rendering complex
//! scenes"), kept only when the result is provably a mesh the remesh can work on.
//!
//! Issue 12: on a million-triangle pipe the remesh's first pass collapsed about 250k vertices
//! edge by edge (0.27 s) and every later pass projected onto the dense surface. Clustering
//! replaces the bulk of that by one linear pass; the remesh then collapses the rest and
//! projects onto the clustered surface, whose distance from the input is about a cell's
//! sagitta (a few µm on a pipe), far below anything the contraction resolves. The refinement
//! then cuts its sections from the clustered surface as well: the centroids move by at most
//! 2 µm on the paper fixtures at a million triangles (`examples/skeleton_error`), the sections
//! cost a tenth.
//!
//! The clustered mesh is used only when it is a closed, consistently oriented 2-manifold with
//! the input's Euler characteristic, every face facing the way the input faces it comes from
//! face; otherwise [`cluster`] says no and the remesh starts from the input as before.

use nalgebra::{Point3, Vector3};
use pipeslice_geom::grid::floor_i64;
use rustc_hash::FxHashMap;

/// Rounds of merging the clusters of faces that turned over.
const MERGE_ROUNDS: usize = 8;

/// The clustered surface: vertices (the mean of each cell's input vertices) and ccw faces.
pub(crate) struct Clustered {
    pub pos: Vec<Point3<f64>>,
    pub faces: Vec<[u32; 3]>,
}

/// Clusters the closed surface (`pos`, `faces`) on a grid of `cell` mm: every vertex goes to
/// its cell's cluster (numbered in order of first vertex, placed at the mean of its vertices),
/// faces with two corners in one cluster vanish, and the two clusters of the shortest edge of
/// a face that turned over are merged (up to [`MERGE_ROUNDS`] rounds). `None` when faces still
/// turn over, or the result is not a closed oriented manifold of the same Euler
/// characteristic as the input (see the module docs).
pub(crate) fn cluster(pos: &[Point3<f64>], faces: &[[u32; 3]], cell: f64) -> Option<Clustered> {
    if !(cell.is_finite() && cell > 0.0) || faces.is_empty() {
        return None;
    }
    let chi_in = euler(pos.len(), faces)?;
    // clusters in order of their first vertex; positions summed in vertex order
    let key = |p: &Point3<f64>| {
        [
            floor_i64(p.x / cell),
            floor_i64(p.y / cell),
            floor_i64(p.z / cell),
        ]
    };
    let mut id_of: FxHashMap<[i64; 3], u32> =
        FxHashMap::with_capacity_and_hasher(pos.len() / 4 + 16, Default::default());
    let mut map = Vec::with_capacity(pos.len());
    let mut sum: Vec<(Vector3<f64>, f64)> = Vec::new();
    for p in pos {
        let next = sum.len() as u32;
        let id = *id_of.entry(key(p)).or_insert(next);
        if id == next {
            sum.push((Vector3::zeros(), 0.0));
        }
        sum[id as usize].0 += p.coords;
        sum[id as usize].1 += 1.0;
        map.push(id);
    }
    drop(id_of);
    // A face of three cluster means can turn over where two means lie close to the line
    // through the third (a sliver between cells): merge the two clusters of its shortest edge
    // and look again, a few rounds at most. Merged clusters go to the smaller id.
    let nc = sum.len();
    let mut parent: Vec<u32> = (0..nc as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            let up = parent[parent[x as usize] as usize];
            parent[x as usize] = up;
            x = up;
        }
        x
    }
    let mut cpos: Vec<Point3<f64>> = Vec::new();
    let mut out: Vec<[u32; 3]> = Vec::with_capacity(faces.len() / 4);
    let mut settled = false;
    for _round in 0..MERGE_ROUNDS {
        // means of the merged clusters (their sums added in cluster order), then faces
        let roots: Vec<u32> = (0..nc as u32).map(|c| root(&mut parent, c)).collect();
        let mut acc = vec![(Vector3::zeros(), 0.0); nc];
        for (c, &r) in roots.iter().enumerate() {
            acc[r as usize].0 += sum[c].0;
            acc[r as usize].1 += sum[c].1;
        }
        cpos = acc
            .iter()
            .map(|(s, n)| {
                if *n > 0.0 {
                    Point3::from(s / *n)
                } else {
                    Point3::origin()
                }
            })
            .collect();
        out.clear();
        let mut merges: Vec<(u32, u32)> = Vec::new();
        for t in faces {
            let c = t.map(|v| roots[map[v as usize] as usize]);
            if c[0] == c[1] || c[1] == c[2] || c[2] == c[0] {
                continue;
            }
            // the clustered face must face the way its input face does
            let n_in = (pos[t[1] as usize] - pos[t[0] as usize])
                .cross(&(pos[t[2] as usize] - pos[t[0] as usize]));
            let q = c.map(|v| cpos[v as usize]);
            if (q[1] - q[0]).cross(&(q[2] - q[0])).dot(&n_in) <= 0.0 {
                let k = (0..3)
                    .min_by(|&i, &j| {
                        let li = (q[(i + 1) % 3] - q[i]).norm_squared();
                        let lj = (q[(j + 1) % 3] - q[j]).norm_squared();
                        li.total_cmp(&lj)
                    })
                    .unwrap_or(0);
                merges.push((c[k], c[(k + 1) % 3]));
            }
            out.push(c);
        }
        if merges.is_empty() {
            settled = true;
            break;
        }
        for (a, b) in merges {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb) as usize] = ra.min(rb);
            }
        }
    }
    if !settled {
        return None;
    }
    // number the clusters left in order of their first vertex
    let mut new_id = vec![u32::MAX; nc];
    let mut kept: Vec<Point3<f64>> = Vec::new();
    for &c in &map {
        let r = root(&mut parent, c) as usize;
        if new_id[r] == u32::MAX {
            new_id[r] = kept.len() as u32;
            kept.push(cpos[r]);
        }
    }
    let cpos = kept;
    for t in &mut out {
        *t = t.map(|r| new_id[r as usize]);
    }
    // the same triangle twice (in any rotation) would be a fold the directed-edge test below
    // also catches; a face list with unused clusters would miscount the characteristic
    let mut used = vec![false; cpos.len()];
    for t in &out {
        for &v in t {
            used[v as usize] = true;
        }
    }
    if used.iter().any(|u| !u)
        || euler(cpos.len(), &out)? != chi_in
        || !manifold_fans(cpos.len(), &out)
    {
        return None;
    }
    Some(Clustered {
        pos: cpos,
        faces: out,
    })
}

/// V − E + F of a closed, consistently oriented mesh, `None` unless every directed edge occurs
/// once and its reverse once (every edge between exactly two faces, oriented alike).
fn euler(nv: usize, faces: &[[u32; 3]]) -> Option<i64> {
    let mut dir: Vec<u64> = Vec::with_capacity(3 * faces.len());
    for t in faces {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            dir.push((u64::from(a) << 32) | u64::from(b));
        }
    }
    // every directed edge once and its reverse once: the sorted edges have no repeat and are
    // the sorted reversed edges
    let mut rev: Vec<u64> = dir.iter().map(|k| k.rotate_left(32)).collect();
    crate::par::join(
        crate::par::default_threads() > 1 && dir.len() > 1 << 16,
        || rev.sort_unstable(),
        || dir.sort_unstable(),
    );
    if dir.windows(2).any(|w| w[0] == w[1]) || dir != rev {
        return None;
    }
    Some(nv as i64 - (dir.len() / 2) as i64 + faces.len() as i64)
}

/// Whether the faces around every vertex form one fan (its link one cycle): two fans meeting
/// at a vertex pass the edge test but are no manifold.
fn manifold_fans(nv: usize, faces: &[[u32; 3]]) -> bool {
    // per vertex, the link edges (b → c of each face (v, b, c)), in a compressed row
    let mut start = vec![0usize; nv + 1];
    for t in faces {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut link = vec![(0u32, 0u32); 3 * faces.len()];
    for t in faces {
        for k in 0..3 {
            let v = t[k] as usize;
            link[fill[v]] = (t[(k + 1) % 3], t[(k + 2) % 3]);
            fill[v] += 1;
        }
    }
    for v in 0..nv {
        let l = &mut link[start[v]..start[v + 1]];
        if l.len() < 3 {
            return false;
        }
        l.sort_unstable();
        // walk the cycle from the first link edge: it must come back after all of them
        let (first, mut at) = (l[0].0, l[0].1);
        let mut steps = 1;
        while at != first {
            let Ok(i) = l.binary_search_by_key(&at, |e| e.0) else {
                return false;
            };
            at = l[i].1;
            steps += 1;
            if steps > l.len() {
                return false;
            }
        }
        if steps != l.len() {
            return false;
        }
    }
    true
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A closed tube of `rings` × `around` vertices capped with fans, radius `r`, ring spacing
    /// `dz` (also the dynamic mesh's test tube).
    pub(in crate::skeleton) fn tube(
        rings: usize,
        around: usize,
        r: f64,
        dz: f64,
    ) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        let mut pos = Vec::new();
        for i in 0..rings {
            for j in 0..around {
                let th = std::f64::consts::TAU * j as f64 / around as f64;
                pos.push(Point3::new(r * th.cos(), r * th.sin(), dz * i as f64));
            }
        }
        let (cb, ct) = (pos.len() as u32, pos.len() as u32 + 1);
        pos.push(Point3::new(0.0, 0.0, 0.0));
        pos.push(Point3::new(0.0, 0.0, dz * (rings - 1) as f64));
        let at = |i: usize, j: usize| (i * around + j % around) as u32;
        let mut faces = Vec::new();
        for i in 0..rings - 1 {
            for j in 0..around {
                faces.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
                faces.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
            }
        }
        for j in 0..around {
            faces.push([cb, at(0, j + 1), at(0, j)]);
            faces.push([ct, at(rings - 1, j), at(rings - 1, j + 1)]);
        }
        (pos, faces)
    }

    #[test]
    fn a_dense_tube_clusters_to_a_closed_sphere_like_mesh_near_its_surface() {
        let (pos, faces) = tube(400, 300, 8.0, 0.25);
        assert_eq!(euler(pos.len(), &faces), Some(2));
        let c = cluster(&pos, &faces, 0.7).expect("a tube this fine clusters");
        assert!(c.faces.len() * 10 < faces.len(), "{} faces", c.faces.len());
        assert_eq!(euler(c.pos.len(), &c.faces), Some(2));
        assert!(manifold_fans(c.pos.len(), &c.faces));
        // every cluster lies within a cell of the surface (the wall, or a cap)
        for p in &c.pos {
            let wall = ((p.x * p.x + p.y * p.y).sqrt() - 8.0).abs();
            let cap = p.z.abs().min((p.z - 99.75).abs());
            assert!(wall.min(cap) < 0.7, "{p:?}");
        }
    }

    #[test]
    fn cells_as_wide_as_the_tube_are_refused() {
        let (pos, faces) = tube(40, 24, 8.0, 0.5);
        assert!(cluster(&pos, &faces, 20.0).is_none());
    }

    #[test]
    fn two_fans_at_a_vertex_are_no_manifold() {
        // two tetrahedra sharing one vertex (0): every edge between two faces, yet vertex 0's
        // faces make two fans
        let tet = |o: u32, a: u32, b: u32, c: u32| vec![[o, b, a], [o, c, b], [o, a, c], [a, b, c]];
        let mut faces = tet(0, 1, 2, 3);
        faces.extend(tet(0, 4, 5, 6));
        assert!(euler(7, &faces).is_some());
        assert!(!manifold_fans(7, &faces));
    }

    #[test]
    fn an_open_or_doubled_mesh_has_no_characteristic() {
        let (_, faces) = tube(10, 12, 8.0, 0.5);
        let n = faces.len();
        assert!(euler(122, &faces[..n - 1]).is_none());
        let mut twice = faces.clone();
        twice.push(faces[0]);
        assert!(euler(122, &twice).is_none());
    }
}
