//! The machine program: the part-frame toolpath sequenced into machine moves.
//!
//! 1. Support phase: planar perimeters at A = 0, C = 0, first layer on the table; then the tilted
//!    layers (beyond `process.support_overhang`), each at the fixed A and C that put its plane's
//!    normal on the nozzle axis (`support_axes`), entered by retract, lift clear of the last
//!    [`SUPPORT_CLEAR_LAYERS`] layers and the table, turn, travel, descend; E of every move from
//!    the local thickness of the layer.
//! 2. Lift above everything the tilt can sweep, turn A to the profile's `process.tilt` (±90°).
//! 3. Axial phase: every path point is oriented ([`super::orient`]: the nozzle on the surface
//!    normal where the A range reaches, the least lean elsewhere; a pipe needing more lean than
//!    the head allows is refused with the region); along the print order, orientations whose
//!    head meets the table, the support or what is printed already are re-planned around it
//!    ([`super::head::avoid_path`]), or the pipe is refused naming the region, the head part and
//!    the nozzle length that would clear it. For each layer (inside-out), for each path
//!    (serpentine in C from layer to layer; paths alternating bottom → top and top → bottom):
//!    retract, lift to the clearance height, turn A and C to the path's first point, travel over
//!    it, come down, un-retract, extrude along the pipe with A and C following the normal, each
//!    stretch split until the firmware's linear X Y Z A C interpolation keeps the tip within
//!    0.01 mm of the chord, F set for `speed.axial` over the part.
//! 4. Lift, turn C to the nearest whole turn and A back to 0.
//!
//! Every extruding move feeds E = length × bead cross-section ÷ filament cross-section, with the
//! bead a rectangle of width w and height h with semicircular sides: (w − h)·h + π h²/4.

pub(crate) use super::head::Clearance;
use super::head::{
    avoid_path, table_points, Blocked, HeadPart, HeadShape, ObstacleKind, Obstacles, PoseTest,
    AZIMUTHS, TILTS,
};
use super::orient::{nearest_directions, orient_directions, orient_path, Oriented, TiltSide};
use super::{
    nearest_turn, Axes, Item, Kinematics, MachineProgram, Mark, Move, MoveKind, Phase, TiltedLayer,
};
use crate::mesh::Mesh;
use crate::profile::Profile;
use crate::slicing::Toolpath;
use thiserror::Error;

/// Why a toolpath cannot be turned into machine moves.
#[derive(Debug, Error)]
pub enum ProgramError {
    /// A move would leave the machine's limits.
    #[error(
        "the print does not fit the machine: {what} needs {axis} = {value:.3}, beyond the limit \
         limits.{axis_lower} = [{min:.3}, {max:.3}] by {excess:.3}; move kinematics.pivot, \
         shorten the part or lower process.clearance"
    )]
    OutOfLimits {
        /// Which move.
        what: String,
        /// Axis name, upper case.
        axis: &'static str,
        /// Axis name, lower case.
        axis_lower: &'static str,
        /// The value needed.
        value: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
        /// By how much.
        excess: f64,
    },
    /// One path's C range does not fit `limits.c` in any whole turn.
    #[error(
        "path {j} of axial layer {k} turns C over {lo_deg:.1}°…{hi_deg:.1}° (a sweep of {:.1}°), \
         which fits limits.c = [{min_deg}, {max_deg}] in no whole turn (it overshoots them by \
         {:.1}° at best); widen limits.c (a full turn of paths needs 360°) or remove it for a slip \
         ring",
        hi_deg - lo_deg,
        c_shortfall(*lo_deg, *hi_deg, [*min_deg, *max_deg])
    )]
    CRange {
        /// Layer.
        k: usize,
        /// Path.
        j: usize,
        /// Lowest C of the path, degrees.
        lo_deg: f64,
        /// Highest C of the path, degrees.
        hi_deg: f64,
        /// limits.c lower.
        min_deg: f64,
        /// limits.c upper.
        max_deg: f64,
    },
    /// Part of the pipe needs the nozzle to lean further off the surface normal than the head
    /// allows, because the A range cannot turn the normal up the nozzle there.
    #[error(
        "part of the pipe cannot be reached: from {s_from_mm:.1} to {s_to_mm:.1} mm along the \
         skeleton, at section angles {t_from_deg:.0}°…{t_to_deg:.0}° (the {side}), the surface \
         normal points up to {normal_deg:.1}° from the C axis, but limits.a reaches {a_max_deg:.1}°, \
         so the nozzle would lean {lean_deg:.1}° off the normal; this head allows {budget_deg:.1}° \
         (where its {flat_mm:.2} mm flat's edge drops 3/4 of a layer height, or its cone's side \
         nears the surface). To print it, the A range must reach {needed_deg:.1}° (limits.a; e.g. \
         profiles/wide-trunnion.toml), or the bend must be gentler, or the pipe split where it \
         bends"
    )]
    Unreachable {
        /// Start of the region along the skeleton, mm.
        s_from_mm: f64,
        /// End of the region, mm.
        s_to_mm: f64,
        /// Section angles (polar angle of the bottom contour) of the region, degrees.
        t_from_deg: f64,
        /// See `t_from_deg`.
        t_to_deg: f64,
        /// Which side, in words.
        side: &'static str,
        /// Largest angle of the normal from the C axis there, degrees.
        normal_deg: f64,
        /// The A range, degrees.
        a_max_deg: f64,
        /// The lean it forces, degrees.
        lean_deg: f64,
        /// The lean the head allows, degrees.
        budget_deg: f64,
        /// The nozzle flat, mm.
        flat_mm: f64,
        /// The A range that would print it, degrees.
        needed_deg: f64,
    },
    /// Somewhere along the pipe every orientation of the nozzle within the head's lean budget
    /// makes the head meet the table, the support or what is printed already.
    #[error(
        "part of the pipe cannot be printed clear of the head: from {s_from_mm:.1} to \
         {s_to_mm:.1} mm along the skeleton, at section angles {t_from_deg:.0}°…{t_to_deg:.0}° of \
         axial layer {k}, the {} meets {} ({above_mm:.1} mm above the tip, \
         {off_axis_mm:.1} mm off the nozzle axis) in every orientation within the head's lean \
         budget of {budget_deg:.1}° ({samples} sampled around the normal at each point); {fix}",
        part.name(),
        what.name()
    )]
    Collides {
        /// Start of the region along the skeleton, mm.
        s_from_mm: f64,
        /// End of the region, mm.
        s_to_mm: f64,
        /// Section angles of the region, degrees.
        t_from_deg: f64,
        /// See `t_from_deg`.
        t_to_deg: f64,
        /// The axial layer (0 = outermost).
        k: usize,
        /// The head part.
        part: HeadPart,
        /// What it meets.
        what: ObstacleKind,
        /// Height of the hit above the tip at the least-lean orientation, mm.
        above_mm: f64,
        /// Its distance from the nozzle axis, mm.
        off_axis_mm: f64,
        /// The lean the head allows, degrees.
        budget_deg: f64,
        /// Orientations sampled per point.
        samples: usize,
        /// What would make it printable.
        fix: String,
    },
    /// A tilted support layer's normal is beyond the A range.
    #[error(transparent)]
    SupportUnreachable(#[from] SupportUnreachable),
}

/// Why a tilted support layer cannot be printed: its normal is beyond the A range.
#[derive(Debug, Error)]
#[error(
    "the support tube's tilted layer {index} ({s_mm:.1} mm along the skeleton) needs its normal, \
     {normal_deg:.1}° from the C axis, on the nozzle axis, but limits.a = [{a_min:.1}, {a_max:.1}] \
     reaches {reach_deg:.1}° at most; widen limits.a (e.g. profiles/wide-trunnion.toml), or print \
     the pipe from its other end (--base other) or in pieces"
)]
pub struct SupportUnreachable {
    /// Support layer index.
    pub index: usize,
    /// Its skeleton point, mm along the skeleton.
    pub s_mm: f64,
    /// Angle of its normal from the part's +Z (the C axis), degrees.
    pub normal_deg: f64,
    /// limits.a lower, degrees.
    pub a_min: f64,
    /// limits.a upper, degrees.
    pub a_max: f64,
    /// The largest |A| of either side, degrees.
    pub reach_deg: f64,
}

/// Totals of a machine program.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProgramStats {
    /// Filament used, mm: the sum of the extruding moves' E, retractions and un-retractions
    /// excluded; the same figure as `check`'s [`crate::check::PrintStats::filament_mm`] (the
    /// high-water mark of E), the last retraction not subtracted.
    pub filament_mm: f64,
    /// Filament mass, g.
    pub mass_g: f64,
    /// Support layers.
    pub support_layers: usize,
    /// Support perimeters.
    pub support_loops: usize,
    /// Of the support layers, the tilted ones (printed with A/C off zero).
    pub support_tilted_layers: usize,
    /// Axial layers.
    pub axial_layers: usize,
    /// Axial paths.
    pub axial_paths: usize,
    /// Extruding moves.
    pub extrusions: usize,
    /// Clearance height of the axial phase (machine Z), mm.
    pub axial_safe_z: f64,
    /// Clearance height for tilting (machine Z), mm.
    pub tilt_safe_z: f64,
    /// Axial moves added by halving stretches whose interpolated tip strayed from the chord.
    pub axial_splits: usize,
    /// Axial path length printed slower than `speed.axial` because an axis' feed limit binds, mm.
    pub axial_slowed_mm: f64,
    /// Largest lean of the nozzle off the surface normal, degrees.
    pub max_lean_deg: f64,
    /// Largest lean beyond the least the A range forces, degrees.
    pub max_excess_lean_deg: f64,
    /// Axial paths re-oriented around a collision of the least-lean orientation.
    pub avoided_paths: usize,
    /// Path points oriented off the least lean to avoid a collision.
    pub avoided_points: usize,
    /// Largest lean chosen beyond the forced minimum to avoid a collision, degrees.
    pub max_avoid_lean_deg: f64,
}

/// How far the C range `lo..hi` overshoots `lim` in the best whole turn, degrees (0 if it fits).
fn c_shortfall(lo: f64, hi: f64, lim: [f64; 2]) -> f64 {
    let k0 = ((lim[0] - lo) / 360.0).floor() as i64;
    (k0 - 1..=k0 + 2)
        .map(|k| {
            let sh = 360.0 * k as f64;
            (lim[0] - (lo + sh)).max(0.0) + ((hi + sh) - lim[1]).max(0.0)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The whole turns (a multiple of 360°) to add to a path whose C runs over `lo..hi` so that it
/// lies inside `lim`, the one nearest `c_ref`; `None` when no turn fits.
fn fit_turn(lo: f64, hi: f64, lim: [f64; 2], c_ref: f64) -> Option<f64> {
    // a micro-degree over is allowed here and clamped when the path is emitted (a path lying
    // on the limit, C = 180 ± 1e-7, must not be refused by rounding)
    let tol = 1e-6;
    let k_lo = ((lim[0] - tol - lo) / 360.0).ceil() as i64;
    let k_hi = ((lim[1] + tol - hi) / 360.0).floor() as i64;
    (k_lo..=k_hi).map(|k| 360.0 * k as f64).min_by(|a, b| {
        let da = (lo + a - c_ref).abs().min((hi + a - c_ref).abs());
        let db = (lo + b - c_ref).abs().min((hi + b - c_ref).abs());
        da.total_cmp(&db)
    })
}

/// A and C of a tilted support layer: its normal `n` (part frame, unit) on the nozzle axis, A on
/// the tilt's side when it reaches, else on the other; C (exact, [`Kinematics::c_for_normal`])
/// in the whole turn nearest `c_now` (inside `limits.c` when given), `c_now` itself where C is
/// undefined (the normal on the C axis).
fn support_axes(
    kin: &Kinematics,
    n: &nalgebra::Vector3<f64>,
    tilt: f64,
    limits_a: [f64; 2],
    c_lim: Option<[f64; 2]>,
    c_now: f64,
) -> Option<(f64, f64)> {
    let theta = n.z.clamp(-1.0, 1.0).acos().to_degrees();
    let first = if tilt >= 0.0 { 1.0 } else { -1.0 };
    let a = [first, -first]
        .into_iter()
        .map(|sign| sign * theta)
        .find(|a| *a >= limits_a[0] - 1e-9 && *a <= limits_a[1] + 1e-9)?;
    let c = match kin.c_for_normal(n, a) {
        None => c_now,
        Some(c) => match c_lim {
            None => nearest_turn(c, c_now),
            Some(l) => {
                let k0 = ((c_now - c) / 360.0).round();
                [k0, k0 - 1.0, k0 + 1.0, k0 - 2.0, k0 + 2.0]
                    .into_iter()
                    .map(|k| c + 360.0 * k)
                    .filter(|v| *v >= l[0] - 1e-9 && *v <= l[1] + 1e-9)
                    .min_by(|x, y| (x - c_now).abs().total_cmp(&(y - c_now).abs()))
                    .unwrap_or(c)
            }
        },
    };
    Some((a, c))
}

/// Lowest and highest C of an oriented path.
fn c_span(path: &[Oriented]) -> (f64, f64) {
    path.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), o| {
            (lo.min(o.c_deg), hi.max(o.c_deg))
        })
}

/// The whole turn nearest `c` (inside `limits.c` when given): where C goes back at the end.
fn home_turn(c: f64, lim: Option<[f64; 2]>) -> f64 {
    let k = (c / 360.0).round();
    match lim {
        None => 360.0 * k,
        Some(l) => {
            let candidates = [k - 1.0, k, k + 1.0].map(|k| 360.0 * k);
            candidates
                .into_iter()
                .filter(|v| *v >= l[0] - 1e-6 && *v <= l[1] + 1e-6)
                .min_by(|a, b| (a - c).abs().total_cmp(&(b - c).abs()))
                .unwrap_or(0.0)
        }
    }
}

/// Refuses a pipe where the least lean the A range forces exceeds the head's lean budget,
/// naming the region (along the skeleton, around the section) and the A range that would do.
fn unreachable_region(
    toolpath: &Toolpath,
    oriented: &[Vec<Vec<Oriented>>],
    side: TiltSide,
    budget_deg: f64,
) -> Result<(), ProgramError> {
    let mut s_rng = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ts: Vec<f64> = Vec::new();
    let mut worst: Option<&Oriented> = None;
    for (layer, ol) in toolpath.axial.iter().zip(oriented) {
        for (path, op) in layer.paths.iter().zip(ol) {
            for (i, o) in op.iter().enumerate() {
                if o.forced_lean_deg > budget_deg + LEAN_SLACK_DEG {
                    let s = toolpath.stations.get(i).map_or(0.0, |st| st.s);
                    s_rng = (s_rng.0.min(s), s_rng.1.max(s));
                    ts.push(path.t_rad.to_degrees().rem_euclid(360.0));
                    if worst.is_none_or(|w| o.forced_lean_deg > w.forced_lean_deg) {
                        worst = Some(o);
                    }
                }
            }
        }
    }
    let Some(w) = worst else {
        return Ok(());
    };
    let t_rng = section_arc(ts);
    Err(ProgramError::Unreachable {
        s_from_mm: s_rng.0,
        s_to_mm: s_rng.1,
        t_from_deg: t_rng.0,
        t_to_deg: t_rng.1,
        side: "inner side of the bend, whose normal turns back toward the table",
        normal_deg: w.normal_from_c_axis_deg,
        a_max_deg: side.a_max_deg,
        lean_deg: w.forced_lean_deg,
        budget_deg,
        flat_mm: 2.0 * toolpath_flat_radius(w),
        needed_deg: w.normal_from_c_axis_deg - budget_deg,
    })
}

/// The flat radius an oriented point was planned with (its tip offset over sin(lean)).
fn toolpath_flat_radius(o: &Oriented) -> f64 {
    let s = o.lean_deg.to_radians().sin();
    if s > 1e-9 {
        (o.tip - o.surface).norm() / s
    } else {
        0.0
    }
}

/// Forced lean tolerated beyond the head's budget, degrees: the angular error of the fitted
/// skeleton's tangent (its 0.005 mm fit tolerance over 1 mm slices), so a bend exactly at the
/// budget is not refused by rounding.
pub const LEAN_SLACK_DEG: f64 = 0.25;

/// Support layers below a tilted one whose material the turn to it must clear (older layers lie
/// farther below its plane).
pub const SUPPORT_CLEAR_LAYERS: usize = 25;

/// Tip deviation allowed inside a move from the straight path between its end points, mm.
pub const TIP_TOLERANCE_MM: f64 = 0.01;

/// Bead cross-section, mm²: width `w`, height `h`, semicircular sides.
pub fn bead_area(w: f64, h: f64) -> f64 {
    if w <= h {
        std::f64::consts::PI * 0.25 * w * h
    } else {
        (w - h) * h + std::f64::consts::PI * 0.25 * h * h
    }
}

/// Sequences machine moves, checking each against `[limits]` (also used by
/// [`crate::specimen`] for its planar program).
pub(crate) struct Builder<'a> {
    kin: Kinematics,
    profile: &'a Profile,
    items: Vec<Item>,
    pos: Axes,
    retracted: bool,
    stats: ProgramStats,
}

impl Builder<'_> {
    pub(crate) fn check(&self, to: &Axes, what: &str) -> Result<(), ProgramError> {
        let l = &self.profile.limits;
        let tol = 1e-9;
        let axes: [(&'static str, &'static str, f64, [f64; 2]); 4] = [
            ("X", "x", to.x, l.x),
            ("Y", "y", to.y, l.y),
            ("Z", "z", to.z, l.z),
            ("A", "a", to.a, l.a),
        ];
        let c = l.c.map(|c| ("C", "c", to.c, c));
        for (axis, axis_lower, value, r) in axes.into_iter().chain(c) {
            if value < r[0] - tol || value > r[1] + tol {
                let excess = if value < r[0] {
                    r[0] - value
                } else {
                    value - r[1]
                };
                return Err(ProgramError::OutOfLimits {
                    what: what.to_string(),
                    axis,
                    axis_lower,
                    value,
                    min: r[0],
                    max: r[1],
                    excess,
                });
            }
        }
        Ok(())
    }

    pub(crate) fn push(
        &mut self,
        kind: MoveKind,
        to: Axes,
        e: f64,
        feed: f64,
        what: &str,
    ) -> Result<(), ProgramError> {
        self.check(&to, what)?;
        if matches!(kind, MoveKind::Support | MoveKind::Axial) {
            self.stats.filament_mm += e;
            self.stats.extrusions += 1;
        }
        self.items.push(Item::Move(Move { kind, to, e, feed }));
        self.pos = to;
        Ok(())
    }

    pub(crate) fn mark(&mut self, m: Mark) {
        self.items.push(Item::Mark(m));
    }

    pub(crate) fn retract(&mut self) -> Result<(), ProgramError> {
        let r = &self.profile.retraction;
        if !self.retracted && r.length > 0.0 {
            self.push(
                MoveKind::Retract,
                self.pos,
                -r.length,
                r.speed * 60.0,
                "retraction",
            )?;
        }
        self.retracted = true;
        Ok(())
    }

    pub(crate) fn unretract(&mut self) -> Result<(), ProgramError> {
        let r = &self.profile.retraction;
        if self.retracted && r.length > 0.0 {
            self.push(
                MoveKind::Unretract,
                self.pos,
                r.length,
                r.speed * 60.0,
                "un-retraction",
            )?;
        }
        self.retracted = false;
        Ok(())
    }

    pub(crate) fn lift_to(&mut self, z: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.z - z).abs() > 1e-9 {
            let to = Axes { z, ..self.pos };
            self.push(MoveKind::Travel, to, 0.0, self.profile.speed.z * 60.0, what)?;
        }
        Ok(())
    }

    pub(crate) fn travel_xy(&mut self, x: f64, y: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.x - x).abs() > 1e-9 || (self.pos.y - y).abs() > 1e-9 {
            let to = Axes { x, y, ..self.pos };
            self.push(
                MoveKind::Travel,
                to,
                0.0,
                self.profile.speed.travel * 60.0,
                what,
            )?;
        }
        Ok(())
    }

    /// One stretch of an axial path from `o0` (where the machine is) to `o1`, with A and C
    /// turning along. Marlin interpolates X Y Z A C linearly together, so the tip's path over
    /// the part is not the chord o0→o1: the stretch is halved until the tip, replayed as the
    /// firmware moves it, stays within [`TIP_TOLERANCE_MM`] of the chord. F is the X/Y/Z feed in
    /// which the tip crosses the part at `v` mm/s, slowed (the move planned longer) where an
    /// axis' own `machine.max_feed` would bind; E is from the part-frame length.
    fn axial_segment(
        &mut self,
        o0: &Oriented,
        o1: &Oriented,
        lift: nalgebra::Vector3<f64>,
        e_per_mm: f64,
        v: f64,
        depth: usize,
    ) -> Result<(), ProgramError> {
        let kin = &self.kin;
        let m0 = kin.forward(&(o0.tip + lift), o0.a_deg, o0.c_deg);
        let m1 = kin.forward(&(o1.tip + lift), o1.a_deg, o1.c_deg);
        let part_len = (o1.tip - o0.tip).norm();
        let mut dev = 0.0f64;
        for t in [0.25, 0.5, 0.75] {
            let m = m0 + (m1 - m0) * t;
            let a = o0.a_deg + (o1.a_deg - o0.a_deg) * t;
            let c = o0.c_deg + (o1.c_deg - o0.c_deg) * t;
            let p = kin.inverse(&m, a, c) - lift;
            let want = o0.tip + (o1.tip - o0.tip) * t;
            dev = dev.max((p - want).norm());
        }
        if dev > TIP_TOLERANCE_MM && depth < 12 && part_len > 1e-3 {
            let mid = Oriented {
                tip: nalgebra::center(&o0.tip, &o1.tip),
                surface: nalgebra::center(&o0.surface, &o1.surface),
                normal: (o0.normal + o1.normal)
                    .try_normalize(1e-12)
                    .unwrap_or(o0.normal),
                a_deg: 0.5 * (o0.a_deg + o1.a_deg),
                c_deg: 0.5 * (o0.c_deg + o1.c_deg),
                lean_deg: 0.5 * (o0.lean_deg + o1.lean_deg),
                forced_lean_deg: o0.forced_lean_deg.max(o1.forced_lean_deg),
                normal_from_c_axis_deg: 0.5
                    * (o0.normal_from_c_axis_deg + o1.normal_from_c_axis_deg),
            };
            self.stats.axial_splits += 1;
            self.axial_segment(o0, &mid, lift, e_per_mm, v, depth + 1)?;
            return self.axial_segment(&mid, o1, lift, e_per_mm, v, depth + 1);
        }
        let d = [
            m1.x - m0.x,
            m1.y - m0.y,
            m1.z - m0.z,
            o1.a_deg - o0.a_deg,
            o1.c_deg - o0.c_deg,
            part_len * e_per_mm,
        ];
        let nominal = part_len / v;
        let mut t = nominal;
        for (di, mf) in d.iter().zip(self.profile.machine.max_feed) {
            if mf > 0.0 {
                t = t.max(di.abs() / mf);
            }
        }
        if t > nominal * (1.0 + 1e-9) {
            // 0.5 % to spare, so the printed (rounded) F and positions never let the firmware
            // find an axis over its limit and clamp the move itself
            t *= 1.005;
            self.stats.axial_slowed_mm += part_len;
        }
        let xyz = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        // Marlin's rule: F is the X/Y/Z feed when they move, else the rotary one
        let feed = if xyz > 1e-4 {
            xyz / t * 60.0
        } else {
            d[3].hypot(d[4]) / t * 60.0
        };
        self.stats.max_lean_deg = self.stats.max_lean_deg.max(o1.lean_deg);
        self.stats.max_excess_lean_deg = self
            .stats
            .max_excess_lean_deg
            .max(o1.lean_deg - o1.forced_lean_deg);
        let to = Axes {
            x: m1.x,
            y: m1.y,
            z: m1.z,
            a: o1.a_deg,
            c: o1.c_deg,
        };
        self.push(MoveKind::Axial, to, part_len * e_per_mm, feed, "axial path")
    }

    fn rotate(&mut self, a: f64, c: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.a - a).abs() > 1e-9 || (self.pos.c - c).abs() > 1e-9 {
            let to = Axes { a, c, ..self.pos };
            self.push(
                MoveKind::Rotate,
                to,
                0.0,
                self.profile.speed.rotary * 60.0,
                what,
            )?;
        }
        Ok(())
    }
}

impl<'a> Builder<'a> {
    /// A builder for a planar program at A = C = 0 starting over `start` (machine
    /// coordinates): the first item lifts Z there ([`Item::LiftZ`]), then X and Y travel to it.
    pub(crate) fn planar(profile: &'a Profile, start: Axes) -> Result<Builder<'a>, ProgramError> {
        let mut b = Builder {
            kin: Kinematics::from_config(&profile.kinematics),
            profile,
            items: Vec::new(),
            pos: start,
            retracted: false,
            stats: ProgramStats::default(),
        };
        b.begin(start, "the start position")?;
        Ok(b)
    }

    /// The first moves of every program: Z alone up to `start.z` ([`Item::LiftZ`]: X and Y are
    /// wherever homing left them), then X and Y over to `start`.
    fn begin(&mut self, start: Axes, what: &str) -> Result<(), ProgramError> {
        self.check(&start, what)?;
        self.items.push(Item::LiftZ {
            z: start.z,
            feed: self.profile.speed.z * 60.0,
        });
        self.push(
            MoveKind::Travel,
            start,
            0.0,
            self.profile.speed.travel * 60.0,
            "start position",
        )
    }

    /// Where the machine is.
    pub(crate) fn pos(&self) -> Axes {
        self.pos
    }

    /// The program and its totals (the mass from the filament used), with `layers` planar
    /// layers and `loops` perimeters counted as the support phase's.
    pub(crate) fn finish(mut self, layers: usize, loops: usize) -> (MachineProgram, ProgramStats) {
        self.stats.support_layers = layers;
        self.stats.support_loops = loops;
        self.stats.mass_g =
            self.stats.filament_mm * self.profile.filament_area() * self.profile.filament.density
                / 1000.0;
        (MachineProgram { items: self.items }, self.stats)
    }
}

/// The order in which a layer's paths are printed.
///
/// On a bent pipe the surface under the nozzle can tilt sideways even with the nozzle on the
/// normal (where the A range forces a lean, and through the section's own curvature), so one
/// neighbouring path may lie higher than the tip. A path printed next to a neighbour that is
/// already there and higher would drag the nozzle through it, so: when neighbour j+1, seen at
/// path j's own A and C at each point, rises more than `rise_limit` above path j's tip, j must be
/// printed before j+1 (and likewise for j−1). The paths form a ring of such precedences; Kahn's
/// algorithm orders them, always taking the next allowed path in the sweep direction `dir` (+1:
/// increasing C) from `c_start`, by its start C `cs[j]`: modulo a turn when C is unbounded
/// (`wrap`), else straight along the bounded C range (turning back only when nothing is left
/// ahead). A straight pipe has no precedences and prints in order around the ring.
#[allow(clippy::too_many_arguments)] // one call site; the arguments are the layer and its context
fn path_order(
    kin: &Kinematics,
    paths: &[Vec<Oriented>],
    cs: &[f64],
    lift: nalgebra::Vector3<f64>,
    rise_limit: f64,
    c_start: f64,
    dir: f64,
    wrap: bool,
) -> Vec<usize> {
    let n = paths.len();
    if n == 0 {
        return Vec::new();
    }
    // rise[j][0]: neighbour j−1 above path j (at path j's axes); rise[j][1]: neighbour j+1.
    let mut rise = vec![[0.0f64; 2]; n];
    for j in 0..n {
        let (jm, jp) = ((j + n - 1) % n, (j + 1) % n);
        for (i, o) in paths[j].iter().enumerate() {
            let z = |q: &Oriented| kin.forward(&(q.tip + lift), o.a_deg, o.c_deg).z;
            let z0 = z(o);
            let at = |k: usize| paths[k].get(i).or(paths[k].last());
            if let Some(q) = at(jm) {
                rise[j][0] = rise[j][0].max(z(q) - z0);
            }
            if let Some(q) = at(jp) {
                rise[j][1] = rise[j][1].max(z(q) - z0);
            }
        }
    }
    // precedence edges on the ring: after[j] lists paths that must come after j
    let mut indeg = vec![0usize; n];
    let mut after: Vec<Vec<usize>> = vec![Vec::new(); n];
    if n > 2 {
        for j in 0..n {
            let jp = (j + 1) % n;
            // j+1 high seen from j → j first; j high seen from j+1 → j+1 first
            let a = rise[j][1] - rise_limit;
            let b = rise[jp][0] - rise_limit;
            if a > 0.0 && a >= b {
                after[j].push(jp);
                indeg[jp] += 1;
            } else if b > 0.0 {
                after[jp].push(j);
                indeg[j] += 1;
            }
        }
    }
    let mut done = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut c_now = c_start;
    for _ in 0..n {
        // the allowed path nearest in C (a cycle of precedences, impossible on a ring of
        // alternating slopes, would leave none allowed: then take the nearest undone one)
        let pick = |need_free: bool| {
            (0..n)
                .filter(|&j| !done[j] && (!need_free || indeg[j] == 0))
                .min_by(|&x, &y| {
                    // the next allowed path in the sweep direction (C runs one way per layer)
                    let step = |j: usize| {
                        let d = (cs[j] - c_now) * dir;
                        if wrap {
                            d.rem_euclid(360.0)
                        } else if d >= -1e-9 {
                            d
                        } else {
                            1e6 - d
                        }
                    };
                    step(x).total_cmp(&step(y)).then(x.cmp(&y))
                })
        };
        let Some(j) = pick(true).or_else(|| pick(false)) else {
            break;
        };
        done[j] = true;
        for &k in &after[j] {
            indeg[k] = indeg[k].saturating_sub(1);
        }
        c_now = if wrap {
            nearest_turn(cs[j], c_now)
        } else {
            cs[j]
        };
        order.push(j);
    }
    order
}

/// One axial path in print order: (layer index, path index, whole turns added to its C,
/// printed top to bottom).
type PlanEntry = (usize, usize, f64, bool);

/// What the collision-aware orientation changed.
#[derive(Debug, Clone, Copy, Default)]
struct AvoidStats {
    paths: usize,
    points: usize,
    max_excess_deg: f64,
}

/// Each path's whole turn (nearest the C so far when C is unbounded; with `limits.c`, the turn
/// that puts the path's whole C range inside them) and its start C with that turn.
fn layer_turns(
    layer: &[Vec<Oriented>],
    c_lim: Option<[f64; 2]>,
    c_prev: f64,
    k: usize,
) -> Result<(Vec<f64>, Vec<f64>), ProgramError> {
    let mut shifts = Vec::with_capacity(layer.len());
    for (j, path) in layer.iter().enumerate() {
        let (lo, hi) = c_span(path);
        let shift = match c_lim {
            None => 0.0,
            Some(lim) => fit_turn(lo, hi, lim, c_prev).ok_or(ProgramError::CRange {
                k,
                j,
                lo_deg: lo,
                hi_deg: hi,
                min_deg: lim[0],
                max_deg: lim[1],
            })?,
        };
        shifts.push(shift);
    }
    let cs = layer
        .iter()
        .zip(&shifts)
        .map(|(p, sh)| p.first().map_or(0.0, |o| o.c_deg) + sh)
        .collect();
    Ok((shifts, cs))
}

/// The section angles of a set of paths as an arc of the circle (the complement of the widest
/// gap), degrees, the start in (−180, 180].
fn section_arc(mut ts: Vec<f64>) -> (f64, f64) {
    if ts.is_empty() {
        return (0.0, 0.0);
    }
    ts.sort_by(f64::total_cmp);
    ts.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut t_rng = (ts[0], ts[ts.len() - 1]);
    let mut gap = 360.0 - (ts[ts.len() - 1] - ts[0]);
    for w2 in ts.windows(2) {
        if w2[1] - w2[0] > gap {
            gap = w2[1] - w2[0];
            t_rng = (w2[1], w2[0] + 360.0);
        }
    }
    if t_rng.0 > 180.0 {
        (t_rng.0 - 360.0, t_rng.1 - 360.0)
    } else {
        t_rng
    }
}

/// The refusal for points of a layer where no orientation within the lean budget is clear.
fn collision_refusal(
    toolpath: &Toolpath,
    li: usize,
    blocked: &[(usize, Blocked)],
    profile: &Profile,
    budget_deg: f64,
    samples: usize,
) -> ProgramError {
    let layer = &toolpath.axial[li];
    let mut s_rng = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ts = Vec::new();
    for (j, b) in blocked {
        let s = toolpath.stations.get(b.index).map_or(0.0, |st| st.s);
        s_rng = (s_rng.0.min(s), s_rng.1.max(s));
        if let Some(p) = layer.paths.get(*j) {
            ts.push(p.t_rad.to_degrees().rem_euclid(360.0));
        }
    }
    let t_rng = section_arc(ts);
    // the hit reported: the one needing the longest nozzle (none at all first)
    let worst = blocked
        .iter()
        .map(|(_, b)| b)
        .max_by(|x, y| {
            let key = |b: &Blocked| b.nozzle_length_mm.unwrap_or(f64::INFINITY);
            key(x).total_cmp(&key(y))
        })
        .cloned();
    let Some(w) = worst else {
        return ProgramError::Collides {
            s_from_mm: s_rng.0,
            s_to_mm: s_rng.1,
            t_from_deg: t_rng.0,
            t_to_deg: t_rng.1,
            k: layer.k,
            part: HeadPart::Cone,
            what: ObstacleKind::Table,
            above_mm: 0.0,
            off_axis_mm: 0.0,
            budget_deg,
            samples,
            fix: String::new(),
        };
    };
    let now = profile.head.nozzle_length;
    let fix = match w.nozzle_length_mm {
        Some(l) => format!(
            "a nozzle at least {l:.1} mm long (head.nozzle_length, now {now:.1} mm: the heater \
             block and carriage that far above the tip) would clear it; or a slimmer {} \
             (it meets it {:.1} mm off the nozzle axis)",
            w.part.name(),
            w.q.x.hypot(w.q.y)
        ),
        None => format!(
            "no nozzle length clears it (the {} is in the way right above the tip); a gentler \
             bend or the pipe split there would",
            w.part.name()
        ),
    };
    ProgramError::Collides {
        s_from_mm: s_rng.0,
        s_to_mm: s_rng.1,
        t_from_deg: t_rng.0,
        t_to_deg: t_rng.1,
        k: layer.k,
        part: w.part,
        what: w.kind,
        above_mm: w.q.z,
        off_axis_mm: w.q.x.hypot(w.q.y),
        budget_deg,
        samples,
        fix,
    }
}

/// The print order of every axial path, and orientations clear of collisions.
///
/// Per layer (inside-out): the paths' order ([`path_order`], serpentine in C), then along that
/// order every path's least-lean orientation is tested against what is there when it is printed
/// — the table, the support tube, the earlier layers, the paths of this layer printed before it
/// and its own earlier stretch — and re-planned around collisions ([`avoid_path`]). The order is
/// recomputed with the new orientations; when it changes, the layer is re-planned once in the
/// new order (which is then kept). A point with no clear orientation within the lean budget
/// refuses the pipe ([`ProgramError::Collides`]), unless `keep_collisions` (`--force`)
/// keeps it at the least lean for the pre-flight check to report.
#[allow(clippy::too_many_arguments)] // one call site; the planner's inputs and its two outputs
fn plan_axial(
    toolpath: &Toolpath,
    oriented: &mut [Vec<Vec<Oriented>>],
    kin: &Kinematics,
    profile: &Profile,
    lift: nalgebra::Vector3<f64>,
    keep_collisions: bool,
    stats: &mut AvoidStats,
    avoided: &mut Vec<Vec<Option<(usize, f64)>>>,
) -> Result<Vec<PlanEntry>, ProgramError> {
    avoided.clear();
    avoided.extend(oriented.iter().map(|l| vec![None; l.len()]));
    let rise_limit = 0.5 * profile.process.layer_height;
    let c_lim = profile.limits.c;
    let side = TiltSide::new(profile.process.tilt, profile.limits.a);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let budget = profile.head.lean_budget_deg(profile.process.layer_height);
    let shape = HeadShape::new(profile);
    let test = PoseTest {
        kin,
        shape: &shape,
        lift,
        side,
        flat_r,
        budget_deg: budget,
        ignore_mm: 0.5 * profile.head.nozzle_diameter + profile.process.path_width,
    };
    // what is there before the first axial path: the table and the support tube
    let mut base = Obstacles::new();
    for p in table_points(profile, 1.0, true) {
        base.insert(p.coords, ObstacleKind::Table);
    }
    for layer in &toolpath.support {
        for lp in &layer.loops {
            let mut pts: Vec<_> = lp.points.iter().map(|p| (p + lift).coords).collect();
            if let Some(p0) = pts.first().copied() {
                pts.push(p0);
            }
            base.insert_polyline(&pts, 0.5, ObstacleKind::Support);
        }
    }
    let mut plan: Vec<PlanEntry> = Vec::new();
    let mut c_prev = 0.0;
    // Paths alternate in direction along the pipe (bottom → top, then top → bottom): along a
    // bend or a helix each path turns C by as much as the normal turns, so the next path picks
    // up where the last one ended instead of turning C all the way back (and the head does not
    // travel back along the pipe).
    let mut reverse = true;
    for li in 0..oriented.len() {
        let k = toolpath.axial[li].k;
        // serpentine: C sweeps up on even layers and back down on odd ones, so it stays within
        // about one turn
        let dir = if li % 2 == 0 { 1.0 } else { -1.0 };
        let order_of = |layer: &[Vec<Oriented>]| -> Result<Vec<usize>, ProgramError> {
            let (_, cs) = layer_turns(layer, c_lim, c_prev, k)?;
            Ok(path_order(
                kin,
                layer,
                &cs,
                lift,
                rise_limit,
                c_prev,
                dir,
                c_lim.is_none(),
            ))
        };
        let nominal = oriented[li].clone();
        let mut order = order_of(&nominal)?;
        let mut layer_grid = Obstacles::new();
        for attempt in 0..2 {
            oriented[li].clone_from(&nominal);
            layer_grid = Obstacles::new();
            let mut layer_stats = AvoidStats::default();
            avoided[li].iter_mut().for_each(|a| *a = None);
            let mut blocked: Vec<(usize, Blocked)> = Vec::new();
            let mut rev = reverse;
            for &j in &order {
                rev = !rev;
                let points = &toolpath.axial[li].paths[j].points;
                let dirs = nearest_directions(points, side);
                match avoid_path(&test, &nominal[j], &dirs, rev, &[&base, &layer_grid]) {
                    Ok(None) => {}
                    Ok(Some(av)) => {
                        oriented[li][j] =
                            orient_directions(kin, points, &av.dirs, side, flat_r, 0.0);
                        avoided[li][j] = Some((av.moved, av.max_excess_deg));
                        layer_stats.paths += 1;
                        layer_stats.points += av.moved;
                        layer_stats.max_excess_deg =
                            layer_stats.max_excess_deg.max(av.max_excess_deg);
                    }
                    Err(b) => blocked.extend(b.into_iter().map(|b| (j, b))),
                }
                let tips: Vec<_> = oriented[li][j]
                    .iter()
                    .map(|o| (o.tip + lift).coords)
                    .collect();
                layer_grid.insert_polyline(&tips, 0.5, ObstacleKind::EarlierPath);
            }
            // (kept: the blocked paths stay at the least lean, for check to report)
            if !blocked.is_empty() && !keep_collisions {
                let samples = 1 + AZIMUTHS * TILTS;
                return Err(collision_refusal(
                    toolpath, li, &blocked, profile, budget, samples,
                ));
            }
            let changed = layer_stats.paths > 0;
            if attempt == 1 || !changed {
                stats.paths += layer_stats.paths;
                stats.points += layer_stats.points;
                stats.max_excess_deg = stats.max_excess_deg.max(layer_stats.max_excess_deg);
                break;
            }
            let again = order_of(&oriented[li])?;
            if again == order {
                stats.paths += layer_stats.paths;
                stats.points += layer_stats.points;
                stats.max_excess_deg = stats.max_excess_deg.max(layer_stats.max_excess_deg);
                break;
            }
            order = again;
        }
        base.absorb(&layer_grid, ObstacleKind::EarlierLayer);
        let layer = &oriented[li];
        let (shifts, _) = layer_turns(layer, c_lim, c_prev, k)?;
        for j in order {
            reverse = !reverse;
            let (Some(first), Some(last)) = (layer[j].first(), layer[j].last()) else {
                continue;
            };
            let (entry, exit) = if reverse {
                (last.c_deg, first.c_deg)
            } else {
                (first.c_deg, last.c_deg)
            };
            let shift = if c_lim.is_none() {
                // consecutive paths are a few degrees apart: the turn nearest the last one
                nearest_turn(entry, c_prev) - entry
            } else {
                shifts[j]
            };
            c_prev = exit + shift;
            plan.push((li, j, shift, reverse));
        }
    }
    Ok(plan)
}

/// Sequences a part-frame toolpath into machine moves through the profile's kinematics.
///
/// `mesh` is the part (part frame); with the support and the table it bounds the clearance
/// heights. Part points are lifted by the toolpath's standoff onto the table frame (table surface
/// z = 0) before the kinematics.
pub fn build_program(
    toolpath: &Toolpath,
    mesh: &Mesh,
    profile: &Profile,
) -> Result<(MachineProgram, ProgramStats), ProgramError> {
    build_program_with(toolpath, mesh, profile, false)
}

/// [`build_program`], and with `keep_collisions` a layer whose head meets something in every
/// orientation within the lean budget keeps the least-lean orientation instead of being refused
/// (`--force`: the pre-flight check then reports the collision).
pub fn build_program_with(
    toolpath: &Toolpath,
    mesh: &Mesh,
    profile: &Profile,
    keep_collisions: bool,
) -> Result<(MachineProgram, ProgramStats), ProgramError> {
    let kin = Kinematics::from_config(&profile.kinematics);
    let tilt = profile.process.tilt;
    let clearance = profile.process.clearance;
    let to = kin.table_offset;
    let standoff = toolpath.standoff;
    let lift = nalgebra::Vector3::new(0.0, 0.0, standoff);
    // Everything that moves with the table, in the table frame: the part, the support tube
    // (down to the table) and the table disc.
    let mut obstacles: Vec<nalgebra::Point3<f64>> =
        mesh.vertices.iter().map(|v| v + lift).collect();
    for layer in &toolpath.support {
        for lp in &layer.loops {
            obstacles.extend(lp.points.iter().map(|p| p + lift));
        }
    }
    let table_pts = table_points(profile, 2.0, false);
    obstacles.extend(table_pts.iter().copied());
    // Highest machine Z anything reaches: during the axial phase (A = tilt, any C) and while
    // tilting (any A between 0 and tilt, any C).
    let mut rho_max = 0.0f64;
    let mut reach_max = 0.0f64;
    let mut top0 = f64::NEG_INFINITY;
    for v in &obstacles {
        let rho = v.x.hypot(v.y);
        rho_max = rho_max.max(rho);
        reach_max = reach_max.max(rho.hypot(v.z + to));
        top0 = top0.max(v.z + to);
    }
    // ---- orientation of every axial path point (the nozzle on the normal where A reaches)
    let side = TiltSide::new(tilt, profile.limits.a);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let budget = profile.head.lean_budget_deg(profile.process.layer_height);
    let mut oriented: Vec<Vec<Vec<Oriented>>> = toolpath
        .axial
        .iter()
        .map(|layer| {
            layer
                .paths
                .iter()
                .map(|p| orient_path(&kin, &p.points, side, flat_r, 0.0))
                .collect()
        })
        .collect();
    unreachable_region(toolpath, &oriented, side, budget)?;
    // ---- the order of the paths, and orientations clear of what is already there
    let mut avoid_stats = AvoidStats::default();
    let mut avoided = Vec::new();
    let plan = plan_axial(
        toolpath,
        &mut oriented,
        &kin,
        profile,
        lift,
        keep_collisions,
        &mut avoid_stats,
        &mut avoided,
    )?;
    // |A| used by the axial phase
    let (mut a_lo, mut a_hi) = (tilt.abs(), tilt.abs());
    for o in oriented.iter().flatten().flatten() {
        a_lo = a_lo.min(o.a_deg.abs());
        a_hi = a_hi.max(o.a_deg.abs());
    }
    let steps = ((a_hi - a_lo).ceil() as usize).max(1);
    let axial_top = (0..=steps)
        .map(|k| {
            let a = (a_lo + (a_hi - a_lo) * k as f64 / steps as f64).to_radians();
            kin.pivot.z + rho_max * a.sin().abs() + (top0.max(0.0)) * a.cos().abs()
        })
        .fold(f64::NEG_INFINITY, f64::max);
    let axial_safe_z = axial_top + clearance;
    let tilt_safe_z = kin.pivot.z + reach_max + clearance;
    let pos0 = Axes {
        x: kin.pivot.x,
        y: kin.pivot.y,
        z: tilt_safe_z,
        a: 0.0,
        c: 0.0,
    };
    let clear = Clearance::new(obstacles.into_iter(), profile);
    let mut b = Builder {
        kin,
        profile,
        items: Vec::new(),
        pos: pos0,
        retracted: false,
        stats: ProgramStats {
            axial_safe_z,
            tilt_safe_z,
            avoided_paths: avoid_stats.paths,
            avoided_points: avoid_stats.points,
            max_avoid_lean_deg: avoid_stats.max_excess_deg,
            ..ProgramStats::default()
        },
    };
    let fil = profile.filament_area();
    let w = profile.process.path_width;

    // ---- support phase
    b.mark(Mark::Phase(Phase::Support));
    b.begin(pos0, "the start position over the pivot")?;
    let hs = profile.process.support_layer_height;
    let bead_w = toolpath.support_bead_width;
    let e_support = bead_area(bead_w, hs) / fil;
    b.stats.support_layers = toolpath.support.len();
    for (li, layer) in toolpath.support.iter().enumerate() {
        let (a_l, c_l) = if layer.is_tilted() {
            let n = layer.normal.into_inner();
            support_axes(
                &b.kin,
                &n,
                tilt,
                profile.limits.a,
                profile.limits.c,
                b.pos.c,
            )
            .ok_or_else(|| SupportUnreachable {
                index: layer.index,
                s_mm: layer.s.unwrap_or(0.0),
                normal_deg: n.z.clamp(-1.0, 1.0).acos().to_degrees(),
                a_min: profile.limits.a[0],
                a_max: profile.limits.a[1],
                reach_deg: profile.limits.a[1].max(-profile.limits.a[0]),
            })?
        } else {
            (0.0, 0.0)
        };
        if layer.is_tilted() {
            b.stats.support_tilted_layers += 1;
        }
        b.mark(Mark::SupportLayer {
            index: layer.index,
            z_mm: layer.z,
            tilted: layer.is_tilted().then(|| TiltedLayer {
                s_mm: layer.s.unwrap_or(0.0),
                a_deg: a_l,
                c_deg: c_l,
            }),
        });
        let feed = if layer.index == 0 {
            profile.speed.first_layer
        } else {
            profile.speed.support
        } * 60.0;
        if (a_l - b.pos.a).abs() > 1e-9 || (c_l - b.pos.c).abs() > 1e-9 {
            // a tilted layer: lift clear of what is printed (the last layers below it and the
            // table), turn A and C, travel over the layer's start, descend
            let Some(p0) = layer.loops.first().and_then(|lp| lp.points.first()) else {
                continue;
            };
            let first = b.kin.forward(&(p0 + lift), a_l, c_l);
            let below = Clearance::new(
                toolpath.support[li.saturating_sub(SUPPORT_CLEAR_LAYERS)..li]
                    .iter()
                    .flat_map(|l| l.loops.iter().flat_map(|lp| lp.points.iter()))
                    .map(|p| p + lift)
                    .chain(table_pts.iter().copied()),
                profile,
            );
            b.retract()?;
            let safe = below
                .transition_z(&b.kin, b.pos, (a_l, c_l), &first)
                .max(first.z + 2.0 * hs)
                .min(tilt_safe_z)
                .max(b.pos.z);
            b.lift_to(
                safe,
                "lift before turning A and C to a tilted support layer",
            )?;
            b.rotate(a_l, c_l, "A/C turn to a tilted support layer")?;
            b.travel_xy(first.x, first.y, "travel over the support layer's start")?;
            b.lift_to(first.z, "descent to the support layer")?;
            b.unretract()?;
        }
        for lp in &layer.loops {
            b.stats.support_loops += 1;
            let ms: Vec<_> = lp
                .points
                .iter()
                .map(|p| b.kin.forward(&(p + lift), a_l, c_l))
                .collect();
            let Some(first) = ms.first().copied() else {
                continue;
            };
            let d = ((b.pos.x - first.x).powi(2) + (b.pos.y - first.y).powi(2)).sqrt();
            if d > 1e-9 || (b.pos.z - first.z).abs() > 1e-9 {
                b.retract()?;
                // hop two layers above the loop start (or stay higher, e.g. right after the start)
                let hop = first.z + 2.0 * hs;
                if b.pos.z < hop {
                    b.lift_to(hop, "support z-hop")?;
                }
                b.travel_xy(first.x, first.y, "support travel")?;
                b.lift_to(first.z, "support descent")?;
                b.unretract()?;
            }
            let n = ms.len();
            for k in 1..=n {
                let m = ms[k % n];
                let len = (m - b.pos.xyz()).norm();
                let to = Axes {
                    x: m.x,
                    y: m.y,
                    z: m.z,
                    a: a_l,
                    c: c_l,
                };
                // E from the local thickness, the mean of the move's ends (planar layers:
                // support_layer_height everywhere)
                let e_per_mm = if layer.is_tilted() {
                    let t = 0.5 * (lp.thickness[k - 1] + lp.thickness[k % n]);
                    bead_area(bead_w, t) / fil
                } else {
                    e_support
                };
                b.push(
                    MoveKind::Support,
                    to,
                    len * e_per_mm,
                    feed,
                    "support perimeter",
                )?;
            }
        }
    }

    // ---- tilt
    b.mark(Mark::Phase(Phase::Tilt));
    b.retract()?;
    b.lift_to(tilt_safe_z.max(b.pos.z), "lift before tilting")?;
    b.rotate(tilt, 0.0, "tilt")?;

    // ---- axial phase: A and C follow the normal along every path; paths serpentine in C
    b.mark(Mark::Phase(Phase::Axial));
    let e_axial = bead_area(w, profile.process.layer_height) / fil;
    let c_lim = profile.limits.c;
    b.stats.axial_layers = toolpath.axial.len();
    let v_axial = profile.speed.axial;
    let mut current_layer = usize::MAX;
    for &(li, j, shift, reverse) in &plan {
        let layer = &toolpath.axial[li];
        if li != current_layer {
            b.mark(Mark::AxialLayer {
                k: layer.k,
                depth_mm: layer.depth,
                paths: layer.paths.len(),
                spacing_mm: layer.spacing,
            });
            current_layer = li;
        }
        let mut pts: Vec<Oriented> = oriented[li][j]
            .iter()
            .map(|o| Oriented {
                c_deg: match c_lim {
                    // within 1e-6° of the limits by `fit_turn`
                    Some(l) => (o.c_deg + shift).clamp(l[0], l[1]),
                    None => o.c_deg + shift,
                },
                ..*o
            })
            .collect();
        if reverse {
            pts.reverse();
        }
        let Some(o0) = pts.first().copied() else {
            continue;
        };
        b.stats.axial_paths += 1;
        b.mark(Mark::Path {
            k: layer.k,
            j,
            c_deg: o0.c_deg,
            a_deg: o0.a_deg,
            from_top: reverse,
        });
        if let Some((points, beyond_deg)) = avoided[li][j] {
            b.mark(Mark::Avoided { points, beyond_deg });
        }
        let first = b.kin.forward(&(o0.tip + lift), o0.a_deg, o0.c_deg);
        b.retract()?;
        let safe = clear
            .transition_z(&b.kin, b.pos, (o0.a_deg, o0.c_deg), &first)
            .min(axial_safe_z)
            .max(b.pos.z);
        b.lift_to(safe, "lift before turning A and C")?;
        b.rotate(o0.a_deg, o0.c_deg, "A/C turn to the path start")?;
        b.travel_xy(first.x, first.y, "travel over the path start")?;
        b.lift_to(first.z, "descent to the path start")?;
        b.unretract()?;
        for w2 in pts.windows(2) {
            b.axial_segment(&w2[0], &w2[1], lift, e_axial, v_axial, 0)?;
        }
    }

    // ---- back to A = 0, C = 0
    b.mark(Mark::Phase(Phase::End));
    b.retract()?;
    b.lift_to(
        tilt_safe_z.max(axial_safe_z).max(b.pos.z),
        "lift before tilting back",
    )?;
    // C back to the nearest whole turn (the same table position as C = 0: the way back is
    // short; a G92 would not unwind the machine's C anyway)
    let c_home = home_turn(b.pos.c, c_lim);
    b.rotate(b.pos.a, c_home, "C back to a whole turn")?;
    b.rotate(0.0, c_home, "tilt back")?;
    b.stats.mass_g = b.stats.filament_mm * fil * profile.filament.density / 1000.0;
    Ok((MachineProgram { items: b.items }, b.stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_path_goes_in_the_whole_turn_that_fits_limits_c() {
        // a path over 170°…185° fits [-180, 180] one turn down
        assert_eq!(fit_turn(170.0, 185.0, [-180.0, 180.0], 0.0), None);
        assert_eq!(fit_turn(190.0, 200.0, [-180.0, 180.0], 0.0), Some(-360.0));
        assert_eq!(fit_turn(-10.0, 10.0, [-180.0, 180.0], 0.0), Some(0.0));
        // with room for several turns, the one nearest the current C
        assert_eq!(fit_turn(0.0, 10.0, [-720.0, 720.0], 350.0), Some(360.0));
        assert_eq!(fit_turn(0.0, 10.0, [-720.0, 720.0], -300.0), Some(-360.0));
        // the shortfall of a path wider than the limits
        // 400° of C: at best 180° over (one turn down: −360…40)
        assert!((c_shortfall(0.0, 400.0, [-180.0, 180.0]) - 180.0).abs() < 1e-12);
        // 0…300° fits no whole turn of [-180, 180] either: 120° over at best
        assert!((c_shortfall(0.0, 300.0, [-180.0, 180.0]) - 120.0).abs() < 1e-12);
        assert_eq!(c_shortfall(-100.0, 100.0, [-180.0, 180.0]), 0.0);
        // a path at 85…95° reaches 90° past [-5, 5] at the best turn
        assert!((c_shortfall(85.0, 95.0, [-5.0, 5.0]) - 90.0).abs() < 1e-12);
    }

    #[test]
    fn c_goes_home_to_the_nearest_whole_turn() {
        assert_eq!(home_turn(725.0, None), 720.0);
        assert_eq!(home_turn(-190.0, None), -360.0);
        assert_eq!(home_turn(170.0, Some([-180.0, 180.0])), 0.0);
        assert_eq!(home_turn(300.0, Some([-10.0, 400.0])), 360.0);
    }

    #[test]
    fn bead_area_formula() {
        assert_relative_eq!(
            bead_area(0.4, 0.2),
            0.2 * 0.2 + std::f64::consts::PI * 0.01,
            epsilon = 1e-15
        );
        assert!(bead_area(0.4, 0.2) < 0.08);
    }
}
