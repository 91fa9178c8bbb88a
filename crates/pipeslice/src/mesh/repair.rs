//! Steps 1–4 and 10 of the module docs: scale, weld (grid hashing, first vertex wins), crack
//! snapping along open edges, T-junction splits, degenerate and duplicate faces, compaction.

use super::*;
use pipeslice_geom::grid::cells_around;
use pipeslice_geom::grid::floor_i64;

/// A welded, repaired, closed, outward-oriented single body (steps 1–10 of the module docs),
/// in the file frame after scaling.
#[derive(Debug, Clone)]
pub struct Repaired {
    /// The mesh, unused vertices removed, vertex order = first use in the file.
    pub mesh: Mesh,
    /// One line per repair.
    pub warnings: Vec<String>,
    /// Bounding-box diagonal of the input after scaling, mm.
    pub diagonal: f64,
    /// Weld tolerance used, mm.
    pub weld_tolerance: f64,
    /// The mesh's edge adjacency (per face and edge, the neighbouring face), as
    /// [`super::topology::adjacency`] computes it: kept up to date through the repairs so the
    /// later steps need not compute it again.
    pub(super) adjacency: Adjacency,
}

/// Steps 1–10 of the module docs: scale, weld, drop degenerate and duplicate faces, check
/// manifoldness, repair the winding, drop debris, close small holes, refuse several bodies,
/// orient outwards. `scale` defaults to 1.
pub fn repair(
    triangles: &[crate::stl::Triangle],
    scale: Option<f64>,
) -> Result<Repaired, MeshError> {
    let scale = scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(MeshError::BadScale(scale));
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    let mut pts = Vec::with_capacity(3 * triangles.len());
    for (i, t) in triangles.iter().enumerate() {
        for v in &t.vertices {
            let p = Point3::from(v.coords * scale);
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(MeshError::NonFinite { triangle: i });
            }
            pts.push(p);
        }
    }
    let (lo, hi) = bbox_of(pts.iter()).ok_or(MeshError::Empty)?;
    let diag = (hi - lo).norm();
    if !(diag.is_finite() && diag > 0.0) {
        return Err(MeshError::AllDegenerate {
            count: triangles.len(),
        });
    }
    let tol = 1e-6 * diag;
    let mut warnings = Vec::new();

    // 2. weld
    let (vertices, corner) = weld(&pts, tol);
    let mut mesh = Mesh {
        vertices,
        faces: Vec::new(),
    };
    // 3. degenerate triangles, T-junction repair
    let raw: Vec<[usize; 3]> = corner.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let (faces, dropped, splits) = drop_degenerate(&mesh.vertices, &raw, tol);
    if faces.is_empty() {
        return Err(MeshError::AllDegenerate {
            count: triangles.len(),
        });
    }
    if dropped > 0 {
        let extra = if splits > 0 {
            format!("; {splits} neighbouring face(s) split so no gap is left")
        } else {
            String::new()
        };
        warnings.push(format!(
            "dropped {dropped} degenerate (zero-area) triangle(s){extra}"
        ));
    }
    // 4. duplicates
    let mut seen: FxHashSet<[usize; 3]> =
        FxHashSet::with_capacity_and_hasher(faces.len(), Default::default());
    let mut dup = 0usize;
    mesh.faces = Vec::with_capacity(faces.len());
    for f in faces {
        let mut k = f;
        k.sort_unstable();
        if !seen.insert(k) {
            dup += 1;
        } else {
            mesh.faces.push(f);
        }
    }
    if dup > 0 {
        warnings.push(format!("removed {dup} duplicate face(s)"));
    }
    // A closed manifold mesh (every edge between exactly two faces, as a good export is) has no
    // open edge, so 4b and 4c find nothing to do: its adjacency (step 5) is known at once.
    let mut adj = match adjacency_by_stars(&mesh)
        .filter(|a| a.iter().flatten().all(Option::is_some))
    {
        Some(adj) => adj,
        None => {
            // 4b. cracks: exporters that tessellate every CAD face on its own leave the vertices of a
            // shared edge up to ~1e-3 mm apart, far more than the weld tolerance
            let crack_tol = CRACK_MM.max(CRACK_REL * diag);
            let (snapped, widest) = snap_cracks(&mut mesh, crack_tol);
            if snapped > 0 {
                let before = mesh.faces.len();
                let mut seen: FxHashSet<[usize; 3]> = FxHashSet::default();
                mesh.faces.retain(|f| {
                    let mut k = *f;
                    k.sort_unstable();
                    f[0] != f[1] && f[1] != f[2] && f[0] != f[2] && seen.insert(k)
                });
                warnings.push(format!(
                "welded {snapped} vertices across cracks up to {widest:.4} mm wide along open edges \
                 (faces tessellated separately by the exporter){}",
                if before > mesh.faces.len() {
                    format!(
                        "; {} face(s) collapsed and dropped",
                        before - mesh.faces.len()
                    )
                } else {
                    String::new()
                }
            ));
            }
            // 4c. T-junctions along such cracks: a vertex of one face's open edge lying on another's
            let mut tsplit = 0;
            for _ in 0..3 {
                let n = split_t_junctions(&mut mesh, crack_tol);
                if n == 0 {
                    break;
                }
                tsplit += n;
            }
            if tsplit > 0 {
                warnings.push(format!(
                "split {tsplit} face(s) at T-junctions along open edges (a vertex of one face lying \
                 on the edge of another), so the faces meet"
            ));
            }
            // 5. manifold edges
            adjacency(&mesh)?
        }
    };
    // 6. consistent winding per body (adj kept up to date)
    let (comp, ncomp) = orient(&mut mesh, &mut adj, &mut warnings)?;
    // 7. debris
    let mut bodies: Vec<(f64, Vec<usize>)> = vec![(0.0, Vec::new()); ncomp];
    for (f, &c) in comp.iter().enumerate() {
        bodies[c].0 += 0.5 * mesh.face_cross(f).norm();
        bodies[c].1.push(f);
    }
    let largest = bodies.iter().map(|b| b.0).fold(0.0, f64::max);
    let (keep, debris): (Vec<_>, Vec<_>) = bodies
        .into_iter()
        .partition(|b| b.0 >= DEBRIS_FRACTION * largest);
    if !debris.is_empty() {
        let tris: usize = debris.iter().map(|b| b.1.len()).sum();
        let area: f64 = debris.iter().map(|b| b.0).sum();
        let where_ = face_centre(&mesh, &debris[0].1);
        warnings.push(format!(
            "dropped {} small separate bod{} ({} triangles, {:.2} mm² in all, the first around \
             {}): stray debris under 2 % of the main body's area",
            debris.len(),
            if debris.len() == 1 { "y" } else { "ies" },
            tris,
            area,
            fmt_p(&where_)
        ));
        let mut kept: Vec<usize> = keep.iter().flat_map(|b| b.1.iter().copied()).collect();
        kept.sort_unstable();
        mesh.faces = kept.iter().map(|&f| mesh.faces[f]).collect();
        adj = adjacency(&mesh)?;
    }
    // 8. holes
    if close_holes(&mut mesh, &adj, diag, &mut warnings)? {
        adj = adjacency(&mesh)?;
    }
    let (comp, ncomp) = components(&mesh, &adj);
    // 9. several bodies
    if ncomp > 1 {
        return Err(several_bodies(&mesh, &comp, ncomp));
    }
    // 10. outward
    let vol = mesh.signed_volume_centred();
    if vol.abs() <= 1e-12 * diag.powi(3) {
        return Err(MeshError::ZeroVolume);
    }
    if vol < 0.0 {
        for f in 0..mesh.faces.len() {
            flip_face(&mut mesh, &mut adj, f);
        }
        warnings.push(
            "the normals pointed inwards (negative volume); all faces were flipped".to_string(),
        );
    }
    // (compact renumbers vertices only: the adjacency names faces and edges, and stays)
    compact(&mut mesh);
    #[cfg(test)]
    assert_eq!(
        adj,
        adjacency(&mesh)?,
        "the adjacency kept through the repairs is stale"
    );
    Ok(Repaired {
        mesh,
        warnings,
        diagonal: diag,
        weld_tolerance: tol,
        adjacency: adj,
    })
}

/// Cracks up to this wide are welded along open edges, mm (CAD exporters: ~1e-3 mm) …
pub(super) const CRACK_MM: f64 = 2.5e-3;

/// … or this fraction of the model's diagonal, if larger.
pub(super) const CRACK_REL: f64 = 1e-5;

/// Welds the vertices of open (boundary) edges to a nearby vertex of another open edge: within
/// `tol`, and within a quarter of the shorter of the two vertices' shortest edges (so no
/// facet collapses), never the two ends of one edge; the earlier vertex wins (deterministic).
/// Returns the number of vertices merged and the widest crack closed, mm.
pub(super) fn snap_cracks(mesh: &mut Mesh, tol: f64) -> (usize, f64) {
    let uses = edge_uses(&mesh.faces);
    // vertices of open edges, ascending
    let mut open: Vec<usize> = uses
        .iter()
        .filter(|(_, n)| *n == 1)
        .flat_map(|(e, _)| [e.0, e.1])
        .collect();
    if open.is_empty() {
        return (0, 0.0);
    }
    open.sort_unstable();
    open.dedup();
    let nv = mesh.vertices.len();
    let mut shortest = vec![f64::INFINITY; nv];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let l = (mesh.vertices[a] - mesh.vertices[b]).norm();
            shortest[a] = shortest[a].min(l);
            shortest[b] = shortest[b].min(l);
        }
    }
    // every edge, ascending (binary search)
    let edges: Vec<(usize, usize)> = uses.iter().map(|(e, _)| *e).collect();
    let cell = |p: &Point3<f64>| {
        [
            floor_i64(p.x / tol),
            floor_i64(p.y / tol),
            floor_i64(p.z / tol),
        ]
    };
    let mut grid: FxHashMap<[i64; 3], Vec<usize>> = FxHashMap::default();
    let mut target: Vec<usize> = (0..nv).collect();
    let mut merged = 0usize;
    let mut widest = 0.0f64;
    for &v in &open {
        let p = mesh.vertices[v];
        let k = cell(&p);
        let mut best: Option<(usize, f64)> = None;
        for kk in cells_around(k) {
            let Some(list) = grid.get(&kk) else { continue };
            for &r in list {
                let d = (mesh.vertices[r] - p).norm();
                let lim = tol.min(0.25 * shortest[r].min(shortest[v]));
                if d <= lim
                    && edges.binary_search(&ekey(r, v)).is_err()
                    && best.is_none_or(|(b, _)| r < b)
                {
                    best = Some((r, d));
                }
            }
        }
        match best {
            Some((r, d)) => {
                target[v] = r;
                merged += 1;
                widest = widest.max(d);
            }
            None => grid.entry(k).or_default().push(v),
        }
    }
    if merged > 0 {
        for f in &mut mesh.faces {
            for c in f.iter_mut() {
                *c = target[*c];
            }
        }
    }
    (merged, widest)
}

/// Open edges at most this many are searched for T-junctions (the search is quadratic).
pub(super) const MAX_T_JUNCTION_EDGES: usize = 5000;

/// Splits every face whose open (boundary) edge has vertices of other open edges lying on it
/// (within `tol`, strictly inside the edge) into a fan through them, so the faces on both sides
/// of the edge share its vertices. Returns the number of faces split.
pub(super) fn split_t_junctions(mesh: &mut Mesh, tol: f64) -> usize {
    let open: Vec<(usize, usize)> = edge_uses(&mesh.faces)
        .into_iter()
        .filter(|(_, n)| *n == 1)
        .map(|(e, _)| e)
        .collect();
    if open.is_empty() || open.len() > MAX_T_JUNCTION_EDGES {
        return 0;
    }
    let verts: BTreeSet<usize> = open.iter().flat_map(|&(a, b)| [a, b]).collect();
    let v = &mesh.vertices;
    let mut mids: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    for &(a, b) in &open {
        let ab = v[b] - v[a];
        let l2 = ab.norm_squared();
        if l2 <= 0.0 {
            continue;
        }
        let l = l2.sqrt();
        for &m in &verts {
            if m == a || m == b {
                continue;
            }
            let t = (v[m] - v[a]).dot(&ab) / l2;
            // strictly inside, by more than the tolerance from either end
            if t * l <= tol || (1.0 - t) * l <= tol {
                continue;
            }
            if (v[a] + ab * t - v[m]).norm() <= tol {
                mids.entry((a, b)).or_default().push(m);
            }
        }
    }
    if mids.is_empty() {
        return 0;
    }
    let mut out = Vec::with_capacity(mesh.faces.len() + 2 * mids.len());
    let mut split = 0usize;
    for f in std::mem::take(&mut mesh.faces) {
        let hit = (0..3).find(|&k| mids.contains_key(&ekey(f[k], f[(k + 1) % 3])));
        let Some(k) = hit else {
            out.push(f);
            continue;
        };
        let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
        let mut m: Vec<usize> = mids[&ekey(a, b)]
            .iter()
            .copied()
            .filter(|&x| x != c)
            .collect();
        sort_from(&mut m, v, a);
        let mut chain = vec![a];
        chain.extend(m);
        chain.push(b);
        for w in chain.windows(2) {
            out.push([w[0], w[1], c]);
        }
        split += 1;
    }
    mesh.faces = out;
    split
}

/// `items` in ascending order, for items whose first sort key is a small index (`first(x)`, a
/// vertex): a counting sort on it, then each bucket sorted on its own — the order a full sort
/// gives (`T`'s order must begin with `first`), in linear time for meshes.
pub(super) fn sort_by_vertex<T: Ord + Copy>(items: &[T], first: impl Fn(&T) -> usize) -> Vec<T> {
    let n = items.iter().map(|x| first(x) + 1).max().unwrap_or(0);
    let mut start = vec![0usize; n + 1];
    for x in items {
        start[first(x) + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut out = items.to_vec();
    for x in items {
        let k = &mut fill[first(x)];
        out[*k] = *x;
        *k += 1;
    }
    for w in start.windows(2) {
        out[w[0]..w[1]].sort_unstable();
    }
    out
}

/// Every edge of `faces` once, as [`ekey`] (a < b), in ascending order, with the number of
/// faces using it: what counting into a `BTreeMap<(usize, usize), u32>` iterates.
pub(super) fn edge_uses(faces: &[[usize; 3]]) -> Vec<((usize, usize), u32)> {
    let keys: Vec<(usize, usize)> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |k| ekey(f[k], f[(k + 1) % 3])))
        .collect();
    let keys = sort_by_vertex(&keys, |e| e.0);
    let mut out: Vec<((usize, usize), u32)> = Vec::with_capacity(keys.len() / 2 + 1);
    for e in keys {
        match out.last_mut() {
            Some((last, n)) if *last == e => *n += 1,
            _ => out.push((e, 1)),
        }
    }
    out
}

pub(super) fn ekey(a: usize, b: usize) -> (usize, usize) {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Drops degenerate faces; splits the neighbours of collapsed (collinear) ones.
/// Returns (faces, dropped count, number of faces split).
pub(super) fn drop_degenerate(
    v: &[Point3<f64>],
    raw: &[[usize; 3]],
    tol: f64,
) -> (Vec<[usize; 3]>, usize, usize) {
    let mut faces = Vec::with_capacity(raw.len());
    let mut splits: BTreeMap<(usize, usize), Vec<usize>> = BTreeMap::new();
    let mut dropped = 0;
    for &[a, b, c] in raw {
        if a == b || b == c || a == c {
            dropped += 1;
            continue;
        }
        let e = [
            (v[b] - v[a]).norm(),
            (v[c] - v[b]).norm(),
            (v[a] - v[c]).norm(),
        ];
        let (k, longest) =
            e.iter()
                .copied()
                .enumerate()
                .fold((0, 0.0), |acc, (i, l)| if l > acc.1 { (i, l) } else { acc });
        let area2 = (v[b] - v[a]).cross(&(v[c] - v[a])).norm();
        if area2 <= tol * longest {
            dropped += 1;
            let f = [a, b, c];
            let (p, q, m) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            splits.entry(ekey(p, q)).or_default().push(m);
            continue;
        }
        faces.push([a, b, c]);
    }
    let mut nsplit = 0;
    for _pass in 0..8 {
        if splits.is_empty() {
            break;
        }
        let mut changed = false;
        let mut out = Vec::with_capacity(faces.len());
        for f in faces {
            let hit = (0..3).find(|&k| splits.contains_key(&ekey(f[k], f[(k + 1) % 3])));
            let Some(k) = hit else {
                out.push(f);
                continue;
            };
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            let mut mids: Vec<usize> = splits
                .get(&ekey(a, b))
                .map(|m| {
                    m.iter()
                        .copied()
                        .filter(|&m| m != a && m != b && m != c)
                        .collect()
                })
                .unwrap_or_default();
            sort_from(&mut mids, v, a);
            if mids.is_empty() {
                out.push(f);
                continue;
            }
            let mut chain = vec![a];
            chain.extend(mids);
            chain.push(b);
            for w in chain.windows(2) {
                out.push([w[0], w[1], c]);
            }
            nsplit += 1;
            changed = true;
        }
        faces = out;
        if !changed {
            break;
        }
    }
    (faces, dropped, nsplit)
}

/// Removes unused vertices, keeping the order of the rest.
pub(super) fn compact(mesh: &mut Mesh) {
    let mut used = vec![usize::MAX; mesh.vertices.len()];
    for f in &mesh.faces {
        for &v in f {
            used[v] = 0;
        }
    }
    let mut verts = Vec::with_capacity(mesh.vertices.len());
    for (i, u) in used.iter_mut().enumerate() {
        if *u == 0 {
            *u = verts.len();
            verts.push(mesh.vertices[i]);
        }
    }
    for f in &mut mesh.faces {
        for v in f.iter_mut() {
            *v = used[*v];
        }
    }
    mesh.vertices = verts;
}

/// Sorts vertex indices by their distance from vertex `a` (ties by index) and drops repeats:
/// the vertices lying on an edge from `a`, in order along it.
fn sort_from(ids: &mut Vec<usize>, v: &[Point3<f64>], a: usize) {
    ids.sort_unstable_by(|&x, &y| {
        (v[x] - v[a])
            .norm()
            .total_cmp(&(v[y] - v[a]).norm())
            .then(x.cmp(&y))
    });
    ids.dedup();
}
