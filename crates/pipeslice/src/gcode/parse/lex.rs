//! One line's lexis: comments (`;` and `( … )`), `N` line numbers and `*` checksums removed,
//! words written with or without spaces, and their numbers (NaN, inf and malformed values refused).

use super::ParseIssueKind;
use std::borrow::Cow;

/// One `letter value` word, its number read as it is split off ([`number`] reports it).
pub(super) struct Word<'a> {
    pub(super) letter: char,
    pub(super) value: &'a str,
    num: Result<f64, NumError>,
}

impl Word<'_> {
    /// The word's value, if it is a finite number.
    pub(super) fn finite(&self) -> Option<f64> {
        self.num.ok()
    }
}

/// Why a word's value is no number (the message is written when a command reads it: a text
/// command's words, or G28's bare axis letters, are never read as numbers).
#[derive(Clone, Copy, Debug, PartialEq)]
enum NumError {
    Empty,
    NonFinite,
    Bad,
}

/// A word's value as a finite number.
fn read_number(value: &str) -> Result<f64, NumError> {
    if value.is_empty() {
        return Err(NumError::Empty);
    }
    match decimal(value).map_or_else(|| value.parse::<f64>(), Ok) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(NumError::NonFinite),
        Err(_) => Err(NumError::Bad),
    }
}

/// Byte classes of [`words`]: what `char::is_ascii_whitespace`, `is_ascii_alphabetic`,
/// `is_ascii_digit` and `is_ascii` say of the byte as a char (a byte of 128 or more is the
/// part of a non-ASCII character), and the decimal point.
const WS: u8 = 1;
const ALPHA: u8 = 2;
const DIGIT: u8 = 4;
const DOT: u8 = 8;
const NON_ASCII: u8 = 16;

static CLASS: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut b = 0usize;
    while b < 256 {
        let c = b as u8;
        t[b] = if c >= 128 {
            NON_ASCII
        } else if c.is_ascii_whitespace() {
            WS
        } else if c.is_ascii_alphabetic() {
            ALPHA
        } else if c.is_ascii_digit() {
            DIGIT
        } else if c == b'.' {
            DOT
        } else {
            0
        };
        b += 1;
    }
    t
};

/// Powers of ten exact as doubles, for [`decimal`] and [`words`]' fused reading.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Splits a line (comments already removed) into words, `N` line numbers left out, into `out`
/// (cleared first; a buffer reused from line to line).
///
/// A word ends at whitespace, at the end of the line, or at a letter right after a digit or a
/// point (`G1X10Y5`). Its number is read while the word is scanned when it is a plain decimal
/// whose digits make an integer m ≤ 2^53 with at most 22 of them after the point: m and 10^k
/// are exact doubles, so m / 10^k is the correctly rounded value, the double `str::parse`
/// gives (as in [`decimal`]). Any other value (an exponent, more digits, no digit) is read by
/// [`read_number`].
pub(super) fn words<'a>(code: &'a str, out: &mut Vec<Word<'a>>) -> Result<(), String> {
    out.clear();
    let bytes = code.as_bytes();
    let n = bytes.len();
    let mut i = 0;
    while i < n {
        let ch = bytes[i];
        let class = CLASS[usize::from(ch)];
        if class & WS != 0 {
            i += 1;
            continue;
        }
        if class & ALPHA == 0 {
            return Err(format!(
                "`{}` is not a G-code word (a letter and a number)",
                &code[i..]
            ));
        }
        let start = i + 1;
        let mut j = start;
        // the value's sign, as `decimal` reads it
        let mut neg = false;
        if j < n && (bytes[j] == b'-' || bytes[j] == b'+') {
            neg = bytes[j] == b'-';
            j += 1;
        }
        // the digits as an integer (exact up to 19 of them), digits after the point
        let (mut m, mut digits, mut after, mut point, mut fast) =
            (0u64, 0usize, 0usize, false, true);
        while j < n {
            let c = bytes[j];
            let k = CLASS[usize::from(c)];
            if k & DIGIT != 0 {
                m = m.wrapping_mul(10).wrapping_add(u64::from(c - b'0'));
                digits += 1;
                after += usize::from(point);
                j += 1;
                continue;
            }
            if k & DOT != 0 {
                fast &= !point;
                point = true;
                j += 1;
                continue;
            }
            if k & WS != 0 {
                break;
            }
            // a letter right after a digit or a point starts the next word
            if k & ALPHA != 0 && j > start && CLASS[usize::from(bytes[j - 1])] & (DIGIT | DOT) != 0
            {
                break;
            }
            if k & NON_ASCII != 0 {
                return Err(format!("`{}` contains a non-ASCII character", &code[i..]));
            }
            // a sign or a letter inside the value: not a plain decimal
            fast = false;
            j += 1;
        }
        let letter = char::from(ch.to_ascii_uppercase());
        if letter != 'N' {
            let value = &code[start..j];
            let exact = digits <= 19 && m <= 1 << 53;
            let num = if fast && exact && digits > 0 && after < POW10.len() {
                let v = m as f64 / POW10[after];
                Ok(if neg { -v } else { v })
            } else {
                read_number(value)
            };
            out.push(Word { letter, value, num });
        }
        i = j;
    }
    Ok(())
}

/// A word's number, or the issue it makes.
pub(super) fn number(w: &Word<'_>) -> Result<f64, (ParseIssueKind, String)> {
    match w.num {
        Ok(v) => Ok(v),
        Err(NumError::Empty) => Err((
            ParseIssueKind::BadNumber,
            format!("`{}` has no number: write e.g. `{}0`", w.letter, w.letter),
        )),
        Err(NumError::NonFinite) => Err((
            ParseIssueKind::NonFinite,
            format!(
                "`{}{}` is not a finite number: the program generator produced NaN or infinity here; regenerate it",
                w.letter, w.value
            ),
        )),
        Err(NumError::Bad) => Err((
            ParseIssueKind::BadNumber,
            format!("`{}{}` is not a number: fix or delete this word", w.letter, w.value),
        )),
    }
}

/// The value of a plain decimal (`[+-]digits[.digits]`, at least one digit) of at most 15
/// significant digits and 22 after the point, the case of every number a slicer writes: the
/// digits as an integer m < 2^53 and 10^k are both exact doubles, so m / 10^k is one correctly
/// rounded division, the double nearest the decimal, which is what `str::parse` returns (Clinger's
/// fast path). `None` for anything else (the caller parses it the general way).
pub(super) fn decimal(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    let (neg, digits) = match b.first()? {
        b'-' => (true, &b[1..]),
        b'+' => (false, &b[1..]),
        _ => (false, b),
    };
    let (mut m, mut n, mut after, mut point) = (0u64, 0usize, 0usize, false);
    for &c in digits {
        match c {
            b'0'..=b'9' => {
                // at most 15 significant digits: m < 10^15 < 2^53 (leading zeros are free)
                if m > 0 || c != b'0' {
                    n += 1;
                    if n > 15 {
                        return None;
                    }
                }
                m = 10 * m + u64::from(c - b'0');
                if point {
                    after += 1;
                }
            }
            b'.' if !point => point = true,
            _ => return None,
        }
    }
    let any_digit = digits.len() > usize::from(point);
    if !any_digit || after >= POW10.len() {
        return None;
    }
    let v = m as f64 / POW10[after];
    Some(if neg { -v } else { v })
}

/// Removes `;` and `( … )` comments and `*checksum`; returns (code, `;` comment text). The
/// code is borrowed from the line unless it holds a `( … )` comment.
///
/// One pass over the line up to its `;` (every line of the check's replay comes through here):
/// a line without `(` before its `;` is its code up to the first `*`, as the general rule
/// ([`split_comment_parens`]) makes it.
pub(super) fn split_comment(line: &str) -> (Cow<'_, str>, &str) {
    let mut star = None;
    for (k, &c) in line.as_bytes().iter().enumerate() {
        match c {
            // ASCII bytes are char boundaries of any UTF-8 text
            b';' => return (Cow::Borrowed(&line[..star.unwrap_or(k)]), &line[k + 1..]),
            b'*' if star.is_none() => star = Some(k),
            b'(' => return split_comment_parens(line),
            _ => {}
        }
    }
    (Cow::Borrowed(&line[..star.unwrap_or(line.len())]), "")
}

/// [`split_comment`] by the general rule: the `;` comment cut off first, then every `( … )`
/// (nested ones too) removed from what is before it, then the `*checksum`.
fn split_comment_parens(line: &str) -> (Cow<'_, str>, &str) {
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

#[cfg(test)]
mod tests {
    use super::{decimal, read_number, split_comment, split_comment_parens, words, Word};

    /// The two-pass lexis `words` replaced (the word's end found first, then its number read
    /// from it): the reference it must agree with.
    fn words_reference<'a>(code: &'a str, out: &mut Vec<Word<'a>>) -> Result<(), String> {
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
                let value = &code[start..j];
                out.push(Word {
                    letter,
                    value,
                    num: read_number(value),
                });
            }
            i = j;
        }
        Ok(())
    }

    /// A word as comparable data: letter, value, and the number's bits or its error.
    fn key(w: &Word<'_>) -> (char, String, Result<u64, u8>) {
        let num = match w.num {
            Ok(v) => Ok(v.to_bits()),
            Err(e) => Err(e as u8),
        };
        (w.letter, w.value.to_string(), num)
    }

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(20000))]
        /// The fast path gives `str::parse`'s double, bit for bit, wherever it answers.
        #[test]
        fn decimal_is_str_parse(
            sign in 0..3usize, int in "[0-9]{0,12}", frac in proptest::option::of("[0-9]{0,14}"),
        ) {
            let s = format!("{}{int}{}", ["", "-", "+"][sign], frac.map(|f| format!(".{f}")).unwrap_or_default());
            match (decimal(&s), s.parse::<f64>()) {
                (Some(v), Ok(w)) => proptest::prop_assert_eq!(v.to_bits(), w.to_bits(), "{}", s),
                (Some(v), Err(_)) => proptest::prop_assert!(false, "{} read as {} but is no number", s, v),
                (None, _) => {}
            }
        }

        /// The one-pass split gives the general rule's code and comment on any line of
        /// G-code characters, comments, parentheses, checksums and non-ASCII text.
        #[test]
        fn split_comment_is_the_general_rule(line in "[G1XYZ0-9. ;*()é\\-]{0,40}") {
            proptest::prop_assert_eq!(split_comment(&line), split_comment_parens(&line), "{:?}", line);
        }

        /// The one-pass lexis gives the reference's words, numbers (to the bit) and errors on
        /// any line of letters, digits, signs, points, spaces, exponents and non-ASCII text.
        #[test]
        fn words_are_the_two_pass_lexis(line in "([GXYZACEFNgxe]?[-+]?[0-9]{0,17}[.]?[0-9]{0,24}[ \t]?|[.+-eé#: ]){0,8}") {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let (ra, rb) = (words(&line, &mut a), words_reference(&line, &mut b));
            proptest::prop_assert_eq!(ra, rb, "{:?}", line);
            proptest::prop_assert_eq!(a.iter().map(key).collect::<Vec<_>>(), b.iter().map(key).collect::<Vec<_>>(), "{:?}", line);
        }

        /// Numbers as the G-code writer prints them (3 to 6 decimals) all take the fast path.
        #[test]
        fn written_numbers_take_the_fast_path(v in -1.0e5..1.0e5f64, d in 0..7usize) {
            let s = format!("{v:.d$}");
            proptest::prop_assert_eq!(decimal(&s).map(f64::to_bits), s.parse::<f64>().ok().map(f64::to_bits), "{}", s);
        }
    }

    /// Values at the edges of the fused reading (2^53 and beyond, a u64's wrap at 20 digits,
    /// 22 and 23 digits after the point, leading zeros) read as `str::parse` reads them.
    #[test]
    fn words_read_edge_values_as_str_parse() {
        for v in [
            "9007199254740992",
            "9007199254740993",
            "900719925474099.3",
            "18446744073709551617",
            "18446744073709551616.5",
            "0000000000000000000000012.5",
            "0.0000000000000000000001",
            "0.00000000000000000000001",
            "-0",
            "-.5",
            "+7.",
        ] {
            let line = format!("X{v}");
            let mut ws = Vec::new();
            assert_eq!(words(&line, &mut ws), Ok(()));
            assert_eq!(ws.len(), 1);
            assert_eq!(
                ws[0].finite().map(f64::to_bits),
                v.parse::<f64>().ok().map(f64::to_bits),
                "{v}"
            );
        }
    }

    #[test]
    fn decimal_refuses_what_it_cannot_read_exactly() {
        for s in [
            "",
            "-",
            "+",
            ".",
            "-.",
            "1.2.3",
            "1e5",
            "inf",
            "NaN",
            "0x10",
            "1234567890123456",
            "1 2",
        ] {
            assert_eq!(decimal(s), None, "{s}");
        }
        assert_eq!(
            decimal("-0.000").map(f64::to_bits),
            Some((-0.0f64).to_bits())
        );
        assert_eq!(decimal(".5"), Some(0.5));
        assert_eq!(decimal("5."), Some(5.0));
        assert_eq!(decimal("000000000000000000000012.5"), Some(12.5));
    }
}
