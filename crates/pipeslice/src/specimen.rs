//! Test specimens for the paper's tensile and bending experiments (section 4.2.2, Fig. 17–19,
//! Tables 2–3): flat specimens printed table-flat (A = C = 0), 4 mm thick in layers of
//! `process.layer_height` (the paper's 0.2 mm: 20 layers), the lower 20 − N layers with
//! *radial* beads (across the specimen's long axis, as the support tube's planar layers run
//! round a pipe) and the upper N with *axial* beads (along it, as the axial paths run along a
//! pipe), N being the `--axial-layers` count of the series 0, 5, 10, 15, 20.
//!
//! - [`SpecimenKind::Tensile`]: the ISO 527-2 type 1A dumbbell — overall 170 mm, narrow portion
//!   80 × 10 mm, ends 20 mm wide, joined by arcs of radius 24 mm tangent to the narrow portion
//!   (the exact outline, [`SpecimenKind::outline`]).
//! - [`SpecimenKind::Bending`]: the ISO 178 bar, 80 × 10 mm.
//!
//! Each layer of each specimen is one perimeter (the outline offset inward by half a bead,
//! `process.path_width / 2`) and a solid fill of parallel lines. The bead is the pipes' bead,
//! a rectangle of width w and height h with semicircular sides, of cross-section
//! [`bead_area`]`(w, h)` = (w − h)·h + π h²/4: one bead per s₀ = bead_area / h of width fills a
//! layer of height h exactly, so the fill lines are spaced s₀ (rounded to a whole number of
//! lines over the fill region, s = W / n, the E per mm scaled by s / s₀), and the perimeter,
//! whose bead holds s₀·h per mm, owns the strip s₀ wide inside the outline: the fill region is
//! the outline offset inward by s₀. The extruded volume is then the specimen's volume to well
//! within 1 % (`tests/specimen.rs` measures it).
//!
//! K specimens (`--count`, times the `--axial-layers` list) lie side by side along Y, 5 mm apart,
//! centred on the C axis, long axis along machine X; the program prints layer by layer across
//! all of them. Every specimen must lie on the table disc (`table.diameter`) and every move
//! inside `[limits]`, else the job is refused saying how much is missing.
//!
//! The program is a [`MachineProgram`] of planar moves (the writer's support phase,
//! `;PHASE:support`), with the structure comments `;LAYER:support i z=…`,
//! `;SPECIMEN:s layer=i beads=radial|axial`, and `;TYPE:perimeter|radial|axial` before each
//! perimeter and fill, which [`crate::preview`] colours by bead direction.

use crate::kinematics::program::{bead_area, Builder, ProgramError};
use crate::kinematics::{Axes, BeadRole, MachineProgram, Mark, MoveKind, Phase, ProgramStats};
use crate::profile::Profile;
use crate::slicing::{erode, ring_area, Ring};
use nalgebra::Point3;
use thiserror::Error;

/// Nominal thickness of both specimens (ISO 527-2 1A and ISO 178: 4.0 ± 0.2 mm), mm.
pub const THICKNESS_MM: f64 = 4.0;
/// Tolerance of the thickness (both standards), mm.
pub const THICKNESS_TOL_MM: f64 = 0.2;
/// Gap between neighbouring specimens on the table, mm.
pub const GAP_MM: f64 = 5.0;
/// Chordal tolerance of the dumbbell's arcs, mm.
const ARC_TOL_MM: f64 = 0.001;
/// Consecutive fill lines closer than this are joined by a travel at the layer height, without
/// retraction or hop, mm.
const LINK_MM: f64 = 2.0;

/// Which specimen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpecimenKind {
    /// ISO 527-2 type 1A dumbbell (the paper's Fig. 17a, GB/T 1040.2).
    Tensile,
    /// ISO 178 bar (the paper's Fig. 17b, GB/T 9341).
    Bending,
}

/// ISO 527-2 type 1A: overall length l3, mm.
const T_L3: f64 = 170.0;
/// Narrow portion length l1, mm.
const T_L1: f64 = 80.0;
/// Narrow portion width b1, mm.
const T_B1: f64 = 10.0;
/// Width at the ends b2, mm.
const T_B2: f64 = 20.0;
/// Radius r, mm.
const T_R: f64 = 24.0;
/// ISO 178 bar: length l and width b, mm.
const B_L: f64 = 80.0;
const B_B: f64 = 10.0;

impl SpecimenKind {
    /// The standard, in words.
    pub fn standard(self) -> &'static str {
        match self {
            SpecimenKind::Tensile => "ISO 527-2 type 1A dumbbell (tensile; GB/T 1040.2)",
            SpecimenKind::Bending => "ISO 178 bar (three-point bending; GB/T 9341)",
        }
    }

    /// The dimensions, in words.
    pub fn dimensions(self) -> String {
        match self {
            SpecimenKind::Tensile => format!(
                "overall {T_L3:.1} mm, narrow portion {T_L1:.1} × {T_B1:.1} mm, ends {T_B2:.1} mm \
                 wide, radius {T_R:.1} mm tangent to the narrow portion (broad portions {:.2} mm \
                 apart), thickness {THICKNESS_MM:.1} mm",
                2.0 * tensile_arc_end_x()
            ),
            SpecimenKind::Bending => {
                format!("{B_L:.1} × {B_B:.1} mm, thickness {THICKNESS_MM:.1} mm")
            }
        }
    }

    /// Overall length (along X) and width (along Y), mm.
    pub fn size(self) -> (f64, f64) {
        match self {
            SpecimenKind::Tensile => (T_L3, T_B2),
            SpecimenKind::Bending => (B_L, B_B),
        }
    }

    /// The exact outline, counter-clockwise, centred on the origin, long axis along X; the
    /// dumbbell's arcs within 0.001 mm (chordal).
    pub fn outline(self) -> Ring {
        match self {
            SpecimenKind::Bending => {
                let (hx, hy) = (0.5 * B_L, 0.5 * B_B);
                vec![[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]
            }
            SpecimenKind::Tensile => {
                let (hx, n2) = (0.5 * T_L3, 0.5 * T_B2);
                let (l1, cy) = (0.5 * T_L1, 0.5 * T_B1 + T_R);
                let phi_t = ((cy - n2) / T_R).acos();
                let step = 2.0 * (1.0 - ARC_TOL_MM / T_R).acos();
                let m = ((phi_t / step).ceil() as usize).max(2);
                // the top edge, right to left
                let mut top: Ring = vec![[hx, n2]];
                for k in 0..=m {
                    let phi = phi_t * (m - k) as f64 / m as f64;
                    top.push([l1 + T_R * phi.sin(), cy - T_R * phi.cos()]);
                }
                for k in 0..=m {
                    let phi = phi_t * k as f64 / m as f64;
                    top.push([-l1 - T_R * phi.sin(), cy - T_R * phi.cos()]);
                }
                top.push([-hx, n2]);
                // then the bottom edge, its mirror, left to right
                let bottom: Ring = top.iter().rev().map(|p| [p[0], -p[1]]).collect();
                top.into_iter().chain(bottom).collect()
            }
        }
    }

    /// The exact area of the outline, mm².
    pub fn area_mm2(self) -> f64 {
        match self {
            SpecimenKind::Bending => B_L * B_B,
            SpecimenKind::Tensile => {
                let a = tensile_arc_end_x() - 0.5 * T_L1;
                let cy = 0.5 * T_B1 + T_R;
                // ∫₀ᵃ (cy − √(r² − u²)) du, the area under one quarter's arc
                let prim =
                    |u: f64| 0.5 * (u * (T_R * T_R - u * u).sqrt() + T_R * T_R * (u / T_R).asin());
                let under_arc = cy * a - prim(a);
                T_L1 * T_B1 + 2.0 * (0.5 * T_L3 - tensile_arc_end_x()) * T_B2 + 4.0 * under_arc
            }
        }
    }
}

/// Where the dumbbell's arc meets the broad end (x > 0), mm: the arc of radius r tangent to the
/// narrow portion rises by (b2 − b1)/2 over √(r² − (r − (b2 − b1)/2)²).
fn tensile_arc_end_x() -> f64 {
    let rise = 0.5 * (T_B2 - T_B1);
    0.5 * T_L1 + (T_R * T_R - (T_R - rise).powi(2)).sqrt()
}

/// What to print.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecimenJob {
    /// Which specimen.
    pub kind: SpecimenKind,
    /// Axial layer counts, one series entry each (`--axial-layers 0,5,10`).
    pub axial_layers: Vec<usize>,
    /// Specimens of each entry (`--count`).
    pub count: usize,
}

/// One specimen on the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedSpecimen {
    /// 1-based label, as in the header and the `;SPECIMEN:` comments.
    pub label: usize,
    /// Its number of axial layers (the last ones).
    pub axial_layers: usize,
    /// Its centre's Y in the table frame (the long axis along X through it), mm.
    pub centre_y: f64,
}

/// A planned specimen program.
#[derive(Debug, Clone)]
pub struct SpecimenProgram {
    /// The machine moves.
    pub program: MachineProgram,
    /// Totals (the layers and perimeters are counted as the support phase's).
    pub stats: ProgramStats,
    /// Header lines for [`crate::gcode::write_gcode`] (through
    /// [`crate::pipeline::write_checked_program`]).
    pub header: Vec<String>,
    /// The specimens, in label order (increasing Y).
    pub specimens: Vec<PlacedSpecimen>,
    /// Layers per specimen.
    pub layers: usize,
    /// Fill line spacing of the radial and the axial layers, mm.
    pub spacing_mm: (f64, f64),
    /// Volume of one specimen (outline area × layers × layer height), mm³.
    pub volume_mm3: f64,
    /// Expected mass of all specimens, g.
    pub expected_mass_g: f64,
}

/// Why a specimen program cannot be made. Each message says what is wrong and how to fix it.
#[derive(Debug, Error)]
pub enum SpecimenError {
    /// Nothing to print.
    #[error("no specimen to print: --count must be at least 1 and --axial-layers must give at least one number of axial layers (e.g. 0,5,10,15,20)")]
    Empty,
    /// More axial layers than the specimen has.
    #[error("--axial-layers {asked} is more than the {layers} layers of the {thickness:.1} mm specimen at process.layer_height = {layer_height} mm: give 0 to {layers}")]
    TooManyAxial {
        /// The count asked for.
        asked: usize,
        /// Layers of the specimen.
        layers: usize,
        /// Its thickness, mm.
        thickness: f64,
        /// The profile's layer height, mm.
        layer_height: f64,
    },
    /// The layer height gives a thickness outside the standard's tolerance.
    #[error("process.layer_height = {layer_height} mm makes the specimen {layers} layers = {thickness:.3} mm thick, outside the standards' 4.0 ± 0.2 mm: use a layer height that divides 4 mm (0.1, 0.2, 0.25 mm)")]
    Thickness {
        /// The profile's layer height, mm.
        layer_height: f64,
        /// Layers.
        layers: usize,
        /// The thickness they make, mm.
        thickness: f64,
    },
    /// The bead is too wide to fill the specimen.
    #[error("process.path_width = {path_width} mm leaves no room for a fill inside the {kind} specimen's perimeter: use a bead narrower than a quarter of its {width:.1} mm width")]
    BeadTooWide {
        /// The profile's bead width, mm.
        path_width: f64,
        /// Which specimen, in words.
        kind: &'static str,
        /// Its narrowest width, mm.
        width: f64,
    },
    /// The specimens overhang the table disc.
    #[error("{count} {kind} specimen(s) {length:.0} mm long side by side ({gap} mm apart) reach {reach:.1} mm from the C axis, but the table (table.diameter = {diameter:.1} mm) reaches {radius:.1} mm: print {fit} per program (--count, or a shorter --axial-layers list), or use a profile with table.diameter of at least {needed:.0} mm (e.g. profiles/specimen-table.toml)", gap = GAP_MM)]
    OffTable {
        /// Specimens asked for.
        count: usize,
        /// Which, in words.
        kind: &'static str,
        /// Their length, mm.
        length: f64,
        /// Farthest outline point from the C axis, mm.
        reach: f64,
        /// The profile's table diameter, mm.
        diameter: f64,
        /// Its radius, mm.
        radius: f64,
        /// How many fit ("none" or a number).
        fit: String,
        /// The table diameter that would do, mm.
        needed: f64,
    },
    /// A move would leave the machine's limits.
    #[error("the {count} specimen(s) need machine {axis} from {lo:.1} to {hi:.1} mm, beyond limits.{axis_lower} = [{min:.1}, {max:.1}]: print fewer per program (--count, --axial-layers) or move kinematics.pivot")]
    OutOfLimits {
        /// Specimens asked for.
        count: usize,
        /// Axis, upper case.
        axis: &'static str,
        /// Axis, lower case.
        axis_lower: &'static str,
        /// Lowest value needed, mm.
        lo: f64,
        /// Highest value needed, mm.
        hi: f64,
        /// limits lower bound.
        min: f64,
        /// limits upper bound.
        max: f64,
    },
    /// The program builder refused a move.
    #[error(transparent)]
    Program(#[from] ProgramError),
}

/// Bead direction of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beads {
    /// Across the long axis (fill lines along Y).
    Radial,
    /// Along the long axis (fill lines along X).
    Axial,
}

impl Beads {
    /// The word in the comments.
    pub fn word(self) -> &'static str {
        match self {
            Beads::Radial => "radial",
            Beads::Axial => "axial",
        }
    }
}

/// Parallel fill lines over the region bounded by `rings`: along Y (`Beads::Radial`) at X
/// positions, or along X (`Beads::Axial`) at Y positions, n = round(W / `s0`) lines spaced
/// s = W / n over the region's extent W across them, each at the middle of its band. Returns
/// the segments (each line cut by the region's boundary) and s.
fn fill_lines(rings: &[Ring], beads: Beads, s0: f64) -> (Vec<[[f64; 2]; 2]>, f64) {
    // across: the coordinate the lines are spaced in; along: the one they run in
    let (across, along) = match beads {
        Beads::Radial => (0usize, 1usize),
        Beads::Axial => (1, 0),
    };
    let (lo, hi) = rings
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[across]), hi.max(p[across]))
        });
    if !(hi - lo).is_finite() || hi <= lo {
        return (Vec::new(), s0);
    }
    let n = (((hi - lo) / s0).round() as usize).max(1);
    let s = (hi - lo) / n as f64;
    let mut segs = Vec::new();
    for k in 0..n {
        let c = lo + s * (k as f64 + 0.5);
        let mut xs: Vec<f64> = Vec::new();
        for r in rings {
            for i in 0..r.len() {
                let (a, b) = (r[i], r[(i + 1) % r.len()]);
                if (a[across] <= c) != (b[across] <= c) {
                    let t = (c - a[across]) / (b[across] - a[across]);
                    xs.push(a[along] + t * (b[along] - a[along]));
                }
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            if pair[1] - pair[0] > 1e-3 {
                let mut p = [[0.0; 2]; 2];
                p[0][across] = c;
                p[0][along] = pair[0];
                p[1][across] = c;
                p[1][along] = pair[1];
                segs.push(p);
            }
        }
    }
    (segs, s)
}

/// Orders fill segments greedily: from `start`, always the segment with the nearest end next,
/// entered at that end (ties by index). Deterministic.
fn order_segments(segs: &[[[f64; 2]; 2]], start: [f64; 2]) -> Vec<[[f64; 2]; 2]> {
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut done = vec![false; segs.len()];
    let mut out = Vec::with_capacity(segs.len());
    let mut at = start;
    for _ in 0..segs.len() {
        let mut best: Option<(f64, usize, bool)> = None;
        for (i, s) in segs.iter().enumerate() {
            if done[i] {
                continue;
            }
            for (rev, end) in [(false, s[0]), (true, s[1])] {
                let di = d(at, end);
                if best.is_none_or(|b| di < b.0) {
                    best = Some((di, i, rev));
                }
            }
        }
        let Some((_, i, rev)) = best else { break };
        done[i] = true;
        let s = if rev {
            [segs[i][1], segs[i][0]]
        } else {
            segs[i]
        };
        at = s[1];
        out.push(s);
    }
    out
}

/// Plans the program of `job` on `profile` (see the module docs).
pub fn plan_specimens(
    job: &SpecimenJob,
    profile: &Profile,
) -> Result<SpecimenProgram, SpecimenError> {
    let kind = job.kind;
    let kind_word = match kind {
        SpecimenKind::Tensile => "tensile",
        SpecimenKind::Bending => "bending",
    };
    if job.count == 0 || job.axial_layers.is_empty() {
        return Err(SpecimenError::Empty);
    }
    let h = profile.process.layer_height;
    let w = profile.process.path_width;
    let layers = ((THICKNESS_MM / h).round() as usize).max(1);
    let thickness = layers as f64 * h;
    if (thickness - THICKNESS_MM).abs() > THICKNESS_TOL_MM + 1e-9 {
        return Err(SpecimenError::Thickness {
            layer_height: h,
            layers,
            thickness,
        });
    }
    if let Some(&asked) = job.axial_layers.iter().find(|&&n| n > layers) {
        return Err(SpecimenError::TooManyAxial {
            asked,
            layers,
            thickness,
            layer_height: h,
        });
    }
    // ---- placement: side by side along Y, centred on the C axis
    let (length, width) = kind.size();
    let total = job.count * job.axial_layers.len();
    let pitch = width + GAP_MM;
    let specimens: Vec<PlacedSpecimen> = job
        .axial_layers
        .iter()
        .flat_map(|&n| std::iter::repeat_n(n, job.count))
        .enumerate()
        .map(|(i, n)| PlacedSpecimen {
            label: i + 1,
            axial_layers: n,
            centre_y: (i as f64 - 0.5 * (total as f64 - 1.0)) * pitch,
        })
        .collect();
    let outline = kind.outline();
    let reach_of = |k: usize| {
        let half = 0.5 * (k as f64 - 1.0) * pitch;
        outline
            .iter()
            .map(|p| p[0].hypot(p[1].abs() + half))
            .fold(0.0, f64::max)
    };
    let radius = 0.5 * profile.table.diameter;
    let reach = reach_of(total);
    if reach > radius + 1e-9 {
        let fit = (1..total).rev().find(|&k| reach_of(k) <= radius);
        return Err(SpecimenError::OffTable {
            count: total,
            kind: kind_word,
            length,
            reach,
            diameter: profile.table.diameter,
            radius,
            fit: fit.map_or("none".to_string(), |k| format!("at most {k}")),
            needed: (2.0 * reach).ceil(),
        });
    }
    // ---- the limits: the outlines at the layer heights and the clearance height above them
    let kin = crate::kinematics::Kinematics::from_config(&profile.kinematics);
    let clear_z = thickness + profile.process.clearance;
    let half_y = 0.5 * (total as f64 - 1.0) * pitch + 0.5 * width;
    let corners = [
        Point3::new(-0.5 * length, -half_y, h),
        Point3::new(0.5 * length, half_y, clear_z),
    ];
    let (m0, m1) = (
        kin.forward(&corners[0], 0.0, 0.0),
        kin.forward(&corners[1], 0.0, 0.0),
    );
    let l = &profile.limits;
    for (axis, axis_lower, lo, hi, lim) in [
        ("X", "x", m0.x.min(m1.x), m0.x.max(m1.x), l.x),
        ("Y", "y", m0.y.min(m1.y), m0.y.max(m1.y), l.y),
        ("Z", "z", m0.z.min(m1.z), m0.z.max(m1.z), l.z),
    ] {
        if lo < lim[0] - 1e-9 || hi > lim[1] + 1e-9 {
            return Err(SpecimenError::OutOfLimits {
                count: total,
                axis,
                axis_lower,
                lo,
                hi,
                min: lim[0],
                max: lim[1],
            });
        }
    }
    // ---- perimeter and fills of one specimen (centred), shared by all
    let bead_too_wide = || SpecimenError::BeadTooWide {
        path_width: w,
        kind: kind_word,
        width: match kind {
            SpecimenKind::Tensile => T_B1,
            SpecimenKind::Bending => B_B,
        },
    };
    let s0 = bead_area(w, h) / h;
    let perimeter: Vec<Ring> = erode(std::slice::from_ref(&outline), 0.5 * w)
        .into_iter()
        .filter(|r| ring_area(r) > 0.0)
        .collect();
    let fill_region = erode(std::slice::from_ref(&outline), s0);
    if perimeter.is_empty() || fill_region.is_empty() {
        return Err(bead_too_wide());
    }
    let (radial, s_radial) = fill_lines(&fill_region, Beads::Radial, s0);
    let (axial, s_axial) = fill_lines(&fill_region, Beads::Axial, s0);
    if radial.is_empty() || axial.is_empty() {
        return Err(bead_too_wide());
    }
    // each fill's order from its lowest corner, printed forward or backward per layer
    let corner = |segs: &[[[f64; 2]; 2]]| {
        segs.iter()
            .flatten()
            .copied()
            .min_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])))
            .unwrap_or([0.0, 0.0])
    };
    let radial = order_segments(&radial, corner(&radial));
    let axial = order_segments(&axial, corner(&axial));
    let fil = profile.filament_area();
    let e_perimeter = bead_area(w, h) / fil;
    let e_fill = |s: f64| bead_area(w, h) * (s / s0) / fil;

    // ---- the program
    let to_machine = |x: f64, y: f64, z: f64| {
        let m = kin.forward(&Point3::new(x, y, z), 0.0, 0.0);
        Axes {
            x: m.x,
            y: m.y,
            z: m.z,
            a: 0.0,
            c: 0.0,
        }
    };
    let start = to_machine(0.0, 0.0, clear_z);
    let mut b = Builder::planar(profile, start)?;
    b.mark(Mark::Phase(Phase::Support));
    let mut loops = 0usize;
    fn travel_to(b: &mut Builder<'_>, to: Axes, hop: f64) -> Result<(), ProgramError> {
        let pos = b.pos();
        let d = (pos.x - to.x).hypot(pos.y - to.y);
        if d <= LINK_MM && (pos.z - to.z).abs() < 1e-9 {
            return b.travel_xy(to.x, to.y, "specimen fill link");
        }
        if d > 1e-9 || (pos.z - to.z).abs() > 1e-9 {
            b.retract()?;
            if b.pos().z < to.z + hop {
                b.lift_to(to.z + hop, "specimen z-hop")?;
            }
            b.travel_xy(to.x, to.y, "specimen travel")?;
            b.lift_to(to.z, "specimen descent")?;
            b.unretract()?;
        }
        Ok(())
    }
    fn extrude(
        b: &mut Builder<'_>,
        to: Axes,
        e_per_mm: f64,
        feed: f64,
        what: &str,
    ) -> Result<(), ProgramError> {
        let len = (to.xyz() - b.pos().xyz()).norm();
        b.push(MoveKind::Support, to, len * e_per_mm, feed, what)
    }
    let hop = 2.0 * h;
    for i in 0..layers {
        let z = (i + 1) as f64 * h;
        b.mark(Mark::SupportLayer {
            index: i,
            z_mm: z,
            tilted: None,
        });
        let feed = if i == 0 {
            profile.speed.first_layer
        } else {
            profile.speed.support
        } * 60.0;
        // serpentine over the specimens, layer by layer
        let order: Vec<&PlacedSpecimen> = if i % 2 == 0 {
            specimens.iter().collect()
        } else {
            specimens.iter().rev().collect()
        };
        for sp in order {
            let beads = if i + sp.axial_layers >= layers {
                Beads::Axial
            } else {
                Beads::Radial
            };
            let dy = sp.centre_y;
            b.mark(Mark::Specimen {
                label: sp.label,
                layer: i,
                axial: beads == Beads::Axial,
            });
            b.mark(Mark::Bead(BeadRole::Perimeter));
            for ring in &perimeter {
                let pos = b.pos();
                let here = kin.inverse(&pos.xyz(), 0.0, 0.0);
                let first = (0..ring.len())
                    .min_by(|&p, &q| {
                        let dp = (ring[p][0] - here.x).hypot(ring[p][1] + dy - here.y);
                        let dq = (ring[q][0] - here.x).hypot(ring[q][1] + dy - here.y);
                        dp.total_cmp(&dq).then(p.cmp(&q))
                    })
                    .unwrap_or(0);
                let pt = |k: usize| {
                    let p = ring[(first + k) % ring.len()];
                    to_machine(p[0], p[1] + dy, z)
                };
                travel_to(&mut b, pt(0), hop)?;
                for k in 1..=ring.len() {
                    extrude(&mut b, pt(k), e_perimeter, feed, "specimen perimeter")?;
                }
                loops += 1;
            }
            b.mark(Mark::Bead(match beads {
                Beads::Radial => BeadRole::Radial,
                Beads::Axial => BeadRole::Axial,
            }));
            let (segs, s) = match beads {
                Beads::Radial => (&radial, s_radial),
                Beads::Axial => (&axial, s_axial),
            };
            let here = kin.inverse(&b.pos().xyz(), 0.0, 0.0);
            let dist = |p: [f64; 2]| (p[0] - here.x).hypot(p[1] + dy - here.y);
            let forward = match (segs.first(), segs.last()) {
                (Some(f), Some(l)) => dist(f[0]) <= dist(l[1]),
                _ => true,
            };
            let seq: Vec<[[f64; 2]; 2]> = if forward {
                segs.clone()
            } else {
                segs.iter().rev().map(|g| [g[1], g[0]]).collect()
            };
            for g in seq {
                travel_to(&mut b, to_machine(g[0][0], g[0][1] + dy, z), hop)?;
                let to = to_machine(g[1][0], g[1][1] + dy, z);
                extrude(&mut b, to, e_fill(s), feed, "specimen fill")?;
            }
        }
    }
    b.mark(Mark::Phase(Phase::End));
    b.retract()?;
    let top = to_machine(0.0, 0.0, clear_z).z;
    if b.pos().z < top {
        b.lift_to(top, "lift after the specimens")?;
    }
    let (program, stats) = b.finish(layers, loops);

    // ---- header
    let volume = kind.area_mm2() * thickness;
    let mass_one = volume * profile.filament.density / 1000.0;
    let expected_mass_g = mass_one * total as f64;
    let mut header = vec![
        format!(
            "pipeslice {}: test specimens, planar at A = 0, C = 0 (Zhang et al., Applied Sciences 2020, 10(13):4680, section 4.2.2)",
            env!("CARGO_PKG_VERSION")
        ),
        format!("standard: {}", kind.standard()),
        format!("dimensions: {}", kind.dimensions()),
        format!(
            "layers: {layers} of {h:.3} mm ({thickness:.3} mm); radial layers have their beads across the long axis (machine Y), axial layers along it (machine X); each specimen's first layers radial, its last N axial"
        ),
        format!(
            "beads: {w:.3} mm × {h:.3} mm, cross-section {:.5} mm²; one perimeter {:.3} mm inside the outline; fill spacing radial {s_radial:.4} mm, axial {s_axial:.4} mm (bead cross-section / layer height = {s0:.4} mm, rounded to whole lines)",
            bead_area(w, h),
            0.5 * w
        ),
    ];
    header.splice(1..1, crate::gcode::header::profile_lines(profile));
    for sp in &specimens {
        let c = to_machine(0.0, sp.centre_y, 0.0);
        let split = if sp.axial_layers == 0 {
            format!("all {layers} layers radial")
        } else if sp.axial_layers == layers {
            format!("all {layers} layers axial")
        } else {
            format!(
                "layers 1–{} radial, {}–{layers} axial",
                layers - sp.axial_layers,
                layers - sp.axial_layers + 1
            )
        };
        header.push(format!(
            "specimen {} of {total}: {} axial layers, {} radial ({split}); centre X {:.3} Y {:.3}",
            sp.label,
            sp.axial_layers,
            layers - sp.axial_layers,
            c.x,
            c.y
        ));
    }
    header.push(format!(
        "expected mass: {mass_one:.2} g per specimen ({volume:.1} mm³ at filament.density {} g/cm³), {expected_mass_g:.2} g for {total}",
        profile.filament.density
    ));
    header.push(format!(
        "filament: {:.1} mm, {:.2} g ({} extruding moves)",
        stats.filament_mm, stats.mass_g, stats.extrusions
    ));
    Ok(SpecimenProgram {
        program,
        stats,
        header,
        specimens,
        layers,
        spacing_mm: (s_radial, s_axial),
        volume_mm3: volume,
        expected_mass_g,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn dumbbell_outline_is_the_exact_1a_geometry() {
        let o = SpecimenKind::Tensile.outline();
        assert!(ring_area(&o) > 0.0, "counter-clockwise");
        // the polygon's area approaches the exact one from inside (chords of concave arcs lie
        // outside them; the arcs bound the region from outside: chords are inside the circle)
        let exact = SpecimenKind::Tensile.area_mm2();
        assert_relative_eq!(ring_area(&o), exact, max_relative = 1e-4);
        // broad portions 109.33 mm apart (ISO 527-2: l2 = 109.3 ± 3.2)
        assert_relative_eq!(2.0 * tensile_arc_end_x(), 109.33, epsilon = 0.01);
        // every arc point at 24 mm from its centre, the narrow edges at ±5, ends at ±10
        for p in &o {
            let (x, y) = (p[0].abs(), p[1].abs());
            assert!(x <= 85.0 + 1e-12 && y <= 10.0 + 1e-12);
            if x > 40.0 + 1e-9 && x < tensile_arc_end_x() - 1e-9 {
                assert_relative_eq!((x - 40.0).hypot(29.0 - y), 24.0, epsilon = 1e-9);
            }
            if x < 40.0 {
                assert_relative_eq!(y, 5.0, epsilon = 1e-12);
            }
        }
        assert_relative_eq!(SpecimenKind::Bending.area_mm2(), 800.0);
        assert_relative_eq!(ring_area(&SpecimenKind::Bending.outline()), 800.0);
    }

    #[test]
    fn fill_lines_cover_the_region_in_bands() {
        for kind in [SpecimenKind::Tensile, SpecimenKind::Bending] {
            let o = kind.outline();
            let region = erode(std::slice::from_ref(&o), 0.357);
            let area: f64 = region.iter().map(ring_area).sum();
            for beads in [Beads::Radial, Beads::Axial] {
                let (segs, s) = fill_lines(&region, beads, 0.357);
                assert!((s - 0.357).abs() < 0.357 / segs.len().min(20) as f64);
                let covered: f64 = segs
                    .iter()
                    .map(|g| (g[1][0] - g[0][0]).hypot(g[1][1] - g[0][1]) * s)
                    .sum();
                assert_relative_eq!(covered, area, max_relative = 0.01);
                for g in &segs {
                    let d = [g[1][0] - g[0][0], g[1][1] - g[0][1]];
                    match beads {
                        Beads::Radial => assert_eq!(d[0], 0.0),
                        Beads::Axial => assert_eq!(d[1], 0.0),
                    }
                }
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(14),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Any bead (w, h) and any bar: the fill lines' bands cover the fill region within 1 %,
        /// each line along its direction, spaced within 1/(2n) of s₀ = bead_area / h.
        #[test]
        fn fill_bands_cover_any_bar(
            w in 0.25..0.8f64, hf in 0.2..0.9f64, lx in 20.0..120.0f64, ly in 5.0..30.0f64,
            axial in proptest::bool::ANY,
        ) {
            let h = w * hf;
            let s0 = bead_area(w, h) / h;
            let bar: Ring = vec![[0.0, 0.0], [lx, 0.0], [lx, ly], [0.0, ly]];
            let region = erode(std::slice::from_ref(&bar), s0);
            let area: f64 = region.iter().map(ring_area).sum();
            let beads = if axial { Beads::Axial } else { Beads::Radial };
            let (segs, s) = fill_lines(&region, beads, s0);
            let width = if axial { ly } else { lx } - 2.0 * s0;
            let n = (width / s0).round();
            proptest::prop_assert!((s - s0).abs() <= 0.5 * s0 / n + 1e-9, "s {s} s0 {s0}");
            let covered: f64 = segs
                .iter()
                .map(|g| (g[1][0] - g[0][0]).hypot(g[1][1] - g[0][1]) * s)
                .sum();
            proptest::prop_assert!((covered / area - 1.0).abs() < 0.01, "{covered} of {area}");
        }
    }

    #[test]
    fn greedy_order_visits_every_segment_once() {
        let segs = vec![
            [[0.0, 0.0], [0.0, 1.0]],
            [[2.0, 0.0], [2.0, 1.0]],
            [[1.0, 0.0], [1.0, 1.0]],
        ];
        let o = order_segments(&segs, [0.0, 0.0]);
        assert_eq!(
            o,
            vec![
                [[0.0, 0.0], [0.0, 1.0]],
                [[1.0, 1.0], [1.0, 0.0]],
                [[2.0, 0.0], [2.0, 1.0]],
            ]
        );
    }

    #[test]
    fn refusals_say_what_to_change() {
        let p = Profile::embedded_default();
        let job = |kind, axial_layers: Vec<usize>, count| SpecimenJob {
            kind,
            axial_layers,
            count,
        };
        let e = plan_specimens(&job(SpecimenKind::Tensile, vec![0], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::OffTable { .. }), "{e}");
        assert!(
            e.to_string().contains("table.diameter of at least 172"),
            "{e}"
        );
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![21], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(e.to_string().contains("give 0 to 20"), "{e}");
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::Empty));
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![0, 5, 10, 15, 20], 5), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(e.to_string().contains("at most 4"), "{e}");
        let mut q = p.clone();
        q.process.layer_height = 0.9; // 4 layers = 3.6 mm
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![0], 1), &q)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::Thickness { .. }), "{e}");
    }

    #[test]
    fn the_extruded_volume_is_the_specimens_volume() {
        let mut p = Profile::embedded_default();
        p.table.diameter = 220.0;
        for kind in [SpecimenKind::Tensile, SpecimenKind::Bending] {
            let r = plan_specimens(
                &SpecimenJob {
                    kind,
                    axial_layers: vec![0, 10, 20],
                    count: 1,
                },
                &p,
            )
            .unwrap();
            let v = r.stats.filament_mm * p.filament_area();
            assert_relative_eq!(v, 3.0 * r.volume_mm3, max_relative = 0.01);
            assert_eq!(r.layers, 20);
            assert_eq!(r.stats.support_loops, 60);
        }
    }
}
