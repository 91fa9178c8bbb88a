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
//! [`bead_area`](crate::kinematics::program::bead_area)`(w, h)` = (w − h)·h + π h²/4: one bead per s₀ = bead_area / h of width fills a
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
//!
//! The submodules (private; the public items are re-exported here): `outline` (the specimens'
//! exact outlines and areas), `fill` (the bead directions, the fill lines at spacing s₀ and their
//! greedy order), `plan` (placement, the table and limit checks, the program and its header,
//! [`plan_specimens`]).

mod fill;
mod outline;
mod plan;

pub use fill::Beads;
pub use outline::SpecimenKind;
pub use plan::plan_specimens;

use crate::kinematics::program::ProgramError;
use crate::kinematics::{MachineProgram, ProgramStats};
use thiserror::Error;

/// Nominal thickness of both specimens (ISO 527-2 1A and ISO 178: 4.0 ± 0.2 mm), mm.
pub const THICKNESS_MM: f64 = 4.0;
/// Tolerance of the thickness (both standards), mm.
pub const THICKNESS_TOL_MM: f64 = 0.2;
/// Gap between neighbouring specimens on the table, mm.
pub const GAP_MM: f64 = 5.0;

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
