//! Step 2 of the module docs: the weld (grid hashing, first vertex in file order wins).
//!
//! The rule: points are taken in file order; a point bit-identical to an earlier one gets that
//! one's representative; otherwise its representative is the earliest earlier representative
//! within `tol` whose grid cell (`⌊p / tol⌋` per axis) is at most one cell away from the
//! point's own, and when there is none the point becomes a representative itself.
//!
//! [`weld`] computes exactly that rule, but in three phases that mostly run in parallel and
//! avoid the 27 hash look-ups per point of a direct walk over the `tol` grid (issue 12: at 1M
//! triangles the direct walk was about 0.9 s on two cores, the largest cost of reading):
//!
//! 1. the first occurrence of every distinct bit pattern (one hash map per thread, each thread
//!    owning the bit patterns of one hash class, so every point is looked up exactly once);
//! 2. for every distinct point, the earlier distinct points that pass the rule's distance and
//!    cell tests, found in a coarse grid of `8 tol` cells where a point's `tol`-ball usually
//!    touches one or two cells (read-only look-ups, in parallel; almost always none);
//! 3. a sequential pass in file order that turns those candidates into representatives (a
//!    candidate counts only when it became a representative itself).
//!
//! Which representatives phase 3 picks depends only on the candidate sets, which are exactly
//! the rule's, so the output is the direct walk's bit for bit, whatever the thread count
//! (`weld_matches_the_direct_walk` in the tests compares the two).

use nalgebra::Point3;
use pipeslice_geom::grid::floor_i64;
use rustc_hash::FxHashMap;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Points below this count are welded on one thread (spawning costs more than it saves).
const PARALLEL_MIN: usize = 1 << 15;

/// Coarse cells of this many weld tolerances: a point's `tol`-ball then reaches a neighbouring
/// cell along an axis with probability about 1/4, so most balls lie in one or two cells.
const COARSE: f64 = 8.0;

/// Grid-hash weld (see the module docs): the representatives, earliest first, and for each
/// point its representative's index. On [`crate::par::default_threads`] threads; the result
/// does not depend on their number.
pub(super) fn weld(pts: &[Point3<f64>], tol: f64) -> (Vec<Point3<f64>>, Vec<usize>) {
    weld_on(pts, tol, crate::par::default_threads())
}

/// [`weld`] on `threads` threads.
pub(super) fn weld_on(
    pts: &[Point3<f64>],
    tol: f64,
    threads: usize,
) -> (Vec<Point3<f64>>, Vec<usize>) {
    let threads = if pts.len() < PARALLEL_MIN {
        1
    } else {
        threads.max(1)
    };
    // 1. distinct points, in order of first occurrence; `idx[i]` is point i's distinct index
    let mut idx = first_occurrences(pts, threads);
    let mut uniq: Vec<Point3<f64>> = Vec::with_capacity(pts.len() / 6 + 16);
    for i in 0..idx.len() {
        // idx[i] ≤ i; at i only positions below i have been rewritten to distinct indices
        if idx[i] == i {
            idx[i] = uniq.len();
            uniq.push(pts[i]);
        } else {
            idx[i] = idx[idx[i]];
        }
    }
    // 2. candidates: (distinct point, earlier distinct point passing the rule's tests)
    let near = near_pairs(&uniq, tol, threads);
    // 3. representatives in order
    let mut rep_of: Vec<usize> = Vec::with_capacity(uniq.len());
    let mut is_rep: Vec<bool> = Vec::with_capacity(uniq.len());
    let mut reps: Vec<Point3<f64>> = Vec::with_capacity(uniq.len());
    let mut at = 0;
    for (j, p) in uniq.iter().enumerate() {
        let mut best: Option<usize> = None;
        while at < near.len() && near[at].0 == j {
            // i < j: known; a candidate counts only when it became a representative itself
            let i = near[at].1;
            if is_rep[i] && best.is_none_or(|b| rep_of[i] < b) {
                best = Some(rep_of[i]);
            }
            at += 1;
        }
        is_rep.push(best.is_none());
        rep_of.push(best.unwrap_or_else(|| {
            reps.push(*p);
            reps.len() - 1
        }));
    }
    for r in &mut idx {
        *r = rep_of[*r];
    }
    (reps, idx)
}

/// For each point, the index of the first point with the same bits.
fn first_occurrences(pts: &[Point3<f64>], threads: usize) -> Vec<usize> {
    let bits = |p: &Point3<f64>| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let unique = pts.len() / 6 + 16;
    if threads <= 1 {
        // HashMaps used for lookups only: their iteration order never reaches the output
        let mut seen: FxHashMap<[u64; 3], usize> =
            FxHashMap::with_capacity_and_hasher(unique, Default::default());
        return pts
            .iter()
            .enumerate()
            .map(|(i, p)| *seen.entry(bits(p)).or_insert(i))
            .collect();
    }
    // the class of a bit pattern: which thread owns it
    let class = |b: &[u64; 3]| {
        let h = (b[0] ^ b[1].rotate_left(21) ^ b[2].rotate_left(42))
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
        ((h >> 32) % threads as u64) as usize
    };
    let first: Vec<AtomicUsize> = (0..pts.len()).map(|_| AtomicUsize::new(0)).collect();
    std::thread::scope(|s| {
        for t in 0..threads {
            let first = &first;
            s.spawn(move || {
                let mut seen: FxHashMap<[u64; 3], usize> =
                    FxHashMap::with_capacity_and_hasher(unique / threads + 16, Default::default());
                for (i, p) in pts.iter().enumerate() {
                    let b = bits(p);
                    if class(&b) == t {
                        first[i].store(*seen.entry(b).or_insert(i), Ordering::Relaxed);
                    }
                }
            });
        }
    });
    first.into_iter().map(AtomicUsize::into_inner).collect()
}

/// Every pair (j, i), i < j, of distinct points where point i is within `tol` of point j and
/// its `tol` cell at most one cell from j's (the rule's two tests, computed as the direct walk
/// computes them), ordered by j then i.
fn near_pairs(uniq: &[Point3<f64>], tol: f64, threads: usize) -> Vec<(usize, usize)> {
    let h = COARSE * tol;
    let coarse = |p: &Point3<f64>| [floor_i64(p.x / h), floor_i64(p.y / h), floor_i64(p.z / h)];
    // per coarse cell its last point; `next` chains each point to the one before it there
    let mut head: FxHashMap<[i64; 3], usize> =
        FxHashMap::with_capacity_and_hasher(uniq.len(), Default::default());
    let mut next: Vec<usize> = Vec::with_capacity(uniq.len());
    for (j, p) in uniq.iter().enumerate() {
        next.push(head.insert(coarse(p), j).unwrap_or(usize::MAX));
    }
    let fine = |p: &Point3<f64>| {
        [
            floor_i64(p.x / tol),
            floor_i64(p.y / tol),
            floor_i64(p.z / tol),
        ]
    };
    let pairs_of = |range: std::ops::Range<usize>| {
        let mut out: Vec<(usize, usize)> = Vec::new();
        let mut found: Vec<usize> = Vec::new();
        for j in range {
            let p = &uniq[j];
            // every point within tol of p lies in these coarse cells: the reach covers the
            // rounding of the distance test and of p ± reach, and ⌊x / h⌋ is monotone in x
            let lo = coarse(&(p - reach(p, tol)));
            let hi = coarse(&(p + reach(p, tol)));
            let kj = fine(p);
            found.clear();
            for cx in lo[0]..=hi[0] {
                for cy in lo[1]..=hi[1] {
                    for cz in lo[2]..=hi[2] {
                        let mut at = head.get(&[cx, cy, cz]).copied().unwrap_or(usize::MAX);
                        while at != usize::MAX {
                            if at < j {
                                let q = &uniq[at];
                                let ki = fine(q);
                                if (q - p).norm() <= tol
                                    && (0..3).all(|k| ki[k].abs_diff(kj[k]) <= 1)
                                {
                                    found.push(at);
                                }
                            }
                            at = next[at];
                        }
                    }
                }
            }
            found.sort_unstable();
            out.extend(found.iter().map(|&i| (j, i)));
        }
        out
    };
    let n = uniq.len();
    if threads <= 1 || n < PARALLEL_MIN / 6 {
        return pairs_of(0..n);
    }
    let chunks: Vec<std::ops::Range<usize>> = (0..threads * 8)
        .map(|c| c * n / (threads * 8)..(c + 1) * n / (threads * 8))
        .collect();
    crate::par::map_ordered(&chunks, threads, |r| pairs_of(r.clone()))
        .into_iter()
        .flatten()
        .collect()
}

/// Half-width of the box searched around `p`: the weld tolerance, widened past the rounding of
/// the distance test and of the box's corners (a few ulps of the coordinates).
fn reach(p: &Point3<f64>, tol: f64) -> nalgebra::Vector3<f64> {
    p.coords
        .map(|c| tol * (1.0 + 1e-6) + c.abs() * 1e-14 + f64::MIN_POSITIVE)
}
