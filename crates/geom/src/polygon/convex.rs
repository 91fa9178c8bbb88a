//! Exact erosion of the regions a pipe's support sections are: one convex ring, or a convex
//! ring around one convex hole with the offsets staying apart. There the erosion by `d` has a
//! closed form: every edge's line moves `d` into the region; a corner of the region that turns
//! left (the outer ring's) becomes the meeting point of its two moved lines, and one that turns
//! right (the hole's) becomes the two moved ends joined by a bevel, as
//! [`super::erode`]'s general offset does with `LineJoin::Bevel`. A section of a triangulated
//! pipe has 60–250 points; the general offset took 0.25–0.4 ms per erosion of one, more the
//! nearer the inradius (issue 12: 176 ms of CPU on the 50k-triangle straight pipe's 336
//! sections, 276 ms on the solid rod's 222, about a sixth of either job's CPU), this takes
//! microseconds.
//!
//! The answer is exact up to the rounding of the moved lines' intersections, where the general
//! offset snaps every point to an integer grid and leaves spikes at straight corners (which
//! [`super::drop_spikes`] removes later). Anything else (a ring that is not convex, an erosion
//! deep enough to leave nothing of the ring, offsets that would meet, more rings) is left to
//! the general offset: `None`.

use super::Ring;

/// Corners whose turn has a sine at most this (relative to the two edges' lengths) are straight:
/// the points of a section where a plane crosses both triangles of one flat facet.
const STRAIGHT_SIN: f64 = 1e-9;

/// An eroded edge shorter than this (mm) is as good as vanished: dropped (its corners would be
/// one point).
const MIN_EDGE: f64 = 1e-7;

/// The erosion of the region bounded by `rings` by `d`, when the region is convex (one ring) or
/// a convex ring around one convex hole whose offsets stay apart; `None` otherwise. The rings
/// come out as the general offset writes them: the outer ring counter-clockwise from the point
/// before its lowest-x point, the hole clockwise from its lowest-x point.
pub(super) fn erode(rings: &[Ring], d: f64) -> Option<Vec<Ring>> {
    if !(d > 0.0 && d.is_finite()) {
        return None;
    }
    match rings {
        [outer] => {
            let outer = corners(outer, true)?;
            Some(vec![start_outer(shrunk(&outer, d)?)])
        }
        [a, b] => {
            let (outer, hole) = if super::ring_area(a) > 0.0 {
                (a, b)
            } else {
                (b, a)
            };
            let outer = corners(outer, true)?;
            let hole = corners(hole, false)?;
            if !apart(&outer, &hole, 2.0 * d) {
                return None;
            }
            let o = shrunk(&outer, d)?;
            Some(vec![start_outer(o), start_hole(grown_hole(&hole, d))])
        }
        _ => None,
    }
}

fn sub(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

fn cross(u: [f64; 2], w: [f64; 2]) -> f64 {
    u[0] * w[1] - u[1] * w[0]
}

fn dot(u: [f64; 2], w: [f64; 2]) -> f64 {
    u[0] * w[0] + u[1] * w[1]
}

fn norm(u: [f64; 2]) -> f64 {
    u[0].hypot(u[1])
}

/// The ring's corners (straight corners and repeated points dropped) when it is convex and
/// winds once the way `ccw` says (counter-clockwise: an outer ring; clockwise: a hole); `None`
/// otherwise.
///
/// A corner is straight when the sine of its turn is at most [`STRAIGHT_SIN`] (compared
/// squared: |u × w|² ≤ S²·|u|²·|w|²) and it goes on; the kept corners must all turn the same
/// way by more than that, and the ring must wind once: every turn is then less than half a
/// turn, so the edge direction goes from the upper half-plane (y > 0, or y = 0 and x > 0) to
/// the lower at one corner per winding, either way round (through −x counter-clockwise,
/// through +x clockwise). (Measured by
/// `hypot` and a sum of `atan2` turns, [`tests::corners_by_angles`], this was a third of the
/// support's erosion: issue 12.)
fn corners(ring: &Ring, ccw: bool) -> Option<Vec<[f64; 2]>> {
    let mut pts: Vec<[f64; 2]> = ring.clone();
    if pts.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
        return None;
    }
    let sq = |u: [f64; 2]| dot(u, u);
    let s2 = STRAIGHT_SIN * STRAIGHT_SIN;
    // drop straight corners until none is left (a pass judges each corner by its neighbours
    // before the pass; a run of straight corners goes in one pass)
    loop {
        let n = pts.len();
        if n < 3 {
            return None;
        }
        let straight = |i: usize| {
            let (a, v, b) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let (u, w) = (sub(v, a), sub(b, v));
            let c = cross(u, w);
            u == [0.0, 0.0] || w == [0.0, 0.0] || (c * c <= s2 * sq(u) * sq(w) && dot(u, w) > 0.0)
        };
        let keep: Vec<[f64; 2]> = (0..n).filter(|&i| !straight(i)).map(|i| pts[i]).collect();
        if keep.len() == n {
            break;
        }
        pts = keep;
    }
    // every corner turns the same way, and the ring winds once
    let n = pts.len();
    let sign = if ccw { 1.0 } else { -1.0 };
    let upper = |u: [f64; 2]| u[1] > 0.0 || (u[1] == 0.0 && u[0] > 0.0);
    let mut windings = 0usize;
    for i in 0..n {
        let (a, v, b) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
        let (u, w) = (sub(v, a), sub(b, v));
        let c = sign * cross(u, w);
        if c <= 0.0 || c * c <= s2 * sq(u) * sq(w) {
            return None;
        }
        if upper(u) && !upper(w) {
            windings += 1;
        }
    }
    (windings == 1).then_some(pts)
}

/// Unit direction and left unit normal of the edge from `a` to `b`.
fn frame(a: [f64; 2], b: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let e = sub(b, a);
    let l = norm(e);
    let t = [e[0] / l, e[1] / l];
    (t, [-t[1], t[0]])
}

/// An edge of a counter-clockwise ring: its start, unit direction and left (inward) unit normal.
#[derive(Clone, Copy)]
struct Edge {
    p: [f64; 2],
    t: [f64; 2],
    n: [f64; 2],
}

/// Where the line of `a` moved `d` to its left crosses the line of `b` moved as far, as
/// `s = s0 + d·s1` along `b` from `b.p + d·b.n` (`n_a·(b.p + d b.n + s b.t − a.p) = d`): (s0, s1).
fn crossing(b: &Edge, a: &Edge) -> (f64, f64) {
    let den = dot(a.n, b.t);
    (-dot(a.n, sub(b.p, a.p)) / den, (1.0 - dot(a.n, b.n)) / den)
}

/// The convex counter-clockwise polygon `p` with every edge's line moved `d` inward: the
/// intersection of the moved half-planes, the erosion of a convex region (its mitred offset,
/// the wavefront of its straight skeleton at time `d`). An edge shrinks linearly as the lines
/// move, and vanishes when its neighbours' lines meet; once a neighbour has vanished it shrinks
/// faster (the corner between its new neighbours turns more), so every edge too short at `d`
/// vanishes before `d` whatever the order they are dropped in. They are dropped, round after
/// round, until every edge left is longer than [`MIN_EDGE`] at `d`; each corner is then where
/// the moved lines of its two edges meet. `None` when fewer than three edges would be left or
/// two neighbours no longer turn left (nothing of the region is that deep): the general offset
/// decides those.
fn shrunk(p: &[[f64; 2]], d: f64) -> Option<Vec<[f64; 2]>> {
    let n = p.len();
    let mut edges: Vec<Edge> = (0..n)
        .map(|i| {
            let (t, nrm) = frame(p[i], p[(i + 1) % n]);
            Edge { p: p[i], t, n: nrm }
        })
        .collect();
    loop {
        let m = edges.len();
        if m < 3 {
            return None;
        }
        if (0..m).any(|k| cross(edges[k].t, edges[(k + 1) % m].t) <= 1e-12) {
            return None;
        }
        // per edge: where it starts along its moved line, and its length, each linear in the
        // depth
        let spans: Vec<((f64, f64), (f64, f64))> = (0..m)
            .map(|k| {
                let e = &edges[k];
                let before = crossing(e, &edges[(k + m - 1) % m]);
                let after = crossing(e, &edges[(k + 1) % m]);
                (before, (after.0 - before.0, after.1 - before.1))
            })
            .collect();
        let short = |&(_, (l0, l1)): &((f64, f64), (f64, f64))| l0 + d * l1 <= MIN_EDGE;
        if !spans.iter().any(short) {
            return Some(
                edges
                    .iter()
                    .zip(&spans)
                    .map(|(e, &((s0, s1), _))| {
                        let s = s0 + d * s1;
                        [
                            e.p[0] + d * e.n[0] + s * e.t[0],
                            e.p[1] + d * e.n[1] + s * e.t[1],
                        ]
                    })
                    .collect(),
            );
        }
        // a convex polygon's edges only shrink (rounding, else)
        if spans.iter().any(|sp| short(sp) && sp.1 .1 >= 0.0) {
            return None;
        }
        let mut k = 0;
        edges.retain(|_| {
            k += 1;
            !short(&spans[k - 1])
        });
    }
}

/// Whether every corner of the hole `h` (clockwise) lies deeper than `gap` inside the convex
/// outer ring `o` (counter-clockwise): then the hole grown by `gap / 2` and the outer ring
/// shrunk by as much stay apart (a point of the grown hole lies within `gap / 2` of the hole,
/// so more than `gap / 2` inside the outer ring). The depth inside a convex ring is concave, so
/// the hole's corners are its shallowest points. Per edge of `o`, the hole's corner least far
/// along the edge's inward normal: as the normal turns (counter-clockwise), that corner moves
/// on round the hole the same way, so one pass round each ring finds them all.
fn apart(o: &[[f64; 2]], h: &[[f64; 2]], gap: f64) -> bool {
    let hole: Vec<[f64; 2]> = h.iter().rev().copied().collect();
    let (n, m) = (o.len(), hole.len());
    let margin = gap + MIN_EDGE;
    let mut k = 0;
    for i in 0..n {
        let (_, nrm) = frame(o[i], o[(i + 1) % n]);
        let along = |v: [f64; 2]| dot(sub(v, o[i]), nrm);
        if i == 0 {
            k = (0..m)
                .min_by(|&a, &b| along(hole[a]).total_cmp(&along(hole[b])))
                .unwrap_or(0);
        }
        let mut steps = 0;
        while steps < m && along(hole[(k + 1) % m]) <= along(hole[k]) {
            k = (k + 1) % m;
            steps += 1;
        }
        if along(hole[k]) <= margin {
            return false;
        }
    }
    true
}

/// The clockwise convex hole `h` grown by `d` with bevelled corners: every edge's line moved
/// `d` to its left (out of the hole, into the region), each corner becoming the two moved ends
/// of its edges.
fn grown_hole(h: &[[f64; 2]], d: f64) -> Vec<[f64; 2]> {
    let m = h.len();
    let normals: Vec<[f64; 2]> = (0..m).map(|i| frame(h[i], h[(i + 1) % m]).1).collect();
    let mut out = Vec::with_capacity(2 * m);
    for i in 0..m {
        for nrm in [normals[(i + m - 1) % m], normals[i]] {
            out.push([h[i][0] + d * nrm[0], h[i][1] + d * nrm[1]]);
        }
    }
    out
}

/// The index of the lowest-x point (the lowest y among equal x).
fn lowest_x(r: &[[f64; 2]]) -> usize {
    (0..r.len())
        .min_by(|&a, &b| {
            r[a][0]
                .total_cmp(&r[b][0])
                .then(r[a][1].total_cmp(&r[b][1]))
        })
        .unwrap_or(0)
}

/// The outer ring turned to start one point before its lowest-x point.
fn start_outer(mut r: Vec<[f64; 2]>) -> Ring {
    let n = r.len();
    let k = (lowest_x(&r) + n - 1) % n;
    r.rotate_left(k);
    r
}

/// The hole turned to start at its lowest-x point.
fn start_hole(mut r: Vec<[f64; 2]>) -> Ring {
    let k = lowest_x(&r);
    r.rotate_left(k);
    r
}

#[cfg(test)]
mod tests {
    use super::super::{erode, erode_general, ring_area};
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    fn runner() -> TestRunner {
        TestRunner::new_with_rng(
            Config::with_cases(256),
            TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]),
        )
    }

    /// The lines of a ring's edges: (start, left unit normal).
    fn lines(r: &[[f64; 2]]) -> Vec<([f64; 2], [f64; 2])> {
        (0..r.len())
            .map(|i| (r[i], frame(r[i], r[(i + 1) % r.len()]).1))
            .collect()
    }

    /// How deep `q` lies inside a convex ring: its least distance inside any edge's line.
    fn depth(lines: &[([f64; 2], [f64; 2])], q: [f64; 2]) -> f64 {
        lines
            .iter()
            .map(|&(p, n)| dot(sub(q, p), n))
            .fold(f64::INFINITY, f64::min)
    }

    /// Distance from `q` to the closed polyline `r`.
    fn to_ring(r: &[[f64; 2]], q: [f64; 2]) -> f64 {
        (0..r.len())
            .map(|i| {
                let (a, b) = (r[i], r[(i + 1) % r.len()]);
                let e = sub(b, a);
                let t = (dot(sub(q, a), e) / dot(e, e)).clamp(0.0, 1.0);
                norm(sub(q, [a[0] + t * e[0], a[1] + t * e[1]]))
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Largest distance of either ring's points from the other ring.
    fn apart_by(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        let one = a.iter().map(|&q| to_ring(b, q)).fold(0.0, f64::max);
        b.iter().map(|&q| to_ring(a, q)).fold(one, f64::max)
    }

    /// A convex ring (counter-clockwise) of `n` corners on the circle of radius `r` round `c`,
    /// at angles shifted by up to 0.4 of their spacing (`jitter`, repeated), with a point
    /// inserted into every `straight`-th edge (a straight corner; none for 0).
    fn convex_ring(n: usize, c: [f64; 2], r: f64, jitter: &[f64], straight: usize) -> Ring {
        let corners: Vec<[f64; 2]> = (0..n)
            .map(|i| {
                let t =
                    std::f64::consts::TAU * (i as f64 + 0.4 * jitter[i % jitter.len()]) / n as f64;
                [c[0] + r * t.cos(), c[1] + r * t.sin()]
            })
            .collect();
        let mut out = Vec::new();
        for i in 0..n {
            let (a, b) = (corners[i], corners[(i + 1) % n]);
            out.push(a);
            if straight > 0 && i % straight == 0 {
                out.push([a[0] + 0.37 * (b[0] - a[0]), a[1] + 0.37 * (b[1] - a[1])]);
            }
        }
        out
    }

    #[test]
    fn a_square_eroded_is_the_square_inside_it() {
        // a straight corner on the bottom edge, and the ring starting elsewhere
        let sq: Ring = vec![[4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0], [1.5, 0.0]];
        let e = erode(&[sq], 1.0);
        assert_eq!(e.len(), 1);
        // the general offset's start: the point before the lowest-x (then lowest-y) one
        let want = [[1.0, 3.0], [1.0, 1.0], [3.0, 1.0], [3.0, 3.0]];
        assert_eq!(e[0].len(), 4, "{:?}", e[0]);
        for (p, w) in e[0].iter().zip(want) {
            assert_relative_eq!(p[0], w[0], epsilon = 1e-12);
            assert_relative_eq!(p[1], w[1], epsilon = 1e-12);
        }
    }

    #[test]
    fn an_edge_that_vanishes_is_dropped() {
        // a 10 × 4 rectangle with its upper right corner cut by a 0.1 mm chamfer: the chamfer
        // vanishes at depth 0.1/(2 tan 67.5°) ≈ 0.02, and at depth 1 the rectangle [1, 9] × [1, 3]
        // is left
        let r: Ring = vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 3.95],
            [9.95, 4.0],
            [0.0, 4.0],
        ];
        let e = shrunk(&corners(&r, true).unwrap(), 1.0).unwrap();
        assert_eq!(e.len(), 4, "{e:?}");
        for (p, w) in e
            .iter()
            .zip([[1.0, 1.0], [9.0, 1.0], [9.0, 3.0], [1.0, 3.0]])
        {
            assert_relative_eq!(p[0], w[0], epsilon = 1e-12);
            assert_relative_eq!(p[1], w[1], epsilon = 1e-12);
        }
        // not that deep, the chamfer stays
        let shallow = shrunk(&corners(&r, true).unwrap(), 0.01).unwrap();
        assert_eq!(shallow.len(), 5);
        // deeper than the inradius nothing is left: the general offset says so
        assert!(shrunk(&corners(&r, true).unwrap(), 2.5).is_none());
        assert!(erode(&[r], 2.5).is_empty());
    }

    #[test]
    fn what_is_not_convex_goes_to_the_general_offset() {
        // a notched square, a clockwise ring, three rings, and a hole whose offsets would meet
        let notched = super::super::tests::notched_square();
        let cw: Ring = notched.iter().rev().copied().collect();
        let sq: Ring = vec![[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
        let near_hole: Ring = vec![[0.5, 0.5], [0.5, 3.5], [3.5, 3.5], [3.5, 0.5]];
        for rings in [
            vec![notched.clone()],
            vec![cw],
            vec![sq.clone(), sq.clone(), sq.clone()],
            vec![sq.clone(), near_hole.clone()],
        ] {
            assert!(super::erode(&rings, 0.3).is_none());
            assert_eq!(erode(&rings, 0.3), erode_general(&rings, 0.3));
        }
        // the same hole and a shallower erosion: closed form
        assert!(super::erode(&[sq, near_hole], 0.2).is_some());
    }

    #[test]
    fn a_convex_ring_erodes_exactly_and_as_the_general_offset() {
        let strategy = (
            3usize..200,
            prop::collection::vec(0.0..1.0f64, 1..16),
            -60.0..60.0f64,
            -60.0..60.0f64,
            0.5..15.0f64,
            0.01..1.0f64,
            0usize..4,
        );
        // cases where edges vanished (the test must meet them)
        let vanished = std::cell::Cell::new(0usize);
        runner()
            .run(&strategy, |(n, jitter, cx, cy, r, depth_of_r, straight)| {
                let ring = convex_ring(n, [cx, cy], r, &jitter, straight);
                // up to the inradius of the corners' circle (the ring's is less: deeper
                // erosions leave nothing)
                let d = depth_of_r * r * (std::f64::consts::PI / n as f64).cos();
                let corners = corners(&ring, true).expect("a convex ring");
                prop_assert_eq!(corners.len(), n);
                let fast = super::erode(std::slice::from_ref(&ring), d);
                let general = erode_general(std::slice::from_ref(&corners), d);
                let Some(fast) = fast else {
                    // the closed form gives way only where nothing is left
                    prop_assert!(general.is_empty(), "{general:?}");
                    return Ok(());
                };
                prop_assert_eq!(fast.len(), 1);
                let e = &fast[0];
                if e.len() < corners.len() {
                    vanished.set(vanished.get() + 1);
                }
                // every corner lies exactly d deep, on the lines of two edges
                let ls = lines(&corners);
                for &q in e {
                    prop_assert!((depth(&ls, q) - d).abs() < 1e-9, "{} vs {d}", depth(&ls, q));
                    let on = ls
                        .iter()
                        .filter(|&&(p, nrm)| (dot(sub(q, p), nrm) - d).abs() < 1e-9);
                    prop_assert!(on.count() >= 2);
                }
                prop_assert!(ring_area(e) > 0.0);
                prop_assert!(corners_of_ccw(e));
                // the general offset's region and start, to its rounding
                prop_assert_eq!(general.len(), 1);
                prop_assert!(
                    apart_by(e, &general[0]) < 1e-3,
                    "{}",
                    apart_by(e, &general[0])
                );
                prop_assert_eq!(lowest_x(e), 1);
                Ok(())
            })
            .unwrap();
        assert!(
            vanished.get() > 20,
            "{} cases with vanished edges",
            vanished.get()
        );
    }

    /// [`corners`] as it was written first: the straight test by `hypot`, the winding by a sum
    /// of `atan2` turns. The ring's corners (straight corners and repeated points dropped) when it is convex and
    /// winds once the way `ccw` says (counter-clockwise: an outer ring; clockwise: a hole); `None`
    /// otherwise.
    pub(super) fn corners_by_angles(ring: &Ring, ccw: bool) -> Option<Vec<[f64; 2]>> {
        let mut pts: Vec<[f64; 2]> = ring.clone();
        if pts.iter().any(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return None;
        }
        // drop straight corners until none is left (a pass judges each corner by its neighbours
        // before the pass; a run of straight corners goes in one pass)
        loop {
            let n = pts.len();
            if n < 3 {
                return None;
            }
            let straight = |i: usize| {
                let (a, v, b) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
                let (u, w) = (sub(v, a), sub(b, v));
                let (lu, lw) = (u[0].hypot(u[1]), w[0].hypot(w[1]));
                lu == 0.0
                    || lw == 0.0
                    || (cross(u, w).abs() <= STRAIGHT_SIN * lu * lw && dot(u, w) > 0.0)
            };
            let keep: Vec<[f64; 2]> = (0..n).filter(|&i| !straight(i)).map(|i| pts[i]).collect();
            if keep.len() == n {
                break;
            }
            pts = keep;
        }
        // every corner turns the same way, and the turns add up to one full turn
        let n = pts.len();
        let sign = if ccw { 1.0 } else { -1.0 };
        let mut turning = 0.0;
        for i in 0..n {
            let (a, v, b) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n]);
            let (u, w) = (sub(v, a), sub(b, v));
            let c = sign * cross(u, w);
            if c <= STRAIGHT_SIN * u[0].hypot(u[1]) * w[0].hypot(w[1]) {
                return None;
            }
            turning += c.atan2(dot(u, w));
        }
        ((turning - std::f64::consts::TAU).abs() < 1e-6).then_some(pts)
    }

    /// The squared straight test and the counted winding find the corners the angles found:
    /// convex rings with straight corners, reversed, jittered to non-convex, winding twice
    /// (a star), repeated points, degenerate rings.
    #[test]
    fn corners_are_those_of_the_angles() {
        let strategy = (
            3usize..40,
            prop::collection::vec(0.0..1.0f64, 1..8),
            0usize..4,
            0usize..6,
            -2.0..2.0f64,
        );
        let seen = std::cell::Cell::new([0usize; 2]);
        runner()
            .run(&strategy, |(n, jitter, straight, variant, bump)| {
                let mut r = convex_ring(n, [0.5, -0.25], 10.0, &jitter, straight);
                match variant {
                    1 => r.reverse(),
                    2 => r[0] = [r[0][0] * (1.0 + 0.2 * bump), r[0][1] * (1.0 + 0.2 * bump)],
                    3 => {
                        // every second corner: a star that winds twice when n is odd
                        let m = r.len();
                        r = (0..m).map(|i| r[(2 * i) % m]).collect();
                    }
                    4 => {
                        let p = r[0];
                        r.insert(1, p);
                    }
                    5 => r.truncate(2 + (n % 2)),
                    _ => {}
                }
                for ccw in [true, false] {
                    let got = corners(&r, ccw);
                    let mut c = seen.get();
                    c[got.is_some() as usize] += 1;
                    seen.set(c);
                    prop_assert_eq!(got, corners_by_angles(&r, ccw));
                }
                Ok(())
            })
            .unwrap();
        let seen = seen.get();
        assert!(seen[0] > 50 && seen[1] > 50, "{seen:?}");
    }

    fn corners_of_ccw(r: &[[f64; 2]]) -> bool {
        corners(&r.to_vec(), true).is_some_and(|c| c.len() == r.len())
    }

    #[test]
    fn the_one_pass_depth_test_is_the_test_of_every_pair() {
        let strategy = (
            3usize..60,
            3usize..60,
            prop::collection::vec(0.0..1.0f64, 1..8),
            (-3.0..3.0f64, -3.0..3.0f64),
            0.1..0.9f64,
            0.0..4.0f64,
        );
        runner()
            .run(&strategy, |(n, m, jitter, off, scale, gap)| {
                let o = corners(&convex_ring(n, [0.0, 0.0], 10.0, &jitter, 0), true).unwrap();
                let h: Ring = convex_ring(m, [off.0, off.1], 10.0 * scale, &jitter, 0)
                    .into_iter()
                    .rev()
                    .collect();
                let ls = lines(&o);
                let every = h.iter().all(|&v| depth(&ls, v) > gap + MIN_EDGE);
                prop_assert_eq!(apart(&o, &h, gap), every);
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn a_convex_annulus_erodes_exactly_and_as_the_general_offset() {
        let strategy = (
            3usize..120,
            prop::collection::vec(0.0..1.0f64, 1..16),
            -60.0..60.0f64,
            0.5..15.0f64,
            0.3..0.8f64,
            0.01..0.6f64,
        );
        runner()
            .run(&strategy, |(n, jitter, cx, r, scale, depth_of_wall)| {
                let outer = convex_ring(n, [cx, 2.0 * cx], r, &jitter, 2);
                let hole: Ring = convex_ring(n, [cx, 2.0 * cx], scale * r, &jitter, 3)
                    .into_iter()
                    .rev()
                    .collect();
                // the outer ring's edges lie at least r·cos(1.4π/n) from the centre (corners at
                // most 1.4 spacings apart), the hole within scale·r of it: erode up to a share of
                // half the thinnest the wall can be
                let wall = r * ((1.4 * std::f64::consts::PI / n as f64).cos() - scale);
                let d = depth_of_wall * 0.5 * wall.max(0.0);
                if d <= 0.0 {
                    return Ok(());
                }
                let o = corners(&outer, true).expect("convex outer ring");
                let h = corners(&hole, false).expect("convex hole");
                let Some(fast) = super::erode(&[hole.clone(), outer.clone()], d) else {
                    // the offsets would come within MIN_EDGE of each other
                    prop_assert!(!apart(&o, &h, 2.0 * d));
                    return Ok(());
                };
                prop_assert_eq!(fast.len(), 2);
                let (eo, eh) = (&fast[0], &fast[1]);
                prop_assert!(ring_area(eo) > 0.0 && ring_area(eh) < 0.0);
                let ls = lines(&o);
                for &q in eo {
                    prop_assert!((depth(&ls, q) - d).abs() < 1e-9);
                }
                // every point of the grown hole lies d from the hole, none nearer
                for &q in eh {
                    prop_assert!(
                        (to_ring(&h, q) - d).abs() < 1e-9,
                        "{} vs {d}",
                        to_ring(&h, q)
                    );
                }
                prop_assert_eq!(eh.len(), 2 * h.len());
                let general = erode_general(&[o.clone(), h.clone()], d);
                prop_assert_eq!(general.len(), 2);
                prop_assert!(apart_by(eo, &general[0]) < 1e-3);
                prop_assert!(apart_by(eh, &general[1]) < 1e-3);
                prop_assert_eq!(lowest_x(eh), 0);
                Ok(())
            })
            .unwrap();
    }
}
