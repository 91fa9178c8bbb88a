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
//!
//! The submodules (private; the public items are re-exported here): `replay` (the output types:
//! moves, modes, issues, dwells), `lex` (comments, words and numbers of one line), `motion` (the
//! G codes: modes, `G92`, `G28`, `G4` and the G0/G1 moves under Marlin's feed rule); this file
//! holds the interpreter's state, the structure comments and the line loop, [`parse`].

mod lex;
mod motion;
mod replay;

pub use replay::{
    Dwell, FeedBasis, ModeChange, ModeKind, ParseIssue, ParseIssueKind, Phase, Replay, ReplayKind,
    ReplayMove,
};

use crate::kinematics::Axes;
use lex::{number, split_comment, words, Word};
use motion::g_command;

/// Below this, a linear displacement is no motion, mm.
pub const EPS_MM: f64 = 1e-9;
/// Below this, a rotary displacement is no motion, degrees.
pub const EPS_DEG: f64 = 1e-9;
/// Below this, a filament delta is no extrusion, mm.
pub const EPS_E: f64 = 1e-9;

/// Mutable interpreter state.
pub(super) struct State {
    /// Physical machine position.
    pub(super) pos: [f64; 5],
    /// Which of X Y Z A C are known.
    pub(super) known: [bool; 5],
    /// G92 offsets: physical = logical + offset.
    pub(super) offset: [f64; 5],
    /// Logical E.
    pub(super) e: f64,
    pub(super) relative_xyz: bool,
    pub(super) relative_e: bool,
    pub(super) inches: bool,
    pub(super) feed: Option<f64>,
    pub(super) phase: Phase,
    pub(super) layer: Option<u32>,
    pub(super) path: Option<(u32, u32)>,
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
    let blocks = blocks_of(text, BLOCK_BYTES);
    let mut first_line = 1;
    let mut replay = |block: Block<'_>| {
        replay_block(&block, first_line, &mut st, &mut out);
        first_line += block.lines.len();
    };
    // The lexis of a line (comments, words, numbers) depends on the line alone, the replay on
    // the lines before it: with threads to spare, lexing threads take the blocks in turn ahead
    // of this one, which replays them in order (the same blocks either way, so the same
    // replay).
    let threads = crate::par::default_threads();
    if text.len() >= PIPELINE_BYTES && threads > 1 {
        let lexers = threads.clamp(1, MAX_LEXERS);
        std::thread::scope(|s| {
            let rxs: Vec<_> = (0..lexers)
                .map(|t| {
                    let (tx, rx) = std::sync::mpsc::sync_channel::<Block<'_>>(BLOCKS_AHEAD);
                    let blocks = &blocks;
                    s.spawn(move || {
                        for b in blocks.iter().skip(t).step_by(lexers) {
                            if tx.send(lex_block(b)).is_err() {
                                break;
                            }
                        }
                    });
                    rx
                })
                .collect();
            for i in 0..blocks.len() {
                match rxs[i % lexers].recv() {
                    Ok(block) => replay(block),
                    // a lexing thread that stopped early panicked: the scope re-raises it
                    Err(_) => break,
                }
            }
        });
    } else {
        for b in &blocks {
            replay(lex_block(b));
        }
    }
    out
}

/// Programs from this size on are lexed on threads of their own ([`parse`]).
const PIPELINE_BYTES: usize = 1 << 16;
/// The text of a lexed block: about this many bytes, up to the end of a line.
const BLOCK_BYTES: usize = 1 << 18;
/// Lexed blocks each lexing thread may run ahead of the replay.
const BLOCKS_AHEAD: usize = 2;
/// Lexing threads at most (beside the replay).
const MAX_LEXERS: usize = 2;

/// `text` cut into blocks of about `size` bytes ([`BLOCK_BYTES`]), each ending just after a
/// line's `\n` (the last at the end of the text): the lines of the blocks, in order, are the
/// text's lines.
fn blocks_of(text: &str, size: usize) -> Vec<&str> {
    let mut blocks = Vec::with_capacity(text.len() / size.max(1) + 1);
    let mut rest = text;
    while !rest.is_empty() {
        let cut = match rest.as_bytes().get(size..) {
            None => rest.len(),
            Some(after) => after
                .iter()
                .position(|&b| b == b'\n')
                .map_or(rest.len(), |k| size + k + 1),
        };
        let (block, tail) = rest.split_at(cut);
        blocks.push(block);
        rest = tail;
    }
    blocks
}

/// The lexis of a block of lines: per line its `;` comment and its code's words (into
/// `words`), or why they cannot be split, or (a line with a `( … )` comment, whose code is a
/// buffer of its own) that code, split when replayed.
struct Block<'a> {
    lines: Vec<(&'a str, Lexed)>,
    words: Vec<Word<'a>>,
}

enum Lexed {
    Words(std::ops::Range<usize>),
    Malformed(String),
    Own(String),
}

/// The lines of `text` (a block of [`blocks_of`]), lexed.
fn lex_block(text: &str) -> Block<'_> {
    let n = text.len() / 32 + 1;
    let mut block = Block {
        lines: Vec::with_capacity(n),
        words: Vec::with_capacity(5 * n),
    };
    let mut ws: Vec<Word<'_>> = Vec::new();
    for raw in text.lines() {
        let (code, comment) = split_comment(raw);
        let lexed = match code {
            std::borrow::Cow::Borrowed(c) => match words(c, &mut ws) {
                Ok(()) => {
                    let start = block.words.len();
                    block.words.append(&mut ws);
                    Lexed::Words(start..block.words.len())
                }
                Err(m) => Lexed::Malformed(m),
            },
            std::borrow::Cow::Owned(c) => Lexed::Own(c),
        };
        block.lines.push((comment, lexed));
    }
    block
}

/// Replays a lexed block whose first line is line `first_line` of the program.
fn replay_block(block: &Block<'_>, first_line: usize, st: &mut State, out: &mut Replay) {
    for (k, (comment, lexed)) in block.lines.iter().enumerate() {
        let line = first_line + k;
        out.lines = line;
        if !comment.is_empty() {
            structure_comment(comment, st);
        }
        match lexed {
            Lexed::Words(r) => line_commands(&block.words[r.clone()], line, st, out),
            Lexed::Malformed(m) => malformed(m.clone(), line, out),
            Lexed::Own(code) => {
                let mut own = Vec::new();
                match words(code, &mut own) {
                    Ok(()) => line_commands(&own, line, st, out),
                    Err(m) => malformed(m, line, out),
                }
            }
        }
    }
}

/// A line whose code cannot be split into words.
fn malformed(message: String, line: usize, out: &mut Replay) {
    out.issues.push(ParseIssue {
        line,
        kind: ParseIssueKind::Malformed,
        message,
    });
}

/// The commands of one line's words (`N` dropped): grouped into commands with their
/// parameters, each replayed.
fn line_commands(ws: &[Word<'_>], line: usize, st: &mut State, out: &mut Replay) {
    if ws.is_empty() {
        return;
    }
    // Commands are G, M and T words, each with the words up to the next as its parameters;
    // words before the first are orphans, and nothing after a text command (M117 …) counts.
    let is_cmd = |w: &Word<'_>| matches!(w.letter, 'G' | 'M' | 'T');
    let first = ws.iter().position(is_cmd);
    if first != Some(0) {
        out.issues.push(ParseIssue {
            line,
            kind: ParseIssueKind::Malformed,
            message: "parameters without a command (G0/G1 are not modal in Marlin): add the command letter, e.g. `G1`".into(),
        });
    }
    let Some(mut i) = first else {
        return;
    };
    while i < ws.len() {
        let cmd = &ws[i];
        let text_cmd = cmd.letter == 'M' && cmd.finite().is_some_and(is_text_command);
        let end = if text_cmd {
            i + 1
        } else {
            ws[i + 1..]
                .iter()
                .position(is_cmd)
                .map_or(ws.len(), |k| i + 1 + k)
        };
        command(cmd, &ws[i + 1..end], line, st, out);
        if text_cmd {
            break;
        }
        i = end;
    }
}

/// Replays one command with its parameters.
fn command(cmd: &Word<'_>, params: &[Word<'_>], line: usize, st: &mut State, out: &mut Replay) {
    let num = match number(cmd) {
        Ok(v) => v,
        Err((kind, message)) => {
            out.issues.push(ParseIssue {
                line,
                kind,
                message,
            });
            return;
        }
    };
    match cmd.letter {
        'G' => g_command(num, params, line, st, out),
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

pub(super) fn issue(out: &mut Replay, line: usize, kind: ParseIssueKind, message: String) {
    out.issues.push(ParseIssue {
        line,
        kind,
        message,
    });
}

/// Parses the parameters of a command into letter → value, reporting problems; `allowed` lists
/// the letters a command accepts (`None`: any).
#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(3000))]
        /// The blocks' lines, in order, are the text's lines (`\r\n`, empty lines and a last
        /// line without its `\n` included), whatever the block size.
        #[test]
        fn blocks_hold_the_lines_in_order(
            parts in proptest::collection::vec(("[a-z0-9 ;]{0,12}", 0..4usize), 0..40),
            size in 0..60usize,
        ) {
            let text: String = parts
                .iter()
                .map(|(l, end)| format!("{l}{}", ["\n", "\r\n", "", "\n\n"][*end]))
                .collect();
            let blocks = blocks_of(&text, size);
            proptest::prop_assert_eq!(blocks.concat(), text.clone());
            let got: Vec<&str> = blocks.iter().flat_map(|b| b.lines()).collect();
            proptest::prop_assert_eq!(got, text.lines().collect::<Vec<_>>());
            for b in &blocks[..blocks.len().saturating_sub(1)] {
                proptest::prop_assert!(b.ends_with('\n'));
            }
        }
    }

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

    /// How a line's words group into commands: several commands on a line, `N` words anywhere,
    /// orphan words before the first command (reported, the commands after them still run),
    /// nothing after a text command, `( … )` comments and `*` checksums cut before the words.
    #[test]
    fn words_group_into_commands() {
        let text = "G90 M83 G1 X1 Y1 Z1 F600\n                    X5 G1 X2 E1\n                    N7 G1 N8 X3 E1 *12\n                    M117 G1 X9 E1\n                    G1 (X8) X4 *7 (E9\n                    G1 X5 ) E1\n                    G1 X6 E1 M82\n";
        let r = parse(text);
        let lines: Vec<usize> = r.moves.iter().map(|m| m.line).collect();
        let xs: Vec<f64> = r.moves.iter().map(|m| m.to.x).collect();
        assert_eq!(lines, [1, 2, 3, 5, 7], "{:?}", r.moves);
        assert_eq!(xs, [1.0, 2.0, 3.0, 4.0, 6.0]);
        // relative E from line 1's M83; line 7's M82 comes after its move
        assert_relative_eq!(r.moves[1].e, 1.0);
        assert_eq!(r.moves[4].kind, ReplayKind::Extrude);
        let issues: Vec<(usize, ParseIssueKind)> =
            r.issues.iter().map(|i| (i.line, i.kind)).collect();
        assert_eq!(
            issues,
            [
                (2, ParseIssueKind::Malformed),
                (6, ParseIssueKind::Malformed)
            ],
            "{:?}",
            r.issues
        );
        assert!(r.issues[0].message.contains("without a command"));
        assert!(r.issues[1].message.contains("is not a G-code word"));
        assert_eq!(
            r.modes.last().map(|m| (m.line, m.kind)),
            Some((7, ModeKind::AbsoluteE))
        );
    }

    #[test]
    fn arcs_are_reported() {
        let r = parse("G2 X1 Y1 I1 J0\nG29\n");
        assert_eq!(r.issues.len(), 1);
        assert_eq!(r.issues[0].kind, ParseIssueKind::Unsupported);
        assert_eq!(r.issues[0].line, 1);
    }
}
