//! Refinement of the MCF curve to the centroids of the mesh's cross-sections.
//!
//! Stations about every `spacing` mm run from the bottom end-face centre to the top one (both
//! fixed). Each interior station moves to the area centroid of the outer section loop around it,
//! cut by the plane through the station normal to the curve; tangents are taken from the
//! neighbouring stations; this is iterated to a fixed point. For a tube of equal sections the
//! fixed point is the centreline, up to the tessellation.
//!
//! Speed: faces are sorted by their arc-length coordinate along the first guess, so each
//! section only looks at the faces near its station; inside that window, blocks of faces
//! whose box the section plane misses are skipped whole ([`Tiles`]).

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

struct FaceIndex<'g> {
    /// Faces sorted by smallest station coordinate.
    order: Vec<u32>,
    smin: Vec<f64>,
    smax_extent: f64,
    /// Per face (face order, [`FaceGeometry::balls`]): a ball holding its corners, centre and
    /// radius. A plane farther from the centre than the radius (plus a slack for rounding)
    /// misses the face, so [`section_centroid`] skips it without fetching its corners: the
    /// cut of every face it does not skip is computed as before, so the loops are the same.
    balls: &'g [[f64; 4]],
    /// Largest coordinate magnitude of the mesh, mm (the rounding scale of a signed distance).
    coord_max: f64,
    /// The same faces in tiles, for skipping many at a time ([`Tiles`]).
    tiles: Tiles,
}

/// Positions of [`FaceIndex::order`] per band ([`TILE_BAND`] consecutive positions, faces of
/// nearly the same station coordinate: a thin ring of a pipe), reordered inside the band along a
/// Morton curve of the ball centres and cut into blocks of [`TILE_BLOCK`], each with the box
/// around its faces' balls. A plane that misses a block's box by more than the rounding of a
/// signed distance misses every ball in it, so the block is skipped whole; the faces of the
/// other blocks get [`section_centroid`]'s own test, and the positions that pass are put back
/// in order, so the cut faces and their order are those of the position-by-position scan
/// (issue 12: that scan tested 120k balls a section on a million-triangle pipe).
struct Tiles {
    /// Positions of `order`, band by band, each band in Morton order.
    pos: Vec<u32>,
    /// The faces at `pos` (`order[pos]`), same positions.
    face: Vec<u32>,
    /// Per block: box centre and half-extents.
    boxes: Vec<[f64; 6]>,
}

/// Positions per band of [`Tiles`].
const TILE_BAND: usize = 1024;

/// Faces per block of [`Tiles`].
const TILE_BLOCK: usize = 16;

impl Tiles {
    /// The tiles of the faces `order` whose balls (in face order) are `balls`.
    fn new(order: &[u32], balls: &[[f64; 4]]) -> Tiles {
        let bands: Vec<usize> = (0..order.len().div_ceil(TILE_BAND)).collect();
        let parts = crate::par::map_ordered(&bands, 0, |&b| {
            let (p0, p1) = (b * TILE_BAND, ((b + 1) * TILE_BAND).min(order.len()));
            let band: Vec<[f64; 4]> = order[p0..p1].iter().map(|&f| balls[f as usize]).collect();
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for x in &band {
                for k in 0..3 {
                    lo[k] = lo[k].min(x[k]);
                    hi[k] = hi[k].max(x[k]);
                }
            }
            let cell = |k: usize, v: f64| -> u64 {
                let w = hi[k] - lo[k];
                if w > 0.0 && v.is_finite() {
                    (((v - lo[k]) / w * 1023.0) as u64).min(1023)
                } else {
                    0
                }
            };
            let spread = |mut x: u64| {
                // 10 bits to every third of 30
                x &= 0x3ff;
                x = (x | (x << 16)) & 0x030000ff;
                x = (x | (x << 8)) & 0x0300f00f;
                x = (x | (x << 4)) & 0x030c30c3;
                (x | (x << 2)) & 0x09249249
            };
            // (Morton code, place in the band): distinct, so the sort has one answer
            let mut keyed: Vec<u64> = band
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let code = spread(cell(0, x[0]))
                        | (spread(cell(1, x[1])) << 1)
                        | (spread(cell(2, x[2])) << 2);
                    (code << 32) | i as u64
                })
                .collect();
            keyed.sort_unstable();
            let pos: Vec<u32> = keyed
                .iter()
                .map(|k| (p0 + (k & 0xffff_ffff) as usize) as u32)
                .collect();
            let face: Vec<u32> = pos.iter().map(|&q| order[q as usize]).collect();
            let boxes: Vec<[f64; 6]> = keyed
                .chunks(TILE_BLOCK)
                .map(|blk| {
                    let mut lo = [f64::INFINITY; 3];
                    let mut hi = [f64::NEG_INFINITY; 3];
                    for x in blk.iter().map(|k| &band[(k & 0xffff_ffff) as usize]) {
                        for k in 0..3 {
                            lo[k] = lo[k].min(x[k] - x[3]);
                            hi[k] = hi[k].max(x[k] + x[3]);
                        }
                    }
                    let c = |k: usize| 0.5 * (lo[k] + hi[k]);
                    // half-extents rounded up past the box (a relative 1e-12 and an absolute
                    // 1e-9 mm), so the box holds every ball despite the rounding of c and h
                    let h = |k: usize| 0.5 * (hi[k] - lo[k]) * (1.0 + 1e-12) + 1e-9;
                    [c(0), c(1), c(2), h(0), h(1), h(2)]
                })
                .collect();
            (pos, face, boxes)
        });
        let mut t = Tiles {
            pos: Vec::with_capacity(order.len()),
            face: Vec::with_capacity(order.len()),
            boxes: Vec::with_capacity(order.len() / TILE_BLOCK + bands.len()),
        };
        for (pos, face, boxes) in parts {
            t.pos.extend(pos);
            t.face.extend(face);
            t.boxes.extend(boxes);
        }
        t
    }
}

/// Vertices per task of the parallel projection onto the guess in [`build_index`].
const PROJECT_CHUNK: usize = 1 << 14;

/// Stations per task of the parallel [`sweep`].
const SWEEP_CHUNK: usize = 8;

/// The faces sorted by their smallest station coordinate along `guess` (each vertex projected
/// onto it), with their balls and [`Tiles`].
fn build_index<'g>(
    mesh: &Mesh,
    geo: &'g FaceGeometry,
    guess: &[Point3<f64>],
    spacing: f64,
    radius: f64,
) -> FaceIndex<'g> {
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
    // each face's smallest coordinate and the largest extent (a max: the same on any split)
    let face_chunks: Vec<&[[usize; 3]]> = mesh.faces.chunks(BALL_CHUNK).collect();
    let parts = crate::par::map_ordered(&face_chunks, 0, |c| {
        let mut ext: f64 = 0.0;
        let smin: Vec<f64> = c
            .iter()
            .map(|t| {
                let s = [vs[t[0]], vs[t[1]], vs[t[2]]];
                let lo = s[0].min(s[1]).min(s[2]);
                let hi = s[0].max(s[1]).max(s[2]);
                ext = ext.max(hi - lo);
                lo
            })
            .collect();
        (smin, ext)
    });
    let ext = parts.iter().map(|p| p.1).fold(0.0, f64::max);
    let smin: Vec<f64> = parts.into_iter().flat_map(|p| p.0).collect();
    let order = order_by_smin(&smin);
    let sorted_smin = order.iter().map(|&f| smin[f as usize]).collect();
    let tiles = Tiles::new(&order, &geo.balls);
    FaceIndex {
        order,
        smin: sorted_smin,
        smax_extent: ext,
        balls: &geo.balls,
        coord_max: geo.coord_max,
        tiles,
    }
}

/// The faces by `smin`, ties by face. The keys (smin's total order, face) are distinct, so
/// any correct sort gives this one order; a bucket pass over smin's range (monotone in smin,
/// so the buckets come in key order) then a sort inside each bucket makes it in linear time
/// for the evenly spread smin of a pipe (issue 12: a full sort of a million faces took 40 ms,
/// twice per refinement).
fn order_by_smin(smin: &[f64]) -> Vec<u32> {
    let total_key = |x: f64| {
        let b = x.to_bits() as i64;
        // f64::total_cmp's order as an integer's
        (b ^ ((((b >> 63) as u64) >> 1) as i64)) as u64 ^ (1 << 63)
    };
    let (lo, hi) = smin
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let nb = smin.len() / 4;
    if nb < 2
        || !(lo.is_finite() && hi.is_finite() && hi > lo)
        || smin.iter().any(|x| !x.is_finite())
    {
        let mut keyed: Vec<(u64, u32)> = (0..smin.len())
            .map(|f| (total_key(smin[f]), f as u32))
            .collect();
        keyed.sort_unstable();
        return keyed.into_iter().map(|(_, f)| f).collect();
    }
    let scale = nb as f64 / (hi - lo);
    let bucket = |x: f64| (((x - lo) * scale) as usize).min(nb - 1);
    let mut start = vec![0usize; nb + 1];
    for &x in smin {
        start[bucket(x) + 1] += 1;
    }
    for b in 0..nb {
        start[b + 1] += start[b];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; smin.len()];
    for (f, &x) in smin.iter().enumerate() {
        let b = bucket(x);
        order[fill[b]] = f as u32;
        fill[b] += 1;
    }
    // each bucket holds its faces in face order, so a stable sort by smin alone orders them by
    // (smin, face); it is linear on the long runs of equal smin a ring of faces makes
    for b in 0..nb {
        order[start[b]..start[b + 1]].sort_by_key(|&f| total_key(smin[f as usize]));
    }
    order
}

/// What [`build_index`] needs of every face that does not depend on the guess, computed once
/// per refinement: the ball around its corners ([`FaceIndex::balls`], in face order) and the
/// mesh's largest coordinate magnitude.
struct FaceGeometry {
    balls: Vec<[f64; 4]>,
    coord_max: f64,
}

/// Faces per task of [`FaceGeometry::new`].
const BALL_CHUNK: usize = 1 << 15;

impl FaceGeometry {
    fn new(mesh: &Mesh) -> FaceGeometry {
        let chunks: Vec<&[[usize; 3]]> = mesh.faces.chunks(BALL_CHUNK).collect();
        let balls = crate::par::map_ordered(&chunks, 0, |c| {
            c.iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| mesh.vertices[v]);
                    let m = Point3::from((a.coords + b.coords + c.coords) / 3.0);
                    let r = (a - m).norm().max((b - m).norm()).max((c - m).norm());
                    [m.x, m.y, m.z, r]
                })
                .collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect();
        let coord_max = mesh
            .vertices
            .iter()
            .map(|v| v.coords.amax())
            .fold(0.0, f64::max);
        FaceGeometry { balls, coord_max }
    }
}

/// One oriented section segment: (start edge, end edge, start point).
type Seg = crate::mesh::section::Cut;

/// Working memory of [`section_centroid`], reused from station to station.
#[derive(Default)]
struct SectionScratch {
    cand: Vec<u32>,
    segs: Vec<Seg>,
}

/// Positions in `lo..hi` of `idx`'s order whose face's ball the plane (p, n) may cut (it
/// misses a ball when the centre lies farther from it than the radius plus `slack`), in
/// ascending order, into `out`: the faces a position-by-position scan of the window keeps,
/// found through the [`Tiles`] (a block whose box the plane misses by more than
/// 2 `slack` + 1e-6 mm holds no ball the plane can cut).
fn cut_candidates(
    idx: &FaceIndex,
    lo: usize,
    hi: usize,
    p: &Point3<f64>,
    n: &Unit<Vector3<f64>>,
    slack: f64,
    out: &mut Vec<u32>,
) {
    out.clear();
    let (nx, ny, nz) = (n.x, n.y, n.z);
    let may_cut = |b: &[f64; 4]| {
        let d = (b[0] - p.x) * nx + (b[1] - p.y) * ny + (b[2] - p.z) * nz;
        // not "farther than": a NaN is kept, as the scan keeps it
        d.abs().partial_cmp(&(b[3] + slack)) != Some(std::cmp::Ordering::Greater)
    };
    let scan = |r: std::ops::Range<usize>, out: &mut Vec<u32>| {
        for q in r {
            if may_cut(&idx.balls[idx.order[q] as usize]) {
                out.push(q as u32);
            }
        }
    };
    let (b0, b1) = (lo.div_ceil(TILE_BAND), hi / TILE_BAND);
    if b0 >= b1 {
        scan(lo..hi, out);
        return;
    }
    scan(lo..b0 * TILE_BAND, out);
    let t = &idx.tiles;
    let skip = 2.0 * slack + 1e-6;
    let per_band = TILE_BAND / TILE_BLOCK;
    for blk in b0 * per_band..b1 * per_band {
        let bx = &t.boxes[blk];
        let dc = (bx[0] - p.x) * nx + (bx[1] - p.y) * ny + (bx[2] - p.z) * nz;
        let reach = bx[3] * nx.abs() + bx[4] * ny.abs() + bx[5] * nz.abs();
        if dc.abs() - reach > skip {
            continue;
        }
        let r = blk * TILE_BLOCK..(blk + 1) * TILE_BLOCK;
        for (&q, &f) in t.pos[r.clone()].iter().zip(&t.face[r]) {
            if may_cut(&idx.balls[f as usize]) {
                out.push(q);
            }
        }
    }
    scan(b1 * TILE_BAND..hi, out);
    out.sort_unstable();
}

/// Section loop of the faces at positions `lo..hi` of `idx` by the plane (p, n): the centroid
/// of the ccw loop around p. `cand` is scratch for [`cut_candidates`].
#[allow(clippy::too_many_arguments)]
fn section_centroid(
    mesh: &Mesh,
    idx: &FaceIndex,
    (lo, hi): (usize, usize),
    p: &Point3<f64>,
    n: &Unit<Vector3<f64>>,
    radius: f64,
    cand: &mut Vec<u32>,
    segs: &mut Vec<Seg>,
) -> Option<Point3<f64>> {
    segs.clear();
    let sd = |i: usize| (mesh.vertices[i] - p).dot(n);
    // a corner's signed distance differs from the centre's by at most the ball's radius; the
    // slack covers the rounding of both (a few ulps of the coordinates) many times over, so a
    // skipped face has all three corners strictly on one side, as face_cut would find
    let slack = 1e-7 + 1e-12 * (idx.coord_max + p.coords.amax());
    cut_candidates(idx, lo, hi, p, n, slack, cand);
    segs.extend(cand.iter().filter_map(|&q| {
        let f = idx.order[q as usize] as usize;
        crate::mesh::section::face_cut(mesh, &mesh.faces[f], n, sd)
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
    progress("skeleton: refine", 0.0);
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
    let mut segs = SectionScratch::default();
    let geo = FaceGeometry::new(mesh);
    let mut idx = build_index(mesh, &geo, &pts, prm.spacing, prm.radius);
    let mut pad = 0.3 * prm.radius + 2.0 * h0;
    let rounds = prm.max_iter;
    for it in 0..prm.max_iter {
        if it == prm.max_iter / 2 || it == 3 {
            // stations only move across their planes: re-space them now and then, and index
            // the faces along the better curve with a narrower window
            pts = resample(&pts, n);
            idx = build_index(mesh, &geo, &pts, prm.spacing, prm.radius);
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
    idx = build_index(mesh, &geo, &pts, prm.spacing, prm.radius);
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
    sc: &mut SectionScratch,
) -> f64 {
    let n = pts.len() - 1;
    let total = length(pts);
    let h = total / n as f64;
    let m = ((1.0 / h).round() as usize).clamp(1, 4);
    let prev = pts.to_vec();
    // Jacobi: every station is computed from `prev` alone, so the stations are independent;
    // they run in chunks on all threads and are applied in order below
    let station = |k: usize, sc: &mut SectionScratch| -> Option<Point3<f64>> {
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
            (lo, hi)
        };
        let centroid = |w: (usize, usize), sc: &mut SectionScratch| {
            section_centroid(
                mesh,
                idx,
                w,
                &prev[k],
                &t,
                prm.radius,
                &mut sc.cand,
                &mut sc.segs,
            )
        };
        centroid(window(pad), sc).or_else(|| centroid(window(3.0 * prm.radius + pad), sc))
    };
    let chunks: Vec<std::ops::Range<usize>> = (1..n)
        .step_by(SWEEP_CHUNK)
        .map(|k| k..(k + SWEEP_CHUNK).min(n))
        .collect();
    let moved: Vec<Option<Point3<f64>>> = if n > 2 * SWEEP_CHUNK {
        crate::par::map_ordered(&chunks, 0, |r| {
            let mut sc = SectionScratch::default();
            r.clone().map(|k| station(k, &mut sc)).collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect()
    } else {
        (1..n).map(|k| station(k, sc)).collect()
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A bent tube of `rings` × `around` quads, faces in a shuffled order (`seed`), so a band of
    /// the index holds faces from all round a ring in no particular order.
    fn tube(rings: usize, around: usize, seed: u64) -> Mesh {
        let mut vertices = Vec::new();
        for i in 0..=rings {
            let a = 0.6 * i as f64 / rings as f64;
            let (c, t) = (
                Point3::new(40.0 * (1.0 - a.cos()), 0.0, 40.0 * a.sin()),
                Vector3::new(a.sin(), 0.0, a.cos()),
            );
            let u = Vector3::y().cross(&t);
            for j in 0..around {
                let th = std::f64::consts::TAU * j as f64 / around as f64;
                vertices.push(c + (u * th.cos() + Vector3::y() * th.sin()) * 5.0);
            }
        }
        let mut faces = Vec::new();
        for i in 0..rings {
            for j in 0..around {
                let (a, b) = (i * around + j, i * around + (j + 1) % around);
                faces.push([a, b, b + around]);
                faces.push([a, b + around, a + around]);
            }
        }
        let mut x = seed | 1;
        for k in (1..faces.len()).rev() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            faces.swap(k, (x % (k as u64 + 1)) as usize);
        }
        Mesh { vertices, faces }
    }

    proptest! {
        #![proptest_config(crate::proptest_config(24))]

        /// The tiles keep exactly the positions a scan of the window keeps, in order.
        #[test]
        fn the_tiles_find_what_a_scan_of_the_window_finds(
            rings in 20usize..120,
            around in 8usize..60,
            seed in any::<u64>(),
            s in 0.0f64..24.0,
            pad in 0.0f64..6.0,
            tilt in -0.5f64..0.5,
            off in -3.0f64..3.0,
        ) {
            let mesh = tube(rings, around, seed);
            let guess: Vec<Point3<f64>> = (0..=12)
                .map(|i| {
                    let a = 0.6 * i as f64 / 12.0;
                    Point3::new(40.0 * (1.0 - a.cos()), 0.0, 40.0 * a.sin())
                })
                .collect();
            let geo = FaceGeometry::new(&mesh);
            let idx = build_index(&mesh, &geo, &guess, 0.5, 5.0);
            let a = s / 40.0;
            let p = Point3::new(40.0 * (1.0 - a.cos()) + off, 0.3 * off, 40.0 * a.sin());
            let n = Unit::new_normalize(Vector3::new(a.sin() + tilt, 0.5 * tilt, a.cos()));
            let lo = idx.smin.partition_point(|&x| x < s - pad - idx.smax_extent);
            let hi = idx.smin.partition_point(|&x| x <= s + pad);
            let slack = 1e-7 + 1e-12 * (idx.coord_max + p.coords.amax());
            let want: Vec<u32> = (lo..hi)
                .filter(|&q| {
                    let b = geo.balls[idx.order[q] as usize];
                    let d = (b[0] - p.x) * n.x + (b[1] - p.y) * n.y + (b[2] - p.z) * n.z;
                    d.abs() <= b[3] + slack
                })
                .map(|q| q as u32)
                .collect();
            let mut got = Vec::new();
            cut_candidates(&idx, lo, hi, &p, &n, slack, &mut got);
            prop_assert_eq!(got, want);
        }

        /// The bucketed order is the order of a full sort by (smin, face), ties and all.
        #[test]
        fn the_bucketed_order_is_the_sorted_order(
            vals in proptest::collection::vec(0u32..40, 0..3000),
            scale in 0.01f64..100.0,
        ) {
            let smin: Vec<f64> = vals.iter().map(|&v| v as f64 * scale).collect();
            let mut want: Vec<u32> = (0..smin.len() as u32).collect();
            want.sort_by(|&a, &b| smin[a as usize].total_cmp(&smin[b as usize]).then(a.cmp(&b)));
            prop_assert_eq!(order_by_smin(&smin), want);
        }
    }
}
