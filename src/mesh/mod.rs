//! Triangle soup → welded, checked, oriented mesh, placed in the *part frame*:
//! the bottom end face on z = 0 centred at the origin, the pipe going up +Z (paper 3.2.1).
//! OWNER: helper "stl+mesh" — replace this placeholder.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use thiserror::Error;

/// An indexed triangle mesh, outward-oriented (counter-clockwise seen from outside).
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`.
    pub faces: Vec<[usize; 3]>,
}

/// A planar end face of the pipe.
#[derive(Debug, Clone)]
pub struct EndFace {
    /// Area centroid of the face region.
    pub centre: Point3<f64>,
    /// Outward unit normal (out of the part).
    pub normal: Unit<Vector3<f64>>,
    /// Outer boundary loop, ordered counter-clockwise seen from outside the part.
    pub outer: Vec<Point3<f64>>,
    /// Inner boundary loops (the bore), if the pipe is hollow.
    pub holes: Vec<Vec<Point3<f64>>>,
    /// Area of the face region, mm².
    pub area: f64,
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
}

/// Why a mesh cannot be used.
#[derive(Debug, Error)]
pub enum MeshError {
    /// Placeholder.
    #[error("{0}")]
    NotAPipe(String),
}

/// Welds, checks, repairs and places a triangle soup (see module docs).
pub fn prepare(triangles: &[crate::stl::Triangle], opts: &PrepareOptions) -> Result<Part, MeshError> {
    let _ = (triangles, opts);
    todo!("mesh prepare")
}

pub mod section;
pub use section::{plane_section, SectionLoop};
