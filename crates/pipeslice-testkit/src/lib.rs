//! Exact pipe geometry for fixtures, tests and benchmarks: centrelines made of lines, circular
//! arcs and helices, closed plane sections (circle, ellipse), closed hollow or solid meshes whose
//! vertices lie on the exact surface, and exact distances to that surface.
//!
//! # Conventions
//! * A [`Centreline`] starts at the origin with unit tangent +Z. Its rotation-minimizing frame
//!   (RMF, parallel transport) starts as the identity: local x = X, local y = Y, tangent = Z.
//! * A [`Section`] is a closed plane curve in the local (x, y) plane, counter-clockwise.
//! * The pipe surface is X(s, t) = C(s) + F(s)·q(t) with C the centreline, F(s) the RMF (columns
//!   local x, local y, tangent) and q(t) the section (z = 0). Because F is rotation-minimizing,
//!   ∂X/∂s = T(s)·(1 − κ(s) N(s)·q) is parallel to the tangent, so the surface normal lies in the
//!   section plane. Hence the nearest surface point of any point p (close enough to the wall that
//!   normal planes do not cross) lies in p's own normal plane, and *in-plane distances are true
//!   3D distances*: [`PipeSpec::signed_distance_outer`] is exact.
//! * The exact volume of such a pipe is L·(A_outer − A_bore) (sections centred on the
//!   centreline, Pappus–Guldin for tubes).
//!
//! # Modules (private; everything is re-exported here)
//! * `centreline`: [`Piece`]s (line, arc, helix) and the [`Centreline`] with its RMF frame.
//! * `section`: closed plane [`Section`]s (circle, ellipse) with exact arc length and distance.
//! * `pipe`: the [`PipeSpec`], the projection of a point to (s, local x y), exact distances, volume.
//! * `tube_mesh`: a spec's closed hollow or solid mesh (rings, zipped end caps), its
//!   [`Part`](pipeslice::mesh::Part), and [`closed_edge_count`], the check of a closed mesh.
//! * `catalogue`: the fixtures: [`paper_fixtures`], [`bent_fixtures`], [`skeleton_tubes`].
//! * `tee`: [`tee_triangles`], a T piece (a branch the slicer must refuse).
//! * `synthetic`: [`SyntheticPipe`], a straight pipe's program written by hand (for `check`, `preview`).
//! * `loft`: CAD-like lofted tubes ([`loft_triangles`], rings, collars) and damaged exports
//!   ([`cracked`], [`split_wall_tube_triangles`]).

mod catalogue;
mod centreline;
mod loft;
mod pipe;
mod section;
mod synthetic;
mod tee;
mod tube_mesh;

pub use catalogue::{bent_fixtures, paper_fixtures, skeleton_tubes, tight60};
pub use centreline::{Centreline, Piece};
pub use loft::{
    circle_ring, collar_tube_triangles, cracked, loft_triangles, rounded_square_ring,
    split_wall_tube_triangles, LoftFace,
};
pub use pipe::PipeSpec;
pub use section::Section;
pub use synthetic::SyntheticPipe;
pub use tee::tee_triangles;
pub use tube_mesh::closed_edge_count;

#[cfg(test)]
mod tests {
    use super::*;

    /// `cases` property-test cases from a fixed seed (`PROPTEST_RNG_SEED` explores others).
    pub(crate) fn seeded(cases: u32) -> proptest::test_runner::Config {
        let mut c = proptest::test_runner::Config {
            cases,
            ..proptest::test_runner::Config::default()
        };
        if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
            c.rng_seed = proptest::test_runner::RngSeed::Fixed(20_261_216);
        }
        c
    }

    pub(crate) fn all_specs() -> Vec<PipeSpec> {
        let mut v = paper_fixtures();
        v.extend(skeleton_tubes());
        v
    }
}
