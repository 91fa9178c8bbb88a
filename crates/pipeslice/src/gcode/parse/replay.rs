//! What a replayed program is: its moves between absolute machine positions (with the modes and
//! feed basis each ran under), mode changes, parse issues and dwells.

use crate::kinematics::Axes;
use serde::Serialize;

use super::EPS_DEG;

/// What a replayed move does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum ReplayKind {
    /// Linear motion without filament (A/C may turn along).
    Travel,
    /// Positive filament with motion (linear and/or rotary).
    Extrude,
    /// Negative filament (with or without motion).
    Retract,
    /// Positive filament without any motion.
    Unretract,
    /// A and/or C only.
    Rotate,
}

/// What the `F` of a move is measured in (Marlin's rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FeedBasis {
    /// mm/min of the X/Y/Z path (X, Y or Z move).
    Linear,
    /// degrees/min of the A/C path (only A/C move).
    Rotary,
    /// filament mm/min (only E moves).
    Filament,
}

/// Print phase, from the `;PHASE:` comments (Unknown without them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// No `;PHASE:` comment seen yet.
    #[default]
    Unknown,
    /// The planar support tube.
    Support,
    /// Tilting the table between the phases.
    Tilt,
    /// The axial layers.
    Axial,
    /// End code.
    End,
}

/// One move of the replay, between absolute machine positions.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayMove {
    /// 1-based line number in the text.
    pub line: usize,
    /// Machine position before the move.
    pub from: Axes,
    /// Machine position after the move.
    pub to: Axes,
    /// False when X, Y or Z of `from` is unknown (after `G28`, before the first absolute move):
    /// then `from` holds `to`'s value for those axes and the sweep cannot be checked.
    pub from_known: bool,
    /// Filament fed, mm (negative = retraction).
    pub e: f64,
    /// Feed in units/min of [`ReplayMove::basis`]; `None` when no `F` was ever given.
    pub feed: Option<f64>,
    /// What `feed` measures.
    pub basis: FeedBasis,
    /// What the move does.
    pub kind: ReplayKind,
    /// `G0` (true) or `G1`.
    pub rapid: bool,
    /// `G91` was in force.
    pub relative_xyz: bool,
    /// E was relative (`M83` or `G91`).
    pub relative_e: bool,
    /// Phase from the structure comments.
    pub phase: Phase,
    /// Layer number from `;LAYER:` comments.
    pub layer: Option<u32>,
    /// `(layer, path)` from `;PATH:` comments.
    pub path: Option<(u32, u32)>,
}

impl ReplayMove {
    /// The move's change on each axis, in the order of the profile's `max_feed`/`max_accel`:
    /// X, Y, Z (mm), A, C (degrees), E (mm of filament).
    pub fn axis_delta(&self) -> [f64; 6] {
        [
            self.to.x - self.from.x,
            self.to.y - self.from.y,
            self.to.z - self.from.z,
            self.to.a - self.from.a,
            self.to.c - self.from.c,
            self.e,
        ]
    }

    /// Length of the X/Y/Z motion, mm.
    pub fn xyz_length(&self) -> f64 {
        (self.to.xyz() - self.from.xyz()).norm()
    }

    /// Length of the A/C motion, degrees.
    pub fn ac_length(&self) -> f64 {
        let da = self.to.a - self.from.a;
        let dc = self.to.c - self.from.c;
        (da * da + dc * dc).sqrt()
    }

    /// True when A or C changes.
    pub fn turns(&self) -> bool {
        (self.to.a - self.from.a).abs() > EPS_DEG || (self.to.c - self.from.c).abs() > EPS_DEG
    }
}

/// A change of interpretation mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ModeKind {
    /// `G90`
    AbsolutePositions,
    /// `G91`
    RelativePositions,
    /// `M82`
    AbsoluteE,
    /// `M83`
    RelativeE,
    /// `G21`
    Millimetres,
    /// `G20`
    Inches,
    /// `G92` (set position)
    SetPosition,
    /// `G28` (home)
    Home,
}

/// One mode change with its line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ModeChange {
    /// 1-based line.
    pub line: usize,
    /// What changed.
    pub kind: ModeKind,
}

/// What is wrong with a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum ParseIssueKind {
    /// A word's number does not parse (`X1.2.3`, `X` alone).
    BadNumber,
    /// A word's number is NaN or infinite.
    NonFinite,
    /// A G0/G1 word other than X Y Z A C E F.
    UnknownWord,
    /// The same word twice on one move.
    DuplicateWord,
    /// A command this reader does not replay (arcs G2/G3, unknown G codes): positions after it
    /// may be wrong.
    Unsupported,
    /// Parameters without a command, or text that is not a word.
    Malformed,
}

/// One problem of one line.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ParseIssue {
    /// 1-based line.
    pub line: usize,
    /// What kind of problem.
    pub kind: ParseIssueKind,
    /// What is wrong and how to fix it.
    pub message: String,
}

/// A `G4` dwell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Dwell {
    /// 1-based line.
    pub line: usize,
    /// Seconds.
    pub seconds: f64,
}

/// The replay of a whole program.
#[derive(Debug, Clone, Default)]
pub struct Replay {
    /// Moves in program order (lines that change nothing, like `G1 F1800`, make no move).
    pub moves: Vec<ReplayMove>,
    /// Mode changes in order.
    pub modes: Vec<ModeChange>,
    /// Problems, in line order.
    pub issues: Vec<ParseIssue>,
    /// Dwells.
    pub dwells: Vec<Dwell>,
    /// Number of lines in the text.
    pub lines: usize,
}
