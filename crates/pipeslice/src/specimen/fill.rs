//! The fill of a layer: the bead direction (radial across the long axis, axial along it), the
//! fill lines spaced s₀ = bead_area / h rounded to whole lines over the region, and their greedy
//! nearest-end order.

use pipeslice_geom::polygon::Ring;

/// Bead direction of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Beads {
    /// Across the long axis (fill lines along Y).
    Radial,
    /// Along the long axis (fill lines along X).
    Axial,
}

impl Beads {
    /// The word in the comments.
    pub fn word(self) -> &'static str {
        match self {
            Beads::Radial => "radial",
            Beads::Axial => "axial",
        }
    }
}

/// Parallel fill lines over the region bounded by `rings`: along Y (`Beads::Radial`) at X
/// positions, or along X (`Beads::Axial`) at Y positions, n = round(W / `s0`) lines spaced
/// s = W / n over the region's extent W across them, each at the middle of its band. Returns
/// the segments (each line cut by the region's boundary) and s.
pub(super) fn fill_lines(rings: &[Ring], beads: Beads, s0: f64) -> (Vec<[[f64; 2]; 2]>, f64) {
    // across: the coordinate the lines are spaced in; along: the one they run in
    let (across, along) = match beads {
        Beads::Radial => (0usize, 1usize),
        Beads::Axial => (1, 0),
    };
    let (lo, hi) = rings
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[across]), hi.max(p[across]))
        });
    if !(hi - lo).is_finite() || hi <= lo {
        return (Vec::new(), s0);
    }
    let n = (((hi - lo) / s0).round() as usize).max(1);
    let s = (hi - lo) / n as f64;
    let mut segs = Vec::new();
    for k in 0..n {
        let c = lo + s * (k as f64 + 0.5);
        let mut xs: Vec<f64> = Vec::new();
        for r in rings {
            for i in 0..r.len() {
                let (a, b) = (r[i], r[(i + 1) % r.len()]);
                if (a[across] <= c) != (b[across] <= c) {
                    let t = (c - a[across]) / (b[across] - a[across]);
                    xs.push(a[along] + t * (b[along] - a[along]));
                }
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            if pair[1] - pair[0] > 1e-3 {
                let mut p = [[0.0; 2]; 2];
                p[0][across] = c;
                p[0][along] = pair[0];
                p[1][across] = c;
                p[1][along] = pair[1];
                segs.push(p);
            }
        }
    }
    (segs, s)
}

/// Orders fill segments greedily: from `start`, always the segment with the nearest end next,
/// entered at that end (ties by index). Deterministic.
pub(super) fn order_segments(segs: &[[[f64; 2]; 2]], start: [f64; 2]) -> Vec<[[f64; 2]; 2]> {
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let mut done = vec![false; segs.len()];
    let mut out = Vec::with_capacity(segs.len());
    let mut at = start;
    for _ in 0..segs.len() {
        let mut best: Option<(f64, usize, bool)> = None;
        for (i, s) in segs.iter().enumerate() {
            if done[i] {
                continue;
            }
            for (rev, end) in [(false, s[0]), (true, s[1])] {
                let di = d(at, end);
                if best.is_none_or(|b| di < b.0) {
                    best = Some((di, i, rev));
                }
            }
        }
        let Some((_, i, rev)) = best else { break };
        done[i] = true;
        let s = if rev {
            [segs[i][1], segs[i][0]]
        } else {
            segs[i]
        };
        at = s[1];
        out.push(s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::program::bead_area;
    use crate::specimen::SpecimenKind;
    use approx::assert_relative_eq;
    use pipeslice_geom::polygon::{erode, ring_area};

    #[test]
    fn fill_lines_cover_the_region_in_bands() {
        for kind in [SpecimenKind::Tensile, SpecimenKind::Bending] {
            let o = kind.outline();
            let region = erode(std::slice::from_ref(&o), 0.357);
            let area: f64 = region.iter().map(ring_area).sum();
            for beads in [Beads::Radial, Beads::Axial] {
                let (segs, s) = fill_lines(&region, beads, 0.357);
                assert!((s - 0.357).abs() < 0.357 / segs.len().min(20) as f64);
                let covered: f64 = segs
                    .iter()
                    .map(|g| (g[1][0] - g[0][0]).hypot(g[1][1] - g[0][1]) * s)
                    .sum();
                assert_relative_eq!(covered, area, max_relative = 0.01);
                for g in &segs {
                    let d = [g[1][0] - g[0][0], g[1][1] - g[0][1]];
                    match beads {
                        Beads::Radial => assert_eq!(d[0], 0.0),
                        Beads::Axial => assert_eq!(d[1], 0.0),
                    }
                }
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 48,
            rng_seed: proptest::test_runner::RngSeed::Fixed(14),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Any bead (w, h) and any bar: the fill lines' bands cover the fill region within 1 %,
        /// each line along its direction, spaced within 1/(2n) of s₀ = bead_area / h.
        #[test]
        fn fill_bands_cover_any_bar(
            w in 0.25..0.8f64, hf in 0.2..0.9f64, lx in 20.0..120.0f64, ly in 5.0..30.0f64,
            axial in proptest::bool::ANY,
        ) {
            let h = w * hf;
            let s0 = bead_area(w, h) / h;
            let bar: Ring = vec![[0.0, 0.0], [lx, 0.0], [lx, ly], [0.0, ly]];
            let region = erode(std::slice::from_ref(&bar), s0);
            let area: f64 = region.iter().map(ring_area).sum();
            let beads = if axial { Beads::Axial } else { Beads::Radial };
            let (segs, s) = fill_lines(&region, beads, s0);
            let width = if axial { ly } else { lx } - 2.0 * s0;
            let n = (width / s0).round();
            proptest::prop_assert!((s - s0).abs() <= 0.5 * s0 / n + 1e-9, "s {s} s0 {s0}");
            let covered: f64 = segs
                .iter()
                .map(|g| (g[1][0] - g[0][0]).hypot(g[1][1] - g[0][1]) * s)
                .sum();
            proptest::prop_assert!((covered / area - 1.0).abs() < 0.01, "{covered} of {area}");
        }
    }

    #[test]
    fn greedy_order_visits_every_segment_once() {
        let segs = vec![
            [[0.0, 0.0], [0.0, 1.0]],
            [[2.0, 0.0], [2.0, 1.0]],
            [[1.0, 0.0], [1.0, 1.0]],
        ];
        let o = order_segments(&segs, [0.0, 0.0]);
        assert_eq!(
            o,
            vec![
                [[0.0, 0.0], [0.0, 1.0]],
                [[1.0, 1.0], [1.0, 0.0]],
                [[2.0, 0.0], [2.0, 1.0]],
            ]
        );
    }
}
