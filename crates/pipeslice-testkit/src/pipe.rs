//! The exact pipe: centreline, outer section, optional bore and mesh resolution; the projection
//! of a point to its normal plane (s, local x y), exact signed distances (in-plane distances are
//! true 3D distances, see the crate docs) and the exact volume L·(A_outer − A_bore).

use crate::centreline::State;
use crate::{Centreline, Section};
use nalgebra::{Point2, Point3};

/// An exact pipe: centreline, outer section, optional bore, and mesh resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct PipeSpec {
    /// Name (file stem of the fixture).
    pub name: String,
    /// The centreline.
    pub centreline: Centreline,
    /// Outer section.
    pub outer: Section,
    /// Bore section (None = solid rod).
    pub bore: Option<Section>,
    /// Vertices per ring.
    pub n_around: usize,
    /// Target distance between rings along s, mm (rings are uniform in s).
    pub ring_spacing: f64,
}

impl PipeSpec {
    /// Distance of `p` from the exact centreline: from C(s) at the station s whose normal
    /// plane contains `p` ([`PipeSpec::project`]), mm.
    pub fn distance_from_centreline(&self, p: &Point3<f64>) -> f64 {
        let (s, _) = self.project(p);
        (p - self.centreline.point(s)).norm()
    }

    /// The station s whose normal plane contains `p` (the nearest such station: a coarse scan
    /// of g(s) = (p − C(s))·T(s) for sign changes, then safeguarded Newton), and p's local
    /// (x, y) in that section. Points beyond an end are clamped to that end's plane.
    pub fn project(&self, p: &Point3<f64>) -> (f64, Point2<f64>) {
        let cl = &self.centreline;
        let starts = cl.starts();
        let l = cl.length();
        let g = |s: f64| -> (f64, f64, State) {
            let st = cl.state_with(&starts, s);
            let d = p - st.point;
            let t = st.frame.column(2).into_owned();
            (d.dot(&t), -1.0 + d.dot(&st.dtds), st)
        };
        let m = ((l / 2.0).ceil() as usize).clamp(16, 512);
        let samples: Vec<(f64, f64)> = (0..=m)
            .map(|i| {
                let s = l * i as f64 / m as f64;
                (s, g(s).0)
            })
            .collect();
        let mut best: Option<(f64, f64)> = None; // (distance², s)
        let mut consider = |s: f64| {
            let st = cl.state_with(&starts, s);
            let d2 = (p - st.point).norm_squared();
            if best.is_none_or(|(bd, _)| d2 < bd) {
                best = Some((d2, s));
            }
        };
        for w in samples.windows(2) {
            let (sa, ga) = w[0];
            let (sb, gb) = w[1];
            if ga == 0.0 {
                consider(sa);
            } else if ga * gb < 0.0 {
                // Safeguarded Newton in [sa, sb].
                let (mut lo, mut hi) = (sa, sb);
                let glo_pos = ga > 0.0;
                let mut s = 0.5 * (lo + hi);
                for _ in 0..100 {
                    let (gv, dg, _) = g(s);
                    if gv == 0.0 {
                        break;
                    }
                    if (gv > 0.0) == glo_pos {
                        lo = s;
                    } else {
                        hi = s;
                    }
                    let mut next = s - gv / dg;
                    if !(next > lo && next < hi) || dg == 0.0 {
                        next = 0.5 * (lo + hi);
                    }
                    if (next - s).abs() <= 1e-14 * l.max(1.0) || hi - lo <= 1e-14 * l.max(1.0) {
                        s = next;
                        break;
                    }
                    s = next;
                }
                consider(s);
            }
        }
        if let Some(&(sl, gl)) = samples.last() {
            if gl == 0.0 {
                consider(sl);
            }
        }
        let s = match best {
            Some((_, s)) => s,
            None => {
                // No plane contains p within [0, L]: clamp to the nearer end.
                let d0 = (p - cl.state_with(&starts, 0.0).point).norm();
                let d1 = (p - cl.state_with(&starts, l).point).norm();
                if d0 <= d1 {
                    0.0
                } else {
                    l
                }
            }
        };
        let st = cl.state_with(&starts, s);
        let v = st.frame.transpose() * (p - st.point);
        (s, Point2::new(v.x, v.y))
    }

    /// Signed distance from `p` to the outer surface (negative inside the outer wall), exact
    /// near the wall (see module docs).
    pub fn signed_distance_outer(&self, p: &Point3<f64>) -> f64 {
        let (_, q) = self.project(p);
        self.outer.signed_distance(q)
    }

    /// Signed distance from `p` to the bore surface, the bore section's sign (negative inside
    /// the bore hole, positive in the material); `f64::INFINITY` for a solid rod (no bore: every
    /// point counts as in the material).
    pub fn signed_distance_bore(&self, p: &Point3<f64>) -> f64 {
        match self.bore {
            Some(b) => b.signed_distance(self.project(p).1),
            None => f64::INFINITY,
        }
    }

    /// Unsigned distance from `p` to the outer surface offset inward by `depth`:
    /// |signed_distance_outer(p) + depth| (exact while the offset is a parallel curve, i.e.
    /// depth below the smallest radius of curvature of the section).
    pub fn distance_to_outer_offset(&self, p: &Point3<f64>, depth: f64) -> f64 {
        (self.signed_distance_outer(p) + depth).abs()
    }

    /// Exact volume L·(A_outer − A_bore), mm³.
    pub fn exact_volume(&self) -> f64 {
        self.centreline.length()
            * (self.outer.area() - self.bore.map_or(0.0, |b| Section::area(&b)))
    }

    /// Chooses `n_around` and `ring_spacing` (about square quads on the outer wall) to get about
    /// `n` triangles.
    pub fn with_triangle_count(mut self, n: usize) -> Self {
        let perim = self.outer.perimeter();
        let mut best: Option<(usize, usize)> = None;
        for na in 6..=4096 {
            self.n_around = na;
            self.ring_spacing = perim / na as f64;
            let c = self.triangle_count();
            let err = c.abs_diff(n);
            if best.is_none_or(|(be, _)| err < be) {
                best = Some((err, na));
            }
            if c > n {
                break;
            }
        }
        let na = best.map_or(6, |b| b.1);
        self.n_around = na;
        self.ring_spacing = perim / na as f64;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paper_fixtures;
    use nalgebra::Vector3;
    use std::f64::consts::TAU;

    use proptest::prelude::*;

    proptest! {
        #![proptest_config(crate::tests::seeded(64))]
        #[test]
        fn project_round_trips(idx in 0usize..5, f in 0.0f64..1.0, r in 0.0f64..1.0, th in 0.0f64..TAU) {
            let spec = &paper_fixtures()[idx];
            let cl = &spec.centreline;
            let s = f * cl.length();
            let q = Point2::new(12.0 * r * th.cos(), 12.0 * r * th.sin());
            let p = cl.point(s) + cl.frame(s) * Vector3::new(q.x, q.y, 0.0);
            let (s2, q2) = spec.project(&p);
            prop_assert!((s2 - s).abs() < 1e-9, "s {} vs {}", s2, s);
            prop_assert!((q2 - q).norm() < 1e-9);
            // Distances to the wall and its inward offsets.
            let d = spec.outer.signed_distance(q);
            prop_assert!((spec.signed_distance_outer(&p) - d).abs() < 1e-9);
            prop_assert!((spec.distance_to_outer_offset(&p, 0.5) - (d + 0.5).abs()).abs() < 1e-9);
        }
    }
}
