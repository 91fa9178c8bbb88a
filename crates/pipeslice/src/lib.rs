//! # pipeslice
//!
//! An axial 5-axis slicer for pipes, after Zhang et al., "Research and Implementation of Axial 3D
//! Printing Method for PLA Pipes", Applied Sciences 2020, 10(13):4680.
//!
//! The pipeline, one module per stage, one data type per stage boundary:
//!
//! | stage | module | output type |
//! |---|---|---|
//! | read STL | [`stl`] | [`stl::StlData`] |
//! | weld, check, place in the part frame | [`mesh`] | [`mesh::Part`] |
//! | mean-curvature-flow skeleton, refined | [`skeleton`] | [`skeleton::Skeleton`] |
//! | Bezier S(u) and bottom contour L(t) | [`curve`] | [`curve::SkeletonCurve`], [`curve::ClosedCurve`] |
//! | arc-length slices, tangent-plane points (eq. 2–14) | [`slicing`] | [`slicing::Toolpath`] |
//! | machine coordinates (eq. 15–16) | [`kinematics`] | [`kinematics::MachineProgram`] |
//! | Marlin G-code | [`gcode`] | text |
//!
//! plus [`profile`] (printer description), [`preview`] (pictures), [`text`] (numbers as text for
//! the G-code and messages), [`specimen`] (the paper's flat
//! tensile and bending test specimens, planar programs). Exact pipe meshes for tests and
//! examples are in the `pipeslice-testkit` crate, the geometry kernel in `pipeslice-geom`. Geometry never does I/O; progress goes through a callback.

pub mod check;
pub mod curve;
pub mod gcode;
pub mod kinematics;
pub mod mesh;
pub mod par;
pub mod pipeline;
pub mod preview;
pub mod profile;
pub mod skeleton;
pub mod slicing;
pub mod specimen;
pub mod stl;
pub mod text;

pub use pipeline::{
    run_stages, skeleton_stages, slice, slice_part, Error, SkeletonStages, SliceOptions,
    SliceResult, Sliced,
};

/// A small seeded generator for the unit tests' random scenes: uniform in [0, 1), the same
/// sequence for the same seed (Knuth's MMIX LCG, the top 53 bits).
#[cfg(test)]
pub(crate) fn unit_rng(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed | 1;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Property-test settings for the unit tests: `cases` cases from a fixed seed, so every run
/// tests the same inputs; `PROPTEST_RNG_SEED` (any u64) explores others.
#[cfg(test)]
pub(crate) fn proptest_config(cases: u32) -> proptest::test_runner::Config {
    let mut c = proptest::test_runner::Config {
        cases,
        ..proptest::test_runner::Config::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = proptest::test_runner::RngSeed::Fixed(20_261_216);
    }
    c
}
