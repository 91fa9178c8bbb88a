//! The `support_overhang` finding of [`crate::check`] (issue 10): the printed support wall may
//! lean off each layer's build direction b by at most `process.support_overhang`.
//!
//! Two complementary measures, both from the G-code's support layers (the layer's plane and its
//! build direction b recovered as [`super::support_rest`] recovers them: b is the nozzle axis
//! at the layer's fixed A/C, in the table frame):
//!
//! - **From the G-code alone** ([`gcode_overhang`]): the wall's local direction is the
//!   displacement d from a layer's bead to the nearest bead *of the same kind* in the layer
//!   below. Only the beads on the wall's surface count: a bead is on the surface on a side
//!   (its in-plane normal ν, ⊥ b and ⊥ the bead) where no other bead of its layer lies within
//!   0.6 `process.path_width` of the point `process.path_width` out on that side (the support's
//!   beads are `support_wall / round(support_wall / path_width)` wide, within a factor 1.5 of
//!   `path_width`, so a neighbouring perimeter is always within that reach and the bead's own
//!   centre line never is). The inner perimeters and the fill of a solid section have
//!   neighbours on both sides and are not compared; a surface bead of layer k+1 is compared
//!   with the nearest surface bead of layer k that runs the same way with its free side the
//!   same way (both within 30°), within half a `path_width` along the bead (so an outer
//!   perimeter is never compared with the bore's, nor a perimeter with a corner or the end of
//!   another beside it: where the section is cut by an end face, the cut's edge). A bead is
//!   measured at its middle, and only where it continues the beads before and after it in
//!   its perimeter within 30° (at a corner the wall has no one normal); both points compared
//!   lie on the curve through their perimeter's vertices, not on the chords
//!   ([`Bead::on_curve`]: a perimeter simplified within a tolerance has its chords up to that
//!   much inside the section, and two layers' chords fall differently). The overhang at a tip is
//!   atan(lateral / height): lateral = d · ν (positive when the tip lies out over the free
//!   side, beyond the bead below), height = d · b. A tip overhangs too far where the lateral
//!   offset exceeds height · tan(`support_overhang`) + [`LATERAL_TOL_MM`].
//! - **With the model** ([`model_overhang`]): overhang = asin(|b · n|) at the nearest point of
//!   the model's *wall* (n its smooth outward normal, [`super::MeshDistance`]): the support
//!   wall is parallel to the pipe's (the same section swept along the skeleton), and the wall
//!   leans off b by the angle between b and the wall's tangent plane. The end faces, whose
//!   normal lies along the tangent (a false 90°), are left out ([`MeshDistance::subset`] of
//!   the model's one distance structure): those the mesh stage found when the caller passes
//!   them ([`super::ModelRef`]), else found by the mesh module's own detector
//!   ([`crate::mesh::end_faces_of`]). The support's tips below
//!   the pipe's base face (the `process.standoff` column, straight up from the table) are not
//!   judged. A tip is a violation beyond `support_overhang` + [`MODEL_TOL_DEG`].

use super::{FindingKind, Findings, MeshDistance, Nearest, Tips};
use crate::gcode::parse::{Phase, Replay, ReplayKind};
use crate::kinematics::Kinematics;
use crate::profile::Profile;
use nalgebra::{Point3, Vector3};
use pipeslice_geom::distance::Subset;
use pipeslice_geom::grid::floor_i64;
use pipeslice_geom::query::closest_on_segment;
use serde::Serialize;

/// Lateral offset tolerated beyond height · tan(`support_overhang`), mm: the G-code rounds
/// positions to 0.001 mm, the perimeters' vertices lie on the support's section within
/// 0.002 mm (its simplification), and the points compared lie on the curve through the
/// vertices ([`Bead::on_curve`]), which follows the section to second order in the chord
/// (chords of up to 1 mm on radii of 5 mm and more: under 0.001 mm): two layers' points carry
/// up to about 2 × 0.004 mm of noise, and 0.02 mm is more than twice that.
pub const LATERAL_TOL_MM: f64 = 0.02;

/// Degrees tolerated beyond `support_overhang` by the model measure: the model's smooth
/// (interpolated vertex) normal differs from the exact wall's by a fraction of a degree on a
/// tessellated pipe.
pub const MODEL_TOL_DEG: f64 = 1.0;

/// A neighbouring bead of the same layer is looked for within this share of
/// `process.path_width` of the probe point one `path_width` out from a bead.
const NEIGHBOUR_REACH: f64 = 0.6;

/// How far apart in direction two beads of successive layers may be to be compared, degrees.
const LIKE_DEG: f64 = 30.0;

/// Steepest overhang the G-code measure looks for, degrees: a surface bead below is searched
/// within height · tan(80°) + one `path_width`.
const SEARCH_DEG: f64 = 80.0;

/// The support wall's overhang, measured (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SupportOverhang {
    /// `process.support_overhang`, degrees.
    pub limit_deg: f64,
    /// Surface tips of the support compared with the layer below (G-code measure).
    pub tips: usize,
    /// Surface tips for which no surface bead of the same side was found in the layer below
    /// within reach (not judged).
    pub unmatched: usize,
    /// Largest overhang by the G-code measure, degrees (0 when no tip leans outward).
    pub worst_deg: f64,
    /// Its line.
    pub worst_line: usize,
    /// With a model: support tips above the base face measured against the model's wall.
    pub model_tips: Option<usize>,
    /// With a model: the largest overhang asin(|b · n|), degrees.
    pub model_worst_deg: Option<f64>,
    /// Its line.
    pub model_worst_line: Option<usize>,
}

/// One bead (an extruding move) of a support layer, table frame.
struct Bead {
    a: Point3<f64>,
    b: Point3<f64>,
    line: usize,
    /// Its unit direction, a to b (`None` for a bead too short to have one).
    dir: Option<Vector3<f64>>,
    /// Its free sides: bit 0 the side of `side`, bit 1 the opposite one (none, one or both).
    free: u8,
    /// The in-plane unit normal of its first side (zero for a bead too short to have one).
    side: Vector3<f64>,
    /// It continues the beads before and after it in its perimeter within [`LIKE_DEG`]: not
    /// at a corner nor at the end of an open run, where the wall has no one normal.
    smooth: bool,
    /// Where it is smooth: the signed curvature (1/mm, about the layer's normal, positive
    /// where the perimeter turns to the left of the bead) of the curve through its perimeter's
    /// vertices: the mean curvature of the circles through its ends and the vertex beyond
    /// each ([`Layer::find_smooth`]); 0 elsewhere.
    kappa: f64,
}

impl Bead {
    /// The point of the smooth curve through the perimeter's vertices abreast of the point at
    /// `t` (0 at `a`, 1 at `b`) of the bead's chord: the chord point moved off the chord by
    /// κ L² t (1 − t) / 2 to the side away from the centre of curvature (the arc of curvature κ
    /// over a chord of length L, to second order; κ L² / 8 at the middle: the sagitta).
    ///
    /// The support's perimeters are polylines simplified within a tolerance, their vertices on
    /// the section and their chords inside its convex stretches, and two layers' chords fall
    /// differently: compared chord with chord, a middle of one lies up to a sagitta nearer the
    /// centre than the other, which reads as a lateral offset (over a 0.2 mm layer, at
    /// [`crate::slicing::SUPPORT_DEVIATION_MM`] = 0.025 mm atan(0.025 / 0.2) = 7.1°; at 0.005 mm
    /// 1.4°). Compared curve with curve it does not.
    fn on_curve(&self, normal: &Vector3<f64>, t: f64) -> Point3<f64> {
        let chord = self.b - self.a;
        let p = self.a + t * chord;
        match self.dir {
            Some(d) if self.kappa != 0.0 => {
                let left = normal.cross(&d);
                p - left * (0.5 * self.kappa * chord.norm_squared() * t * (1.0 - t))
            }
            _ => p,
        }
    }
}

impl Bead {
    /// The in-plane unit normals of its free sides, the first side's first.
    fn free_sides(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        [self.side, -self.side]
            .into_iter()
            .enumerate()
            .filter(|(k, _)| self.free & (1 << k) != 0)
            .map(|(_, n)| n)
    }
}

/// One support layer: its beads, its build direction, and a grid of its beads.
///
/// The grid is two-dimensional, in the layer's plane: a bead is filed under every cell of the
/// bounding box of its ends projected along `normal` onto the plane (coordinates `u`, `v`), so
/// a query looks at the few cells of a square instead of a cube's (the layer is flat; a
/// projection never moves two points apart, so the beads within `r` of a point are always
/// among those the square's cells hold). The grid is dense over the beads' extent, its cells
/// [`GRID_CELL_MM`] wide, or wider where that would make more than [`MAX_GRID_CELLS_PER_BEAD`]
/// cells per bead; the cells only narrow down the candidates, whose distances are then measured, so
/// their size changes the work and never the answer.
struct Layer {
    normal: Vector3<f64>,
    beads: Vec<Bead>,
    /// In-plane unit axes (⊥ `normal` and each other) of the grid.
    u: Vector3<f64>,
    v: Vector3<f64>,
    grid: Grid,
}

/// A square of grid cells: (lowest, highest) cell coordinates.
type Square = ([i64; 2], [i64; 2]);

/// A dense grid of bead indices over a rectangle of the plane: cell (x, y) is
/// `items[start[k]..start[k + 1]]`, k = (x − x0) + w (y − y0), beads in index order.
struct Grid {
    cell: f64,
    x0: i64,
    y0: i64,
    w: i64,
    h: i64,
    start: Vec<u32>,
    items: Vec<u32>,
}

/// The cube a bead's size is counted in for [`MAX_CELLS_PER_BEAD`], mm.
const CELL_MM: f64 = 1.0;

/// A layer's grid cells are this wide, mm (unless the layer spreads far, see [`Grid::sized`]):
/// about a bead's length and the neighbour probes' reach (0.24 mm at a 0.4 mm path), so a
/// probe looks at 1-4 cells of a few beads each. 1 mm cells held the beads of 2-3 perimeters
/// side by side, 10-40 candidates per query.
const GRID_CELL_MM: f64 = 0.5;

/// [`Layer::nearest_like`] looks this many support layer heights near first (the bead below
/// is a layer's thickness away, 0.5-1.5 layer heights where the layers tilt), then this many
/// times farther, then as far as asked.
const FIRST_REACH_LAYERS: f64 = 1.25;
const SECOND_REACH_FACTOR: f64 = 4.0;

/// At most this many cells per bead (plus 4096) in a layer's grid: a layer whose beads spread
/// far (a hand-edited move across the machine) gets wider cells instead of a huge grid.
const MAX_GRID_CELLS_PER_BEAD: f64 = 16.0;

/// A bead whose (axis-aligned, table frame) bounding box spans more `CELL_MM` cells than
/// this is not compared.
const MAX_CELLS_PER_BEAD: f64 = 1e5;

fn cell(p: &Point3<f64>) -> [i64; 3] {
    [
        floor_i64(p.x / CELL_MM),
        floor_i64(p.y / CELL_MM),
        floor_i64(p.z / CELL_MM),
    ]
}

impl Grid {
    /// An empty grid over the rectangle from `lo` of extent `ext` (in the plane's `u`, `v`) for
    /// `beads` beads: cells [`GRID_CELL_MM`] wide, or wider where that would make more than
    /// [`MAX_GRID_CELLS_PER_BEAD`] cells per bead (plus 4096).
    fn sized(lo: [f64; 2], ext: [f64; 2], beads: usize) -> Grid {
        let most = MAX_GRID_CELLS_PER_BEAD * beads as f64 + 4096.0;
        let mut cell = GRID_CELL_MM;
        if (ext[0] / cell + 2.0) * (ext[1] / cell + 2.0) > most {
            cell = ((ext[0] + 2.0) * (ext[1] + 2.0) / most)
                .sqrt()
                .max(GRID_CELL_MM)
                * 1.01;
            while (ext[0] / cell + 2.0) * (ext[1] / cell + 2.0) > most {
                cell *= 1.5;
            }
        }
        let f = |x: f64| floor_i64(x / cell);
        let (x0, y0) = (f(lo[0]), f(lo[1]));
        Grid {
            cell,
            x0,
            y0,
            w: f(lo[0] + ext[0]).saturating_sub(x0).saturating_add(1),
            h: f(lo[1] + ext[1]).saturating_sub(y0).saturating_add(1),
            start: Vec::new(),
            items: Vec::new(),
        }
    }

    /// Files each (bead, square of cells within the grid) under the square's cells: a counting
    /// sort, so each cell holds its beads in the order given (index order).
    fn fill(&mut self, squares: &[(u32, Square)]) {
        let mut count = vec![0u32; (self.w * self.h) as usize + 1];
        for (_, (lo, hi)) in squares {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    count[self.index(x, y) + 1] += 1;
                }
            }
        }
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; *count.last().unwrap_or(&0) as usize];
        for (i, (lo, hi)) in squares {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let k = self.index(x, y);
                    items[fill[k] as usize] = *i;
                    fill[k] += 1;
                }
            }
        }
        self.start = count;
        self.items = items;
    }

    /// A square of cells (lowest, highest) cut to the grid (a square beside it is cut to its
    /// nearest edge cells; [`Layer::near`] tests for that first).
    fn clamped(&self, (lo, hi): Square) -> Square {
        let cut = |c: i64, k: usize| {
            let (o, n) = if k == 0 {
                (self.x0, self.w)
            } else {
                (self.y0, self.h)
            };
            c.clamp(o, o.saturating_add(n - 1))
        };
        (
            [cut(lo[0], 0), cut(lo[1], 1)],
            [cut(hi[0], 0), cut(hi[1], 1)],
        )
    }

    /// The index of cell (x, y) of the grid.
    fn index(&self, x: i64, y: i64) -> usize {
        ((x - self.x0) + self.w * (y - self.y0)) as usize
    }
}

/// Two unit vectors perpendicular to `n` and to each other (any, for a grid's axes).
fn plane_axes(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let pick = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n
        .cross(&pick)
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::x);
    let v = n.cross(&u).try_normalize(1e-12).unwrap_or_else(Vector3::y);
    (u, v)
}

impl Layer {
    fn new(normal: Vector3<f64>, beads: Vec<Bead>) -> Layer {
        let (u, v) = plane_axes(&normal);
        let kept: Vec<usize> = (0..beads.len())
            .filter(|&i| {
                let s = &beads[i];
                // a bead's box spans at most extent / CELL_MM + 2 cells per axis: a short
                // bead is kept without counting them
                let ext = (s.b - s.a).abs();
                if ext.iter().map(|e| e / CELL_MM + 2.0).product::<f64>()
                    <= 0.5 * MAX_CELLS_PER_BEAD
                {
                    return true;
                }
                let (lo, hi) = (cell(&s.a.inf(&s.b)), cell(&s.a.sup(&s.b)));
                let span = (0..3).map(|k| hi[k].saturating_sub(lo[k]).saturating_add(1) as f64);
                // not a perimeter's bead (a hand-edited move across the machine): left out of
                // the comparison rather than spread over millions of cells
                span.product::<f64>() <= MAX_CELLS_PER_BEAD
            })
            .collect();
        // the kept beads' extent in the plane, and the cell size that covers it
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &i in &kept {
            for p in [&beads[i].a, &beads[i].b] {
                let q = [u.dot(&p.coords), v.dot(&p.coords)];
                for k in 0..2 {
                    if q[k].is_finite() {
                        lo[k] = lo[k].min(q[k]);
                        hi[k] = hi[k].max(q[k]);
                    }
                }
            }
        }
        let ext = if lo[0] <= hi[0] && lo[1] <= hi[1] {
            [hi[0] - lo[0], hi[1] - lo[1]]
        } else {
            lo = [0.0; 2];
            [0.0; 2]
        };
        let mut grid = Grid::sized(lo, ext, kept.len());
        let squares: Vec<_> = kept
            .iter()
            .map(|&i| {
                let sq = Self::square(grid.cell, &u, &v, &beads[i].a, &beads[i].b, 0.0);
                (i as u32, grid.clamped(sq))
            })
            .collect();
        grid.fill(&squares);
        Layer {
            normal,
            beads,
            u,
            v,
            grid,
        }
    }

    /// The in-plane cells (lowest, highest) of cell size `cell` of the bounding box of `a` and
    /// `b` projected onto the plane, grown by `r`.
    fn square(
        cell: f64,
        u: &Vector3<f64>,
        v: &Vector3<f64>,
        a: &Point3<f64>,
        b: &Point3<f64>,
        r: f64,
    ) -> ([i64; 2], [i64; 2]) {
        let (ua, ub) = (u.dot(&a.coords), u.dot(&b.coords));
        let (va, vb) = (v.dot(&a.coords), v.dot(&b.coords));
        let f = |x: f64| floor_i64(x / cell);
        (
            [f(ua.min(ub) - r), f(va.min(vb) - r)],
            [f(ua.max(ub) + r), f(va.max(vb) + r)],
        )
    }

    /// Calls `f` with every bead whose cells lie within `r` of `p` (every bead within `r` is
    /// one), a bead as often as it has such cells, in no particular order, until `f` returns
    /// true (then true). The measures take the nearest (ties by index) or ask whether any is
    /// near: repeats change neither, so none are filtered out.
    fn each_near(&self, p: &Point3<f64>, r: f64, mut f: impl FnMut(usize) -> bool) -> bool {
        let g = &self.grid;
        let (lo, hi) = Self::square(g.cell, &self.u, &self.v, p, p, r);
        if hi[0] < g.x0
            || hi[1] < g.y0
            || lo[0] >= g.x0.saturating_add(g.w)
            || lo[1] >= g.y0.saturating_add(g.h)
        {
            return false;
        }
        let (lo, hi) = g.clamped((lo, hi));
        for y in lo[1]..=hi[1] {
            let row = g.index(lo[0], y)..=g.index(hi[0], y);
            let (a, b) = (g.start[*row.start()], g.start[*row.end() + 1]);
            for &i in &g.items[a as usize..b as usize] {
                if f(i as usize) {
                    return true;
                }
            }
        }
        false
    }

    /// Marks the free sides of every bead (see the module docs).
    fn find_free_sides(&mut self, path_width: f64) {
        let reach = NEIGHBOUR_REACH * path_width;
        let mut all = Vec::with_capacity(self.beads.len());
        for s in &self.beads {
            let mut free = (0u8, Vector3::zeros());
            if let Some(nu) = self.normal.cross(&(s.b - s.a)).try_normalize(1e-12) {
                free.1 = nu;
                let mid = s.a + 0.5 * (s.b - s.a);
                for (k, side) in [nu, -nu].into_iter().enumerate() {
                    let probe = mid + side * path_width;
                    let taken = self.each_near(&probe, reach, |j| {
                        let o = &self.beads[j];
                        (closest_on_segment(&probe, &o.a, &o.b) - probe).norm() < reach
                    });
                    if !taken {
                        free.0 |= 1 << k;
                    }
                }
            }
            all.push(free);
        }
        for (s, (free, side)) in self.beads.iter_mut().zip(all) {
            s.free = free;
            s.side = side;
        }
    }

    /// Marks the beads that continue their neighbours in their perimeter within [`LIKE_DEG`]
    /// (a perimeter: a run of beads each starting where the one before ended, closed when the
    /// last ends where the first starts).
    fn find_smooth(&mut self) {
        let n = self.beads.len();
        let joined = |a: &Bead, b: &Bead| (b.a - a.b).norm() < 1e-6;
        let dir = |s: &Bead| s.dir;
        let like = LIKE_DEG.to_radians().cos();
        let normal = self.normal;
        // the signed curvature (about the normal, positive turning left) of the circle
        // through bead i's start, its end (bead j's start) and bead j's end: the Menger
        // curvature 2 n · (u × w) / (|u| |w| |u + w|) of the chords u, w, exact for a circle's
        let kappa_at = |i: &Bead, j: &Bead| -> f64 {
            let (u, w) = (i.b - i.a, j.b - j.a);
            let den = u.norm() * w.norm() * (u + w).norm();
            if den > 0.0 {
                2.0 * normal.dot(&u.cross(&w)) / den
            } else {
                0.0
            }
        };
        let mut start = 0;
        while start < n {
            let mut end = start;
            while end + 1 < n && joined(&self.beads[end], &self.beads[end + 1]) {
                end += 1;
            }
            let closed = end > start && joined(&self.beads[end], &self.beads[start]);
            for i in start..=end {
                let prev = if i > start {
                    Some(i - 1)
                } else {
                    closed.then_some(end)
                };
                let next = if i < end {
                    Some(i + 1)
                } else {
                    closed.then_some(start)
                };
                let smooth = match (prev, next, dir(&self.beads[i])) {
                    (Some(p), Some(q), Some(d)) => [p, q]
                        .iter()
                        .all(|&j| dir(&self.beads[j]).is_some_and(|e| e.dot(&d) >= like)),
                    _ => false,
                };
                let kappa = match (smooth, prev, next) {
                    (true, Some(p), Some(q)) => {
                        let b = &self.beads;
                        0.5 * (kappa_at(&b[p], &b[i]) + kappa_at(&b[i], &b[q]))
                    }
                    _ => 0.0,
                };
                self.beads[i].smooth = smooth;
                self.beads[i].kappa = kappa;
            }
            start = end + 1;
        }
    }

    /// The nearest point within `r` of `p` on a bead *like* the bead through `p` (unit
    /// direction `along`, free side `side`): a surface bead running the same way within
    /// [`LIKE_DEG`], its free side within [`LIKE_DEG`] of `side`, the point no more than
    /// `slip` along the bead from `p` (so a perimeter is compared with the stretch of
    /// perimeter behind it, not with a corner or the end of another one beside it). Of equally
    /// near points, the one on the bead of the lowest index.
    ///
    /// Searched within `first` (mm) first, then [`SECOND_REACH_FACTOR`] times farther, then
    /// within `r`, each only when nothing is found nearer: a like bead within a reach is
    /// nearer than every like bead beyond it, and every like bead as near is within it too, so
    /// the first search that finds one has the whole search's answer.
    fn nearest_like(
        &self,
        p: &Point3<f64>,
        along: &Vector3<f64>,
        side: &Vector3<f64>,
        (first, r): (f64, f64),
        slip: f64,
    ) -> Option<Point3<f64>> {
        for reach in [first, SECOND_REACH_FACTOR * first] {
            if reach >= r {
                break;
            }
            let found = self.nearest_like_within(p, along, side, reach, slip);
            if found.is_some() {
                return found;
            }
        }
        self.nearest_like_within(p, along, side, r, slip)
    }

    /// [`Layer::nearest_like`] searched within `r` at once.
    fn nearest_like_within(
        &self,
        p: &Point3<f64>,
        along: &Vector3<f64>,
        side: &Vector3<f64>,
        r: f64,
        slip: f64,
    ) -> Option<Point3<f64>> {
        let like = LIKE_DEG.to_radians().cos();
        let mut best: Option<(f64, usize, Point3<f64>)> = None;
        // (a bead met twice is taken at most once: the same distance and index)
        self.each_near(p, r, |j| {
            let o = &self.beads[j];
            if !o.free_sides().any(|f| f.dot(side) >= like) {
                return false;
            }
            let Some(e) = o.dir else {
                return false;
            };
            if e.dot(along).abs() < like {
                return false;
            }
            let q = closest_on_segment(p, &o.a, &o.b);
            if (q - p).dot(along).abs() > slip {
                return false;
            }
            let d = (q - p).norm();
            if d <= r && best.is_none_or(|(bd, bj, _)| d < bd || (d == bd && j < bj)) {
                best = Some((d, j, q));
            }
            false
        });
        // the nearest chord point, moved onto the curve through that perimeter's vertices
        best.map(|(_, j, q)| {
            let o = &self.beads[j];
            let chord = o.b - o.a;
            let l2 = chord.norm_squared();
            let t = if l2 > 0.0 {
                ((q - o.a).dot(&chord) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            o.on_curve(&self.normal, t)
        })
    }
}

/// The support layers of a replay in order: the runs of extruding moves under one `;LAYER:`
/// number of the support phase, tips and build direction in the table frame, each handed to
/// `each` once it is complete (its free sides and smooth beads found), so only the layers the
/// caller keeps are in memory at once (the G-code measure compares each with the one below:
/// two of them, instead of every layer's beads and grid, 35 MB of a 50k straight job).
fn support_layers(replay: &Replay, kin: &Kinematics, path_width: f64, mut each: impl FnMut(Layer)) {
    let mut finish = |n: Vector3<f64>, beads: Vec<Bead>| {
        let mut l = Layer::new(n, beads);
        l.find_free_sides(path_width);
        l.find_smooth();
        each(l);
    };
    let mut current: Option<(u32, Vector3<f64>, Vec<Bead>)> = None;
    let mut poses = crate::kinematics::PoseCache::default();
    for m in &replay.moves {
        if m.phase != Phase::Support || m.kind != ReplayKind::Extrude || m.xyz_length() <= 0.0 {
            continue;
        }
        let Some(layer) = m.layer else { continue };
        let (a, c) = (m.to.a, m.to.c);
        let pose = poses.at(kin, a, c);
        let (pa, pb) = (
            kin.inverse_at(pose, &m.from.xyz()),
            kin.inverse_at(pose, &m.to.xyz()),
        );
        let bead = Bead {
            a: pa,
            b: pb,
            line: m.line,
            dir: (pb - pa).try_normalize(1e-12),
            free: 0,
            side: Vector3::zeros(),
            smooth: false,
            kappa: 0.0,
        };
        match &mut current {
            Some((l, _, beads)) if *l == layer => beads.push(bead),
            _ => {
                if let Some((_, n, beads)) = current.take() {
                    finish(n, beads);
                }
                let n = poses.at(kin, a, c).rotation.inverse() * Vector3::z();
                current = Some((layer, n, vec![bead]));
            }
        }
    }
    if let Some((_, n, beads)) = current {
        finish(n, beads);
    }
}

/// The G-code measure (see the module docs): pushes a `support_overhang` finding for every
/// surface tip whose lateral offset beyond the bead below exceeds the limit, and returns the
/// tips compared, those unmatched, and the worst overhang with its line.
fn gcode_overhang(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    f: &mut Findings,
) -> (usize, usize, f64, usize) {
    let pw = profile.process.path_width;
    let hs = profile.process.support_layer_height;
    let limit = profile.process.support_overhang;
    let tan_limit = limit.to_radians().tan();
    let reach = crate::slicing::SUPPORT_BAND[1] * hs * SEARCH_DEG.to_radians().tan() + pw;
    let first = FIRST_REACH_LAYERS * hs;
    let (mut tips, mut unmatched, mut worst, mut worst_line) = (0usize, 0usize, 0.0f64, 0usize);
    // each layer with the one below it, in order
    let mut last: Option<Layer> = None;
    support_layers(replay, kin, pw, |layer| {
        let Some(below) = last.replace(layer) else {
            return;
        };
        let Some(layer) = last.as_ref() else {
            return;
        };
        for s in layer.beads.iter().filter(|s| s.smooth) {
            for side in s.free_sides() {
                let side = &side;
                let p = s.on_curve(&layer.normal, 0.5);
                let Some(along) = s.dir else {
                    continue;
                };
                let Some(q) = below.nearest_like(&p, &along, side, (first, reach), 0.5 * pw) else {
                    unmatched += 1;
                    continue;
                };
                let d = p - q;
                let height = d.dot(&layer.normal);
                if height <= 0.0 {
                    // not above the layer below: support_gap's finding, not an overhang
                    continue;
                }
                tips += 1;
                let lateral = d.dot(side);
                let deg = lateral.atan2(height).to_degrees();
                if deg > worst {
                    worst = deg;
                    worst_line = s.line;
                }
                let allowed = height * tan_limit + LATERAL_TOL_MM;
                if lateral > allowed {
                    f.push(s.line, FindingKind::SupportOverhang, || {
                        format!(
                            "this support tip lies {lateral:.3} mm out beyond the wall's bead \
                             {height:.3} mm below it (the wall overhangs its layer by {deg:.1}°, \
                             more than {limit}° = process.support_overhang, {allowed:.3} mm \
                             with {LATERAL_TOL_MM} mm tolerance): it would be laid into the \
                             air; re-slice the model with this profile, or print the support \
                             in tilted layers (a smaller process.support_overhang starts them \
                             earlier)"
                        )
                    });
                }
            }
        }
    });
    (tips, unmatched, worst, worst_line)
}

/// The model as the deviation measure already queried it: its distance structure, its wall,
/// the extruding tips and their nearest surface points ([`super::extruding_tips`],
/// [`nearest_all`]). The model measure reuses those answers instead of querying again.
pub(super) struct Queried<'a> {
    pub(super) md: &'a MeshDistance,
    pub(super) tips: &'a Tips,
    pub(super) nearest: &'a [Option<Nearest>],
    /// The model's wall: `md` without the end faces ([`wall_of`]); `None` when the end faces
    /// cannot be found (then the wall cannot be told from them).
    pub(super) wall: Option<&'a Subset>,
    /// The wall's nearest point to every tip whose nearest point of the model lies off it,
    /// (tip, answer) in tip order ([`super::model::nearest_all`]).
    pub(super) wall_only: &'a [(usize, Option<Nearest>)],
}

impl Queried<'_> {
    /// The wall's point nearest tip `i`: the model's nearest when it lies on the wall (the
    /// nearest of all triangles is the nearest of the wall's), else the wall's own; `None`
    /// without a wall, for a standoff tip, or for an empty mesh.
    pub(super) fn wall_nearest(&self, i: usize) -> Option<Nearest> {
        let wall = self.wall?;
        let near = (*self.nearest.get(i)?)?;
        if wall.keeps(near.0) {
            return Some(near);
        }
        let k = self.wall_only.binary_search_by_key(&i, |x| x.0).ok()?;
        self.wall_only[k].1
    }
}

/// The model's wall, its [`MeshDistance`] without the end faces ([`MeshDistance::subset`], so
/// no second hierarchy is built): the surface the support's wall and the axial paths follow.
/// `None` when the end faces cannot be found.
pub(super) fn wall_of(model: super::ModelRef<'_>, md: &MeshDistance) -> Option<Subset> {
    let found;
    let ends: [&[usize]; 2] = match model.end_faces {
        Some(ends) => ends,
        None => {
            found = crate::mesh::end_faces_of(model.mesh).ok()?;
            [&found[0], &found[1]]
        }
    };
    let mut is_end = vec![false; model.mesh.faces.len()];
    for i in ends.iter().copied().flatten() {
        if let Some(e) = is_end.get_mut(*i) {
            *e = true;
        }
    }
    Some(md.subset(|face| !is_end.get(face).copied().unwrap_or(false)))
}

/// The model measure (see the module docs): `None` when the model's end faces cannot be found
/// (then the wall cannot be told from them); else the tips measured, the worst overhang and its
/// line.
///
/// The wall is the model's [`MeshDistance`] without the end faces ([`wall_of`]), so no second
/// hierarchy is built: a tip whose nearest point on the whole model already lies on the wall
/// keeps that answer (the nearest of all triangles is the nearest of the wall's); a tip nearest
/// an end face was searched again among the wall's triangles with the others
/// ([`Queried::wall_nearest`]). The normal is the wall's own (its rim vertices' normals sum the
/// wall's faces only).
fn model_overhang(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    model: &Queried,
    f: &mut Findings,
) -> Option<(usize, f64, usize)> {
    let md = model.md;
    let wall = model.wall?;
    let base_z = profile.process.standoff;
    let limit = profile.process.support_overhang;
    let (mut worst, mut worst_line) = (0.0f64, 0usize);
    let mut measured = 0usize;
    let mut poses = crate::kinematics::PoseCache::default();
    // every extruding support move above the base face, at its end tip
    for (i, m) in replay.moves.iter().enumerate() {
        if m.phase != Phase::Support || m.kind != ReplayKind::Extrude || m.xyz_length() <= 0.0 {
            continue;
        }
        let Some(&(tip, line, _)) = model
            .tips
            .end_of_move
            .get(i)
            .and_then(|&e| model.tips.tips.get(e))
        else {
            continue;
        };
        if tip.z <= base_z {
            continue;
        }
        measured += 1;
        let near = model.wall_nearest(model.tips.end_of_move[i]);
        let b = poses.at(kin, m.to.a, m.to.c).rotation.inverse() * Vector3::z();
        let Some(n) = near.and_then(|n| md.normal_at_in(wall, n)) else {
            continue;
        };
        let deg = b.dot(&n).abs().min(1.0).asin().to_degrees();
        if deg > worst {
            worst = deg;
            worst_line = line;
        }
        if deg > limit + MODEL_TOL_DEG {
            f.push(line, FindingKind::SupportOverhang, || {
                format!(
                    "the model's wall nearest this support tip leans {deg:.1}° off the layer's \
                     build direction, more than {limit}° = process.support_overhang (+ \
                     {MODEL_TOL_DEG}° tolerance): the support wall overhangs its layer; \
                     re-slice the model with this profile, or print the support in tilted \
                     layers (a smaller process.support_overhang starts them earlier)"
                )
            });
        }
    }
    Some((measured, worst, worst_line))
}

/// Both measures; `None` for G-code without support layers.
/// The G-code measure's result (tips compared, unmatched, worst overhang and its line) with its
/// findings; `None` for G-code without support layers (then there is no `support_overhang`).
pub(super) type GcodeMeasure = ((usize, usize, f64, usize), Findings);

/// The G-code measure ([`gcode_overhang`]) on its own, findings collected apart (`cap` per
/// kind): it needs the replay alone, so the check runs it on a thread of its own beside the
/// model's distance queries.
pub(super) fn gcode_measure(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    cap: usize,
) -> Option<GcodeMeasure> {
    let any = replay
        .moves
        .iter()
        .any(|m| m.phase == Phase::Support && m.kind == ReplayKind::Extrude && m.layer.is_some());
    if !any {
        return None;
    }
    let mut fg = Findings::new(cap);
    let r = gcode_overhang(replay, profile, kin, &mut fg);
    Some((r, fg))
}

/// Both measures, the G-code's given ([`gcode_measure`]); `None` for G-code without support
/// layers. The findings are appended G-code measure first, then the model's, as a sequential
/// run pushes them.
pub(super) fn support_overhang(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    model: Option<&Queried>,
    gcode: Option<GcodeMeasure>,
    f: &mut Findings,
) -> Option<SupportOverhang> {
    let ((tips, unmatched, worst_deg, worst_line), fg) = gcode?;
    let mut fm = Findings::new(f.cap);
    let by_model = model.and_then(|m| model_overhang(replay, profile, kin, m, &mut fm));
    f.append(fg);
    f.append(fm);
    Some(SupportOverhang {
        limit_deg: profile.process.support_overhang,
        tips,
        unmatched,
        worst_deg,
        worst_line,
        model_tips: by_model.map(|m| m.0),
        model_worst_deg: by_model.map(|m| m.1),
        model_worst_line: by_model.map(|m| m.2),
    })
}

#[cfg(test)]
mod grid_tests {
    use super::{closest_on_segment, Bead, Layer};
    use nalgebra::{Point3, Vector3};

    proptest::proptest! {
        #![proptest_config(crate::proptest_config(200))]
        /// A layer's grid finds every bead within `r` of a point, whether its cells are
        /// `CELL_MM` wide or widened by a bead far off (a hand-edited move), and stops when
        /// asked to.
        #[test]
        fn near_finds_every_bead_within_reach(
            seed in 0u64..u64::MAX, far in proptest::bool::ANY,
            nx in -1.0..1.0f64, ny in -1.0..1.0f64, nz in 0.2..1.0f64,
            px in -2.0..22.0f64, py in -2.0..22.0f64, r in 0.0..3.0f64,
        ) {
            let mut next = crate::unit_rng(seed);
            let normal = Vector3::new(nx, ny, nz).normalize();
            let mut beads = Vec::new();
            let bead = |a: Point3<f64>, b: Point3<f64>| Bead {
                a,
                b,
                line: 0,
                dir: (b - a).try_normalize(1e-12),
                free: 0,
                side: Vector3::zeros(),
                smooth: false,
                kappa: 0.0,
            };
            for _ in 0..300 {
                let a = Point3::new(20.0 * next(), 20.0 * next(), 20.0 * next());
                let d = Vector3::new(next() - 0.5, next() - 0.5, next() - 0.5) * 3.0;
                beads.push(bead(a, a + d));
            }
            if far {
                let a = Point3::new(5.0e4, -3.0e4, 10.0);
                beads.push(bead(a, a + Vector3::new(0.5, 0.0, 0.0)));
            }
            let layer = Layer::new(normal, beads);
            if far {
                proptest::prop_assert!(layer.grid.cell > 1.0, "cell {}", layer.grid.cell);
            }
            let p = Point3::new(px, py, 20.0 * next());
            let mut got = Vec::new();
            let stopped = layer.each_near(&p, r, |i| {
                got.push(i);
                false
            });
            proptest::prop_assert!(!stopped);
            // the first bead met stops it
            if let Some(&first) = got.first() {
                let mut seen = Vec::new();
                let stopped = layer.each_near(&p, r, |i| {
                    seen.push(i);
                    true
                });
                proptest::prop_assert!(stopped);
                proptest::prop_assert_eq!(seen, vec![first]);
            }
            got.sort_unstable();
            got.dedup();
            for (i, s) in layer.beads.iter().enumerate() {
                if (closest_on_segment(&p, &s.a, &s.b) - p).norm() <= r {
                    proptest::prop_assert!(got.binary_search(&i).is_ok(), "bead {} missed", i);
                }
            }
        }

        /// The staged search of `nearest_like` (a first reach, four times it, the whole reach)
        /// answers as one search within the whole reach does, whatever the first reach.
        #[test]
        fn nearest_like_first_reach_changes_nothing(
            seed in 0u64..u64::MAX, px in 0.0..20.0f64, py in 0.0..20.0f64,
            ax in -1.0..1.0f64, ay in -1.0..1.0f64, side_sign in proptest::bool::ANY,
            r in 0.2..4.0f64, slip in 0.1..1.0f64, first in 0.05..2.0f64, n in 5..400usize,
        ) {
            let mut next = crate::unit_rng(seed);
            // short beads in a 20 × 20 mm layer, z = 0, mostly along ±x or ±y, sparse or dense
            let mut beads = Vec::new();
            for _ in 0..n {
                let a = Point3::new(20.0 * next(), 20.0 * next(), 0.0);
                let t = std::f64::consts::FRAC_PI_2 * (4.0 * next()).floor() + 0.3 * (next() - 0.5);
                let b = a + 0.8 * Vector3::new(t.cos(), t.sin(), 0.0);
                beads.push(Bead { a, b, line: 0, dir: (b - a).try_normalize(1e-12), free: 0, side: Vector3::zeros(), smooth: false, kappa: 0.0 });
            }
            let mut layer = Layer::new(Vector3::z(), beads);
            layer.find_free_sides(0.5);
            let Some(along) = Vector3::new(ax, ay, 0.0).try_normalize(1e-9) else {
                return Ok(());
            };
            let side = Vector3::z().cross(&along) * if side_sign { 1.0 } else { -1.0 };
            let p = Point3::new(px, py, 0.2);
            let two = layer.nearest_like(&p, &along, &side, (first, r), slip);
            let one = layer.nearest_like_within(&p, &along, &side, r, slip);
            proptest::prop_assert_eq!(two.map(|q| q.coords), one.map(|q| q.coords));
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::check::check_with;
    use crate::check::{CheckOptions, FindingKind};
    use crate::profile::Profile;
    use std::fmt::Write;

    /// A support of `layers` planar layers 0.2 mm thick, each a wall of two circular
    /// perimeters (radii 5 and 5 − `w`), the layer k's centre shifted by k·`drift` along X.
    fn drifting_wall(layers: usize, drift: f64, w: f64) -> String {
        polygon_wall(layers, drift, w, 180)
    }

    /// [`drifting_wall`] with each perimeter a polygon of `n` chords inscribed in its circle,
    /// every other layer's vertices turned by half a chord (the chords of one layer lie
    /// abreast of the vertices of the next, as a simplifier's fall).
    fn polygon_wall(layers: usize, drift: f64, w: f64, n: usize) -> String {
        let mut g = String::from("G21\nG90\nM83\n;PHASE:support\n");
        for k in 0..layers {
            let z = 0.2 * (k + 1) as f64;
            let _ = writeln!(g, ";LAYER:support {k} z={z:.3}");
            let phase = 0.5 * (k % 2) as f64;
            for r in [5.0, 5.0 - w] {
                let at = |i: usize| {
                    let t = (i as f64 + phase) * std::f64::consts::TAU / n as f64;
                    (150.0 + k as f64 * drift + r * t.cos(), 150.0 + r * t.sin())
                };
                let (x, y) = at(0);
                let _ = writeln!(g, "G0 X{x:.3} Y{y:.3} Z{z:.3} F3000");
                for i in 1..=n {
                    let (x, y) = at(i % n);
                    let _ = writeln!(g, "G1 X{x:.3} Y{y:.3} E0.01 F1200");
                }
            }
        }
        g
    }

    fn run(text: &str) -> (usize, super::SupportOverhang) {
        let profile = Profile::embedded_default();
        let opts = CheckOptions {
            collisions: false,
            ..Default::default()
        };
        let r = check_with(text, &profile, None, &opts);
        let n = r
            .violations
            .iter()
            .filter(|f| f.kind == FindingKind::SupportOverhang)
            .count();
        (n, r.support_overhang.expect("support layers"))
    }

    #[test]
    fn a_drifting_wall_overhangs_by_the_drift() {
        let w = Profile::embedded_default().process.path_width;
        let limit = Profile::embedded_default().process.support_overhang;
        // a straight wall: nothing leans
        let (n, o) = run(&drifting_wall(8, 0.0, w));
        assert_eq!(n, 0);
        assert!(o.worst_deg < 0.5, "{}", o.worst_deg);
        // every surface bead on the outer side (outer perimeter, +X) and on the inner side
        // (inner perimeter, −X) is compared: 2 × 180 per layer above the first, less corners
        assert!(o.tips > 7 * 300, "{} tips", o.tips);
        for (drift, fires) in [(0.1, false), (0.15, false), (0.25, true), (0.4, true)] {
            let (n, o) = run(&drifting_wall(8, drift, w));
            let want = (drift / 0.2f64).atan().to_degrees();
            assert!(
                (o.worst_deg - want).abs() < 1.0,
                "drift {drift}: {:.2}° measured, {want:.2}°",
                o.worst_deg
            );
            assert_eq!(
                n > 0,
                fires,
                "drift {drift} ({want:.1}° against {limit}°): {n}"
            );
        }
    }

    /// Coarse perimeters whose chords fall differently from layer to layer: the sagitta (up to
    /// 0.025 mm here, 7° over a 0.2 mm layer compared chord with chord) is no overhang, and a
    /// drift still reads as its angle.
    #[test]
    fn coarse_chords_are_measured_as_the_curve_they_follow() {
        let w = Profile::embedded_default().process.path_width;
        for n in [32usize, 45, 90] {
            let sagitta = 5.0 * (1.0 - (std::f64::consts::PI / n as f64).cos());
            let (count, o) = run(&polygon_wall(8, 0.0, w, n));
            assert_eq!(count, 0, "{n} chords (sagitta {sagitta:.4} mm)");
            assert!(
                o.worst_deg < 0.5,
                "{n} chords (sagitta {sagitta:.4} mm): {:.2}°",
                o.worst_deg
            );
            assert!(o.tips > 7 * (2 * n - 8), "{n} chords: {} tips", o.tips);
            for drift in [0.1, 0.25] {
                let (_, o) = run(&polygon_wall(8, drift, w, n));
                let want = (drift / 0.2f64).atan().to_degrees();
                assert!(
                    (o.worst_deg - want).abs() < 1.0,
                    "{n} chords, drift {drift}: {:.2}° measured, {want:.2}°",
                    o.worst_deg
                );
            }
        }
    }
}
