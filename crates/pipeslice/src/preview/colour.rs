//! Colours of the preview: the palette, the axial layer ramp, the specimen's bead types (from the
//! `;TYPE:` comments) and the lean colouring: the nozzle's lean off the model's surface normal
//! per axial move ([`lean_per_move`], the figure of `check --model`'s lean histogram).

/// The figures `preview --color lean` colours the axial moves by, `check --model`'s lean
/// histogram's: measured against the model's wall, the end faces left out.
pub use crate::check::lean_per_move;

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

pub(super) const BACKGROUND: Rgb = Rgb(255, 255, 255);
pub(super) const INK: Rgb = Rgb(30, 30, 30);
pub(super) const GREY: Rgb = Rgb(120, 120, 120);
pub(super) const TRAVEL: Rgb = Rgb(205, 205, 205);
pub(super) const SUPPORT: Rgb = Rgb(96, 132, 186);
/// Specimen programs ([`crate::specimen`], `;TYPE:` comments): radial beads (across the
/// specimen, like the support tube's planar layers), axial beads (along it), perimeters.
pub const SPECIMEN_RADIAL: Rgb = SUPPORT;
/// See [`SPECIMEN_RADIAL`].
pub const SPECIMEN_AXIAL: Rgb = Rgb(232, 128, 32);
/// See [`SPECIMEN_RADIAL`].
pub const SPECIMEN_PERIMETER: Rgb = Rgb(150, 150, 150);

/// The colour of each line's bead type from the `;TYPE:perimeter|radial|axial` comments of a
/// specimen program (index: 1-based line number; empty without such comments).
pub(super) fn bead_type_colors(text: &str) -> Vec<Option<Rgb>> {
    use crate::gcode::{bead_word, LAYER_TAG, PHASE_TAG, TYPE_TAG};
    use crate::kinematics::BeadRole;
    fn tag<'a>(l: &'a str, t: &str) -> Option<&'a str> {
        l.strip_prefix(';')
            .and_then(|c| c.strip_prefix(t))
            .map(str::trim)
    }
    if !text.lines().any(|l| tag(l.trim(), TYPE_TAG).is_some()) {
        return Vec::new();
    }
    let mut cur = None;
    let mut v = vec![None];
    for l in text.lines() {
        let l = l.trim();
        if let Some(t) = tag(l, TYPE_TAG) {
            cur = [
                (BeadRole::Perimeter, SPECIMEN_PERIMETER),
                (BeadRole::Radial, SPECIMEN_RADIAL),
                (BeadRole::Axial, SPECIMEN_AXIAL),
            ]
            .into_iter()
            .find(|(b, _)| bead_word(*b) == t)
            .map(|(_, c)| c);
        } else if tag(l, PHASE_TAG).is_some() || tag(l, LAYER_TAG).is_some() {
            cur = None;
        }
        v.push(cur);
    }
    v
}

/// Violations (`PreviewOptions::marks`).
pub const MARK: Rgb = Rgb(230, 0, 0);
/// The rotary table's outline, machine panel.
pub const TABLE: Rgb = Rgb(150, 110, 60);
/// The print head's outline, machine panel.
pub const HEAD: Rgb = Rgb(70, 70, 70);
pub(super) const AXIS_COLORS: [Rgb; 3] = [Rgb(210, 40, 40), Rgb(30, 150, 50), Rgb(40, 70, 210)];
/// Axial layer colour ramp (warm: violet → red → orange → yellow).
pub(super) const RAMP: [Rgb; 4] = [
    Rgb(110, 30, 110),
    Rgb(190, 50, 70),
    Rgb(235, 110, 30),
    Rgb(245, 190, 30),
];

pub(super) fn ramp(t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let i = (t.floor() as usize).min(RAMP.len() - 2);
    let f = t - i as f64;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    Rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn ramp_ends() {
        assert_eq!(ramp(0.0), RAMP[0]);
        assert_eq!(ramp(1.0), RAMP[3]);
    }
}
