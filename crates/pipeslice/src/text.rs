//! Numbers as text, for the G-code and for messages alike: fixed decimals, never "-0.000" (a
//! line or a message should not depend on the sign of a rounding error). At the bottom of the
//! crate, so every stage can word its messages without reaching into the G-code writer.

/// Formats `v` with `decimals` decimals; `None` for NaN or infinity; never "-0.000".
pub fn fmt_num(v: f64, decimals: usize) -> Option<String> {
    fmt_fixed(v, decimals).map(|f| f.as_str().to_owned())
}

/// A number as [`fmt_num`] writes it, held without allocating when it is short (every number
/// of a G-code line): the G-code writer formats five axes, E and F per move and compares them
/// with the last ones written.
#[derive(Clone, Debug)]
pub enum Fixed {
    /// The text's bytes (ASCII), right-aligned, and where they start.
    Short([u8; SHORT], u8),
    /// A long text (a number beyond 2³¹ units of its last decimal).
    Long(String),
}

/// The longest [`Fixed::Short`] text.
const SHORT: usize = 22;

impl Fixed {
    /// The text.
    pub fn as_str(&self) -> &str {
        match self {
            // only ASCII digits, '-' and '.' are ever written into a short one
            Fixed::Short(..) => std::str::from_utf8(self.as_bytes()).unwrap_or(""),
            Fixed::Long(s) => s,
        }
    }

    /// The text's bytes (ASCII).
    pub fn as_bytes(&self) -> &[u8] {
        match self {
            Fixed::Short(b, start) => b.get(usize::from(*start)..).unwrap_or(&[]),
            Fixed::Long(s) => s.as_bytes(),
        }
    }
}

impl PartialEq for Fixed {
    fn eq(&self, other: &Fixed) -> bool {
        self.as_bytes() == other.as_bytes()
    }
}

impl std::fmt::Display for Fixed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// [`fmt_num`]'s text as a [`Fixed`].
pub fn fmt_fixed(v: f64, decimals: usize) -> Option<Fixed> {
    if !v.is_finite() {
        return None;
    }
    if let Some(s) = fmt_fixed_fast(v, decimals) {
        return Some(s);
    }
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        Some(Fixed::Long(s[1..].to_string()))
    } else {
        Some(Fixed::Long(s))
    }
}

/// The common case of [`fmt_num`] without the formatting machinery (most of the G-code
/// writer's time): the same text as `format!("{v:.decimals$}")` with the `-0` rule, or `None`
/// when it cannot be sure and the exact formatter must decide. For |v|·10^d < 2³¹ the product
/// is within 2⁻²² of the exact one, so away from a tie (fraction within 10⁻⁵ of ½) its nearest
/// integer is the correctly rounded one.
fn fmt_fixed_fast(v: f64, decimals: usize) -> Option<Fixed> {
    const POW10: [u64; 7] = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000];
    let unit = *POW10.get(decimals)?;
    let p = v.abs() * unit as f64;
    if p >= 2_147_483_648.0 {
        // (v is finite, so p is never NaN)
        return None;
    }
    // 0 ≤ p < 2³¹: truncation is the floor, and p − floor is exact (Sterbenz), so n is
    // p.round() without the library calls either takes on the x86-64 baseline
    let floor = p as u32;
    let frac = p - f64::from(floor);
    if (frac - 0.5).abs() < 1e-5 {
        return None;
    }
    let n = floor + u32::from(frac >= 0.5);
    // right to left, two digits at a time: the decimals (exactly `decimals`, zero-padded), the
    // point, the integer part (at least one digit) and a sign; at most 12 bytes, always short
    let mut s = [0u8; SHORT];
    let mut k = SHORT;
    let put_pair = |s: &mut [u8; SHORT], k: &mut usize, v: u32| {
        let p = 2 * v as usize;
        *k -= 2;
        s[*k] = PAIRS[p];
        s[*k + 1] = PAIRS[p + 1];
    };
    let (mut int, mut dec) = (n / unit as u32, n % unit as u32);
    let mut left = decimals;
    while left >= 2 {
        put_pair(&mut s, &mut k, dec % 100);
        dec /= 100;
        left -= 2;
    }
    if left == 1 {
        k -= 1;
        s[k] = b'0' + dec as u8;
    }
    if decimals > 0 {
        k -= 1;
        s[k] = b'.';
    }
    while int >= 100 {
        put_pair(&mut s, &mut k, int % 100);
        int /= 100;
    }
    if int >= 10 {
        put_pair(&mut s, &mut k, int);
    } else {
        k -= 1;
        s[k] = b'0' + int as u8;
    }
    if v < 0.0 && n != 0 {
        k -= 1;
        s[k] = b'-';
    }
    Some(Fixed::Short(s, k as u8))
}

/// The two-digit numbers 00 to 99, as text.
const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// [`fmt_num`] for a message: a non-finite value as Rust writes it (`NaN`, `inf`, `-inf`).
pub fn num(v: f64, decimals: usize) -> String {
    fmt_num(v, decimals).unwrap_or_else(|| format!("{v}"))
}

/// The number of `\n` bytes in `text` (a G-code's line count), 8 bytes at a time in a `u64`:
/// a byte of `w ^ 0x0a…0a` is zero exactly where `w` has a newline, and
/// `!(((x & 0x7f…) + 0x7f…) | x) & 0x80…` marks exactly the zero bytes (no carry leaves a
/// byte). The marks are tallied per byte lane and summed every 255 words, before a lane could
/// wrap. A filtered count, which the compiler widens to 64 bits a byte, took 2.4 ms on a 5 MB
/// G-code.
pub fn count_newlines(text: &[u8]) -> usize {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const NL: u64 = 0x0a0a_0a0a_0a0a_0a0a;
    const LANE_PAIRS: u64 = 0x00ff_00ff_00ff_00ff;
    let mut n = 0;
    let mut blocks = text.chunks_exact(255 * 8);
    for block in blocks.by_ref() {
        let mut tally = 0u64;
        for c in block.chunks_exact(8) {
            let w = u64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
            let x = w ^ NL;
            tally += (!(((x & LOW7) + LOW7) | x) >> 7) & 0x0101_0101_0101_0101;
        }
        // 8 lanes of at most 255 → 4 of at most 510 → their sum in the top 16 bits
        let pairs = (tally & LANE_PAIRS) + ((tally >> 8) & LANE_PAIRS);
        n += (pairs.wrapping_mul(0x0001_0001_0001_0001) >> 48) as usize;
    }
    n + blocks.remainder().iter().filter(|&&b| b == b'\n').count()
}

#[cfg(test)]
mod tests {
    use super::{count_newlines, fmt_fixed, fmt_num};

    /// The tallied count is the plain one for texts of every length around the block size,
    /// of no newlines, all newlines (a tally's 255 per block at the most) and random bytes.
    #[test]
    fn newlines_are_counted_as_by_a_filter() {
        use proptest::prelude::*;
        use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
        let plain = |t: &[u8]| t.iter().filter(|&&b| b == b'\n').count();
        let block = 255 * 8;
        for len in [
            0,
            1,
            31,
            32,
            33,
            block - 1,
            block,
            block + 1,
            3 * block + 17,
        ] {
            for fill in [b'\n', b'x'] {
                let t = vec![fill; len];
                assert_eq!(count_newlines(&t), plain(&t), "{len} × {fill}");
            }
        }
        let mut runner = TestRunner::new_with_rng(
            Config::with_cases(64),
            TestRng::from_seed(RngAlgorithm::ChaCha, &[5; 32]),
        );
        let text = proptest::collection::vec(prop_oneof![Just(b'\n'), any::<u8>()], 0..30_000);
        runner
            .run(&text, |t| {
                prop_assert_eq!(count_newlines(&t), plain(&t));
                Ok(())
            })
            .unwrap();
    }

    /// What `fmt_num` must write: Rust's own fixed formatting, "-0.000" written "0.000".
    fn reference(v: f64, d: usize) -> String {
        let s = format!("{v:.d$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(50000))]
        /// The fast path writes exactly Rust's fixed formatting (with the -0 rule), for any
        /// finite value and 0–7 decimals: near ties, huge and tiny values included.
        #[test]
        fn fmt_num_is_rusts_fixed_formatting(
            x in -3.0e6..3.0e6f64, bits in proptest::num::u64::ANY, d in 0..8usize,
            k in -2_000_000_000i64..2_000_000_000, half in proptest::bool::ANY,
        ) {
            let tie = (k as f64 + if half { 0.5 } else { 0.49999 }) / 10f64.powi(d as i32);
            for v in [x, f64::from_bits(bits), tie, x * 1e-7, x.round()] {
                if v.is_finite() {
                    let want = reference(v, d);
                    let got = fmt_num(v, d);
                    proptest::prop_assert_eq!(got.as_deref(), Some(want.as_str()), "{:e} {}", v, d);
                    let f = fmt_fixed(v, d);
                    proptest::prop_assert_eq!(f.as_ref().map(|f| f.as_bytes()), Some(want.as_bytes()));
                } else {
                    proptest::prop_assert!(fmt_num(v, d).is_none());
                }
            }
        }
    }

    #[test]
    fn fixed_compares_its_text() {
        let a = fmt_fixed(1.0004, 3);
        assert_eq!(a, fmt_fixed(0.9996, 3));
        assert_ne!(a, fmt_fixed(1.0006, 3));
        // a long one (beyond 2^31 units) equals a short one of the same text
        assert_eq!(
            fmt_fixed(3.0e6, 3).map(|f| f.to_string()),
            Some("3000000.000".into())
        );
        assert_eq!(
            fmt_fixed(-2.5e9, 0).map(|f| f.to_string()),
            Some("-2500000000".into())
        );
    }
}
