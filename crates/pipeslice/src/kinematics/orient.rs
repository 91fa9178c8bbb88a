//! Nozzle orientation per path point: the nozzle axis follows the outward surface normal along
//! every axial path wherever the A range reaches it, and the nearest reachable direction
//! elsewhere (simultaneous A/C; the paper's method fixes A and C per path, eq. 16, which only
//! suits bends of about 12°).
//!
//! On a table-tilting machine a part-frame direction `d` can be brought onto machine +Z (the
//! nozzle axis) exactly when the angle between `d` and the C axis (the part's +Z) is at most
//! `A_max`: `R_a(α)·R_z(γ)·d = ez` needs cos α = d_z, and γ turns d's horizontal part onto the
//! horizontal part of `R_a(−α)·ez`. Beyond `A_max` (the inner side of a bend, with A ±90°) the
//! nozzle must lean; the least lean is angle(n, +Z) − A_max, in the plane of n and +Z.
//!
//! **The tilted flat.** A nozzle leaning by τ off the normal drops the edge of its flat by
//! (flat/2)·sin τ. pipeslice does both:
//! - *tip offset*: the tip is raised along the normal by (flat/2)·sin τ, so the lowest edge of the
//!   flat rests on the layer surface instead of digging into the bead below and beside it;
//! - *lean budget*: a lean is allowed up to [`crate::profile::Head::lean_budget_deg`], the angle at
//!   which that drop reaches one layer height (30° for a 0.8 mm flat and 0.2 mm layers), or where
//!   the cone's side would come within 5° of the layer surface, whichever is smaller. A pipe that
//!   needs more is refused, saying where and which A range would print it.
//!
//! **The C singularity.** Where the nozzle axis comes within [`SINGULAR_DEG`] of the C axis
//! (A near 0) C is undefined: C is interpolated across such points along the path instead of
//! spinning, and the lean is measured from the direction actually reached.

use super::{nearest_turn, Kinematics};
use crate::profile::AAxis;
use crate::slicing::PathPoint;
use nalgebra::{Point3, Vector3};

/// Within this angle of the C axis, C is undefined and interpolated, degrees.
pub const SINGULAR_DEG: f64 = 3.0;

/// The side of the A range the axial phase uses (the sign of `process.tilt`) and how far A goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltSide {
    /// +1 or −1: the sign of A during the axial phase.
    pub sign: f64,
    /// Largest |A| on that side, degrees (from `limits.a`).
    pub a_max_deg: f64,
}

impl TiltSide {
    /// From the tilt and `limits.a`.
    pub fn new(tilt_deg: f64, limits_a: [f64; 2]) -> TiltSide {
        if tilt_deg >= 0.0 {
            TiltSide {
                sign: 1.0,
                a_max_deg: limits_a[1].max(0.0),
            }
        } else {
            TiltSide {
                sign: -1.0,
                a_max_deg: (-limits_a[0]).max(0.0),
            }
        }
    }
}

/// The orientation of the head at one point of an axial path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oriented {
    /// Nozzle tip, part frame, raised along the normal by the flat's drop.
    pub tip: Point3<f64>,
    /// The layer point the tip was planned from (on the layer surface), part frame.
    pub surface: Point3<f64>,
    /// Outward surface normal there, part frame.
    pub normal: Vector3<f64>,
    /// A, degrees.
    pub a_deg: f64,
    /// C, degrees (unwrapped along the path).
    pub c_deg: f64,
    /// Angle between the nozzle axis and the surface normal, degrees.
    pub lean_deg: f64,
    /// The least lean the A range forces here, degrees.
    pub forced_lean_deg: f64,
    /// Angle of the surface normal from the C axis, degrees.
    pub normal_from_c_axis_deg: f64,
}

/// A and (where defined) C that put the part direction `d` (unit) on machine +Z with A of sign
/// `side_sign`; C is `None` within [`SINGULAR_DEG`] of the C axis.
pub fn axes_for_direction(
    kin: &Kinematics,
    d: &Vector3<f64>,
    side_sign: f64,
) -> (f64, Option<f64>) {
    let theta = d.z.clamp(-1.0, 1.0).acos();
    let a_deg = side_sign * theta.to_degrees();
    let alpha = (kin.a_sign * a_deg).to_radians();
    let h = d.x.hypot(d.y);
    if theta.to_degrees() < SINGULAR_DEG || h < 1e-9 {
        return (a_deg, None);
    }
    // horizontal part of R_a(−α)·ez
    let (ex, ey) = match kin.a_axis {
        AAxis::X => (0.0, alpha.sin()),
        AAxis::Y => (-alpha.sin(), 0.0),
    };
    let gamma = ey.atan2(ex) - d.y.atan2(d.x);
    (
        a_deg,
        Some(super::wrap_deg(gamma.to_degrees() * kin.c_sign)),
    )
}

/// The reachable nozzle direction nearest to `n` (unit): `n` itself when it is within
/// `a_max_deg` of +Z, else `n` turned toward +Z in the plane of `n` and +Z until it is.
/// `fallback_h` is the horizontal direction used when `n` is (anti)parallel to +Z.
pub fn nearest_reachable(
    n: &Vector3<f64>,
    a_max_deg: f64,
    fallback_h: &Vector3<f64>,
) -> Vector3<f64> {
    let theta = n.z.clamp(-1.0, 1.0).acos();
    let a_max = a_max_deg.to_radians();
    if theta <= a_max {
        return *n;
    }
    let h = Vector3::new(n.x, n.y, 0.0)
        .try_normalize(1e-9)
        .unwrap_or(*fallback_h);
    Vector3::z() * a_max.cos() + h * a_max.sin()
}

/// Orients every point of one path: the nozzle along the nearest reachable direction to the
/// normal, C interpolated across the singularity and unwrapped along the path starting at the
/// turn nearest `c_ref_deg`, the tip raised by the flat's drop `flat_radius·sin(lean)`.
pub fn orient_path(
    kin: &Kinematics,
    points: &[PathPoint],
    side: TiltSide,
    flat_radius: f64,
    c_ref_deg: f64,
) -> Vec<Oriented> {
    orient_directions(
        kin,
        points,
        &nearest_directions(points, side),
        side,
        flat_radius,
        c_ref_deg,
    )
}

/// The reachable direction nearest the normal at every point of a path (the least lean).
pub fn nearest_directions(points: &[PathPoint], side: TiltSide) -> Vec<Vector3<f64>> {
    let mut last_h = Vector3::x();
    points
        .iter()
        .map(|p| {
            let n = p.normal.into_inner();
            if let Some(h) = Vector3::new(n.x, n.y, 0.0).try_normalize(1e-6) {
                last_h = h;
            }
            nearest_reachable(&n, side.a_max_deg, &last_h)
        })
        .collect()
}

/// Orients every point of one path with the nozzle along the given part-frame directions
/// `dirs` (one per point, unit, reachable): A and C from [`axes_for_direction`], C unwrapped
/// along the path from the turn nearest `c_ref_deg` and interpolated across the C singularity,
/// the tip raised along the normal by the flat's drop `flat_radius·sin(lean)`.
pub fn orient_directions(
    kin: &Kinematics,
    points: &[PathPoint],
    dirs: &[Vector3<f64>],
    side: TiltSide,
    flat_radius: f64,
    c_ref_deg: f64,
) -> Vec<Oriented> {
    let n_pts = points.len();
    let mut a = Vec::with_capacity(n_pts);
    let mut c: Vec<Option<f64>> = Vec::with_capacity(n_pts);
    let mut forced = Vec::with_capacity(n_pts);
    let mut from_axis = Vec::with_capacity(n_pts);
    for (p, d) in points.iter().zip(dirs) {
        let n = p.normal.into_inner();
        let theta = n.z.clamp(-1.0, 1.0).acos().to_degrees();
        from_axis.push(theta);
        forced.push((theta - side.a_max_deg).max(0.0));
        let (ai, ci) = axes_for_direction(kin, d, side.sign);
        a.push(ai);
        c.push(ci);
    }
    // unwrap the defined C values along the path, from the turn nearest the reference
    let mut prev = c_ref_deg;
    for v in c.iter_mut().flatten() {
        *v = nearest_turn(*v, prev);
        prev = *v;
    }
    // interpolate across undefined stretches (linear in index), hold at the ends
    let defined: Vec<usize> = (0..n_pts).filter(|&i| c[i].is_some()).collect();
    let cs: Vec<f64> = if defined.is_empty() {
        vec![c_ref_deg; n_pts]
    } else {
        (0..n_pts)
            .map(|i| {
                if let Some(v) = c[i] {
                    return v;
                }
                let after = defined.partition_point(|&k| k < i);
                match (after.checked_sub(1).map(|k| defined[k]), defined.get(after)) {
                    (Some(lo), Some(&hi)) => {
                        let (clo, chi) = (c[lo].unwrap_or(0.0), c[hi].unwrap_or(0.0));
                        clo + (chi - clo) * (i - lo) as f64 / (hi - lo) as f64
                    }
                    (Some(lo), None) => c[lo].unwrap_or(c_ref_deg),
                    (None, Some(&hi)) => c[hi].unwrap_or(c_ref_deg),
                    (None, None) => c_ref_deg,
                }
            })
            .collect()
    };
    let mut last = super::LastRotation::default();
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let n = p.normal.into_inner();
            let axis = Kinematics::inverse_dir_by(last.at(kin, a[i], cs[i]), &Vector3::z());
            let lean = axis.dot(&n).clamp(-1.0, 1.0).acos();
            Oriented {
                tip: p.tip + n * (flat_radius * lean.sin()),
                surface: p.tip,
                normal: n,
                a_deg: a[i],
                c_deg: cs[i],
                lean_deg: lean.to_degrees(),
                forced_lean_deg: forced[i],
                normal_from_c_axis_deg: from_axis[i],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::tests::kin;
    use nalgebra::Unit;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(crate::proptest_config(256))]
        /// Any direction within A_max of +Z is put exactly on machine +Z; any other is reached
        /// with the least lean, angle(n, +Z) − A_max.
        #[test]
        fn reachable_directions_go_up_the_nozzle(
            th in 0.0..std::f64::consts::PI, ph in -3.2..3.2f64, ax in 0..2usize, sa in 0..2usize, sc in 0..2usize,
            pos in proptest::bool::ANY, a_max in 60.0..150.0f64,
        ) {
            let axis = if ax == 0 { AAxis::X } else { AAxis::Y };
            let k = kin(axis, if sa == 0 { 1.0 } else { -1.0 }, if sc == 0 { 1.0 } else { -1.0 });
            let sign = if pos { 1.0 } else { -1.0 };
            let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let d = nearest_reachable(&n, a_max, &Vector3::x());
            let lean = d.dot(&n).clamp(-1.0, 1.0).acos().to_degrees();
            let forced = (th.to_degrees() - a_max).max(0.0);
            prop_assert!((lean - forced).abs() < 1e-4, "lean {lean} forced {forced}");
            let (a, c) = axes_for_direction(&k, &d, sign);
            prop_assert!(a * sign >= -1e-9 && a.abs() <= a_max + 1e-9);
            if let Some(c) = c {
                let up = k.forward_dir(&d, a, c);
                prop_assert!((up - Vector3::z()).norm() < 1e-9, "{up:?}");
            } else {
                prop_assert!(d.z.acos().to_degrees() < SINGULAR_DEG + 1e-9);
            }
        }
    }

    #[test]
    fn c_is_interpolated_across_the_c_axis() {
        // normals sweeping over the C axis in the XZ plane: from +X over +Z to −X
        let k = kin(AAxis::X, 1.0, 1.0);
        let pts: Vec<PathPoint> = (0..=20)
            .map(|i| {
                let t = std::f64::consts::PI * i as f64 / 20.0;
                PathPoint {
                    tip: Point3::new(0.0, 0.0, i as f64),
                    normal: Unit::new_normalize(Vector3::new(t.cos(), 0.0, t.sin())),
                }
            })
            .collect();
        let o = orient_path(&k, &pts, TiltSide::new(90.0, [-90.0, 90.0]), 0.4, 0.0);
        // C never jumps by more than the turn it must make (180° over the middle points)
        for w in o.windows(2) {
            assert!((w[1].c_deg - w[0].c_deg).abs() <= 90.0 + 1e-9, "{w:?}");
        }
        assert!((o[20].c_deg - o[0].c_deg).abs() > 179.0);
        // away from the singular point the nozzle is on the normal, with no tip offset
        assert!(o[0].lean_deg < 1e-6 && o[5].lean_deg < 1e-6);
        assert!((o[0].tip - o[0].surface).norm() < 1e-9);
        // at the top the normal is +Z: A = 0
        assert!(o[10].a_deg.abs() < 1e-6);
    }

    #[test]
    fn the_inner_side_of_a_bend_leans_by_the_excess_and_lifts_the_tip() {
        let k = kin(AAxis::X, 1.0, 1.0);
        // a normal 120° from +Z with A up to 90°: lean 30°, tip raised by 0.4·sin 30° = 0.2
        let t = 120f64.to_radians();
        let n = Vector3::new(t.sin(), 0.0, t.cos());
        let pts = vec![PathPoint {
            tip: Point3::origin(),
            normal: Unit::new_normalize(n),
        }];
        let o = orient_path(&k, &pts, TiltSide::new(90.0, [-90.0, 90.0]), 0.4, 0.0);
        assert!((o[0].lean_deg - 30.0).abs() < 1e-9);
        assert!((o[0].forced_lean_deg - 30.0).abs() < 1e-9);
        assert!((o[0].a_deg - 90.0).abs() < 1e-9);
        assert!(((o[0].tip - o[0].surface).norm() - 0.2).abs() < 1e-12);
    }
}
