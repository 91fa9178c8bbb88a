//! Replay and verification of G-code (`pipeslice check`).
//!
//! [`check`] replays a program with [`crate::gcode::parse`] and reports, each with its line:
//!
//! - **parse** problems (bad numbers, NaN/inf, unknown axis words; unsupported commands are
//!   warnings);
//! - **limit**: a move whose end lies outside `[limits]` (X Y Z of the tip, A, and C when
//!   bounded); moves are linear in X Y Z A C, so the ends are the extremes;
//! - extrusion while A or C turn is *not* a finding: axial paths turn A and C with the surface
//!   normal, and every move is replayed as Marlin interpolates it (X Y Z A C linearly together);
//! - **mode_slip**: filament deltas no sane move has — more than 5× the bead volume of the move
//!   plus 2 mm, more than 50 mm in one move, or a retraction during motion longer than
//!   max(2 × `retraction.length`, 2 mm) — the signature of absolute E values read under `M83`
//!   or relative ones under `M82`; a limit violation while `G91` is in force names the `G91`;
//! - **collision** of the print head with material already deposited, and **table_collision**
//!   with the table disc (see below), checked along every move, rotations included;
//!
//! - **support_gap**: a support layer that does not rest on the one below (see
//!   [`support_rest`]: a tip farther from the plane of the layer below, along its own layer's
//!   normal, than the thickness band allows; tilted support layers included);
//! - **support_overhang**: the printed support wall leaning off its layer's build direction by
//!   more than `process.support_overhang` (see [`overhang`]: measured from the G-code's
//!   surface beads, and with a model also against the model's wall);
//! - **deviation** (with a model mesh): a tip of the pipe's layers outside the model's surface by
//!   more than 0.1 mm + half a bead, or deeper inside than the header's `thinnest_wall_mm` field plus that
//!   tolerance; the support's tips below the base face (the `process.standoff` tube) are not
//!   judged;
//!
//! plus the estimated print time, the filament used (the high-water mark of E: see
//! [`PrintStats::filament_mm`]), its volume and mass, and with a model mesh the signed distance
//! of every extruding tip from the model's surface.
//!
//! ## Modules
//! | module | owns |
//! |---|---|
//! | `mod.rs` | [`CheckOptions`], [`check`]/[`check_with`]: the replay loop and the per-move checks (limits, mode slips) |
//! | `report` | [`CheckReport`], [`FindingKind`], [`PrintStats`], histograms; the table and the JSON |
//! | `time` | the time model: [`trapezoid_time`], [`estimate_time`] |
//! | `collide` | the head's solids, the material grid, the sweep against it and the table |
//! | `rest` | `support_gap`: each support layer on the one below |
//! | [`overhang`] | `support_overhang`: the support wall's lean, from the G-code and against a model |
//! | `model` | against a model mesh: `deviation`, the nozzle's lean and the tip speed over the part |
//!
//! The signed distance to the model is the kernel's [`MeshDistance`] (pipeslice-geom).
//!
//! ## Collision model
//! The head, in the nozzle-tip frame (tip at the origin, machine +Z up the nozzle): a cone frustum
//! from the flat of `head.nozzle_tip_diameter` at the tip to `head.nozzle_diameter` at
//! `head.nozzle_length`, the heater block box above it and the carriage box above that, both
//! centred on the nozzle axis. The material: the nozzle tip positions of every extruding move
//! (sampled every `process.path_width`), stored in the PART frame (inverse kinematics at the
//! move's A/C) and moved back through the forward kinematics at the current A/C — each sample
//! is the top of its bead. A sample hits the head when it lies inside a head solid grown by half a
//! bead width (the nozzle cone by half the width of the bead's flat top, (w − h)/2: the bead is
//! the rectangle with semicircular sides of the E rule, so only its flat top stands at the sample's
//! height, and a leaning nozzle sees the beads of the surface it prints on rise beside it) *and*
//! more than one layer height (the larger of `process.layer_height` and
//! `process.support_layer_height`) above the tip plane: the bead under the nozzle and the beads
//! beside it touch the nozzle by design and lie at or below the tip plane. Samples of the path
//! being printed within its last `nozzle_diameter/2 + path_width` mm are ignored. The table is the
//! disc `[table]` (top = table surface = part z 0, `thickness` below), a hit when any head solid
//! reaches more than 0.05 mm into it. Positions are checked every 0.5 mm of tip motion and every
//! 0.5 mm of motion of the farthest material point during rotations: along an extruding path
//! the motion is carried across its moves (a path of 1 mm moves is checked every 0.5 mm, not
//! three times per move) and its last move ends on a position; other moves in equal steps.
//! Samples live in a two-level grid (2 mm cells inside 8 mm cells, each with the bounding box
//! of its samples; within a cell, runs of up to 8 consecutive samples of one stretch of path
//! with theirs, and blocks of up to 8 consecutive runs with theirs), so a query only looks at
//! the few cells, blocks and runs near the head that reach above the tip plane. Each of them
//! also keeps how high its samples reach along the nozzle axis its first was laid down with,
//! which bounds their height along a nearby axis far more tightly than the box's tilted corner
//! (a slab, [`pipeslice_geom::slab`]): the beads below the tip and beside it on a curved layer
//! are passed over without looking at their runs. Two shortcuts decide "nothing here" faster
//! and hand every other position to that query, so the findings are the query's: consecutive
//! positions at bitwise the same A and C whose tips stay within 4 mm across and 0.01 mm along
//! the nozzle axis (a straight path, a support layer) test candidates gathered once per run
//! (the samples in each solid's box over the run's window, and the ones laid down during it);
//! and the cone
//! is first queried in three stacked slices, each as wide as the cone at its top, since its
//! whole box is as wide as its top down to the tip plane. The sweep, the
//! support overhang's G-code measure and the time estimate each run on their own thread beside
//! the other checks when [`crate::par::default_threads`] gives more than one, and with a model
//! the motion statistics beside the support overhang and the deviation (all three need the
//! nearest points first); the findings are merged as a sequential run would push them, so the
//! report is the same whatever `PIPESLICE_THREADS`.
//!
//! ## Time model
//! Marlin's planner without its look-ahead subtleties: each move is a trapezoid (accelerate,
//! cruise, decelerate). Its length is the X/Y/Z distance when X/Y/Z move, else the A/C angle,
//! else the filament length (Marlin's feed rule); its speed is `F` limited so that no axis
//! exceeds `[machine] max_feed`; its acceleration is the largest for which no axis exceeds
//! `[machine] max_accel` (Marlin's per-block rule; M204 print/travel accelerations are not in the
//! profile and not modelled). Junction speeds between consecutive linear moves follow Marlin's
//! junction deviation (0.013 mm, Marlin's default) with a backward and a forward pass; moves of
//! different kinds (linear / rotary-only / E-only), `G4`, `G28` and the program ends meet at zero
//! speed. `G4` dwell time is added; heating waits (M109/M190) are not.

use crate::gcode::parse::{self, FeedBasis, ParseIssueKind, Phase, Replay, ReplayKind, ReplayMove};
use crate::kinematics::{Axes, Kinematics};
use crate::mesh::Mesh;
use crate::profile::Profile;
use nalgebra::{Matrix3, Point3, Vector3};
use serde::Serialize;
use std::collections::BTreeMap;

pub mod overhang;
pub use overhang::SupportOverhang;

/// Tunables of [`check_with`].
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// Check collisions (the expensive part).
    pub collisions: bool,
    /// Ignore samples of the current path within this arc length behind the tip, mm;
    /// `None`: `head.nozzle_diameter / 2 + process.path_width`.
    pub ignore_recent_mm: Option<f64>,
    /// Spacing of collision queries along the motion, mm.
    pub sample_step_mm: f64,
    /// Findings kept per kind.
    pub max_findings_per_kind: usize,
    /// Marlin junction deviation, mm.
    pub junction_deviation_mm: f64,
    /// Feed assumed before the first `F`, mm/min (Marlin's default 1500).
    pub default_feed_mm_min: f64,
    /// Penetration into the table tolerated, mm.
    pub table_tolerance_mm: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            collisions: true,
            ignore_recent_mm: None,
            sample_step_mm: 0.5,
            max_findings_per_kind: 200,
            junction_deviation_mm: 0.013,
            default_feed_mm_min: 1500.0,
            table_tolerance_mm: 0.05,
        }
    }
}

impl CheckOptions {
    /// The pre-flight check's options (the slicer's, before writing): the default, keeping up
    /// to 100 000 findings of each kind so the preview can mark every one (the report's table
    /// lists the first few of each either way).
    pub fn preflight() -> Self {
        CheckOptions {
            max_findings_per_kind: 100_000,
            ..CheckOptions::default()
        }
    }
}

/// Checks a program with the default [`CheckOptions`].
pub fn check(text: &str, profile: &Profile, model: Option<&Mesh>) -> CheckReport {
    check_with(text, profile, model, &CheckOptions::default())
}

/// The model a program is checked against: the part mesh in the table frame and, when the
/// caller knows them (the mesh stage found them, [`crate::mesh::Part::end_face_faces`]), the
/// face indices of its two end faces; without them the support overhang's model measure finds
/// them itself ([`crate::mesh::end_faces_of`], a pass over the whole mesh).
#[derive(Clone, Copy)]
pub struct ModelRef<'a> {
    /// The model, table frame.
    pub mesh: &'a Mesh,
    /// Indices into `mesh.faces` of the two end faces, if known.
    pub end_faces: Option<[&'a [usize]; 2]>,
    /// `MeshDistance::new(mesh)`, if the caller built it already (the pipeline builds it beside
    /// the slicing stages).
    pub distance: Option<&'a MeshDistance>,
}

impl<'a> From<&'a Mesh> for ModelRef<'a> {
    fn from(mesh: &'a Mesh) -> Self {
        ModelRef {
            mesh,
            end_faces: None,
            distance: None,
        }
    }
}

/// Collects findings, keeping at most `cap` per kind.
struct Findings {
    cap: usize,
    counts: BTreeMap<FindingKind, usize>,
    list: Vec<Finding>,
}

impl Findings {
    fn new(cap: usize) -> Findings {
        Findings {
            cap,
            counts: BTreeMap::new(),
            list: Vec::new(),
        }
    }

    /// Appends the findings `other` collected (with the same cap) as if they had been pushed
    /// here after this one's: the same counts, and the same first `cap` findings of each kind
    /// in the same order.
    fn append(&mut self, other: Findings) {
        let mut seen: BTreeMap<FindingKind, usize> = BTreeMap::new();
        for x in other.list {
            let before = self.counts.get(&x.kind).copied().unwrap_or(0);
            let i = seen.entry(x.kind).or_insert(0);
            *i += 1;
            if before + *i <= self.cap {
                self.list.push(x);
            }
        }
        for (k, v) in other.counts {
            *self.counts.entry(k).or_insert(0) += v;
        }
    }

    fn push(&mut self, line: usize, kind: FindingKind, message: impl FnOnce() -> String) {
        let n = self.counts.entry(kind).or_insert(0);
        *n += 1;
        if *n <= self.cap {
            self.list.push(Finding {
                line,
                kind,
                message: message(),
            });
        }
    }
}

fn lerp_axes(a: &Axes, b: &Axes, t: f64) -> Axes {
    Axes {
        x: a.x + (b.x - a.x) * t,
        y: a.y + (b.y - a.y) * t,
        z: a.z + (b.z - a.z) * t,
        a: a.a + (b.a - a.a) * t,
        c: a.c + (b.c - a.c) * t,
    }
}

/// Checks a program (see the module docs).
pub fn check_with(
    text: &str,
    profile: &Profile,
    model: Option<&Mesh>,
    opts: &CheckOptions,
) -> CheckReport {
    check_model(text, profile, model.map(ModelRef::from), opts)
}

/// [`check_with`], the model given with its end faces when they are known ([`ModelRef`]).
pub fn check_model(
    text: &str,
    profile: &Profile,
    model: Option<ModelRef<'_>>,
    opts: &CheckOptions,
) -> CheckReport {
    // A model without its distance structure gets it built beside the parse (both need only
    // their input; the same structure either way).
    let missing = model.filter(|m| m.distance.is_none());
    let (built, replay) = crate::par::join(
        crate::par::default_threads() > 1 && missing.is_some(),
        || missing.map(|m| MeshDistance::with_threads(m.mesh, crate::par::default_threads())),
        || parse::parse(text),
    );
    let kin = Kinematics::from_config(&profile.kinematics);
    let cap = opts.max_findings_per_kind.max(1);
    let mut f = Findings::new(cap);
    for i in &replay.issues {
        let kind = if i.kind == ParseIssueKind::Unsupported {
            FindingKind::Unsupported
        } else {
            FindingKind::Parse
        };
        f.push(i.line, kind, || i.message.clone());
    }
    // The collision sweep (one pass in program order) runs on its own thread beside the other
    // checks when there are threads to spare. Each side collects its findings apart and they
    // are appended afterwards: no kind of finding comes from both sides, so every kind's count
    // and first `cap` findings, in push order, are those of a sequential run.
    let sweep = || {
        let mut fc = Findings::new(cap);
        let n = opts
            .collisions
            .then(|| collisions(&replay, profile, &kin, opts, &mut fc));
        (n, fc)
    };
    let others = || {
        // the support overhang's G-code measure and the time estimate need the replay alone:
        // each on a thread of its own beside the checks below when there are threads to spare
        // (the measure's findings are collected apart and appended where a sequential run
        // pushes them; the estimate has none)
        let measure = || overhang::gcode_measure(&replay, profile, &kin, cap);
        let time = || estimate_time(&replay, profile, opts);
        let spare = crate::par::default_threads() > 1;
        std::thread::scope(|s| {
            let measuring = spare.then(|| s.spawn(measure));
            let timing = spare.then(|| s.spawn(time));
            let mut fr = Findings::new(cap);
            let stats = per_move_checks(&replay, profile, &mut fr);
            support_rest(&replay, profile, &kin, &mut fr);
            let answers = model.and_then(|model| {
                let md = model.distance.or(built.as_ref())?;
                Some((md, Answers::of(&replay, &kin, profile, model, md)))
            });
            let queried = answers.as_ref().map(|(md, a)| a.queried(md));
            let gcode = match measuring {
                Some(h) => joined(h),
                None => measure(),
            };
            // the motion statistics (no findings) beside the measures that push findings
            let (motion, (support_overhang, deviation)) = crate::par::join(
                spare && queried.is_some(),
                || queried.as_ref().map(|q| motion(&replay, &kin, q, profile)),
                || {
                    let support_overhang = overhang::support_overhang(
                        &replay,
                        profile,
                        &kin,
                        queried.as_ref(),
                        gcode,
                        &mut fr,
                    );
                    let deviation = queried
                        .as_ref()
                        .map(|q| deviation(q.md, q.tips, q.nearest, profile, text, &mut fr));
                    (support_overhang, deviation)
                },
            );
            let t = match timing {
                Some(h) => joined(h),
                None => time(),
            };
            (stats, support_overhang, t, deviation, motion, fr)
        })
    };
    let ((swept, fc), ((mut stats, no_feed), support_overhang, t, deviation, motion, fr)) =
        crate::par::join(
            crate::par::default_threads() > 1 && opts.collisions,
            sweep,
            others,
        );
    f.append(fr);
    f.append(fc);
    if let Some((samples, queries)) = swept {
        stats.bead_samples = samples;
        stats.collision_queries = queries;
    }
    stats.time_s = t.total_s;
    stats.dwell_s = t.dwell_s;
    stats.support_time_s = t.support_s;
    stats.axial_time_s = t.axial_s;
    if let Some(line) = no_feed {
        let d = opts.default_feed_mm_min;
        f.push(line, FindingKind::NoFeed, || {
            format!("no F before this move: the time estimate assumes {d} mm/min; give every first move an F")
        });
    }
    let mut violations: Vec<Finding> = Vec::new();
    let mut warnings: Vec<Finding> = Vec::new();
    for x in f.list {
        if x.kind.is_violation() {
            violations.push(x);
        } else {
            warnings.push(x);
        }
    }
    violations.sort_by(|a, b| a.line.cmp(&b.line).then(a.kind.cmp(&b.kind)));
    warnings.sort_by(|a, b| a.line.cmp(&b.line).then(a.kind.cmp(&b.kind)));
    CheckReport {
        lines: replay.lines,
        move_count: replay.moves.len(),
        counts: f
            .counts
            .iter()
            .map(|(k, v)| (k.name().to_string(), *v))
            .collect(),
        violations,
        warnings,
        stats,
        deviation,
        motion,
        support_overhang,
    }
}

/// A scoped thread's answer, its panic propagated.
fn joined<T>(h: std::thread::ScopedJoinHandle<'_, T>) -> T {
    h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))
}

/// Every [`ReplayKind`], in discriminant order.
const KINDS: [ReplayKind; 5] = [
    ReplayKind::Travel,
    ReplayKind::Extrude,
    ReplayKind::Retract,
    ReplayKind::Unretract,
    ReplayKind::Rotate,
];

fn kind_name(k: ReplayKind) -> &'static str {
    match k {
        ReplayKind::Travel => "travel",
        ReplayKind::Extrude => "extrude",
        ReplayKind::Retract => "retract",
        ReplayKind::Unretract => "unretract",
        ReplayKind::Rotate => "rotate",
    }
}

/// Limits, turning extrusion, mode slips, totals; and where some move other than a turn of
/// A/C alone has no feed (the time estimate assumes one), the line of the first move without
/// a feed.
fn per_move_checks(
    replay: &Replay,
    profile: &Profile,
    f: &mut Findings,
) -> (PrintStats, Option<usize>) {
    let l = &profile.limits;
    let p = &profile.process;
    let area = profile.filament_area();
    let bead_per_mm = p.path_width * p.layer_height.max(p.support_layer_height) / area;
    let retract_max = (2.0 * profile.retraction.length).max(2.0);
    let mut st = PrintStats {
        tip_min: [f64::INFINITY; 3],
        tip_max: [f64::NEG_INFINITY; 3],
        a_range: [f64::INFINITY, f64::NEG_INFINITY],
        c_range: [f64::INFINITY, f64::NEG_INFINITY],
        ..PrintStats::default()
    };
    let mut last_g91: Option<usize> = None;
    let mut net_e = 0.0f64;
    let mut mode_iter = replay.modes.iter().peekable();
    // moves of each kind, by `ReplayKind` discriminant (a map entry per kind afterwards)
    let mut kinds = [0usize; KINDS.len()];
    let (mut first_feedless, mut feedless_not_turn) = (None, false);
    for m in &replay.moves {
        while let Some(mc) = mode_iter.peek() {
            if mc.line > m.line {
                break;
            }
            match mc.kind {
                parse::ModeKind::RelativePositions => last_g91 = Some(mc.line),
                parse::ModeKind::AbsolutePositions => last_g91 = None,
                _ => {}
            }
            mode_iter.next();
        }
        kinds[m.kind as usize] += 1;
        if m.feed.is_none() {
            first_feedless.get_or_insert(m.line);
            feedless_not_turn |= m.kind != ReplayKind::Rotate;
        }
        let t = &m.to;
        for (i, v) in [t.x, t.y, t.z].iter().enumerate() {
            st.tip_min[i] = st.tip_min[i].min(*v);
            st.tip_max[i] = st.tip_max[i].max(*v);
        }
        st.a_range = [st.a_range[0].min(t.a), st.a_range[1].max(t.a)];
        st.c_range = [st.c_range[0].min(t.c), st.c_range[1].max(t.c)];
        let len = m.xyz_length();
        match m.kind {
            ReplayKind::Extrude => st.extrude_mm += len,
            ReplayKind::Travel => st.travel_mm += len,
            _ => {}
        }
        net_e += m.e;
        st.filament_mm = st.filament_mm.max(net_e);
        // limits
        let mut out: Vec<String> = Vec::new();
        for (name, v, r) in [
            ("X", t.x, l.x),
            ("Y", t.y, l.y),
            ("Z", t.z, l.z),
            ("A", t.a, l.a),
        ] {
            if v < r[0] - 1e-6 || v > r[1] + 1e-6 {
                out.push(format!(
                    "{name} = {v:.3} outside limits.{} = [{}, {}]",
                    name.to_lowercase(),
                    r[0],
                    r[1]
                ));
            }
        }
        if let Some(r) = l.c {
            if t.c < r[0] - 1e-6 || t.c > r[1] + 1e-6 {
                out.push(format!(
                    "C = {:.3} outside limits.c = [{}, {}]",
                    t.c, r[0], r[1]
                ));
            }
        }
        if !out.is_empty() {
            let hint = match last_g91 {
                Some(g) if m.relative_xyz => format!(
                    "; G91 (relative positions) is in force since line {g}: a G90 is probably missing"
                ),
                _ => "; move the part (kinematics.pivot) or check the profile's limits".to_string(),
            };
            f.push(m.line, FindingKind::Limit, || {
                format!("{}{hint}", out.join(", "))
            });
        }
        // mode slips
        let mode = if m.relative_e {
            "relative (M83/G91)"
        } else {
            "absolute (M82)"
        };
        if m.e.abs() > 50.0 {
            f.push(m.line, FindingKind::ModeSlip, || {
                format!(
                    "E changes by {:.3} mm in one move under {mode} E: the E values do not match the E mode (M82 with running totals, M83 with per-move lengths; reset totals with G92 E0)",
                    m.e
                )
            });
        } else if m.kind == ReplayKind::Extrude && len > 0.0 && m.e > 5.0 * bead_per_mm * len + 2.0
        {
            f.push(m.line, FindingKind::ModeSlip, || {
                format!(
                    "feeds {:.3} mm of filament over {:.3} mm of path ({:.1}× a {}×{} mm bead) under {mode} E: check M82/M83 and G92 E0",
                    m.e,
                    len,
                    m.e / (bead_per_mm * len),
                    p.path_width,
                    p.layer_height
                )
            });
        } else if m.kind == ReplayKind::Retract && len > 0.0 && -m.e > retract_max {
            f.push(m.line, FindingKind::ModeSlip, || {
                format!(
                    "pulls back {:.3} mm of filament while moving under {mode} E: an E value went backwards; check M82/M83 and G92 E0",
                    -m.e
                )
            });
        }
    }
    for k in KINDS {
        if kinds[k as usize] > 0 {
            st.moves.insert(kind_name(k).to_string(), kinds[k as usize]);
        }
    }
    if replay.moves.is_empty() {
        st.tip_min = [0.0; 3];
        st.tip_max = [0.0; 3];
        st.a_range = [0.0; 2];
        st.c_range = [0.0; 2];
    }
    st.filament_cm3 = st.filament_mm * area / 1000.0;
    st.filament_g = st.filament_cm3 * profile.filament.density;
    (st, first_feedless.filter(|_| feedless_not_turn))
}

mod collide;
mod model;
mod report;
mod rest;
mod time;
#[allow(unused_imports)]
use collide::*;
#[allow(unused_imports)]
use model::*;
pub use model::{deviation_tolerance_mm, lean_per_move};
pub use pipeslice_geom::distance::{MeshDistance, Nearest};
#[allow(unused_imports)]
use report::*;
pub use report::{Bin, CheckReport, Deviation, Finding, FindingKind, Motion, PrintStats, RangeBin};
#[allow(unused_imports)]
use rest::*;
#[allow(unused_imports)]
use time::*;
pub use time::{estimate_time, trapezoid_time, TimeEstimate};

#[cfg(test)]
mod tests;
