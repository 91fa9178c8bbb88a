//! Centrelines: lines, exact circular arcs and helices joined with continuous position, tangent
//! and rotation-minimizing frame (parallel transport), starting at the origin along +Z.

use nalgebra::{Matrix3, Point3, Rotation3, Unit, Vector3};
use std::f64::consts::TAU;

/// One piece of a centreline, continuing the previous one with continuous position, tangent and
/// frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Piece {
    /// Straight segment along the current tangent.
    Line {
        /// Length, mm.
        length: f64,
    },
    /// Exact circular arc.
    Arc {
        /// Bend radius, mm.
        radius: f64,
        /// Angle turned, radians.
        angle_rad: f64,
        /// Direction the curve bends toward: angle about the current tangent measured from the
        /// current RMF local x axis (0 = toward local +x, π/2 = toward local +y).
        toward_rad: f64,
    },
    /// A true (right-handed) helix whose start tangent is the current tangent and whose start
    /// principal normal is the `toward` direction.
    Helix {
        /// Helix radius, mm.
        radius: f64,
        /// Rise along the helix axis per full turn, mm.
        pitch: f64,
        /// Helix phase swept, radians.
        angle_rad: f64,
        /// Direction of the start principal normal, as for [`Piece::Arc`].
        toward_rad: f64,
    },
}

impl Piece {
    /// Arc length of the piece, mm.
    pub fn length(&self) -> f64 {
        match *self {
            Piece::Line { length } => length,
            Piece::Arc {
                radius, angle_rad, ..
            } => radius * angle_rad,
            Piece::Helix {
                radius,
                pitch,
                angle_rad,
                ..
            } => {
                let c = pitch / TAU;
                (radius * radius + c * c).sqrt() * angle_rad
            }
        }
    }

    /// Curvature κ (constant on every piece), 1/mm.
    pub fn curvature(&self) -> f64 {
        match *self {
            Piece::Line { .. } => 0.0,
            Piece::Arc { radius, .. } => 1.0 / radius,
            Piece::Helix { radius, pitch, .. } => {
                let c = pitch / TAU;
                radius / (radius * radius + c * c)
            }
        }
    }

    /// Evaluates the piece at local arc length `s` from a start state.
    fn eval(&self, start: &State, s: f64) -> State {
        let t0 = start.frame.column(2).into_owned();
        let x0 = start.frame.column(0).into_owned();
        let y0 = start.frame.column(1).into_owned();
        match *self {
            Piece::Line { .. } => State {
                point: start.point + t0 * s,
                frame: start.frame,
                dtds: Vector3::zeros(),
            },
            Piece::Arc {
                radius, toward_rad, ..
            } => {
                let n = x0 * toward_rad.cos() + y0 * toward_rad.sin();
                let b = t0.cross(&n);
                let th = s / radius;
                let (st, ct) = th.sin_cos();
                let point = start.point + (t0 * st + n * (1.0 - ct)) * radius;
                let rot = Rotation3::from_axis_angle(&Unit::new_unchecked(b), th);
                State {
                    point,
                    frame: rot.matrix() * start.frame,
                    dtds: (n * ct - t0 * st) / radius,
                }
            }
            Piece::Helix {
                radius: a,
                pitch,
                toward_rad,
                ..
            } => {
                let c = pitch / TAU;
                let w2 = a * a + c * c;
                let w = w2.sqrt();
                let n = x0 * toward_rad.cos() + y0 * toward_rad.sin();
                let b = t0.cross(&n);
                // The helix's own axes in world coordinates (e3 = helix axis).
                let e1 = -n;
                let e2 = (t0 * a - b * c) / w;
                let e3 = (t0 * c + b * a) / w;
                let phi = s / w;
                let (sp, cp) = phi.sin_cos();
                let point = start.point + e1 * (a * (cp - 1.0)) + e2 * (a * sp) + e3 * (c * phi);
                let tan = (e1 * (-a * sp) + e2 * (a * cp) + e3 * c) / w;
                let nor = -(e1 * cp) - e2 * sp;
                let bin = (e1 * (c * sp) - e2 * (c * cp) + e3 * a) / w;
                // RMF = Frenet frame rotated about T by −τ·s, τ = c / w².
                let psi = -toward_rad - c / w2 * s;
                let (sps, cps) = psi.sin_cos();
                let lx = nor * cps + bin * sps;
                let ly = bin * cps - nor * sps;
                State {
                    point,
                    frame: Matrix3::from_columns(&[lx, ly, tan]),
                    dtds: nor * (a / w2),
                }
            }
        }
    }
}

/// Position, RMF (columns local x, local y, tangent) and dT/ds at one station.
#[derive(Debug, Clone, Copy)]
pub(crate) struct State {
    pub(crate) point: Point3<f64>,
    pub(crate) frame: Matrix3<f64>,
    pub(crate) dtds: Vector3<f64>,
}

/// A centreline: pieces chained from the origin, start tangent +Z, start frame the identity.
#[derive(Debug, Clone, PartialEq)]
pub struct Centreline {
    /// The pieces, in order.
    pub pieces: Vec<Piece>,
}

impl Centreline {
    /// Total arc length L, mm.
    pub fn length(&self) -> f64 {
        self.pieces.iter().map(Piece::length).sum()
    }

    /// Start state of every piece and its start arc length.
    pub(crate) fn starts(&self) -> Vec<(f64, State)> {
        let mut out = Vec::with_capacity(self.pieces.len());
        let mut st = State {
            point: Point3::origin(),
            frame: Matrix3::identity(),
            dtds: Vector3::zeros(),
        };
        let mut s0 = 0.0;
        for p in &self.pieces {
            out.push((s0, st));
            let len = p.length();
            st = p.eval(&st, len);
            s0 += len;
        }
        out
    }

    pub(crate) fn state_with(&self, starts: &[(f64, State)], s: f64) -> State {
        let l = self.length();
        let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, l) };
        let mut k = 0;
        for (i, (s0, _)) in starts.iter().enumerate() {
            if *s0 <= s {
                k = i;
            }
        }
        match (self.pieces.get(k), starts.get(k)) {
            (Some(p), Some((s0, st))) => p.eval(st, (s - s0).min(p.length())),
            _ => State {
                point: Point3::origin(),
                frame: Matrix3::identity(),
                dtds: Vector3::zeros(),
            },
        }
    }

    fn state(&self, s: f64) -> State {
        self.state_with(&self.starts(), s)
    }

    /// C(s), s = arc length clamped to [0, L].
    pub fn point(&self, s: f64) -> Point3<f64> {
        self.state(s).point
    }

    /// Unit tangent T(s).
    pub fn tangent(&self, s: f64) -> Unit<Vector3<f64>> {
        Unit::new_normalize(self.state(s).frame.column(2).into_owned())
    }

    /// dT/ds = κ N at s (zero on lines).
    pub fn curvature_vector(&self, s: f64) -> Vector3<f64> {
        self.state(s).dtds
    }

    /// The rotation-minimizing frame F(s): columns local x, local y, tangent.
    pub fn frame(&self, s: f64) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(self.state(s).frame)
    }

    /// Largest curvature of any piece, 1/mm.
    pub fn max_curvature(&self) -> f64 {
        self.pieces.iter().map(Piece::curvature).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::*;
    use approx::assert_relative_eq;
    use std::f64::consts::PI;

    fn joints(cl: &Centreline) -> Vec<f64> {
        let mut s = 0.0;
        let mut out = Vec::new();
        for p in &cl.pieces[..cl.pieces.len() - 1] {
            s += p.length();
            out.push(s);
        }
        out
    }

    /// Evaluates piece k at its end and piece k+1 at its start directly.
    #[test]
    fn continuity_at_joints() {
        for spec in all_specs() {
            let cl = &spec.centreline;
            let starts = cl.starts();
            for k in 0..cl.pieces.len() - 1 {
                let end = cl.pieces[k].eval(&starts[k].1, cl.pieces[k].length());
                let next = cl.pieces[k + 1].eval(&starts[k + 1].1, 0.0);
                assert!((end.point - next.point).norm() < 1e-12);
                assert!((end.frame - next.frame).norm() < 1e-12);
            }
            // And across the joint by one-sided evaluation.
            for s in joints(cl) {
                let a = cl.point(s - 1e-7);
                let b = cl.point(s + 1e-7);
                assert!((a - b).norm() < 2.1e-7, "{}", spec.name);
                let fa = cl.frame(s - 1e-7).into_inner();
                let fb = cl.frame(s + 1e-7).into_inner();
                assert!((fa - fb).norm() < 1e-7, "{}", spec.name);
            }
        }
    }

    #[test]
    fn start_conventions() {
        for spec in all_specs() {
            let cl = &spec.centreline;
            assert!(cl.point(0.0).coords.norm() < 1e-15);
            assert!((cl.frame(0.0).into_inner() - Matrix3::identity()).norm() < 1e-15);
        }
    }

    #[test]
    fn tangent_is_derivative_and_frame_is_rmf() {
        for spec in all_specs() {
            let cl = &spec.centreline;
            let l = cl.length();
            let h = 1e-5;
            for i in 0..200 {
                let s = h + (l - 2.0 * h) * (i as f64 + 0.37) / 200.0;
                let d = (cl.point(s + h) - cl.point(s - h)) / (2.0 * h);
                let t = cl.tangent(s);
                assert!((d - t.into_inner()).norm() < 1e-8, "{} s={s}", spec.name);
                let dt =
                    (cl.tangent(s + h).into_inner() - cl.tangent(s - h).into_inner()) / (2.0 * h);
                assert!((dt - cl.curvature_vector(s)).norm() < 1e-7);
                let f = cl.frame(s).into_inner();
                assert!((f.transpose() * f - Matrix3::identity()).norm() < 1e-12);
                assert!((f.determinant() - 1.0).abs() < 1e-12);
                // Rotation-minimizing: d(local x)/ds and d(local y)/ds have no component along
                // the other in-plane axis.
                let fp = cl.frame(s + h).into_inner();
                let fm = cl.frame(s - h).into_inner();
                let dx = (fp.column(0) - fm.column(0)) / (2.0 * h);
                let dy = (fp.column(1) - fm.column(1)) / (2.0 * h);
                assert!(dx.dot(&f.column(1)).abs() < 1e-8, "{} s={s}", spec.name);
                assert!(dy.dot(&f.column(0)).abs() < 1e-8, "{} s={s}", spec.name);
            }
        }
    }

    #[test]
    fn arc_and_helix_lengths_exact() {
        let arc = Centreline {
            pieces: vec![Piece::Arc {
                radius: 60.0,
                angle_rad: PI / 3.0,
                toward_rad: 0.7,
            }],
        };
        assert_relative_eq!(arc.length(), 20.0 * PI, epsilon = 1e-12);
        // Chord length of the arc: 2R sin(θ/2) = 60.
        assert_relative_eq!(arc.point(1e9).coords.norm(), 60.0, epsilon = 1e-11);
        // Bends toward 0.7 rad about +Z.
        let end = arc.point(arc.length());
        assert_relative_eq!(end.y.atan2(end.x), 0.7, epsilon = 1e-12);
        // Numerical length of the polyline of the helix vs the closed form.
        let hel = Centreline {
            pieces: vec![Piece::Helix {
                radius: 20.0,
                pitch: 150.0,
                angle_rad: 2.2,
                toward_rad: 0.0,
            }],
        };
        let n = 20000;
        let l = hel.length();
        let mut poly = 0.0;
        for i in 0..n {
            poly += (hel.point(l * (i + 1) as f64 / n as f64) - hel.point(l * i as f64 / n as f64))
                .norm();
        }
        assert_relative_eq!(poly, l, epsilon = 1e-6);
        // Helix: distance to its axis is constant = radius. With t0 = Z and n = X, the binormal
        // is Y, the axis direction (c·Z + a·Y)/w and the axis passes through (20, 0, 0).
        let c = 150.0 / TAU;
        let w = (400.0 + c * c).sqrt();
        let e3 = Vector3::new(0.0, 20.0 / w, c / w);
        let centre = Point3::new(20.0, 0.0, 0.0);
        for i in 0..=10 {
            let p = hel.point(l * i as f64 / 10.0) - centre;
            let r = (p - e3 * p.dot(&e3)).norm();
            assert_relative_eq!(r, 20.0, epsilon = 1e-12);
        }
    }
}
