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

use crate::gcode::parse::{self, Phase, ReplayKind};
use crate::kinematics::Kinematics;
use crate::profile::Profile;
use nalgebra::{Point3, Vector3};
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

/// The lean of the nozzle off the model's surface normal at the end of every extruding move of
/// the axial phase, (G-code line, degrees), sorted by line: the figure `pipeslice check
/// --model` makes its lean histogram of. `mesh` is the model in the table frame (as `check`
/// takes it).
pub fn lean_per_move(text: &str, profile: &Profile, mesh: &crate::mesh::Mesh) -> Vec<(usize, f64)> {
    let replay = parse::parse(text);
    let kin = Kinematics::from_config(&profile.kinematics);
    let md = crate::check::MeshDistance::new(mesh);
    let mut out: Vec<(usize, f64)> = replay
        .moves
        .iter()
        .filter(|m| m.kind == ReplayKind::Extrude && m.phase == Phase::Axial)
        .filter_map(|m| {
            let p = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
            let axis = kin.inverse_dir(&Vector3::z(), m.to.a, m.to.c);
            let n = md.closest_normal(&p)?;
            Some((m.line, axis.dot(&n).clamp(-1.0, 1.0).acos().to_degrees()))
        })
        .collect();
    out.sort_by_key(|x| x.0);
    out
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

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

#[derive(Debug, Clone, PartialEq)]
enum Item {
    Line {
        pts: Vec<(f32, f32)>,
        color: Rgb,
        width: f32,
    },
    Rect {
        x: f32,
        y: f32,
        w: f32,
        h: f32,
        color: Rgb,
    },
    Text {
        x: f32,
        y: f32,
        px: f32,
        text: String,
        color: Rgb,
    },
}

/// A rendered picture (a display list).
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    items: Vec<Item>,
}

const BACKGROUND: Rgb = Rgb(255, 255, 255);
const INK: Rgb = Rgb(30, 30, 30);
const GREY: Rgb = Rgb(120, 120, 120);
const TRAVEL: Rgb = Rgb(205, 205, 205);
const SUPPORT: Rgb = Rgb(96, 132, 186);
/// Specimen programs ([`crate::specimen`], `;TYPE:` comments): radial beads (across the
/// specimen, like the support tube's planar layers), axial beads (along it), perimeters.
pub const SPECIMEN_RADIAL: Rgb = SUPPORT;
/// See [`SPECIMEN_RADIAL`].
pub const SPECIMEN_AXIAL: Rgb = Rgb(232, 128, 32);
/// See [`SPECIMEN_RADIAL`].
pub const SPECIMEN_PERIMETER: Rgb = Rgb(150, 150, 150);

/// The colour of each line's bead type from the `;TYPE:perimeter|radial|axial` comments of a
/// specimen program (index: 1-based line number; empty without such comments).
fn bead_type_colors(text: &str) -> Vec<Option<Rgb>> {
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
const AXIS_COLORS: [Rgb; 3] = [Rgb(210, 40, 40), Rgb(30, 150, 50), Rgb(40, 70, 210)];
/// Axial layer colour ramp (warm: violet → red → orange → yellow).
const RAMP: [Rgb; 4] = [
    Rgb(110, 30, 110),
    Rgb(190, 50, 70),
    Rgb(235, 110, 30),
    Rgb(245, 190, 30),
];

fn ramp(t: f64) -> Rgb {
    let t = t.clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let i = (t.floor() as usize).min(RAMP.len() - 2);
    let f = t - i as f64;
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    let mix = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * f).round() as u8;
    Rgb(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// 5×7 glyphs, rows top to bottom, bit 4 = leftmost column.
const FONT: &[(char, [u8; 7])] = &[
    ('A', [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('B', [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E]),
    ('C', [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E]),
    ('D', [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E]),
    ('E', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F]),
    ('F', [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10]),
    ('G', [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F]),
    ('H', [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11]),
    ('I', [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('J', [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C]),
    ('K', [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11]),
    ('L', [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F]),
    ('M', [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11]),
    ('N', [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11]),
    ('O', [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('P', [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10]),
    ('Q', [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D]),
    ('R', [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11]),
    ('S', [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E]),
    ('T', [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04]),
    ('U', [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E]),
    ('V', [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04]),
    ('W', [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A]),
    ('X', [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11]),
    ('Y', [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04]),
    ('Z', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F]),
    ('0', [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E]),
    ('1', [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E]),
    ('2', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F]),
    ('3', [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E]),
    ('4', [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02]),
    ('5', [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E]),
    ('6', [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E]),
    ('7', [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08]),
    ('8', [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E]),
    ('9', [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C]),
    ('.', [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C]),
    (',', [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08]),
    ('-', [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00]),
    ('+', [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00]),
    (':', [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00]),
    ('/', [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00]),
    ('(', [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02]),
    (')', [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08]),
    ('=', [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00]),
    ('%', [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03]),
    ('_', [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F]),
    ('°', [0x0C, 0x12, 0x12, 0x0C, 0x00, 0x00, 0x00]),
    ('×', [0x00, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x00]),
    ('?', [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04]),
    (' ', [0x00; 7]),
];

fn glyph(c: char) -> [u8; 7] {
    let c = c.to_ascii_uppercase();
    FONT.iter()
        .find(|(g, _)| *g == c)
        .or_else(|| FONT.iter().find(|(g, _)| *g == '?'))
        .map(|(_, b)| *b)
        .unwrap_or([0; 7])
}

/// Width of `text` in px with font pixel size `px` (6 columns per glyph, the last gap dropped).
fn text_width(text: &str, px: f32) -> f32 {
    let n = text.chars().count() as f32;
    (n * 6.0 - 1.0).max(0.0) * px
}

/// Filled squares of a text: (x, y, size).
fn text_pixels(x: f32, y: f32, px: f32, text: &str) -> Vec<(f32, f32)> {
    let mut out = Vec::new();
    for (i, c) in text.chars().enumerate() {
        let g = glyph(c);
        let gx = x + i as f32 * 6.0 * px;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    out.push((gx + col as f32 * px, y + row as f32 * px));
                }
            }
        }
    }
    out
}

/// The projection of a view: (right, up) screen directions.
fn view_axes(view: View) -> (Vector3<f64>, Vector3<f64>) {
    match view {
        View::Front => (Vector3::x(), Vector3::z()),
        View::Top => (Vector3::x(), Vector3::y()),
        View::Side => (Vector3::y(), Vector3::z()),
        View::Iso => {
            let az = 35f64.to_radians();
            let el = 28f64.to_radians();
            // camera looks from (−sin az, −cos az, ·) towards the origin, elevated by `el`
            let right = Vector3::new(az.cos(), -az.sin(), 0.0);
            let fwd = Vector3::new(az.sin(), az.cos(), 0.0);
            let up = Vector3::z() * el.cos() - fwd * el.sin();
            (right, up)
        }
    }
}

fn view_name(view: View) -> &'static str {
    match view {
        View::Iso => "ISO",
        View::Front => "FRONT",
        View::Top => "TOP",
        View::Side => "SIDE",
    }
}

/// A polyline to paint: points, colour, width, mean depth, order of creation.
type Run = (Vec<(f32, f32)>, Rgb, f32, f64, usize);

/// One drawn segment.
struct Seg {
    a: Point3<f64>,
    b: Point3<f64>,
    color: Rgb,
    width: f32,
}

/// Largest 1, 2 or 5 × 10^k not above `x`.
fn nice(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 || !x.is_finite() {
        return 1.0;
    }
    let k = x.log10().floor();
    let b = 10f64.powf(k);
    for m in [5.0, 2.0, 1.0] {
        if m * b <= x {
            return m * b;
        }
    }
    b
}

impl Picture {
    fn new(width: u32, height: u32) -> Picture {
        Picture {
            width,
            height,
            items: Vec::new(),
        }
    }

    fn text(&mut self, x: f32, y: f32, px: f32, text: &str, color: Rgb) {
        self.items.push(Item::Text {
            x,
            y,
            px,
            text: text.to_string(),
            color,
        });
    }

    fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: Rgb) {
        self.items.push(Item::Rect { x, y, w, h, color });
    }

    fn line(&mut self, pts: Vec<(f32, f32)>, color: Rgb, width: f32) {
        if pts.len() >= 2 {
            self.items.push(Item::Line { pts, color, width });
        }
    }

    /// Draws one panel: segments projected and fitted into the box (x0, y0, w, h).
    #[allow(clippy::too_many_arguments)]
    fn panel(
        &mut self,
        x0: f32,
        w: f32,
        h: f32,
        title: &str,
        subtitle: &str,
        segs: &[Seg],
        view: View,
        legend: &[(Rgb, String)],
        ramp_legend: Option<&(&str, String, String)>,
    ) {
        let (right, up) = view_axes(view);
        let proj = |p: &Point3<f64>| (p.coords.dot(&right), p.coords.dot(&up));
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for s in segs {
            for p in [&s.a, &s.b] {
                let (u, v) = proj(p);
                lo = (lo.0.min(u), lo.1.min(v));
                hi = (hi.0.max(u), hi.1.max(v));
            }
        }
        let margin = 30.0f32;
        let top = 150.0f32;
        let bottom = 90.0f32;
        let aw = (w - 2.0 * margin) as f64;
        let ah = (h - top - bottom) as f64;
        let bw = (hi.0 - lo.0).max(1e-6);
        let bh = (hi.1 - lo.1).max(1e-6);
        let scale = (aw / bw).min(ah / bh);
        let cx = x0 as f64 + margin as f64 + 0.5 * aw;
        let cy = top as f64 + 0.5 * ah;
        let mu = 0.5 * (lo.0 + hi.0);
        let mv = 0.5 * (lo.1 + hi.1);
        let to_px = |p: &Point3<f64>| {
            let (u, v) = proj(p);
            (
                (cx + (u - mu) * scale) as f32,
                (cy - (v - mv) * scale) as f32,
            )
        };
        // frame and title
        self.line(
            vec![
                (x0 + 8.0, 8.0),
                (x0 + w - 8.0, 8.0),
                (x0 + w - 8.0, h - 8.0),
                (x0 + 8.0, h - 8.0),
                (x0 + 8.0, 8.0),
            ],
            Rgb(200, 200, 200),
            1.0,
        );
        self.text(x0 + 24.0, 22.0, 3.0, title, INK);
        self.text(x0 + 24.0, 52.0, 2.0, subtitle, GREY);
        // legend
        let mut ly = 76.0f32;
        let mut lx = x0 + 24.0;
        for (c, label) in legend {
            self.rect(lx, ly, 26.0, 12.0, *c);
            self.text(lx + 34.0, ly, 2.0, label, INK);
            lx += 34.0 + text_width(label, 2.0) + 28.0;
        }
        if let Some((what, first, last)) = ramp_legend {
            // the colour ramp: the layer numbers of the `;LAYER:axial k` comments, or the lean
            ly += 24.0;
            lx = x0 + 24.0;
            self.text(lx, ly, 2.0, what, INK);
            let rx = lx + text_width(what, 2.0) + 14.0;
            self.text(rx, ly, 2.0, first, INK);
            let bx = rx + text_width(first, 2.0) + 8.0;
            let steps = 40;
            for i in 0..steps {
                let t = i as f64 / (steps - 1) as f64;
                self.rect(bx + i as f32 * 4.0, ly, 4.0, 14.0, ramp(t));
            }
            self.text(bx + steps as f32 * 4.0 + 8.0, ly, 2.0, last, INK);
        }
        // content: merge connected runs of one colour into polylines, then paint them far to
        // near (by mean depth), beads lightened with distance so the form reads
        let toward = right.cross(&up);
        let mut runs: Vec<Run> = Vec::new();
        let mut cur: Vec<(f32, f32)> = Vec::new();
        let mut cur_color = INK;
        let mut cur_width = 1.0f32;
        let mut depth_sum = 0.0f64;
        // runs are cut into short chunks so that far-to-near painting is right locally
        let mut run_len = 0.0f64;
        let chunk = (bw * bw + bh * bh).sqrt() / 100.0;
        let flush =
            |pts: Vec<(f32, f32)>, color: Rgb, width: f32, depth_sum: f64, runs: &mut Vec<_>| {
                if pts.len() >= 2 {
                    let d = depth_sum / (pts.len() - 1) as f64;
                    let n = runs.len();
                    runs.push((pts, color, width, d, n));
                }
            };
        for s in segs {
            let a = to_px(&s.a);
            let b = to_px(&s.b);
            let joined = cur
                .last()
                .is_some_and(|l| (l.0 - a.0).abs() < 0.01 && (l.1 - a.1).abs() < 0.01)
                && s.color == cur_color
                && s.width == cur_width
                && run_len < chunk;
            if !joined {
                let done = std::mem::take(&mut cur);
                flush(done, cur_color, cur_width, depth_sum, &mut runs);
                depth_sum = 0.0;
                run_len = 0.0;
                cur.push(a);
                cur_color = s.color;
                cur_width = s.width;
            }
            depth_sum += 0.5 * (s.a.coords + s.b.coords).dot(&toward);
            run_len += (s.b - s.a).norm();
            cur.push(b);
        }
        flush(cur, cur_color, cur_width, depth_sum, &mut runs);
        let (dmin, dmax) = runs
            .iter()
            .filter(|r| r.1 != TRAVEL && !matches!(r.1, MARK | TABLE | HEAD))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(r.3), hi.max(r.3))
            });
        // travels first, then the beads far to near, then the outlines and the marks on top
        let overlay = |c: Rgb| matches!(c, MARK | TABLE | HEAD);
        let layer = |c: Rgb| {
            if c == TRAVEL {
                0u8
            } else if !overlay(c) {
                1
            } else if c == MARK {
                3
            } else {
                2
            }
        };
        runs.sort_by(|x, y| {
            layer(x.1)
                .cmp(&layer(y.1))
                .then(x.3.total_cmp(&y.3))
                .then(x.4.cmp(&y.4))
        });
        for (pts, color, width, d, _) in runs {
            let color = if color == TRAVEL
                || overlay(color)
                || dmax.is_nan()
                || dmin.is_nan()
                || dmax <= dmin
            {
                color
            } else {
                // far runs up to 45 % towards white
                let far = (1.0 - (d - dmin) / (dmax - dmin)).clamp(0.0, 1.0) * 0.45;
                let mix = |c: u8| (c as f64 + (255.0 - c as f64) * far).round() as u8;
                Rgb(mix(color.0), mix(color.1), mix(color.2))
            };
            self.line(pts, color, width);
        }
        // scale bar
        let len_mm = nice(0.25 * aw / scale);
        let len_px = (len_mm * scale) as f32;
        let sx = x0 + w - margin - len_px - 10.0;
        let sy = h - 40.0;
        self.rect(sx, sy, len_px, 4.0, INK);
        self.rect(sx, sy - 8.0, 2.0, 20.0, INK);
        self.rect(sx + len_px - 2.0, sy - 8.0, 2.0, 20.0, INK);
        let label = format!("{} MM", fmt_mm(len_mm));
        self.text(
            sx + 0.5 * len_px - 0.5 * text_width(&label, 2.0),
            sy - 26.0,
            2.0,
            &label,
            INK,
        );
        // axis triad
        let ox = x0 + 70.0;
        let oy = h - 50.0;
        for (k, (name, c)) in [
            ("X", AXIS_COLORS[0]),
            ("Y", AXIS_COLORS[1]),
            ("Z", AXIS_COLORS[2]),
        ]
        .iter()
        .enumerate()
        {
            let mut e = Vector3::zeros();
            e[k] = 1.0;
            let du = e.dot(&right) as f32 * 40.0;
            let dv = -(e.dot(&up) as f32) * 40.0;
            if du.abs() + dv.abs() < 4.0 {
                // axis towards the viewer: a dot
                self.rect(ox - 3.0, oy - 3.0, 6.0, 6.0, *c);
                self.text(ox + 6.0, oy + 4.0, 2.0, name, *c);
                continue;
            }
            self.line(vec![(ox, oy), (ox + du, oy + dv)], *c, 3.0);
            let n = (du * du + dv * dv).sqrt();
            self.text(
                ox + du * (1.0 + 10.0 / n) - 5.0,
                oy + dv * (1.0 + 10.0 / n) - 7.0,
                2.0,
                name,
                *c,
            );
        }
    }

    /// The picture as PNG.
    pub fn png_bytes(&self) -> Result<Vec<u8>, PreviewError> {
        use tiny_skia::{
            Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform,
        };
        let mut pm = Pixmap::new(self.width, self.height)
            .ok_or_else(|| PreviewError::Png("no memory".into()))?;
        pm.fill(Color::from_rgba8(
            BACKGROUND.0,
            BACKGROUND.1,
            BACKGROUND.2,
            255,
        ));
        let paint_of = |c: Rgb, aa: bool| {
            let mut p = Paint::default();
            p.set_color_rgba8(c.0, c.1, c.2, 255);
            p.anti_alias = aa;
            p
        };
        for it in &self.items {
            match it {
                Item::Line { pts, color, width } => {
                    let mut pb = PathBuilder::new();
                    pb.move_to(pts[0].0, pts[0].1);
                    for p in &pts[1..] {
                        pb.line_to(p.0, p.1);
                    }
                    if let Some(path) = pb.finish() {
                        let stroke = Stroke {
                            width: *width,
                            line_cap: LineCap::Round,
                            line_join: LineJoin::Round,
                            ..Stroke::default()
                        };
                        pm.stroke_path(
                            &path,
                            &paint_of(*color, true),
                            &stroke,
                            Transform::identity(),
                            None,
                        );
                    }
                }
                Item::Rect { x, y, w, h, color } => {
                    if let Some(r) = Rect::from_xywh(*x, *y, *w, *h) {
                        pm.fill_rect(r, &paint_of(*color, false), Transform::identity(), None);
                    }
                }
                Item::Text {
                    x,
                    y,
                    px,
                    text,
                    color,
                } => {
                    let mut pb = PathBuilder::new();
                    for (gx, gy) in text_pixels(*x, *y, *px, text) {
                        if let Some(r) = Rect::from_xywh(gx, gy, *px, *px) {
                            pb.push_rect(r);
                        }
                    }
                    if let Some(path) = pb.finish() {
                        pm.fill_path(
                            &path,
                            &paint_of(*color, false),
                            FillRule::Winding,
                            Transform::identity(),
                            None,
                        );
                    }
                }
            }
        }
        pm.encode_png()
            .map_err(|e| PreviewError::Png(e.to_string()))
    }

    /// The picture as SVG text.
    pub fn svg_string(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let col = |c: &Rgb| format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2);
        let _ = writeln!(
            s,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">",
            w = self.width,
            h = self.height
        );
        let _ = writeln!(
            s,
            "<rect width=\"100%\" height=\"100%\" fill=\"{}\"/>",
            col(&BACKGROUND)
        );
        s.push_str("<g fill=\"none\" stroke-linecap=\"round\" stroke-linejoin=\"round\">\n");
        for it in &self.items {
            match it {
                Item::Line { pts, color, width } => {
                    let _ = write!(
                        s,
                        "<polyline stroke=\"{}\" stroke-width=\"{width}\" points=\"",
                        col(color)
                    );
                    for (i, p) in pts.iter().enumerate() {
                        let _ = write!(s, "{}{:.1},{:.1}", if i == 0 { "" } else { " " }, p.0, p.1);
                    }
                    let _ = writeln!(s, "\"/>");
                }
                Item::Rect { x, y, w, h, color } => {
                    let _ = writeln!(s, "<rect x=\"{x:.2}\" y=\"{y:.2}\" width=\"{w:.2}\" height=\"{h:.2}\" fill=\"{}\"/>", col(color));
                }
                Item::Text {
                    x,
                    y,
                    px,
                    text,
                    color,
                } => {
                    let _ = write!(s, "<path fill=\"{}\" d=\"", col(color));
                    for (gx, gy) in text_pixels(*x, *y, *px, text) {
                        let _ = write!(s, "M{gx:.2} {gy:.2}h{px}v{px}h-{px}z");
                    }
                    let _ = writeln!(s, "\"><title>{}</title></path>", xml_escape(text));
                }
            }
        }
        s.push_str("</g>\n</svg>\n");
        s
    }
}

fn xml_escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn fmt_mm(v: f64) -> String {
    if v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// Renders a program (see the module docs).
pub fn render(
    text: &str,
    profile: &Profile,
    opts: &PreviewOptions,
) -> Result<Picture, PreviewError> {
    if !(400..=8000).contains(&opts.width) || !(200..=8000).contains(&opts.height) {
        return Err(PreviewError::Size(opts.width, opts.height));
    }
    let replay = parse::parse(text);
    let kin = Kinematics::from_config(&profile.kinematics);
    let phase_of = |m: &parse::ReplayMove| match m.phase {
        Phase::Support => Phase::Support,
        Phase::Axial => Phase::Axial,
        Phase::End => Phase::End,
        Phase::Tilt => Phase::Tilt,
        Phase::Unknown => {
            if m.to.a.abs() < 1e-6 {
                Phase::Support
            } else {
                Phase::Axial
            }
        }
    };
    let wanted = |ph: Phase| match opts.phase {
        PhaseFilter::All => true,
        PhaseFilter::Support => ph == Phase::Support,
        PhaseFilter::Axial => ph == Phase::Axial,
    };
    let extrude: Vec<&parse::ReplayMove> = replay
        .moves
        .iter()
        .filter(|m| m.kind == ReplayKind::Extrude && wanted(phase_of(m)))
        .collect();
    if extrude.is_empty() {
        return Err(PreviewError::Empty(match opts.phase {
            PhaseFilter::All => "whole",
            PhaseFilter::Support => "support",
            PhaseFilter::Axial => "axial",
        }));
    }
    let axial_layers = || {
        extrude
            .iter()
            .filter(|m| phase_of(m) == Phase::Axial)
            .filter_map(|m| m.layer)
    };
    let max_layer = axial_layers().max();
    let min_layer = axial_layers().min();
    let n_axial = extrude
        .iter()
        .filter(|m| phase_of(m) == Phase::Axial)
        .count()
        .max(1);
    let bead_types = bead_type_colors(text);
    // the lean ramp: 0° to the head's lean budget (more is drawn in the ramp's last colour: at
    // the end faces the nearest surface normal is the face's own, along the pipe)
    let lean_scale = profile
        .head
        .lean_budget_deg(profile.process.layer_height)
        .max(1.0);
    let mut part = Vec::new();
    let mut machine = Vec::new();
    let mut k_axial = 0usize;
    let (w_half, height) = (opts.width as f32 / 2.0, opts.height as f32);
    let bead = (1.4f32 * opts.width as f32 / 1600.0).max(0.8);
    let marked = |line: usize| opts.marks.binary_search(&line).is_ok();
    let mut n_marked = 0usize;
    // where the head and the table are drawn: the first marked move, else the last extruding one
    let mut head_at: Option<&parse::ReplayMove> = None;
    for m in &replay.moves {
        let ph = phase_of(m);
        let is_marked = marked(m.line) && wanted(ph);
        if is_marked {
            n_marked += 1;
            if head_at.is_none_or(|h| !marked(h.line)) {
                head_at = Some(m);
            }
        }
        if is_marked && !matches!(m.kind, ReplayKind::Extrude | ReplayKind::Travel) {
            // a rotation or a retraction: a cross at the tip
            let t = m.to.xyz();
            for d in [Vector3::new(1.5, 0.0, 1.5), Vector3::new(1.5, 0.0, -1.5)] {
                machine.push(Seg {
                    a: t - d,
                    b: t + d,
                    color: MARK,
                    width: 2.0 * bead,
                });
            }
        }
        if m.kind == ReplayKind::Extrude && wanted(ph) {
            if head_at.is_none_or(|h| !marked(h.line)) {
                head_at = Some(m);
            }
            let color = if let (Phase::Axial, Some(leans)) = (ph, &opts.lean_deg) {
                match leans.binary_search_by_key(&m.line, |x| x.0) {
                    Ok(i) => ramp(leans[i].1 / lean_scale),
                    Err(_) => GREY,
                }
            } else if ph == Phase::Axial {
                let t = match (m.layer, min_layer, max_layer) {
                    (Some(l), Some(lo), Some(hi)) if hi > lo => {
                        (l.saturating_sub(lo)) as f64 / (hi - lo) as f64
                    }
                    (Some(_), Some(_), Some(_)) => 0.0,
                    _ => k_axial as f64 / n_axial as f64,
                };
                k_axial += 1;
                ramp(t)
            } else {
                bead_types.get(m.line).copied().flatten().unwrap_or(SUPPORT)
            };
            let color = if is_marked { MARK } else { color };
            let width = if is_marked { 2.0 * bead } else { bead };
            let pa = kin.inverse(&m.from.xyz(), m.from.a, m.from.c);
            let pb = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
            part.push(Seg {
                a: pa,
                b: pb,
                color,
                width,
            });
            machine.push(Seg {
                a: m.from.xyz(),
                b: m.to.xyz(),
                color,
                width,
            });
        } else if m.from_known
            && matches!(m.kind, ReplayKind::Travel)
            && wanted(ph)
            && (opts.travels || is_marked)
        {
            machine.push(Seg {
                a: m.from.xyz(),
                b: m.to.xyz(),
                color: if is_marked { MARK } else { TRAVEL },
                width: if is_marked { 2.0 * bead } else { 0.7 },
            });
        }
    }
    if let Some(h) = head_at {
        machine_outlines(&mut machine, &kin, profile, h);
    }
    let mut pic = Picture::new(opts.width, opts.height);
    let phase_label = match opts.phase {
        PhaseFilter::All => "ALL",
        PhaseFilter::Support => "SUPPORT",
        PhaseFilter::Axial => "AXIAL",
    };
    let has_support = extrude.iter().any(|m| phase_of(m) == Phase::Support);
    let has_axial = extrude.iter().any(|m| phase_of(m) == Phase::Axial);
    let mut legend: Vec<(Rgb, String)> = Vec::new();
    if !bead_types.is_empty() {
        legend.push((SPECIMEN_RADIAL, "RADIAL BEADS".into()));
        legend.push((SPECIMEN_AXIAL, "AXIAL BEADS".into()));
        legend.push((SPECIMEN_PERIMETER, "PERIMETER".into()));
    } else if has_support {
        legend.push((SUPPORT, "SUPPORT".into()));
    }
    let ramp_n = match (has_axial, &opts.lean_deg) {
        (false, _) => None,
        (true, None) => Some((
            "AXIAL LAYER",
            min_layer.unwrap_or(0).to_string(),
            max_layer.unwrap_or(0).to_string(),
        )),
        (true, Some(_)) => Some((
            "LEAN OFF NORMAL",
            "0°".to_string(),
            format!("{lean_scale:.0}°+"),
        )),
    };
    if n_marked > 0 {
        legend.push((MARK, format!("VIOLATIONS {n_marked}")));
    }
    let sub = format!(
        "VIEW {}  PHASE {}  {} EXTRUDING MOVES",
        view_name(opts.view),
        phase_label,
        extrude.len()
    );
    pic.panel(
        0.0,
        w_half,
        height,
        "PART FRAME - WHAT GETS BUILT",
        &sub,
        &part,
        opts.view,
        &legend,
        ramp_n.as_ref(),
    );
    let mut legend_m = legend.clone();
    if opts.travels {
        legend_m.push((TRAVEL, "TRAVEL".into()));
    }
    legend_m.push((TABLE, "TABLE".into()));
    legend_m.push((HEAD, "HEAD".into()));
    let a_vals: Vec<f64> = extrude.iter().map(|m| m.to.a).collect();
    let a_min = a_vals.iter().copied().fold(f64::INFINITY, f64::min);
    let a_max = a_vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sub_m = format!(
        "VIEW {}  NOZZLE TIP X Y Z  A {:.0}..{:.0}°",
        view_name(opts.view),
        a_min,
        a_max
    );
    pic.panel(
        w_half,
        w_half,
        height,
        "MACHINE FRAME - WHAT THE NOZZLE DOES",
        &sub_m,
        &machine,
        opts.view,
        &legend_m,
        ramp_n.as_ref(),
    );
    Ok(pic)
}

/// The rotary table (disc `[table]` at the move's A and C) and the print head (`[head]`: nozzle
/// cone, heater block, carriage, at the move's tip) as machine-frame outlines.
fn machine_outlines(
    segs: &mut Vec<Seg>,
    kin: &Kinematics,
    profile: &Profile,
    at: &parse::ReplayMove,
) {
    let (a, c) = (at.to.a, at.to.c);
    let r = 0.5 * profile.table.diameter;
    let n = 48;
    let circle = |z: f64, k: usize| {
        let t = k as f64 * std::f64::consts::TAU / n as f64;
        kin.forward(&Point3::new(r * t.cos(), r * t.sin(), z), a, c)
    };
    let bottom = -profile.table.thickness;
    for k in 0..n {
        for z in [0.0, bottom] {
            segs.push(Seg {
                a: circle(z, k),
                b: circle(z, k + 1),
                color: TABLE,
                width: 1.2,
            });
        }
        if k % 6 == 0 {
            segs.push(Seg {
                a: circle(0.0, k),
                b: circle(bottom, k),
                color: TABLE,
                width: 1.2,
            });
        }
    }
    // the C axis through the table's centre
    segs.push(Seg {
        a: kin.forward(&Point3::new(0.0, 0.0, bottom), a, c),
        b: kin.forward(&Point3::new(0.0, 0.0, 0.3 * r), a, c),
        color: TABLE,
        width: 1.2,
    });
    let h = &profile.head;
    let tip = at.to.xyz();
    let mut push = |p: Point3<f64>, q: Point3<f64>| {
        segs.push(Seg {
            a: p,
            b: q,
            color: HEAD,
            width: 1.2,
        })
    };
    // nozzle cone: two circles and four generators
    let (r0, r1) = (0.5 * h.nozzle_tip_diameter, 0.5 * h.nozzle_diameter);
    let ring = |rad: f64, z: f64, k: usize| {
        let t = k as f64 * std::f64::consts::TAU / 24.0;
        tip + Vector3::new(rad * t.cos(), rad * t.sin(), z)
    };
    for k in 0..24 {
        push(ring(r0, 0.0, k), ring(r0, 0.0, k + 1));
        push(
            ring(r1, h.nozzle_length, k),
            ring(r1, h.nozzle_length, k + 1),
        );
        if k % 6 == 0 {
            push(ring(r0, 0.0, k), ring(r1, h.nozzle_length, k));
        }
    }
    // heater block and carriage: boxes centred on the nozzle axis
    let (b0, b1) = h.block_z();
    let (c0, c1) = h.carriage_z();
    for (size, z0, z1) in [(h.heater_block, b0, b1), (h.carriage, c0, c1)] {
        let (hx, hy) = (0.5 * size[0], 0.5 * size[1]);
        let corner = |i: usize, z: f64| {
            let (sx, sy) = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)][i % 4];
            tip + Vector3::new(sx * hx, sy * hy, z)
        };
        for i in 0..4 {
            push(corner(i, z0), corner(i + 1, z0));
            push(corner(i, z1), corner(i + 1, z1));
            push(corner(i, z0), corner(i, z1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn font_covers_the_labels() {
        for c in "PART FRAME MACHINE 0123456789 MM ISO .-+:/()=%°×".chars() {
            assert_ne!(glyph(c), glyph('?'), "missing glyph {c}");
        }
        assert_eq!(text_width("AB", 2.0), 22.0);
        // 'I' has 5 + 5 + 1 + 1 + 1 + 1 + 1... pixels: top and bottom bars of 3, 5 stem pixels
        assert_eq!(text_pixels(0.0, 0.0, 1.0, "I").len(), 11);
    }

    #[test]
    fn nice_numbers() {
        assert_eq!(nice(7.3), 5.0);
        assert_eq!(nice(23.0), 20.0);
        assert_eq!(nice(0.13), 0.1);
        assert_eq!(nice(100.0), 100.0);
    }

    #[test]
    fn ramp_ends() {
        assert_eq!(ramp(0.0), RAMP[0]);
        assert_eq!(ramp(1.0), RAMP[3]);
    }
}
