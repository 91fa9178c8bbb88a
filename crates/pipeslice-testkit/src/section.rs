//! Closed plane sections in the local (x, y) plane (circle, ellipse): points, normals, exact arc
//! length through an arc-length table, and exact signed distance (Eberly's ellipse distance).

use nalgebra::{Point2, Unit, Vector2};
use std::f64::consts::{PI, TAU};

/// A closed plane section in the local (x, y) plane, centred on the centreline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Section {
    /// Circle.
    Circle {
        /// Radius, mm.
        radius: f64,
    },
    /// Ellipse with semi-axis `a` along local x and `b` along local y.
    Ellipse {
        /// Semi-axis along local x, mm.
        a: f64,
        /// Semi-axis along local y, mm.
        b: f64,
    },
}

impl Section {
    pub(crate) fn axes(&self) -> (f64, f64) {
        match *self {
            Section::Circle { radius } => (radius, radius),
            Section::Ellipse { a, b } => (a, b),
        }
    }

    /// q(θ) = (a cos θ, b sin θ), θ the angle parameter (counter-clockwise).
    pub fn point(&self, param: f64) -> Point2<f64> {
        let (a, b) = self.axes();
        Point2::new(a * param.cos(), b * param.sin())
    }

    /// Outward unit normal at parameter θ.
    pub fn outward_normal(&self, param: f64) -> Unit<Vector2<f64>> {
        let (a, b) = self.axes();
        Unit::new_normalize(Vector2::new(b * param.cos(), a * param.sin()))
    }

    /// Enclosed area, mm².
    pub fn area(&self) -> f64 {
        let (a, b) = self.axes();
        PI * a * b
    }

    /// Perimeter, mm (exact: arithmetic–geometric mean formula for the ellipse).
    pub fn perimeter(&self) -> f64 {
        let (a, b) = self.axes();
        // P = 2π/M(a,b) · (a² − Σ_{n≥0} 2^{n−1} c_n²), c_0² = a² − b², c_{n+1} = (a_n − b_n)/2.
        let (mut an, mut bn) = (a, b);
        let mut sum = 0.5 * (a * a - b * b);
        let mut pow = 0.5;
        for _ in 0..64 {
            let c = 0.5 * (an - bn);
            let (a1, b1) = (0.5 * (an + bn), (an * bn).sqrt());
            pow *= 2.0;
            sum += pow * c * c;
            an = a1;
            bn = b1;
            if c.abs() <= 1e-17 * an {
                break;
            }
        }
        TAU / an * (a * a - sum)
    }

    /// Exact signed distance from `p` to the section curve: negative inside. For the ellipse the
    /// closest point is found by bisection on Eberly's root function (robust, full precision).
    pub fn signed_distance(&self, p: Point2<f64>) -> f64 {
        match *self {
            Section::Circle { radius } => p.coords.norm() - radius,
            Section::Ellipse { a, b } => {
                let (e0, e1, y0, y1) = if a >= b {
                    (a, b, p.x.abs(), p.y.abs())
                } else {
                    (b, a, p.y.abs(), p.x.abs())
                };
                let d = ellipse_distance(e0, e1, y0, y1);
                let g = (y0 / e0).powi(2) + (y1 / e1).powi(2) - 1.0;
                if g < 0.0 {
                    -d
                } else {
                    d
                }
            }
        }
    }

    /// `n` parameters θ_i uniformly spaced in arc length, θ_0 = 0, counter-clockwise.
    pub fn arc_length_params(&self, n: usize) -> Vec<f64> {
        let (a, b) = self.axes();
        if a == b {
            return (0..n).map(|i| TAU * i as f64 / n as f64).collect();
        }
        let table = ArcTable::new(a, b);
        (0..n)
            .map(|i| table.param_at_fraction(i as f64 / n as f64))
            .collect()
    }
}

/// Arc length of an ellipse as a Fourier series: speed(θ) = c0 + Σ c_k cos kθ, so
/// ℓ(θ) = c0 θ + Σ c_k sin(kθ)/k. Spectrally accurate (the speed is analytic and periodic).
struct ArcTable {
    c0: f64,
    ck: Vec<f64>,
}

impl ArcTable {
    fn new(a: f64, b: f64) -> Self {
        const N: usize = 256;
        let speed: Vec<f64> = (0..N)
            .map(|j| {
                let th = TAU * j as f64 / N as f64;
                (a * a * th.sin().powi(2) + b * b * th.cos().powi(2)).sqrt()
            })
            .collect();
        let c0 = speed.iter().sum::<f64>() / N as f64;
        let ck = (1..N / 2)
            .map(|k| {
                2.0 / N as f64
                    * speed
                        .iter()
                        .enumerate()
                        .map(|(j, v)| v * (TAU * (k * j) as f64 / N as f64).cos())
                        .sum::<f64>()
            })
            .collect();
        ArcTable { c0, ck }
    }

    fn length_to(&self, th: f64) -> f64 {
        self.c0 * th
            + self
                .ck
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let k = (i + 1) as f64;
                    c * (k * th).sin() / k
                })
                .sum::<f64>()
    }

    fn speed(&self, th: f64) -> f64 {
        self.c0
            + self
                .ck
                .iter()
                .enumerate()
                .map(|(i, c)| c * ((i + 1) as f64 * th).cos())
                .sum::<f64>()
    }

    /// θ with ℓ(θ) = f·perimeter (Newton from the linear guess; ℓ is strictly increasing).
    fn param_at_fraction(&self, f: f64) -> f64 {
        let target = f * TAU * self.c0;
        let mut th = f * TAU;
        for _ in 0..50 {
            let step = (self.length_to(th) - target) / self.speed(th);
            th -= step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        th
    }
}

/// Distance from (y0, y1), y0, y1 ≥ 0, to the ellipse with semi-axes e0 ≥ e1 > 0 (Eberly).
fn ellipse_distance(e0: f64, e1: f64, y0: f64, y1: f64) -> f64 {
    if y1 > 0.0 {
        if y0 > 0.0 {
            let z0 = y0 / e0;
            let z1 = y1 / e1;
            let g = z0 * z0 + z1 * z1 - 1.0;
            if g != 0.0 {
                let r0 = (e0 / e1).powi(2);
                let sbar = eberly_root(r0, z0, z1, g);
                let x0 = r0 * y0 / (sbar + r0);
                let x1 = y1 / (sbar + 1.0);
                ((x0 - y0).powi(2) + (x1 - y1).powi(2)).sqrt()
            } else {
                0.0
            }
        } else {
            (y1 - e1).abs()
        }
    } else {
        let numer0 = e0 * y0;
        let denom0 = e0 * e0 - e1 * e1;
        if numer0 < denom0 {
            let xde0 = numer0 / denom0;
            let x0 = e0 * xde0;
            let x1 = e1 * (1.0 - xde0 * xde0).max(0.0).sqrt();
            ((x0 - y0).powi(2) + x1 * x1).sqrt()
        } else {
            (y0 - e0).abs()
        }
    }
}

/// Root of (r0 z0/(s + r0))² + (z1/(s + 1))² = 1 by bisection to full precision.
fn eberly_root(r0: f64, z0: f64, z1: f64, g: f64) -> f64 {
    let n0 = r0 * z0;
    let mut s0 = z1 - 1.0;
    let mut s1 = if g < 0.0 { 0.0 } else { n0.hypot(z1) - 1.0 };
    let mut s = 0.0;
    for _ in 0..1100 {
        s = 0.5 * (s0 + s1);
        if s == s0 || s == s1 {
            break;
        }
        let ratio0 = n0 / (s + r0);
        let ratio1 = z1 / (s + 1.0);
        let gv = ratio0 * ratio0 + ratio1 * ratio1 - 1.0;
        if gv > 0.0 {
            s0 = s;
        } else if gv < 0.0 {
            s1 = s;
        } else {
            break;
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::catalogue::circle;

    use approx::assert_relative_eq;

    #[test]
    fn signed_distance_exact() {
        let c = Section::Circle { radius: 8.0 };
        assert_relative_eq!(
            c.signed_distance(Point2::new(3.0, 4.0)),
            -3.0,
            epsilon = 1e-14
        );
        for (a, b) in [(10.0, 7.0), (5.0, 8.0), (6.0, 6.0)] {
            let e = Section::Ellipse { a, b };
            for i in 0..97 {
                let th = TAU * i as f64 / 97.0 + 0.01;
                let q = e.point(th);
                let nrm = e.outward_normal(th).into_inner();
                assert!(e.signed_distance(q).abs() < 1e-9);
                // Along the normal, within the radius of curvature, distances are exact.
                let rmin = a.min(b).powi(2) / a.max(b);
                for d in [-0.9 * rmin, -0.3, 0.2, 1.0, 5.0] {
                    let p = q + nrm * d;
                    assert!(
                        (e.signed_distance(p) - d).abs() < 1e-9,
                        "a={a} b={b} th={th} d={d}: {}",
                        e.signed_distance(p)
                    );
                }
            }
            // On the axes.
            assert_relative_eq!(
                e.signed_distance(Point2::origin()),
                -a.min(b),
                epsilon = 1e-12
            );
            assert_relative_eq!(
                e.signed_distance(Point2::new(a + 1.0, 0.0)),
                1.0,
                epsilon = 1e-12
            );
        }
        // Perimeter vs a fine polygon.
        let e = Section::Ellipse { a: 10.0, b: 7.0 };
        let n = 200_000;
        let poly: f64 = (0..n)
            .map(|i| {
                (e.point(TAU * (i + 1) as f64 / n as f64) - e.point(TAU * i as f64 / n as f64))
                    .norm()
            })
            .sum();
        assert_relative_eq!(e.perimeter(), poly, epsilon = 1e-7);
        assert_relative_eq!(circle(8.0).perimeter(), 16.0 * PI, epsilon = 1e-12);
        // Arc-length parameters are equally spaced along the ellipse.
        let ps = e.arc_length_params(96);
        let steps: Vec<f64> = (0..96)
            .map(|i| {
                let a = ps[i];
                let b = if i + 1 < 96 { ps[i + 1] } else { TAU };
                let m = 200;
                (0..m)
                    .map(|j| {
                        let t0 = a + (b - a) * j as f64 / m as f64;
                        let t1 = a + (b - a) * (j + 1) as f64 / m as f64;
                        (e.point(t1) - e.point(t0)).norm()
                    })
                    .sum()
            })
            .collect();
        for s in &steps {
            assert_relative_eq!(*s, e.perimeter() / 96.0, epsilon = 1e-6);
        }
    }
}
