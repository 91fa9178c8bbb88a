//! # pipeslice-geom
//!
//! pipeslice's geometry kernel: the questions every stage asks of triangles, planes and polygons,
//! answered once. It depends on nalgebra (and i_overlay for polygon offsets) only and knows nothing of pipes, printers or files.
//!
//! | module | owns |
//! |---|---|
//! | [`mesh`] | the indexed triangle mesh, area, volume, bounding box |
//! | [`query`] | closest point on a triangle (Ericson 5.1.5) and on a segment |
//! | [`section`] | plane sections of a mesh, chained by edge identity |
//! | [`section_index`] | many plane sections of one mesh: face runs with boxes, skipped when wholly on one side |
//! | [`distance`] | signed distance to a closed mesh (BVH, pseudo-normals), nearest triangle and its normal |
//! | [`polygon`] | rings: signed area, containment, erosion, simplification, spike removal, inradius bound |
//! | [`grid`] | uniform hash grids of points and triangles (nearest point, closest surface point) |
//! | [`par`] | two jobs at once on scoped threads ([`par::join`]) |

pub mod distance;
pub mod grid;
pub mod mesh;
pub mod par;
pub mod polygon;
pub mod query;
pub mod section;
pub mod section_index;
pub mod slab;

pub use mesh::Mesh;

/// √(x² + y²), the length of a plane vector, as the processor computes it (two products, a
/// sum, a square root). `f64::hypot` is a library call of about 50 instructions, for its care
/// with overflow and its last bit, which lengths in millimetres never need: the support's rings
/// ask millions.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// The larger of `a` and `b` as one `maxsd` (`maxpd` in a vector loop): `b` when they are
/// unordered (a NaN), so `f64::max`'s value wherever `b` is not a NaN. `f64::max` takes three or
/// four instructions for its NaN rule; a hot loop over finite numbers needs none of it.
#[inline(always)]
pub fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of `a` and `b` as one `minsd` (`minpd`): `b` when they are unordered (a NaN), so
/// `f64::min`'s value wherever `b` is not a NaN.
#[inline(always)]
pub fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}
