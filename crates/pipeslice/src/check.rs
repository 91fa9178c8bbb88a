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
//! 0.5 mm of motion of the farthest material point during rotations. Samples live in a two-level
//! grid (2 mm cells inside 8 mm cells, each with the bounding box of its samples; within a cell,
//! runs of up to 8 consecutive samples of one stretch of path with theirs), so a query only looks
//! at the few cells and runs near the head that reach above the tip plane.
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
use pipeslice_geom::query::closest_on_triangle;
use serde::Serialize;
use std::collections::BTreeMap;

#[path = "check_overhang.rs"]
pub mod overhang;
pub use overhang::SupportOverhang;

/// What a finding is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FindingKind {
    /// A line that does not parse (violation).
    Parse,
    /// A position outside `[limits]` (violation).
    Limit,
    /// Implausible filament deltas: an E-mode slip (violation).
    ModeSlip,
    /// The head hits deposited material (violation).
    Collision,
    /// The head hits the table (violation).
    TableCollision,
    /// With a model: a tip of the pipe's layers outside the model's surface by more than the
    /// tolerance, or deeper inside it than its wall (violation).
    Deviation,
    /// A support layer that does not rest on the one below: a tip farther from the plane of the
    /// layer below (along its own layer's normal) than the band of `support_layer_height`
    /// allows, or nearer (violation).
    SupportGap,
    /// The support wall overhangs its layer by more than `process.support_overhang`
    /// ([`overhang`]; violation).
    SupportOverhang,
    /// A command the checker does not replay (warning).
    Unsupported,
    /// A move without any `F` so far (warning; Marlin's default feed is assumed).
    NoFeed,
}

impl FindingKind {
    /// True for kinds that make a program unfit to print.
    pub fn is_violation(self) -> bool {
        !matches!(self, FindingKind::Unsupported | FindingKind::NoFeed)
    }

    fn name(self) -> &'static str {
        match self {
            FindingKind::Parse => "parse",
            FindingKind::Limit => "limit",
            FindingKind::ModeSlip => "mode_slip",
            FindingKind::Collision => "collision",
            FindingKind::TableCollision => "table_collision",
            FindingKind::Deviation => "deviation",
            FindingKind::SupportGap => "support_gap",
            FindingKind::SupportOverhang => "support_overhang",
            FindingKind::Unsupported => "unsupported",
            FindingKind::NoFeed => "no_feed",
        }
    }
}

/// One finding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    /// 1-based line of the G-code.
    pub line: usize,
    /// What it is about.
    pub kind: FindingKind,
    /// What is wrong and how to fix it.
    pub message: String,
}

/// Totals of the print.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct PrintStats {
    /// Estimated print time (motion + dwells), s.
    pub time_s: f64,
    /// Of which dwells (`G4`), s.
    pub dwell_s: f64,
    /// Motion time of the support phase, s (0 without `;PHASE:` comments).
    pub support_time_s: f64,
    /// Motion time of the axial phase, s.
    pub axial_time_s: f64,
    /// Filament used, mm: the highest net E reached (the high-water mark of the feed), so a
    /// retraction still pending at the end is not subtracted (PrusaSlicer counts the same: net
    /// E plus the outstanding retraction). For pipeslice's G-code this is the sum of the
    /// extruding moves' E, the slicer's own `filament:` figure.
    pub filament_mm: f64,
    /// Filament volume, cm³.
    pub filament_cm3: f64,
    /// Filament mass, g (`filament.density`).
    pub filament_g: f64,
    /// Number of moves by kind.
    pub moves: BTreeMap<String, usize>,
    /// Tip path length of extruding moves, mm.
    pub extrude_mm: f64,
    /// Tip path length of travels, mm.
    pub travel_mm: f64,
    /// Lowest X Y Z of the tip, machine mm.
    pub tip_min: [f64; 3],
    /// Highest X Y Z of the tip, machine mm.
    pub tip_max: [f64; 3],
    /// A range, degrees.
    pub a_range: [f64; 2],
    /// C range, degrees.
    pub c_range: [f64; 2],
    /// Material samples (bead tops) used by the collision check.
    pub bead_samples: usize,
    /// Head positions checked for collisions.
    pub collision_queries: usize,
}

/// One histogram bin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bin {
    /// Lower edge, mm (−inf for the first; `null` in JSON).
    pub from_mm: f64,
    /// Upper edge, mm (+inf for the last; `null` in JSON).
    pub to_mm: f64,
    /// Tips in the bin.
    pub count: usize,
}

/// Distances of the extruding tips from the model's surface.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Deviation {
    /// Tips measured (ends of extruding moves and starts of paths).
    pub samples: usize,
    /// Signed: inside the model negative.
    pub min_mm: f64,
    /// Signed maximum.
    pub max_mm: f64,
    /// Mean of the signed distances.
    pub mean_mm: f64,
    /// Mean of the absolute distances.
    pub mean_abs_mm: f64,
    /// Largest absolute distance.
    pub max_abs_mm: f64,
    /// Line of the tip with the largest absolute distance.
    pub worst_line: usize,
    /// Histogram of the signed distances.
    pub histogram: Vec<Bin>,
}

/// One bin of a histogram of a quantity other than a distance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RangeBin {
    /// Lower edge (inclusive).
    pub from: f64,
    /// Upper edge (exclusive; +inf for the last, `null` in JSON).
    pub to: f64,
    /// Moves in the bin.
    pub count: usize,
}

/// How the nozzle meets the model along the axial paths (with `--model`): the lean of the
/// nozzle axis off the model's surface normal at the end of every extruding axial move, and the
/// tip's speed over the part in every such move as Marlin runs it (F for X/Y/Z, each axis within
/// `machine.max_feed`), relative to `speed.axial`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Motion {
    /// Extruding axial moves measured.
    pub moves: usize,
    /// Largest lean, degrees.
    pub lean_max_deg: f64,
    /// 99th percentile of the lean, degrees.
    pub lean_p99_deg: f64,
    /// Histogram of the lean, degrees.
    pub lean_histogram: Vec<RangeBin>,
    /// Share of the axial length printed within ±5 % of `speed.axial`.
    pub speed_ok_share: f64,
    /// Histogram of tip speed ÷ `speed.axial`, weighted by moves.
    pub speed_histogram: Vec<RangeBin>,
}

/// The result of [`check`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckReport {
    /// Lines in the program.
    pub lines: usize,
    /// Moves replayed.
    pub move_count: usize,
    /// Total findings per kind (the lists below keep at most
    /// [`CheckOptions::max_findings_per_kind`] of each).
    pub counts: BTreeMap<String, usize>,
    /// Violations, in line order.
    pub violations: Vec<Finding>,
    /// Warnings, in line order.
    pub warnings: Vec<Finding>,
    /// Totals.
    pub stats: PrintStats,
    /// Tip-to-model distances, when a model was given.
    pub deviation: Option<Deviation>,
    /// Lean and tip speed of the axial paths against the model, when a model was given.
    pub motion: Option<Motion>,
    /// The support wall's overhang off its layers' build directions, when the G-code has
    /// support layers.
    pub support_overhang: Option<SupportOverhang>,
}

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

impl CheckReport {
    /// Lines of the violations, sorted, each once (the preview's red marks).
    pub fn violation_lines(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.violations.iter().map(|f| f.line).collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// No violation (warnings allowed).
    pub fn is_clean(&self) -> bool {
        self.violations.is_empty()
    }

    /// All violations found, including those beyond the
    /// [`CheckOptions::max_findings_per_kind`] kept in [`CheckReport::violations`].
    pub fn violation_count(&self) -> usize {
        self.counts
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "unsupported" | "no_feed"))
            .map(|(_, n)| *n)
            .sum()
    }

    /// A human-readable table.
    pub fn to_table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let st = &self.stats;
        let _ = writeln!(
            s,
            "pipeslice check: {} lines, {} moves",
            self.lines, self.move_count
        );
        let _ = writeln!(s, "{:-<72}", "");
        let t = st.time_s;
        let _ = writeln!(
            s,
            "{:<26}{} ({:.0} s; support {:.0} s, axial {:.0} s, dwell {:.0} s)",
            "estimated time",
            hms(t),
            t,
            st.support_time_s,
            st.axial_time_s,
            st.dwell_s
        );
        let _ = writeln!(
            s,
            "{:<26}{:.1} mm = {:.2} cm³ = {:.2} g",
            "filament", st.filament_mm, st.filament_cm3, st.filament_g
        );
        let _ = writeln!(
            s,
            "{:<26}extrude {:.1} mm, travel {:.1} mm",
            "tip path", st.extrude_mm, st.travel_mm
        );
        let kinds: Vec<String> = st.moves.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(s, "{:<26}{}", "moves", kinds.join(", "));
        let _ = writeln!(
            s,
            "{:<26}X {:.2}..{:.2}  Y {:.2}..{:.2}  Z {:.2}..{:.2}",
            "tip range (machine)",
            st.tip_min[0],
            st.tip_max[0],
            st.tip_min[1],
            st.tip_max[1],
            st.tip_min[2],
            st.tip_max[2]
        );
        let _ = writeln!(
            s,
            "{:<26}A {:.2}..{:.2}  C {:.2}..{:.2}",
            "rotary range", st.a_range[0], st.a_range[1], st.c_range[0], st.c_range[1]
        );
        let _ = writeln!(
            s,
            "{:<26}{} bead samples, {} head positions",
            "collision check", st.bead_samples, st.collision_queries
        );
        if let Some(d) = &self.deviation {
            let _ = writeln!(
                s,
                "{:<26}{} tips: min {:+.3} max {:+.3} mean {:+.3} mean|d| {:.3} mm (worst line {})",
                "distance to model",
                d.samples,
                d.min_mm,
                d.max_mm,
                d.mean_mm,
                d.mean_abs_mm,
                d.worst_line
            );
            for b in &d.histogram {
                if b.count > 0 {
                    let bar =
                        "#".repeat(
                            ((b.count as f64 / d.samples.max(1) as f64) * 40.0).ceil() as usize
                        );
                    let _ = writeln!(
                        s,
                        "{:<26}[{:>6} , {:>6}) {:>8} {bar}",
                        "",
                        edge(b.from_mm),
                        edge(b.to_mm),
                        b.count
                    );
                }
            }
        }
        if let Some(o) = &self.support_overhang {
            let _ = writeln!(
                s,
                "{:<26}{} surface tips: worst {:.1}° (line {}), limit {}° (process.support_overhang)",
                "support overhang",
                o.tips,
                o.worst_deg,
                o.worst_line,
                o.limit_deg
            );
            if let (Some(n), Some(w), Some(l)) =
                (o.model_tips, o.model_worst_deg, o.model_worst_line)
            {
                let _ = writeln!(
                    s,
                    "{:<26}{n} tips against the model's wall: worst {w:.1}° (line {l})",
                    ""
                );
            }
        }
        if let Some(mo) = &self.motion {
            let _ = writeln!(
                s,
                "{:<26}{} axial moves: lean off the model's normal max {:.2}°, p99 {:.2}°",
                "nozzle lean", mo.moves, mo.lean_max_deg, mo.lean_p99_deg
            );
            let total = mo.moves.max(1) as f64;
            let bars = |s: &mut String, h: &[RangeBin], unit: &str| {
                for b in h.iter().filter(|b| b.count > 0) {
                    let bar = "#".repeat(((b.count as f64 / total) * 40.0).ceil() as usize);
                    let _ = writeln!(
                        s,
                        "{:<26}[{:>6} , {:>6}){unit} {:>8} {bar}",
                        "",
                        edge(b.from),
                        edge(b.to),
                        b.count
                    );
                }
            };
            bars(&mut s, &mo.lean_histogram, "°");
            let _ = writeln!(
                s,
                "{:<26}{:.1} % of the axial length within ±5 % of speed.axial; tip speed ÷ speed.axial:",
                "tip speed over the part",
                100.0 * mo.speed_ok_share
            );
            bars(&mut s, &mo.speed_histogram, "");
        }
        let _ = writeln!(s, "{:-<72}", "");
        if self.counts.is_empty() {
            let _ = writeln!(s, "no findings: CLEAN");
        } else {
            let _ = writeln!(s, "{:<24}{:>8}  first line", "finding", "count");
            for (k, n) in &self.counts {
                let first = self
                    .violations
                    .iter()
                    .chain(self.warnings.iter())
                    .filter(|f| f.kind.name() == k)
                    .map(|f| f.line)
                    .min()
                    .unwrap_or(0);
                let _ = writeln!(s, "{k:<24}{n:>8}  {first}");
            }
            let _ = writeln!(s, "{:-<72}", "");
            for (title, list) in [
                ("VIOLATIONS", &self.violations),
                ("warnings", &self.warnings),
            ] {
                if list.is_empty() {
                    continue;
                }
                let _ = writeln!(s, "{title} (first {SHOWN} of each kind):");
                let mut shown: BTreeMap<FindingKind, usize> = BTreeMap::new();
                for f in list.iter() {
                    let n = shown.entry(f.kind).or_insert(0);
                    *n += 1;
                    if *n <= SHOWN {
                        let _ = writeln!(
                            s,
                            "  line {:>7}  {:<22} {}",
                            f.line,
                            f.kind.name(),
                            f.message
                        );
                    }
                }
                for (k, n) in &shown {
                    let total = self.counts.get(k.name()).copied().unwrap_or(*n);
                    if total > SHOWN {
                        let _ = writeln!(s, "  … {} more {} (see --json)", total - SHOWN, k.name());
                    }
                }
            }
            let _ = writeln!(
                s,
                "{}",
                if self.is_clean() {
                    "CLEAN (warnings only)"
                } else {
                    "NOT CLEAN"
                }
            );
        }
        s
    }

    /// The report as JSON (keys in declaration order, maps sorted).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}

/// Findings of each kind listed by [`CheckReport::to_table`].
const SHOWN: usize = 10;

fn edge(v: f64) -> String {
    if v.is_infinite() {
        if v > 0.0 {
            "+inf".into()
        } else {
            "-inf".into()
        }
    } else {
        format!("{v:+.2}")
    }
}

fn hms(t: f64) -> String {
    let t = t.max(0.0).round() as u64;
    format!("{}h{:02}m{:02}s", t / 3600, (t / 60) % 60, t % 60)
}

/// Checks a program with the default [`CheckOptions`].
pub fn check(text: &str, profile: &Profile, model: Option<&Mesh>) -> CheckReport {
    check_with(text, profile, model, &CheckOptions::default())
}

/// Collects findings, keeping at most `cap` per kind.
struct Findings {
    cap: usize,
    counts: BTreeMap<FindingKind, usize>,
    list: Vec<Finding>,
}

impl Findings {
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
    let replay = parse::parse(text);
    let kin = Kinematics::from_config(&profile.kinematics);
    let mut f = Findings {
        cap: opts.max_findings_per_kind.max(1),
        counts: BTreeMap::new(),
        list: Vec::new(),
    };
    for i in &replay.issues {
        let kind = if i.kind == ParseIssueKind::Unsupported {
            FindingKind::Unsupported
        } else {
            FindingKind::Parse
        };
        f.push(i.line, kind, || i.message.clone());
    }
    let stats_partial = per_move_checks(&replay, profile, &mut f);
    support_rest(&replay, profile, &kin, &mut f);
    let support_overhang = overhang::support_overhang(&replay, profile, &kin, model, &mut f);
    let mut stats = stats_partial;
    if opts.collisions {
        let (samples, queries) = collisions(&replay, profile, &kin, opts, &mut f);
        stats.bead_samples = samples;
        stats.collision_queries = queries;
    }
    let t = estimate_time(&replay, profile, opts);
    stats.time_s = t.total_s;
    stats.dwell_s = t.dwell_s;
    stats.support_time_s = t.support_s;
    stats.axial_time_s = t.axial_s;
    if replay
        .moves
        .iter()
        .any(|m| m.feed.is_none() && m.kind != ReplayKind::Rotate)
    {
        if let Some(m) = replay.moves.iter().find(|m| m.feed.is_none()) {
            let d = opts.default_feed_mm_min;
            f.push(m.line, FindingKind::NoFeed, || {
                format!("no F before this move: the time estimate assumes {d} mm/min; give every first move an F")
            });
        }
    }
    let (deviation, motion) = match model {
        Some(mesh) => {
            let md = MeshDistance::new(mesh);
            let tips = extruding_tips(&replay, &kin);
            let nearest = nearest_all(&md, &tips);
            (
                Some(deviation(&md, &tips, &nearest, profile, text, &mut f)),
                Some(motion(&replay, &kin, &md, &tips, &nearest, profile)),
            )
        }
        None => (None, None),
    };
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

/// Each support layer rests on the one below: the layer's plane is recovered from its moves (the
/// tips of its extruding moves, A and C fixed during a layer; its normal is the nozzle axis in
/// the table frame), and every extruding tip of the next layer must lie, along that layer's own
/// normal, within [`crate::slicing::SUPPORT_BAND`] × `support_layer_height` (± 0.005 mm for the
/// G-code's rounding) of the plane below — the table for the first layer. A layer is the run of
/// moves under one `;LAYER:` number of the support phase; G-code without them is not judged.
fn support_rest(replay: &Replay, profile: &Profile, kin: &Kinematics, f: &mut Findings) {
    let hs = profile.process.support_layer_height;
    let band = crate::slicing::SUPPORT_BAND;
    let tol = 0.005;
    let (lo, hi) = (band[0] * hs - tol, band[1] * hs + tol);
    // (layer number, a point of its plane, its normal)
    let mut below: (Option<u32>, Point3<f64>, Vector3<f64>) =
        (None, Point3::origin(), Vector3::z());
    let mut current: Option<(u32, Point3<f64>, Vector3<f64>)> = None;
    for m in &replay.moves {
        if m.phase != Phase::Support || m.kind != ReplayKind::Extrude || m.xyz_length() <= 0.0 {
            continue;
        }
        let Some(layer) = m.layer else { continue };
        let p = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
        let n = kin.inverse_dir(&Vector3::z(), m.to.a, m.to.c);
        match current {
            Some((l, _, _)) if l == layer => {}
            _ => {
                if let Some((l, o, nn)) = current {
                    below = (Some(l), o, nn);
                }
                current = Some((layer, p, n));
            }
        }
        let denom = n.dot(&below.2);
        let t = if denom > 1e-9 {
            (p - below.1).dot(&below.2) / denom
        } else {
            f64::INFINITY
        };
        if !(lo..=hi).contains(&t) {
            f.push(m.line, FindingKind::SupportGap, || {
                let on = match below.0 {
                    Some(l) => format!("the plane of support layer {l}"),
                    None => "the table".to_string(),
                };
                format!(
                    "support layer {layer}: this tip lies {t:.3} mm from {on} along the layer's \
                     normal, outside {lo:.3}–{hi:.3} mm ({}–{} × process.support_layer_height): \
                     the layer {}; re-slice the model with this profile",
                    band[0],
                    band[1],
                    if t > hi {
                        "would be laid into the air"
                    } else {
                        "would dig into the one below"
                    }
                )
            });
        }
    }
}

const LEAN_EDGES: [f64; 10] = [0.0, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 90.0];
const SPEED_EDGES: [f64; 9] = [0.0, 0.5, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 2.0];

fn range_histogram(values: &[f64], edges: &[f64]) -> Vec<RangeBin> {
    edges
        .iter()
        .enumerate()
        .map(|(i, &from)| {
            let to = edges.get(i + 1).copied().unwrap_or(f64::INFINITY);
            RangeBin {
                from,
                to,
                count: values.iter().filter(|v| **v >= from && **v < to).count(),
            }
        })
        .collect()
}

/// Lean and tip speed of the extruding moves of the axial phase (see [`Motion`]).
/// Lean and tip speed of the axial moves; the surface normal at each move's end is taken from
/// `nearest`, the answers for `tips` (whose end tip of a move is the point the lean is
/// measured at).
fn motion(
    replay: &Replay,
    kin: &Kinematics,
    md: &MeshDistance,
    tips: &Tips,
    nearest: &[Option<Nearest>],
    profile: &Profile,
) -> Motion {
    let mf = profile.machine.max_feed;
    let v_axial = profile.speed.axial;
    let mut leans = Vec::new();
    let mut speeds = Vec::new();
    let (mut ok_mm, mut total_mm) = (0.0, 0.0);
    for (i, m) in replay.moves.iter().enumerate() {
        if m.kind != ReplayKind::Extrude || m.phase != Phase::Axial || m.xyz_length() <= 0.0 {
            continue;
        }
        let p0 = kin.inverse(&m.from.xyz(), m.from.a, m.from.c);
        // the move's end tip, as `extruding_tips` computed it
        let end = tips.end_of_move[i];
        let p1 = tips.tips[end].0;
        let axis = kin.inverse_dir(&Vector3::z(), m.to.a, m.to.c);
        if let Some(n) = nearest[end].and_then(|near| md.normal_at(near)) {
            leans.push(axis.dot(&n).clamp(-1.0, 1.0).acos().to_degrees());
        }
        let part_len = (p1 - p0).norm();
        let d = [
            m.to.x - m.from.x,
            m.to.y - m.from.y,
            m.to.z - m.from.z,
            m.to.a - m.from.a,
            m.to.c - m.from.c,
            m.e,
        ];
        let f = m.feed.unwrap_or(1500.0) / 60.0;
        let mut t = if f > 0.0 { m.xyz_length() / f } else { 0.0 };
        for (di, lim) in d.iter().zip(mf) {
            if lim > 0.0 {
                t = t.max(di.abs() / lim);
            }
        }
        if t > 0.0 && v_axial > 0.0 {
            let r = part_len / t / v_axial;
            speeds.push(r);
            total_mm += part_len;
            if (r - 1.0).abs() <= 0.05 {
                ok_mm += part_len;
            }
        }
    }
    let mut sorted = leans.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        if sorted.is_empty() {
            0.0
        } else {
            sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)]
        }
    };
    Motion {
        moves: speeds.len().max(leans.len()),
        lean_max_deg: sorted.last().copied().unwrap_or(0.0),
        lean_p99_deg: pct(0.99),
        lean_histogram: range_histogram(&leans, &LEAN_EDGES),
        speed_ok_share: if total_mm > 0.0 {
            ok_mm / total_mm
        } else {
            1.0
        },
        speed_histogram: range_histogram(&speeds, &SPEED_EDGES),
    }
}

fn kind_name(k: ReplayKind) -> &'static str {
    match k {
        ReplayKind::Travel => "travel",
        ReplayKind::Extrude => "extrude",
        ReplayKind::Retract => "retract",
        ReplayKind::Unretract => "unretract",
        ReplayKind::Rotate => "rotate",
    }
}

/// Limits, turning extrusion, mode slips, totals.
fn per_move_checks(replay: &Replay, profile: &Profile, f: &mut Findings) -> PrintStats {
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
        *st.moves.entry(kind_name(m.kind).to_string()).or_insert(0) += 1;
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
    if replay.moves.is_empty() {
        st.tip_min = [0.0; 3];
        st.tip_max = [0.0; 3];
        st.a_range = [0.0; 2];
        st.c_range = [0.0; 2];
    }
    st.filament_cm3 = st.filament_mm * area / 1000.0;
    st.filament_g = st.filament_cm3 * profile.filament.density;
    st
}

// ---------------------------------------------------------------------------------------------
// Time estimate

/// Result of [`estimate_time`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimeEstimate {
    /// Motion + dwells, s.
    pub total_s: f64,
    /// Dwells, s.
    pub dwell_s: f64,
    /// Motion of `;PHASE:support` moves, s.
    pub support_s: f64,
    /// Motion of `;PHASE:axial` moves, s.
    pub axial_s: f64,
}

struct Block {
    len: f64,
    v_nom: f64,
    accel: f64,
    unit: Option<Vector3<f64>>,
    /// Max entry speed from the junction with the previous block.
    v_junction: f64,
    phase: Phase,
}

/// Duration of a trapezoid of length `len` from `v0` to `v1` with cruise `vmax`, accel `a`.
pub fn trapezoid_time(len: f64, v0: f64, v1: f64, vmax: f64, a: f64) -> f64 {
    if len <= 0.0 || vmax <= 0.0 {
        return 0.0;
    }
    if a <= 0.0 || !a.is_finite() {
        return len / vmax;
    }
    let v0 = v0.min(vmax);
    let v1 = v1.min(vmax);
    let d_acc = (vmax * vmax - v0 * v0) / (2.0 * a);
    let d_dec = (vmax * vmax - v1 * v1) / (2.0 * a);
    if d_acc + d_dec <= len {
        (vmax - v0) / a + (vmax - v1) / a + (len - d_acc - d_dec) / vmax
    } else {
        let vp = ((2.0 * a * len + v0 * v0 + v1 * v1) / 2.0)
            .sqrt()
            .max(v0.max(v1));
        (vp - v0) / a + (vp - v1) / a
    }
}

/// Estimated print time (see the module docs for the model).
pub fn estimate_time(replay: &Replay, profile: &Profile, opts: &CheckOptions) -> TimeEstimate {
    let mf = profile.machine.max_feed;
    let ma = profile.machine.max_accel;
    // Lines where the planner empties (dwell, homing).
    let mut stops: Vec<usize> = replay.dwells.iter().map(|d| d.line).collect();
    stops.extend(
        replay
            .modes
            .iter()
            .filter(|m| m.kind == parse::ModeKind::Home)
            .map(|m| m.line),
    );
    stops.sort_unstable();
    let mut blocks: Vec<Block> = Vec::with_capacity(replay.moves.len());
    let mut stop_i = 0;
    let mut prev_line = 0;
    for m in &replay.moves {
        let mut stopped = false;
        while stop_i < stops.len() && stops[stop_i] <= m.line {
            if stops[stop_i] > prev_line {
                stopped = true;
            }
            stop_i += 1;
        }
        prev_line = m.line;
        let d = [
            m.to.x - m.from.x,
            m.to.y - m.from.y,
            m.to.z - m.from.z,
            m.to.a - m.from.a,
            m.to.c - m.from.c,
            m.e,
        ];
        let (len, unit) = match m.basis {
            FeedBasis::Linear => {
                let v = Vector3::new(d[0], d[1], d[2]);
                let n = v.norm();
                (n, Some(v / n))
            }
            FeedBasis::Rotary => ((d[3] * d[3] + d[4] * d[4]).sqrt(), None),
            FeedBasis::Filament => (d[5].abs(), None),
        };
        if len.is_nan() || len <= 0.0 || !len.is_finite() {
            continue;
        }
        let mut v = m.feed.unwrap_or(opts.default_feed_mm_min) / 60.0;
        let mut a = f64::INFINITY;
        for i in 0..6 {
            let di = d[i].abs();
            if di > 1e-12 {
                v = v.min(mf[i] * len / di);
                a = a.min(ma[i] * len / di);
            }
        }
        let prev = blocks.last();
        let v_junction = match (prev, unit, stopped) {
            (Some(p), Some(u), false) => match p.unit {
                Some(pu) => {
                    let cos_theta = -pu.dot(&u);
                    let vj = if cos_theta > 0.999_999 {
                        0.0
                    } else if cos_theta < -0.999_999 {
                        f64::INFINITY
                    } else {
                        let sin_half = (0.5 * (1.0 - cos_theta)).sqrt();
                        (a * opts.junction_deviation_mm * sin_half / (1.0 - sin_half)).sqrt()
                    };
                    vj.min(v).min(p.v_nom)
                }
                None => 0.0,
            },
            _ => 0.0,
        };
        blocks.push(Block {
            len,
            v_nom: v,
            accel: a,
            unit,
            v_junction,
            phase: m.phase,
        });
    }
    let n = blocks.len();
    // entry[i]: speed at the start of block i; entry[n] = 0.
    let mut entry = vec![0.0; n + 1];
    for i in 0..n {
        entry[i] = blocks[i].v_junction;
    }
    for i in (0..n).rev() {
        let b = &blocks[i];
        let reach = (entry[i + 1] * entry[i + 1] + 2.0 * b.accel * b.len).sqrt();
        entry[i] = entry[i].min(reach);
    }
    for i in 0..n {
        let b = &blocks[i];
        let reach = (entry[i] * entry[i] + 2.0 * b.accel * b.len).sqrt();
        entry[i + 1] = entry[i + 1].min(reach);
    }
    let mut est = TimeEstimate::default();
    for (i, b) in blocks.iter().enumerate() {
        let t = trapezoid_time(b.len, entry[i], entry[i + 1], b.v_nom, b.accel);
        est.total_s += t;
        match b.phase {
            Phase::Support => est.support_s += t,
            Phase::Axial => est.axial_s += t,
            _ => {}
        }
    }
    est.dwell_s = replay.dwells.iter().map(|d| d.seconds).sum::<f64>() + 0.0;
    est.total_s += est.dwell_s;
    est
}

// ---------------------------------------------------------------------------------------------
// Head geometry

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Solid {
    Cone,
    Block,
    Carriage,
}

impl Solid {
    fn name(self) -> &'static str {
        match self {
            Solid::Cone => "nozzle cone",
            Solid::Block => "heater block",
            Solid::Carriage => "carriage",
        }
    }
}

/// A convex solid: which part of the head, vertices, edges (tip frame).
type Polytope = (Solid, Vec<Vector3<f64>>, Vec<(usize, usize)>);

/// The head in the tip frame, its solids grown for the check.
struct HeadGeom {
    head: crate::profile::Head,
    /// Growth of every solid (half a bead width), mm.
    grow: f64,
    /// Growth of the nozzle cone: half the width of the bead's flat top, (w − h)/2, mm.
    grow_cone: f64,
    /// Material must be more than this above the tip plane, mm.
    above: f64,
}

impl HeadGeom {
    fn from_profile(p: &Profile) -> HeadGeom {
        HeadGeom {
            head: p.head.clone(),
            grow: 0.5 * p.process.path_width,
            grow_cone: 0.5
                * (p.process.path_width
                    - p.process.layer_height.min(p.process.support_layer_height))
                .max(0.0),
            above: p.process.layer_height.max(p.process.support_layer_height),
        }
    }

    /// Bounding box of a solid (grown, above the tip plane), tip frame.
    fn bbox(&self, s: Solid) -> (Vector3<f64>, Vector3<f64>) {
        let g = self.grow;
        let h = &self.head;
        let (hx, hy, z0, z1) = match s {
            Solid::Cone => {
                let r = 0.5 * h.nozzle_tip_diameter.max(h.nozzle_diameter) + g;
                (r, r, 0.0, h.nozzle_length)
            }
            Solid::Block => {
                let (z0, z1) = h.block_z();
                (
                    0.5 * h.heater_block[0] + g,
                    0.5 * h.heater_block[1] + g,
                    z0 - g,
                    z1,
                )
            }
            Solid::Carriage => {
                let (z0, z1) = h.carriage_z();
                (
                    0.5 * h.carriage[0] + g,
                    0.5 * h.carriage[1] + g,
                    z0 - g,
                    z1 + g,
                )
            }
        };
        (
            Vector3::new(-hx, -hy, z0.max(self.above)),
            Vector3::new(hx, hy, z1.max(self.above)),
        )
    }

    /// Whether a tip-frame point is inside a (grown) solid and above the tip plane.
    fn contains(&self, s: Solid, q: &Vector3<f64>) -> bool {
        if q.z <= self.above {
            return false;
        }
        let (lo, hi) = self.bbox(s);
        if q.x < lo.x || q.x > hi.x || q.y < lo.y || q.y > hi.y || q.z < lo.z || q.z > hi.z {
            return false;
        }
        match s {
            Solid::Cone => {
                let r = self.head.cone_radius_at(q.z) + self.grow_cone;
                q.x * q.x + q.y * q.y <= r * r
            }
            _ => true,
        }
    }

    /// The solids as convex polytopes (vertices, edges), tip frame, not grown: for the table.
    fn polytopes(&self) -> Vec<Polytope> {
        let n = 16;
        let k = 1.0 / (std::f64::consts::PI / n as f64).cos();
        let mut cone = Vec::with_capacity(2 * n);
        let h = &self.head;
        let len = h.nozzle_length;
        for (z, r) in [
            (0.0, h.cone_radius_at(0.0) * k),
            (len, h.cone_radius_at(len) * k),
        ] {
            for i in 0..n {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                cone.push(Vector3::new(r * t.cos(), r * t.sin(), z));
            }
        }
        let prism_edges = |n: usize| {
            let mut e = Vec::new();
            for i in 0..n {
                e.push((i, (i + 1) % n));
                e.push((n + i, n + (i + 1) % n));
                e.push((i, n + i));
            }
            e
        };
        let bx = |s: [f64; 3], z0: f64| {
            let (hx, hy) = (0.5 * s[0], 0.5 * s[1]);
            let mut v = Vec::new();
            for z in [z0, z0 + s[2]] {
                for (x, y) in [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)] {
                    v.push(Vector3::new(x, y, z));
                }
            }
            v
        };
        vec![
            (Solid::Cone, cone, prism_edges(n)),
            (
                Solid::Block,
                bx(h.heater_block, h.block_z().0),
                prism_edges(4),
            ),
            (
                Solid::Carriage,
                bx(h.carriage, h.carriage_z().0),
                prism_edges(4),
            ),
        ]
    }
}

// ---------------------------------------------------------------------------------------------
// Material store: a two-level grid in the part frame.

const COARSE: usize = 4;

/// Samples per run: consecutive samples of one cell (a short stretch of one path) share a
/// bounding box, so a query skips a run of beads lying beside or below the tip without testing
/// each sample.
const RUN: usize = 8;

struct Material {
    origin: Vector3<f64>,
    cell: f64,
    dims: [usize; 3],
    cdims: [usize; 3],
    pts: Vec<Vector3<f64>>,
    path: Vec<u32>,
    s: Vec<f64>,
    line: Vec<usize>,
    cells: Vec<Vec<u32>>,
    /// Per cell, its runs in order: (end in `cells[i]`, bounds of the run's samples). A run is
    /// up to [`RUN`] consecutive samples (indices n, n+1, …), so the runs keep the cell's order.
    runs: Vec<Vec<(u32, [f64; 6])>>,
    bounds: Vec<[f64; 6]>,
    cbounds: Vec<[f64; 6]>,
    ccount: Vec<u32>,
}

const EMPTY_BOUNDS: [f64; 6] = [
    f64::INFINITY,
    f64::INFINITY,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
];

fn grow_bounds(b: &mut [f64; 6], p: &Vector3<f64>) {
    for k in 0..3 {
        b[k] = b[k].min(p[k]);
        b[k + 3] = b[k + 3].max(p[k]);
    }
}

impl Material {
    fn new(lo: Vector3<f64>, hi: Vector3<f64>) -> Material {
        let ext = hi - lo;
        let max_cells = 3.0e6;
        let mut cell = 2.0f64;
        let vol = (ext.x + 3.0 * cell) * (ext.y + 3.0 * cell) * (ext.z + 3.0 * cell);
        if vol / cell.powi(3) > max_cells {
            cell = (vol / max_cells).cbrt() * 1.01;
        }
        let origin = lo - Vector3::repeat(cell);
        let mut dims = [0usize; 3];
        let mut cdims = [0usize; 3];
        for k in 0..3 {
            let n = ((ext[k] + 2.0 * cell) / cell).ceil().max(1.0) as usize;
            // round up to a multiple of COARSE
            dims[k] = n.div_ceil(COARSE) * COARSE;
            cdims[k] = dims[k] / COARSE;
        }
        let nc = dims[0] * dims[1] * dims[2];
        let ncc = cdims[0] * cdims[1] * cdims[2];
        Material {
            origin,
            cell,
            dims,
            cdims,
            pts: Vec::new(),
            path: Vec::new(),
            s: Vec::new(),
            line: Vec::new(),
            cells: vec![Vec::new(); nc],
            runs: vec![Vec::new(); nc],
            bounds: vec![EMPTY_BOUNDS; nc],
            cbounds: vec![EMPTY_BOUNDS; ncc],
            ccount: vec![0; ncc],
        }
    }

    fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let v = ((p[k] - self.origin[k]) / self.cell).floor();
            c[k] = if v.is_finite() {
                (v.max(0.0) as usize).min(self.dims[k] - 1)
            } else {
                0
            };
        }
        c
    }

    fn insert(&mut self, p: Vector3<f64>, path: u32, s: f64, line: usize) {
        let c = self.cell_of(&p);
        let i = c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2]);
        let ci = c[0] / COARSE + self.cdims[0] * (c[1] / COARSE + self.cdims[1] * (c[2] / COARSE));
        let idx = self.pts.len() as u32;
        self.pts.push(p);
        self.path.push(path);
        self.s.push(s);
        self.line.push(line);
        let cell = &mut self.cells[i];
        let runs = &mut self.runs[i];
        let start = runs.len().checked_sub(2).map_or(0, |k| runs[k].0 as usize);
        let extend = match (cell.last(), runs.last()) {
            (Some(&last), Some(run)) => last + 1 == idx && run.0 as usize - start < RUN,
            _ => false,
        };
        cell.push(idx);
        match runs.last_mut() {
            Some(run) if extend => {
                run.0 += 1;
                grow_bounds(&mut run.1, &p);
            }
            _ => {
                let mut b = EMPTY_BOUNDS;
                grow_bounds(&mut b, &p);
                runs.push((cell.len() as u32, b));
            }
        }
        grow_bounds(&mut self.bounds[i], &p);
        grow_bounds(&mut self.cbounds[ci], &p);
        self.ccount[ci] += 1;
    }

    /// First sample passing `test` (which must only pass samples inside the tip-frame box
    /// [lo, hi]), with the head at part-frame tip `tp` and rotation `r` (part → machine
    /// directions). Samples are visited coarse cell by coarse cell, cell by cell (z, y, x) and in
    /// insertion order within a cell; cells and runs whose bounds cannot reach the box are
    /// skipped (conservatively: a run's test has a margin far above rounding, so a sample
    /// `test` would pass is never skipped).
    fn query(
        &self,
        lo: &Vector3<f64>,
        hi: &Vector3<f64>,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
        mut test: impl FnMut(&Vector3<f64>, usize) -> bool,
    ) -> Option<usize> {
        if self.pts.is_empty() {
            return None;
        }
        let rt = r.transpose();
        let centre = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        let pc = tp + rt * centre;
        let mut pe = Vector3::zeros();
        for k in 0..3 {
            pe[k] = (0..3).map(|j| rt[(k, j)].abs() * half[j]).sum::<f64>();
        }
        let plo = pc - pe;
        let phi = pc + pe;
        let a = self.cell_of(&plo);
        let b = self.cell_of(&phi);
        let rabs = r.abs();
        // Does a part-frame AABB overlap the tip-frame box (conservatively)?
        let overlaps = |bb: &[f64; 6]| -> bool {
            let c = Vector3::new(
                0.5 * (bb[0] + bb[3]),
                0.5 * (bb[1] + bb[4]),
                0.5 * (bb[2] + bb[5]),
            );
            let e = Vector3::new(
                0.5 * (bb[3] - bb[0]),
                0.5 * (bb[4] - bb[1]),
                0.5 * (bb[5] - bb[2]),
            );
            let qc = r * (c - tp);
            let qe = rabs * e;
            (0..3).all(|k| qc[k] + qe[k] >= lo[k] && qc[k] - qe[k] <= hi[k])
        };
        // Whether bounds reach the box's floor (tip-frame z ≥ lo.z, the test that rejects the
        // beads beside and below the tip), with a margin of 1e-6 mm far above rounding: a
        // cheap first test before `overlaps` (which it never contradicts), and the test of a
        // run.
        let (nz, az) = (r.row(2).transpose(), rabs.row(2).transpose());
        let floor = lo.z - 1e-6 + nz.dot(tp);
        let near = |bb: &[f64; 6]| -> bool {
            let (c, e) = (
                Vector3::new(bb[0] + bb[3], bb[1] + bb[4], bb[2] + bb[5]),
                Vector3::new(bb[3] - bb[0], bb[4] - bb[1], bb[5] - bb[2]),
            );
            0.5 * (nz.dot(&c) + az.dot(&e)) >= floor
        };
        for cz in a[2] / COARSE..=b[2] / COARSE {
            for cy in a[1] / COARSE..=b[1] / COARSE {
                for cx in a[0] / COARSE..=b[0] / COARSE {
                    let ci = cx + self.cdims[0] * (cy + self.cdims[1] * cz);
                    let cb = &self.cbounds[ci];
                    if self.ccount[ci] == 0 || !near(cb) || !overlaps(cb) {
                        continue;
                    }
                    for z in (cz * COARSE).max(a[2])..=(cz * COARSE + COARSE - 1).min(b[2]) {
                        for y in (cy * COARSE).max(a[1])..=(cy * COARSE + COARSE - 1).min(b[1]) {
                            for x in (cx * COARSE).max(a[0])..=(cx * COARSE + COARSE - 1).min(b[0])
                            {
                                let i = x + self.dims[0] * (y + self.dims[1] * z);
                                let bb = &self.bounds[i];
                                if self.cells[i].is_empty() || !near(bb) || !overlaps(bb) {
                                    continue;
                                }
                                let cell = &self.cells[i];
                                let mut start = 0usize;
                                for (end, bb) in &self.runs[i] {
                                    let end = *end as usize;
                                    let run = &cell[start..end];
                                    start = end;
                                    if !near(bb) {
                                        continue;
                                    }
                                    for &pi in run {
                                        let pi = pi as usize;
                                        let q = r * (self.pts[pi] - tp);
                                        if test(&q, pi) {
                                            return Some(pi);
                                        }
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        None
    }
}

/// Distance from the origin to the convex hull of 2-D points (0 inside).
fn hull_distance(pts: &mut [[f64; 2]]) -> f64 {
    if pts.is_empty() {
        return f64::INFINITY;
    }
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(pts.len() + 1);
    for &p in pts.iter() {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    let lower = hull.len() + 1;
    for &p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    hull.pop();
    let seg_dist = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            ((-a[0]) * dx + (-a[1]) * dy) / l2
        } else {
            0.0
        }
        .clamp(0.0, 1.0);
        let (x, y) = (a[0] + t * dx, a[1] + t * dy);
        (x * x + y * y).sqrt()
    };
    if hull.len() < 3 {
        return match hull.as_slice() {
            [a] => (a[0] * a[0] + a[1] * a[1]).sqrt(),
            [a, b] => seg_dist(*a, *b),
            _ => f64::INFINITY,
        };
    }
    let mut inside = true;
    let mut d = f64::INFINITY;
    for i in 0..hull.len() {
        let a = hull[i];
        let b = hull[(i + 1) % hull.len()];
        if cross(a, b, [0.0, 0.0]) < 0.0 {
            inside = false;
        }
        d = d.min(seg_dist(a, b));
    }
    if inside {
        0.0
    } else {
        d
    }
}

#[allow(clippy::too_many_arguments)]
/// Deepest penetration (mm below the table surface) of a polytope into the table disc, if any.
fn table_penetration(
    verts: &[Vector3<f64>],
    edges: &[(usize, usize)],
    tp: &Vector3<f64>,
    rt: &Matrix3<f64>,
    radius: f64,
    thickness: f64,
    tol: f64,
    buf: &mut Vec<[f64; 2]>,
) -> Option<f64> {
    let vp: Vec<Vector3<f64>> = verts.iter().map(|q| tp + rt * q).collect();
    let zmin = vp.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let zmax = vp.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let top = -tol;
    let bottom = -thickness;
    if zmin >= top || zmax <= bottom {
        return None;
    }
    buf.clear();
    for p in &vp {
        if p.z <= top && p.z >= bottom {
            buf.push([p.x, p.y]);
        }
    }
    for &(i, j) in edges {
        let (p, q) = (vp[i], vp[j]);
        for plane in [top, bottom] {
            if (p.z - plane) * (q.z - plane) < 0.0 {
                let t = (plane - p.z) / (q.z - p.z);
                buf.push([p.x + t * (q.x - p.x), p.y + t * (q.y - p.y)]);
            }
        }
    }
    if hull_distance(buf) < radius {
        Some(-zmin.max(bottom))
    } else {
        None
    }
}

/// Collision checks: returns (bead samples, head positions checked).
fn collisions(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    opts: &CheckOptions,
    f: &mut Findings,
) -> (usize, usize) {
    let head = HeadGeom::from_profile(profile);
    let polys = head.polytopes();
    let bead_step = profile.process.path_width.max(0.05);
    let step = opts.sample_step_mm.max(0.05);
    let ignore = opts
        .ignore_recent_mm
        .unwrap_or(0.5 * profile.head.nozzle_diameter + profile.process.path_width);
    let table_r = 0.5 * profile.table.diameter;
    let table_t = profile.table.thickness;
    // Pre-pass: bounds of the material in the part frame.
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    // Moves that leave the machine are limit violations already; the collision check skips
    // them (a G91 slip would otherwise make millions of samples).
    let lim = &profile.limits;
    let inside = |a: &Axes| {
        let ok = |v: f64, r: [f64; 2]| v >= r[0] - 1.0 && v <= r[1] + 1.0;
        ok(a.x, lim.x) && ok(a.y, lim.y) && ok(a.z, lim.z) && ok(a.a, lim.a)
    };
    let usable = |m: &ReplayMove| inside(&m.from) && inside(&m.to);
    for m in replay
        .moves
        .iter()
        .filter(|m| m.kind == ReplayKind::Extrude && usable(m))
    {
        for ax in [&m.from, &m.to] {
            let p = kin.inverse(&ax.xyz(), ax.a, ax.c).coords;
            if p.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
    }
    let any_material = lo.x.is_finite();
    if !any_material {
        lo = Vector3::zeros();
        hi = Vector3::zeros();
    }
    // Radius of the farthest material/table point from the rotation axes.
    let r_far = lo.abs().sup(&hi.abs()).norm() + profile.kinematics.table_offset.abs() + table_r;
    let mut mat = Material::new(lo, hi);
    // Head bounding spheres per polytope (tip frame) for the table pre-test.
    let spheres: Vec<(Vector3<f64>, f64)> = polys
        .iter()
        .map(|(_, v, _)| {
            let c = v.iter().fold(Vector3::zeros(), |a, b| a + b) / v.len() as f64;
            let r = v.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
            (c, r)
        })
        .collect();
    let mut buf: Vec<[f64; 2]> = Vec::new();
    let mut queries = 0usize;
    let mut path_id = 0u32;
    let mut in_path = false;
    let mut s_cum = 0.0f64;
    let solids = [Solid::Cone, Solid::Block, Solid::Carriage];
    let solid_boxes: Vec<(Vector3<f64>, Vector3<f64>)> =
        solids.iter().map(|s| head.bbox(*s)).collect();
    let mut first = true;
    for m in &replay.moves {
        let len = m.xyz_length();
        let is_extrude = m.kind == ReplayKind::Extrude;
        if is_extrude {
            if !in_path {
                path_id += 1;
                in_path = true;
            }
        } else if len > 0.0 || m.turns() || m.kind == ReplayKind::Retract {
            in_path = false;
        }
        let moving = (len > 0.0 || m.turns()) && usable(m);
        let rot_disp = m.ac_length().to_radians() * r_far;
        let n = (((len.max(rot_disp)) / step).ceil() as usize).clamp(1, 4000);
        if moving || first {
            let k0 = if m.from_known && !first { 1 } else { n };
            first = false;
            let mut hit_table = false;
            let mut hit_mat = false;
            for k in k0..=n {
                if hit_table && hit_mat {
                    break;
                }
                let t = k as f64 / n as f64;
                let ax = lerp_axes(&m.from, &m.to, t);
                let rot = kin.rotation(ax.a, ax.c);
                let r = *rot.matrix();
                let rt = r.transpose();
                let tp = kin.inverse(&ax.xyz(), ax.a, ax.c).coords;
                if !tp.iter().all(|v| v.is_finite()) {
                    break;
                }
                queries += 1;
                if !hit_table {
                    for (pi, (solid, verts, edges)) in polys.iter().enumerate() {
                        let (c, rad) = spheres[pi];
                        let pc = tp + rt * c;
                        let dr = ((pc.x * pc.x + pc.y * pc.y).sqrt() - table_r).max(0.0);
                        let dz = (pc.z).max(-table_t - pc.z).max(0.0);
                        if (dr * dr + dz * dz).sqrt() > rad {
                            continue;
                        }
                        if let Some(depth) = table_penetration(
                            verts,
                            edges,
                            &tp,
                            &rt,
                            table_r,
                            table_t,
                            opts.table_tolerance_mm,
                            &mut buf,
                        ) {
                            hit_table = true;
                            let name = solid.name();
                            f.push(m.line, FindingKind::TableCollision, || {
                                format!(
                                    "the {name} reaches {depth:.2} mm into the table at X {:.3} Y {:.3} Z {:.3} A {:.2} C {:.2}: raise the tip or keep the head off the table (lift before rotating, start axial paths farther from the base)",
                                    ax.x, ax.y, ax.z, ax.a, ax.c
                                )
                            });
                            break;
                        }
                    }
                }
                if !hit_mat && !mat.pts.is_empty() {
                    let s_here = s_cum + if is_extrude { len * t } else { 0.0 };
                    let cur = if in_path { Some(path_id) } else { None };
                    for (si, solid) in solids.iter().enumerate() {
                        let (blo, bhi) = &solid_boxes[si];
                        let mut test = |q: &Vector3<f64>, idx: usize| -> bool {
                            if let Some(cp) = cur {
                                if mat.path[idx] == cp && s_here - mat.s[idx] < ignore {
                                    return false;
                                }
                            }
                            head.contains(*solid, q)
                        };
                        if let Some(idx) = mat.query(blo, bhi, &r, &tp, &mut test) {
                            hit_mat = true;
                            let q = r * (mat.pts[idx] - tp);
                            let from_line = mat.line[idx];
                            let name = solid.name();
                            f.push(m.line, FindingKind::Collision, || {
                                format!(
                                    "the {name} hits material printed at line {from_line} ({:.2} mm above the tip, {:.2} mm off the nozzle axis) at X {:.3} Y {:.3} Z {:.3} A {:.2} C {:.2}: lift before this move or reorder the paths",
                                    q.z,
                                    (q.x * q.x + q.y * q.y).sqrt(),
                                    ax.x,
                                    ax.y,
                                    ax.z,
                                    ax.a,
                                    ax.c
                                )
                            });
                            break;
                        }
                    }
                }
            }
        }
        if is_extrude && usable(m) {
            let rot_disp_b = m.ac_length().to_radians() * r_far;
            let nb = ((len.max(rot_disp_b) / bead_step).ceil() as usize).clamp(1, 100_000);
            let j0 = if path_start(m, &mat, path_id) { 0 } else { 1 };
            for j in j0..=nb {
                let t = j as f64 / nb as f64;
                let ax = lerp_axes(&m.from, &m.to, t);
                let p = kin.inverse(&ax.xyz(), ax.a, ax.c).coords;
                if p.iter().all(|v| v.is_finite()) {
                    mat.insert(p, path_id, s_cum + len * t, m.line);
                }
            }
        }
        if is_extrude {
            s_cum += len;
        }
    }
    (mat.pts.len(), queries)
}

/// True when `m` starts a new path (its start point gets a sample too).
fn path_start(m: &ReplayMove, mat: &Material, path_id: u32) -> bool {
    let _ = m;
    mat.path.last().is_none_or(|p| *p != path_id)
}

// ---------------------------------------------------------------------------------------------
// Distance to the model

/// Signed distances from points to a closed triangle mesh (BVH, pseudo-normals for the sign:
/// Bærentzen & Aanæs 2005).
pub struct MeshDistance {
    tris: Vec<[Point3<f64>; 3]>,
    /// Per triangle: face normal, 3 edge pseudo-normals (edges 01, 12, 20), 3 vertex normals.
    normals: Vec<[Vector3<f64>; 7]>,
    nodes: Vec<Node>,
    order: Vec<usize>,
}

/// A [`MeshDistance::nearest`] answer: (triangle, closest point, region of
/// [`closest_on_triangle`], squared distance).
type Nearest = (usize, Point3<f64>, usize, f64);

struct Node {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    /// Leaf: (start, count) into `order`; inner: (left, right) with count = 0.
    a: usize,
    b: usize,
    leaf: bool,
}

impl MeshDistance {
    /// Builds the acceleration structure; degenerate faces and bad indices are skipped.
    pub fn new(mesh: &Mesh) -> MeshDistance {
        let mut tris = Vec::new();
        let mut idx = Vec::new();
        for f in &mesh.faces {
            if f.iter().all(|&i| i < mesh.vertices.len()) {
                let t = [
                    mesh.vertices[f[0]],
                    mesh.vertices[f[1]],
                    mesh.vertices[f[2]],
                ];
                if (t[1] - t[0]).cross(&(t[2] - t[0])).norm() > 1e-14 {
                    tris.push(t);
                    idx.push(*f);
                }
            }
        }
        let nv = mesh.vertices.len();
        let mut vnorm = vec![Vector3::zeros(); nv];
        // lookups only (each edge's sum is accumulated in face order whatever the map)
        let mut enorm: rustc_hash::FxHashMap<(usize, usize), Vector3<f64>> =
            rustc_hash::FxHashMap::default();
        enorm.reserve(3 * tris.len() / 2 + 1);
        let mut fnorm = Vec::with_capacity(tris.len());
        for (t, f) in tris.iter().zip(&idx) {
            let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
            fnorm.push(n);
            for k in 0..3 {
                let p = t[k];
                let e1 = (t[(k + 1) % 3] - p).normalize();
                let e2 = (t[(k + 2) % 3] - p).normalize();
                let ang = e1.dot(&e2).clamp(-1.0, 1.0).acos();
                vnorm[f[k]] += n * ang;
                let (i, j) = (f[k], f[(k + 1) % 3]);
                *enorm
                    .entry((i.min(j), i.max(j)))
                    .or_insert_with(Vector3::zeros) += n;
            }
        }
        let normals = idx
            .iter()
            .zip(&fnorm)
            .map(|(f, n)| {
                let e =
                    |i: usize, j: usize| enorm.get(&(i.min(j), i.max(j))).copied().unwrap_or(*n);
                [
                    *n,
                    e(f[0], f[1]),
                    e(f[1], f[2]),
                    e(f[2], f[0]),
                    vnorm[f[0]],
                    vnorm[f[1]],
                    vnorm[f[2]],
                ]
            })
            .collect();
        // per triangle, the sum of its corners' coordinates: the split key of `build`
        let key: Vec<[f64; 3]> = tris
            .iter()
            .map(|t| std::array::from_fn(|k| t[0][k] + t[1][k] + t[2][k]))
            .collect();
        let mut md = MeshDistance {
            order: (0..tris.len()).collect(),
            tris,
            normals,
            nodes: Vec::with_capacity(key.len() / 2 + 1),
        };
        if !md.tris.is_empty() {
            let n = md.tris.len();
            md.build(0, n, &key);
        }
        md
    }

    /// Builds the node of `order[start..end]` and below it; returns its index. A node of more
    /// than 4 triangles splits at the median of the key along the longest axis of its
    /// centroids (ties by triangle index), a leaf keeps its triangles in that order of its
    /// parent's axis: `select_nth_unstable` for the split, a sort only in the leaves.
    fn build(&mut self, start: usize, end: usize, key: &[[f64; 3]]) -> usize {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut clo = lo;
        let mut chi = hi;
        for &t in &self.order[start..end] {
            let mut c = Vector3::zeros();
            for p in &self.tris[t] {
                lo = lo.inf(&p.coords);
                hi = hi.sup(&p.coords);
                c += p.coords / 3.0;
            }
            clo = clo.inf(&c);
            chi = chi.sup(&c);
        }
        let id = self.nodes.len();
        self.nodes.push(Node {
            lo,
            hi,
            a: start,
            b: end - start,
            leaf: true,
        });
        if end - start <= 4 {
            return id;
        }
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let cmp = |a: &usize, b: &usize| key[*a][axis].total_cmp(&key[*b][axis]).then(a.cmp(b));
        let mid = (start + end) / 2;
        let range = &mut self.order[start..end];
        range.select_nth_unstable_by(mid - start, cmp);
        // children that will be leaves get the order the full sort gave them
        let (left, right) = range.split_at_mut(mid - start);
        for half in [left, right] {
            if half.len() <= 4 {
                half.sort_unstable_by(cmp);
            }
        }
        let l = self.build(start, mid, key);
        let r = self.build(mid, end, key);
        self.nodes[id] = Node {
            lo,
            hi,
            a: l,
            b: r,
            leaf: false,
        };
        id
    }

    /// The nearest surface point to `p`: (triangle, point, region of [`closest_on_triangle`],
    /// squared distance); `None` for an empty mesh. The one BVH traversal of every query.
    fn nearest(&self, p: &Point3<f64>) -> Option<Nearest> {
        self.nearest_hinted(p, None)
    }

    /// [`MeshDistance::nearest`], with the search bounded from the start by the distance to
    /// triangle `hint` (the previous query's, for a nearby point), so it skips the subtrees a
    /// cold search visits before it gets that close. Same answer as without the hint: the bound
    /// is the hint's squared distance plus a relative 1e-9, so it never cuts off a triangle
    /// the cold search could return; the traversal order and the rule for taking a triangle
    /// (strictly nearer than the best so far) are unchanged, and once a triangle nearer than
    /// the bound is found both searches hold the same best.
    fn nearest_hinted(&self, p: &Point3<f64>, hint: Option<usize>) -> Option<Nearest> {
        if self.nodes.is_empty() {
            return None;
        }
        let hint_bound = hint
            .and_then(|t| self.tris.get(t))
            .map(|tri| (p - closest_on_triangle(p, tri).0).norm_squared() * (1.0 + 1e-9) + 1e-18)
            .filter(|b| b.is_finite())
            .unwrap_or(f64::INFINITY);
        let mut best: Option<Nearest> = None;
        let box_d2 = |n: &Node| {
            let mut d = 0.0;
            for k in 0..3 {
                let v = (n.lo[k] - p[k]).max(p[k] - n.hi[k]).max(0.0);
                d += v * v;
            }
            d
        };
        // (node, its box's squared distance from p), computed once per node
        let mut stack: Vec<(usize, f64)> = Vec::with_capacity(64);
        stack.push((0, box_d2(&self.nodes[0])));
        while let Some((ni, node_d2)) = stack.pop() {
            let node = &self.nodes[ni];
            let bound = best.map_or(hint_bound, |b| b.3.min(hint_bound));
            if node_d2 >= bound {
                continue;
            }
            if node.leaf {
                for &t in &self.order[node.a..node.a + node.b] {
                    // a triangle whose plane is farther than the best so far (by a margin far
                    // above the rounding of both distances) cannot be taken: skip the closest
                    // point (inside a solid rod most wall triangles are that far)
                    if let Some(b) = best {
                        let a = self.tris[t][0];
                        let pl = self.normals[t][0].dot(&(p - a));
                        if pl * pl > b.3 * (1.0 + 1e-9) + 1e-9 * (p - a).norm_squared() + 1e-18 {
                            continue;
                        }
                    }
                    let (c, region) = closest_on_triangle(p, &self.tris[t]);
                    let d2 = (p - c).norm_squared();
                    if best.is_none_or(|b| d2 < b.3) {
                        best = Some((t, c, region, d2));
                    }
                }
            } else {
                let (l, r) = (node.a, node.b);
                let (dl, dr) = (box_d2(&self.nodes[l]), box_d2(&self.nodes[r]));
                // a child at least the bound away would be popped only to be dropped (the
                // bound only shrinks): not pushed at all, the same traversal
                let (first, second) = if dl < dr {
                    ((r, dr), (l, dl))
                } else {
                    ((l, dl), (r, dr))
                };
                for c in [first, second] {
                    if c.1 < bound {
                        stack.push(c);
                    }
                }
            }
        }
        best
    }

    /// Signed distance of `p` from the surface (negative inside); +inf for an empty mesh.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.signed(p, self.nearest(p))
    }

    /// The signed distance of `p` given its [`MeshDistance::nearest`] answer.
    fn signed(&self, p: &Point3<f64>, nearest: Option<Nearest>) -> f64 {
        match nearest {
            None => f64::INFINITY,
            Some((t, c, region, d2)) => {
                let n = self.normals[t][region];
                let sign = if (p - c).dot(&n) < 0.0 { -1.0 } else { 1.0 };
                sign * d2.sqrt()
            }
        }
    }

    /// The smooth outward surface normal at the point of the surface nearest `p`: the
    /// angle-weighted vertex normals interpolated over the nearest triangle (Phong), so a
    /// faceted pipe's normal is not off by half a facet angle; `None` for an empty mesh.
    pub fn closest_normal(&self, p: &Point3<f64>) -> Option<Vector3<f64>> {
        self.normal_at(self.nearest(p)?)
    }

    /// The smooth normal at a [`MeshDistance::nearest`] answer.
    fn normal_at(&self, nearest: Nearest) -> Option<Vector3<f64>> {
        let (t, c, _, _) = nearest;
        let tri = &self.tris[t];
        // barycentric coordinates of c
        let (v0, v1, v2) = (tri[1] - tri[0], tri[2] - tri[0], c - tri[0]);
        let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
        let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
        let den = d00 * d11 - d01 * d01;
        let n = &self.normals[t];
        let smooth = if den.abs() > 1e-300 {
            let v = (d11 * d20 - d01 * d21) / den;
            let w = (d00 * d21 - d01 * d20) / den;
            let u = 1.0 - v - w;
            (n[4] * u + n[5] * v + n[6] * w).try_normalize(1e-12)
        } else {
            None
        };
        smooth.or(Some(n[0]))
    }
}

const HIST_EDGES: [f64; 11] = [-2.0, -1.0, -0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5, 1.0, 2.0];

/// How far outside the model's surface a tip may lie, mm: 0.1 mm plus half a bead
/// (`process.path_width`), the nozzle tip being the top of its bead.
pub fn deviation_tolerance_mm(profile: &Profile) -> f64 {
    0.1 + 0.5 * profile.process.path_width
}

/// The `thinnest_wall_mm` the slicer wrote in the header ([`crate::gcode::header`]), mm.
fn header_wall_mm(text: &str) -> Option<f64> {
    crate::gcode::header::HeaderFields::read(text).thinnest_wall_mm
}

/// Distances of the extruding tips from the model, and a `deviation` finding for every tip of
/// the pipe's layers (every tip except the support's below the pipe's base face, the standoff
/// tube, `process.standoff` high) that lies outside the surface by more than
/// [`deviation_tolerance_mm`] or, when the header gives the thinnest wall, deeper inside than
/// that wall plus the tolerance.
/// The extruding tips the deviation judges, in the order it judges them, and for each move
/// the index of its end tip among them (`usize::MAX`: not an extruding move).
struct Tips {
    /// (part-frame tip, line, support phase)
    tips: Vec<(Point3<f64>, usize, bool)>,
    end_of_move: Vec<usize>,
}

fn extruding_tips(replay: &Replay, kin: &Kinematics) -> Tips {
    let mut tips = Vec::new();
    let mut end_of_move = vec![usize::MAX; replay.moves.len()];
    let mut prev_extrude = false;
    for (i, m) in replay.moves.iter().enumerate() {
        if m.kind == ReplayKind::Extrude {
            let support =
                m.phase == Phase::Support || (m.phase == Phase::Unknown && m.to.a.abs() < 1e-6);
            if !prev_extrude && m.from_known {
                let p = kin.inverse(&m.from.xyz(), m.from.a, m.from.c);
                tips.push((p, m.line, support));
            }
            let p = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
            end_of_move[i] = tips.len();
            tips.push((p, m.line, support));
            prev_extrude = true;
        } else if m.kind != ReplayKind::Unretract {
            prev_extrude = false;
        }
    }
    Tips { tips, end_of_move }
}

/// Tips per parallel task of [`nearest_all`] (fixed, so the split does not depend on the thread
/// count; the answers do not depend on it either).
const TIPS_PER_TASK: usize = 4096;

/// [`MeshDistance::nearest`] of every tip, on [`crate::par::default_threads`] threads, each
/// query starting from the previous tip's triangle.
fn nearest_all(md: &MeshDistance, tips: &Tips) -> Vec<Option<Nearest>> {
    let tasks: Vec<&[(Point3<f64>, usize, bool)]> = tips.tips.chunks(TIPS_PER_TASK).collect();
    crate::par::map_ordered(&tasks, 0, |chunk| {
        let mut hint = None;
        chunk
            .iter()
            .map(|(p, _, _)| {
                let n = md.nearest_hinted(p, hint);
                hint = n.map(|n| n.0);
                n
            })
            .collect::<Vec<_>>()
    })
    .into_iter()
    .flatten()
    .collect()
}

fn deviation(
    md: &MeshDistance,
    tips: &Tips,
    nearest: &[Option<Nearest>],
    profile: &Profile,
    text: &str,
    f: &mut Findings,
) -> Deviation {
    let tol = deviation_tolerance_mm(profile);
    let wall = header_wall_mm(text);
    let base_z = profile.process.standoff;
    let mut ds: Vec<(f64, usize)> = Vec::with_capacity(tips.tips.len());
    // one finding per line at most (a move's start and end both off would repeat it)
    let mut judge = |p: &Point3<f64>, d: f64, line: usize, support: bool| -> bool {
        if !d.is_finite() || (support && p.z < base_z - 1e-3) {
            return false;
        }
        if d > tol {
            f.push(line, FindingKind::Deviation, || {
                format!(
                    "tip {d:.3} mm outside the model's surface (tolerance {tol:.3} mm: 0.1 mm + half \
                     a bead): this G-code does not print this model; give the model it was sliced \
                     from, with the same --base and --scale"
                )
            });
        } else if let Some(w) = wall.filter(|w| -d > w + tol) {
            f.push(line, FindingKind::Deviation, || {
                format!(
                    "tip {:.3} mm inside the model's surface, deeper than its wall ({w:.3} mm, as \
                     the header says) plus {tol:.3} mm: this G-code does not print this model; give \
                     the model it was sliced from",
                    -d
                )
            });
        } else {
            return false;
        }
        true
    };
    let mut flagged = None;
    for (&(p, line, support), near) in tips.tips.iter().zip(nearest) {
        let d = md.signed(&p, *near);
        if flagged != Some(line) && judge(&p, d, line, support) {
            flagged = Some(line);
        }
        ds.push((d, line));
    }
    let ds: Vec<(f64, usize)> = ds.into_iter().filter(|(d, _)| d.is_finite()).collect();
    let n = ds.len();
    let mut histogram: Vec<Bin> = Vec::with_capacity(HIST_EDGES.len() + 1);
    let mut prev = f64::NEG_INFINITY;
    for &e in HIST_EDGES.iter().chain(std::iter::once(&f64::INFINITY)) {
        let count = ds.iter().filter(|(d, _)| *d >= prev && *d < e).count();
        histogram.push(Bin {
            from_mm: prev,
            to_mm: e,
            count,
        });
        prev = e;
    }
    if n == 0 {
        return Deviation {
            samples: 0,
            min_mm: 0.0,
            max_mm: 0.0,
            mean_mm: 0.0,
            mean_abs_mm: 0.0,
            max_abs_mm: 0.0,
            worst_line: 0,
            histogram,
        };
    }
    let mut worst = (0.0f64, 0usize);
    for &(d, l) in &ds {
        if d.abs() > worst.0 {
            worst = (d.abs(), l);
        }
    }
    Deviation {
        samples: n,
        min_mm: ds.iter().map(|x| x.0).fold(f64::INFINITY, f64::min),
        max_mm: ds.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max),
        mean_mm: ds.iter().map(|x| x.0).sum::<f64>() / n as f64,
        mean_abs_mm: ds.iter().map(|x| x.0.abs()).sum::<f64>() / n as f64,
        max_abs_mm: worst.0,
        worst_line: worst.1,
        histogram,
    }
}

// ---------------------------------------------------------------------------------------------
// A synthetic program (tests, benchmarks, previews before the writer exists)

/// A straight pipe printed the axial way: a planar support tube at A = C = 0, then axial layers
/// at A = `process.tilt`, one path along the pipe per C. Clean on a profile whose table does
/// not reach the head (see [`SyntheticPipe::program`]).
#[derive(Debug, Clone)]
pub struct SyntheticPipe {
    /// Outer radius of the support tube, mm.
    pub radius: f64,
    /// Height of the pipe, mm.
    pub height: f64,
    /// Perimeters per support layer.
    pub support_perimeters: usize,
    /// Axial layers.
    pub axial_layers: usize,
    /// Part z where the axial paths start (keep the head off the table), mm.
    pub axial_start: f64,
    /// Segment length of the paths, mm.
    pub segment: f64,
}

impl Default for SyntheticPipe {
    fn default() -> Self {
        SyntheticPipe {
            radius: 10.0,
            height: 20.0,
            support_perimeters: 2,
            axial_layers: 2,
            axial_start: 2.0,
            segment: 1.0,
        }
    }
}

impl SyntheticPipe {
    /// The G-code (relative E, pipeslice's structure comments).
    pub fn program(&self, profile: &Profile) -> String {
        use std::fmt::Write;
        let kin = Kinematics::from_config(&profile.kinematics);
        let pr = &profile.process;
        let (w, h, hs) = (pr.path_width, pr.layer_height, pr.support_layer_height);
        let area = profile.filament_area();
        let sp = &profile.speed;
        let mut g = String::new();
        let _ = writeln!(g, "; synthetic pipe r={} h={}", self.radius, self.height);
        let _ = writeln!(
            g,
            "M140 S{}\nM104 S{}\nM190 S{}\nM109 S{}",
            profile.temperature.bed,
            profile.temperature.nozzle,
            profile.temperature.bed,
            profile.temperature.nozzle
        );
        let _ = writeln!(g, "G21\nG90\nM83\nG28");
        let pv = profile.kinematics.pivot;
        // above everything the tilt sweeps: the part and the table rim
        let reach = (self.height * self.height + (self.radius + 10.0).powi(2)).sqrt();
        let safe_z = pv[2] + reach.max(0.5 * profile.table.diameter) + 10.0;
        let mv = |g: &mut String, code: &str, m: &Point3<f64>, e: Option<f64>, f: f64| {
            let _ = match e {
                Some(e) => writeln!(
                    g,
                    "{code} X{:.3} Y{:.3} Z{:.3} E{:.5} F{:.0}",
                    m.x, m.y, m.z, e, f
                ),
                None => writeln!(g, "{code} X{:.3} Y{:.3} Z{:.3} F{:.0}", m.x, m.y, m.z, f),
            };
        };
        let _ = writeln!(
            g,
            "G0 X{:.3} Y{:.3} Z{:.3} F{:.0}",
            pv[0],
            pv[1],
            safe_z,
            sp.travel * 60.0
        );
        let _ = writeln!(g, "G0 A0 C0 F{:.0}", sp.rotary * 60.0);
        let _ = writeln!(g, ";PHASE:support");
        let n_layers = (self.height / hs).round() as usize;
        let retract = profile.retraction.length;
        let rf = profile.retraction.speed * 60.0;
        for k in 1..=n_layers {
            let z = k as f64 * hs;
            let _ = writeln!(g, ";LAYER:support {k}");
            let speed = if k == 1 { sp.first_layer } else { sp.support } * 60.0;
            for pi in 0..self.support_perimeters {
                let r = self.radius - w * (pi as f64 + 0.5);
                let n = ((std::f64::consts::TAU * r / self.segment).ceil() as usize).max(8);
                let pt = |i: usize| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    kin.forward(&Point3::new(r * t.cos(), r * t.sin(), z), 0.0, 0.0)
                };
                mv(&mut g, "G0", &pt(0), None, sp.travel * 60.0);
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{retract:.5} F{rf:.0}");
                }
                for i in 1..=n {
                    let (a, b) = (pt(i - 1), pt(i));
                    let e = (b - a).norm() * w * hs / area;
                    mv(&mut g, "G1", &b, Some(e), speed);
                }
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{:.5} F{rf:.0}", -retract);
                }
            }
        }
        // to the safe height, tilt
        let top = kin.forward(&Point3::new(0.0, 0.0, self.height), 0.0, 0.0);
        let _ = writeln!(g, "G0 Z{:.3} F{:.0}", top.z + pr.clearance, sp.z * 60.0);
        let _ = writeln!(
            g,
            "G0 X{:.3} Y{:.3} Z{:.3} F{:.0}",
            pv[0],
            pv[1],
            safe_z,
            sp.z * 60.0
        );
        let tilt = pr.tilt;
        let _ = writeln!(g, ";PHASE:axial");
        let mut c_prev = 0.0;
        let mut first = true;
        for j in 1..=self.axial_layers {
            let rr = self.radius + h * j as f64;
            let _ = writeln!(g, ";LAYER:axial {j}");
            let n_paths = (std::f64::consts::TAU * rr / w).floor() as usize;
            let n_seg = (((self.height - self.axial_start) / self.segment).ceil() as usize).max(1);
            for i in 0..n_paths {
                let phi = std::f64::consts::TAU * i as f64 / n_paths as f64;
                let nrm = Vector3::new(phi.cos(), phi.sin(), 0.0);
                let c = match kin.c_for_normal(&nrm, tilt) {
                    Some(c) => crate::kinematics::nearest_turn(c, c_prev),
                    None => continue,
                };
                let _ = writeln!(g, ";PATH:{j} {i}");
                let pt = |s: usize| {
                    let z = self.axial_start
                        + (self.height - self.axial_start) * s as f64 / n_seg as f64;
                    kin.forward(&Point3::new(rr * phi.cos(), rr * phi.sin(), z), tilt, c)
                };
                let start = pt(0);
                let lift = start.z + pr.clearance + 2.0 * h;
                if first {
                    let _ = writeln!(g, "G0 A{tilt:.3} C{c:.3} F{:.0}", sp.rotary * 60.0);
                    first = false;
                } else {
                    let _ = writeln!(g, "G0 C{c:.3} F{:.0}", sp.rotary * 60.0);
                }
                c_prev = c;
                let _ = writeln!(
                    g,
                    "G0 X{:.3} Y{:.3} F{:.0}",
                    start.x,
                    start.y,
                    sp.travel * 60.0
                );
                let _ = writeln!(g, "G0 Z{:.3} F{:.0}", start.z, sp.z * 60.0);
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{retract:.5} F{rf:.0}");
                }
                for s in 1..=n_seg {
                    let (a, b) = (pt(s - 1), pt(s));
                    let e = (b - a).norm() * w * h / area;
                    mv(&mut g, "G1", &b, Some(e), sp.axial * 60.0);
                }
                if retract > 0.0 {
                    let _ = writeln!(g, "G1 E{:.5} F{rf:.0}", -retract);
                }
                let end = pt(n_seg);
                let _ = writeln!(g, "G0 Z{:.3} F{:.0}", end.z.max(lift), sp.z * 60.0);
            }
        }
        let _ = writeln!(g, ";PHASE:end");
        let _ = writeln!(g, "G0 Z{safe_z:.3} F{:.0}", sp.z * 60.0);
        let _ = writeln!(g, "G0 A0 C0 F{:.0}", sp.rotary * 60.0);
        let _ = writeln!(g, "{}", profile.gcode.end);
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(2000))]
        /// The slicer's clearance model never lets the tip down where this check's head would
        /// touch material: for any point and any travel, the tip at the lowest height the
        /// planner allows (or anywhere, when it sees no head part over the point) is clean.
        #[test]
        fn planner_clearance_satisfies_the_check(
            qx in -45.0..45.0f64, qy in -45.0..45.0f64, qz in -5.0..80.0f64,
            bx in -30.0..30.0f64, by in -30.0..30.0f64, moving in proptest::bool::ANY,
            t in 0.0..1.0f64, dz in 0.0..5.0f64,
        ) {
            let profile = Profile::embedded_default();
            let planner =
                crate::kinematics::program::Clearance::new(std::iter::empty(), &profile);
            let head = HeadGeom::from_profile(&profile);
            let q = Vector3::new(qx, qy, qz);
            let b = if moving { (bx, by) } else { (0.0, 0.0) };
            let mut top = f64::NEG_INFINITY;
            planner.need(&q, (0.0, 0.0), b, &mut top);
            // the tip somewhere on the travel, at or above the planner's height
            let tip_xy = (b.0 * t, b.1 * t);
            let tip_z = if top.is_finite() {
                top + planner.margin + dz
            } else {
                qz - 100.0 + 20.0 * dz
            };
            let rel = q - Vector3::new(tip_xy.0, tip_xy.1, tip_z);
            for s in [Solid::Cone, Solid::Block, Solid::Carriage] {
                proptest::prop_assert!(
                    !head.contains(s, &rel),
                    "{:?} touches {:?} (tip z {}, planner top {})", s, rel, tip_z, top
                );
            }
        }
    }
    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
        /// The planner's head (kinematics/head.rs) holds this check's: any tip-frame point of
        /// material inside a solid of the check's head is inside the planner's too, so a pose
        /// the planner finds clear is clear here.
        #[test]
        fn planner_head_holds_the_checks(
            qx in -45.0..45.0f64, qy in -45.0..45.0f64, qz in -1.0..70.0f64,
        ) {
            let profile = Profile::embedded_default();
            let planner = crate::kinematics::head::HeadShape::new(&profile);
            let head = HeadGeom::from_profile(&profile);
            let q = Vector3::new(qx, qy, qz);
            let check_hits = [Solid::Cone, Solid::Block, Solid::Carriage]
                .iter()
                .any(|s| head.contains(*s, &q));
            proptest::prop_assert!(!check_hits || planner.hit(&q).is_some(), "{:?}", q);
        }
    }
    use approx::assert_relative_eq;

    #[test]
    fn trapezoid_formulas() {
        // 100 mm at 100 mm/s, a = 1000: 5 mm up, 5 mm down, 90 mm cruise
        assert_relative_eq!(
            trapezoid_time(100.0, 0.0, 0.0, 100.0, 1000.0),
            1.1,
            epsilon = 1e-12
        );
        // triangle: 1 mm, peak sqrt(a L)
        let vp = (1000.0f64).sqrt();
        assert_relative_eq!(
            trapezoid_time(1.0, 0.0, 0.0, 100.0, 1000.0),
            2.0 * vp / 1000.0,
            epsilon = 1e-12
        );
        // cruise only
        assert_relative_eq!(
            trapezoid_time(10.0, 50.0, 50.0, 50.0, 1000.0),
            0.2,
            epsilon = 1e-12
        );
    }

    #[test]
    fn hull_distance_inside_and_out() {
        let mut sq = vec![
            [1.0, 1.0],
            [-1.0, 1.0],
            [-1.0, -1.0],
            [1.0, -1.0],
            [0.0, 0.5],
        ];
        assert_eq!(hull_distance(&mut sq), 0.0);
        let mut off = vec![[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]];
        assert_relative_eq!(hull_distance(&mut off), 2.0, epsilon = 1e-12);
    }

    fn cube() -> Mesh {
        // cube [0,2]^3, outward
        crate::mesh::Mesh::cuboid(Vector3::zeros(), Vector3::repeat(2.0))
    }

    #[test]
    fn signed_distance_to_a_cube() {
        let md = MeshDistance::new(&cube());
        assert_relative_eq!(
            md.signed_distance(&Point3::new(1.0, 1.0, 1.0)),
            -1.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            md.signed_distance(&Point3::new(1.0, 1.0, 3.5)),
            1.5,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            md.signed_distance(&Point3::new(1.0, 0.5, 1.8)),
            -0.2,
            epsilon = 1e-12
        );
        // off an edge and a corner: pseudo-normals give the right sign
        assert_relative_eq!(
            md.signed_distance(&Point3::new(3.0, 1.0, 3.0)),
            2f64.sqrt(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            md.signed_distance(&Point3::new(-1.0, -1.0, -1.0)),
            3f64.sqrt(),
            epsilon = 1e-12
        );
    }
}
