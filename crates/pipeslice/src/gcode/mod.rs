//! Marlin G-code: the writer, and the reader [`parse`].
//!
//! The writer prints a [`MachineProgram`] for Marlin 2.1 with `AXIS4_NAME 'A'` and
//! `AXIS5_NAME 'C'` (both `ROTATES`): header comments, heating (M140/M104/M190/M109), G21, G90,
//! M83 (or M82 with G92 E0), the profile's homing code (`gcode.home`, default `G28`), `M107`,
//! the profile's start code, the moves (with `M106` after the `;LAYER:` comment of layer
//! `fan.off_layers`, counting support then axial layers from 0), `M107`, the end code. The
//! fan commands are left out when `fan.speed` is 0.
//!
//! - Linear moves print only the axes that changed (at the printed precision): `G0` for travel,
//!   `G1` with E for extrusion; an axial path's moves carry A and C too where they turn (the
//!   nozzle follows the surface normal), with F the X/Y/Z feed that makes the tip cross the part
//!   at `speed.axial` (see [`crate::kinematics::program`]). Pure rotary moves are `G0 A… C…` with F in degrees/min (Marlin's
//!   rule when only rotary axes move). F is printed whenever it changes (Marlin's F is modal and
//!   shared by G0 and G1).
//! - Fixed decimals: X Y Z A C 3, E 5, F 0. Never NaN, never `-0.000`: a non-finite number is an
//!   error, and a value that prints as zero prints without a sign.
//! - Structure comments, rendered from the program's typed [`Mark`]s (this module owns their
//!   words; [`parse`] reads them back): `;PHASE:support|tilt|axial|end`,
//!   `;LAYER:support n z=…`, `;LAYER:axial k depth=… paths=… spacing=…`,
//!   `;PATH:k j c=… a=… from=bottom|top`.

pub mod header;
pub mod parse;

use crate::kinematics::{Axes, BeadRole, Item, MachineProgram, Mark, MoveKind, Phase};
use crate::profile::{ExtrusionMode, Profile};
use std::io::{self, Write};

/// The number format of the G-code (fixed decimals, never "-0.000"), shared with the messages.
pub use crate::text::fmt_num;
use crate::text::{fmt_fixed, Fixed};

// The structure comments: the words of the dialect that `parse` reads back.

/// Tag of a phase comment, `;PHASE:support`.
pub(crate) const PHASE_TAG: &str = "PHASE:";
/// Tag of a layer comment, `;LAYER:support 3 z=0.800` or `;LAYER:axial 2 …`.
pub(crate) const LAYER_TAG: &str = "LAYER:";
/// Last word of a tilted support layer's comment, `;LAYER:support 200 z=… s=… a=… c=… tilted`.
pub(crate) const TILTED_WORD: &str = "tilted";
/// Tag of a path comment, `;PATH:2 17 c=… a=… from=bottom`.
pub(crate) const PATH_TAG: &str = "PATH:";

/// Tag of a collision-avoidance comment after a `;PATH:`, `;AVOID: 12 points oriented …`.
pub(crate) const AVOID_TAG: &str = "AVOID: ";
/// Tag of a specimen comment, `;SPECIMEN:2 layer=7 beads=radial`.
pub(crate) const SPECIMEN_TAG: &str = "SPECIMEN:";
/// Tag of a bead-type comment, `;TYPE:perimeter|radial|axial` (Cura's word).
pub(crate) const TYPE_TAG: &str = "TYPE:";

/// The word for a bead role in `;TYPE:` and `;SPECIMEN:` comments.
pub(crate) fn bead_word(b: BeadRole) -> &'static str {
    match b {
        BeadRole::Perimeter => "perimeter",
        BeadRole::Radial => "radial",
        BeadRole::Axial => "axial",
    }
}

/// The word for a phase in `;PHASE:` and `;LAYER:` comments.
pub(crate) fn phase_word(p: Phase) -> &'static str {
    match p {
        Phase::Support => "support",
        Phase::Tilt => "tilt",
        Phase::Axial => "axial",
        Phase::End => "end",
    }
}

/// The comment line (without `;`) for a structure mark.
fn mark_text(m: &Mark) -> String {
    match *m {
        Mark::Phase(p) => format!("{PHASE_TAG}{}", phase_word(p)),
        Mark::SupportLayer {
            index,
            z_mm,
            tilted: None,
        } => format!(
            "{LAYER_TAG}{} {index} z={z_mm:.3}",
            phase_word(Phase::Support)
        ),
        Mark::SupportLayer {
            index,
            z_mm,
            tilted: Some(t),
        } => format!(
            "{LAYER_TAG}{} {index} z={z_mm:.3} s={:.3} a={:.3} c={:.3} {TILTED_WORD}",
            phase_word(Phase::Support),
            t.s_mm,
            t.a_deg,
            t.c_deg
        ),
        Mark::AxialLayer {
            k,
            depth_mm,
            paths,
            spacing_mm,
        } => format!(
            "{LAYER_TAG}{} {k} depth={depth_mm:.3} paths={paths} spacing={spacing_mm:.4}",
            phase_word(Phase::Axial)
        ),
        Mark::Path {
            k,
            j,
            c_deg,
            a_deg,
            from_top,
        } => format!(
            "{PATH_TAG}{k} {j} c={c_deg:.3} a={a_deg:.3} from={}",
            if from_top { "top" } else { "bottom" }
        ),
        Mark::Specimen {
            label,
            layer,
            axial,
        } => format!(
            "{SPECIMEN_TAG}{label} layer={layer} beads={}",
            bead_word(if axial {
                BeadRole::Axial
            } else {
                BeadRole::Radial
            })
        ),
        Mark::Bead(b) => format!("{TYPE_TAG}{}", bead_word(b)),
        Mark::Avoided { points, beyond_deg } => format!(
            "{AVOID_TAG}{points} points oriented off the least lean to keep the head clear, up to \
             {beyond_deg:.3} deg beyond it"
        ),
    }
}

fn num(v: f64, decimals: usize, what: &str) -> io::Result<Fixed> {
    fmt_fixed(v, decimals).ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("refusing to write a non-finite {what} ({v}) into the G-code"),
        )
    })
}

/// The header comment lines [`write_gcode`] starts with: `; ` before each line, a line starting
/// with `;` as it is (a tag host software reads, such as Cura's `;TIME:`).
pub fn write_header(mut w: impl Write, header: &[String]) -> io::Result<()> {
    for line in header {
        if line.starts_with(';') {
            writeln!(w, "{line}")?;
        } else {
            writeln!(w, "; {line}")?;
        }
    }
    Ok(())
}

/// Writes the whole G-code file. `header` lines become `; ` comments at the top; a line that
/// already starts with `;` is written as it is (tags such as Cura's `;TIME:`).
pub fn write_gcode(
    mut w: impl Write,
    program: &MachineProgram,
    profile: &Profile,
    header: &[String],
) -> io::Result<()> {
    w.write_all(gcode_text(program, profile, header)?.as_bytes())
}

/// The text [`write_gcode`] writes, as a string: the moves' text is checked to be UTF-8 in the
/// tasks that write it (on all threads; it is ASCII), so the whole needs no pass of its own
/// before it is read back ([`crate::check`] takes a `&str`).
pub fn gcode_text(
    program: &MachineProgram,
    profile: &Profile,
    header: &[String],
) -> io::Result<String> {
    let mut head = Vec::new();
    let absolute = write_start(&mut head, profile, header)?;
    let mut tail = Vec::new();
    write_end(&mut tail, profile)?;
    let texts = item_texts(&program.items, profile, absolute)?;
    let mut out = String::with_capacity(
        head.len() + tail.len() + texts.iter().map(String::len).sum::<usize>(),
    );
    out.push_str(&utf8(head)?);
    for t in &texts {
        out.push_str(t);
    }
    out.push_str(&utf8(tail)?);
    Ok(out)
}

fn utf8(bytes: Vec<u8>) -> io::Result<String> {
    String::from_utf8(bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
}

/// The header, the start code and the modes before the first item ([`write_gcode`]); whether E
/// is absolute.
fn write_start(mut w: impl Write, profile: &Profile, header: &[String]) -> io::Result<bool> {
    write_header(&mut w, header)?;
    let t = &profile.temperature;
    if t.bed > 0.0 {
        writeln!(w, "M140 S{} ; bed", num(t.bed, 0, "temperature")?)?;
    }
    writeln!(w, "M104 S{} ; nozzle", num(t.nozzle, 0, "temperature")?)?;
    if t.bed > 0.0 {
        writeln!(
            w,
            "M190 S{} ; wait for the bed",
            num(t.bed, 0, "temperature")?
        )?;
    }
    writeln!(
        w,
        "M109 S{} ; wait for the nozzle",
        num(t.nozzle, 0, "temperature")?
    )?;
    writeln!(w, "G21 ; millimetres")?;
    writeln!(w, "G90 ; absolute positions")?;
    let absolute = profile.process.extrusion == ExtrusionMode::Absolute;
    if absolute {
        writeln!(w, "M82 ; absolute E")?;
    } else {
        writeln!(w, "M83 ; relative E")?;
    }
    for line in profile.gcode.home.lines() {
        writeln!(w, "{line}")?;
    }
    if absolute {
        writeln!(w, "G92 E0")?;
    }
    let fan = profile.fan.pwm();
    if fan.is_some() {
        writeln!(w, "M107 ; fan off for the first layers")?;
    }
    for line in profile.gcode.start.lines() {
        writeln!(w, "{line}")?;
    }
    if let (Some(s), 0) = (fan, profile.fan.off_layers) {
        fan_on(&mut w, s)?;
    }
    Ok(absolute)
}

/// The end code after the last item ([`write_gcode`]).
fn write_end(mut w: impl Write, profile: &Profile) -> io::Result<()> {
    if profile.fan.pwm().is_some() {
        writeln!(w, "M107 ; fan off")?;
    }
    for line in profile.gcode.end.lines() {
        writeln!(w, "{line}")?;
    }
    writeln!(w, "; end of pipeslice G-code")?;
    Ok(())
}

fn fan_on(w: &mut dyn Write, s: u32) -> io::Result<()> {
    writeln!(w, "M106 S{s} ; fan on")
}

/// Program items per task of [`item_texts`] (about; a task ends after an extruding move).
const ITEMS_PER_TASK: usize = 16_384;

/// What the writer carries from item to item: the axes and feed the machine was last told, as
/// printed text, the absolute E so far, and the layers started (for the fan).
#[derive(Clone, Default)]
struct WriterState {
    last: [Option<Fixed>; 5],
    last_f: Option<Fixed>,
    /// The values (bits) whose texts `last` and `last_f` hold, where known: a move to the same
    /// value is neither formatted nor compared again (the text depends on the value alone).
    last_bits: [Option<u64>; 5],
    last_f_bits: Option<u64>,
    e_total: f64,
    layers_started: u32,
}

/// The lines of `items`, as the texts of tasks in order. Cut into tasks of about
/// [`ITEMS_PER_TASK`] items, each ending just after an extruding move, which is always printed,
/// so the state after it is its own axes and feed: every task but the first starts from its
/// previous task's last move, the E and layer counts summed before (in item order, the sums of
/// a run in one piece). The tasks run on all threads; joined in order their texts are the text
/// of one run, and the error is the first.
fn item_texts(items: &[Item], profile: &Profile, absolute: bool) -> io::Result<Vec<String>> {
    let mut cut: Vec<(std::ops::Range<usize>, WriterState)> = Vec::new();
    let mut from = WriterState::default();
    let (mut start, mut e_total, mut layers) = (0usize, 0.0f64, 0u32);
    for (i, item) in items.iter().enumerate() {
        match item {
            Item::Mark(m) if starts_layer(m) => layers = layers.saturating_add(1),
            Item::Move(m) if has_e(m.kind) => {
                e_total += m.e;
                let extrudes = matches!(m.kind, MoveKind::Support | MoveKind::Axial);
                if extrudes && i + 1 - start >= ITEMS_PER_TASK && i + 1 < items.len() {
                    cut.push((start..i + 1, from));
                    start = i + 1;
                    // (the axes and feed this move leaves are the next task's to print)
                    from = WriterState {
                        e_total,
                        layers_started: layers,
                        ..WriterState::default()
                    };
                }
            }
            _ => {}
        }
    }
    cut.push((start..items.len(), from));
    crate::par::map_ordered(&cut, 0, |(range, st)| -> io::Result<String> {
        let mut st = st.clone();
        if range.start > 0 {
            if let Some(Item::Move(m)) = items.get(range.start - 1) {
                for (k, v) in axis_values(&m.to).into_iter().enumerate() {
                    st.last[k] = Some(num(v, 3, AXIS_NAMES[k])?);
                    st.last_bits[k] = Some(v.to_bits());
                }
                st.last_f = Some(num(m.feed, 0, "feed")?);
                st.last_f_bits = Some(m.feed.to_bits());
            }
        }
        let mut out = Vec::with_capacity(48 * range.len());
        write_run(&mut out, &items[range.clone()], profile, absolute, &mut st)?;
        utf8(out)
    })
    .into_iter()
    .collect()
}

/// Whether a mark begins a layer (support or axial): the fan counts them.
fn starts_layer(m: &Mark) -> bool {
    matches!(m, Mark::SupportLayer { .. } | Mark::AxialLayer { .. })
}

/// Whether a move of this kind carries E.
fn has_e(kind: MoveKind) -> bool {
    matches!(
        kind,
        MoveKind::Support | MoveKind::Axial | MoveKind::Retract | MoveKind::Unretract
    )
}

/// The lines of a run of items, from state `st` (left as the run leaves it).
fn write_run(
    w: &mut Vec<u8>,
    items: &[Item],
    profile: &Profile,
    absolute: bool,
    st: &mut WriterState,
) -> io::Result<()> {
    let fan = profile.fan.pwm();
    let WriterState {
        last,
        last_f,
        last_bits,
        last_f_bits,
        e_total,
        layers_started,
    } = st;
    // a move's line, built in one buffer reused from move to move
    let mut line: Vec<u8> = Vec::with_capacity(96);
    // the last E written and its text (relative E repeats along a path of equal segments)
    let mut last_e: Option<(u64, Fixed)> = None;
    for item in items {
        match item {
            Item::Comment(c) => writeln!(w, ";{c}")?,
            Item::Mark(m) => {
                writeln!(w, ";{}", mark_text(m))?;
                if starts_layer(m) {
                    if let Some(s) = fan {
                        if *layers_started == profile.fan.off_layers && *layers_started > 0 {
                            fan_on(w, s)?;
                        }
                    }
                    *layers_started = layers_started.saturating_add(1);
                }
            }
            Item::LiftZ { z, feed } => {
                let zs = num(*z, 3, "Z")?;
                let fs = num(*feed, 0, "feed")?;
                writeln!(w, "G0 Z{zs} F{fs}")?;
                last[2] = Some(zs);
                last_bits[2] = Some(z.to_bits());
                *last_f = Some(fs);
                *last_f_bits = Some(feed.to_bits());
            }
            Item::Move(m) => {
                line.clear();
                // the texts of the axes whose values differ from the last written (None: the
                // same value, so the same text as `last`)
                let to = axis_values(&m.to);
                let mut vals: [Option<Fixed>; 5] = Default::default();
                for k in 0..5 {
                    if last_bits[k] != Some(to[k].to_bits()) {
                        vals[k] = Some(num(to[k], 3, AXIS_NAMES[k])?);
                    }
                }
                match m.kind {
                    MoveKind::Rotate => {
                        line.extend_from_slice(b"G0");
                        for (k, name) in [(3usize, b'A'), (4, b'C')] {
                            if let Some(v) =
                                vals[k].as_ref().filter(|v| last[k].as_ref() != Some(v))
                            {
                                line.push(b' ');
                                line.push(name);
                                line.extend_from_slice(v.as_bytes());
                            }
                        }
                    }
                    MoveKind::Retract | MoveKind::Unretract => line.extend_from_slice(b"G1"),
                    MoveKind::Travel => {
                        line.extend_from_slice(b"G0");
                        push_linear(&mut line, &vals, last);
                    }
                    MoveKind::Support | MoveKind::Axial => {
                        line.extend_from_slice(b"G1");
                        push_linear(&mut line, &vals, last);
                    }
                }
                let has_e = has_e(m.kind);
                if line.len() == 2 && !has_e {
                    continue; // nothing moves at the printed precision
                }
                if has_e {
                    let before = *e_total;
                    *e_total += m.e;
                    let e = if absolute {
                        *e_total
                    } else {
                        relative_e(before, *e_total)
                    };
                    if last_e.as_ref().is_none_or(|(bits, _)| *bits != e.to_bits()) {
                        last_e = Some((e.to_bits(), num(e, E_DECIMALS, "E")?));
                    }
                    if let Some((_, es)) = &last_e {
                        line.extend_from_slice(b" E");
                        line.extend_from_slice(es.as_bytes());
                    }
                }
                if *last_f_bits != Some(m.feed.to_bits()) {
                    let fs = num(m.feed, 0, "feed")?;
                    if last_f.as_ref() != Some(&fs) {
                        line.extend_from_slice(b" F");
                        line.extend_from_slice(fs.as_bytes());
                        *last_f = Some(fs);
                    }
                    *last_f_bits = Some(m.feed.to_bits());
                }
                line.push(b'\n');
                w.write_all(&line)?;
                for (k, v) in vals.into_iter().enumerate() {
                    if let Some(v) = v {
                        last[k] = Some(v);
                        last_bits[k] = Some(to[k].to_bits());
                    }
                }
            }
        }
    }
    Ok(())
}

/// The axis letters' names in the writer's messages, in the order of [`axis_values`].
const AXIS_NAMES: [&str; 5] = ["X", "Y", "Z", "A", "C"];

/// Decimals of an E word.
const E_DECIMALS: usize = 5;

/// The relative E word of a move that takes the true (unrounded) filament total from `before`
/// to `after`, mm: the difference of the two totals rounded to [`E_DECIMALS`], so each move
/// carries the rounding its predecessors left. The printed words then sum to the true total
/// rounded, whatever the moves' lengths (rounding each move's own E loses up to half a unit a
/// move, and along a path of equal segments always the same way: 0.05–0.2 mm over a 50k
/// fixture's job), and
/// each word is within one unit (1e-5 mm) of its move's own E.
fn relative_e(before: f64, after: f64) -> f64 {
    const UNIT: f64 = 1e5;
    // both products are below 2^53 for any filament a printer holds, so their nearest
    // integers and the difference are exact; its quotient is the word's nearest double
    ((after * UNIT).round() - (before * UNIT).round()) / UNIT
}

/// X, Y, Z, A, C of `a`, in that order.
fn axis_values(a: &Axes) -> [f64; 5] {
    [a.x, a.y, a.z, a.a, a.c]
}

/// The linear axes that changed, then A and C when they turn with them (simultaneous 5-axis
/// moves of the axial paths: Marlin interpolates X Y Z A C together and F is the X/Y/Z feed).
/// `vals`: per axis, its text where its value differs from the last written one (else `None`:
/// the same text as `last`, not printed).
fn push_linear(line: &mut Vec<u8>, vals: &[Option<Fixed>; 5], last: &[Option<Fixed>; 5]) {
    for (k, name) in [(0usize, b'X'), (1, b'Y'), (2, b'Z'), (3, b'A'), (4, b'C')] {
        // A and C are printed when they turn; before the first rotary word the program
        // assumes them where homing left them (0)
        let unknown_rotary = k >= 3 && last[k].is_none();
        if let Some(v) = vals[k].as_ref() {
            if !unknown_rotary && last[k].as_ref() != Some(v) {
                line.push(b' ');
                line.push(name);
                line.extend_from_slice(v.as_bytes());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Move;

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(3), cases: 64, ..proptest::prelude::ProptestConfig::default() })]

        /// Relative E words, as printed, sum to the true total rounded (within a unit of it
        /// whatever the moves' lengths and signs), and each lies within a unit of its move's
        /// own E. Rounding each move on its own fails the first on a run of equal moves.
        #[test]
        fn relative_e_words_carry_the_rounding(
            moves in proptest::collection::vec(-2.0f64..30.0, 1..400),
            equal in 0.0f64..0.5,
            repeat in 1usize..2000,
        ) {
            let unit = 1e-5;
            let mut es = moves;
            // a run of equal segments, the case that drifts when each move is rounded alone
            es.extend(std::iter::repeat_n(equal, repeat));
            let (mut total, mut printed) = (0.0f64, 0i64);
            for e in es {
                let before = total;
                total += e;
                let word = fmt_num(relative_e(before, total), E_DECIMALS).unwrap_or_default();
                let v: f64 = word.parse().unwrap_or(f64::NAN);
                proptest::prop_assert!((v - e).abs() <= unit * (1.0 + 1e-6), "{word} for {e}");
                printed += (v / unit).round() as i64;
            }
            let exact = (total / unit).round() as i64;
            proptest::prop_assert!((printed - exact).abs() <= 1, "{printed} vs {exact}");
        }
    }

    #[test]
    fn no_negative_zero_and_no_nan() {
        assert_eq!(fmt_num(-0.0, 3).unwrap(), "0.000");
        assert_eq!(fmt_num(-0.0004, 3).unwrap(), "0.000");
        assert_eq!(fmt_num(-0.0005, 3).unwrap(), "-0.001");
        assert_eq!(fmt_num(12.3456, 3).unwrap(), "12.346");
        assert!(fmt_num(f64::NAN, 3).is_none());
        assert!(fmt_num(f64::INFINITY, 3).is_none());
        assert_eq!(fmt_num(1500.0, 0).unwrap(), "1500");
        assert_eq!(fmt_num(0.04, 5).unwrap(), "0.04000");
        assert_eq!(fmt_num(-3.2, 3).unwrap(), "-3.200");
    }

    /// The fast path prints exactly what the formatter prints, over many magnitudes, ties and
    /// near-ties included.
    #[test]
    fn fast_fixed_matches_format() {
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut vals = vec![
            0.0, -0.0, 0.5, 1.5, 2.5, -0.0005, 0.0015, 999.9995, 2.0e6, -2.2e6,
        ];
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            let mag = 10f64.powi((x % 13) as i32 - 6);
            let v = (u - 0.5) * mag;
            vals.push(v);
            vals.push((v * 1000.0).round() / 1000.0 + 0.0005);
        }
        for v in vals {
            for d in [0usize, 1, 3, 5] {
                let want = {
                    let s = format!("{v:.d$}");
                    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
                        s[1..].to_string()
                    } else {
                        s
                    }
                };
                assert_eq!(fmt_num(v, d).unwrap(), want, "{v:e} with {d} decimals");
            }
        }
    }

    /// A long program written in tasks ([`item_texts`]) is the text of one run over all of it
    /// from the start, in relative and absolute E, the fan switched on at a layer; and a move
    /// that cannot be printed fails it with the first such move's error.
    /// The G0/G1 lines of `items` by the plain rule [`write_run`] must follow: every axis, E
    /// and F formatted at every move and compared with the last text written.
    fn reference_move_lines(items: &[Item], absolute: bool) -> Vec<String> {
        let f = |v: f64, d: usize| fmt_num(v, d).unwrap();
        let (mut last, mut last_f): ([Option<String>; 5], Option<String>) = Default::default();
        let mut e_total = 0.0;
        let mut out = Vec::new();
        for item in items {
            match item {
                Item::LiftZ { z, feed } => {
                    let (zs, fs) = (f(*z, 3), f(*feed, 0));
                    out.push(format!("G0 Z{zs} F{fs}"));
                    last[2] = Some(zs);
                    last_f = Some(fs);
                }
                Item::Move(m) => {
                    let vals = axis_values(&m.to).map(|v| f(v, 3));
                    let mut line = String::new();
                    let word = |line: &mut String, k: usize, last: &[Option<String>; 5]| {
                        if last[k].as_ref() != Some(&vals[k]) {
                            line.push_str(&format!(" {}{}", AXIS_NAMES[k], vals[k]));
                        }
                    };
                    match m.kind {
                        MoveKind::Rotate => {
                            line.push_str("G0");
                            word(&mut line, 3, &last);
                            word(&mut line, 4, &last);
                        }
                        MoveKind::Retract | MoveKind::Unretract => line.push_str("G1"),
                        kind => {
                            line.push_str(if kind == MoveKind::Travel { "G0" } else { "G1" });
                            for k in 0..5 {
                                if k < 3 || last[k].is_some() {
                                    word(&mut line, k, &last);
                                }
                            }
                        }
                    }
                    if line.len() == 2 && !has_e(m.kind) {
                        continue;
                    }
                    if has_e(m.kind) {
                        let before = e_total;
                        e_total += m.e;
                        let e = if absolute {
                            e_total
                        } else {
                            relative_e(before, e_total)
                        };
                        line.push_str(&format!(" E{}", f(e, 5)));
                    }
                    let fs = f(m.feed, 0);
                    if last_f.as_ref() != Some(&fs) {
                        line.push_str(&format!(" F{fs}"));
                        last_f = Some(fs);
                    }
                    out.push(line);
                    for (k, v) in vals.into_iter().enumerate() {
                        last[k] = Some(v);
                    }
                }
                _ => {}
            }
        }
        out
    }

    #[test]
    fn tasks_write_the_text_of_one_run() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let kinds = [
            MoveKind::Travel,
            MoveKind::Support,
            MoveKind::Axial,
            MoveKind::Axial,
            MoveKind::Rotate,
            MoveKind::Retract,
            MoveKind::Unretract,
        ];
        let mut to = Axes {
            x: 0.0,
            y: 0.0,
            z: 5.0,
            a: 0.0,
            c: 0.0,
        };
        let mut items = Vec::new();
        let mut last_e = 0.01;
        for i in 0..3 * ITEMS_PER_TASK + 777 {
            let u = rnd();
            if i % 997 == 0 {
                items.push(Item::Mark(Mark::AxialLayer {
                    k: i / 997,
                    depth_mm: 0.4,
                    paths: 3,
                    spacing_mm: 0.6,
                }));
            } else if i % 1999 == 0 {
                items.push(Item::LiftZ {
                    z: 10.0 + u,
                    feed: 600.0,
                });
            } else if i % 3001 == 0 {
                items.push(Item::Comment(format!("comment {i}")));
            } else {
                let kind = kinds[(u * 7.0) as usize % 7];
                // small steps: some print nothing at 3 decimals (and are left out)
                let step = if rnd() < 0.1 { 1e-4 } else { 0.7 };
                match kind {
                    MoveKind::Rotate => {
                        to.a += step * 10.0;
                        to.c -= step * 3.0;
                    }
                    MoveKind::Retract | MoveKind::Unretract => {}
                    _ => {
                        to.x += step * (rnd() - 0.5);
                        to.y += step * (rnd() - 0.5);
                        // some keep Z: after a lift, the move back to the Z before it
                        if rnd() < 0.7 {
                            to.z += 0.1 * step * (rnd() - 0.5);
                        }
                        if kind == MoveKind::Axial {
                            to.c += step;
                        }
                    }
                }
                // equal segments feed equal E: some repeat the last one
                let fresh_e = 0.03 * rnd();
                let e = match kind {
                    MoveKind::Support | MoveKind::Axial if rnd() < 0.3 => last_e,
                    MoveKind::Support | MoveKind::Axial => fresh_e,
                    MoveKind::Retract => -0.8,
                    MoveKind::Unretract => 0.8,
                    _ => 0.0,
                };
                if e > 0.0 && e < 0.5 {
                    last_e = e;
                }
                let feed = [1200.0, 1800.0, 2400.0][(rnd() * 3.0) as usize % 3];
                items.push(Item::Move(Move { kind, to, e, feed }));
            }
        }
        for mode in [ExtrusionMode::Relative, ExtrusionMode::Absolute] {
            let mut p = Profile::embedded_default();
            p.process.extrusion = mode;
            p.fan.off_layers = 3;
            let absolute = mode == ExtrusionMode::Absolute;
            let mut whole = Vec::new();
            write_run(
                &mut whole,
                &items,
                &p,
                absolute,
                &mut WriterState::default(),
            )
            .unwrap();
            let tasks = item_texts(&items, &p, absolute).unwrap().concat();
            assert!(whole.len() > 100_000 && whole.contains(&b'M'));
            // the moves' lines are those of the plain rule, every value formatted at every move
            let moves: Vec<&str> = std::str::from_utf8(&whole)
                .unwrap()
                .lines()
                .filter(|l| l.starts_with("G0") || l.starts_with("G1"))
                .collect();
            let expected = reference_move_lines(&items, absolute);
            assert_eq!(moves.len(), expected.len(), "{mode:?}");
            for (k, (a, b)) in moves.iter().zip(&expected).enumerate() {
                assert_eq!(a, b, "{mode:?}: move line {k}");
            }
            assert!(
                tasks.as_bytes() == whole,
                "{mode:?}: the tasks' text differs from one run's"
            );
            // the whole file: the start, the one run's text, the end
            let prog = MachineProgram {
                items: items.clone(),
            };
            let header = ["one".to_string(), ";TAG:2".to_string()];
            let mut want = Vec::new();
            assert_eq!(write_start(&mut want, &p, &header).unwrap(), absolute);
            want.extend_from_slice(&whole);
            write_end(&mut want, &p).unwrap();
            let text = gcode_text(&prog, &p, &header).unwrap();
            assert!(
                text.as_bytes() == want,
                "{mode:?}: gcode_text is not the start, the items and the end"
            );
            let mut file = Vec::new();
            write_gcode(&mut file, &prog, &p, &header).unwrap();
            assert!(
                file == want,
                "{mode:?}: write_gcode differs from gcode_text"
            );
            assert!(
                text.starts_with("; one\n;TAG:2\n")
                    && text.ends_with("; end of pipeslice G-code\n")
            );
        }
        // the first move that cannot be printed is the error, whichever task holds it
        let p = Profile::embedded_default();
        let bad = |k: usize, y: f64, items: &mut Vec<Item>| {
            let mut n = 0;
            for it in items.iter_mut() {
                if let Item::Move(m) = it {
                    n += 1;
                    if n == k {
                        m.to.y = y;
                        m.kind = MoveKind::Axial;
                        return;
                    }
                }
            }
        };
        let mut broken = items.clone();
        bad(2 * ITEMS_PER_TASK + 5, f64::INFINITY, &mut broken);
        bad(ITEMS_PER_TASK + 9, f64::NAN, &mut broken);
        let err = |items: &[Item]| {
            let e = item_texts(items, &p, false).unwrap_err();
            let mut one = Vec::new();
            let w = write_run(&mut one, items, &p, false, &mut WriterState::default()).unwrap_err();
            (e.to_string(), w.to_string())
        };
        let (e, w) = err(&broken);
        assert_eq!(e, w);
        assert!(e.contains("non-finite Y (NaN)"), "{e}");
    }

    #[test]
    fn writes_changed_axes_and_modal_feed() {
        let p = Profile::embedded_default();
        let mv = |kind, x: f64, e: f64, feed: f64| {
            Item::Move(Move {
                kind,
                to: Axes {
                    x,
                    y: 1.0,
                    z: 2.0,
                    a: 0.0,
                    c: 0.0,
                },
                e,
                feed,
            })
        };
        let prog = MachineProgram {
            items: vec![
                Item::LiftZ {
                    z: 2.0,
                    feed: 600.0,
                },
                mv(MoveKind::Travel, 0.0, 0.0, 3600.0),
                mv(MoveKind::Support, 1.0, 0.5, 1200.0),
                mv(MoveKind::Support, 2.0, 0.5, 1200.0),
                Item::Move(Move {
                    kind: MoveKind::Rotate,
                    to: Axes {
                        x: 2.0,
                        y: 1.0,
                        z: 2.0,
                        a: 90.0,
                        c: 0.0,
                    },
                    e: 0.0,
                    feed: 1800.0,
                }),
            ],
        };
        let mut out = Vec::new();
        write_gcode(&mut out, &prog, &p, &["test".to_string()]).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.contains("G0 Z2.000 F600\nG0 X0.000 Y1.000 F3600\nG1 X1.000 E0.50000 F1200\nG1 X2.000 E0.50000\nG0 A90.000 F1800\n"), "{text}");
        assert!(text.starts_with("; test\n"));
        assert!(text.contains("M83"));
    }

    #[test]
    fn fan_after_the_first_layers_and_homing_from_the_profile() {
        let mut p = Profile::embedded_default();
        let mv = |x: f64| {
            Item::Move(Move {
                kind: MoveKind::Support,
                to: Axes {
                    x,
                    y: 1.0,
                    z: 2.0,
                    a: 0.0,
                    c: 0.0,
                },
                e: 0.1,
                feed: 1200.0,
            })
        };
        let prog = MachineProgram {
            items: vec![
                Item::Mark(Mark::Phase(Phase::Support)),
                Item::Mark(Mark::SupportLayer {
                    index: 0,
                    z_mm: 0.2,
                    tilted: None,
                }),
                mv(1.0),
                Item::Mark(Mark::SupportLayer {
                    index: 1,
                    z_mm: 0.4,
                    tilted: None,
                }),
                mv(2.0),
                Item::Mark(Mark::Phase(Phase::Axial)),
                // free text is not a layer, even when it looks like one
                Item::Comment("LAYER:none".into()),
                Item::Mark(Mark::AxialLayer {
                    k: 0,
                    depth_mm: 0.0,
                    paths: 1,
                    spacing_mm: 0.4,
                }),
                mv(3.0),
            ],
        };
        let text = |p: &Profile| {
            let mut out = Vec::new();
            write_gcode(&mut out, &prog, p, &[";TIME:12".into(), "x".into()]).unwrap();
            String::from_utf8(out).unwrap()
        };
        let t = text(&p);
        assert!(t.starts_with(";TIME:12\n; x\n"), "{t}");
        assert!(
            t.contains("\nG28\nM107 ; fan off for the first layers\n"),
            "{t}"
        );
        assert!(
            t.contains(";LAYER:support 1 z=0.400\nM106 S255 ; fan on\nG1 X2.000"),
            "{t}"
        );
        assert_eq!(t.matches("M106").count(), 1, "{t}");
        assert!(t.contains("M107 ; fan off\nM104 S0"), "{t}");
        p.fan.off_layers = 2;
        p.fan.speed = 50.0;
        let t = text(&p);
        assert!(
            t.contains(";LAYER:none\n;LAYER:axial 0 depth=0.000 paths=1 spacing=0.4000\nM106 S127 ; fan on\n"),
            "{t}"
        );
        p.fan.off_layers = 0;
        let t = text(&p);
        assert!(
            t.contains("M107 ; fan off for the first layers\nM106 S127 ; fan on\n;PHASE:support"),
            "{t}"
        );
        p.fan.speed = 0.0;
        p.gcode.home = "G28 X Y Z\nG92 A0 C0".into();
        let t = text(&p);
        assert!(!t.contains("M106") && !t.contains("M107"), "{t}");
        assert!(
            t.contains("M83 ; relative E\nG28 X Y Z\nG92 A0 C0\n"),
            "{t}"
        );
        assert!(!t.contains("G28\n"), "{t}");
    }

    #[test]
    fn nan_is_refused() {
        let p = Profile::embedded_default();
        let prog = MachineProgram {
            items: vec![Item::LiftZ {
                z: f64::NAN,
                feed: 600.0,
            }],
        };
        assert!(write_gcode(Vec::new(), &prog, &p, &[]).is_err());
    }
}
