//! The check's report: findings by kind, print statistics, histograms, and its table and JSON.

#[allow(unused_imports)]
use super::*;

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

    pub(super) fn name(self) -> &'static str {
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
    /// Tips measured (ends of extruding moves and starts of paths), the standoff tube's left
    /// out.
    pub samples: usize,
    /// Tips of the standoff tube (support below the pipe's base face, `process.standoff`
    /// high): not the model's, so neither measured nor judged.
    pub standoff_tips: usize,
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
                "{:<26}{} tips{}: min {:+.3} max {:+.3} mean {:+.3} mean|d| {:.3} mm (worst line {})",
                "distance to model",
                d.samples,
                if d.standoff_tips > 0 {
                    format!(" ({} of the standoff tube not compared)", d.standoff_tips)
                } else {
                    String::new()
                },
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
pub(super) const SHOWN: usize = 10;

pub(super) fn edge(v: f64) -> String {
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

pub(super) fn hms(t: f64) -> String {
    let t = t.max(0.0).round() as u64;
    format!("{}h{:02}m{:02}s", t / 3600, (t / 60) % 60, t % 60)
}
