//! Steps 5–7 and 9: edge adjacency (refusing non-manifold edges), connected bodies, consistent
//! winding, boundary loops, and the refusal of several bodies.

use super::*;

/// For each face and each edge k (from corner k to k+1), the neighbouring face, if any.
pub(super) type Adjacency = Vec<[Option<usize>; 3]>;

/// The adjacency of `mesh`, or [`MeshError::NonManifold`] for edges shared by more than two
/// faces. Found through the vertex stars ([`adjacency_by_stars`]) when it can, else by sorting
/// every edge (which also names the non-manifold edges the error reports).
pub(super) fn adjacency(mesh: &Mesh) -> Result<Adjacency, MeshError> {
    match adjacency_by_stars(mesh) {
        Some(adj) => Ok(adj),
        None => adjacency_sorted(mesh),
    }
}

/// Faces below this count get their adjacency on one thread.
const PARALLEL_FACES: usize = 1 << 14;

/// The adjacency through the vertex stars: across edge (a, b) of a face lies the one other face
/// that holds both a and b (a triangle with distinct corners uses the edge between any two of
/// them), looked for among the faces around whichever of a and b has fewer. `None` when a face
/// has repeated or out-of-range corners or an edge has three faces or more: then
/// [`adjacency_sorted`] decides (and names the edges). Where it gives an adjacency it is
/// [`adjacency_sorted`]'s, entry for entry, without sorting three entries per face (issue 12:
/// that sort and its copies were about a tenth of reading a 1M-triangle pipe); the faces are
/// split among [`crate::par::default_threads`] threads, which only write their own rows.
pub(super) fn adjacency_by_stars(mesh: &Mesh) -> Option<Adjacency> {
    let faces = &mesh.faces;
    let nv = mesh.vertices.len();
    if faces
        .iter()
        .any(|f| f[0] == f[1] || f[1] == f[2] || f[0] == f[2] || f.iter().any(|&v| v >= nv))
    {
        return None;
    }
    // faces around each vertex, ascending (a counting sort)
    let mut start = vec![0usize; nv + 1];
    for f in faces {
        for &v in f {
            start[v + 1] += 1;
        }
    }
    for i in 0..nv {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut star = vec![0usize; 3 * faces.len()];
    for (fi, f) in faces.iter().enumerate() {
        for &v in f {
            star[fill[v]] = fi;
            fill[v] += 1;
        }
    }
    drop(fill);
    let rows = |first: usize, out: &mut [[Option<usize>; 3]]| -> bool {
        for (i, row) in out.iter_mut().enumerate() {
            let fi = first + i;
            let f = faces[fi];
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                let (s, o) = if start[a + 1] - start[a] <= start[b + 1] - start[b] {
                    (a, b)
                } else {
                    (b, a)
                };
                let mut found = None;
                for &g in &star[start[s]..start[s + 1]] {
                    if g != fi && faces[g].contains(&o) {
                        if found.is_some() {
                            return false;
                        }
                        found = Some(g);
                    }
                }
                row[k] = found;
            }
        }
        true
    };
    let mut adj: Adjacency = vec![[None; 3]; faces.len()];
    let threads = if faces.len() < PARALLEL_FACES {
        1
    } else {
        crate::par::default_threads()
    };
    let ok = if threads <= 1 {
        rows(0, &mut adj)
    } else {
        let per = faces.len().div_ceil(threads);
        std::thread::scope(|sc| {
            let handles: Vec<_> = adj
                .chunks_mut(per)
                .enumerate()
                .map(|(c, chunk)| {
                    let rows = &rows;
                    sc.spawn(move || rows(c * per, chunk))
                })
                .collect();
            // a worker that panicked counts as a failure: the sorted path then decides
            // (every handle joined, none left for the scope to find panicked)
            let joined: Vec<bool> = handles
                .into_iter()
                .map(|h| h.join().unwrap_or(false))
                .collect();
            joined.into_iter().all(|ok| ok)
        })
    };
    ok.then_some(adj)
}

/// The adjacency by sorting every edge (see [`adjacency`]).
pub(super) fn adjacency_sorted(mesh: &Mesh) -> Result<Adjacency, MeshError> {
    let mut edges: Vec<(usize, usize, usize, u8)> = Vec::with_capacity(3 * mesh.faces.len());
    for (fi, f) in mesh.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = ekey(f[k], f[(k + 1) % 3]);
            edges.push((a, b, fi, k as u8));
        }
    }
    let edges = sort_by_vertex(&edges, |e| e.0);
    let mut adj = vec![[None; 3]; mesh.faces.len()];
    let mut bad = 0usize;
    let mut first: Option<(usize, usize, usize)> = None;
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
            j += 1;
        }
        match j - i {
            1 => {}
            2 => {
                let (f0, k0) = (edges[i].2, edges[i].3 as usize);
                let (f1, k1) = (edges[i + 1].2, edges[i + 1].3 as usize);
                adj[f0][k0] = Some(f1);
                adj[f1][k1] = Some(f0);
            }
            n => {
                bad += 1;
                if first.is_none() {
                    first = Some((edges[i].0, edges[i].1, n));
                }
            }
        }
        i = j;
    }
    if let Some((a, b, n)) = first {
        return Err(MeshError::NonManifold {
            edges: bad,
            faces: n,
            at: nalgebra::center(&mesh.vertices[a], &mesh.vertices[b]),
        });
    }
    Ok(adj)
}

/// Reverses face `f`'s winding (corners 1 and 2 swapped) and keeps `adj` the adjacency of the
/// mesh: the new edge 0 (corner 0 → 2) is the old edge 2, edge 1 stays, the new edge 2 is the
/// old edge 0. The neighbours' rows name faces, not edges, so they stay as they are.
pub(super) fn flip_face(mesh: &mut Mesh, adj: &mut Adjacency, f: usize) {
    mesh.faces[f].swap(1, 2);
    adj[f].swap(0, 2);
}

/// Does face `g` traverse the edge (a→b) in the same direction?
pub(super) fn same_direction(g: &[usize; 3], a: usize, b: usize) -> bool {
    (0..3).any(|k| g[k] == a && g[(k + 1) % 3] == b)
}

pub(super) fn components(mesh: &Mesh, adj: &Adjacency) -> (Vec<usize>, usize) {
    let n = mesh.faces.len();
    let mut comp = vec![usize::MAX; n];
    let mut nc = 0;
    for s in 0..n {
        if comp[s] != usize::MAX {
            continue;
        }
        comp[s] = nc;
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            for g in adj[f].iter().flatten() {
                if comp[*g] == usize::MAX {
                    comp[*g] = nc;
                    q.push_back(*g);
                }
            }
        }
        nc += 1;
    }
    (comp, nc)
}

/// Makes the winding consistent inside each body (flipping the minority), returns components.
pub(super) fn orient(
    mesh: &mut Mesh,
    adj: &mut Adjacency,
    warnings: &mut Vec<String>,
) -> Result<(Vec<usize>, usize), MeshError> {
    let n = mesh.faces.len();
    let mut comp = vec![usize::MAX; n];
    let mut flip = vec![false; n];
    let mut nc = 0;
    let mut flipped = 0usize;
    for s in 0..n {
        if comp[s] != usize::MAX {
            continue;
        }
        comp[s] = nc;
        let mut members = vec![s];
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            let ff = mesh.faces[f];
            for k in 0..3 {
                let Some(g) = adj[f][k] else { continue };
                let same = same_direction(&mesh.faces[g], ff[k], ff[(k + 1) % 3]);
                let want = flip[f] ^ same;
                if comp[g] == usize::MAX {
                    comp[g] = nc;
                    flip[g] = want;
                    members.push(g);
                    q.push_back(g);
                } else if flip[g] != want {
                    return Err(MeshError::NonOrientable {
                        at: nalgebra::center(
                            &mesh.vertices[ff[k]],
                            &mesh.vertices[ff[(k + 1) % 3]],
                        ),
                    });
                }
            }
        }
        let k = members.iter().filter(|&&f| flip[f]).count();
        if 2 * k > members.len() {
            for &f in &members {
                flip[f] = !flip[f];
            }
        }
        flipped += k.min(members.len() - k);
        nc += 1;
    }
    if flipped > 0 {
        for (f, fl) in flip.iter().enumerate() {
            if *fl {
                flip_face(mesh, adj, f);
            }
        }
        warnings.push(format!(
            "{flipped} face(s) had a winding inconsistent with their neighbours; flipped"
        ));
    }
    Ok((comp, nc))
}

pub(super) fn face_centre(mesh: &Mesh, faces: &[usize]) -> Point3<f64> {
    let mut s = Vector3::zeros();
    for &f in faces {
        for &v in &mesh.faces[f] {
            s += mesh.vertices[v].coords;
        }
    }
    Point3::from(s / (3.0 * faces.len().max(1) as f64))
}

/// Boundary loops as vertex sequences whose edges (v_i → v_i+1) are the reverses of the
/// boundary half-edges, i.e. the edges a filling triangle needs.
pub(super) fn boundary_loops(mesh: &Mesh, adj: &Adjacency) -> Vec<Vec<usize>> {
    let mut next: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (f, nb) in adj.iter().enumerate() {
        for (k, n) in nb.iter().enumerate() {
            if n.is_none() {
                let (a, b) = (mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]);
                next.entry(b).or_default().push(a);
            }
        }
    }
    for l in next.values_mut() {
        l.sort_unstable_by(|x, y| y.cmp(x));
    }
    let mut loops = Vec::new();
    let starts: Vec<usize> = next.keys().copied().collect();
    for start in starts {
        while next.get(&start).is_some_and(|l| !l.is_empty()) {
            let mut lp = vec![start];
            let mut cur = start;
            while let Some(nx) = next.get_mut(&cur).and_then(|l| l.pop()) {
                if nx == start {
                    break;
                }
                lp.push(nx);
                cur = nx;
            }
            loops.push(lp);
        }
    }
    loops
}

pub(super) fn several_bodies(mesh: &Mesh, comp: &[usize], ncomp: usize) -> MeshError {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); ncomp];
    for (f, &c) in comp.iter().enumerate() {
        members[c].push(f);
    }
    let boxes: Vec<(Point3<f64>, Point3<f64>)> = members
        .iter()
        .map(|m| {
            bbox_of(
                m.iter()
                    .flat_map(|&f| mesh.faces[f].iter().map(|&v| &mesh.vertices[v])),
            )
            .unwrap_or((Point3::origin(), Point3::origin()))
        })
        .collect();
    let overlap = |a: usize, b: usize| {
        let (la, ha) = boxes[a];
        let (lb, hb) = boxes[b];
        (0..3).all(|k| la[k] <= hb[k] && lb[k] <= ha[k])
    };
    // bounded work: at most 200 bodies are compared, and about 2·10⁷ point-triangle terms
    let mut budget: usize = 20_000_000;
    let compared = if ncomp <= 200 { ncomp } else { 0 };
    'pairs: for a in 0..compared {
        for b in 0..compared {
            if a == b || !overlap(a, b) {
                continue;
            }
            let cost = members[a].len() * 32;
            if cost > budget {
                break 'pairs;
            }
            budget -= cost;
            let verts: BTreeSet<usize> = members[b]
                .iter()
                .flat_map(|&f| mesh.faces[f].iter().copied())
                .collect();
            let verts: Vec<usize> = verts.into_iter().collect();
            let step = verts.len().div_ceil(32).max(1);
            for &v in verts.iter().step_by(step) {
                let p = mesh.vertices[v];
                if winding_number(mesh, &members[a], &p).abs() > 0.5 {
                    return MeshError::OverlappingBodies {
                        count: ncomp,
                        at: p,
                    };
                }
            }
        }
    }
    let mut bodies: Vec<BodyInfo> = members
        .iter()
        .zip(&boxes)
        .map(|(m, (lo, hi))| BodyInfo {
            triangles: m.len(),
            area: m.iter().map(|&f| 0.5 * mesh.face_cross(f).norm()).sum(),
            min: *lo,
            max: *hi,
        })
        .collect();
    bodies.sort_by(|a, b| b.area.total_cmp(&a.area));
    MeshError::MultipleBodies { bodies }
}

/// Generalised winding number of `p` with respect to the faces `faces` of `mesh`.
pub(super) fn winding_number(mesh: &Mesh, faces: &[usize], p: &Point3<f64>) -> f64 {
    let mut w = 0.0;
    for &f in faces {
        let [a, b, c] = mesh.faces[f];
        let (x, y, z) = (
            mesh.vertices[a] - p,
            mesh.vertices[b] - p,
            mesh.vertices[c] - p,
        );
        let (lx, ly, lz) = (x.norm(), y.norm(), z.norm());
        let num = x.dot(&y.cross(&z));
        let den = lx * ly * lz + x.dot(&y) * lz + y.dot(&z) * lx + z.dot(&x) * ly;
        w += 2.0 * num.atan2(den);
    }
    w / (4.0 * std::f64::consts::PI)
}
