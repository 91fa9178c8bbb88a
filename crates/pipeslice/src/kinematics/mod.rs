//! Machine coordinates: the table-tilting A/C kinematics (the physical form of eq. 15–16), and
//! the machine program (moves in machine coordinates) that the G-code writer prints.
//!
//! A part point `p` (part frame: bottom end face on z = 0, centred at the origin) at rotary
//! positions A, C is at the machine point
//!
//! ```text
//! m = pivot + R_a(a_sign·A) · ( R_z(c_sign·C) · p + (0, 0, table_offset) )
//! ```
//!
//! with `R_a` the right-handed rotation about machine +X (`a_axis = "x"`) or +Y (`"y"`) and `R_z`
//! about the table normal. C turns the part about its own axis first, then A tilts the table,
//! then the pivot translates to the machine — the chain the paper's eq. 16 means: its literal
//! order, RotY(π/2)·RotZ(t_j), rotates about world Z after the tilt, which leaves the nozzle
//! direction's z-component unchanged and so never turns the surface normal upright for t_j ≠ 0.
//! `pivot + R_a·(0,0,table_offset)` plays the role of the paper's point H (eq. 15).
//! This is LinuxCNC's `xyzac-trt` model without its y offset.

pub mod fit;
pub mod head;
pub mod orient;
pub mod program;
pub use fit::{check_fit, part_extent, FitError, PartExtent};
pub use program::{build_program, build_program_with, ProgramError, ProgramStats};

use crate::profile::{AAxis, KinematicsConfig};
use nalgebra::{Point3, Rotation3, Vector3};

/// The rotations of one rotary position (see [`Kinematics::pose`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// A, degrees.
    pub a_deg: f64,
    /// C, degrees.
    pub c_deg: f64,
    /// [`Kinematics::rotation`] at A, C.
    pub rotation: Rotation3<f64>,
    a: Rotation3<f64>,
    c: Rotation3<f64>,
    a_inv: Rotation3<f64>,
    c_inv: Rotation3<f64>,
}

impl Pose {
    /// Whether this is the pose of exactly `a_deg`, `c_deg` (same bits).
    pub fn is_at(&self, a_deg: f64, c_deg: f64) -> bool {
        self.a_deg.to_bits() == a_deg.to_bits() && self.c_deg.to_bits() == c_deg.to_bits()
    }
}

/// The [`Pose`] of the last A and C asked for, kept while they stay the same (the tips of a
/// support layer, A and C fixed): their sines and cosines computed once per run, the points
/// and directions the same bits as [`Kinematics::inverse`] and [`Kinematics::inverse_dir`]
/// give ([`Kinematics::inverse_at`]; `rotation` is [`Kinematics::rotation`]).
#[derive(Debug, Clone, Default)]
pub struct PoseCache(Option<Pose>);

impl PoseCache {
    /// The pose at `a_deg`, `c_deg`.
    pub fn at(&mut self, kin: &Kinematics, a_deg: f64, c_deg: f64) -> &Pose {
        if !self.0.as_ref().is_some_and(|p| p.is_at(a_deg, c_deg)) {
            self.0 = Some(kin.pose(a_deg, c_deg));
        }
        self.0.get_or_insert_with(|| kin.pose(a_deg, c_deg))
    }
}

/// The rotation [`Kinematics::rotation`] gives at the last A and C asked for, kept while they
/// stay bitwise the same (the points of a straight axial path): its sines and cosines made once
/// per run of equal angles. Lighter than a [`PoseCache`] where only the rotation is wanted, and
/// where the angles change at every point (a bent path) a miss costs only the rotation.
#[derive(Debug, Default, Clone)]
pub struct LastRotation(Option<(u64, u64, Rotation3<f64>)>);

impl LastRotation {
    /// The rotation at `a_deg`, `c_deg`.
    pub fn at(&mut self, kin: &Kinematics, a_deg: f64, c_deg: f64) -> &Rotation3<f64> {
        let key = (a_deg.to_bits(), c_deg.to_bits());
        let (ka, kc, r) = self
            .0
            .get_or_insert_with(|| (key.0, key.1, kin.rotation(a_deg, c_deg)));
        if (*ka, *kc) != key {
            (*ka, *kc, *r) = (key.0, key.1, kin.rotation(a_deg, c_deg));
        }
        r
    }
}

/// Sine and cosine of an angle in degrees, reduced exactly: x = 90°·q + r with q an integer
/// and |r| ≤ 45° (x − 90q is exact: x and 90q lie within a factor of two of each other, or q
/// is 0), r turned into radians (one rounding), and the sine and cosine of that by fdlibm's
/// kernels (`__kernel_sin`, `__kernel_cos`, Sun Microsystems 1993, freely distributable; under
/// one ulp on |y| ≤ π/4), swapped and negated by the quadrant q mod 4. Within a few 1e-16 of
/// the library's `sin_cos` of `to_radians()`, and nearer the truth next to multiples of 90°,
/// whose sines and cosines come out exact (0, ±1; a zero always +0), where the library's
/// argument is off by up to an ulp of π/2 (cos 90° = 6.1e-17). Without the library's
/// reduction it is half the cost, and every rotation of A and C takes two. `None` for angles
/// of 1e15° or more and those that are not finite (the library's to take).
#[inline]
#[allow(clippy::excessive_precision)] // fdlibm's coefficients as published
pub(crate) fn sin_cos_deg(x: f64) -> Option<(f64, f64)> {
    if !x.is_finite() || x.abs() >= 1e15 {
        return None;
    }
    // round(x / 90) to an integer, ties to even (2⁵² + 2⁵¹: the sum's ulp is 1), exactly
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let q = (x / 90.0 + ROUND) - ROUND;
    let r = x - 90.0 * q;
    let y = r * (std::f64::consts::PI / 180.0);
    let z = y * y;
    // The kernels' coefficients are fdlibm's (k_sin.c, k_cos.c), under its notice:
    // Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved. Developed at SunSoft,
    // a Sun Microsystems, Inc. business. Permission to use, copy, modify, and distribute this
    // software is freely granted, provided that this notice is preserved.
    let sin = {
        const S1: f64 = -1.666_666_666_666_663_24e-1;
        const S2: f64 = 8.333_333_333_322_489_46e-3;
        const S3: f64 = -1.984_126_982_985_794_93e-4;
        const S4: f64 = 2.755_731_370_707_006_77e-6;
        const S5: f64 = -2.505_076_025_340_686_34e-8;
        const S6: f64 = 1.589_690_995_211_550_10e-10;
        let v = z * y;
        let rr = S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)));
        y + v * (S1 + z * rr)
    };
    let cos = {
        const C1: f64 = 4.166_666_666_666_660_19e-2;
        const C2: f64 = -1.388_888_888_887_410_96e-3;
        const C3: f64 = 2.480_158_728_947_672_94e-5;
        const C4: f64 = -2.755_731_435_139_066_33e-7;
        const C5: f64 = 2.087_572_321_298_174_83e-9;
        const C6: f64 = -1.135_964_755_778_819_48e-11;
        let w = z * z;
        let rr = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let one_m = 1.0 - hz;
        one_m + (((1.0 - one_m) - hz) + z * rr)
    };
    // +0 for an exact zero (the sine of r = 0), whatever the quadrant's sign
    let plus = |v: f64| if v == 0.0 { 0.0 } else { v };
    // q mod 4 (q is an integer below 2⁵⁰ in size, so exact as an i64)
    Some(match (q as i64).rem_euclid(4) {
        0 => (plus(sin), cos),
        1 => (cos, plus(-sin)),
        2 => (plus(-sin), -cos),
        _ => (-cos, plus(sin)),
    })
}

/// The right-handed rotation by `angle_deg` about world axis `axis` (0 x, 1 y, 2 z): the
/// matrix `Rotation3::from_axis_angle` gives for that unit axis and the angle in radians,
/// written out with the sine and cosine of [`sin_cos_deg`]. The general formula's terms in
/// the other two axes' components are zeros (+0), its diagonal entry along the axis is 1, and
/// its −sin entry is +0 − sin (+0 where the sine is 0: the identity at 0°, and at 180° now
/// that its sine is exact), so only the sine and cosine are left to compute (the formula was a
/// third of a pose's cost beside them). At an angle [`sin_cos_deg`] leaves alone, the formula
/// itself.
#[inline]
fn axis_rotation(axis: usize, angle_deg: f64) -> Rotation3<f64> {
    let Some((s, c)) = sin_cos_deg(angle_deg) else {
        let unit = match axis {
            0 => Vector3::x_axis(),
            1 => Vector3::y_axis(),
            _ => Vector3::z_axis(),
        };
        return Rotation3::from_axis_angle(&unit, angle_deg.to_radians());
    };
    let ms = 0.0 - s;
    let m = match axis {
        0 => nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, c, ms, 0.0, s, c),
        1 => nalgebra::Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, ms, 0.0, c),
        _ => nalgebra::Matrix3::new(c, ms, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    };
    Rotation3::from_matrix_unchecked(m)
}

/// The table-tilting kinematics of one printer.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// Axis of the A rotation.
    pub a_axis: AAxis,
    /// Where the A axis meets the C axis at A = C = 0, machine mm.
    pub pivot: Vector3<f64>,
    /// From the pivot to the table surface along the C axis, mm.
    pub table_offset: f64,
    /// Direction of positive A (±1).
    pub a_sign: f64,
    /// Direction of positive C (±1).
    pub c_sign: f64,
}

impl Kinematics {
    /// From a validated profile section.
    pub fn from_config(k: &KinematicsConfig) -> Kinematics {
        Kinematics {
            a_axis: k.a_axis,
            pivot: Vector3::from(k.pivot),
            table_offset: k.table_offset,
            a_sign: f64::from(k.a_sign.signum()),
            c_sign: f64::from(k.c_sign.signum()),
        }
    }

    /// The rotation part of the chain, `R_a(a_sign·A) · R_z(c_sign·C)`.
    pub fn rotation(&self, a_deg: f64, c_deg: f64) -> Rotation3<f64> {
        self.rotation_a(a_deg) * self.rotation_c(c_deg)
    }

    /// `R_a(a_sign·A)`.
    pub fn rotation_a(&self, a_deg: f64) -> Rotation3<f64> {
        let axis = match self.a_axis {
            AAxis::X => 0,
            AAxis::Y => 1,
        };
        axis_rotation(axis, self.a_sign * a_deg)
    }

    /// `R_z(c_sign·C)`.
    pub fn rotation_c(&self, c_deg: f64) -> Rotation3<f64> {
        axis_rotation(2, self.c_sign * c_deg)
    }

    /// Part point → machine point (eq. 15–16, physical order).
    pub fn forward(&self, p: &Point3<f64>, a_deg: f64, c_deg: f64) -> Point3<f64> {
        self.forward_by(&self.rotation_a(a_deg), &self.rotation_c(c_deg), p)
    }

    /// Part point → machine point by the A and C rotations `ra`, `rc`: the one expression of
    /// [`Kinematics::forward`] and [`Kinematics::forward_at`].
    fn forward_by(&self, ra: &Rotation3<f64>, rc: &Rotation3<f64>, p: &Point3<f64>) -> Point3<f64> {
        let on_table = rc * p.coords + Vector3::new(0.0, 0.0, self.table_offset);
        Point3::from(self.pivot + ra * on_table)
    }

    /// Machine point → part point (the inverse of [`Kinematics::forward`]).
    pub fn inverse(&self, m: &Point3<f64>, a_deg: f64, c_deg: f64) -> Point3<f64> {
        let (ra, rc) = (self.rotation_a(a_deg), self.rotation_c(c_deg));
        self.inverse_by(&ra.inverse(), &rc.inverse(), m)
    }

    /// Machine point → part point by the inverse A and C rotations `ra_inv`, `rc_inv`: the one
    /// expression of [`Kinematics::inverse`] and [`Kinematics::inverse_at`].
    fn inverse_by(
        &self,
        ra_inv: &Rotation3<f64>,
        rc_inv: &Rotation3<f64>,
        m: &Point3<f64>,
    ) -> Point3<f64> {
        let on_table = ra_inv * (m.coords - self.pivot);
        Point3::from(rc_inv * (on_table - Vector3::new(0.0, 0.0, self.table_offset)))
    }

    /// The rotations of one rotary position, for many [`Kinematics::inverse_at`] calls at it
    /// (the sines and cosines computed once).
    pub fn pose(&self, a_deg: f64, c_deg: f64) -> Pose {
        let (ra, rc) = (self.rotation_a(a_deg), self.rotation_c(c_deg));
        Pose {
            a_deg,
            c_deg,
            rotation: ra * rc,
            a: ra,
            c: rc,
            a_inv: ra.inverse(),
            c_inv: rc.inverse(),
        }
    }

    /// The one [`Pose`] of a path all of whose points are at bitwise the same A and C (a
    /// straight pipe's), for [`Kinematics::forward_at`] and `inverse_at` at every point; `None`
    /// for an empty path or one whose angles change (a bent one's: there a pose per point costs
    /// more than the plain `forward` or `inverse` it would stand for).
    pub fn pose_of_path(&self, pts: &[orient::Oriented]) -> Option<Pose> {
        let f = pts.first()?;
        let same = |o: &orient::Oriented| {
            o.a_deg.to_bits() == f.a_deg.to_bits() && o.c_deg.to_bits() == f.c_deg.to_bits()
        };
        pts.iter().all(same).then(|| self.pose(f.a_deg, f.c_deg))
    }

    /// [`Kinematics::forward`] at `pose`'s A and C: the same arithmetic, the same bits (the
    /// points of a support layer, or of one axial point's neighbours, share one pose).
    pub fn forward_at(&self, pose: &Pose, p: &Point3<f64>) -> Point3<f64> {
        self.forward_by(&pose.a, &pose.c, p)
    }

    /// [`Kinematics::inverse`] at `pose`'s A and C: the same arithmetic, the same bits.
    pub fn inverse_at(&self, pose: &Pose, m: &Point3<f64>) -> Point3<f64> {
        self.inverse_by(&pose.a_inv, &pose.c_inv, m)
    }

    /// Part direction → machine direction.
    pub fn forward_dir(&self, v: &Vector3<f64>, a_deg: f64, c_deg: f64) -> Vector3<f64> {
        self.rotation(a_deg, c_deg) * v
    }

    /// Machine direction → part direction.
    pub fn inverse_dir(&self, v: &Vector3<f64>, a_deg: f64, c_deg: f64) -> Vector3<f64> {
        Self::inverse_dir_by(&self.rotation(a_deg, c_deg), v)
    }

    /// Machine direction → part direction by `r`, the rotation [`Kinematics::rotation`] gives
    /// at some A and C: the one expression of [`Kinematics::inverse_dir`], for callers that keep
    /// the rotation of one A and C for many directions (the same bits).
    pub fn inverse_dir_by(r: &Rotation3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
        r.inverse() * v
    }

    /// The C angle (degrees, in (−180, 180]) that, at A = `a_deg`, turns the part direction `n`
    /// onto machine +Z, the nozzle axis; `None` when no C can (A does not make it horizontal, or
    /// `n`'s component along the part axis does not match).
    ///
    /// With A = ±90° this needs `n` perpendicular to the part's Z axis, which holds for the
    /// surface normal at the bottom end face, where every axial path starts.
    pub fn c_for_normal(&self, n: &Vector3<f64>, a_deg: f64) -> Option<f64> {
        // R_z(γ)·n must equal d = R_a(−α)·ez.
        let d = self.rotation_a(a_deg).inverse() * Vector3::z();
        let nn = n.try_normalize(1e-12)?;
        if (nn.z - d.z).abs() > 1e-6 {
            return None;
        }
        let nh = (nn.x * nn.x + nn.y * nn.y).sqrt();
        let dh = (d.x * d.x + d.y * d.y).sqrt();
        if nh < 1e-9 || dh < 1e-9 {
            return None;
        }
        let gamma = d.y.atan2(d.x) - nn.y.atan2(nn.x);
        Some(wrap_deg(gamma.to_degrees() * self.c_sign))
    }
}

/// Wraps an angle to (−180, 180] degrees.
pub fn wrap_deg(a: f64) -> f64 {
    let mut r = a % 360.0;
    if r <= -180.0 {
        r += 360.0;
    } else if r > 180.0 {
        r -= 360.0;
    }
    r
}

/// The angle equal to `a_deg` modulo 360° that is nearest to `reference_deg`.
pub fn nearest_turn(a_deg: f64, reference_deg: f64) -> f64 {
    reference_deg + wrap_deg(a_deg - reference_deg)
}

/// Axis positions of the machine: nozzle tip X Y Z (mm) and rotary A C (degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Axes {
    /// Machine X, mm.
    pub x: f64,
    /// Machine Y, mm.
    pub y: f64,
    /// Machine Z, mm.
    pub z: f64,
    /// A, degrees.
    pub a: f64,
    /// C, degrees.
    pub c: f64,
}

impl Axes {
    /// The tip position.
    pub fn xyz(&self) -> Point3<f64> {
        Point3::new(self.x, self.y, self.z)
    }
}

/// What a move is for (for comments, previews and checks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveKind {
    /// Non-extruding linear move.
    Travel,
    /// Extruding move of the support phase.
    Support,
    /// Extruding move of the axial phase.
    Axial,
    /// Pure rotary move (A and/or C only).
    Rotate,
    /// Filament retraction (E only, negative).
    Retract,
    /// Filament un-retraction (E only, positive).
    Unretract,
}

/// One move of the machine program.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    /// What it is for.
    pub kind: MoveKind,
    /// Target axis positions (absolute).
    pub to: Axes,
    /// Filament length fed during the move, mm (negative for retraction).
    pub e: f64,
    /// Feed: mm/min of the X/Y/Z motion when X, Y or Z move; degrees/min when only A/C move;
    /// filament mm/min for E-only moves (Marlin's rule).
    pub feed: f64,
}

/// The phases of an axial print, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// The support tube, table flat.
    Support,
    /// Lifting over everything the tilt sweeps and tilting the table.
    Tilt,
    /// The axial layers.
    Axial,
    /// Back to A = 0 and the nearest whole turn of C.
    End,
}

/// A tilted support layer: its skeleton point and the fixed A and C that put its normal on the
/// nozzle axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltedLayer {
    /// Arc length of its skeleton point, mm.
    pub s_mm: f64,
    /// A while it is printed, degrees.
    pub a_deg: f64,
    /// C while it is printed, degrees.
    pub c_deg: f64,
}

/// Where a layer or path starts: the program's structure, which the G-code writer renders as
/// comments (`gcode`'s dialect owns the words) and `check` and `preview` read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mark {
    /// A phase begins.
    Phase(Phase),
    /// A support layer begins: its index from the table up and its part-frame height (of a
    /// tilted layer: of its skeleton point).
    SupportLayer {
        /// Index, 0 on the table.
        index: usize,
        /// Height of its top in the part frame, mm.
        z_mm: f64,
        /// For a layer in a plane across the skeleton (not horizontal): where and how it is
        /// turned; `None` for a planar layer at A = C = 0.
        tilted: Option<TiltedLayer>,
    },
    /// An axial layer begins.
    AxialLayer {
        /// The paper's layer index k (1 innermost).
        k: usize,
        /// Depth of its surface below the outer surface, mm.
        depth_mm: f64,
        /// Paths in the layer.
        paths: usize,
        /// Arc-length spacing of its paths, mm.
        spacing_mm: f64,
    },
    /// An axial path begins.
    Path {
        /// Its layer's k.
        k: usize,
        /// Its index j around the section.
        j: usize,
        /// C at its first point, degrees.
        c_deg: f64,
        /// A at its first point, degrees.
        a_deg: f64,
        /// Printed from the top end face down (else from the bottom up).
        from_top: bool,
    },
    /// One specimen's part of a planar layer begins ([`crate::specimen`]).
    Specimen {
        /// 1-based label, as in the header.
        label: usize,
        /// Layer index, 0 on the table.
        layer: usize,
        /// The layer's fill runs along the long axis (else across it).
        axial: bool,
    },
    /// The beads that follow are of this kind.
    Bead(BeadRole),
    /// The path just begun was re-oriented around a collision: `points` of its points lean
    /// off the least lean the A range forces, by up to `beyond_deg`.
    Avoided {
        /// Points re-oriented.
        points: usize,
        /// Largest lean beyond the least lean, degrees.
        beyond_deg: f64,
    },
}

/// What the beads that follow are, in a planar program of flat specimens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeadRole {
    /// The perimeter round the outline.
    Perimeter,
    /// Fill across the long axis (as the support tube's layers run round a pipe).
    Radial,
    /// Fill along the long axis (as the axial paths run along a pipe).
    Axial,
}

/// One item of the machine program.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// Free text for the reader (the writer prints it as a comment line).
    Comment(String),
    /// The program's structure: a phase, layer or path begins.
    Mark(Mark),
    /// A move.
    Move(Move),
    /// The first move after homing: Z alone (X and Y are wherever homing left them), so the
    /// nozzle clears the table before any horizontal travel.
    LiftZ {
        /// Machine Z, mm.
        z: f64,
        /// Feed, mm/min.
        feed: f64,
    },
}

/// The whole print in machine coordinates: what the G-code says, before formatting.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MachineProgram {
    /// Items in order.
    pub items: Vec<Item>,
}

impl MachineProgram {
    /// The moves only.
    pub fn moves(&self) -> impl Iterator<Item = &Move> {
        self.items.iter().filter_map(|i| match i {
            Item::Move(m) => Some(m),
            Item::Comment(_) | Item::Mark(_) | Item::LiftZ { .. } => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// A test machine: pivot (100, 90, 50), table 3 mm above it (used by `orient`'s tests too).
    pub(crate) fn kin(axis: AAxis, a_sign: f64, c_sign: f64) -> Kinematics {
        Kinematics {
            a_axis: axis,
            pivot: Vector3::new(100.0, 90.0, 50.0),
            table_offset: 3.0,
            a_sign,
            c_sign,
        }
    }

    /// `sin_cos_deg` is the library's `sin_cos` of `to_radians()` within the rounding of the
    /// library's own argument (an ulp of x·π/180) and a few ulps more; exact at multiples of
    /// 90° (zeros +0); odd and even to the bit; on the unit circle within 4e-16.
    #[test]
    fn sin_cos_deg_is_the_library_within_its_rounding() {
        let mut next = crate::unit_rng(11);
        let mut angles: Vec<f64> = (0..20000).map(|_| 1440.0 * (next() - 0.5)).collect();
        // next to the multiples of 45° and 90°, where the reduction's quadrant turns
        for k in -16..=16 {
            for d in [0.0, 1e-12, -1e-12, 1e-7, -1e-7, 0.3, -0.3] {
                angles.push(45.0 * k as f64 + d);
            }
        }
        angles.extend([1e-300, -1e-300, 5e-324, 1e14, -3.3e13, 0.0]);
        for &x in &angles {
            let Some((s, c)) = sin_cos_deg(x) else {
                panic!("{x} left to the library");
            };
            let (ls, lc) = x.to_radians().sin_cos();
            let tol = 3e-16 + 2.3e-16 * x.to_radians().abs();
            assert!(
                (s - ls).abs() <= tol && (c - lc).abs() <= tol,
                "{x}: {s} {c} vs {ls} {lc}"
            );
            assert!((s * s + c * c - 1.0).abs() <= 4e-16, "{x}");
            let (ns, nc) = sin_cos_deg(-x).unwrap_or_default();
            if s != 0.0 {
                assert_eq!(
                    (ns.to_bits(), nc.to_bits()),
                    ((-s).to_bits(), c.to_bits()),
                    "{x}"
                );
            }
        }
        for k in -12i32..=12 {
            let want: (f64, f64) =
                [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)][k.rem_euclid(4) as usize];
            let (s, c) = sin_cos_deg(90.0 * f64::from(k)).unwrap_or_default();
            assert_eq!(
                (s.to_bits(), c.to_bits()),
                (want.0.to_bits(), want.1.to_bits()),
                "{k}·90°"
            );
        }
        for x in [1e15, -2e15, f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            assert!(sin_cos_deg(x).is_none(), "{x}");
        }
    }

    /// `axis_rotation` is `Rotation3::from_axis_angle` about each world axis: its sines and
    /// cosines within the rounding of `sin_cos_deg`, its other entries the formula's to the
    /// bit (+0 and 1), and ±0 and non-finite angles the formula itself.
    #[test]
    fn axis_rotations_are_the_general_formula() {
        let units = [Vector3::x_axis(), Vector3::y_axis(), Vector3::z_axis()];
        let mut angles = vec![
            0.0,
            -0.0,
            1e-300,
            90.0,
            -90.0,
            180.0,
            1e20,
            f64::INFINITY,
            f64::NAN,
        ];
        let mut next = crate::unit_rng(7);
        angles.extend((0..3000).map(|_| 800.0 * (next() - 0.5)));
        for angle in angles {
            for (k, unit) in units.iter().enumerate() {
                let want = Rotation3::from_axis_angle(unit, angle.to_radians());
                let got = axis_rotation(k, angle);
                let exact = angle == 0.0 || sin_cos_deg(angle).is_none();
                for (g, w) in got.matrix().iter().zip(want.matrix().iter()) {
                    if exact || *w == 0.0 || *w == 1.0 {
                        assert_eq!(g.to_bits(), w.to_bits(), "axis {k}, angle {angle:e}");
                    } else {
                        let tol = 3e-16 + 2.3e-16 * angle.to_radians().abs();
                        assert!(
                            (g - w).abs() <= tol,
                            "axis {k}, angle {angle:e}: {g} vs {w}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn identity_at_zero() {
        let k = kin(AAxis::X, 1.0, 1.0);
        let m = k.forward(&Point3::new(1.0, 2.0, 3.0), 0.0, 0.0);
        assert_relative_eq!(m, Point3::new(101.0, 92.0, 56.0), epsilon = 1e-12);
    }

    #[test]
    fn tilt_lays_the_part_axis_horizontal() {
        let k = kin(AAxis::X, 1.0, 1.0);
        // R_x(90°) maps +Z to −Y
        let d = k.forward_dir(&Vector3::z(), 90.0, 0.0);
        assert_relative_eq!(d, -Vector3::y(), epsilon = 1e-12);
        let k = kin(AAxis::Y, 1.0, 1.0);
        let d = k.forward_dir(&Vector3::z(), 90.0, 0.0);
        assert_relative_eq!(d, Vector3::x(), epsilon = 1e-12);
    }

    proptest! {
        #![proptest_config(crate::proptest_config(256))]
        #[test]
        fn forward_inverse_round_trip(
            x in -50.0..50.0f64, y in -50.0..50.0f64, z in 0.0..100.0f64,
            a in -90.0..90.0f64, c in -720.0..720.0f64, ax in 0..2usize, sa in 0..2usize, sc in 0..2usize,
        ) {
            let axis = if ax == 0 { AAxis::X } else { AAxis::Y };
            let k = kin(axis, if sa == 0 { 1.0 } else { -1.0 }, if sc == 0 { 1.0 } else { -1.0 });
            let p = Point3::new(x, y, z);
            let m = k.forward(&p, a, c);
            let back = k.inverse(&m, a, c);
            prop_assert!((back - p).norm() < 1e-9);
            // at a pose: the same bits both ways
            let pose = k.pose(a, c);
            prop_assert_eq!(k.forward_at(&pose, &p), m);
            prop_assert_eq!(k.inverse_at(&pose, &m), back);
            let r = k.rotation(a, c);
            let should_be_identity = r.matrix() * r.matrix().transpose();
            prop_assert!((should_be_identity - nalgebra::Matrix3::identity()).norm() < 1e-12);
            prop_assert!((r.matrix().determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn c_for_normal_turns_horizontal_normals_up(
            phi in -3.2..3.2f64, tilt_pos in proptest::bool::ANY, ax in 0..2usize, sa in 0..2usize, sc in 0..2usize,
        ) {
            let axis = if ax == 0 { AAxis::X } else { AAxis::Y };
            let k = kin(axis, if sa == 0 { 1.0 } else { -1.0 }, if sc == 0 { 1.0 } else { -1.0 });
            let a = if tilt_pos { 90.0 } else { -90.0 };
            let n = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let c = k.c_for_normal(&n, a).unwrap();
            prop_assert!(c > -180.0 - 1e-9 && c <= 180.0 + 1e-9);
            let up = k.forward_dir(&n, a, c);
            prop_assert!((up - Vector3::z()).norm() < 1e-9);
        }
    }

    #[test]
    fn no_c_for_a_normal_along_the_axis() {
        let k = kin(AAxis::X, 1.0, 1.0);
        assert!(k.c_for_normal(&Vector3::z(), 90.0).is_none());
        assert!(k.c_for_normal(&Vector3::new(1.0, 0.0, 0.0), 0.0).is_none());
    }

    #[test]
    fn wrapping() {
        assert_relative_eq!(wrap_deg(190.0), -170.0);
        assert_relative_eq!(wrap_deg(-180.0), 180.0);
        assert_relative_eq!(wrap_deg(540.0), 180.0);
        assert_relative_eq!(nearest_turn(10.0, 350.0), 370.0);
        assert_relative_eq!(nearest_turn(-170.0, 175.0), 190.0);
    }
}
