//! Skeleton extraction: mean-curvature-flow contraction (Tagliasacchi, Alhashim, Olson, Zhang
//! 2012, "Mean Curvature Skeletons") of the pipe's outer wall closed at its ends, the main path
//! between the end faces, then refinement to the centroids of the outer wall's cross-sections.
//!
//! Stages of [`extract`]:
//! 1. [`surface`]: the outer wall, end annuli and bore dropped, the two rims capped (so a hollow
//!    pipe is contracted as a genus-0 surface and gives a curve, not a loop);
//! 2. [`remesh`]: isotropic remeshing to an edge length of about a third of the pipe's radius,
//!    so the contraction works on a few thousand vertices whatever the STL's tessellation; a
//!    surface far finer than that is first clustered on a grid ([`cluster`], kept only when
//!    the result is a clean manifold of the same topology);
//! 3. [`mcf`]: mean-curvature-flow contraction with medial attraction (paper eq. 3), then
//!    connectivity surgery to a skeleton graph;
//! 4. [`graph`]: the main path between the end faces, spurs and loops dropped, branches refused;
//! 5. [`refine`]: stations every [`SkeletonOptions::spacing_mm`] moved to the centroid of the
//!    outer section loop in the plane normal to the curve, iterated to a fixed point, running
//!    exactly from the bottom end-face centre to the top one. The sections are those of the
//!    mesh, or of the clustered surface when stage 2 clustered it: within a cell's sagitta of
//!    the input (a few µm on a pipe), it moves the centroids by at most 2 µm on the paper
//!    fixtures at a million triangles, and its sections cost a tenth of the input's, so the
//!    skeleton takes about as long at a million triangles as at a few hundred thousand
//!    (issue 12).
//!
//! Deterministic: the same mesh gives the same bits, whatever the thread count (the
//! refinement's stations and index, and the cluster check's sorts, run on several threads).

mod cluster;
mod dynmesh;
mod graph;
mod mcf;
mod refine;
mod remesh;
mod surface;

use crate::mesh::{EndFace, Part};
use nalgebra::Point3;
use thiserror::Error;

/// An ordered polyline from the bottom end face to the top end face, part frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Skeleton {
    /// Points from bottom to top.
    pub points: Vec<Point3<f64>>,
}

impl Skeleton {
    /// Length of the polyline, mm.
    pub fn length(&self) -> f64 {
        refine::length(&self.points)
    }
}

/// Options of skeleton extraction.
#[derive(Debug, Clone)]
pub struct SkeletonOptions {
    /// Refine the MCF curve to cross-section centroids (default true).
    pub refine: bool,
    /// Station spacing of the refined skeleton, mm (default 0.5).
    pub spacing_mm: f64,
    /// Half-width of the local-quadratic smoothing of the refined curve, mm (default 3; 0 = off).
    pub smooth_mm: f64,
    /// Remeshing edge length as a fraction of the pipe's outer radius (default 1/3).
    pub edge_per_radius: f64,
    /// Laplacian weight W_L of the contraction (default 1).
    pub w_l: f64,
    /// Fidelity weight W_H (default 0.1, as CGAL).
    pub w_h: f64,
    /// Medial-attraction weight W_M (default 0.2, as CGAL).
    pub w_m: f64,
}

impl Default for SkeletonOptions {
    fn default() -> Self {
        SkeletonOptions {
            refine: true,
            spacing_mm: 0.5,
            smooth_mm: 3.0,
            edge_per_radius: 1.0 / 3.0,
            w_l: 1.0,
            w_h: 0.1,
            w_m: 0.2,
        }
    }
}

/// Why no skeleton could be found.
#[derive(Debug, Error)]
pub enum SkeletonError {
    /// The pipe is shorter than its radius.
    #[error(
        "the pipe's outer radius ({radius:.3} mm) is larger than its length ({length:.3} mm): \
         this is a disc, not a pipe; axial slicing needs a pipe at least as long as its radius \
         (check the end faces, or slice this part with a planar slicer)"
    )]
    TooShort {
        /// Outer radius, mm.
        radius: f64,
        /// Length between the end faces, mm.
        length: f64,
    },
    /// The pipe is so short for its width that the skeleton found no axis.
    #[error(
        "the pipe is only {length:.3} mm long between its end faces for a section {w:.3} mm \
         across: too stubby for the skeleton to find its axis (mean curvature flow shrinks it to \
         a blob first); axial slicing needs a pipe at least about as long as its section is \
         wide (slice this part with a planar slicer)",
        w = 2.0 * half_width
    )]
    Stubby {
        /// Distance between the end-face centres, mm.
        length: f64,
        /// Largest distance of an end face's outline from its centre, mm.
        half_width: f64,
    },
    /// An end face has no outer boundary.
    #[error(
        "the {which} end face has no outer boundary loop: the mesh preparation must find two \
         planar end faces; check that the pipe's ends are flat and closed"
    )]
    NoEndFace {
        /// "bottom" or "top".
        which: &'static str,
    },
    /// The skeleton does not join the end faces.
    #[error(
        "no main path joins the bottom end face ({bx:.2}, {by:.2}, {bz:.2}) to the top one \
         ({tx:.2}, {ty:.2}, {tz:.2}): the mesh must be ONE closed tube from end face to end \
         face; check for separate shells or a pipe pinched to nothing"
    )]
    NoMainPath {
        /// Bottom centre.
        bx: f64,
        /// Bottom centre.
        by: f64,
        /// Bottom centre.
        bz: f64,
        /// Top centre.
        tx: f64,
        /// Top centre.
        ty: f64,
        /// Top centre.
        tz: f64,
    },
    /// The pipe branches (a Y piece).
    #[error(
        "the pipe branches near ({x:.2}, {y:.2}, {z:.2}): a side branch reaches {length:.1} mm \
         away from the main path; branched pipes (Y or T pieces) cannot be printed axially: \
         split the model into single pipes and slice each one"
    )]
    Branch {
        /// Where the branch leaves the main path.
        x: f64,
        /// Where the branch leaves the main path.
        y: f64,
        /// Where the branch leaves the main path.
        z: f64,
        /// How far the branch reaches, mm.
        length: f64,
    },
    /// The sparse solver failed.
    #[error(
        "the contraction's sparse Cholesky solve failed ({0}): the mesh probably has degenerate \
         (zero-area) triangles; repair the mesh and try again"
    )]
    Solver(String),
}

/// Both stages of skeleton extraction.
#[derive(Debug, Clone)]
pub struct SkeletonResult {
    /// The MCF skeleton graph's main path, bottom to top.
    pub raw: Skeleton,
    /// The refined skeleton (cross-section centroids), bottom to top, ending exactly at the
    /// end-face centres. Equal to `raw` when refinement is off.
    pub refined: Skeleton,
}

/// Drops end nodes of the raw path that turn sharply away or come closer than 0.6 radius to an
/// end plane: both are tips of the medial axis's end spurs (the medial axis of a tube stops
/// about a radius before a flat end).
fn prune_end_spurs(mut p: Vec<Point3<f64>>, part: &Part, radius: f64) -> Vec<Point3<f64>> {
    let depth = |q: &Point3<f64>, f: &EndFace| (f.centre - q).dot(&f.normal);
    while p.len() > 3 && depth(&p[0], &part.bottom) < 0.6 * radius {
        p.remove(0);
    }
    while p.len() > 3 && depth(&p[p.len() - 1], &part.top) < 0.6 * radius {
        p.pop();
    }
    let kink = |a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>| {
        let (u, v) = (b - a, c - b);
        u.dot(&v) < 0.7 * u.norm() * v.norm()
    };
    for _ in 0..3 {
        if p.len() > 3 && kink(&p[0], &p[1], &p[2]) {
            p.remove(0);
        }
        let n = p.len();
        if n > 3 && kink(&p[n - 1], &p[n - 2], &p[n - 3]) {
            p.pop();
        }
    }
    p
}

/// Outer radius of an end face: mean distance of its outer loop from its centre.
fn end_radius(f: &EndFace) -> Option<f64> {
    if f.outer.len() < 3 {
        return None;
    }
    Some(f.outer.iter().map(|p| (p - f.centre).norm()).sum::<f64>() / f.outer.len() as f64)
}

/// The outer surface is clustered before the remesh when its mean edge is shorter than the
/// remesh target over this (issue 12: a million-triangle pipe's edges are about 1/16 of it, a
/// 50k one's about 1/4, so files of up to a few hundred thousand triangles remesh as before).
const CLUSTER_BELOW: f64 = 8.0;

/// Cell of that clustering: the remesh target over this.
const CLUSTER_CELL: f64 = 4.0;

/// The clustered outer surface the remesh starts from when the surface (of `area` mm²) is far
/// finer than the remesh `target` needs, its mean edge under `target /` [`CLUSTER_BELOW`]:
/// clustered on cells of `target /` [`CLUSTER_CELL`] when that gives a clean manifold
/// ([`cluster::cluster`]). `None`: the remesh starts from the surface itself.
fn cluster_first(
    outer: &surface::OuterSurface,
    area: f64,
    target: f64,
) -> Option<cluster::Clustered> {
    // the edge of an equilateral triangle of the mean area
    let mean_edge = (area / outer.faces.len().max(1) as f64 * 4.0 / 3f64.sqrt()).sqrt();
    (mean_edge < target / CLUSTER_BELOW)
        .then(|| cluster::cluster(&outer.pos, &outer.faces, target / CLUSTER_CELL))
        .flatten()
}

/// Extracts the skeleton of a placed pipe. `progress(stage, fraction)` is called now and then.
pub fn extract(
    part: &Part,
    opts: &SkeletonOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SkeletonResult, SkeletonError> {
    let rb = end_radius(&part.bottom).ok_or(SkeletonError::NoEndFace { which: "bottom" })?;
    let rt = end_radius(&part.top).ok_or(SkeletonError::NoEndFace { which: "top" })?;
    let radius = rb.max(rt);
    let (cb, ct) = (part.bottom.centre, part.top.centre);
    let chord = (ct - cb).norm();
    if chord < radius {
        return Err(SkeletonError::TooShort {
            radius,
            length: chord,
        });
    }
    // 1. outer wall, capped
    let outer = surface::outer_surface(part);
    // 2. remesh to a pipe-size edge length (bounded vertex count for very long thin pipes)
    let area = outer.area();
    let mut target = radius * opts.edge_per_radius.clamp(0.05, 2.0);
    let max_tris = 16000.0;
    let tri_area = 0.433 * target * target;
    if area / tri_area > max_tris {
        target = (area / (0.433 * max_tris)).sqrt();
    }
    let clustered = cluster_first(&outer, area, target);
    let (rpos, rfaces) = match &clustered {
        Some(c) => (&c.pos[..], &c.faces[..]),
        None => (&outer.pos[..], &outer.faces[..]),
    };
    let mut m = remesh::remesh(rpos, rfaces, target, 3, progress);
    // the surface the refinement cuts: the clustered one when there is one (a cell's sagitta
    // from the input, a few µm on a pipe; the sections of a million-triangle mesh cost ten
    // times those of the clustered one), else the input mesh
    let clustered = clustered.map(|c| crate::mesh::Mesh {
        vertices: c.pos,
        faces: c.faces.iter().map(|f| f.map(|v| v as usize)).collect(),
    });
    // 3. contraction
    let mut lo = Point3::new(f64::MAX, f64::MAX, f64::MAX);
    let mut hi = Point3::new(f64::MIN, f64::MIN, f64::MIN);
    for p in &part.mesh.vertices {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let diag = (hi - lo).norm();
    let params = mcf::McfParams {
        w_h: opts.w_h,
        w_m: opts.w_m,
        w_l: opts.w_l,
        max_angle_deg: 110.0,
        min_edge: (0.002 * diag).min(0.1 * radius),
        area_tol: 1e-4,
        max_iter: 20,
        max_vertices: m.v_alive.iter().filter(|a| **a).count() * 3 / 2,
        ball_radius: 2.0 * radius,
    };
    let mut rest: Vec<(nalgebra::Vector3<f64>, f64)> =
        m.pos.iter().map(|p| (p.coords, 1.0)).collect();
    let _iters = mcf::contract(&mut m, &params, &mut rest, progress).map_err(|e| match e {
        mcf::McfFailure::Solver(s) => SkeletonError::Solver(s),
    })?;
    let g = mcf::surgery(&m, &rest);
    // 4. main path
    // a side arm reaching 1.5 radii off the path is a branch (the worst spur measured on the
    // test tubes reaches 0.33 radius; the 38 mm arm of a tee of radius 8, which MCF shortens
    // and partly folds into the main path, still reaches 2.3 radii)
    let raw = match graph::main_path(&g, &cb, &ct, 2.5 * radius, 1.5 * radius) {
        graph::PathOutcome::Path(p) => p,
        graph::PathOutcome::Disconnected => {
            // in a pipe hardly longer than it is wide the flow shrinks the tube to a blob
            // before it becomes a line: say that, not "separate shells"
            let half_width = [&part.bottom, &part.top]
                .iter()
                .flat_map(|f| f.outer.iter().map(|p| (p - f.centre).norm()))
                .fold(radius, f64::max);
            if chord < 2.0 * half_width {
                return Err(SkeletonError::Stubby {
                    length: chord,
                    half_width,
                });
            }
            return Err(SkeletonError::NoMainPath {
                bx: cb.x,
                by: cb.y,
                bz: cb.z,
                tx: ct.x,
                ty: ct.y,
                tz: ct.z,
            });
        }
        graph::PathOutcome::Branch { at, length } => {
            return Err(SkeletonError::Branch {
                x: at.x,
                y: at.y,
                z: at.z,
                length,
            })
        }
    };
    let raw = Skeleton {
        points: prune_end_spurs(raw, part, radius),
    };
    if !opts.refine {
        return Ok(SkeletonResult {
            refined: raw.clone(),
            raw,
        });
    }
    // 5. refinement: first guess from the end centres through the MCF curve
    let nb = -part.bottom.normal.into_inner();
    let nt = -part.top.normal.into_inner();
    // Drop the MCF path's ends near the end faces (the flow rounds them off), but only at the
    // ends: a coiled pipe (a helix) comes back below its base face's plane or beyond its top
    // face's, and dropping those points in the middle would make the guess cut across the coil.
    let pts = &raw.points;
    let i0 = pts
        .iter()
        .position(|p| (*p - cb).dot(&nb) > 0.75 * radius)
        .unwrap_or(pts.len());
    let i1 = pts
        .iter()
        .rposition(|p| (*p - ct).dot(&nt) > 0.75 * radius)
        .map_or(0, |i| i + 1);
    let mut guess = vec![cb];
    if i0 < i1 {
        guess.extend_from_slice(&pts[i0..i1]);
    }
    guess.push(ct);
    let prm = refine::RefineParams {
        spacing: opts.spacing_mm.max(1e-3),
        radius,
        bottom_dir: nb,
        top_dir: -nt,
        smooth_mm: opts.smooth_mm,
        tol: 1e-5,
        max_iter: 40,
    };
    let sections = clustered.as_ref().unwrap_or(&part.mesh);
    let pts = refine::refine(sections, &guess, &prm, progress);
    let refined = Skeleton { points: pts };
    let len = refined.length();
    if len < radius {
        return Err(SkeletonError::TooShort {
            radius,
            length: len,
        });
    }
    Ok(SkeletonResult { raw, refined })
}

#[cfg(test)]
mod tests;
