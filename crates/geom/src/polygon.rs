//! Plane polygons as rings of `[x, y]` points (outer boundaries counter-clockwise, holes
//! clockwise): signed area, containment, erosion (exact for a convex ring or a convex ring
//! around a convex hole, else i_overlay's outline offset), simplification, and an upper bound
//! on the inradius.

mod convex;

/// A closed polygon, `[x, y]` points (outer CCW, holes CW).
pub type Ring = Vec<[f64; 2]>;

/// Signed area (positive CCW).
pub fn ring_area(r: &Ring) -> f64 {
    let n = r.len();
    let mut a = 0.0;
    for i in 0..n {
        let p = r[i];
        let q = r[(i + 1) % n];
        a += p[0] * q[1] - q[0] * p[1];
    }
    0.5 * a
}

/// Erodes the region bounded by `rings` (outer CCW, holes CW) by `d`, corners that turn into
/// the region bevelled: in closed form when the region is one convex ring, or a convex ring
/// around one convex hole whose offsets stay apart (every section of a straight pipe's
/// support), else by i_overlay's outline offset ([`erode_general`]). The closed form writes the
/// rings as the general offset does (outer ring first, each from the same point), without its
/// snapping to an integer grid and the spikes it leaves at straight corners.
pub fn erode(rings: &[Ring], d: f64) -> Vec<Ring> {
    convex::erode(rings, d).unwrap_or_else(|| erode_general(rings, d))
}

/// [`erode`] by i_overlay's outline offset (`LineJoin::Bevel`), whatever the rings.
pub fn erode_general(rings: &[Ring], d: f64) -> Vec<Ring> {
    use i_overlay::mesh::float::outline::offset::OutlineOffset;
    use i_overlay::mesh::float::style::{LineJoin, OutlineStyle};
    let style = OutlineStyle::new(-d).line_join(LineJoin::Bevel);
    let shapes = rings.to_vec().outline(&style);
    shapes
        .into_iter()
        .flatten()
        .filter(|r| r.len() >= 3)
        .collect()
}

/// Douglas–Peucker on a closed ring (every point within `tol` of the result's chords, the
/// result's vertices the ring's), then drops each kept vertex lying within `0.2 · min_seg` of
/// the one kept before it where the chord that replaces its two keeps every ring point it
/// spans within `tol` too (`min_seg` 0 drops none). Every point of the ring lies within `tol`
/// of the result.
pub fn simplify_ring(r: &Ring, tol: f64, min_seg: f64) -> Ring {
    let n = r.len();
    if n < 8 {
        return r.clone();
    }
    // split at the farthest pair: vertex 0 and the vertex farthest from it
    let from0: Vec<f64> = r
        .iter()
        .map(|p| (p[0] - r[0][0]).hypot(p[1] - r[0][1]))
        .collect();
    let far = (1..n)
        .max_by(|&a, &b| from0[a].total_cmp(&from0[b]))
        .unwrap_or(n / 2);
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[far] = true;
    fn dp(r: &Ring, idx: &[usize], tol: f64, keep: &mut [bool]) {
        if idx.len() < 3 {
            return;
        }
        let a = r[idx[0]];
        let b = r[idx[idx.len() - 1]];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let l = dx.hypot(dy);
        let mut best = (0.0, 0);
        for (k, &i) in idx.iter().enumerate().take(idx.len() - 1).skip(1) {
            let p = r[i];
            // the distance to the chord (a segment, not its line: a point beyond an end is
            // as far as that end)
            let along = (p[0] - a[0]) * dx + (p[1] - a[1]) * dy;
            let d = if l > 0.0 && along >= 0.0 && along <= l2 {
                ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / l
            } else {
                seg_distance(p, a, b)
            };
            if d > best.0 {
                best = (d, k);
            }
        }
        if best.0 > tol {
            keep[idx[best.1]] = true;
            dp(r, &idx[..=best.1], tol, keep);
            dp(r, &idx[best.1..], tol, keep);
        }
    }
    let first: Vec<usize> = (0..=far).collect();
    let second: Vec<usize> = (far..n).chain(std::iter::once(0)).collect();
    dp(r, &first, tol, &mut keep);
    let mut keep2 = keep.clone();
    {
        // indices of `second` wrap: 0 appears at the end
        dp(r, &second, tol, &mut keep2);
    }
    let kept: Vec<usize> = (0..n).filter(|&i| keep[i] || keep2[i]).collect();
    // Merge very short segments where the geometry allows: a kept vertex within
    // 0.2 · min_seg of the last one written is left out when every ring point from that one up
    // to the next kept vertex lies within `tol` of the chord between them.
    let short = min_seg * 0.2;
    let mut out_idx: Vec<usize> = Vec::with_capacity(kept.len());
    for (k, &i) in kept.iter().enumerate() {
        if let Some(&last) = out_idx.last() {
            let (p, q) = (r[i], r[last]);
            if (p[0] - q[0]).hypot(p[1] - q[1]) < short {
                // (vertex 0 is always kept: the one after the last kept)
                let next = kept.get(k + 1).copied().unwrap_or(0);
                let (a, b) = (r[last], r[next]);
                let between = (last + 1..).map(|j| j % n).take_while(|&j| j != next);
                if between.into_iter().all(|j| seg_distance(r[j], a, b) <= tol) {
                    continue;
                }
            }
        }
        out_idx.push(i);
    }
    let out: Ring = out_idx.into_iter().map(|i| r[i]).collect();
    if out.len() >= 3 {
        out
    } else {
        r.clone()
    }
}

/// Distance from `p` to the segment `a`–`b`.
fn seg_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    crate::hypot(p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy))
}

/// Drops the vertices where a ring (material on its left: outer CCW, holes CW) turns left,
/// round a convex corner of the material, by more than 120°: the slivers the polygon offsetting
/// (i_overlay's outline) now and then leaves at a join of an erosion, a spike out to the
/// original boundary's vertex and back (the offset distance long each way, the vertex on the
/// boundary: a support tip on the support's surface instead of half a bead inside it). A
/// dropped convex vertex is replaced by the chord between its neighbours, which lies inside
/// the region, so no point of the ring comes nearer the boundary; a true corner that sharp
/// loses only its tip. Rings of fewer than 4 points are kept as they are.
pub fn drop_spikes(ring: &Ring) -> Ring {
    let mut r = ring.clone();
    let spike = |r: &Ring, i: usize| {
        let n = r.len();
        let (a, v, b) = (r[(i + n - 1) % n], r[i], r[(i + 1) % n]);
        let (u, w) = ([v[0] - a[0], v[1] - a[1]], [b[0] - v[0], b[1] - v[1]]);
        let (lu, lw) = (crate::hypot(u[0], u[1]), crate::hypot(w[0], w[1]));
        if lu <= 0.0 || lw <= 0.0 {
            return false;
        }
        let cross = u[0] * w[1] - u[1] * w[0];
        let dot = u[0] * w[0] + u[1] * w[1];
        cross > 0.0 && dot < -0.5 * lu * lw
    };
    let mut i = 0;
    let mut steps = 0;
    while r.len() >= 4 && steps < 4 * ring.len() + 8 {
        steps += 1;
        if i >= r.len() {
            // one more pass: a removal near the end may have made the start a spike
            if (0..r.len()).all(|k| !spike(&r, k)) {
                break;
            }
            i = 0;
        }
        if spike(&r, i) {
            r.remove(i);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    r
}

/// An upper bound on the radius of any disk inside the region bounded by `rings`: the disk lies
/// inside one ring, so its area is at most that ring's and its width in every direction at most
/// the ring's width (checked in [`WIDTH_DIRECTIONS`] directions, [`least_half_width`]).
pub fn inradius_bound(rings: &[Ring]) -> f64 {
    rings
        .iter()
        .map(|r| {
            let by_area = (ring_area(r).abs() / std::f64::consts::PI).sqrt();
            by_area.min(least_half_width(r))
        })
        .fold(0.0, f64::max)
}

/// The directions in which [`inradius_bound`] measures a ring's width: k·π/90, k = 0..90.
pub const WIDTH_DIRECTIONS: usize = 90;

/// Directions measured side by side in one pass over a ring's points (one SSE2 register).
const LANES: usize = 2;

/// The (cos, sin) of the [`WIDTH_DIRECTIONS`] directions in groups of [`LANES`]; a last group
/// short of directions would be filled with copies of the last (a width measured twice changes
/// no minimum).
fn width_directions() -> &'static [[[f64; LANES]; 2]] {
    static DIRS: std::sync::OnceLock<Vec<[[f64; LANES]; 2]>> = std::sync::OnceLock::new();
    DIRS.get_or_init(|| {
        (0..WIDTH_DIRECTIONS.div_ceil(LANES))
            .map(|g| {
                let sin_cos = |j: usize| {
                    let k = (g * LANES + j).min(WIDTH_DIRECTIONS - 1);
                    (k as f64 * std::f64::consts::PI / 90.0).sin_cos()
                };
                [
                    std::array::from_fn(|j| sin_cos(j).1),
                    std::array::from_fn(|j| sin_cos(j).0),
                ]
            })
            .collect()
    })
}

/// Half the least of `r`'s widths in the [`WIDTH_DIRECTIONS`] directions (−∞ for a ring of
/// no points), a direction's width the extent of the points' projections `x·cos + y·sin`.
///
/// [`LANES`] directions share a pass over the points, and the extremes are kept by
/// [`crate::fmin`]/[`crate::fmax`], which compile to one `minpd`/`maxpd` for both lanes
/// (`f64::min`/`max` take three instructions a value, for their NaN rule). The minimum or
/// maximum of numbers that are not NaN does not depend on the order it is taken in, so the
/// value is that of one direction at a time with `f64::min`/`max` (a ring's points are finite).
fn least_half_width(r: &Ring) -> f64 {
    let mut least = f64::INFINITY;
    for [cs, sn] in width_directions() {
        let mut lo = [f64::INFINITY; LANES];
        let mut hi = [f64::NEG_INFINITY; LANES];
        for p in r {
            for j in 0..LANES {
                let x = p[0] * cs[j] + p[1] * sn[j];
                lo[j] = crate::fmin(x, lo[j]);
                hi[j] = crate::fmax(x, hi[j]);
            }
        }
        for j in 0..LANES {
            least = least.min(0.5 * (hi[j] - lo[j]));
        }
    }
    least
}

/// Whether `q` lies inside the ring `poly` (even-odd rule, a horizontal ray toward +x; points
/// exactly on an edge may fall either way). Any point type that converts to `[x, y]`.
pub fn contains<P: Copy + Into<[f64; 2]>>(poly: &[P], q: [f64; 2]) -> bool {
    let n = poly.len();
    if n == 0 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b): ([f64; 2], [f64; 2]) = (poly[i].into(), poly[j].into());
        if (a[1] > q[1]) != (b[1] > q[1])
            && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Point2;

    /// A CCW square of side 4 with a notch cut into its top edge.
    pub(super) fn notched_square() -> Ring {
        vec![
            [0.0, 0.0],
            [4.0, 0.0],
            [4.0, 4.0],
            [3.0, 4.0],
            [2.0, 1.0],
            [1.0, 4.0],
            [0.0, 4.0],
        ]
    }

    #[test]
    fn containment_of_a_square_with_a_notch() {
        let r = notched_square();
        assert!(contains(&r, [0.5, 3.5]));
        assert!(contains(&r, [2.0, 0.5]));
        assert!(!contains(&r, [2.0, 3.0]), "inside the notch");
        assert!(!contains(&r, [5.0, 1.0]));
        assert!(!contains(&r, [-0.1, 2.0]));
        // the same answers for nalgebra points
        let pts: Vec<Point2<f64>> = r.iter().map(|p| Point2::new(p[0], p[1])).collect();
        for q in [[0.5, 3.5], [2.0, 0.5], [2.0, 3.0], [5.0, 1.0]] {
            assert_eq!(contains(&pts, q), contains(&r, q));
        }
        assert!(!contains::<[f64; 2]>(&[], [0.0, 0.0]));
        // the square less the notch, a triangle of base 2 and height 3
        assert_relative_eq!(ring_area(&r), 16.0 - 3.0);
    }

    /// The lane-wise width is the width measured one direction at a time with `f64::min`/`max`
    /// (the rule it replaced), bit for bit: random rings of 0 to 40 points, some on a line,
    /// some repeating a point, coordinates of either sign up to 1e3.
    #[test]
    fn least_half_width_is_the_one_direction_at_a_time_value() {
        use proptest::prelude::*;
        use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
        let reference = |r: &Ring| {
            (0..90)
                .map(|k| {
                    let (sn, cs) = (k as f64 * std::f64::consts::PI / 90.0).sin_cos();
                    let (lo, hi) =
                        r.iter()
                            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                                let x = p[0] * cs + p[1] * sn;
                                (lo.min(x), hi.max(x))
                            });
                    0.5 * (hi - lo)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut runner = TestRunner::new_with_rng(
            Config::with_cases(256),
            TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]),
        );
        let ring = (
            proptest::collection::vec(proptest::array::uniform2(-1e3..1e3f64), 0..40),
            0..3usize,
        )
            .prop_map(|(mut r, shape)| {
                match shape {
                    // on the line y = 2x + 1
                    1 => r.iter_mut().for_each(|p| p[1] = 2.0 * p[0] + 1.0),
                    // every point twice
                    2 => r = r.iter().flat_map(|&p| [p, p]).collect(),
                    _ => {}
                }
                r
            });
        runner
            .run(&ring, |r| {
                prop_assert_eq!(least_half_width(&r).to_bits(), reference(&r).to_bits());
                Ok(())
            })
            .unwrap();
        assert_eq!(least_half_width(&Vec::new()), reference(&Vec::new()));
        assert_eq!(inradius_bound(&[notched_square()]), {
            let r = notched_square();
            (ring_area(&r).abs() / std::f64::consts::PI)
                .sqrt()
                .min(reference(&r))
        });
    }

    #[test]
    fn ring_simplification_keeps_shape() {
        let ring: Ring = (0..400)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 400.0;
                [7.0 * a.cos(), 7.0 * a.sin()]
            })
            .collect();
        let s = simplify_ring(&ring, 0.005, 0.5);
        assert!(s.len() < 200 && s.len() > 20, "{}", s.len());
        for p in &s {
            assert_relative_eq!(p[0].hypot(p[1]), 7.0, epsilon = 1e-9);
        }
        // every chord within tolerance of the circle
        for i in 0..s.len() {
            let a = s[i];
            let b = s[(i + 1) % s.len()];
            let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            assert!(7.0 - mid[0].hypot(mid[1]) < 0.0051);
        }
    }

    /// Distance from `p` to the closed polyline `ring`.
    fn to_ring(p: [f64; 2], ring: &Ring) -> f64 {
        (0..ring.len())
            .map(|i| {
                let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                let at = |v: [f64; 2]| nalgebra::Point3::new(v[0], v[1], 0.0);
                let q = crate::query::closest_on_segment(&at(p), &at(a), &at(b));
                crate::hypot(q.x - p[0], q.y - p[1])
            })
            .fold(f64::INFINITY, f64::min)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(21), cases: 200, failure_persistence: None, ..proptest::prelude::ProptestConfig::default() })]

        /// Every point of a ring lies within `tol` of its simplification, whatever the ring:
        /// star-shaped rings of random radii, with runs of vertices a few hundredths of a
        /// millimetre apart (a corner's small bevel, a section's cut beside a mesh vertex), the
        /// vertices the merge of short segments drops.
        #[test]
        fn every_point_stays_within_the_tolerance(
            radii in proptest::collection::vec(2.0f64..6.0, 8..60),
            close in proptest::collection::vec((0usize..60, -0.08f64..0.08, -0.08f64..0.08), 0..12),
            tol in 0.002f64..0.05,
            min_seg in 0.0f64..1.0,
        ) {
            let n = radii.len();
            let mut ring: Ring = Vec::new();
            for (i, r) in radii.iter().enumerate() {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let p = [r * t.cos(), r * t.sin()];
                ring.push(p);
                for &(at, dx, dy) in &close {
                    if at == i {
                        ring.push([p[0] + dx, p[1] + dy]);
                    }
                }
            }
            let s = simplify_ring(&ring, tol, min_seg);
            for p in &ring {
                let d = to_ring(*p, &s);
                proptest::prop_assert!(d <= tol * (1.0 + 1e-9) + 1e-12, "{p:?} {d} from the simplified ring (tol {tol})");
            }
        }
    }

    #[test]
    fn spikes_out_of_the_material_are_dropped() {
        // a square (CCW) with a spike out of its right side and one into it
        let r: Ring = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 0.9],
            [2.5, 1.0],
            [2.0, 1.1],
            [2.0, 2.0],
            [1.0, 2.0],
            [1.0, 1.5],
            [0.9, 2.0],
            [0.0, 2.0],
        ];
        let out = drop_spikes(&r);
        assert!(!out.contains(&[2.5, 1.0]), "{out:?}");
        // the spike into the material (a right turn) and the square's corners stay
        for p in [[1.0, 1.5], [0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]] {
            assert!(out.contains(&p), "{p:?} dropped: {out:?}");
        }
        assert_eq!(out.len(), r.len() - 1);
        // a ring without spikes is unchanged
        let sq: Ring = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(drop_spikes(&sq), sq);
    }

    #[test]
    fn erosion_of_an_annulus_gives_two_rings() {
        let n = 256;
        let outer: Ring = (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                [7.0 * a.cos(), 7.0 * a.sin()]
            })
            .collect();
        let hole: Ring = outer
            .iter()
            .rev()
            .map(|p| [p[0] * 6.0 / 7.0, p[1] * 6.0 / 7.0])
            .collect();
        let e = erode(&[outer, hole], 0.25);
        assert_eq!(e.len(), 2);
        let mut radii: Vec<f64> = e
            .iter()
            .map(|r| r.iter().map(|p| p[0].hypot(p[1])).sum::<f64>() / r.len() as f64)
            .collect();
        radii.sort_by(f64::total_cmp);
        assert!((radii[0] - 6.25).abs() < 0.01, "{radii:?}");
        assert!((radii[1] - 6.75).abs() < 0.01, "{radii:?}");
    }
}
