//! Numbers as text, for the G-code and for messages alike: fixed decimals, never "-0.000" (a
//! line or a message should not depend on the sign of a rounding error). At the bottom of the
//! crate, so every stage can word its messages without reaching into the G-code writer.

/// Formats `v` with `decimals` decimals; `None` for NaN or infinity; never "-0.000".
pub fn fmt_num(v: f64, decimals: usize) -> Option<String> {
    if !v.is_finite() {
        return None;
    }
    if let Some(s) = fmt_fixed_fast(v, decimals) {
        return Some(s);
    }
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        Some(s[1..].to_string())
    } else {
        Some(s)
    }
}

/// The common case of [`fmt_num`] without the formatting machinery (most of the G-code
/// writer's time): the same text as `format!("{v:.decimals$}")` with the `-0` rule, or `None`
/// when it cannot be sure and the exact formatter must decide. For |v|·10^d < 2³¹ the product
/// is within 2⁻²² of the exact one, so away from a tie (fraction within 10⁻⁵ of ½) its nearest
/// integer is the correctly rounded one.
fn fmt_fixed_fast(v: f64, decimals: usize) -> Option<String> {
    const POW10: [u64; 7] = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000];
    let unit = *POW10.get(decimals)?;
    let p = v.abs() * unit as f64;
    if p >= 2_147_483_648.0 {
        // (v is finite, so p is never NaN)
        return None;
    }
    if (p - p.floor() - 0.5).abs() < 1e-5 {
        return None;
    }
    let n = p.round() as u64;
    let mut digits = [0u8; 24];
    let mut len = 0;
    let mut m = n;
    loop {
        digits[len] = b'0' + (m % 10) as u8;
        len += 1;
        m /= 10;
        if m == 0 && len > decimals {
            break;
        }
    }
    let mut s = String::with_capacity(len + 2);
    if v < 0.0 && n != 0 {
        s.push('-');
    }
    for (i, &d) in digits[..len].iter().enumerate().rev() {
        s.push(char::from(d));
        if i == decimals && decimals > 0 {
            s.push('.');
        }
    }
    Some(s)
}

/// [`fmt_num`] for a message: a non-finite value as Rust writes it (`NaN`, `inf`, `-inf`).
pub fn num(v: f64, decimals: usize) -> String {
    fmt_num(v, decimals).unwrap_or_else(|| format!("{v}"))
}
