//! G-code reader: a tolerant, line-numbered parser that *replays* a Marlin program into moves
//! between absolute machine positions.
//!
//! What it understands:
//! - comments after `;` and inside `( … )`, optional `N123` line numbers and `*checksum`s,
//!   words written with or without spaces (`G1X10Y5` = `G1 X10 Y5`), upper or lower case;
//! - `G0`/`G1` with any subset of X Y Z A C E F, modal; `G90`/`G91` (positions absolute /
//!   relative), `M82`/`M83` (E absolute / relative; as in Marlin, E is relative when *either*
//!   `M83` or `G91` is in force), `G92` (set positions without moving; no words = all axes 0),
//!   `G20`/`G21` (inch / mm: linear axes and their feed are scaled, A/C stay degrees),
//!   `G28` (homing: the homed linear axes become *unknown* until a move sets them, A and C are
//!   taken as homed to 0), `G4` (dwell, `P` ms or `S` s);
//! - Marlin's feed rule: `F` is mm/min of the X/Y/Z motion when X, Y or Z move, degrees/min of
//!   the A/C motion when only A/C move, and filament mm/min for E-only moves ([`FeedBasis`]);
//! - the structure comments of pipeslice's writer: `;PHASE:support|axial|end`,
//!   `;LAYER:<phase> <n>` (or Cura's `;LAYER:<n>`), `;PATH:<layer> <n>`; they are attached to
//!   the moves that follow but nothing here depends on them.
//!
//! It never aborts: bad numbers, NaN/inf, unknown axis words on G0/G1, arcs and unknown G codes
//! are collected as [`ParseIssue`]s with their line numbers; a G0/G1 line with a bad word is
//! skipped (the position stays where it was). Every move carries the modes it ran under, so a
//! mode slip (absolute E values under `M83`, `G91` left on) can be found by [`crate::check`].

use crate::kinematics::Axes;
use serde::Serialize;

/// Below this, a linear displacement is no motion, mm.
pub const EPS_MM: f64 = 1e-9;
/// Below this, a rotary displacement is no motion, degrees.
pub const EPS_DEG: f64 = 1e-9;
/// Below this, a filament delta is no extrusion, mm.
pub const EPS_E: f64 = 1e-9;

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

/// One `letter value` word.
struct Word<'a> {
    letter: char,
    value: &'a str,
}

/// Splits a line (comments already removed) into words.
fn words(code: &str) -> Result<Vec<Word<'_>>, String> {
    let bytes = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let ch = bytes[i] as char;
        if ch.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        if !ch.is_ascii_alphabetic() {
            return Err(format!(
                "`{}` is not a G-code word (a letter and a number)",
                &code[i..]
            ));
        }
        let start = i + 1;
        let mut j = start;
        while j < bytes.len() {
            let c = bytes[j] as char;
            if c.is_ascii_whitespace() {
                break;
            }
            // A letter right after a digit or a point starts the next word (`G1X10Y5`).
            if c.is_ascii_alphabetic() && j > start {
                let prev = bytes[j - 1] as char;
                if prev.is_ascii_digit() || prev == '.' {
                    break;
                }
            }
            if !c.is_ascii() {
                return Err(format!("`{}` contains a non-ASCII character", &code[i..]));
            }
            j += 1;
        }
        out.push(Word {
            letter: ch.to_ascii_uppercase(),
            value: &code[start..j],
        });
        i = j;
    }
    Ok(out)
}

/// Parses a word's number.
fn number(w: &Word<'_>) -> Result<f64, (ParseIssueKind, String)> {
    if w.value.is_empty() {
        return Err((
            ParseIssueKind::BadNumber,
            format!("`{}` has no number: write e.g. `{}0`", w.letter, w.letter),
        ));
    }
    match w.value.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err((
            ParseIssueKind::NonFinite,
            format!(
                "`{}{}` is not a finite number: the program generator produced NaN or infinity here; regenerate it",
                w.letter, w.value
            ),
        )),
        Err(_) => Err((
            ParseIssueKind::BadNumber,
            format!("`{}{}` is not a number: fix or delete this word", w.letter, w.value),
        )),
    }
}

/// Removes `;` and `( … )` comments and `*checksum`; returns (code, `;` comment text).
fn split_comment(line: &str) -> (String, &str) {
    let (before, comment) = match line.find(';') {
        Some(k) => (&line[..k], &line[k + 1..]),
        None => (line, ""),
    };
    let mut code = String::with_capacity(before.len());
    let mut depth = 0usize;
    for c in before.chars() {
        match c {
            '(' => depth += 1,
            ')' if depth > 0 => depth -= 1,
            _ if depth == 0 => code.push(c),
            _ => {}
        }
    }
    if let Some(k) = code.find('*') {
        code.truncate(k);
    }
    (code, comment)
}

/// Mutable interpreter state.
struct State {
    /// Physical machine position.
    pos: [f64; 5],
    /// Which of X Y Z A C are known.
    known: [bool; 5],
    /// G92 offsets: physical = logical + offset.
    offset: [f64; 5],
    /// Logical E.
    e: f64,
    relative_xyz: bool,
    relative_e: bool,
    inches: bool,
    feed: Option<f64>,
    phase: Phase,
    layer: Option<u32>,
    path: Option<(u32, u32)>,
}

impl State {
    fn axes(&self) -> Axes {
        Axes {
            x: self.pos[0],
            y: self.pos[1],
            z: self.pos[2],
            a: self.pos[3],
            c: self.pos[4],
        }
    }
}

/// Reads the structure comments of pipeslice's writer.
fn structure_comment(comment: &str, st: &mut State) {
    let c = comment.trim();
    let word = |w: &str| {
        use crate::kinematics::Phase as P;
        [
            (P::Support, Phase::Support),
            (P::Tilt, Phase::Tilt),
            (P::Axial, Phase::Axial),
            (P::End, Phase::End),
        ]
        .into_iter()
        .find(|(p, _)| super::phase_word(*p).eq_ignore_ascii_case(w))
        .map(|(_, q)| q)
    };
    if let Some(rest) = c.strip_prefix(super::PHASE_TAG) {
        st.phase = word(rest.trim()).unwrap_or(st.phase);
        st.layer = None;
        st.path = None;
    } else if let Some(rest) = c.strip_prefix(super::LAYER_TAG) {
        let mut it = rest.split_whitespace();
        let first = it.next().unwrap_or("");
        let num = match first.parse::<u32>() {
            Ok(n) => Some(n),
            Err(_) => {
                if let Some(p @ (Phase::Support | Phase::Axial)) = word(first) {
                    st.phase = p;
                }
                it.next().and_then(|s| s.parse::<u32>().ok())
            }
        };
        if num.is_some() {
            st.layer = num;
            st.path = None;
        }
    } else if let Some(rest) = c.strip_prefix(super::PATH_TAG) {
        let v: Vec<u32> = rest
            .split_whitespace()
            .filter_map(|s| s.parse::<u32>().ok())
            .collect();
        match v.as_slice() {
            [l, p, ..] => {
                st.path = Some((*l, *p));
                st.layer = Some(*l);
            }
            [p] => st.path = Some((st.layer.unwrap_or(0), *p)),
            _ => {}
        }
    }
}

/// M codes whose rest of line is free text.
fn is_text_command(m: f64) -> bool {
    [23.0, 28.0, 30.0, 32.0, 117.0, 118.0, 928.0].contains(&m)
}

/// Replays `text` (see the module docs).
pub fn parse(text: &str) -> Replay {
    let mut out = Replay::default();
    let mut st = State {
        pos: [0.0; 5],
        known: [false, false, false, true, true],
        offset: [0.0; 5],
        e: 0.0,
        relative_xyz: false,
        relative_e: false,
        inches: false,
        feed: None,
        phase: Phase::Unknown,
        layer: None,
        path: None,
    };
    for (idx, raw) in text.lines().enumerate() {
        let line = idx + 1;
        out.lines = line;
        let (code, comment) = split_comment(raw);
        if !comment.is_empty() {
            structure_comment(comment, &mut st);
        }
        let ws = match words(&code) {
            Ok(w) => w,
            Err(m) => {
                out.issues.push(ParseIssue {
                    line,
                    kind: ParseIssueKind::Malformed,
                    message: m,
                });
                continue;
            }
        };
        // Drop the line number word.
        let ws: Vec<Word<'_>> = ws.into_iter().filter(|w| w.letter != 'N').collect();
        if ws.is_empty() {
            continue;
        }
        // Group words into commands with their parameters.
        let mut groups: Vec<(Word<'_>, Vec<Word<'_>>)> = Vec::new();
        let mut orphan = false;
        let mut text_cmd = false;
        for w in ws {
            if text_cmd {
                break;
            }
            if matches!(w.letter, 'G' | 'M' | 'T') {
                if w.letter == 'M' && w.value.parse::<f64>().map(is_text_command).unwrap_or(false) {
                    text_cmd = true;
                }
                groups.push((w, Vec::new()));
            } else if let Some(g) = groups.last_mut() {
                g.1.push(w);
            } else {
                orphan = true;
            }
        }
        if orphan {
            out.issues.push(ParseIssue {
                line,
                kind: ParseIssueKind::Malformed,
                message: "parameters without a command (G0/G1 are not modal in Marlin): add the command letter, e.g. `G1`".into(),
            });
        }
        for (cmd, params) in groups {
            let num = match number(&cmd) {
                Ok(v) => v,
                Err((kind, message)) => {
                    out.issues.push(ParseIssue {
                        line,
                        kind,
                        message,
                    });
                    continue;
                }
            };
            match cmd.letter {
                'G' => g_command(num, &params, line, &mut st, &mut out),
                'M' => {
                    if num == 82.0 {
                        st.relative_e = false;
                        out.modes.push(ModeChange {
                            line,
                            kind: ModeKind::AbsoluteE,
                        });
                    } else if num == 83.0 {
                        st.relative_e = true;
                        out.modes.push(ModeChange {
                            line,
                            kind: ModeKind::RelativeE,
                        });
                    }
                }
                _ => {}
            }
        }
    }
    out
}

fn issue(out: &mut Replay, line: usize, kind: ParseIssueKind, message: String) {
    out.issues.push(ParseIssue {
        line,
        kind,
        message,
    });
}

/// Parses the parameters of a command into letter → value, reporting problems; `allowed` lists
/// the letters a command accepts (`None`: any).
fn params_of(
    params: &[Word<'_>],
    allowed: Option<&str>,
    cmd: &str,
    line: usize,
    out: &mut Replay,
) -> Option<Vec<(char, f64)>> {
    let mut vals: Vec<(char, f64)> = Vec::with_capacity(params.len());
    let mut ok = true;
    for w in params {
        if let Some(allowed) = allowed {
            if !allowed.contains(w.letter) {
                issue(
                    out,
                    line,
                    ParseIssueKind::UnknownWord,
                    format!(
                        "`{}{}` is not an axis of this machine ({cmd} takes {}): delete it or fix the letter",
                        w.letter,
                        w.value,
                        allowed.chars().map(String::from).collect::<Vec<_>>().join(" ")
                    ),
                );
                ok = false;
                continue;
            }
        }
        if vals.iter().any(|(l, _)| *l == w.letter) {
            issue(
                out,
                line,
                ParseIssueKind::DuplicateWord,
                format!("`{}` appears twice on this {cmd}: keep one", w.letter),
            );
            ok = false;
            continue;
        }
        match number(w) {
            Ok(v) => vals.push((w.letter, v)),
            Err((kind, message)) => {
                issue(out, line, kind, message);
                ok = false;
            }
        }
    }
    ok.then_some(vals)
}

const AXIS_LETTERS: [char; 5] = ['X', 'Y', 'Z', 'A', 'C'];

fn g_command(num: f64, params: &[Word<'_>], line: usize, st: &mut State, out: &mut Replay) {
    let code = (num * 10.0).round() as i64;
    match code {
        0 | 10 => {
            let Some(vals) = params_of(params, Some("XYZACEF"), if code == 0 { "G0" } else { "G1" }, line, out) else {
                return;
            };
            linear_move(&vals, code == 0, line, st, out);
        }
        40 => {
            if let Some(vals) = params_of(params, None, "G4", line, out) {
                let mut s = 0.0;
                for (l, v) in vals {
                    match l {
                        'P' => s += v / 1000.0,
                        'S' => s += v,
                        _ => {}
                    }
                }
                out.dwells.push(Dwell { line, seconds: s.max(0.0) });
            }
        }
        200 => {
            st.inches = true;
            out.modes.push(ModeChange { line, kind: ModeKind::Inches });
        }
        210 => {
            st.inches = false;
            out.modes.push(ModeChange { line, kind: ModeKind::Millimetres });
        }
        900 => {
            st.relative_xyz = false;
            out.modes.push(ModeChange { line, kind: ModeKind::AbsolutePositions });
        }
        910 => {
            st.relative_xyz = true;
            out.modes.push(ModeChange { line, kind: ModeKind::RelativePositions });
        }
        920 => {
            let Some(vals) = params_of(params, Some("XYZACE"), "G92", line, out) else {
                return;
            };
            let scale = if st.inches { 25.4 } else { 1.0 };
            if vals.is_empty() {
                for i in 0..5 {
                    st.offset[i] = st.pos[i];
                }
                st.e = 0.0;
            }
            for (l, v) in vals {
                if l == 'E' {
                    st.e = v;
                } else if let Some(i) = AXIS_LETTERS.iter().position(|c| *c == l) {
                    let v = if i < 3 { v * scale } else { v };
                    st.offset[i] = st.pos[i] - v;
                }
            }
            out.modes.push(ModeChange { line, kind: ModeKind::SetPosition });
        }
        280 => {
            // the axis words of G28 are flags, written without numbers (`G28 X Y Z`) as often as
            // with (`G28 X0`); other words (Marlin's O, R, L) are options that move nothing here
            let named: Vec<usize> = params
                .iter()
                .filter_map(|w| AXIS_LETTERS.iter().position(|c| *c == w.letter))
                .collect();
            let all = named.is_empty();
            for i in 0..5 {
                if all || named.contains(&i) {
                    st.offset[i] = 0.0;
                    if i < 3 {
                        st.known[i] = false;
                    } else {
                        st.pos[i] = 0.0;
                        st.known[i] = true;
                    }
                }
            }
            out.modes.push(ModeChange { line, kind: ModeKind::Home });
        }
        20 | 30 | 50 => issue(
            out,
            line,
            ParseIssueKind::Unsupported,
            format!("arc/spline G{num} is not replayed: positions after this line may be wrong; use G1 segments"),
        ),
        // Harmless: plane selection, bed levelling, workspace, firmware retract, park...
        170 | 180 | 190 | 290 | 100 | 110 | 270 | 530 | 540 | 600 | 610 | 800 | 940 => {}
        _ => issue(
            out,
            line,
            ParseIssueKind::Unsupported,
            format!("G{num} is not replayed by the checker: it is ignored"),
        ),
    }
}

fn linear_move(vals: &[(char, f64)], rapid: bool, line: usize, st: &mut State, out: &mut Replay) {
    let scale = if st.inches { 25.4 } else { 1.0 };
    let from = st.axes();
    let from_known_before = st.known;
    let mut to = st.pos;
    let mut known = st.known;
    let mut e = 0.0;
    let relative_e = st.relative_e || st.relative_xyz;
    for &(l, v) in vals {
        match l {
            'F' => {
                if v > 0.0 {
                    st.feed = Some(v);
                }
            }
            'E' => {
                if relative_e {
                    e = v;
                    st.e += v;
                } else {
                    e = v - st.e;
                    st.e = v;
                }
            }
            _ => {
                if let Some(i) = AXIS_LETTERS.iter().position(|c| *c == l) {
                    let v = if i < 3 { v * scale } else { v };
                    if st.relative_xyz {
                        to[i] += v;
                    } else {
                        to[i] = v + st.offset[i];
                        known[i] = true;
                    }
                }
            }
        }
    }
    st.pos = to;
    st.known = known;
    let to_axes = st.axes();
    // Unknown start axes: take the end value (no sweep can be checked).
    let mut from = from;
    let mut from_known = true;
    for (i, k) in from_known_before.iter().enumerate().take(3) {
        if !k {
            from_known = false;
            match i {
                0 => from.x = to_axes.x,
                1 => from.y = to_axes.y,
                _ => from.z = to_axes.z,
            }
        }
    }
    let dxyz = (to_axes.xyz() - from.xyz()).norm();
    let turns = (to_axes.a - from.a).abs() > EPS_DEG || (to_axes.c - from.c).abs() > EPS_DEG;
    // From an unknown start, a commanded linear axis counts as motion of unknown length.
    let commanded_xyz = vals.iter().any(|(l, _)| matches!(l, 'X' | 'Y' | 'Z'));
    let moves_xyz = dxyz > EPS_MM || (!from_known && commanded_xyz);
    if !moves_xyz && !turns && e.abs() <= EPS_E {
        return;
    }
    let kind = if e < -EPS_E {
        ReplayKind::Retract
    } else if e > EPS_E {
        if moves_xyz || turns {
            ReplayKind::Extrude
        } else {
            ReplayKind::Unretract
        }
    } else if moves_xyz {
        ReplayKind::Travel
    } else {
        ReplayKind::Rotate
    };
    let basis = if moves_xyz {
        FeedBasis::Linear
    } else if turns {
        FeedBasis::Rotary
    } else {
        FeedBasis::Filament
    };
    let feed = st.feed.map(|f| {
        if basis == FeedBasis::Linear {
            f * scale
        } else {
            f
        }
    });
    out.moves.push(ReplayMove {
        line,
        from,
        to: to_axes,
        from_known,
        e,
        feed,
        basis,
        kind,
        rapid,
        relative_xyz: st.relative_xyz,
        relative_e,
        phase: st.phase,
        layer: st.layer,
        path: st.path,
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn g28_takes_bare_axis_letters() {
        let r = parse("G28 X Y Z\nG92 A0 C0\nG90\nG1 X1 Y1 Z1 F100\nG28 X0\n");
        assert!(r.issues.is_empty(), "{:?}", r.issues);
        assert_eq!(r.moves.len(), 1);
        assert_eq!(r.moves[0].to.x, 1.0);
    }

    #[test]
    fn words_with_and_without_spaces() {
        let r = parse("G90\nM83\nG1X10Y5.5 Z0.2F600 E0.5 ; comment\nN12 g1 x20 *45\n");
        assert!(r.issues.is_empty(), "{:?}", r.issues);
        assert_eq!(r.moves.len(), 2);
        let m = &r.moves[0];
        assert_eq!(m.line, 3);
        assert_relative_eq!(m.to.x, 10.0);
        assert_relative_eq!(m.to.y, 5.5);
        assert_relative_eq!(m.to.z, 0.2);
        assert_relative_eq!(m.e, 0.5);
        assert_eq!(m.feed, Some(600.0));
        assert_eq!(m.kind, ReplayKind::Extrude);
        assert!(!m.from_known);
        let m = &r.moves[1];
        assert_eq!(m.line, 4);
        assert!(m.from_known);
        assert_relative_eq!(m.from.x, 10.0);
        assert_relative_eq!(m.to.x, 20.0);
        assert_eq!(m.kind, ReplayKind::Travel);
    }

    #[test]
    fn bad_numbers_are_collected_with_lines() {
        let r = parse("G90\nG1 X1.2.3\nG1 Xnan Y2\nG1 B5\nG1 X\nG1 X1 X2\nG1 Y-inf\nX5\n");
        let got: Vec<(usize, ParseIssueKind)> = r.issues.iter().map(|i| (i.line, i.kind)).collect();
        assert_eq!(
            got,
            vec![
                (2, ParseIssueKind::BadNumber),
                (3, ParseIssueKind::NonFinite),
                (4, ParseIssueKind::UnknownWord),
                (5, ParseIssueKind::BadNumber),
                (6, ParseIssueKind::DuplicateWord),
                (7, ParseIssueKind::NonFinite),
                (8, ParseIssueKind::Malformed),
            ]
        );
        assert!(r.moves.is_empty());
    }

    #[test]
    fn extrusion_modes() {
        // absolute E with G92 reset
        let r = parse("G90\nM82\nG92 E0\nG1 X1 Y0 Z1 E1\nG1 X2 E3\nG1 E2.5\nG92 E0\nG1 X3 E0.5\n");
        let e: Vec<f64> = r.moves.iter().map(|m| m.e).collect();
        assert_eq!(e.len(), 4);
        assert_relative_eq!(e[0], 1.0);
        assert_relative_eq!(e[1], 2.0);
        assert_relative_eq!(e[2], -0.5);
        assert_relative_eq!(e[3], 0.5);
        assert_eq!(r.moves[2].kind, ReplayKind::Retract);
        // M83 then G90 keeps E relative (Marlin); G91 makes E relative too
        let r = parse("M83\nG90\nG1 X1 Y1 Z1 E1\nG1 X2 E1\nM82\nG91\nG1 X1 E2\n");
        let e: Vec<f64> = r.moves.iter().map(|m| m.e).collect();
        assert_relative_eq!(e[1], 1.0);
        assert_relative_eq!(e[2], 2.0);
        assert_relative_eq!(r.moves[2].to.x, 3.0);
        assert!(r.moves[2].relative_xyz);
    }

    #[test]
    fn feed_rule_and_kinds() {
        let r = parse("G90\nM83\nG0 X0 Y0 Z5 F3000\nG0 A90 C10 F1800\nG1 E-1 F1800\nG1 E1\nG0 X10 C20 F6000\n");
        let k: Vec<(ReplayKind, FeedBasis)> = r.moves.iter().map(|m| (m.kind, m.basis)).collect();
        assert_eq!(
            k,
            vec![
                (ReplayKind::Travel, FeedBasis::Linear),
                (ReplayKind::Rotate, FeedBasis::Rotary),
                (ReplayKind::Retract, FeedBasis::Filament),
                (ReplayKind::Unretract, FeedBasis::Filament),
                (ReplayKind::Travel, FeedBasis::Linear),
            ]
        );
        assert_relative_eq!(r.moves[1].to.a, 90.0);
        assert_relative_eq!(r.moves[4].to.c, 20.0);
        assert_eq!(r.moves[4].feed, Some(6000.0));
    }

    #[test]
    fn g92_offsets_and_inches() {
        let r = parse("G90\nG1 X10 Y10 Z10\nG92 X0\nG1 X5\nG20\nG1 Y1\nG21\nG91\nG1 Z-2\n");
        assert_relative_eq!(r.moves[1].to.x, 15.0);
        assert_relative_eq!(r.moves[2].to.y, 25.4);
        assert_relative_eq!(r.moves[3].to.z, 8.0);
    }

    #[test]
    fn comments_and_structure() {
        let r = parse(";PHASE:support\n;LAYER:support 3\nG1 X1 Y1 Z1 (paren) E1 ; c\n;PHASE:axial\n;LAYER:axial 2\n;PATH:2 17\nG1 X2 E1\nM117 Hello X world\n");
        assert!(r.issues.is_empty(), "{:?}", r.issues);
        assert_eq!(r.moves[0].phase, Phase::Support);
        assert_eq!(r.moves[0].layer, Some(3));
        assert_relative_eq!(r.moves[0].e, 1.0);
        assert_eq!(r.moves[1].phase, Phase::Axial);
        assert_eq!(r.moves[1].path, Some((2, 17)));
    }

    #[test]
    fn arcs_are_reported() {
        let r = parse("G2 X1 Y1 I1 J0\nG29\n");
        assert_eq!(r.issues.len(), 1);
        assert_eq!(r.issues[0].kind, ParseIssueKind::Unsupported);
        assert_eq!(r.issues[0].line, 1);
    }
}
