//! Curves: the Bezier skeleton curve S(u) (eq. 1), its arc length (eq. 2–3), and the closed
//! bottom contour L(t) (eq. 4–6). OWNER: helper "fixtures+curve" — replace this placeholder.

use nalgebra::{Point2, Point3, Vector2, Vector3};
use thiserror::Error;

/// Why a curve cannot be fitted.
#[derive(Debug, Error)]
pub enum CurveError {
    /// Placeholder.
    #[error("{0}")]
    Fit(String),
}

/// One cubic Bezier segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubicBezier {
    /// Control points.
    pub p: [Point3<f64>; 4],
}

/// Piecewise cubic Bezier S(u), u ∈ [0, 1]; segment k covers [k/n, (k+1)/n]; G1 at the joints.
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonCurve {
    /// The segments, bottom to top.
    pub segments: Vec<CubicBezier>,
}

impl SkeletonCurve {
    /// S(u).
    pub fn point(&self, u: f64) -> Point3<f64> {
        let _ = u;
        todo!()
    }
    /// S′(u).
    pub fn d1(&self, u: f64) -> Vector3<f64> {
        let _ = u;
        todo!()
    }
    /// Total arc length S (eq. 2).
    pub fn length(&self) -> f64 {
        todo!()
    }
    /// u with arc length `s` from u = 0 (eq. 3).
    pub fn u_at_length(&self, s: f64) -> f64 {
        let _ = s;
        todo!()
    }
}

/// Closed plane curve L(t) (eq. 4), t ∈ [0, 2π) the polar angle about the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedCurve {
    /// Fourier coefficients of r(t): r = a[0] + Σ a[k] cos kt + b[k] sin kt.
    pub a: Vec<f64>,
    /// Sine coefficients, b[0] unused.
    pub b: Vec<f64>,
}

impl ClosedCurve {
    /// L(t).
    pub fn point(&self, t: f64) -> Point2<f64> {
        let _ = t;
        todo!()
    }
    /// L′(t).
    pub fn d1(&self, t: f64) -> Vector2<f64> {
        let _ = t;
        todo!()
    }
}

/// Fits a closed contour to an ordered loop of points around the origin.
pub fn fit_contour(points: &[Point2<f64>]) -> Result<ClosedCurve, CurveError> {
    let _ = points;
    todo!()
}

// ---- lead's temporary stubs of the agreed API (replaced by the fixtures+curve helper's module) ----
/// End constraints of [`fit_skeleton`].
#[derive(Debug, Clone)]
pub struct EndConstraints {
    /// S(0).
    pub start: Point3<f64>,
    /// Direction of S′(0).
    pub start_dir: nalgebra::Unit<Vector3<f64>>,
    /// S(1).
    pub end: Point3<f64>,
    /// Direction of S′(1).
    pub end_dir: nalgebra::Unit<Vector3<f64>>,
}
/// Fits S(u).
pub fn fit_skeleton(points: &[Point3<f64>], ends: &EndConstraints, tol: f64) -> Result<SkeletonCurve, CurveError> {
    let _ = (points, ends, tol);
    todo!()
}
impl SkeletonCurve {
    /// S″(u).
    pub fn d2(&self, u: f64) -> Vector3<f64> { let _ = u; todo!() }
    /// Arc length to u.
    pub fn length_to(&self, u: f64) -> f64 { let _ = u; todo!() }
    /// Max distance.
    pub fn max_distance_to(&self, p: &[Point3<f64>]) -> f64 { let _ = p; todo!() }
}
impl ClosedCurve {
    /// Outward normal.
    pub fn outward_normal(&self, t: f64) -> nalgebra::Unit<Vector2<f64>> { let _ = t; todo!() }
    /// Length.
    pub fn length(&self) -> f64 { todo!() }
    /// Offset point.
    pub fn offset_point(&self, t: f64, d: f64) -> Point2<f64> { let _ = (t, d); todo!() }
    /// Offset length.
    pub fn offset_length(&self, d: f64) -> f64 { let _ = d; todo!() }
    /// Offset t at length.
    pub fn offset_t_at_length(&self, s: f64, d: f64) -> f64 { let _ = (s, d); todo!() }
}
