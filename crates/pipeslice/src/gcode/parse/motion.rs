//! The G codes: `G90`/`G91`, `G20`/`G21`, `G92`, `G28`, `G4` and the `G0`/`G1` moves, replayed
//! from the interpreter's state under Marlin's feed rule ([`super::FeedBasis`]) into moves.

use super::lex::{number, Word};
use super::{
    issue, Dwell, FeedBasis, ModeChange, ModeKind, ParseIssueKind, Replay, ReplayKind, ReplayMove,
    State, EPS_DEG, EPS_E, EPS_MM,
};

/// A command's parameter values, in the order written: each letter at most once, so 26 at most
/// (kept on the stack: a G1 line is parsed without allocating).
pub(super) struct Params {
    vals: [(char, f64); 26],
    len: usize,
}

impl Params {
    fn new() -> Params {
        Params {
            vals: [(' ', 0.0); 26],
            len: 0,
        }
    }

    fn push(&mut self, v: (char, f64)) {
        // a letter at most once (the caller refuses repeats), so there is always room
        if let Some(slot) = self.vals.get_mut(self.len) {
            *slot = v;
            self.len += 1;
        }
    }
}

impl std::ops::Deref for Params {
    type Target = [(char, f64)];
    fn deref(&self) -> &[(char, f64)] {
        &self.vals[..self.len]
    }
}

/// A command's parameters into `vals` (a caller's, so the 26 slots are not copied out):
/// whether every word is a number of an allowed letter, written once (each that is not makes
/// an issue).
pub(super) fn params_of(
    params: &[Word<'_>],
    allowed: Option<&str>,
    cmd: &str,
    line: usize,
    out: &mut Replay,
    vals: &mut Params,
) -> bool {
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
    ok
}

pub(super) const AXIS_LETTERS: [char; 5] = ['X', 'Y', 'Z', 'A', 'C'];

pub(super) fn g_command(
    num: f64,
    params: &[Word<'_>],
    line: usize,
    st: &mut State,
    out: &mut Replay,
) {
    let code = (num * 10.0).round() as i64;
    match code {
        0 | 10 => {
            let mut vals = Params::new();
            if !params_of(params, Some("XYZACEF"), if code == 0 { "G0" } else { "G1" }, line, out, &mut vals) {
                return;
            }
            linear_move(&vals, code == 0, line, st, out);
        }
        40 => {
            let mut vals = Params::new();
            if params_of(params, None, "G4", line, out, &mut vals) {
                let mut s = 0.0;
                for &(l, v) in vals.iter() {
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
            let mut vals = Params::new();
            if !params_of(params, Some("XYZACE"), "G92", line, out, &mut vals) {
                return;
            }
            let scale = if st.inches { 25.4 } else { 1.0 };
            if vals.is_empty() {
                for i in 0..5 {
                    st.offset[i] = st.pos[i];
                }
                st.e = 0.0;
            }
            for &(l, v) in vals.iter() {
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

pub(super) fn linear_move(
    vals: &[(char, f64)],
    rapid: bool,
    line: usize,
    st: &mut State,
    out: &mut Replay,
) {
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
