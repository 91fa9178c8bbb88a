//! The closed bottom contour L(t) (eq. 4): r(t)·(cos t, sin t) as a Fourier series in the polar
//! angle t (paper Fig. 9), its offsets by the layer distance d along the in-plane normal, their
//! arc length (eq. 5) and its inverse (the equal arc-length path starts t_j, eq. 6), and the
//! least-squares Fourier fit to a star-shaped loop of vertices with its chordal-deviation limit.

use super::{integrate, solve_monotone, CurveError};
use nalgebra::{DMatrix, DVector, Point2, Unit, Vector2};
use std::f64::consts::TAU;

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
    use pipeslice_testkit::paper_fixtures;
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

    proptest! {
        #![proptest_config(crate::proptest_config(32))]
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
