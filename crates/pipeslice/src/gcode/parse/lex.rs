//! One line's lexis: comments (`;` and `( … )`), `N` line numbers and `*` checksums removed,
//! words written with or without spaces, and their numbers (NaN, inf and malformed values refused).

use super::ParseIssueKind;
use std::borrow::Cow;

/// One `letter value` word.
pub(super) struct Word<'a> {
    pub(super) letter: char,
    pub(super) value: &'a str,
}

/// Splits a line (comments already removed) into words, `N` line numbers left out, into `out`
/// (cleared first; a buffer reused from line to line).
pub(super) fn words<'a>(code: &'a str, out: &mut Vec<Word<'a>>) -> Result<(), String> {
    out.clear();
    let bytes = code.as_bytes();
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
        let letter = ch.to_ascii_uppercase();
        if letter != 'N' {
            out.push(Word {
                letter,
                value: &code[start..j],
            });
        }
        i = j;
    }
    Ok(())
}

/// Parses a word's number.
pub(super) fn number(w: &Word<'_>) -> Result<f64, (ParseIssueKind, String)> {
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

/// Removes `;` and `( … )` comments and `*checksum`; returns (code, `;` comment text). The
/// code is borrowed from the line unless it holds a `( … )` comment.
pub(super) fn split_comment(line: &str) -> (Cow<'_, str>, &str) {
    let (before, comment) = match line.find(';') {
        Some(k) => (&line[..k], &line[k + 1..]),
        None => (line, ""),
    };
    if !before.contains('(') {
        let code = before.find('*').map_or(before, |k| &before[..k]);
        return (Cow::Borrowed(code), comment);
    }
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
    (Cow::Owned(code), comment)
}
