//! Why a toolpath cannot be turned into machine moves.

#[allow(unused_imports)]
use super::*;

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
