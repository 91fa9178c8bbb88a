//! Step 11: the two planar end faces, regions of faces joined across smooth edges whose
//! neighbours are all curved, and their outlines.

use super::*;

/// Bodies with less than this fraction of the largest body's area are dropped as debris.
pub(super) const DEBRIS_FRACTION: f64 = 0.02;

/// An end face with the faces it is made of.
pub(super) struct FoundEnd {
    pub(super) face: EndFace,
    pub(super) faces: Vec<usize>,
}

/// Dihedral angle above which an edge is sharp, degrees.
pub(super) const SHARP_DEG: f64 = 30.0;

/// Smallest dihedral angle along the whole rim of an end face found among planar strips of a
/// coarse wall, degrees (an end face cut obliquely by up to 45° still qualifies).
pub(super) const RIM_DEG: f64 = 45.0;

/// Largest deviation of a face normal from a planar region's normal, degrees.
pub(super) const PLANAR_DEG: f64 = 0.5;

/// The face indices (into `mesh.faces`) of the two end faces of an already repaired, closed
/// mesh (a placed part's, e.g. the model `check --model` is given), found by the detector
/// [`prepare`] uses (step 11).
pub fn end_faces_of(mesh: &Mesh) -> Result<[Vec<usize>; 2], MeshError> {
    let diag = mesh.bbox().map_or(0.0, |(lo, hi)| (hi - lo).norm());
    let adj = adjacency(mesh)?;
    let [a, b] = find_end_faces(mesh, &adj, diag)?;
    Ok([a.faces, b.faces])
}

pub(super) fn find_end_faces(
    mesh: &Mesh,
    adj: &Adjacency,
    diag: f64,
) -> Result<[FoundEnd; 2], MeshError> {
    let n = mesh.faces.len();
    let cross: Vec<Vector3<f64>> = (0..n).map(|f| mesh.face_cross(f)).collect();
    let unit: Vec<Vector3<f64>> = cross
        .iter()
        .map(|c| c.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
        .collect();
    let cos_sharp = SHARP_DEG.to_radians().cos();
    let mut region = vec![usize::MAX; n];
    let mut regions: Vec<Vec<usize>> = Vec::new();
    for s in 0..n {
        if region[s] != usize::MAX {
            continue;
        }
        let r = regions.len();
        region[s] = r;
        let mut members = vec![s];
        let mut q = VecDeque::from([s]);
        while let Some(f) = q.pop_front() {
            for g in adj[f].iter().flatten() {
                if region[*g] == usize::MAX && unit[f].dot(&unit[*g]) >= cos_sharp {
                    region[*g] = r;
                    members.push(*g);
                    q.push_back(*g);
                }
            }
        }
        members.sort_unstable();
        regions.push(members);
    }
    let cos_planar = PLANAR_DEG.to_radians().cos();
    let plane_tol = 1e-4 * diag;
    let mut planar = vec![false; regions.len()];
    let mut normals = vec![Vector3::zeros(); regions.len()];
    for (r, members) in regions.iter().enumerate() {
        let sum: Vector3<f64> = members.iter().map(|&f| cross[f]).sum();
        let area: f64 = members.iter().map(|&f| cross[f].norm()).sum();
        let Some(nrm) = sum.try_normalize(0.0) else {
            continue;
        };
        if sum.norm() < 0.999 * area {
            continue;
        }
        let o = mesh.vertices[mesh.faces[members[0]][0]];
        let ok = members.iter().all(|&f| {
            (cross[f].norm() < 1e-9 * diag * diag || unit[f].dot(&nrm) >= cos_planar)
                && mesh.faces[f]
                    .iter()
                    .all(|&v| (mesh.vertices[v] - o).dot(&nrm).abs() <= plane_tol)
        });
        planar[r] = ok;
        normals[r] = nrm;
    }
    // neighbouring regions of each region
    let mut nbrs: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); regions.len()];
    for f in 0..n {
        for g in adj[f].iter().flatten() {
            if region[f] != region[*g] {
                nbrs[region[f]].insert(region[*g]);
            }
        }
    }
    let total_area: f64 = cross.iter().map(|c| 0.5 * c.norm()).sum();
    let region_area = |r: usize| -> f64 { regions[r].iter().map(|&f| 0.5 * cross[f].norm()).sum() };
    let nplanar = planar.iter().filter(|p| **p).count();
    // planar regions between curved walls (ignoring specks: collapsed triangles, tiny flats)
    let min_area = (1e-3 * diag).powi(2);
    let between: Vec<usize> = (0..regions.len())
        .filter(|&r| {
            planar[r]
                && region_area(r) >= min_area
                && !nbrs[r].is_empty()
                && nbrs[r].iter().all(|&o| !planar[o])
        })
        .collect();
    // ... whose every boundary loop runs along one single smooth wall region
    let mut loops_of: BTreeMap<usize, Vec<RegionLoop>> = between
        .iter()
        .map(|&r| (r, region_loops(mesh, adj, &regions[r], &region)))
        .collect();
    let tubular: Vec<usize> = between
        .iter()
        .copied()
        .filter(|r| loops_of[r].iter().all(|(_, nb)| nb.len() == 1))
        .collect();
    let biggest = tubular.iter().map(|&r| region_area(r)).fold(0.0, f64::max);
    let mut ends: Vec<usize> = tubular
        .iter()
        .copied()
        .filter(|&r| region_area(r) >= 0.01 * biggest)
        .collect();
    if ends.len() < 2 {
        // A coarse mesh of a curved wall (OpenSCAD's default makes a Ø4 bore a hexagon) has
        // facet edges sharper than SHARP_DEG, so the wall falls apart into planar strips and
        // the end faces border planar regions. Then take as end faces the planar regions that
        // border a curved region, whose whole rim is sharp (≥ RIM_DEG: a strip's long edges
        // are the facet turning, an end face meets the wall near 90°) and that are compact
        // (a strip along the pipe is slender).
        let mut rim_min = vec![180.0f64; regions.len()];
        for f in 0..n {
            for g in adj[f].iter().flatten() {
                if region[f] != region[*g] {
                    let d = unit[f].dot(&unit[*g]).clamp(-1.0, 1.0).acos().to_degrees();
                    rim_min[region[f]] = rim_min[region[f]].min(d);
                }
            }
        }
        let coarse: Vec<usize> = (0..regions.len())
            .filter(|&r| {
                planar[r]
                    && region_area(r) >= min_area
                    && nbrs[r].iter().any(|&o| !planar[o])
                    && rim_min[r] >= RIM_DEG
                    && section_aspect(mesh, &regions[r], &face_centre(mesh, &regions[r]))
                        <= MAX_ASPECT
            })
            .collect();
        let biggest = coarse.iter().map(|&r| region_area(r)).fold(0.0, f64::max);
        let coarse: Vec<usize> = coarse
            .into_iter()
            .filter(|&r| region_area(r) >= 0.01 * biggest)
            .collect();
        // only a clean pair: anything else keeps the strict rule's diagnosis
        if coarse.len() == 2 {
            for &r in &coarse {
                loops_of
                    .entry(r)
                    .or_insert_with(|| region_loops(mesh, adj, &regions[r], &region));
            }
            ends = coarse;
        }
    }
    if ends.len() != 2 {
        let describe = |list: &[usize]| {
            let mut s = String::new();
            for &r in list.iter().take(6) {
                let a = region_area(r);
                s.push_str(&format!(
                    "; area {:.1} mm² ({:.2} % of the surface) around {}",
                    a,
                    100.0 * a / total_area,
                    fmt_p(&face_centre(mesh, &regions[r]))
                ));
            }
            if list.len() > 6 {
                s.push_str(&format!("; and {} more", list.len() - 6));
            }
            s
        };
        let found = if nplanar == 0 {
            format!(
                "the surface has {} smooth region(s) and none is planar (a ring, sphere or \
                 free-form body?)",
                regions.len()
            )
        } else if between.is_empty() {
            let curved = regions.len() - nplanar;
            // a few flat faces (a block, perhaps with rounded edges); many: a faceted body
            let blocky = nplanar <= 12;
            format!(
                "{nplanar} planar region(s), but each borders another planar region and none \
                 lies between curved walls{}",
                if blocky {
                    " (a box or block?)".to_string()
                } else {
                    format!(
                        ": the surface is faceted ({nplanar} planar facets meeting at edges \
                         sharper than {SHARP_DEG:.0}°{}) and has no flat end face (a closed \
                         vessel, or a pipe whose ends are not cut flat?)",
                        if curved > 0 {
                            format!(", and {curved} curved region(s)")
                        } else {
                            String::new()
                        }
                    )
                }
            )
        } else if ends.is_empty() {
            format!(
                "{} planar region(s) lie between curved walls, but along their outline the wall \
                 is split by sharp edges (a wing, a crescent or a prism, not a pipe){}",
                between.len(),
                describe(&between)
            )
        } else if ends.len() == 1 {
            format!(
                "only 1 planar end face (a closed-off tube, a cup or a dome?){}",
                describe(&ends)
            )
        } else if let Some(stations) = coaxial_stack(mesh, &regions, &normals, &ends, diag) {
            return Err(MeshError::SectionSteps {
                faces: ends.len(),
                stations,
                found: describe(&ends),
            });
        } else {
            return Err(MeshError::Branch {
                ends: ends.len(),
                found: describe(&ends),
            });
        };
        return Err(MeshError::NoEndFaces { found });
    }
    let mk = |r: usize| -> FoundEnd {
        let members = &regions[r];
        let nrm = Unit::new_normalize(normals[r]);
        let mut area = 0.0;
        let mut acc = Vector3::zeros();
        for &f in members {
            let a = 0.5 * cross[f].norm();
            let [p, q, s] = mesh.faces[f];
            let c =
                (mesh.vertices[p].coords + mesh.vertices[q].coords + mesh.vertices[s].coords) / 3.0;
            acc += a * c;
            area += a;
        }
        let centre = Point3::from(acc / area);
        let mut loops: Vec<Vec<Point3<f64>>> = loops_of[&r]
            .iter()
            .map(|(l, _)| l.iter().map(|&v| mesh.vertices[v]).collect())
            .collect();
        let sa = |l: &Vec<Point3<f64>>| {
            let o = l[0];
            let mut s = Vector3::zeros();
            for i in 1..l.len().saturating_sub(1) {
                s += (l[i] - o).cross(&(l[i + 1] - o));
            }
            0.5 * s.dot(&nrm)
        };
        let outer_i = (0..loops.len())
            .max_by(|&a, &b| sa(&loops[a]).total_cmp(&sa(&loops[b])).then(b.cmp(&a)))
            .unwrap_or(0);
        let outer = if loops.is_empty() {
            Vec::new()
        } else {
            loops.remove(outer_i)
        };
        FoundEnd {
            face: EndFace {
                centre,
                normal: nrm,
                outer,
                holes: loops,
                area,
            },
            faces: members.clone(),
        }
    };
    let found = [mk(ends[0]), mk(ends[1])];
    let aspect: Vec<f64> = found
        .iter()
        .map(|e| section_aspect(mesh, &e.faces, &e.face.centre))
        .collect();
    if aspect.iter().any(|&a| a > MAX_ASPECT) {
        return Err(MeshError::NoEndFaces {
            found: format!(
                "the two planar faces between smooth walls are slender slivers (aspect ratios \
                 {:.1}:1 and {:.1}:1, a pipe's section is at most {MAX_ASPECT}:1): a wing, a \
                 blade or a flat bar, not a pipe",
                aspect[0], aspect[1]
            ),
        });
    }
    Ok(found)
}

/// When the planar regions `ends` are all parallel (within 1°) and their centres lie on one line
/// along their normal (within 1e-3 × the diagonal), the positions of their centres along that
/// axis, as text (from the lowest); `None` otherwise (a branch: its end faces point apart).
pub(super) fn coaxial_stack(
    mesh: &Mesh,
    regions: &[Vec<usize>],
    normals: &[Vector3<f64>],
    ends: &[usize],
    diag: f64,
) -> Option<String> {
    let &first = ends.first()?;
    let axis = normals[first].try_normalize(1e-300)?;
    let cos_par = 1f64.to_radians().cos();
    if ends.iter().any(|&r| {
        normals[r]
            .try_normalize(1e-300)
            .is_none_or(|n| n.dot(&axis).abs() < cos_par)
    }) {
        return None;
    }
    let c0 = face_centre(mesh, &regions[first]);
    let mut along = Vec::with_capacity(ends.len());
    for &r in ends {
        let d = face_centre(mesh, &regions[r]) - c0;
        let h = d.dot(&axis);
        if (d - axis * h).norm() > 1e-3 * diag {
            return None;
        }
        along.push(h);
    }
    along.sort_by(f64::total_cmp);
    let lo = along[0];
    Some(format!(
        "at {} mm along it",
        along
            .iter()
            .map(|h| format!("{:.1}", h - lo))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// Largest ratio of the principal radii of gyration of an end face accepted as a pipe section.
pub(super) const MAX_ASPECT: f64 = 5.0;

/// Ratio of the largest to the second principal radius of gyration of a planar face set.
pub(super) fn section_aspect(mesh: &Mesh, faces: &[usize], centre: &Point3<f64>) -> f64 {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for &f in faces {
        let [a, b, c] = mesh.faces[f].map(|v| mesh.vertices[v] - centre);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let s = a + b + c;
        m += (area / 12.0)
            * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
    }
    // bounded iterations: never loops forever, even on non-finite input
    let Some(eig) = nalgebra::SymmetricEigen::try_new(m, 1e-14, 1000) else {
        return f64::INFINITY;
    };
    let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
    ev.sort_by(|x, y| y.total_cmp(x));
    if ev[1].is_nan() || ev[1] <= 0.0 {
        return f64::INFINITY;
    }
    (ev[0] / ev[1]).sqrt()
}

/// A boundary loop of a region (vertex indices) and the regions met across its edges.
pub(super) type RegionLoop = (Vec<usize>, BTreeSet<usize>);

/// Boundary loops of a region (vertex indices, in face direction: outer counter-clockwise,
/// holes clockwise seen from outside) with the regions met across each loop's edges.
pub(super) fn region_loops(
    mesh: &Mesh,
    adj: &Adjacency,
    members: &[usize],
    region: &[usize],
) -> Vec<RegionLoop> {
    let me = region[members[0]];
    let mut next: BTreeMap<usize, Vec<(usize, usize)>> = BTreeMap::new();
    for &f in members {
        for (k, n) in adj[f].iter().enumerate() {
            let other = n.map_or(usize::MAX, |g| region[g]);
            if other != me {
                let (a, b) = (mesh.faces[f][k], mesh.faces[f][(k + 1) % 3]);
                next.entry(a).or_default().push((b, other));
            }
        }
    }
    let mut loops = Vec::new();
    let starts: Vec<usize> = next.keys().copied().collect();
    for start in starts {
        while next.get(&start).is_some_and(|l| !l.is_empty()) {
            let mut lp = vec![start];
            let mut nb = BTreeSet::new();
            let mut cur = start;
            while let Some((nx, o)) = next.get_mut(&cur).and_then(|l| l.pop()) {
                nb.insert(o);
                if nx == start {
                    break;
                }
                lp.push(nx);
                cur = nx;
            }
            loops.push((lp, nb));
        }
    }
    loops
}
