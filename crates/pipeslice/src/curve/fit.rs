//! Fitting S(u) (eq. 1) to the ordered skeleton points: Schneider's algorithm ("An algorithm for
//! automatically fitting digitized curves", Graphics Gems, 1990) with exact end points and end
//! tangent directions, least-squares tangent magnitudes, Newton reparameterization and G1 splits
//! at the middle data point.

use super::{CubicBezier, CurveError, SkeletonCurve};
use nalgebra::{Point3, Unit, Vector3};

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

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    use pipeslice_testkit::{paper_fixtures, skeleton_tubes, PipeSpec};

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

    pub(crate) fn helix_curve() -> SkeletonCurve {
        let spec = &paper_fixtures()[4];
        fit_skeleton(&samples(spec, 0.5), &ends_of(spec), 0.005).unwrap()
    }
}
