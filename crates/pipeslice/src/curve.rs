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

use nalgebra::{DMatrix, DVector, Point2, Point3, Unit, Vector2, Vector3};
use std::f64::consts::TAU;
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

// ---------------------------------------------------------------------------------------------
// Numerics
// ---------------------------------------------------------------------------------------------

/// Kronrod nodes (positive half, descending) of the 15-point rule.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod weights.
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_18,
    0.140_653_259_715_525_92,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_83,
];
/// Gauss 7-point weights at XGK[1], XGK[3], XGK[5], XGK[7].
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// G7K15 on one interval: (Kronrod value, error estimate, ∫|f| estimate). The error estimate
/// is QUADPACK's: |K15 − G7| scaled by (200·|K15 − G7| / ∫|f − mean|)^1.5, which tracks the
/// true error of the Kronrod value for smooth integrands far better than |K15 − G7| itself.
fn gk15(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut fv = [(0.0, 0.0); 7];
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    let mut abs = WGK[7] * fc.abs();
    for (j, v) in fv.iter_mut().enumerate() {
        let x = h * XGK[j];
        let (f1, f2) = (f(c - x), f(c + x));
        *v = (f1, f2);
        k += WGK[j] * (f1 + f2);
        abs += WGK[j] * (f1.abs() + f2.abs());
        if j % 2 == 1 {
            g += WG[j / 2] * (f1 + f2);
        }
    }
    let mean = 0.5 * k;
    let mut asc = WGK[7] * (fc - mean).abs();
    for (j, (f1, f2)) in fv.iter().enumerate() {
        asc += WGK[j] * ((f1 - mean).abs() + (f2 - mean).abs());
    }
    let asc = asc * h.abs();
    let mut err = ((k - g) * h).abs();
    if asc != 0.0 && err != 0.0 {
        err = asc * (200.0 * err / asc).powf(1.5).min(1.0);
    }
    (k * h, err, abs * h.abs())
}

/// ∫_a^b f by adaptive Gauss–Kronrod (G7K15) bisection: an interval is accepted when its error
/// estimate (QUADPACK's) is below `rel_tol` (at least 1e-15) times the estimated ∫|f| over
/// [a, b], prorated by its width. Deterministic (fixed subdivision order); depth limited to 50
/// bisections.
pub fn integrate(f: impl Fn(f64) -> f64, a: f64, b: f64, rel_tol: f64) -> f64 {
    if a == b || !a.is_finite() || !b.is_finite() {
        return 0.0;
    }
    let (whole, err, absint) = gk15(&f, a, b);
    let tol = rel_tol.max(1e-15) * absint.max(f64::MIN_POSITIVE);
    if err <= tol {
        return whole;
    }
    let width = (b - a).abs();
    let mut sum = 0.0;
    let mut stack = vec![(a, b, 0u32)];
    while let Some((lo, hi, depth)) = stack.pop() {
        let (v, e, _) = gk15(&f, lo, hi);
        if e <= tol * (hi - lo).abs() / width || depth >= 50 {
            sum += v;
        } else {
            let mid = 0.5 * (lo + hi);
            stack.push((mid, hi, depth + 1));
            stack.push((lo, mid, depth + 1));
        }
    }
    sum
}

/// Solves F(x) = target for x in [lo, hi], F monotone (increasing or decreasing) with
/// derivative dF: Newton steps, replaced by bisection whenever a step leaves the current bracket.
/// Stops when |F(x) − target| ≤ `abs_tol` or the bracket collapses to adjacent floats; always
/// converges for monotone F. A target outside [F(lo), F(hi)] gives the nearer end.
pub fn solve_monotone(
    f: impl Fn(f64) -> f64,
    df: impl Fn(f64) -> f64,
    target: f64,
    lo: f64,
    hi: f64,
    abs_tol: f64,
) -> f64 {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let glo = f(lo) - target;
    let ghi = f(hi) - target;
    if glo.abs() <= abs_tol {
        return lo;
    }
    if ghi.abs() <= abs_tol {
        return hi;
    }
    let increasing = ghi >= glo;
    if (glo > 0.0) == (ghi > 0.0) {
        return if glo.abs() <= ghi.abs() { lo } else { hi };
    }
    // Linear interpolation as the first guess.
    let mut x = lo + (hi - lo) * (-glo / (ghi - glo));
    if !(x > lo && x < hi) {
        x = 0.5 * (lo + hi);
    }
    for _ in 0..200 {
        let g = f(x) - target;
        if g.abs() <= abs_tol || !g.is_finite() {
            return x;
        }
        if (g < 0.0) == increasing {
            lo = x;
        } else {
            hi = x;
        }
        let d = df(x);
        let mut next = x - g / d;
        if !(next > lo && next < hi && next.is_finite()) {
            next = 0.5 * (lo + hi);
        }
        if next == x || hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()) {
            return next;
        }
        x = next;
    }
    x
}

// ---------------------------------------------------------------------------------------------
// Bezier skeleton curve
// ---------------------------------------------------------------------------------------------

/// One cubic Bezier segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubicBezier {
    /// Control points.
    pub p: [Point3<f64>; 4],
}

impl CubicBezier {
    /// B(v), v ∈ [0, 1].
    pub fn point(&self, v: f64) -> Point3<f64> {
        let w = 1.0 - v;
        let [p0, p1, p2, p3] = self.p;
        Point3::from(
            p0.coords * (w * w * w)
                + p1.coords * (3.0 * w * w * v)
                + p2.coords * (3.0 * w * v * v)
                + p3.coords * (v * v * v),
        )
    }

    /// B′(v).
    pub fn d1(&self, v: f64) -> Vector3<f64> {
        let w = 1.0 - v;
        let [p0, p1, p2, p3] = self.p;
        ((p1 - p0) * (w * w) + (p2 - p1) * (2.0 * w * v) + (p3 - p2) * (v * v)) * 3.0
    }

    /// B″(v).
    pub fn d2(&self, v: f64) -> Vector3<f64> {
        let [p0, p1, p2, p3] = self.p;
        let (p0, p1, p2, p3) = (p0.coords, p1.coords, p2.coords, p3.coords);
        ((p2 - p1 * 2.0 + p0) * (1.0 - v) + (p3 - p2 * 2.0 + p1) * v) * 6.0
    }

    /// Arc length of the segment, mm.
    pub fn length(&self) -> f64 {
        integrate(|v| self.d1(v).norm(), 0.0, 1.0, 1e-13)
    }
}

/// Piecewise cubic Bezier S(u), u ∈ [0, 1]; segment k covers [k/n, (k+1)/n]; G1 at the joints.
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonCurve {
    /// The segments, bottom to top.
    pub segments: Vec<CubicBezier>,
}

impl SkeletonCurve {
    /// Segment index and local parameter of u (clamped to [0, 1]).
    fn locate(&self, u: f64) -> (usize, f64) {
        let n = self.segments.len();
        if n == 0 {
            return (0, 0.0);
        }
        let u = if u.is_nan() { 0.0 } else { u.clamp(0.0, 1.0) };
        let x = u * n as f64;
        let k = (x.floor() as usize).min(n - 1);
        (k, x - k as f64)
    }

    /// S(u), u clamped to [0, 1].
    pub fn point(&self, u: f64) -> Point3<f64> {
        let (k, v) = self.locate(u);
        self.segments
            .get(k)
            .map_or(Point3::origin(), |s| s.point(v))
    }

    /// S′(u) = n·B_k′(v).
    pub fn d1(&self, u: f64) -> Vector3<f64> {
        let (k, v) = self.locate(u);
        let n = self.segments.len() as f64;
        self.segments
            .get(k)
            .map_or(Vector3::zeros(), |s| s.d1(v) * n)
    }

    /// S″(u) = n²·B_k″(v).
    pub fn d2(&self, u: f64) -> Vector3<f64> {
        let (k, v) = self.locate(u);
        let n = self.segments.len() as f64;
        self.segments
            .get(k)
            .map_or(Vector3::zeros(), |s| s.d2(v) * (n * n))
    }

    /// Cumulative arc length at the segment starts, and the total (n + 1 values).
    pub fn cumulative_lengths(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.segments.len() + 1);
        let mut acc = 0.0;
        out.push(0.0);
        for s in &self.segments {
            acc += s.length();
            out.push(acc);
        }
        out
    }

    /// Total arc length S = ∫₀¹ |S′(u)| du (eq. 2), by adaptive Gauss–Kronrod per segment.
    pub fn length(&self) -> f64 {
        self.segments.iter().map(CubicBezier::length).sum()
    }

    /// Arc length from u = 0 to u (eq. 3).
    pub fn length_to(&self, u: f64) -> f64 {
        let (k, v) = self.locate(u);
        let before: f64 = self.segments[..k.min(self.segments.len())]
            .iter()
            .map(CubicBezier::length)
            .sum();
        before
            + self
                .segments
                .get(k)
                .map_or(0.0, |s| integrate(|x| s.d1(x).norm(), 0.0, v, 1e-13))
    }

    /// u with arc length `s` from u = 0 (eq. 3 inverted), s clamped to [0, S]: the segment is
    /// found from the cumulative lengths, then [`solve_monotone`] (Newton with bisection
    /// fallback) solves within it to |length_to(u) − s| ≤ 1e-10·S (so well within 1e-9·S).
    pub fn u_at_length(&self, s: f64) -> f64 {
        self.u_at_lengths(&[s])[0]
    }

    /// [`SkeletonCurve::u_at_length`] for many lengths, sharing the cumulative length table.
    pub fn u_at_lengths(&self, lengths: &[f64]) -> Vec<f64> {
        let cum = self.cumulative_lengths();
        let n = self.segments.len();
        let total = cum.last().copied().unwrap_or(0.0);
        lengths
            .iter()
            .map(|&s| {
                if n == 0 || total <= 0.0 {
                    return 0.0;
                }
                let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, total) };
                let k = cum[1..n].partition_point(|&c| c <= s).min(n - 1);
                let seg = &self.segments[k];
                let local = s - cum[k];
                let v = solve_monotone(
                    |v| integrate(|x| seg.d1(x).norm(), 0.0, v, 1e-13),
                    |v| seg.d1(v).norm(),
                    local,
                    0.0,
                    1.0,
                    1e-10 * total,
                );
                (k as f64 + v) / n as f64
            })
            .collect()
    }

    /// Parameter and distance of the point of S nearest to `p` (coarse scan + Newton).
    pub fn closest(&self, p: &Point3<f64>) -> (f64, f64) {
        let mut best = (f64::INFINITY, 0usize, 0.0);
        for (k, seg) in self.segments.iter().enumerate() {
            const M: usize = 16;
            for j in 0..=M {
                let v = j as f64 / M as f64;
                let d = (seg.point(v) - p).norm_squared();
                if d < best.0 {
                    best = (d, k, v);
                }
            }
        }
        let mut out = (0.0, best.0.sqrt());
        // Refine around the best sample of its segment and of the neighbouring segments.
        let n = self.segments.len();
        let k0 = best.1;
        for k in k0.saturating_sub(1)..(k0 + 2).min(n) {
            let seg = &self.segments[k];
            let mut v = if k == k0 {
                best.2
            } else if k < k0 {
                1.0
            } else {
                0.0
            };
            for _ in 0..30 {
                let r = seg.point(v) - p;
                let d1 = seg.d1(v);
                let num = r.dot(&d1);
                let den = d1.norm_squared() + r.dot(&seg.d2(v));
                let step = if den > 0.0 { num / den } else { 0.0 };
                let nv = (v - step).clamp(0.0, 1.0);
                if (nv - v).abs() < 1e-15 {
                    v = nv;
                    break;
                }
                v = nv;
            }
            let d = (seg.point(v) - p).norm();
            if d < out.1 {
                out = ((k as f64 + v) / n as f64, d);
            }
        }
        out
    }

    /// Largest distance from any of `points` to the curve.
    pub fn max_distance_to(&self, points: &[Point3<f64>]) -> f64 {
        points.iter().map(|p| self.closest(p).1).fold(0.0, f64::max)
    }
}

/// End conditions of [`fit_skeleton`].
#[derive(Debug, Clone)]
pub struct EndConstraints {
    /// S(0), exactly.
    pub start: Point3<f64>,
    /// Direction of S′(0), exactly.
    pub start_dir: Unit<Vector3<f64>>,
    /// S(1), exactly.
    pub end: Point3<f64>,
    /// Direction of S′(1), exactly.
    pub end_dir: Unit<Vector3<f64>>,
}

/// Most segments [`fit_skeleton`] may use.
pub const MAX_SEGMENTS: usize = 512;

/// Fits a G1 piecewise cubic Bezier S(u) to ordered points (bottom to top) with Schneider's
/// algorithm: chord-length parameters, least-squares tangent magnitudes with fixed tangent
/// directions, Newton reparameterization (up to 20 rounds), and a split with a G1 joint whose
/// tangent is estimated from the data (a local quadratic least-squares fit over ±3 neighbours).
/// Unlike Schneider, who splits at the worst point, the split is at the middle data point (the
/// skeleton's points are equally spaced), and the Newton rounds run to convergence rather than
/// stopping at the first that does not improve: the worst point jumps between near-equal error
/// peaks when the data move by a micrometre (a rotated, f32-rounded copy of the model), the
/// middle index does not, so the fitted curve follows its data continuously (issue 4).
///
/// S(0) = `ends.start`, S(1) = `ends.end` and the end tangent directions are exact (the end
/// points are added to the data; repeated points are dropped; points listed top to bottom, i.e.
/// whose first point is nearer `ends.end`, are reversed). Splits until every point lies within
/// `tol` of the curve, at most [`MAX_SEGMENTS`] segments.
pub fn fit_skeleton(
    points: &[Point3<f64>],
    ends: &EndConstraints,
    tol: f64,
) -> Result<SkeletonCurve, CurveError> {
    if !(tol > 0.0 && tol.is_finite()) {
        return Err(CurveError::BadTolerance { tol });
    }
    if let Some(index) = points
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(CurveError::NonFinite { index });
    }
    let finite3 = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
    if !(finite3(&ends.start.coords)
        && finite3(&ends.end.coords)
        && finite3(&ends.start_dir)
        && finite3(&ends.end_dir))
    {
        return Err(CurveError::NonFinite { index: usize::MAX });
    }
    if points.len() < 2 {
        return Err(CurveError::TooFewPoints {
            got: points.len(),
            need: 2,
        });
    }
    // Points listed top to bottom are taken in reverse.
    let reversed: Vec<Point3<f64>>;
    let points = if (points[0] - ends.start).norm() > (points[points.len() - 1] - ends.start).norm()
    {
        reversed = points.iter().rev().copied().collect();
        &reversed[..]
    } else {
        points
    };
    // Data: start, the points, end; drop repeats (closer than 1e-9 of the extent).
    let extent = points
        .iter()
        .map(|p| (p - ends.start).norm())
        .fold((ends.end - ends.start).norm(), f64::max);
    let eps = 1e-9 * extent.max(1e-300);
    let mut d: Vec<Point3<f64>> = Vec::with_capacity(points.len() + 2);
    for p in std::iter::once(&ends.start)
        .chain(points.iter())
        .chain(std::iter::once(&ends.end))
    {
        if d.last().is_none_or(|q| (p - q).norm() > eps) {
            d.push(*p);
        }
    }
    // The end point must be exactly `ends.end` even if the last data point was within eps.
    if let Some(last) = d.last_mut() {
        *last = ends.end;
    }
    if d.len() < 2 {
        return Err(CurveError::TooFewPoints {
            got: d.len(),
            need: 2,
        });
    }
    let t_start = ends.start_dir.into_inner();
    let t_end = -ends.end_dir.into_inner();
    let mut segments = Vec::new();
    // Depth-first, left before right: segments come out bottom to top.
    let mut stack = vec![(0usize, d.len() - 1, t_start, t_end)];
    while let Some((first, last, t1, t2)) = stack.pop() {
        let (bez, err) = fit_one(&d, first, last, &t1, &t2);
        if err <= tol || last - first < 2 {
            segments.push(bez);
            continue;
        }
        if segments.len() + stack.len() + 2 > MAX_SEGMENTS {
            return Err(CurveError::ToleranceNotReached {
                segments: segments.len() + stack.len() + 1,
                max_error: err,
                tol,
            });
        }
        let split = (first + last) / 2;
        let tc = centre_tangent(&d, split);
        stack.push((split, last, tc, t2));
        stack.push((first, split, t1, -tc));
    }
    Ok(SkeletonCurve { segments })
}

/// Fits one segment to d[first..=last]: returns the curve and the largest point distance at
/// the points' parameters.
fn fit_one(
    d: &[Point3<f64>],
    first: usize,
    last: usize,
    t1: &Vector3<f64>,
    t2: &Vector3<f64>,
) -> (CubicBezier, f64) {
    let pts = &d[first..=last];
    let (p0, p3) = (pts[0], pts[pts.len() - 1]);
    let chord = (p3 - p0).norm();
    if pts.len() == 2 {
        let a = chord / 3.0;
        let bez = CubicBezier {
            p: [p0, p0 + t1 * a, p3 + t2 * a, p3],
        };
        return (bez, 0.0);
    }
    // Chord-length parameters.
    let mut u = Vec::with_capacity(pts.len());
    u.push(0.0);
    for w in pts.windows(2) {
        let prev = u.last().copied().unwrap_or(0.0);
        u.push(prev + (w[1] - w[0]).norm());
    }
    let total = u.last().copied().unwrap_or(1.0).max(1e-300);
    for x in &mut u {
        *x /= total;
    }
    // Newton reparameterization to convergence, each round accepted: stopping at the first
    // round that does not improve, or below the tolerance (Schneider), makes the result jump
    // when the data move by a micrometre
    let mut bez = generate(pts, &u, t1, t2);
    for _ in 0..20 {
        let mut change: f64 = 0.0;
        for (ui, p) in u.iter_mut().zip(pts.iter()) {
            let nu = newton_param(&bez, p, *ui);
            change = change.max((nu - *ui).abs());
            *ui = nu;
        }
        bez = generate(pts, &u, t1, t2);
        if change < 1e-12 {
            break;
        }
    }
    let err = max_error(pts, &bez, &u);
    (bez, err)
}

/// Least-squares tangent magnitudes α1, α2 for fixed end points and tangent directions
/// (Schneider's GenerateBezier), with his fallback α = chord/3 for degenerate systems.
fn generate(pts: &[Point3<f64>], u: &[f64], t1: &Vector3<f64>, t2: &Vector3<f64>) -> CubicBezier {
    let (p0, p3) = (pts[0], pts[pts.len() - 1]);
    let mut c = [[0.0; 2]; 2];
    let mut x = [0.0; 2];
    for (p, &t) in pts.iter().zip(u) {
        let w = 1.0 - t;
        let b0 = w * w * w;
        let b1 = 3.0 * w * w * t;
        let b2 = 3.0 * w * t * t;
        let b3 = t * t * t;
        let a1 = t1 * b1;
        let a2 = t2 * b2;
        c[0][0] += a1.dot(&a1);
        c[0][1] += a1.dot(&a2);
        c[1][1] += a2.dot(&a2);
        let tmp = p.coords - (p0.coords * (b0 + b1) + p3.coords * (b2 + b3));
        x[0] += a1.dot(&tmp);
        x[1] += a2.dot(&tmp);
    }
    c[1][0] = c[0][1];
    let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
    let chord = (p3 - p0).norm();
    let (mut al, mut ar) = if det.abs() > 1e-12 * (c[0][0] * c[1][1]).abs().max(1e-300) {
        (
            (x[0] * c[1][1] - x[1] * c[0][1]) / det,
            (c[0][0] * x[1] - c[1][0] * x[0]) / det,
        )
    } else {
        (0.0, 0.0)
    };
    let eps = 1e-6 * chord;
    if al < eps || ar < eps || !al.is_finite() || !ar.is_finite() {
        al = chord / 3.0;
        ar = chord / 3.0;
    }
    CubicBezier {
        p: [p0, p0 + t1 * al, p3 + t2 * ar, p3],
    }
}

/// Largest |B(u_i) − p_i|.
fn max_error(pts: &[Point3<f64>], bez: &CubicBezier, u: &[f64]) -> f64 {
    pts.iter()
        .zip(u)
        .map(|(p, &t)| (bez.point(t) - p).norm())
        .fold(0.0, f64::max)
}

/// One Newton step for the parameter of the point of `bez` nearest `p`.
fn newton_param(bez: &CubicBezier, p: &Point3<f64>, u: f64) -> f64 {
    let r = bez.point(u) - p;
    let d1 = bez.d1(u);
    let d2 = bez.d2(u);
    let den = d1.norm_squared() + r.dot(&d2);
    if den.abs() < 1e-300 {
        return u;
    }
    (u - r.dot(&d1) / den).clamp(0.0, 1.0)
}

/// Unit tangent at data point `i` (pointing from i−1 to i+1), from a least-squares quadratic in
/// the chord-length parameter over up to ±3 neighbours.
fn centre_tangent(d: &[Point3<f64>], i: usize) -> Vector3<f64> {
    let lo = i.saturating_sub(3);
    let hi = (i + 3).min(d.len() - 1);
    // Chord-length parameter relative to point i.
    let mut s = vec![0.0; hi - lo + 1];
    for j in (lo..i).rev() {
        s[j - lo] = s[j + 1 - lo] - (d[j + 1] - d[j]).norm();
    }
    for j in i + 1..=hi {
        s[j - lo] = s[j - 1 - lo] + (d[j] - d[j - 1]).norm();
    }
    // Fit p(s) = c0 + c1 s + c2 s² (weighted equally); tangent = c1.
    let mut m = [[0.0; 3]; 3];
    let mut rhs = [Vector3::zeros(); 3];
    for (k, &sk) in s.iter().enumerate() {
        let basis = [1.0, sk, sk * sk];
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += basis[a] * basis[b];
            }
            rhs[a] += d[lo + k].coords * basis[a];
        }
    }
    let mat = nalgebra::Matrix3::from_fn(|a, b| m[a][b]);
    let fallback = d[hi] - d[lo];
    let tangent = mat
        .try_inverse()
        .map(|inv| rhs[0] * inv[(1, 0)] + rhs[1] * inv[(1, 1)] + rhs[2] * inv[(1, 2)])
        .filter(|t| t.iter().all(|c| c.is_finite()) && t.dot(&fallback) > 0.0)
        .unwrap_or(fallback);
    tangent.try_normalize(1e-300).unwrap_or_else(Vector3::z)
}

// ---------------------------------------------------------------------------------------------
// Closed contour
// ---------------------------------------------------------------------------------------------

/// Closed plane curve L(t) (eq. 4), t ∈ [0, 2π) the polar angle about the origin (paper Fig. 9):
/// L(t) = r(t)·(cos t, sin t), counter-clockwise.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedCurve {
    /// Fourier coefficients of r(t): r = a[0] + Σ a[k] cos kt + b[k] sin kt.
    pub a: Vec<f64>,
    /// Sine coefficients, b[0] unused.
    pub b: Vec<f64>,
}

/// Most harmonics [`fit_contour`] uses (besides the n/3 limit), to bound the fitting cost.
pub const MAX_HARMONICS: usize = 128;

/// Panels of the contour's arc-length integrals.
const PANELS: usize = 8;

/// Harmonics are added until every vertex is fitted within this, mm.
pub const CONTOUR_FIT_TOL: f64 = 1e-4;

/// A contour fitted no closer than this to its vertices is refused, mm (a twentieth of a
/// 0.2 mm layer), unless the tessellation itself is coarser: see [`chordal_deviation`].
pub const CONTOUR_FIT_LIMIT: f64 = 0.01;

/// The tessellation's chordal deviation raises the fit limit at most to this, mm (a quarter
/// of a 0.2 mm layer): a contour with true corners is not a polar curve however it is meshed.
pub const CONTOUR_CHORDAL_CAP: f64 = 0.05;

/// The chordal deviation of a closed polygon whose vertices lie on a smooth curve: how far the
/// curve between two vertices can be from the chord, estimated at every vertex from the circle
/// through it and its neighbours and its shorter edge (the sagitta R − √(R² − c²/4); exact
/// for a regular polygon, about zero on a straight run), the largest over the loop, mm.
/// A fit to the vertices cannot be asked to be closer than the mesh knows the curve.
pub fn chordal_deviation(points: &[Point2<f64>]) -> f64 {
    let n = points.len();
    if n < 3 {
        return 0.0;
    }
    let mut worst = 0.0f64;
    for i in 0..n {
        let (a, b, c) = (points[(i + n - 1) % n], points[i], points[(i + 1) % n]);
        let (ab, bc, ca) = ((b - a).norm(), (c - b).norm(), (a - c).norm());
        let cross = ((b - a).perp(&(c - a))).abs();
        if cross <= 1e-300 || ab == 0.0 || bc == 0.0 {
            continue;
        }
        let r = ab * bc * ca / (2.0 * cross);
        let half = 0.5 * ab.min(bc);
        let sag = if half >= r {
            r
        } else {
            r - (r * r - half * half).sqrt()
        };
        worst = worst.max(sag);
    }
    worst
}

impl ClosedCurve {
    /// r(t), r′(t), r″(t).
    fn radius_derivs(&self, t: f64) -> (f64, f64, f64) {
        let mut r = self.a.first().copied().unwrap_or(0.0);
        let (mut r1, mut r2) = (0.0, 0.0);
        for k in 1..self.a.len() {
            let kf = k as f64;
            let (s, c) = (kf * t).sin_cos();
            let (ak, bk) = (self.a[k], self.b.get(k).copied().unwrap_or(0.0));
            r += ak * c + bk * s;
            r1 += kf * (bk * c - ak * s);
            r2 -= kf * kf * (ak * c + bk * s);
        }
        (r, r1, r2)
    }

    /// r(t), the distance from the origin at polar angle t.
    pub fn radius(&self, t: f64) -> f64 {
        self.radius_derivs(t).0
    }

    /// Mean of |L(t)| over 360 equal steps of t, mm: the contour's size in one number.
    pub fn mean_radius(&self) -> f64 {
        (0..360)
            .map(|i| {
                self.point(i as f64 * std::f64::consts::TAU / 360.0)
                    .coords
                    .norm()
            })
            .sum::<f64>()
            / 360.0
    }

    /// Largest |L(t)| over 256 equal steps of t, mm.
    pub fn max_radius(&self) -> f64 {
        (0..256)
            .map(|k| {
                self.point(k as f64 * std::f64::consts::TAU / 256.0)
                    .coords
                    .norm()
            })
            .fold(0.0, f64::max)
    }

    /// L(t).
    pub fn point(&self, t: f64) -> Point2<f64> {
        let r = self.radius(t);
        Point2::new(r * t.cos(), r * t.sin())
    }

    /// L′(t).
    pub fn d1(&self, t: f64) -> Vector2<f64> {
        let (r, r1, _) = self.radius_derivs(t);
        let (s, c) = t.sin_cos();
        Vector2::new(r1 * c - r * s, r1 * s + r * c)
    }

    /// L″(t).
    pub fn d2(&self, t: f64) -> Vector2<f64> {
        let (r, r1, r2) = self.radius_derivs(t);
        let (s, c) = t.sin_cos();
        Vector2::new((r2 - r) * c - 2.0 * r1 * s, (r2 - r) * s + 2.0 * r1 * c)
    }

    /// Outward unit normal (the tangent turned clockwise; the curve runs counter-clockwise).
    pub fn outward_normal(&self, t: f64) -> Unit<Vector2<f64>> {
        let d = self.d1(t);
        Unit::try_new(Vector2::new(d.y, -d.x), 1e-300)
            .unwrap_or_else(|| Unit::new_normalize(Vector2::new(t.cos(), t.sin())))
    }

    /// Signed curvature κ(t) (positive where convex).
    pub fn curvature(&self, t: f64) -> f64 {
        let (d1, d2) = (self.d1(t), self.d2(t));
        (d1.x * d2.y - d1.y * d2.x) / d1.norm().powi(3)
    }

    /// Speed of the inward offset by d: |L′|·|1 − d κ| (the offset point is L − d n, and
    /// n′ = κ L′ for the outward normal of a counter-clockwise curve).
    fn offset_speed(&self, t: f64, d: f64) -> f64 {
        // In polar form: |L′|² = r² + r′², L′ × L″ = r² + 2r′² − r r″.
        let (r, r1, r2) = self.radius_derivs(t);
        let sp2 = r * r + r1 * r1;
        if sp2 == 0.0 {
            return 0.0;
        }
        let sp = sp2.sqrt();
        if d == 0.0 {
            return sp;
        }
        let kappa = (r * r + 2.0 * r1 * r1 - r * r2) / (sp2 * sp);
        sp * (1.0 - d * kappa).abs()
    }

    /// Arc length of the whole curve (eq. 5).
    pub fn length(&self) -> f64 {
        self.offset_length(0.0)
    }

    /// Arc length from t = 0 to t ∈ [0, 2π] (eq. 6).
    pub fn length_to(&self, t: f64) -> f64 {
        self.offset_length_to(t, 0.0)
    }

    /// t ∈ [0, 2π] with length_to(t) = s (eq. 6 inverted), s clamped to [0, L].
    pub fn t_at_length(&self, s: f64) -> f64 {
        self.offset_t_at_length(s, 0.0)
    }

    /// The inward offset by d ≥ 0: L(t) − d·n(t).
    pub fn offset_point(&self, t: f64, d: f64) -> Point2<f64> {
        self.point(t) - self.outward_normal(t).into_inner() * d
    }

    /// Arc length of the inward offset by d (= L − 2π d while d is below the smallest radius
    /// of curvature), integrated numerically.
    pub fn offset_length(&self, d: f64) -> f64 {
        self.offset_length_to(TAU, d)
    }

    /// Arc lengths of the inward offset by d over the panels [2πk/P, 2π(k+1)/P].
    fn panel_lengths(&self, d: f64) -> [f64; PANELS] {
        let mut out = [0.0; PANELS];
        for (i, o) in out.iter_mut().enumerate() {
            let a = TAU * i as f64 / PANELS as f64;
            let b = TAU * (i + 1) as f64 / PANELS as f64;
            *o = integrate(|x| self.offset_speed(x, d), a, b, 1e-13);
        }
        out
    }

    /// Arc length of the inward offset by d from t = 0 to t.
    pub fn offset_length_to(&self, t: f64, d: f64) -> f64 {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, TAU) };
        // Panels, so that the adaptive rule never sees a whole period at once.
        let mut sum = 0.0;
        for i in 0..PANELS {
            let a = TAU * i as f64 / PANELS as f64;
            if a >= t {
                break;
            }
            let b = (TAU * (i + 1) as f64 / PANELS as f64).min(t);
            sum += integrate(|x| self.offset_speed(x, d), a, b, 1e-13);
        }
        sum
    }

    /// t with offset_length_to(t, d) = s, arc length measured along the inward offset by d;
    /// s clamped to [0, offset_length(d)]; solved to 1e-10 of the length.
    pub fn offset_t_at_length(&self, s: f64, d: f64) -> f64 {
        self.offset_t_at_lengths(&[s], d)[0]
    }

    /// [`ClosedCurve::offset_t_at_length`] for many lengths, sharing one table of panel lengths
    /// (use it for the equal arc-length path starts of eq. 6).
    pub fn offset_t_at_lengths(&self, lengths: &[f64], d: f64) -> Vec<f64> {
        let panels = self.panel_lengths(d);
        let mut cum = [0.0; PANELS + 1];
        for i in 0..PANELS {
            cum[i + 1] = cum[i] + panels[i];
        }
        let total = cum[PANELS];
        lengths
            .iter()
            .map(|&s| {
                let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, total) };
                let k = cum[1..PANELS].partition_point(|&c| c <= s);
                let a = TAU * k as f64 / PANELS as f64;
                let b = TAU * (k + 1) as f64 / PANELS as f64;
                solve_monotone(
                    |t| cum[k] + integrate(|x| self.offset_speed(x, d), a, t, 1e-13),
                    |t| self.offset_speed(t, d),
                    s,
                    a,
                    b,
                    1e-10 * total.max(1e-300),
                )
            })
            .collect()
    }

    /// Largest |r(θ_i) − |p_i|| over `points` (radial fit residual), mm.
    pub fn max_residual(&self, points: &[Point2<f64>]) -> f64 {
        points.iter().map(|p| self.miss(p)).fold(0.0, f64::max)
    }

    /// Radial distance of `p` from the curve, along the ray from the origin through it.
    fn miss(&self, p: &Point2<f64>) -> f64 {
        (self.radius(p.y.atan2(p.x)) - p.coords.norm()).abs()
    }

    /// Whether the curve wanders off the closed polygon `points` between its vertices: at a
    /// quarter, half or three quarters along an edge, by more than it misses the edge's ends
    /// plus a quarter of the edge's length. The true curve bulges from a chord by its sagitta,
    /// an eighth of the chord times the facet's turn (a 60° facet: 0.13 of it); a
    /// least-squares series through unevenly spaced polar angles can swing by the pipe's size
    /// between two vertices.
    pub fn oscillates(&self, points: &[Point2<f64>]) -> bool {
        let n = points.len();
        (0..n).any(|i| {
            let (p, q) = (points[i], points[(i + 1) % n]);
            let bound = 0.25 * (q - p).norm() + self.miss(&p).max(self.miss(&q)) + CONTOUR_FIT_TOL;
            [0.25, 0.5, 0.75]
                .iter()
                .any(|&s| self.miss(&(p + (q - p) * s)) > bound)
        })
    }
}

/// Least-squares Fourier series with `k` harmonics through (θ_i, r_i).
fn fourier_fit(theta: &[f64], r: &[f64], k: usize) -> Option<ClosedCurve> {
    let m = 2 * k + 1;
    let n = theta.len();
    let a = DMatrix::from_fn(n, m, |i, j| {
        if j == 0 {
            1.0
        } else {
            let h = j.div_ceil(2) as f64;
            if j % 2 == 1 {
                (h * theta[i]).cos()
            } else {
                (h * theta[i]).sin()
            }
        }
    });
    let rhs = DVector::from_column_slice(r);
    let sol = a.svd(true, true).solve(&rhs, 1e-12).ok()?;
    let mut ca = vec![0.0; k + 1];
    let mut cb = vec![0.0; k + 1];
    ca[0] = sol[0];
    for h in 1..=k {
        ca[h] = sol[2 * h - 1];
        cb[h] = sol[2 * h];
    }
    Some(ClosedCurve { a: ca, b: cb })
}

/// Fits L(t) to an ordered loop of points around the origin (either direction; the loop's
/// vertices, which lie on the true curve): r(t) as a Fourier series by least squares, the
/// harmonic count raised (one at a time to 16, then by 25 %) until every vertex is within
/// [`CONTOUR_FIT_TOL`] radially, at most n/3 and [`MAX_HARMONICS`] harmonics (the best fit
/// found is returned if the tolerance is not reached). A fit that swings away from the loop
/// between its vertices ([`ClosedCurve::oscillates`]: unevenly spaced polar angles, as on a
/// flat ellipse) is never taken. Errors if fewer than 3 points, non-finite points, or a loop that is not
/// star-shaped about the origin (polar angle not strictly monotone, or not one full turn).
pub fn fit_contour(points: &[Point2<f64>]) -> Result<ClosedCurve, CurveError> {
    if let Some(index) = points
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        return Err(CurveError::NonFinite { index });
    }
    // Drop a closing repeat of the first point.
    let mut pts: Vec<Point2<f64>> = points.to_vec();
    while pts.len() > 1 && (pts[pts.len() - 1] - pts[0]).norm() <= 1e-12 * pts[0].coords.norm() {
        pts.pop();
    }
    if pts.len() < 3 {
        return Err(CurveError::TooFewPoints {
            got: pts.len(),
            need: 3,
        });
    }
    let n = pts.len();
    let theta: Vec<f64> = pts.iter().map(|p| p.y.atan2(p.x)).collect();
    let r: Vec<f64> = pts.iter().map(|p| p.coords.norm()).collect();
    if let Some(i) = r.iter().position(|&x| x <= 0.0) {
        return Err(CurveError::NotStarShaped {
            index: i,
            x: pts[i].x,
            y: pts[i].y,
        });
    }
    // Polar-angle steps, wrapped into (−π, π]: all of one sign, summing to ±2π.
    let steps: Vec<f64> = (0..n)
        .map(|i| {
            let mut d = theta[(i + 1) % n] - theta[i];
            while d > std::f64::consts::PI {
                d -= TAU;
            }
            while d <= -std::f64::consts::PI {
                d += TAU;
            }
            d
        })
        .collect();
    let total: f64 = steps.iter().sum();
    let sign = if total >= 0.0 { 1.0 } else { -1.0 };
    if let Some(i) = steps.iter().position(|&d| d * sign <= 0.0) {
        let j = (i + 1) % n;
        return Err(CurveError::NotStarShaped {
            index: j,
            x: pts[j].x,
            y: pts[j].y,
        });
    }
    if (total.abs() - TAU).abs() > 1e-6 {
        return Err(CurveError::NotStarShaped {
            index: 0,
            x: pts[0].x,
            y: pts[0].y,
        });
    }
    let kmax = (n / 3).min(MAX_HARMONICS);
    let mut best: Option<(f64, ClosedCurve)> = None;
    let mut k = 0;
    loop {
        if let Some(c) = fourier_fit(&theta, &r, k).filter(|c| !c.oscillates(&pts)) {
            let res = c.max_residual(&pts);
            let better = best.as_ref().is_none_or(|(b, _)| res < *b);
            if better {
                best = Some((res, c));
            }
            if res <= CONTOUR_FIT_TOL {
                break;
            }
        }
        if k >= kmax {
            break;
        }
        k = if k < 16 { k + 1 } else { (k + k / 4).min(kmax) };
    }
    let (res, c) = best.ok_or_else(|| {
        CurveError::Fit(
            "the contour fit failed: every Fourier series swings off the loop between its \
             vertices; the section is too flat or too unevenly tessellated for a polar curve \
             r(t) (paper eq. 4): re-export it with a finer, more even tessellation"
                .into(),
        )
    })?;
    let chordal = chordal_deviation(&pts);
    let limit = CONTOUR_FIT_LIMIT.max(chordal.min(CONTOUR_CHORDAL_CAP));
    if res > limit {
        return Err(CurveError::Fit(format!(
            "the contour can be fitted as a polar curve r(t) (paper eq. 4) only within {res:.3} \
             mm of its vertices (at most {limit:.3} mm is accepted: {CONTOUR_FIT_LIMIT} mm, or \
             the tessellation's own chordal deviation, {chordal:.3} mm here, up to \
             {CONTOUR_CHORDAL_CAP} mm): the section is too flat, has corners or is too unevenly \
             tessellated; re-export it with a finer, more even tessellation"
        )));
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use pipeslice_testkit::{paper_fixtures, skeleton_tubes, PipeSpec};
    use proptest::prelude::*;

    #[test]
    fn a_coarse_rounded_square_fits_within_its_chordal_deviation() {
        // side 30, corners of radius 5 in 8 segments: sagitta 5·(1 − cos 5.625°) = 0.024 mm;
        // the polar fit reaches the vertices within 0.017 mm
        let ring: Vec<Point2<f64>> = pipeslice_testkit::rounded_square_ring(30.0, 5.0, 8, 0.0)
            .iter()
            .map(|p| Point2::new(p.x, p.y))
            .collect();
        let sag = 5.0 * (1.0 - (std::f64::consts::FRAC_PI_4 / 8.0).cos());
        assert_relative_eq!(chordal_deviation(&ring), sag, max_relative = 1e-9);
        fit_contour(&ring).unwrap();
        // a regular polygon: exactly its sagitta
        let n = 24;
        let poly: Vec<Point2<f64>> = (0..n)
            .map(|k| {
                let a = TAU * k as f64 / n as f64;
                Point2::new(10.0 * a.cos(), 10.0 * a.sin())
            })
            .collect();
        let sag = 10.0 * (1.0 - (std::f64::consts::PI / n as f64).cos());
        assert_relative_eq!(chordal_deviation(&poly), sag, max_relative = 1e-9);
        // a square with true corners is no polar curve, however it is meshed: still refused
        let mut sq = Vec::new();
        for (q, (x0, y0, dx, dy)) in [
            (15.0, -15.0, 0.0, 1.0),
            (15.0, 15.0, -1.0, 0.0),
            (-15.0, 15.0, 0.0, -1.0),
            (-15.0, -15.0, 1.0, 0.0),
        ]
        .into_iter()
        .enumerate()
        {
            let _ = q;
            for i in 0..30 {
                sq.push(Point2::new(x0 + dx * i as f64, y0 + dy * i as f64));
            }
        }
        assert!(fit_contour(&sq).is_err());
    }

    #[test]
    fn integrate_and_solve() {
        assert_relative_eq!(
            integrate(f64::sin, 0.0, std::f64::consts::PI, 1e-12),
            2.0,
            epsilon = 1e-13
        );
        assert_relative_eq!(
            integrate(|x| x.sqrt(), 0.0, 1.0, 1e-12),
            2.0 / 3.0,
            epsilon = 1e-11
        );
        assert_relative_eq!(
            integrate(|x| 1.0 / (1e-4 + x * x), -1.0, 1.0, 1e-12),
            2.0 * 100.0 * (100.0f64).atan(),
            max_relative = 1e-11
        );
        let x = solve_monotone(|x| x * x * x, |x| 3.0 * x * x, 8.0, 0.0, 10.0, 1e-14);
        assert_relative_eq!(x, 2.0, epsilon = 1e-14);
        // Decreasing, with a flat derivative at the start (Newton would fail alone).
        let x = solve_monotone(|x| -x.powi(5), |x| -5.0 * x.powi(4), -0.5, 0.0, 3.0, 1e-15);
        assert_relative_eq!(x, 0.5f64.powf(0.2), epsilon = 1e-12);
        // Step function-like: atan with a huge slope.
        let x = solve_monotone(
            |x| (1e6 * (x - 0.3)).atan(),
            |x| 1e6 / (1.0 + 1e12 * (x - 0.3).powi(2)),
            1.0,
            0.0,
            1.0,
            1e-12,
        );
        assert_relative_eq!(x, 0.3 + 1.0f64.tan() / 1e6, epsilon = 1e-12);
    }

    fn samples(spec: &PipeSpec, spacing: f64) -> Vec<Point3<f64>> {
        let l = spec.centreline.length();
        let n = (l / spacing).ceil() as usize;
        (0..=n)
            .map(|i| spec.centreline.point(l * i as f64 / n as f64))
            .collect()
    }

    fn ends_of(spec: &PipeSpec) -> EndConstraints {
        let l = spec.centreline.length();
        EndConstraints {
            start: spec.centreline.point(0.0),
            start_dir: spec.centreline.tangent(0.0),
            end: spec.centreline.point(l),
            end_dir: spec.centreline.tangent(l),
        }
    }

    /// Distance from p to the true centreline (p is near it, so the projection is exact).
    fn to_true(spec: &PipeSpec, p: &Point3<f64>) -> f64 {
        let (s, q) = spec.project(p);
        let c = spec.centreline.point(s);
        let along = (p - c).dot(&spec.centreline.tangent(s));
        (q.coords.norm_squared() + along * along).sqrt()
    }

    #[test]
    fn fit_fixture_centrelines() {
        let tol = 0.005;
        let mut specs = paper_fixtures();
        specs.extend(
            skeleton_tubes()
                .into_iter()
                .filter(|t| t.name.ends_with("solid_5k")),
        );
        for spec in &specs {
            let pts = samples(spec, 0.5);
            let ends = ends_of(spec);
            let c = fit_skeleton(&pts, &ends, tol).unwrap();
            let md = c.max_distance_to(&pts);
            assert!(md <= tol, "{}: {md}", spec.name);
            // Dense check against the TRUE centreline.
            let m = 4000;
            let worst = (0..=m)
                .map(|i| to_true(spec, &c.point(i as f64 / m as f64)))
                .fold(0.0, f64::max);
            assert!(worst <= 2.0 * tol, "{}: {worst}", spec.name);
            assert_eq!(c.point(0.0), ends.start);
            assert_eq!(c.point(1.0), ends.end);
            let d0 = c.d1(0.0).normalize();
            let d1 = c.d1(1.0).normalize();
            assert!(
                (d0 - ends.start_dir.into_inner()).norm() < 1e-14,
                "{}",
                spec.name
            );
            assert!(
                (d1 - ends.end_dir.into_inner()).norm() < 1e-14,
                "{}",
                spec.name
            );
            // G1 at the joints.
            let n = c.segments.len();
            for k in 1..n {
                let a = c.segments[k - 1].d1(1.0).normalize();
                let b = c.segments[k].d1(0.0).normalize();
                assert!((a - b).norm() < 1e-12);
                assert_eq!(c.segments[k - 1].p[3], c.segments[k].p[0]);
            }
            // Length matches the true length.
            let l = spec.centreline.length();
            assert!(
                (c.length() - l).abs() < 1e-3 * l,
                "{}: {} vs {l}",
                spec.name,
                c.length()
            );
        }
    }

    #[test]
    fn fit_reversed_points_same_curve() {
        let spec = &paper_fixtures()[3];
        let pts = samples(spec, 0.5);
        let ends = ends_of(spec);
        let a = fit_skeleton(&pts, &ends, 0.005).unwrap();
        let rev: Vec<Point3<f64>> = pts.iter().rev().copied().collect();
        let b = fit_skeleton(&rev, &ends, 0.005).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn fit_errors() {
        let ends = EndConstraints {
            start: Point3::origin(),
            start_dir: Vector3::z_axis(),
            end: Point3::new(0.0, 0.0, 1.0),
            end_dir: Vector3::z_axis(),
        };
        assert!(matches!(
            fit_skeleton(&[Point3::origin()], &ends, 0.01),
            Err(CurveError::TooFewPoints { .. })
        ));
        let bad = [Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0)];
        assert!(matches!(
            fit_skeleton(&bad, &ends, 0.01),
            Err(CurveError::NonFinite { index: 1 })
        ));
        let ok = [Point3::origin(), Point3::new(0.0, 0.0, 1.0)];
        assert!(matches!(
            fit_skeleton(&ok, &ends, 0.0),
            Err(CurveError::BadTolerance { .. })
        ));
        // Noise at 1 mm with 1e-6 tolerance cannot be reached with 512 segments of 3000 points.
        let noisy: Vec<Point3<f64>> = (0..3000)
            .map(|i| Point3::new(((i * 7919) % 13) as f64 * 0.1, 0.0, i as f64 * 0.01))
            .collect();
        let ends2 = EndConstraints {
            end: Point3::new(0.0, 0.0, 30.0),
            ..ends
        };
        let e = fit_skeleton(&noisy, &ends2, 1e-6).unwrap_err();
        assert!(matches!(e, CurveError::ToleranceNotReached { .. }), "{e}");
        assert!(e.to_string().contains("raise the tolerance"));
    }

    fn helix_curve() -> SkeletonCurve {
        let spec = &paper_fixtures()[4];
        fit_skeleton(&samples(spec, 0.5), &ends_of(spec), 0.005).unwrap()
    }

    proptest! {
        #![proptest_config(crate::proptest_config(32))]
        #[test]
        fn u_at_length_inverts_length_to(f in 0.0f64..1.0) {
            let c = helix_curve();
            let total = c.length();
            let s = f * total;
            let u = c.u_at_length(s);
            prop_assert!((c.length_to(u) - s).abs() <= 1e-9 * total);
        }

        #[test]
        fn contour_steps_equal(n in 3usize..40, d in 0.0f64..3.0) {
            let c = fit_contour(&ellipse_vertices()).unwrap();
            let total = c.offset_length(d);
            let ts: Vec<f64> = (0..=n).map(|j| c.offset_t_at_length(total * j as f64 / n as f64, d)).collect();
            for w in ts.windows(2) {
                let step = integrate(|t| c.offset_speed(t, d), w[0], w[1], 1e-13);
                prop_assert!((step - total / n as f64).abs() < 1e-8, "step {} vs {}", step, total / n as f64);
            }
        }
    }

    #[test]
    fn arc_length_steps_equal() {
        let c = helix_curve();
        let total = c.length();
        let n = 50;
        let us = c.u_at_lengths(
            &(0..=n)
                .map(|i| total * i as f64 / n as f64)
                .collect::<Vec<_>>(),
        );
        for w in us.windows(2) {
            let step = c.length_to(w[1]) - c.length_to(w[0]);
            assert!((step - total / n as f64).abs() < 2e-9 * total);
        }
        assert_eq!(us[0], 0.0);
        assert_relative_eq!(us[n], 1.0, epsilon = 1e-12);
    }

    #[test]
    fn contour_circle() {
        let pts: Vec<Point2<f64>> = (0..96)
            .map(|i| {
                let t = TAU * i as f64 / 96.0;
                Point2::new(8.0 * t.cos(), 8.0 * t.sin())
            })
            .collect();
        let c = fit_contour(&pts).unwrap();
        for i in 0..1000 {
            let t = TAU * i as f64 / 1000.0;
            assert!((c.radius(t) - 8.0).abs() < 1e-6);
            assert!((c.offset_point(t, 1.5).coords.norm() - 6.5).abs() < 1e-6);
            assert!(
                (c.outward_normal(t).into_inner() - Vector2::new(t.cos(), t.sin())).norm() < 1e-9
            );
        }
        assert_relative_eq!(c.length(), 16.0 * std::f64::consts::PI, epsilon = 1e-5);
        assert_relative_eq!(
            c.offset_length(1.5),
            13.0 * std::f64::consts::PI,
            epsilon = 1e-5
        );
        // t_at_length on a circle is linear.
        assert_relative_eq!(c.t_at_length(c.length() / 3.0), TAU / 3.0, epsilon = 1e-8);
        // Reversed order fits too.
        let rev: Vec<Point2<f64>> = pts.iter().rev().copied().collect();
        assert!((fit_contour(&rev).unwrap().radius(1.0) - 8.0).abs() < 1e-6);
    }

    /// The 10 × 7 outer ellipse vertices of the `arc_ellipse` fixture's bottom face.
    fn ellipse_vertices() -> Vec<Point2<f64>> {
        let spec = paper_fixtures()
            .into_iter()
            .find(|s| s.name == "arc_ellipse")
            .unwrap();
        spec.part()
            .bottom
            .outer
            .iter()
            .map(|p| Point2::new(p.x, p.y))
            .collect()
    }

    #[test]
    fn contour_ellipse_matches_exact() {
        let c = fit_contour(&ellipse_vertices()).unwrap();
        let ell = pipeslice_testkit::Section::Ellipse { a: 10.0, b: 7.0 };
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let t = TAU * (i as f64 + 0.5) / 2000.0;
            worst = worst.max(ell.signed_distance(c.point(t)).abs());
        }
        assert!(worst < 1e-4, "{worst}");
        assert!(
            (c.length() - ell.perimeter()).abs() < 1e-4,
            "{} vs {}",
            c.length(),
            ell.perimeter()
        );
        // Inward offset by d of the ellipse: its points are at distance d inside.
        for i in 0..200 {
            let t = TAU * i as f64 / 200.0;
            assert!((ell.signed_distance(c.offset_point(t, 2.0)) + 2.0).abs() < 2e-4);
        }
        assert!((c.offset_length(2.0) - (ell.perimeter() - TAU * 2.0)).abs() < 1e-3);
    }

    #[test]
    fn flat_unevenly_sampled_contour_is_refused_not_swung() {
        // a 2.744 × 0.5 mm ellipse, 49 vertices equally spaced in its parameter (so very
        // unevenly in polar angle): least squares through the vertices swung to 139 mm between
        // them; now every such fit is rejected and the remaining ones miss the vertices by far
        // more than the limit, so the fit is refused
        let pts: Vec<Point2<f64>> = (0..49)
            .map(|i| {
                let t = TAU * i as f64 / 49.0;
                Point2::new(2.744 * t.cos(), 0.5 * t.sin())
            })
            .collect();
        match fit_contour(&pts) {
            Err(CurveError::Fit(msg)) => assert!(msg.contains("too flat"), "{msg}"),
            other => panic!("{other:?}"),
        }
        // a milder ellipse, evenly enough sampled, still fits within the tolerance
        let pts: Vec<Point2<f64>> = (0..64)
            .map(|i| {
                let t = TAU * i as f64 / 64.0;
                Point2::new(5.0 * t.cos(), 3.5 * t.sin())
            })
            .collect();
        let c = fit_contour(&pts).unwrap();
        assert!(c.max_residual(&pts) <= CONTOUR_FIT_TOL);
        assert!(!c.oscillates(&pts));
    }

    #[test]
    fn contour_errors() {
        let few = [Point2::new(1.0, 0.0), Point2::new(0.0, 1.0)];
        assert!(matches!(
            fit_contour(&few),
            Err(CurveError::TooFewPoints { .. })
        ));
        // A loop around (20, 0), not around the origin.
        let off: Vec<Point2<f64>> = (0..40)
            .map(|i| {
                let t = TAU * i as f64 / 40.0;
                Point2::new(20.0 + 5.0 * t.cos(), 5.0 * t.sin())
            })
            .collect();
        let e = fit_contour(&off).unwrap_err();
        assert!(matches!(e, CurveError::NotStarShaped { .. }), "{e}");
        // A star with a fold-back (polar angle reverses).
        let mut fold: Vec<Point2<f64>> = (0..40)
            .map(|i| {
                let t = TAU * i as f64 / 40.0;
                Point2::new(5.0 * t.cos(), 5.0 * t.sin())
            })
            .collect();
        fold[10] = Point2::new(
            8.0 * (TAU * 8.0 / 40.0).cos(),
            8.0 * (TAU * 8.0 / 40.0).sin(),
        );
        assert!(matches!(
            fit_contour(&fold),
            Err(CurveError::NotStarShaped { index: 10, .. })
        ));
    }
}
