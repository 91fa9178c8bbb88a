//! Curves: the Bezier skeleton curve S(u) (eq. 1), its arc length (eq. 2–3), and the closed
//! bottom contour L(t) (eq. 4–6), plus the numerics they need: adaptive Gauss–Kronrod
//! integration ([`integrate`]) and safeguarded Newton inversion of monotone functions
//! ([`solve_monotone`]).
//!
//! * [`fit_skeleton`] fits a G1 piecewise cubic Bezier to ordered skeleton points with
//!   Schneider's algorithm ("An algorithm for automatically fitting digitized curves", Graphics
//!   Gems, 1990), with exact end points and end tangent directions.
//! * [`fit_contour`] fits r(t), t the polar angle about the origin (paper Fig. 9), as a Fourier
//!   series to the vertices of a star-shaped loop.
//!
//! The submodules (private; everything is re-exported here):
//! `quadrature` (Gauss–Kronrod integration, monotone inversion), `bezier` (S(u) and its arc
//! length, eq. 1–3), `fit` (Schneider's fit of S(u) to the skeleton points), `contour` (L(t),
//! its offsets and arc length, eq. 4–6, and its Fourier fit).

mod bezier;
mod contour;
mod fit;
mod quadrature;

pub use bezier::{CubicBezier, SkeletonCurve};
pub use contour::{
    chordal_deviation, fit_contour, ClosedCurve, CONTOUR_CHORDAL_CAP, CONTOUR_FIT_LIMIT,
    CONTOUR_FIT_TOL, MAX_HARMONICS,
};
pub use fit::{fit_skeleton, EndConstraints, MAX_SEGMENTS};
pub use quadrature::{integrate, solve_monotone};

/// The curve stage's output: the fitted geometry of a pipe of constant section: S(u), and the bottom section's outer
/// contour L(t) and bore (part frame, z = 0).
#[derive(Debug, Clone)]
pub struct PipeModel {
    /// The skeleton curve S(u), S(0) = origin, S′(0) ∥ +Z.
    pub skeleton: SkeletonCurve,
    /// Outer contour of the bottom section, L(t).
    pub outer: ClosedCurve,
    /// Bore contour of the bottom section, if hollow.
    pub bore: Option<ClosedCurve>,
}

use thiserror::Error;

/// Why a curve cannot be fitted.
#[derive(Debug, Error)]
pub enum CurveError {
    /// Generic fitting failure.
    #[error("{0}")]
    Fit(String),
    /// Too few points.
    #[error(
        "only {got} usable points to fit a curve, at least {need} are needed: \
         sample the skeleton or contour more densely"
    )]
    TooFewPoints {
        /// Points given (after removing repeated points).
        got: usize,
        /// Points needed.
        need: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error(
        "point {index} has a non-finite coordinate: the input geometry is corrupt, \
         check the mesh and the skeleton extraction"
    )]
    NonFinite {
        /// Index of the offending point (or usize::MAX for the end constraints).
        index: usize,
    },
    /// The tolerance is not positive.
    #[error("the fitting tolerance {tol} mm must be a positive finite number")]
    BadTolerance {
        /// The tolerance given.
        tol: f64,
    },
    /// The tolerance was not reached within the segment budget.
    #[error(
        "the skeleton curve still deviates {max_error:.4} mm from the points after {segments} \
         Bezier segments (tolerance {tol} mm): the skeleton points are noisy or kinked; \
         raise the tolerance or smooth the skeleton"
    )]
    ToleranceNotReached {
        /// Segments used.
        segments: usize,
        /// Largest point distance reached.
        max_error: f64,
        /// The tolerance asked for.
        tol: f64,
    },
    /// The contour is not star-shaped about the origin.
    #[error(
        "the contour is not star-shaped about its centre: its polar angle turns back at point \
         {index} ({x:.3}, {y:.3}); the pipe section must be seen whole from its centre \
         (convex or nearly so) for the polar-angle contour L(t) of the paper"
    )]
    NotStarShaped {
        /// Index of the offending point.
        index: usize,
        /// Its x.
        x: f64,
        /// Its y.
        y: f64,
    },
}
