//! The skeleton curve S(u) (eq. 1): a G1 piecewise cubic Bezier, its derivatives, frames and
//! closest points, and its arc length s(u) = ∫|S′| (eq. 2) with the inverse u(s) (eq. 3) that
//! places the equal arc-length stations S_m.

use super::{integrate, solve_monotone};
use nalgebra::{Point3, Vector3};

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

#[cfg(test)]
mod tests {

    use approx::assert_relative_eq;

    use super::super::fit::tests::helix_curve;
    use proptest::prelude::*;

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
}
