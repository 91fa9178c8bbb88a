//! Exact pipe geometry for fixtures, tests and benchmarks: centrelines made of lines, circular
//! arcs and helices, closed plane sections (circle, ellipse), closed hollow or solid meshes whose
//! vertices lie on the exact surface, and exact distances to that surface.
//!
//! # Conventions
//! * A [`Centreline`] starts at the origin with unit tangent +Z. Its rotation-minimizing frame
//!   (RMF, parallel transport) starts as the identity: local x = X, local y = Y, tangent = Z.
//! * A [`Section`] is a closed plane curve in the local (x, y) plane, counter-clockwise.
//! * The pipe surface is X(s, t) = C(s) + F(s)·q(t) with C the centreline, F(s) the RMF (columns
//!   local x, local y, tangent) and q(t) the section (z = 0). Because F is rotation-minimizing,
//!   ∂X/∂s = T(s)·(1 − κ(s) N(s)·q) is parallel to the tangent, so the surface normal lies in the
//!   section plane. Hence the nearest surface point of any point p (close enough to the wall that
//!   normal planes do not cross) lies in p's own normal plane, and *in-plane distances are true
//!   3D distances*: [`PipeSpec::signed_distance_outer`] is exact.
//! * The exact volume of such a pipe is L·(A_outer − A_bore) (sections centred on the
//!   centreline, Pappus–Guldin for tubes).

use nalgebra::{Matrix3, Point2, Point3, Rotation3, Unit, Vector2, Vector3};
use pipeslice::mesh::{BaseEnd, EndFace, Mesh, Part};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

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
struct State {
    point: Point3<f64>,
    frame: Matrix3<f64>,
    dtds: Vector3<f64>,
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
    fn starts(&self) -> Vec<(f64, State)> {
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

    fn state_with(&self, starts: &[(f64, State)], s: f64) -> State {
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
    fn axes(&self) -> (f64, f64) {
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

/// Vertex layout of a mesh built by [`PipeSpec::mesh`].
struct Layout {
    /// s of every ring.
    s: Vec<f64>,
    /// Parameters of the outer and bore rings.
    outer_params: Vec<f64>,
    bore_params: Option<Vec<f64>>,
    /// Counts of the interior rings of a solid end cap, outermost first (excluding the wall
    /// ring), and whether there is a centre vertex.
    cap_rings: Vec<usize>,
}

impl PipeSpec {
    fn n_around(&self) -> usize {
        self.n_around.max(3)
    }

    fn n_segments(&self) -> usize {
        let l = self.centreline.length();
        let h = if self.ring_spacing > 0.0 {
            self.ring_spacing
        } else {
            1.0
        };
        ((l / h - 1e-9).ceil() as usize).max(1)
    }

    /// Ring counts of a solid end cap: concentric scaled copies of the outer section with about
    /// the same edge length, down to a ring of about 6 and one centre vertex (valence ≈ 6).
    fn cap_ring_counts(&self) -> Vec<usize> {
        let n = self.n_around();
        let (a, b) = self.outer.axes();
        let h = self.outer.perimeter() / n as f64;
        let m = ((0.5 * (a + b) / h).round() as usize).max(1);
        (1..m)
            .map(|j| {
                let lam = (m - j) as f64 / m as f64;
                ((n as f64 * lam).round() as usize).max(6).min(n)
            })
            .collect()
    }

    fn layout(&self) -> Layout {
        let k = self.n_segments();
        let l = self.centreline.length();
        let n = self.n_around();
        Layout {
            s: (0..=k).map(|i| l * i as f64 / k as f64).collect(),
            outer_params: self.outer.arc_length_params(n),
            bore_params: self.bore.map(|b| b.arc_length_params(n)),
            cap_rings: if self.bore.is_none() {
                self.cap_ring_counts()
            } else {
                Vec::new()
            },
        }
    }

    /// Number of triangles [`PipeSpec::mesh`] produces.
    pub fn triangle_count(&self) -> usize {
        let n = self.n_around();
        let k = self.n_segments();
        let wall = 2 * n * k;
        match self.bore {
            Some(_) => 2 * wall + 2 * 2 * n,
            None => {
                let rings = self.cap_ring_counts();
                let mut cap = 0;
                let mut prev = n;
                for &r in &rings {
                    cap += prev + r;
                    prev = r;
                }
                cap += prev;
                wall + 2 * cap
            }
        }
    }

    /// Closed, 2-manifold, outward-oriented (counter-clockwise seen from outside) indexed mesh:
    /// outer wall, bore wall (facing the axis), and end caps (an annulus between the outer and
    /// bore rings, or for a solid rod a disk of concentric rings with a valence-≈6 centre).
    /// Every vertex lies on the exact surface. Vertex order: outer rings (ring k, vertex i at
    /// index k·n + i), then bore rings likewise, then bottom-cap then top-cap interior vertices.
    pub fn mesh(&self) -> Mesh {
        self.mesh_with_caps(false)
    }

    /// As [`PipeSpec::mesh`], but a solid rod's end caps are fans from the centre vertex to every
    /// wall-ring vertex (one vertex of valence `n_around + 2`, long thin triangles), as many CAD
    /// exporters write them. Used by the benchmarks: the skeleton must not slow down on such caps.
    /// A hollow pipe's mesh is the same as [`PipeSpec::mesh`].
    pub fn mesh_fan_caps(&self) -> Mesh {
        self.mesh_with_caps(true)
    }

    /// [`PipeSpec::mesh_fan_caps`] as a triangle soup.
    pub fn triangles_fan_caps(&self) -> Vec<[Point3<f64>; 3]> {
        let m = self.mesh_fan_caps();
        m.faces
            .iter()
            .map(|f| [m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]])
            .collect()
    }

    fn mesh_with_caps(&self, fan: bool) -> Mesh {
        let mut lay = self.layout();
        if fan {
            lay.cap_rings.clear();
        }
        let n = lay.outer_params.len();
        let nr = lay.s.len();
        let starts = self.centreline.starts();
        let states: Vec<State> = lay
            .s
            .iter()
            .map(|&s| self.centreline.state_with(&starts, s))
            .collect();
        let place = |st: &State, q: Point2<f64>| st.point + st.frame * Vector3::new(q.x, q.y, 0.0);
        let mut vertices = Vec::new();
        for st in &states {
            for &th in &lay.outer_params {
                vertices.push(place(st, self.outer.point(th)));
            }
        }
        let bore_base = vertices.len();
        if let (Some(bore), Some(bp)) = (self.bore, &lay.bore_params) {
            for st in &states {
                for &th in bp {
                    vertices.push(place(st, bore.point(th)));
                }
            }
        }
        let o = |k: usize, i: usize| k * n + i % n;
        let bi = |k: usize, i: usize| bore_base + k * n + i % n;
        let mut faces = Vec::new();
        for k in 0..nr - 1 {
            for i in 0..n {
                faces.push([o(k, i), o(k, i + 1), o(k + 1, i + 1)]);
                faces.push([o(k, i), o(k + 1, i + 1), o(k + 1, i)]);
            }
        }
        if self.bore.is_some() {
            for k in 0..nr - 1 {
                for i in 0..n {
                    faces.push([bi(k, i), bi(k + 1, i + 1), bi(k, i + 1)]);
                    faces.push([bi(k, i), bi(k + 1, i), bi(k + 1, i + 1)]);
                }
            }
            for (k, flip) in [(0, true), (nr - 1, false)] {
                for i in 0..n {
                    let t1 = [o(k, i), o(k, i + 1), bi(k, i + 1)];
                    let t2 = [o(k, i), bi(k, i + 1), bi(k, i)];
                    for t in [t1, t2] {
                        faces.push(if flip { [t[0], t[2], t[1]] } else { t });
                    }
                }
            }
        } else {
            for (k, flip) in [(0, true), (nr - 1, false)] {
                let st = &states[k];
                let mut outer_ring: Vec<usize> = (0..n).map(|i| o(k, i)).collect();
                let mut outer_n = n;
                let m = lay.cap_rings.len() + 1;
                let mut tris = Vec::new();
                for (j, &cnt) in lay.cap_rings.iter().enumerate() {
                    let lam = (m - 1 - j) as f64 / m as f64;
                    let base = vertices.len();
                    for th in self.outer.arc_length_params(cnt) {
                        let q = self.outer.point(th);
                        vertices.push(place(st, Point2::new(q.x * lam, q.y * lam)));
                    }
                    let inner: Vec<usize> = (base..base + cnt).collect();
                    zipper(&outer_ring, &inner, &mut tris);
                    outer_ring = inner;
                    outer_n = cnt;
                }
                let centre = vertices.len();
                vertices.push(st.point);
                for i in 0..outer_n {
                    tris.push([outer_ring[i], outer_ring[(i + 1) % outer_n], centre]);
                }
                for t in tris {
                    faces.push(if flip { [t[0], t[2], t[1]] } else { t });
                }
            }
        }
        Mesh { vertices, faces }
    }

    /// The mesh as a triangle soup.
    pub fn triangles(&self) -> Vec<[Point3<f64>; 3]> {
        let m = self.mesh();
        m.faces
            .iter()
            .map(|f| [m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]])
            .collect()
    }

    /// The exact placed part: [`PipeSpec::mesh`], identity `to_part`, and both end faces from
    /// the mesh's end rings. Outer loops run counter-clockwise seen from outside the part, bore
    /// loops clockwise (material on the left, as in [`pipeslice::mesh::section`]). `area` and
    /// `centre` are those of the polygonal face of the mesh; the bottom centre is the origin.
    pub fn part(&self) -> Part {
        let mesh = self.mesh();
        let n = self.n_around();
        let nr = self.n_segments() + 1;
        let bore_base = nr * n;
        let ring = |base: usize, k: usize| -> Vec<Point3<f64>> {
            (0..n).map(|i| mesh.vertices[base + k * n + i]).collect()
        };
        let l = self.centreline.length();
        let make = |k: usize, bottom: bool| -> EndFace {
            let s = if bottom { 0.0 } else { l };
            let frame = self.centreline.frame(s);
            let c = self.centreline.point(s);
            let mut outer = ring(0, k);
            let mut holes = Vec::new();
            if self.bore.is_some() {
                let mut h = ring(bore_base, k);
                if !bottom {
                    h.reverse();
                }
                holes.push(h);
            }
            if bottom {
                outer.reverse();
            }
            // Area and centroid in the local (x, y) plane of the end.
            let loc = |p: &Point3<f64>| {
                let v = frame.inverse() * (p - c);
                Vector2::new(v.x, v.y)
            };
            let poly = |pts: &[Point3<f64>]| -> (f64, Vector2<f64>) {
                let mut a = 0.0;
                let mut m = Vector2::zeros();
                for i in 0..pts.len() {
                    let p = loc(&pts[i]);
                    let q = loc(&pts[(i + 1) % pts.len()]);
                    let cr = p.x * q.y - q.x * p.y;
                    a += 0.5 * cr;
                    m += (p + q) * (cr / 6.0);
                }
                (a, m)
            };
            let (mut area, mut mom) = poly(&ring(0, k));
            if self.bore.is_some() {
                let (ab, mb) = poly(&ring(bore_base, k));
                area -= ab;
                mom -= mb;
            }
            let cen = if bottom || area == 0.0 {
                c
            } else {
                let v = mom / area;
                c + frame * Vector3::new(v.x, v.y, 0.0)
            };
            let t = frame * Vector3::z();
            EndFace {
                centre: cen,
                normal: Unit::new_normalize(if bottom { -t } else { t }),
                outer,
                holes,
                area,
            }
        };
        let bottom = make(0, true);
        let top = make(nr - 1, false);
        // end-cap faces: all three corners in the end plane
        let on_plane = |f: &[usize; 3], c: &Point3<f64>, n: &Vector3<f64>| {
            f.iter()
                .all(|&v| (mesh.vertices[v] - c).dot(n).abs() < 1e-9)
        };
        let (cb, nb) = (
            self.centreline.point(0.0),
            self.centreline.tangent(0.0).into_inner(),
        );
        let (ct, nt) = (
            self.centreline.point(l),
            self.centreline.tangent(l).into_inner(),
        );
        let bottom_faces = (0..mesh.faces.len())
            .filter(|&i| on_plane(&mesh.faces[i], &cb, &nb))
            .collect();
        let top_faces = (0..mesh.faces.len())
            .filter(|&i| on_plane(&mesh.faces[i], &ct, &nt))
            .collect();
        Part {
            mesh,
            to_part: nalgebra::Isometry3::identity(),
            bottom,
            top,
            base: BaseEnd::Lowest,
            warnings: Vec::new(),
            bottom_faces,
            top_faces,
            weld_tolerance: 0.0,
        }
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

/// Triangulates the band between an outer ring `a` and an inner ring `b` (both counter-clockwise,
/// both starting at parameter 0, uniform in arc fraction): triangles counter-clockwise.
fn zipper(a: &[usize], b: &[usize], out: &mut Vec<[usize; 3]>) {
    let (na, nb) = (a.len(), b.len());
    let (mut i, mut j) = (0, 0);
    while i < na || j < nb {
        let fa = (i + 1) as f64 / na as f64;
        let fb = (j + 1) as f64 / nb as f64;
        if j == nb || (i < na && fa <= fb) {
            out.push([a[i % na], a[(i + 1) % na], b[j % nb]]);
            i += 1;
        } else {
            out.push([a[i % na], b[(j + 1) % nb], b[j % nb]]);
            j += 1;
        }
    }
}

fn circle(radius: f64) -> Section {
    Section::Circle { radius }
}

fn paper_spec(name: &str, pieces: Vec<Piece>, outer: Section, bore: Section) -> PipeSpec {
    let centreline = Centreline { pieces };
    // ≈ 1 mm rings, but at most 64 ring segments so that a fixture stays ≲ 25k triangles.
    let l = centreline.length();
    PipeSpec {
        name: name.to_string(),
        centreline,
        outer,
        bore: Some(bore),
        n_around: 96,
        ring_spacing: (l / 64.0).max(1.0),
    }
}

/// The five paper-style fixtures: outer circle radius 8 and bore radius 6 unless said,
/// bends mild (the surface normal turns ≤ 12° along any path: they were chosen when each path
/// printed at fixed A and C, the paper's method; [`bent_fixtures`] has real bends),
/// 96 vertices a ring, rings ≈ 1 mm apart (wider where needed to stay ≲ 25k triangles).
/// Every fixture's z rises monotonically along the centreline and every surface generator line.
pub fn paper_fixtures() -> Vec<PipeSpec> {
    let o = circle(8.0);
    let b = circle(6.0);
    vec![
        paper_spec("straight", vec![Piece::Line { length: 60.0 }], o, b),
        paper_spec(
            "arc_circle",
            vec![Piece::Arc {
                radius: 250.0,
                angle_rad: 12f64.to_radians(),
                toward_rad: 0.0,
            }],
            o,
            b,
        ),
        paper_spec(
            "arc_ellipse",
            vec![Piece::Arc {
                radius: 250.0,
                angle_rad: 12f64.to_radians(),
                toward_rad: 0.0,
            }],
            Section::Ellipse { a: 10.0, b: 7.0 },
            Section::Ellipse { a: 8.0, b: 5.0 },
        ),
        paper_spec(
            "s_bend",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 60.0,
                    angle_rad: 12f64.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Arc {
                    radius: 60.0,
                    angle_rad: 12f64.to_radians(),
                    toward_rad: PI,
                },
                Piece::Line { length: 10.0 },
            ],
            o,
            b,
        ),
        paper_spec(
            "space_curve",
            vec![
                Piece::Line { length: 5.0 },
                Piece::Helix {
                    radius: 20.0,
                    pitch: 400.0,
                    angle_rad: 0.72,
                    toward_rad: 0.0,
                },
            ],
            o,
            b,
        ),
    ]
}

/// The paper's bent cases with real bends (Fig. 14 and 16), and elbows, for the simultaneous A/C
/// planner: outer circle radius 8 and bore radius 6 unless said.
///
/// - `bend60`: a plane arc of 60° on R 60 (Ø16/Ø12);
/// - `ellipse45`: the 10 × 7 mm ellipse (bore 8 × 5) on a 45° arc of R 80;
/// - `s_bend30`: 10 mm line, ±30° arcs of R 60, 10 mm line;
/// - `helix`: 5 mm line and one turn of a helix of radius 10 and pitch 150;
/// - `multi_segment`: a plane curve of lines and arcs of 20°, 20° and 15° (R 50, 50, 70), bending
///   both ways;
/// - `elbow45`, `elbow90`: OD 20, ID 16 on a bend radius of 2.5 × OD (50 mm).
pub fn bent_fixtures() -> Vec<PipeSpec> {
    let o = circle(8.0);
    let b = circle(6.0);
    let arc = |radius: f64, deg: f64, toward_rad: f64| Piece::Arc {
        radius,
        angle_rad: deg.to_radians(),
        toward_rad,
    };
    let line = |length: f64| Piece::Line { length };
    vec![
        paper_spec("bend60", vec![arc(60.0, 60.0, 0.0)], o, b),
        paper_spec(
            "ellipse45",
            vec![arc(80.0, 45.0, 0.0)],
            Section::Ellipse { a: 10.0, b: 7.0 },
            Section::Ellipse { a: 8.0, b: 5.0 },
        ),
        paper_spec(
            "s_bend30",
            vec![
                line(10.0),
                arc(60.0, 30.0, 0.0),
                arc(60.0, 30.0, PI),
                line(10.0),
            ],
            o,
            b,
        ),
        paper_spec(
            "helix",
            vec![
                line(5.0),
                Piece::Helix {
                    radius: 10.0,
                    pitch: 150.0,
                    angle_rad: TAU,
                    toward_rad: 0.0,
                },
            ],
            o,
            b,
        ),
        paper_spec(
            "multi_segment",
            vec![
                line(8.0),
                arc(50.0, 20.0, 0.0),
                line(8.0),
                arc(50.0, 20.0, PI),
                arc(70.0, 15.0, 0.0),
                line(8.0),
            ],
            o,
            b,
        ),
        paper_spec(
            "elbow45",
            vec![arc(50.0, 45.0, 0.0)],
            circle(10.0),
            circle(8.0),
        ),
        paper_spec(
            "elbow90",
            vec![arc(50.0, 90.0, 0.0)],
            circle(10.0),
            circle(8.0),
        ),
    ]
}

/// The 16 skeletonizer test tubes: outer radius 10, solid or hollow (bore radius 8); straight,
/// 90° bend, S-bend and helix; each at about 5k and 50k triangles. Names like
/// `straight_solid_5k`.
pub fn skeleton_tubes() -> Vec<PipeSpec> {
    let shapes: [(&str, Vec<Piece>); 4] = [
        ("straight", vec![Piece::Line { length: 100.0 }]),
        (
            "bend90",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: FRAC_PI_2,
                    toward_rad: 0.0,
                },
                Piece::Line { length: 10.0 },
            ],
        ),
        (
            "sbend",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: 60f64.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: 60f64.to_radians(),
                    toward_rad: PI,
                },
                Piece::Line { length: 10.0 },
            ],
        ),
        (
            "helix",
            vec![Piece::Helix {
                radius: 25.0,
                pitch: 120.0,
                angle_rad: 4.0,
                toward_rad: 0.0,
            }],
        ),
    ];
    let mut out = Vec::new();
    for (name, pieces) in shapes {
        for (kind, bore) in [("solid", None), ("hollow", Some(circle(8.0)))] {
            for (tag, count) in [("5k", 5_000), ("50k", 50_000)] {
                let spec = PipeSpec {
                    name: format!("{name}_{kind}_{tag}"),
                    centreline: Centreline {
                        pieces: pieces.clone(),
                    },
                    outer: circle(10.0),
                    bore,
                    n_around: 32,
                    ring_spacing: 1.0,
                };
                out.push(spec.with_triangle_count(count));
            }
        }
    }
    out
}

/// An equal tee: a main tube along X (x ∈ [−half_len, half_len]) and a branch along +Y
/// (y up to `half_len`), both of outer radius `r_out` and bore `r_in` (0 for solid), as a
/// closed, outward triangle soup with `n` segments around (rounded up to a multiple of 4).
///
/// Two equal cylinders meet in two planar half-ellipses (x = ±y), so the tee is meshed
/// exactly: the main wall is a grid in (angle, x) sheared to stop at the seam, the branch wall
/// a grid in (angle, y) starting at it, with the same angles, so the seam's vertices are shared.
/// It has three planar end faces: the fixture of a branch, which the slicer must refuse. With
/// `cone_branch` (solid tees only, `r_in` = 0) the branch ends in a cone of height `r_out`
/// instead, so only two planar end faces remain and the branch shows in the skeleton alone.
pub fn tee_triangles(
    r_out: f64,
    r_in: f64,
    half_len: f64,
    n: usize,
    cone_branch: bool,
) -> Vec<[Point3<f64>; 3]> {
    let cone_branch = cone_branch && r_in <= 0.0;
    let n = n.max(8).div_ceil(4) * 4;
    let rows = 24;
    let ang = |k: usize| TAU * (k % n) as f64 / n as f64;
    let mut out = Vec::new();
    // `sign` +1: outer surface (normals away from the axis), −1: bore
    let surface = |r: f64, sign: f64, out: &mut Vec<[Point3<f64>; 3]>| {
        // main wall, right (x > 0) and left halves: x from the seam s(φ) = r·max(cos φ, 0)
        for side in [1.0, -1.0] {
            let v = |k: usize, j: usize| {
                let phi = ang(k);
                let s = r * phi.cos().max(0.0);
                let t = j as f64 / rows as f64;
                Point3::new(
                    side * (s + t * (half_len - s)),
                    r * phi.cos(),
                    r * phi.sin(),
                )
            };
            for k in 0..n {
                for j in 0..rows {
                    let q = [v(k, j), v(k + 1, j), v(k + 1, j + 1), v(k, j + 1)];
                    quad(out, q, |p| Vector3::new(0.0, p.y, p.z) * sign);
                }
            }
        }
        // branch wall: y from the seam r·|cos ψ| to half_len
        let v = |k: usize, j: usize| {
            let psi = ang(k);
            let b = r * psi.cos().abs();
            let t = j as f64 / rows as f64;
            Point3::new(r * psi.cos(), b + t * (half_len - b), r * psi.sin())
        };
        for k in 0..n {
            for j in 0..rows {
                let q = [v(k, j), v(k + 1, j), v(k + 1, j + 1), v(k, j + 1)];
                quad(out, q, |p| Vector3::new(p.x, 0.0, p.z) * sign);
            }
        }
    };
    surface(r_out, 1.0, &mut out);
    if r_in > 0.0 {
        surface(r_in, -1.0, &mut out);
    }
    // end faces: annuli (or discs) at x = ±half_len and y = half_len
    // (outward normal, in-plane axes); the face's centre is normal · half_len
    let ends = [
        (Vector3::x(), Vector3::y(), Vector3::z()),
        (-Vector3::x(), Vector3::y(), Vector3::z()),
        (Vector3::y(), Vector3::x(), Vector3::z()),
    ];
    for (e, (normal, e1, e2)) in ends.iter().enumerate() {
        let at =
            |r: f64, a: f64| Point3::from(normal * half_len + (e1 * a.cos() + e2 * a.sin()) * r);
        for k in 0..n {
            if e == 2 && cone_branch {
                let apex = Point3::new(0.0, half_len + r_out, 0.0);
                let (a0, a1) = (ang(k), ang(k + 1));
                let t = [apex, at(r_out, a0), at(r_out, a1)];
                let c = Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0);
                orient(&mut out, t, &Vector3::new(c.x, r_out, c.z));
                continue;
            }
            let (a0, a1) = (ang(k), ang(k + 1));
            if r_in > 0.0 {
                let q = [at(r_in, a0), at(r_out, a0), at(r_out, a1), at(r_in, a1)];
                quad(&mut out, q, |_| *normal);
            } else {
                orient(
                    &mut out,
                    [at(0.0, 0.0), at(r_out, a0), at(r_out, a1)],
                    normal,
                );
            }
        }
    }
    out
}

/// Two triangles of the quad `q`, each wound so its normal agrees with `outward` at its centre.
fn quad(
    out: &mut Vec<[Point3<f64>; 3]>,
    q: [Point3<f64>; 4],
    outward: impl Fn(&Point3<f64>) -> Vector3<f64>,
) {
    for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
        let c = Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0);
        orient(out, t, &outward(&c));
    }
}

/// Pushes `t`, wound so its normal agrees with `outward`; drops zero-area triangles.
fn orient(out: &mut Vec<[Point3<f64>; 3]>, t: [Point3<f64>; 3], outward: &Vector3<f64>) {
    let nrm = (t[1] - t[0]).cross(&(t[2] - t[0]));
    if nrm.norm() <= 1e-12 {
        return;
    }
    if nrm.dot(outward) >= 0.0 {
        out.push(t);
    } else {
        out.push([t[0], t[2], t[1]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use std::collections::BTreeMap;

    /// `cases` property-test cases from a fixed seed (`PROPTEST_RNG_SEED` explores others).
    pub(crate) fn seeded(cases: u32) -> proptest::test_runner::Config {
        let mut c = proptest::test_runner::Config {
            cases,
            ..proptest::test_runner::Config::default()
        };
        if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
            c.rng_seed = proptest::test_runner::RngSeed::Fixed(20_261_216);
        }
        c
    }

    fn all_specs() -> Vec<PipeSpec> {
        let mut v = paper_fixtures();
        v.extend(skeleton_tubes());
        v
    }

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

    /// Every undirected edge in exactly 2 faces with opposite directions; positive volume equal
    /// to the exact volume within 1 %; every vertex on the exact surface.
    pub(crate) fn check_closed(mesh: &Mesh) -> f64 {
        let mut edges: BTreeMap<(usize, usize), (usize, usize)> = BTreeMap::new();
        for f in &mesh.faces {
            for e in 0..3 {
                let (a, b) = (f[e], f[(e + 1) % 3]);
                assert_ne!(a, b);
                let ent = edges.entry((a.min(b), a.max(b))).or_default();
                if a < b {
                    ent.0 += 1;
                } else {
                    ent.1 += 1;
                }
            }
        }
        for (e, c) in &edges {
            assert_eq!(*c, (1, 1), "edge {e:?}");
        }
        let mut vol = 0.0;
        for f in &mesh.faces {
            let [a, b, c] = f.map(|i| mesh.vertices[i].coords);
            vol += a.dot(&b.cross(&c)) / 6.0;
        }
        vol
    }

    #[test]
    fn meshes_closed_outward_on_surface() {
        for spec in all_specs() {
            let mesh = spec.mesh();
            assert_eq!(mesh.faces.len(), spec.triangle_count(), "{}", spec.name);
            let vol = check_closed(&mesh);
            assert!(vol > 0.0);
            // Against the exact volume of the tube with the polygonal section (coarse tubes),
            // and against the exact smooth volume for the 96-gon paper fixtures.
            let poly = spec.centreline.length() * spec.part().bottom.area;
            assert!(
                (vol - poly).abs() < 0.01 * poly,
                "{}: {vol} vs {poly}",
                spec.name
            );
            if spec.n_around >= 96 {
                let exact = spec.exact_volume();
                assert!(
                    (vol - exact).abs() < 0.01 * exact,
                    "{}: {vol} vs {exact}",
                    spec.name
                );
            }
            // Every wall vertex is on the exact surface; caps in the end planes.
            let l = spec.centreline.length();
            for v in mesh.vertices.iter().step_by(7) {
                let (s, q) = spec.project(v);
                let on_outer = spec.outer.signed_distance(q).abs() < 1e-9;
                let on_bore = spec.bore.is_some_and(|b| b.signed_distance(q).abs() < 1e-9);
                let on_cap = s < 1e-9 || s > l - 1e-9;
                assert!(on_outer || on_bore || on_cap, "{} {v:?}", spec.name);
                if on_cap {
                    let st = spec.centreline.frame(s).inverse() * (v - spec.centreline.point(s));
                    assert!(st.z.abs() < 1e-9);
                }
            }
            // No degenerate face.
            for f in &mesh.faces {
                let [a, b, c] = f.map(|i| mesh.vertices[i]);
                let nrm = (b - a).cross(&(c - a));
                assert!(nrm.norm() > 1e-9, "{} degenerate face", spec.name);
            }
        }
    }

    #[test]
    fn triangle_counts() {
        for spec in paper_fixtures() {
            assert!(spec.triangle_count() <= 25_000, "{}", spec.name);
            assert_eq!(spec.n_around, 96);
        }
        let tubes = skeleton_tubes();
        assert_eq!(tubes.len(), 16);
        for t in &tubes {
            let want = if t.name.ends_with("_5k") {
                5000.0
            } else {
                50000.0
            };
            let got = t.triangle_count() as f64;
            assert!((got - want).abs() < 0.05 * want, "{}: {got}", t.name);
        }
        assert!(tubes.iter().any(|t| t.name == "straight_solid_5k"));
    }

    #[test]
    fn z_rises_along_centreline_and_generators() {
        for spec in paper_fixtures() {
            let cl = &spec.centreline;
            let l = cl.length();
            let n = 400;
            let params = spec.outer.arc_length_params(48);
            let mut prev_c = f64::NEG_INFINITY;
            let mut prev: Vec<f64> = vec![f64::NEG_INFINITY; params.len()];
            for i in 0..=n {
                let s = l * i as f64 / n as f64;
                let c = cl.point(s);
                assert!(c.z > prev_c, "{} centreline at s={s}", spec.name);
                assert!(cl.tangent(s).z > 0.1);
                prev_c = c.z;
                let f = cl.frame(s);
                for (j, &th) in params.iter().enumerate() {
                    let q = spec.outer.point(th);
                    let x = c + f * Vector3::new(q.x, q.y, 0.0);
                    assert!(x.z > prev[j], "{} generator {j} at s={s}", spec.name);
                    prev[j] = x.z;
                }
            }
        }
    }

    #[test]
    fn part_end_faces() {
        for spec in paper_fixtures().into_iter().take(3) {
            let part = spec.part();
            assert_relative_eq!(
                part.bottom.normal.into_inner(),
                -Vector3::z(),
                epsilon = 1e-15
            );
            assert!(part.bottom.centre.coords.norm() < 1e-12);
            let l = spec.centreline.length();
            assert!((part.top.centre - spec.centreline.point(l)).norm() < 1e-9);
            assert!(
                (part.top.normal.into_inner() - spec.centreline.tangent(l).into_inner()).norm()
                    < 1e-12
            );
            let exact = spec.outer.area() - spec.bore.map_or(0.0, |b| b.area());
            for face in [&part.bottom, &part.top] {
                assert!((face.area - exact).abs() < 0.01 * exact);
                // Outer loop CCW seen from outside, hole CW.
                let area = |pts: &[Point3<f64>]| {
                    let o = face.centre;
                    let mut s = Vector3::zeros();
                    for i in 0..pts.len() {
                        s += (pts[i] - o).cross(&(pts[(i + 1) % pts.len()] - o));
                    }
                    0.5 * s.dot(&face.normal)
                };
                assert!(area(&face.outer) > 0.0);
                assert_eq!(face.holes.len(), 1);
                assert!(area(&face.holes[0]) < 0.0);
                assert_relative_eq!(
                    area(&face.outer) + area(&face.holes[0]),
                    face.area,
                    epsilon = 1e-9
                );
            }
        }
    }

    #[test]
    fn tee_is_closed_and_has_the_exact_volume() {
        for (r_in, cone) in [(6.0, false), (0.0, false), (0.0, true)] {
            let (r, l) = (8.0, 30.0);
            let soup = tee_triangles(r, r_in, l, 96, cone);
            // every edge used exactly twice, once each way (closed, consistently wound)
            let key = |p: &Point3<f64>| [p.x, p.y, p.z].map(|c| (c * 1e9).round() as i64);
            let mut edges = std::collections::BTreeMap::new();
            let mut vol = 0.0;
            for t in &soup {
                for k in 0..3 {
                    *edges.entry((key(&t[k]), key(&t[(k + 1) % 3]))).or_insert(0) += 1;
                }
                vol += t[0].coords.dot(&t[1].coords.cross(&t[2].coords)) / 6.0;
            }
            for (&(a, b), &c) in &edges {
                assert_eq!(c, 1, "edge used {c} times one way");
                assert_eq!(edges.get(&(b, a)), Some(&1), "open edge");
            }
            // union of two equal cylinders: main + branch − half a Steinmetz solid (16 r³/3),
            // for each of the outer surface and the bore; plus the cone
            let tee = |r: f64| PI * r * r * 3.0 * l - 8.0 * r.powi(3) / 3.0;
            let exact = tee(r) - tee(r_in) + if cone { PI * r * r * r / 3.0 } else { 0.0 };
            assert!((vol - exact).abs() < 3e-3 * exact, "{vol} vs {exact}");
        }
    }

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

/// Which face of a [`loft_triangles`] pipe a triangle belongs to (a CAD model's B-rep faces).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoftFace {
    /// The outer wall (with any shoulders between rings).
    Outer,
    /// The bore's wall.
    Bore,
    /// The end face at the first rings.
    Bottom,
    /// The end face at the last rings.
    Top,
    /// A second face of the outer wall (see [`split_wall_tube_triangles`]).
    OuterB,
}

/// A closed, outward pipe lofted through rings: `outer[i]` and `bore[i]` are closed loops
/// (counter-clockwise seen from +Z, all of the same vertex count), consecutive outer rings are
/// joined by quad strips (two rings at the same height with different sizes give a planar
/// shoulder: a collar or a flange), and the first and last outer/bore rings are joined by
/// planar end annuli. Each triangle comes with the face it belongs to.
pub fn loft_triangles(
    outer: &[Vec<Point3<f64>>],
    bore: &[Vec<Point3<f64>>],
) -> Vec<(LoftFace, [Point3<f64>; 3])> {
    let mut out = Vec::new();
    let (Some(n), Some(nb)) = (outer.first().map(Vec::len), bore.first().map(Vec::len)) else {
        return out;
    };
    let strip = |rings: &[Vec<Point3<f64>>], inward: bool, face: LoftFace, out: &mut Vec<_>| {
        for w in rings.windows(2) {
            let m = w[0].len().min(w[1].len());
            for k in 0..m {
                let (a, b) = (w[0][k], w[0][(k + 1) % m]);
                let (c, d) = (w[1][(k + 1) % m], w[1][k]);
                // counter-clockwise rings going up: (a, b, c) faces away from the axis
                for t in [[a, b, c], [a, c, d]] {
                    let t = if inward { [t[0], t[2], t[1]] } else { t };
                    if (t[1] - t[0]).cross(&(t[2] - t[0])).norm() > 1e-12 {
                        out.push((face, t));
                    }
                }
            }
        }
    };
    strip(outer, false, LoftFace::Outer, &mut out);
    strip(bore, true, LoftFace::Bore, &mut out);
    if n == nb {
        let (o0, b0) = (&outer[0], &bore[0]);
        let (o1, b1) = (&outer[outer.len() - 1], &bore[bore.len() - 1]);
        for k in 0..n {
            let k1 = (k + 1) % n;
            // bottom faces −Z: clockwise seen from +Z
            for t in [[o0[k], b0[k], b0[k1]], [o0[k], b0[k1], o0[k1]]] {
                out.push((LoftFace::Bottom, t));
            }
            for t in [[o1[k], o1[k1], b1[k1]], [o1[k], b1[k1], b1[k]]] {
                out.push((LoftFace::Top, t));
            }
        }
    }
    out
}

/// A ring of `n` points of a circle of radius `r` at height `z` (counter-clockwise), starting
/// at angle `phase_rad`.
pub fn circle_ring(r: f64, z: f64, n: usize, phase_rad: f64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|k| {
            let a = phase_rad + TAU * k as f64 / n as f64;
            Point3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// A CAD-style rounded square (side `side`, corner radius `corner`) at height `z`, as a
/// counter-clockwise ring: each straight side one segment, each corner `per_corner` segments.
pub fn rounded_square_ring(side: f64, corner: f64, per_corner: usize, z: f64) -> Vec<Point3<f64>> {
    let h = 0.5 * side - corner;
    let mut ring = Vec::new();
    for (q, (cx, cy)) in [(h, h), (-h, h), (-h, -h), (h, -h)].into_iter().enumerate() {
        for i in 0..=per_corner {
            let a = FRAC_PI_2 * (q as f64 + i as f64 / per_corner as f64);
            ring.push(Point3::new(cx + corner * a.cos(), cy + corner * a.sin(), z));
        }
    }
    ring
}

/// A straight tube (outer radius `r_out`, bore `r_in`) with coaxial collars: each `(z0, z1,
/// r_collar)` widens the outer wall to `r_collar` between heights z0 and z1, with planar
/// shoulders at both heights (tedsluis/3d-parts' filament-holder pipe is such a tube).
pub fn collar_tube_triangles(
    r_out: f64,
    r_in: f64,
    length: f64,
    collars: &[(f64, f64, f64)],
    n: usize,
) -> Vec<[Point3<f64>; 3]> {
    let mut outer = vec![circle_ring(r_out, 0.0, n, 0.0)];
    for &(z0, z1, rc) in collars {
        outer.push(circle_ring(r_out, z0, n, 0.0));
        outer.push(circle_ring(rc, z0, n, 0.0));
        outer.push(circle_ring(rc, z1, n, 0.0));
        outer.push(circle_ring(r_out, z1, n, 0.0));
    }
    outer.push(circle_ring(r_out, length, n, 0.0));
    let bore = vec![
        circle_ring(r_in, 0.0, n, 0.0),
        circle_ring(r_in, length, n, 0.0),
    ];
    loft_triangles(&outer, &bore)
        .into_iter()
        .map(|(_, t)| t)
        .collect()
}

/// `soup` as a CAD exporter that tessellates every B-rep face on its own writes it: the
/// vertices of each face are moved by a deterministic pseudo-random offset of up to `crack`
/// mm, different for every face, so the faces no longer share vertices along their common
/// edges (cracks up to 2·`crack` wide).
pub fn cracked(soup: &[(LoftFace, [Point3<f64>; 3])], crack: f64) -> Vec<[Point3<f64>; 3]> {
    let jitter = |p: &Point3<f64>, face: LoftFace| -> Point3<f64> {
        let key = [
            (p.x * 1e6).round() as i64,
            (p.y * 1e6).round() as i64,
            (p.z * 1e6).round() as i64,
            face as i64,
        ];
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for k in key {
            for b in k.to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        let mut unit = [0.0f64; 3];
        for u in &mut unit {
            h ^= h >> 33;
            h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
            h ^= h >> 33;
            *u = (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        }
        let v = Vector3::from(unit) / 3f64.sqrt();
        p + v * crack
    };
    soup.iter()
        .map(|(f, t)| [jitter(&t[0], *f), jitter(&t[1], *f), jitter(&t[2], *f)])
        .collect()
}

/// A straight tube whose outer wall is two B-rep faces, the half-cylinders y ≥ 0 and y ≤ 0,
/// tessellated on their own: rings every `dz_a` mm on the first, every `dz_b` on the second, so
/// along the two straight seams (x = ±r_out) the vertices of one face lie on the edges of the
/// other (T-junctions). `n` vertices around (even); the bore and the end annuli follow the
/// first half's rings; `length` should be a multiple of both spacings.
pub fn split_wall_tube_triangles(
    r_out: f64,
    r_in: f64,
    length: f64,
    n: usize,
    dz_a: f64,
    dz_b: f64,
) -> Vec<(LoftFace, [Point3<f64>; 3])> {
    let n = n.max(8) / 2 * 2;
    let half = n / 2;
    let at = |r: f64, k: usize, z: f64| {
        let a = TAU * k as f64 / n as f64;
        Point3::new(r * a.cos(), r * a.sin(), z)
    };
    let rings = |dz: f64| ((length / dz).round() as usize).max(1);
    let mut out: Vec<(LoftFace, [Point3<f64>; 3])> = Vec::new();
    let mut push =
        |face: LoftFace, q: [Point3<f64>; 4], outward: &dyn Fn(&Point3<f64>) -> Vector3<f64>| {
            let mut tris = Vec::new();
            quad(&mut tris, q, outward);
            out.extend(tris.into_iter().map(|t| (face, t)));
        };
    let radial = |p: &Point3<f64>| Vector3::new(p.x, p.y, 0.0);
    let inward = |p: &Point3<f64>| -Vector3::new(p.x, p.y, 0.0);
    for (face, k0, dz) in [(LoftFace::Outer, 0, dz_a), (LoftFace::OuterB, half, dz_b)] {
        let m = rings(dz);
        for i in 0..m {
            let (z0, z1) = (
                length * i as f64 / m as f64,
                length * (i + 1) as f64 / m as f64,
            );
            for k in k0..k0 + half {
                push(
                    face,
                    [
                        at(r_out, k, z0),
                        at(r_out, k + 1, z0),
                        at(r_out, k + 1, z1),
                        at(r_out, k, z1),
                    ],
                    &radial,
                );
            }
        }
    }
    let m = rings(dz_a);
    for i in 0..m {
        let (z0, z1) = (
            length * i as f64 / m as f64,
            length * (i + 1) as f64 / m as f64,
        );
        for k in 0..n {
            push(
                LoftFace::Bore,
                [
                    at(r_in, k, z0),
                    at(r_in, k + 1, z0),
                    at(r_in, k + 1, z1),
                    at(r_in, k, z1),
                ],
                &inward,
            );
        }
    }
    for k in 0..n {
        push(
            LoftFace::Bottom,
            [
                at(r_in, k, 0.0),
                at(r_out, k, 0.0),
                at(r_out, k + 1, 0.0),
                at(r_in, k + 1, 0.0),
            ],
            &|_| -Vector3::z(),
        );
        push(
            LoftFace::Top,
            [
                at(r_in, k, length),
                at(r_out, k, length),
                at(r_out, k + 1, length),
                at(r_in, k + 1, length),
            ],
            &|_| Vector3::z(),
        );
    }
    out
}
