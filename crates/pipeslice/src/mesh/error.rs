//! Why a mesh cannot be used: [`MeshError`], each variant saying what is wrong and how to fix it.

use super::*;

/// Why a mesh cannot be used.
#[derive(Debug, Error)]
pub enum MeshError {
    /// Any other reason the model is not a pipe.
    #[error("{0}")]
    NotAPipe(String),
    /// No triangles at all.
    #[error("the model has no triangles; export it again")]
    Empty,
    /// The scale option is not a positive finite number.
    #[error("the scale {0} is not a positive finite number; give a scale such as 1 or 25.4")]
    BadScale(f64),
    /// A coordinate is NaN or infinite (perhaps after scaling).
    #[error(
        "triangle {triangle} (0-based) has a coordinate that is not finite after scaling; \
         repair the model or use a smaller scale"
    )]
    NonFinite {
        /// Index of the triangle in the input.
        triangle: usize,
    },
    /// Every triangle is degenerate.
    #[error(
        "all {count} triangles are degenerate (zero area): the model is empty or flat; export \
         it again as a solid"
    )]
    AllDegenerate {
        /// Number of triangles.
        count: usize,
    },
    /// An edge is used by more than two faces.
    #[error(
        "the mesh is not manifold: {edges} edge(s) are shared by more than two faces, the first \
         (used by {faces} faces) at {}; merge the bodies or repair the mesh in your CAD tool \
         and export a single closed solid", fmt_p(.at)
    )]
    NonManifold {
        /// Number of such edges.
        edges: usize,
        /// Faces on the first one.
        faces: usize,
        /// Midpoint of the first one, file frame (scaled).
        at: Point3<f64>,
    },
    /// The surface is one-sided (Möbius-like): no consistent winding exists.
    #[error(
        "the surface cannot be oriented consistently (it is one-sided) near {}; repair the mesh \
         in your CAD tool", fmt_p(.at)
    )]
    NonOrientable {
        /// A point where the conflict was found.
        at: Point3<f64>,
    },
    /// Holes too large to close automatically.
    #[error(
        "the mesh has {count} hole(s) too large to close automatically; the largest (perimeter \
         {perimeter:.2} mm, {edges} edges) is around {}: close it in your CAD tool or export as \
         a closed solid (holes are closed only when their perimeter is under 1 % of the model's \
         size, or when they have at most 8 edges and are flat or a crack)", fmt_p(.at)
    )]
    LargeHoles {
        /// Number of large holes.
        count: usize,
        /// Perimeter of the largest, mm.
        perimeter: f64,
        /// Its number of edges.
        edges: usize,
        /// Centre of its boundary loop, file frame (scaled).
        at: Point3<f64>,
    },
    /// Several separate bodies of similar size.
    #[error(
        "the model has {} separate bodies{}; a pipe is one body: delete the extra bodies or \
         export only the pipe", .bodies.len(), list_bodies(.bodies)
    )]
    MultipleBodies {
        /// The bodies, largest first.
        bodies: Vec<BodyInfo>,
    },
    /// Closed bodies that overlap each other.
    #[error(
        "the model has {count} closed bodies that overlap each other (e.g. around {}): the \
         export was never merged; unite the bodies (boolean union) in your CAD tool and export \
         one solid", fmt_p(.at)
    )]
    OverlappingBodies {
        /// Number of bodies.
        count: usize,
        /// A vertex of one body inside another.
        at: Point3<f64>,
    },
    /// The closed surface encloses no volume.
    #[error(
        "the closed surface encloses no volume (it is flat or its halves cancel); export the \
         model as a solid"
    )]
    ZeroVolume,
    /// Not exactly two planar end faces.
    #[error(
        "no two planar end faces found: {found}; a pipe needs two flat end faces bounded by \
         sharp edges (cut the ends flat in your CAD tool)"
    )]
    NoEndFaces {
        /// What was found instead.
        found: String,
    },
    /// More than two planar faces between smooth walls, all parallel and stacked along one
    /// axis: the shoulders of collars or flanges, not a branch.
    #[error(
        "the section changes along the pipe (a collar, a flange or a step?): it has {faces} \
         planar faces between its walls, all parallel and centred on one axis ({stations}), \
         where a pipe of constant section has only its 2 end faces; pipeslice prints pipes of \
         constant section only: remove the collars in your CAD tool and slice the plain tube \
         (print the collars separately){found}"
    )]
    SectionSteps {
        /// Number of planar faces found.
        faces: usize,
        /// Where they are along the axis.
        stations: String,
        /// Their areas and centres.
        found: String,
    },
    /// More than two planar end faces between smooth walls: a Y or T piece.
    #[error(
        "the model branches (a Y or T piece?): it has {ends} planar end faces, a pipe has \
         exactly 2; every axial path runs from one end face to the other, so a branch cannot be \
         printed as one pipe: split the model at the junction in your CAD tool and slice each \
         arm on its own{found}"
    )]
    Branch {
        /// Number of end faces found.
        ends: usize,
        /// Their areas and centres.
        found: String,
    },
}

pub(super) fn fmt_p(p: &Point3<f64>) -> String {
    // never "-0.000": a message should not depend on the sign of a rounding error
    let f = |v: f64| crate::text::num(v, 3);
    format!("({}, {}, {})", f(p.x), f(p.y), f(p.z))
}

pub(super) fn list_bodies(bodies: &[BodyInfo]) -> String {
    let mut s = String::new();
    for (i, b) in bodies.iter().enumerate().take(10) {
        s.push_str(&format!(
            "; body {}: {} triangles, area {:.1} mm², from {} to {}",
            i + 1,
            b.triangles,
            b.area,
            fmt_p(&b.min),
            fmt_p(&b.max)
        ));
    }
    if bodies.len() > 10 {
        s.push_str(&format!("; and {} more", bodies.len() - 10));
    }
    s
}

/// One connected body, as listed in [`MeshError::MultipleBodies`].
#[derive(Debug, Clone, PartialEq)]
pub struct BodyInfo {
    /// Number of triangles.
    pub triangles: usize,
    /// Surface area, mm².
    pub area: f64,
    /// Bounding box minimum.
    pub min: Point3<f64>,
    /// Bounding box maximum.
    pub max: Point3<f64>,
}
