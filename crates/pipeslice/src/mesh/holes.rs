//! Step 8: closing small holes (flat ones, a lost facet or two, cracks) and refusing others.

use super::*;

/// Closes the small holes of `mesh` (`adj` its adjacency); whether it added any face (the
/// adjacency is then out of date).
pub(super) fn close_holes(
    mesh: &mut Mesh,
    adj: &Adjacency,
    diag: f64,
    warnings: &mut Vec<String>,
) -> Result<bool, MeshError> {
    let loops = boundary_loops(mesh, adj);
    if loops.is_empty() {
        return Ok(false);
    }
    let info: Vec<(f64, Point3<f64>)> = loops
        .iter()
        .map(|l| {
            let per: f64 = (0..l.len())
                .map(|i| (mesh.vertices[l[(i + 1) % l.len()]] - mesh.vertices[l[i]]).norm())
                .sum();
            let c = l
                .iter()
                .fold(Vector3::zeros(), |s, &v| s + mesh.vertices[v].coords)
                / l.len() as f64;
            (per, Point3::from(c))
        })
        .collect();
    let small = |i: usize| {
        info[i].0 <= 0.01 * diag
            || (loops[i].len() <= 8 && {
                let shape = hole_shape(mesh, &loops[i], &info[i].1);
                shape.is_planar(info[i].0) || shape.is_crack()
            })
    };
    let large: Vec<usize> = (0..loops.len()).filter(|&i| !small(i)).collect();
    if let Some(&big) = large
        .iter()
        .max_by(|&&a, &&b| info[a].0.total_cmp(&info[b].0).then(b.cmp(&a)))
    {
        return Err(MeshError::LargeHoles {
            count: large.len(),
            perimeter: info[big].0,
            edges: loops[big].len(),
            at: info[big].1,
        });
    }
    let mut worst = 0;
    for (i, l) in loops.iter().enumerate() {
        if info[i].0 > info[worst].0 {
            worst = i;
        }
        if l.len() < 3 {
            continue;
        }
        if l.len() == 3 {
            mesh.faces.push([l[0], l[1], l[2]]);
        } else {
            mesh.vertices.push(info[i].1);
            let c = mesh.vertices.len() - 1;
            for j in 0..l.len() {
                mesh.faces.push([l[j], l[(j + 1) % l.len()], c]);
            }
        }
    }
    warnings.push(format!(
        "closed {} small hole(s); the largest (perimeter {:.3} mm, {} edges) was around {}",
        loops.len(),
        info[worst].0,
        loops[worst].len(),
        fmt_p(&info[worst].1)
    ));
    Ok(true)
}

/// Shape of a hole's boundary loop, seen from the centre of its vertices.
pub(super) struct HoleShape {
    /// |Σ (vᵢ − c) × (vᵢ₊₁ − c)| / 2: the area of the loop projected on its best plane.
    pub(super) vector_area: f64,
    /// Σ |(vᵢ − c) × (vᵢ₊₁ − c)| / 2: the area of the fan that closes it.
    pub(super) fan_area: f64,
    /// Largest distance of a loop vertex from the plane through c normal to the vector area.
    pub(super) plane_dev: f64,
}

impl HoleShape {
    /// A flat missing piece (a lost facet or two): the fan restores it exactly.
    fn is_planar(&self, perimeter: f64) -> bool {
        self.fan_area > 0.0
            && self.vector_area >= 0.98 * self.fan_area
            && self.plane_dev <= 1e-3 * perimeter
    }

    /// A crack between vertices that should have been one (the fan folds flat onto itself).
    fn is_crack(&self) -> bool {
        self.vector_area <= 0.1 * self.fan_area
    }
}

pub(super) fn hole_shape(mesh: &Mesh, l: &[usize], c: &Point3<f64>) -> HoleShape {
    let n = l.len();
    let tri = |j: usize| (mesh.vertices[l[j]] - c).cross(&(mesh.vertices[l[(j + 1) % n]] - c));
    let va: Vector3<f64> = (0..n).map(tri).sum::<Vector3<f64>>() * 0.5;
    let fan_area = (0..n).map(|j| tri(j).norm()).sum::<f64>() * 0.5;
    let plane_dev = va.try_normalize(1e-300).map_or(f64::INFINITY, |nrm| {
        l.iter()
            .map(|&v| (mesh.vertices[v] - c).dot(&nrm).abs())
            .fold(0.0, f64::max)
    });
    HoleShape {
        vector_area: va.norm(),
        fan_area,
        plane_dev,
    }
}
