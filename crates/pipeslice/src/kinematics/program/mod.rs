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
//!
//! Modules: `error` ([`ProgramError`]), `axes` (the C span, whole turns, the support's A/C per
//! tilted layer, the region beyond the A range), `builder` (moves, feed, E, lifts), `plan` (the
//! axial phase's order, orientation and collision re-planning); [`build_program`] here.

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
        let rho = pipeslice_geom::hypot(v.x, v.y);
        rho_max = rho_max.max(rho);
        reach_max = reach_max.max(pipeslice_geom::hypot(rho, v.z + to));
        top0 = top0.max(v.z + to);
    }
    // ---- orientation of every axial path point (the nozzle on the normal where A reaches)
    let side = TiltSide::new(tilt, profile.limits.a);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let budget = profile.head.lean_budget_deg(profile.process.layer_height);
    // every path on its own (pure per path: on all threads, regrouped by layer in order)
    let all: Vec<&[crate::slicing::PathPoint]> = toolpath
        .axial
        .iter()
        .flat_map(|layer| layer.paths.iter().map(|p| p.points.as_slice()))
        .collect();
    let mut each = crate::par::map_ordered(&all, 0, |points| {
        orient_path(&kin, points, side, flat_r, 0.0)
    })
    .into_iter();
    let mut oriented: Vec<Vec<Vec<Oriented>>> = toolpath
        .axial
        .iter()
        .map(|layer| each.by_ref().take(layer.paths.len()).collect())
        .collect();
    unreachable_region(toolpath, &oriented, side, budget)?;
    // ---- the order of the paths, and orientations clear of what is already there
    let mut avoid_stats = AvoidStats::default();
    let mut avoided = Vec::new();
    let tilt_safe_z = kin.pivot.z + reach_max + clearance;
    let pos0 = Axes {
        x: kin.pivot.x,
        y: kin.pivot.y,
        z: tilt_safe_z,
        a: 0.0,
        c: 0.0,
    };
    let fil = profile.filament_area();
    let w = profile.process.path_width;
    // ---- support phase. It needs nothing of the axial plan, and the clearance heights'
    // obstacles need only the part, the support and the table: both are built beside the plan
    // when there are threads to spare (a refusal of the plan comes first, as in a sequential
    // build; the stats that come of the plan are set after it).
    let ((clear, support), plan) = crate::par::join(
        crate::par::default_threads() > 1,
        || {
            (
                Clearance::new(obstacles.into_iter(), profile),
                support_phase(toolpath, profile, &kin, lift, &table_pts, pos0),
            )
        },
        || {
            plan_axial(
                toolpath,
                &mut oriented,
                &kin,
                profile,
                lift,
                keep_collisions,
                &mut avoid_stats,
                &mut avoided,
            )
        },
    );
    let plan = plan?;
    let mut b = support?;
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
    b.stats.axial_safe_z = axial_safe_z;
    b.stats.avoided_paths = avoid_stats.paths;
    b.stats.avoided_points = avoid_stats.points;
    b.stats.max_avoid_lean_deg = avoid_stats.max_excess_deg;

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
    // a plan entry's points in print order, C shifted by its turn
    let path_points = |&(li, j, shift, reverse): &PlanEntry| -> Vec<Oriented> {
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
        pts
    };
    let transitions = transitions_ahead(&plan, &path_points, &b.kin, &clear, lift);
    let feed = AxialFeed {
        kin: &kin,
        max_feed: profile.machine.max_feed,
        lift,
        e_per_mm: e_axial,
        v: v_axial,
    };
    // every path's moves depend on its points alone: planned on all threads a chunk of paths
    // at a time (the moves of a few paths in memory at once), pushed in order
    for (ci, chunk) in plan.chunks(AXIAL_PATHS_PER_CHUNK).enumerate() {
        let runs = crate::par::map_ordered(chunk, 0, |entry| {
            let pts = path_points(entry);
            let run = feed.moves(&pts);
            (pts.first().copied(), run)
        });
        for (k, (entry, (o0, run))) in chunk.iter().zip(runs).enumerate() {
            let i = ci * AXIAL_PATHS_PER_CHUNK + k;
            let &(li, j, _, reverse) = entry;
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
            let Some(o0) = o0 else {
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
            let z = match transitions.get(i) {
                Some(&Some((from, z))) if same_axes(&from, &b.pos) => z,
                _ => clear.transition_z(&b.kin, b.pos, (o0.a_deg, o0.c_deg), &first),
            };
            let safe = z.min(axial_safe_z).max(b.pos.z);
            b.lift_to(safe, "lift before turning A and C")?;
            b.rotate(o0.a_deg, o0.c_deg, "A/C turn to the path start")?;
            b.travel_xy(first.x, first.y, "travel over the path start")?;
            b.lift_to(first.z, "descent to the path start")?;
            b.unretract()?;
            b.push_axial(&run)?;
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

/// The support phase's moves (planar and tilted support layers, the table flat or turned to
/// each tilted layer) from `pos0`, over the pivot at the tilt's safe height, and their stats.
fn support_phase<'a>(
    toolpath: &Toolpath,
    profile: &'a Profile,
    kin: &Kinematics,
    lift: nalgebra::Vector3<f64>,
    table_pts: &[nalgebra::Point3<f64>],
    pos0: Axes,
) -> Result<Builder<'a>, ProgramError> {
    let tilt = profile.process.tilt;
    let tilt_safe_z = pos0.z;
    let fil = profile.filament_area();
    let mut b = Builder {
        kin: kin.clone(),
        profile,
        items: Vec::new(),
        pos: pos0,
        retracted: false,
        stats: ProgramStats {
            tilt_safe_z,
            ..ProgramStats::default()
        },
    };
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
        // every point of the layer at its A and C: their sines and cosines once
        let pose = b.kin.pose(a_l, c_l);
        for lp in &layer.loops {
            b.stats.support_loops += 1;
            let ms: Vec<_> = lp
                .points
                .iter()
                .map(|p| b.kin.forward_at(&pose, &(p + lift)))
                .collect();
            let Some(first) = ms.first().copied() else {
                continue;
            };
            let d = ((b.pos.x - first.x).powi(2) + (b.pos.y - first.y).powi(2)).sqrt();
            if d > 1e-9 || (b.pos.z - first.z).abs() > 1e-9 {
                b.retract()?;
                // hop two layers above the loop start (or stay higher, e.g. right after
                // the start)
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
    Ok(b)
}

/// Plan entries per task of [`transitions_ahead`].
const TRANSITIONS_PER_TASK: usize = 16;

/// Axial paths planned at once by the parallel pass of [`build_program_with`] (their moves
/// are held until pushed).
const AXIAL_PATHS_PER_CHUNK: usize = 256;

/// [`Clearance::transition_z`] of every axial path after the first, from where the path
/// before it ends (its last point, where [`AxialFeed::moves`] leaves the machine) to the
/// path's start, computed ahead on all threads: each depends on the two paths alone, and the
/// transitions are a third of the machine stage on a solid rod (issue 12). `None` for the
/// first path and around empty ones. The build uses an answer only when the machine is where
/// it was predicted to be, bit for bit, and computes it in place otherwise, so the program is
/// the same either way.
fn transitions_ahead(
    plan: &[PlanEntry],
    path_points: &(dyn Fn(&PlanEntry) -> Vec<Oriented> + Sync),
    kin: &Kinematics,
    clear: &Clearance,
    lift: nalgebra::Vector3<f64>,
) -> Vec<Option<(Axes, f64)>> {
    let tasks: Vec<std::ops::Range<usize>> = (0..plan.len())
        .step_by(TRANSITIONS_PER_TASK)
        .map(|i| i..(i + TRANSITIONS_PER_TASK).min(plan.len()))
        .collect();
    crate::par::map_ordered(&tasks, 0, |r| {
        r.clone()
            .map(|i| {
                let prev = path_points(plan.get(i.checked_sub(1)?)?);
                let last = prev.last()?;
                let cur = path_points(&plan[i]);
                let o0 = cur.first()?;
                let end = kin.forward(&(last.tip + lift), last.a_deg, last.c_deg);
                let from = Axes {
                    x: end.x,
                    y: end.y,
                    z: end.z,
                    a: last.a_deg,
                    c: last.c_deg,
                };
                let first = kin.forward(&(o0.tip + lift), o0.a_deg, o0.c_deg);
                Some((
                    from,
                    clear.transition_z(kin, from, (o0.a_deg, o0.c_deg), &first),
                ))
            })
            .collect::<Vec<_>>()
    })
    .into_iter()
    .flatten()
    .collect()
}

/// The same machine position, bit for bit.
fn same_axes(a: &Axes, b: &Axes) -> bool {
    [a.x, a.y, a.z, a.a, a.c]
        .iter()
        .zip([b.x, b.y, b.z, b.a, b.c])
        .all(|(p, q)| p.to_bits() == q.to_bits())
}

mod axes;
mod builder;
mod error;
mod plan;
#[allow(unused_imports)]
use axes::*;
pub(crate) use builder::Builder;
#[allow(unused_imports)]
use builder::*;
pub use builder::{
    bead_area, COLLINEAR_MM, LEAN_SLACK_DEG, SUPPORT_CLEAR_LAYERS, TIP_TOLERANCE_MM,
};
pub use error::ProgramError;
#[allow(unused_imports)]
use error::*;
#[allow(unused_imports)]
use plan::*;

#[cfg(test)]
mod tests;
