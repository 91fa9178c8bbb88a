//! Pictures of a G-code program (`pipeslice preview`): two panels side by side.
//!
//! - **Part frame** (left, what gets built, like the paper's Fig. 14a): every extruding move's
//!   tips mapped back into the part frame through the inverse kinematics at the move's A/C;
//!   the support tube in one colour, the axial layers shaded by layer.
//! - **Machine frame** (right, what the nozzle does, Fig. 14b): the same moves at their machine
//!   X Y Z, travels in light grey.
//!
//! Each panel has a title, a legend, a scale bar and an axis triad. Views: [`View::Iso`]
//! (three-quarter, default), [`View::Front`] (X right, Z up), [`View::Top`] (X right, Y up),
//! [`View::Side`] (Y right, Z up). The picture is a display list rendered to PNG with tiny-skia
//! or written as SVG text; text uses a built-in 5×7 bitmap font. Same input → same bytes.
//! Phases come from the writer's `;PHASE:` comments, else from A (A = 0: support). A specimen
//! program's `;TYPE:perimeter|radial|axial` comments colour its beads by direction.
//!
//! The submodules (private; the public items are re-exported here): `scene` (the G-code replayed
//! into part- and machine-frame segments, the table and head outlines, [`render`]), `picture`
//! (the display list, views, panels with legend, scale bar and triad), `colour` (palette, layer
//! ramp, bead types, the lean colouring [`lean_per_move`]), `font` (the 5×7 bitmap font), `png`
//! and `svg` (the two encodings of a picture).

mod colour;
mod font;
mod picture;
mod png;
mod scene;
mod svg;

pub use colour::{
    lean_per_move, Rgb, HEAD, MARK, SPECIMEN_AXIAL, SPECIMEN_PERIMETER, SPECIMEN_RADIAL, TABLE,
};
pub use picture::Picture;
pub use scene::render;
use thiserror::Error;

/// Projection of both panels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum View {
    /// Three-quarter view from the front left, above.
    #[default]
    Iso,
    /// Along +Y: X right, Z up.
    Front,
    /// From above: X right, Y up.
    Top,
    /// Along −X: Y right, Z up.
    Side,
}

/// Which moves to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PhaseFilter {
    /// The support tube only.
    Support,
    /// The axial layers only.
    Axial,
    /// Everything.
    #[default]
    All,
}

/// Options of [`render`].
#[derive(Debug, Clone)]
pub struct PreviewOptions {
    /// Picture width, px (both panels).
    pub width: u32,
    /// Picture height, px.
    pub height: u32,
    /// Projection.
    pub view: View,
    /// Phases drawn.
    pub phase: PhaseFilter,
    /// Draw travels (light grey, machine panel).
    pub travels: bool,
    /// Lines of the G-code to mark in red: the violations `pipeslice check` found (collisions,
    /// limits...). Extruding and travel moves on these lines are drawn red in both panels
    /// (extruding ones) or the machine panel, other moves (rotations, retractions) as a red
    /// cross at the nozzle tip.
    pub marks: Vec<usize>,
    /// Colour the axial moves by the nozzle's lean off the model's surface normal instead of by
    /// layer: (G-code line, lean in degrees) of the extruding axial moves, sorted by line
    /// ([`lean_per_move`]); the ramp runs from 0° to the head's lean budget (a larger lean is
    /// drawn in its last colour).
    pub lean_deg: Option<Vec<(usize, f64)>>,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            width: 1600,
            height: 800,
            view: View::Iso,
            phase: PhaseFilter::All,
            travels: true,
            marks: Vec::new(),
            lean_deg: None,
        }
    }
}

/// Why no picture was made.
#[derive(Debug, Error)]
pub enum PreviewError {
    /// Nothing to draw.
    #[error("the G-code has no extruding moves in the {0} phase: nothing to draw; check the E words (M82/M83) or choose another --phase")]
    Empty(&'static str),
    /// Bad size.
    #[error("picture size {0}×{1} px is not drawable: use 400–8000 px wide and 200–8000 px high")]
    Size(u32, u32),
    /// tiny-skia could not allocate or encode.
    #[error("could not make the PNG ({0}): try a smaller picture size")]
    Png(String),
}
