//! Refinement of the MCF curve to the centroids of the mesh's cross-sections.
//!
//! Stations about every `spacing` mm run from the bottom end-face centre to the top one (both
//! fixed). Each interior station moves to the area centroid of the outer section loop around it,
//! cut by the plane through the station normal to the curve; tangents are taken from the
//! neighbouring stations; this is iterated to a fixed point. For a tube of equal sections the
//! fixed point is the centreline, up to the tessellation.
//!
//! Speed: faces are sorted by their arc-length coordinate along the first guess, so each
//! section only looks at the faces near its station.

use crate::mesh::Mesh;
use nalgebra::{Point3, Unit, Vector3};
use pipeslice_geom::grid::PointGrid;

/// Parameters of the refinement.
#[derive(Debug, Clone)]
pub(crate) struct RefineParams {
    /// Station spacing, mm.
    pub spacing: f64,
    /// Radius of the pipe (largest end-face outer radius), mm.
    pub radius: f64,
    /// Direction of the centreline at the bottom end (into the part).
    pub bottom_dir: Vector3<f64>,
    /// Direction of the centreline at the top end (out of the part).
    pub top_dir: Vector3<f64>,
    /// Half-width of the final local-quadratic smoothing, mm.
    pub smooth_mm: f64,
    /// Convergence tolerance on the largest station move, mm.
    pub tol: f64,
    /// Largest number of sweeps.
    pub max_iter: usize,
}

/// Resamples a polyline to `n + 1` points equally spaced in arc length.
pub(crate) fn resample(pts: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    let mut cum = vec![0.0];
    for w in pts.windows(2) {
        let l = cum[cum.len() - 1] + (w[1] - w[0]).norm();
        cum.push(l);
    }
    let total = cum[cum.len() - 1];
    let mut out = Vec::with_capacity(n + 1);
    let mut seg = 0;
    for k in 0..=n {
        let s = total * k as f64 / n as f64;
        while seg + 2 < cum.len() && cum[seg + 1] < s {
            seg += 1;
        }
        let (a, b) = (cum[seg], cum[seg + 1]);
        let t = if b > a {
            ((s - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(pts[seg] + (pts[seg + 1] - pts[seg]) * t);
    }
    out[0] = pts[0];
    out[n] = pts[pts.len() - 1];
    out
}

/// Polyline length.
pub(crate) fn length(pts: &[Point3<f64>]) -> f64 {
    pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

struct FaceIndex {
    /// Faces sorted by smallest station coordinate.
    order: Vec<u32>,
    smin: Vec<f64>,
    smax_extent: f64,
    /// Per face of `order` (same positions): a ball holding its corners, centre and radius.
    /// A plane farther from the centre than the radius (plus [`SphereTest::slack`]) misses
    /// the face, so [`section_centroid`] skips it without fetching its corners: the cut of
    /// every face it does not skip is computed as before, so the loops are the same.
    balls: Vec<[f64; 4]>,
    /// Largest coordinate magnitude of the mesh, mm (the rounding scale of a signed distance).
    coord_max: f64,
}

/// Vertices per task of the parallel projection onto the guess in [`build_index`].
const PROJECT_CHUNK: usize = 1 << 14;

/// Stations per task of the parallel [`sweep`].
const SWEEP_CHUNK: usize = 8;

fn build_index(mesh: &Mesh, guess: &[Point3<f64>], spacing: f64, radius: f64) -> FaceIndex {
    // coarse samples of the guess with their arc length
    let step = (radius * 0.5).max(spacing);
    let total = length(guess);
    let nc = ((total / step).ceil() as usize).max(1);
    let coarse = resample(guess, nc);
    let ds = total / nc as f64;
    let grid = PointGrid::new(&coarse, (1.5 * radius).max(1e-6));
    let project = |v: &Point3<f64>| -> f64 {
        let Some((k, _)) = grid.nearest(v, u32::MAX) else {
            return 0.0;
        };
        let k = k as usize;
        // project onto the two segments around the nearest sample
        let mut best = (f64::INFINITY, k as f64 * ds);
        for seg in [k.wrapping_sub(1), k] {
            if seg >= nc {
                continue;
            }
            let (a, b) = (coarse[seg], coarse[seg + 1]);
            let ab = b - a;
            let t = ((v - a).dot(&ab) / ab.norm_squared().max(1e-300)).clamp(0.0, 1.0);
            let d = (a + ab * t - v).norm_squared();
            if d < best.0 {
                best = (d, (seg as f64 + t) * ds);
            }
        }
        best.1
    };
    // the projections are independent: vertices in chunks on all threads, results in order
    let chunks: Vec<&[Point3<f64>]> = mesh.vertices.chunks(PROJECT_CHUNK).collect();
    let vs: Vec<f64> =
        crate::par::map_ordered(&chunks, 0, |c| c.iter().map(project).collect::<Vec<f64>>())
            .into_iter()
            .flatten()
            .collect();
    let mut smin = Vec::with_capacity(mesh.faces.len());
    let mut ext: f64 = 0.0;
    for t in &mesh.faces {
        let s = [vs[t[0]], vs[t[1]], vs[t[2]]];
        let lo = s[0].min(s[1]).min(s[2]);
        let hi = s[0].max(s[1]).max(s[2]);
        smin.push(lo);
        ext = ext.max(hi - lo);
    }
    // by smin, ties by face: keys are distinct, so an unstable sort of (key, face) pairs gives
    // the one order a stable sort by (smin total order, face) gives
    let total_key = |x: f64| {
        let b = x.to_bits() as i64;
        // f64::total_cmp's order as an integer's
        (b ^ ((((b >> 63) as u64) >> 1) as i64)) as u64 ^ (1 << 63)
    };
    let mut keyed: Vec<(u64, u32)> = smin
        .iter()
        .enumerate()
        .map(|(f, &x)| (total_key(x), f as u32))
        .collect();
    keyed.sort_unstable();
    let order: Vec<u32> = keyed.iter().map(|&(_, f)| f).collect();
    drop(keyed);
    let sorted_smin = order.iter().map(|&f| smin[f as usize]).collect();
    let balls = order
        .iter()
        .map(|&f| {
            let [a, b, c] = mesh.faces[f as usize].map(|v| mesh.vertices[v]);
            let m = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            let r = (a - m).norm().max((b - m).norm()).max((c - m).norm());
            [m.x, m.y, m.z, r]
        })
        .collect();
    let coord_max = mesh
        .vertices
        .iter()
        .map(|v| v.coords.amax())
        .fold(0.0, f64::max);
    FaceIndex {
        order,
        smin: sorted_smin,
        smax_extent: ext,
        balls,
        coord_max,
    }
}

/// One oriented section segment: (start edge, end edge, start point).
type Seg = crate::mesh::section::Cut;

/// Section loop of the faces `cand` by the plane (p, n): the centroid of the ccw loop around p.
/// `balls` are the candidates' [`FaceIndex::balls`] (same positions), `coord_max` the mesh's
/// [`FaceIndex::coord_max`].
#[allow(clippy::too_many_arguments)]
fn section_centroid(
    mesh: &Mesh,
    cand: &[u32],
    balls: &[[f64; 4]],
    coord_max: f64,
    p: &Point3<f64>,
    n: &Unit<Vector3<f64>>,
    radius: f64,
    segs: &mut Vec<Seg>,
) -> Option<Point3<f64>> {
    segs.clear();
    let sd = |i: usize| (mesh.vertices[i] - p).dot(n);
    // a corner's signed distance differs from the centre's by at most the ball's radius; the
    // slack covers the rounding of both (a few ulps of the coordinates) many times over, so a
    // skipped face has all three corners strictly on one side, as face_cut would find
    let slack = 1e-7 + 1e-12 * (coord_max + p.coords.amax());
    let (nx, ny, nz) = (n.x, n.y, n.z);
    segs.extend(cand.iter().zip(balls).filter_map(|(&f, b)| {
        let d = (b[0] - p.x) * nx + (b[1] - p.y) * ny + (b[2] - p.z) * nz;
        if d.abs() > b[3] + slack {
            return None;
        }
        crate::mesh::section::face_cut(mesh, &mesh.faces[f as usize], n, sd)
    }));
    let loops = crate::mesh::section::chain(segs);
    // in-plane basis
    let u = n
        .cross(&if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        })
        .normalize();
    let w = n.cross(&u);
    let mut best: Option<(bool, f64, Point3<f64>)> = None;
    for lp in &loops {
        let poly = &lp.points;
        if !lp.closed || poly.len() < 3 {
            continue;
        }
        // area, centroid (2D, relative to p) and containment of p
        let mut area = 0.0;
        let mut cx = 0.0;
        let mut cy = 0.0;
        let mut inside = false;
        let q: Vec<(f64, f64)> = poly
            .iter()
            .map(|x| {
                let d = x - p;
                (d.dot(&u), d.dot(&w))
            })
            .collect();
        let nq = q.len();
        for i in 0..nq {
            let (x0, y0) = q[i];
            let (x1, y1) = q[(i + 1) % nq];
            let cr = x0 * y1 - x1 * y0;
            area += cr;
            cx += (x0 + x1) * cr;
            cy += (y0 + y1) * cr;
            if (y0 > 0.0) != (y1 > 0.0) {
                let xi = x0 + (0.0 - y0) * (x1 - x0) / (y1 - y0);
                if xi > 0.0 {
                    inside = !inside;
                }
            }
        }
        area *= 0.5;
        if area <= 0.0 {
            continue;
        }
        cx /= 6.0 * area;
        cy /= 6.0 * area;
        let c = p + u * cx + w * cy;
        let dist = (cx * cx + cy * cy).sqrt();
        if !inside && dist > 2.0 * radius {
            continue;
        }
        let better = match &best {
            None => true,
            Some((bi, bd, _)) => (inside && !bi) || (inside == *bi && dist < *bd),
        };
        if better {
            best = Some((inside, dist, c));
        }
    }
    best.map(|b| b.2)
}

/// Refines `guess` (bottom centre … top centre) to section centroids.
///
/// Two rounds: the first starts from stations spread over the (rough) guess and converges to
/// a curve of centroids; the second spreads the stations again, equally in arc length along
/// that converged curve, and converges once more. The result therefore depends on the mesh
/// only, not on where the MCF guess happened to put its nodes: a rotated copy of a model gives
/// the same curve (issue 4).
pub(crate) fn refine(
    mesh: &Mesh,
    guess: &[Point3<f64>],
    prm: &RefineParams,
    progress: &mut dyn FnMut(&str, f64),
) -> Vec<Point3<f64>> {
    let total = length(guess);
    let n = ((total / prm.spacing).ceil() as usize).max(2);
    let mut pts = resample(guess, n);
    // smoothing of the first guess over about a radius (ends fixed)
    let h0 = total / n as f64;
    let passes = ((prm.radius / h0).powi(2) * 0.5).clamp(10.0, 2000.0) as usize;
    for _ in 0..passes {
        let prev = pts.clone();
        for k in 1..n {
            pts[k] = Point3::from(
                (prev[k - 1].coords + prev[k + 1].coords) * 0.25 + prev[k].coords * 0.5,
            );
        }
    }
    let mut segs = Vec::new();
    let mut idx = build_index(mesh, &pts, prm.spacing, prm.radius);
    let mut pad = 0.3 * prm.radius + 2.0 * h0;
    let rounds = prm.max_iter;
    for it in 0..prm.max_iter {
        if it == prm.max_iter / 2 || it == 3 {
            // stations only move across their planes: re-space them now and then, and index
            // the faces along the better curve with a narrower window
            pts = resample(&pts, n);
            idx = build_index(mesh, &pts, prm.spacing, prm.radius);
            pad = 0.05 * prm.radius + 2.0 * h0;
        }
        progress("skeleton: refine", it as f64 / (2 * rounds) as f64);
        if sweep(mesh, &idx, &mut pts, pad, prm, &mut segs) < prm.tol {
            break;
        }
    }
    // second round: stations equally spaced along the converged curve itself
    let total = length(&pts);
    let n = ((total / prm.spacing).ceil() as usize).max(2);
    pts = resample(&pts, n);
    let h = total / n as f64;
    idx = build_index(mesh, &pts, prm.spacing, prm.radius);
    let pad = 0.05 * prm.radius + 2.0 * h;
    for it in 0..prm.max_iter {
        progress(
            "skeleton: refine",
            (rounds + it) as f64 / (2 * rounds) as f64,
        );
        if sweep(mesh, &idx, &mut pts, pad, prm, &mut segs) < 0.01 * prm.tol {
            break;
        }
    }
    progress("skeleton: refine", 1.0);
    smooth_local_quadratic(&pts, ((prm.smooth_mm / h).round() as usize).max(1))
}

/// One sweep: every interior station moves to the centroid of its section, cut normal to the
/// chord between its neighbours `m` stations away. Returns the largest move, mm.
fn sweep(
    mesh: &Mesh,
    idx: &FaceIndex,
    pts: &mut [Point3<f64>],
    pad: f64,
    prm: &RefineParams,
    segs: &mut Vec<Seg>,
) -> f64 {
    let n = pts.len() - 1;
    let total = length(pts);
    let h = total / n as f64;
    let m = ((1.0 / h).round() as usize).clamp(1, 4);
    let prev = pts.to_vec();
    // Jacobi: every station is computed from `prev` alone, so the stations are independent;
    // they run in chunks on all threads and are applied in order below
    let station = |k: usize, segs: &mut Vec<Seg>| -> Option<Point3<f64>> {
        let a = prev[k.saturating_sub(m)];
        let b = prev[(k + m).min(n)];
        let s = k as f64 * h;
        // within a radius of an end, lean the plane towards the end face's normal, so it
        // never cuts the end face while the guess is still rough
        let mut dir = (b - a).normalize();
        let wb = (1.0 - s / prm.radius).max(0.0);
        let wt = (1.0 - (total - s) / prm.radius).max(0.0);
        dir = dir * (1.0 - wb - wt) + prm.bottom_dir * wb + prm.top_dir * wt;
        let t = Unit::try_new(dir, 1e-12)?;
        let window = |pad: f64| {
            let lo = idx.smin.partition_point(|&x| x < s - pad - idx.smax_extent);
            let hi = idx.smin.partition_point(|&x| x <= s + pad);
            (&idx.order[lo..hi], &idx.balls[lo..hi])
        };
        let centroid = |(cand, balls): (&[u32], &[[f64; 4]]), segs: &mut Vec<Seg>| {
            section_centroid(
                mesh,
                cand,
                balls,
                idx.coord_max,
                &prev[k],
                &t,
                prm.radius,
                segs,
            )
        };
        centroid(window(pad), segs).or_else(|| centroid(window(3.0 * prm.radius + pad), segs))
    };
    let chunks: Vec<std::ops::Range<usize>> = (1..n)
        .step_by(SWEEP_CHUNK)
        .map(|k| k..(k + SWEEP_CHUNK).min(n))
        .collect();
    let moved: Vec<Option<Point3<f64>>> = if n > 2 * SWEEP_CHUNK {
        crate::par::map_ordered(&chunks, 0, |r| {
            let mut segs = Vec::new();
            r.clone().map(|k| station(k, &mut segs)).collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect()
    } else {
        (1..n).map(|k| station(k, segs)).collect()
    };
    let mut max_move: f64 = 0.0;
    for (k, c) in (1..n).zip(moved) {
        if let Some(c) = c {
            max_move = max_move.max((c - pts[k]).norm());
            pts[k] = c;
        }
    }
    max_move
}

/// Local quadratic (Savitzky–Golay) smoothing with half-window `m` samples, shrinking near the
/// fixed end points. Quadratics (so circles to second order) pass unchanged; the ripple that
/// the facets of the mesh leave in the section centroids is averaged out.
fn smooth_local_quadratic(pts: &[Point3<f64>], m: usize) -> Vec<Point3<f64>> {
    let n = pts.len();
    let mut out = pts.to_vec();
    for k in 1..n.saturating_sub(1) {
        let mm = m.min(k).min(n - 1 - k);
        if mm < 2 {
            continue;
        }
        let mf = mm as f64;
        let den = (2.0 * mf + 1.0) * (4.0 * mf * mf + 4.0 * mf - 3.0);
        let base = 3.0 * (3.0 * mf * mf + 3.0 * mf - 1.0);
        let mut acc = Vector3::zeros();
        for j in 0..=2 * mm {
            let jj = j as f64 - mf;
            let c = (base - 15.0 * jj * jj) / den;
            acc += pts[k + j - mm].coords * c;
        }
        out[k] = Point3::from(acc);
    }
    out
}
