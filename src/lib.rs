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
//! plus [`profile`] (printer description), [`preview`] (pictures), [`specimen`] (the paper's flat
//! tensile and bending test specimens, planar programs) and [`fixtures`] (exact pipe
//! meshes for tests and examples). Geometry never does I/O; progress goes through a callback.

pub mod check;
pub mod curve;
pub mod fixtures;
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

pub use pipeline::{slice, slice_part, Error, SliceOptions, SliceResult};
