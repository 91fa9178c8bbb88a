//! The numerics of the curve stage: adaptive Gauss–Kronrod (G7, K15) integration, used for the
//! arc lengths of S(u) (eq. 2–3) and of the contour L(t) and its offsets (eq. 5–6), and a
//! safeguarded Newton inversion of monotone functions (the arc-length parameters u_m and t_j of
//! the equal-length slices, eq. 3 and 6). Own code, kept for its exactness and determinism.

/// Kronrod nodes (positive half, descending) of the 15-point rule.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
/// Kronrod weights.
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_18,
    0.140_653_259_715_525_92,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_83,
];
/// Gauss 7-point weights at XGK[1], XGK[3], XGK[5], XGK[7].
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// G7K15 on one interval: (Kronrod value, error estimate, ∫|f| estimate). The error estimate
/// is QUADPACK's: |K15 − G7| scaled by (200·|K15 − G7| / ∫|f − mean|)^1.5, which tracks the
/// true error of the Kronrod value for smooth integrands far better than |K15 − G7| itself.
fn gk15(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64, f64) {
    let c = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let fc = f(c);
    let mut fv = [(0.0, 0.0); 7];
    let mut k = WGK[7] * fc;
    let mut g = WG[3] * fc;
    let mut abs = WGK[7] * fc.abs();
    for (j, v) in fv.iter_mut().enumerate() {
        let x = h * XGK[j];
        let (f1, f2) = (f(c - x), f(c + x));
        *v = (f1, f2);
        k += WGK[j] * (f1 + f2);
        abs += WGK[j] * (f1.abs() + f2.abs());
        if j % 2 == 1 {
            g += WG[j / 2] * (f1 + f2);
        }
    }
    let mean = 0.5 * k;
    let mut asc = WGK[7] * (fc - mean).abs();
    for (j, (f1, f2)) in fv.iter().enumerate() {
        asc += WGK[j] * ((f1 - mean).abs() + (f2 - mean).abs());
    }
    let asc = asc * h.abs();
    let mut err = ((k - g) * h).abs();
    if asc != 0.0 && err != 0.0 {
        err = asc * (200.0 * err / asc).powf(1.5).min(1.0);
    }
    (k * h, err, abs * h.abs())
}

/// ∫_a^b f by adaptive Gauss–Kronrod (G7K15) bisection: an interval is accepted when its error
/// estimate (QUADPACK's) is below `rel_tol` (at least 1e-15) times the estimated ∫|f| over
/// [a, b], prorated by its width. Deterministic (fixed subdivision order); depth limited to 50
/// bisections.
pub fn integrate(f: impl Fn(f64) -> f64, a: f64, b: f64, rel_tol: f64) -> f64 {
    if a == b || !a.is_finite() || !b.is_finite() {
        return 0.0;
    }
    let (whole, err, absint) = gk15(&f, a, b);
    let tol = rel_tol.max(1e-15) * absint.max(f64::MIN_POSITIVE);
    if err <= tol {
        return whole;
    }
    let width = (b - a).abs();
    let mut sum = 0.0;
    let mut stack = vec![(a, b, 0u32)];
    while let Some((lo, hi, depth)) = stack.pop() {
        let (v, e, _) = gk15(&f, lo, hi);
        if e <= tol * (hi - lo).abs() / width || depth >= 50 {
            sum += v;
        } else {
            let mid = 0.5 * (lo + hi);
            stack.push((mid, hi, depth + 1));
            stack.push((lo, mid, depth + 1));
        }
    }
    sum
}

/// Solves F(x) = target for x in [lo, hi], F monotone (increasing or decreasing) with
/// derivative dF: Newton steps, replaced by bisection whenever a step leaves the current bracket.
/// Stops when |F(x) − target| ≤ `abs_tol` or the bracket collapses to adjacent floats; always
/// converges for monotone F. A target outside [F(lo), F(hi)] gives the nearer end.
pub fn solve_monotone(
    f: impl Fn(f64) -> f64,
    df: impl Fn(f64) -> f64,
    target: f64,
    lo: f64,
    hi: f64,
    abs_tol: f64,
) -> f64 {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    let glo = f(lo) - target;
    let ghi = f(hi) - target;
    if glo.abs() <= abs_tol {
        return lo;
    }
    if ghi.abs() <= abs_tol {
        return hi;
    }
    let increasing = ghi >= glo;
    if (glo > 0.0) == (ghi > 0.0) {
        return if glo.abs() <= ghi.abs() { lo } else { hi };
    }
    // Linear interpolation as the first guess.
    let mut x = lo + (hi - lo) * (-glo / (ghi - glo));
    if !(x > lo && x < hi) {
        x = 0.5 * (lo + hi);
    }
    for _ in 0..200 {
        let g = f(x) - target;
        if g.abs() <= abs_tol || !g.is_finite() {
            return x;
        }
        if (g < 0.0) == increasing {
            lo = x;
        } else {
            hi = x;
        }
        let d = df(x);
        let mut next = x - g / d;
        if !(next > lo && next < hi && next.is_finite()) {
            next = 0.5 * (lo + hi);
        }
        if next == x || hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()) {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn integrate_and_solve() {
        assert_relative_eq!(
            integrate(f64::sin, 0.0, std::f64::consts::PI, 1e-12),
            2.0,
            epsilon = 1e-13
        );
        assert_relative_eq!(
            integrate(|x| x.sqrt(), 0.0, 1.0, 1e-12),
            2.0 / 3.0,
            epsilon = 1e-11
        );
        assert_relative_eq!(
            integrate(|x| 1.0 / (1e-4 + x * x), -1.0, 1.0, 1e-12),
            2.0 * 100.0 * (100.0f64).atan(),
            max_relative = 1e-11
        );
        let x = solve_monotone(|x| x * x * x, |x| 3.0 * x * x, 8.0, 0.0, 10.0, 1e-14);
        assert_relative_eq!(x, 2.0, epsilon = 1e-14);
        // Decreasing, with a flat derivative at the start (Newton would fail alone).
        let x = solve_monotone(|x| -x.powi(5), |x| -5.0 * x.powi(4), -0.5, 0.0, 3.0, 1e-15);
        assert_relative_eq!(x, 0.5f64.powf(0.2), epsilon = 1e-12);
        // Step function-like: atan with a huge slope.
        let x = solve_monotone(
            |x| (1e6 * (x - 0.3)).atan(),
            |x| 1e6 / (1.0 + 1e12 * (x - 0.3).powi(2)),
            1.0,
            0.0,
            1.0,
            1e-12,
        );
        assert_relative_eq!(x, 0.3 + 1.0f64.tan() / 1e6, epsilon = 1e-12);
    }
}
