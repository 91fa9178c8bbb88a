//! Axis positions the program needs and can reach: the C span and its shortfall, a whole turn
//! fitted into the C range, the support's fixed A/C per tilted layer, the home turn, and the
//! region a pipe needs beyond the A range.

#[allow(unused_imports)]
use super::*;

/// How far the C range `lo..hi` overshoots `lim` in the best whole turn, degrees (0 if it fits).
pub(super) fn c_shortfall(lo: f64, hi: f64, lim: [f64; 2]) -> f64 {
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
pub(super) fn fit_turn(lo: f64, hi: f64, lim: [f64; 2], c_ref: f64) -> Option<f64> {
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
pub(super) fn support_axes(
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
pub(super) fn c_span(path: &[Oriented]) -> (f64, f64) {
    path.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), o| {
            (lo.min(o.c_deg), hi.max(o.c_deg))
        })
}

/// The whole turn nearest `c` (inside `limits.c` when given): where C goes back at the end.
pub(super) fn home_turn(c: f64, lim: Option<[f64; 2]>) -> f64 {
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
pub(super) fn unreachable_region(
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
pub(super) fn toolpath_flat_radius(o: &Oriented) -> f64 {
    let s = o.lean_deg.to_radians().sin();
    if s > 1e-9 {
        (o.tip - o.surface).norm() / s
    } else {
        0.0
    }
}
