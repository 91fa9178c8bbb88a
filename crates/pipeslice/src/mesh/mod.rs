//! Triangle soup → welded, checked, oriented mesh, placed in the *part frame*:
//! the bottom end face on z = 0 centred at the origin, the pipe going up +Z (paper 3.2.1).
//!
//! [`prepare`] runs these steps, each repair reported as one line in [`Part::warnings`]:
//!
//! 1. apply [`PrepareOptions::scale`]; every coordinate must stay finite;
//! 2. weld vertices closer than `1e-6 ×` the bounding-box diagonal (grid hashing, first vertex
//!    in file order wins: deterministic);
//! 3. drop degenerate triangles (two corners welded, or height below the weld tolerance); the
//!    neighbour across the long edge of a collapsed (collinear) triangle is split at its middle
//!    corner, so no T-junction is left;
//! 4. remove duplicate faces (same three vertices);
//! 5. refuse edges shared by more than two faces ([`MeshError::NonManifold`]);
//! 6. make the winding consistent in every connected body (breadth-first over shared edges);
//! 7. drop debris: bodies under 2 % of the largest body's area (a printing tab, a stray shell);
//! 8. close small holes (perimeter ≤ 1 % of the diagonal; or ≤ 8 edges and either flat, a lost
//!    facet or two, or a crack between vertices that should have been welded), refuse others;
//! 9. refuse several bodies (overlapping ones: the export was never merged);
//! 10. flip all faces when the signed volume is negative (inward normals);
//! 11. find the two planar end faces: regions of faces joined across smooth edges (dihedral
//!     ≤ 30°), planar (normals within 0.5° of the area-weighted normal, vertices within
//!     `1e-4 ×` diagonal of its plane), whose neighbouring regions are all curved (so the
//!     faces of a box are not end faces, and neither are the flat facet strips of a tube's
//!     wall, which merge with the rest of the wall across their smooth edges);
//! 12. place: base end face (lowest centroid in file Z, or the other one) centred at the origin
//!     with its outward normal along −Z; rotation about Z canonical (top centre in the +X half
//!     of the XZ plane; else the base outline's longest principal axis along +X; else a peak
//!     of its lowest angular harmonic, such as a vertex of a regular polygon, on +X).

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rustc_hash::{FxHashMap, FxHashSet};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use thiserror::Error;

pub use pipeslice_geom::mesh::{bbox_of, Mesh};

mod ends;
mod error;
mod holes;
mod placement;
mod repair;
mod topology;
mod weld;

pub use ends::end_faces_of;
use ends::*;
use error::*;
pub use error::{BodyInfo, MeshError};
use holes::*;
use placement::*;
use repair::*;
pub use repair::{repair, Repaired};
use topology::*;
use weld::*;

/// A planar end face of the pipe.
#[derive(Debug, Clone)]
pub struct EndFace {
    /// Area centroid of the face region.
    pub centre: Point3<f64>,
    /// Outward unit normal (out of the part).
    pub normal: Unit<Vector3<f64>>,
    /// Outer boundary loop, ordered counter-clockwise seen from outside the part (from the side
    /// `normal` points to).
    pub outer: Vec<Point3<f64>>,
    /// Inner boundary loops (the bore), if the pipe is hollow. Like [`SectionLoop`]
    /// holes they run clockwise seen from outside (material on the left of every loop).
    pub holes: Vec<Vec<Point3<f64>>>,
    /// Area of the face region, mm².
    pub area: f64,
}

impl EndFace {
    fn transformed(&self, iso: &Isometry3<f64>) -> EndFace {
        let tr = |l: &Vec<Point3<f64>>| l.iter().map(|p| iso * p).collect::<Vec<_>>();
        EndFace {
            centre: iso * self.centre,
            normal: Unit::new_normalize(iso.rotation * self.normal.into_inner()),
            outer: tr(&self.outer),
            holes: self.holes.iter().map(tr).collect(),
            area: self.area,
        }
    }
}

/// Which end face becomes the base (z = 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BaseEnd {
    /// The end face lowest in the file's Z.
    #[default]
    Lowest,
    /// The other one.
    Other,
}

/// Options of [`prepare`].
#[derive(Debug, Clone, Default)]
pub struct PrepareOptions {
    /// Which end face is the base.
    pub base: BaseEnd,
    /// Scale applied to the file's coordinates first (1.0 = millimetres).
    pub scale: Option<f64>,
}

/// The model, checked and placed in the part frame.
#[derive(Debug, Clone)]
pub struct Part {
    /// The mesh in the part frame.
    pub mesh: Mesh,
    /// File frame (after scaling) → part frame.
    pub to_part: Isometry3<f64>,
    /// Bottom end face, part frame: centre at the origin, normal −Z.
    pub bottom: EndFace,
    /// Top end face, part frame.
    pub top: EndFace,
    /// Which end was chosen as the base.
    pub base: BaseEnd,
    /// One line per repair or oddity.
    pub warnings: Vec<String>,
    /// Indices into `mesh.faces` of the faces forming the bottom end face, ascending.
    pub bottom_faces: Vec<usize>,
    /// Indices into `mesh.faces` of the faces forming the top end face, ascending.
    pub top_faces: Vec<usize>,
    /// The weld tolerance used, mm (part-frame units).
    pub weld_tolerance: f64,
}

impl Part {
    /// True when the pipe has a bore: an end face has at least one hole.
    pub fn is_hollow(&self) -> bool {
        !self.bottom.holes.is_empty() || !self.top.holes.is_empty()
    }

    /// Axis-aligned bounding box of the part-frame mesh, `(min, max)`.
    pub fn bbox(&self) -> (Point3<f64>, Point3<f64>) {
        self.mesh
            .bbox()
            .unwrap_or((Point3::origin(), Point3::origin()))
    }

    /// Face indices (into `mesh.faces`) of the end faces, `[bottom, top]`. The skeleton stage
    /// closes the tube by removing or keeping these; every other face is wall (outer or bore).
    pub fn end_face_faces(&self) -> [&[usize]; 2] {
        [&self.bottom_faces, &self.top_faces]
    }
}

/// Welds, checks, repairs and places a triangle soup (see module docs).
pub fn prepare(
    triangles: &[crate::stl::Triangle],
    opts: &PrepareOptions,
) -> Result<Part, MeshError> {
    let Repaired {
        mut mesh,
        warnings,
        diagonal: diag,
        weld_tolerance: tol,
        adjacency: adj,
    } = repair(triangles, opts.scale)?;
    // 11. end faces
    let ends = find_end_faces(&mesh, &adj, diag)?;
    // 12. placement
    let (bi, ti) = match opts.base {
        BaseEnd::Lowest => {
            if ends[1].face.centre.z < ends[0].face.centre.z {
                (1, 0)
            } else {
                (0, 1)
            }
        }
        BaseEnd::Other => {
            if ends[1].face.centre.z < ends[0].face.centre.z {
                (0, 1)
            } else {
                (1, 0)
            }
        }
    };
    let to_part = placement(&ends[bi].face, &ends[ti].face, diag);
    for v in &mut mesh.vertices {
        *v = to_part * *v;
    }
    let mut bottom = ends[bi].face.transformed(&to_part);
    bottom.centre = Point3::origin();
    let top = ends[ti].face.transformed(&to_part);
    Ok(Part {
        mesh,
        to_part,
        bottom,
        top,
        base: opts.base,
        warnings,
        bottom_faces: ends[bi].faces.clone(),
        top_faces: ends[ti].faces.clone(),
        weld_tolerance: tol,
    })
}

pub use pipeslice_geom::section;
pub use pipeslice_geom::section_index::SectionIndex;
pub use section::{plane_section, SectionLoop};

#[cfg(test)]
mod tests;
