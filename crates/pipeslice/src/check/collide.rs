//! The collision model (see the module docs of [`super`]): the head's solids in the tip frame,
//! the deposited material in a two-level grid, and the sweep of every move against both and the
//! table disc.

#[allow(unused_imports)]
use super::*;

// ---------------------------------------------------------------------------------------------
// Head geometry

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Solid {
    Cone,
    Block,
    Carriage,
}

impl Solid {
    pub(super) fn name(self) -> &'static str {
        match self {
            Solid::Cone => "nozzle cone",
            Solid::Block => "heater block",
            Solid::Carriage => "carriage",
        }
    }
}

/// A convex solid: which part of the head, vertices, edges (tip frame).
pub(super) type Polytope = (Solid, Vec<Vector3<f64>>, Vec<(usize, usize)>);

/// The head in the tip frame, its solids grown for the check.
pub(super) struct HeadGeom {
    pub(super) head: crate::profile::Head,
    /// Growth of every solid (half a bead width), mm.
    pub(super) grow: f64,
    /// Growth of the nozzle cone: half the width of the bead's flat top, (w − h)/2, mm.
    pub(super) grow_cone: f64,
    /// Material must be more than this above the tip plane, mm.
    pub(super) above: f64,
    /// [`HeadGeom::bbox`] of the cone, the block and the carriage, computed once
    /// ([`HeadGeom::contains`] reads one at every test).
    boxes: [(Vector3<f64>, Vector3<f64>); 3],
}

impl HeadGeom {
    pub(super) fn from_profile(p: &Profile) -> HeadGeom {
        let mut geom = HeadGeom {
            head: p.head.clone(),
            grow: 0.5 * p.process.path_width,
            grow_cone: 0.5
                * (p.process.path_width
                    - p.process.layer_height.min(p.process.support_layer_height))
                .max(0.0),
            above: p.process.layer_height.max(p.process.support_layer_height),
            boxes: [(Vector3::zeros(), Vector3::zeros()); 3],
        };
        geom.boxes = [Solid::Cone, Solid::Block, Solid::Carriage].map(|s| geom.solid_box(s));
        geom
    }

    /// Bounding box of a solid (grown, above the tip plane), tip frame.
    pub(super) fn bbox(&self, s: Solid) -> (Vector3<f64>, Vector3<f64>) {
        self.boxes[match s {
            Solid::Cone => 0,
            Solid::Block => 1,
            Solid::Carriage => 2,
        }]
    }

    /// [`HeadGeom::bbox`] as computed from the head's dimensions.
    fn solid_box(&self, s: Solid) -> (Vector3<f64>, Vector3<f64>) {
        let g = self.grow;
        let h = &self.head;
        let (hx, hy, z0, z1) = match s {
            Solid::Cone => {
                let r = 0.5 * h.nozzle_tip_diameter.max(h.nozzle_diameter) + g;
                (r, r, 0.0, h.nozzle_length)
            }
            Solid::Block => {
                let (z0, z1) = h.block_z();
                (
                    0.5 * h.heater_block[0] + g,
                    0.5 * h.heater_block[1] + g,
                    z0 - g,
                    z1,
                )
            }
            Solid::Carriage => {
                let (z0, z1) = h.carriage_z();
                (
                    0.5 * h.carriage[0] + g,
                    0.5 * h.carriage[1] + g,
                    z0 - g,
                    z1 + g,
                )
            }
        };
        (
            Vector3::new(-hx, -hy, z0.max(self.above)),
            Vector3::new(hx, hy, z1.max(self.above)),
        )
    }

    /// Whether a tip-frame point is inside a (grown) solid and above the tip plane.
    pub(super) fn contains(&self, s: Solid, q: &Vector3<f64>) -> bool {
        if q.z <= self.above {
            return false;
        }
        let (lo, hi) = self.bbox(s);
        if q.x < lo.x || q.x > hi.x || q.y < lo.y || q.y > hi.y || q.z < lo.z || q.z > hi.z {
            return false;
        }
        match s {
            Solid::Cone => {
                let r = self.head.cone_radius_at(q.z) + self.grow_cone;
                q.x * q.x + q.y * q.y <= r * r
            }
            _ => true,
        }
    }

    /// The (grown) nozzle cone's box cut into [`CONE_SLICES`] stacked boxes, each as wide as
    /// the cone at its widest within it (its top; capped at the box's width), 1e-6 mm more:
    /// every point the cone contains lies in one of them. A query per slice prunes far more
    /// than one over the whole box, whose lower corners reach far outside the cone.
    pub(super) fn cone_slices(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        let (lo, hi) = self.bbox(Solid::Cone);
        (0..CONE_SLICES)
            .map(|k| {
                let z0 = lo.z + (hi.z - lo.z) * k as f64 / CONE_SLICES as f64;
                let z1 = if k + 1 == CONE_SLICES {
                    hi.z
                } else {
                    lo.z + (hi.z - lo.z) * (k + 1) as f64 / CONE_SLICES as f64
                };
                // the cone's radius is linear in height: its widest in the slice is at an end
                // (the top, unless a profile's cone narrows upwards)
                let widest = self
                    .head
                    .cone_radius_at(z0)
                    .max(self.head.cone_radius_at(z1));
                let r = (widest + self.grow_cone).min(hi.x.min(hi.y)) + 1e-6;
                (
                    Vector3::new(-r, -r, z0 - 1e-6),
                    Vector3::new(r, r, z1 + 1e-6),
                )
            })
            .collect()
    }

    /// The solids as convex polytopes (vertices, edges), tip frame, not grown: for the table.
    pub(super) fn polytopes(&self) -> Vec<Polytope> {
        let n = 16;
        let k = 1.0 / (std::f64::consts::PI / n as f64).cos();
        let mut cone = Vec::with_capacity(2 * n);
        let h = &self.head;
        let len = h.nozzle_length;
        for (z, r) in [
            (0.0, h.cone_radius_at(0.0) * k),
            (len, h.cone_radius_at(len) * k),
        ] {
            for i in 0..n {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                cone.push(Vector3::new(r * t.cos(), r * t.sin(), z));
            }
        }
        let prism_edges = |n: usize| {
            let mut e = Vec::new();
            for i in 0..n {
                e.push((i, (i + 1) % n));
                e.push((n + i, n + (i + 1) % n));
                e.push((i, n + i));
            }
            e
        };
        let bx = |s: [f64; 3], z0: f64| {
            let (hx, hy) = (0.5 * s[0], 0.5 * s[1]);
            let mut v = Vec::new();
            for z in [z0, z0 + s[2]] {
                for (x, y) in [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)] {
                    v.push(Vector3::new(x, y, z));
                }
            }
            v
        };
        vec![
            (Solid::Cone, cone, prism_edges(n)),
            (
                Solid::Block,
                bx(h.heater_block, h.block_z().0),
                prism_edges(4),
            ),
            (
                Solid::Carriage,
                bx(h.carriage, h.carriage_z().0),
                prism_edges(4),
            ),
        ]
    }
}

/// Slices of the nozzle cone's box ([`HeadGeom::cone_slices`]).
pub(super) const CONE_SLICES: usize = 3;

// ---------------------------------------------------------------------------------------------
// Material store: a two-level grid in the part frame.

pub(super) const COARSE: usize = 4;

/// The bits of the cells of a coarse cell (bit x + 4 y + 16 z for its cell (x, y, z), so bits
/// in ascending order are the cells in z, y, x order) that lie in the ranges `x`, `y`, `z`
/// (cell coordinates within the coarse cell, each in 0..4).
fn cell_bits(x: [usize; 2], y: [usize; 2], z: [usize; 2]) -> u64 {
    let row = ((1u64 << (x[1] + 1)) - 1) & !((1u64 << x[0]) - 1);
    let plane = (y[0]..=y[1]).fold(0u64, |m, y| m | row << (COARSE * y));
    (z[0]..=z[1]).fold(0u64, |m, z| m | plane << (COARSE * COARSE * z))
}

/// Samples per run: consecutive samples of one cell (a short stretch of one path) share a
/// bounding box, so a query skips a run of beads lying beside or below the tip without testing
/// each sample.
pub(super) const RUN: usize = 8;

/// Runs per block: consecutive runs of one cell (usually neighbouring paths of one layer) share
/// a bounding box too, so a query skips a block of runs below the tip with one test.
pub(super) const BLOCK: usize = 8;

pub(super) struct Material {
    pub(super) origin: Vector3<f64>,
    pub(super) cell: f64,
    pub(super) dims: [usize; 3],
    pub(super) cdims: [usize; 3],
    pub(super) pts: Vec<Vector3<f64>>,
    pub(super) path: Vec<u32>,
    pub(super) s: Vec<f64>,
    pub(super) line: Vec<usize>,
    /// Per cell, its runs in order ([`Run`]). A run is up to [`RUN`] consecutive samples
    /// (indices n, n+1, …), so the runs are the cell's samples in insertion order.
    pub(super) runs: Vec<Vec<Run>>,
    /// Per cell, its blocks in order ([`Block`]). A block is up to [`BLOCK`] consecutive runs.
    pub(super) blocks: Vec<Vec<Block>>,
    pub(super) bounds: Vec<[f64; 6]>,
    /// Per cell, the [`Slab`] of its samples.
    pub(super) slabs: Vec<Slab>,
    pub(super) cbounds: Vec<[f64; 6]>,
    /// Per coarse cell, the [`Slab`] of its samples.
    pub(super) cslabs: Vec<Slab>,
    pub(super) ccount: Vec<u32>,
    /// Per coarse cell, its cells that hold samples ([`cell_bits`]' numbering).
    pub(super) cocc: Vec<u64>,
    /// Bounds of all samples: a query whose box's floor they cannot reach looks at no cell.
    pub(super) all: [f64; 6],
}

pub(super) const EMPTY_BOUNDS: [f64; 6] = [
    f64::INFINITY,
    f64::INFINITY,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
];

/// Grows bounds (lo x y z, hi x y z) to hold `p`, a point whose coordinates are numbers (the
/// sweep inserts no other): one `minsd`/`maxsd` per coordinate, the values `f64::min` and
/// `f64::max` give.
#[inline]
pub(super) fn grow_bounds(b: &mut [f64; 6], p: &Vector3<f64>) {
    for k in 0..3 {
        b[k] = pipeslice_geom::fmin(p[k], b[k]);
        b[k + 3] = pipeslice_geom::fmax(p[k], b[k + 3]);
    }
}

/// A group's [`pipeslice_geom::slab::Slab`]: how high its samples reach along the nozzle axis
/// its first was laid down with, which bounds their height along a nearby axis far more
/// tightly than the corner of their tilted box.
pub(super) use pipeslice_geom::slab::{grow_slab, Slab, EMPTY_SLAB};

/// A run of a cell's samples: (first sample, sample count, bounds of its samples, their
/// [`Slab`]).
pub(super) type Run = (u32, u32, [f64; 6], Slab);

/// A block of a cell's runs: (end in the cell's runs, bounds of its samples, their [`Slab`]).
pub(super) type Block = (u32, [f64; 6], Slab);

/// Whether the samples of a group with box `bb` and [`Slab`] `s` may reach `floor` along the
/// unit `u` ([`pipeslice_geom::slab::slab_top`]; false only when none does, by the caller's
/// margin on `floor`, far above the rounding of either side).
#[inline]
pub(super) fn slab_reaches(u: &Vector3<f64>, floor: f64, bb: &[f64; 6], s: &Slab) -> bool {
    pipeslice_geom::slab::slab_top(s, u, [bb[0], bb[1], bb[2]], [bb[3], bb[4], bb[5]]) >= floor
}

impl Material {
    pub(super) fn new(lo: Vector3<f64>, hi: Vector3<f64>) -> Material {
        let ext = hi - lo;
        let max_cells = 3.0e6;
        let mut cell = 2.0f64;
        let vol = (ext.x + 3.0 * cell) * (ext.y + 3.0 * cell) * (ext.z + 3.0 * cell);
        if vol / cell.powi(3) > max_cells {
            cell = (vol / max_cells).cbrt() * 1.01;
        }
        let origin = lo - Vector3::repeat(cell);
        let mut dims = [0usize; 3];
        let mut cdims = [0usize; 3];
        for k in 0..3 {
            let n = ((ext[k] + 2.0 * cell) / cell).ceil().max(1.0) as usize;
            // round up to a multiple of COARSE
            dims[k] = n.div_ceil(COARSE) * COARSE;
            cdims[k] = dims[k] / COARSE;
        }
        let nc = dims[0] * dims[1] * dims[2];
        let ncc = cdims[0] * cdims[1] * cdims[2];
        Material {
            origin,
            cell,
            dims,
            cdims,
            pts: Vec::new(),
            path: Vec::new(),
            s: Vec::new(),
            line: Vec::new(),
            runs: vec![Vec::new(); nc],
            blocks: vec![Vec::new(); nc],
            bounds: vec![EMPTY_BOUNDS; nc],
            slabs: vec![EMPTY_SLAB; nc],
            cbounds: vec![EMPTY_BOUNDS; ncc],
            cslabs: vec![EMPTY_SLAB; ncc],
            ccount: vec![0; ncc],
            cocc: vec![0; ncc],
            all: EMPTY_BOUNDS,
        }
    }

    pub(super) fn cell_of(&self, p: &Vector3<f64>) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let v = (p[k] - self.origin[k]) / self.cell;
            c[k] = if v.is_finite() {
                (pipeslice_geom::grid::floor_i64(v).max(0) as usize).min(self.dims[k] - 1)
            } else {
                0
            };
        }
        c
    }

    /// Adds sample `p` of path `path`, `s` mm along the program's extrusion, from G-code line
    /// `line`, laid down with the nozzle along the unit part-frame direction `up` (its
    /// [`Slab`]s'; any unit direction gives a sound bound, this one a tight one).
    pub(super) fn insert(
        &mut self,
        p: Vector3<f64>,
        up: &Vector3<f64>,
        path: u32,
        s: f64,
        line: usize,
    ) {
        let c = self.cell_of(&p);
        let i = c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2]);
        let ci = c[0] / COARSE + self.cdims[0] * (c[1] / COARSE + self.cdims[1] * (c[2] / COARSE));
        let idx = self.pts.len() as u32;
        self.pts.push(p);
        self.path.push(path);
        self.s.push(s);
        self.line.push(line);
        let runs = &mut self.runs[i];
        // the cell's last sample is the one before: its run goes on unless it is full
        let extend = runs
            .last()
            .is_some_and(|run| run.0 + run.1 == idx && (run.1 as usize) < RUN);
        match runs.last_mut() {
            Some(run) if extend => {
                run.1 += 1;
                grow_bounds(&mut run.2, &p);
                grow_slab(&mut run.3, &p, up);
            }
            _ => {
                let mut b = EMPTY_BOUNDS;
                grow_bounds(&mut b, &p);
                let mut sl = EMPTY_SLAB;
                grow_slab(&mut sl, &p, up);
                runs.push((idx, 1, b, sl));
                let blocks = &mut self.blocks[i];
                let block_start = blocks
                    .len()
                    .checked_sub(2)
                    .map_or(0, |k| blocks[k].0 as usize);
                match blocks.last_mut() {
                    Some(block) if runs.len() - 1 - block_start < BLOCK => block.0 += 1,
                    _ => blocks.push((runs.len() as u32, EMPTY_BOUNDS, EMPTY_SLAB)),
                }
            }
        }
        if let Some(block) = self.blocks[i].last_mut() {
            grow_bounds(&mut block.1, &p);
            grow_slab(&mut block.2, &p, up);
        }
        grow_bounds(&mut self.bounds[i], &p);
        grow_slab(&mut self.slabs[i], &p, up);
        grow_bounds(&mut self.cbounds[ci], &p);
        grow_slab(&mut self.cslabs[ci], &p, up);
        grow_bounds(&mut self.all, &p);
        self.ccount[ci] += 1;
        self.cocc[ci] |=
            1u64 << (c[0] % COARSE + COARSE * (c[1] % COARSE + COARSE * (c[2] % COARSE)));
    }

    /// Sample `pi` in the tip frame of a head at part-frame tip `tp` with rotation `r`: the
    /// one expression [`Material::query`] and the sweep's runs test, so the same bits.
    #[inline]
    pub(super) fn tip_frame(&self, pi: usize, r: &Matrix3<f64>, tp: &Vector3<f64>) -> Vector3<f64> {
        r * (self.pts[pi] - tp)
    }

    /// First sample passing `test` (which must only pass samples inside the tip-frame box
    /// [lo, hi]), with the head at part-frame tip `tp` and rotation `r` (part → machine
    /// directions). Samples are visited coarse cell by coarse cell, cell by cell (z, y, x) and in
    /// insertion order within a cell; cells and runs whose bounds cannot reach the box are
    /// skipped (conservatively: a run's test has a margin far above rounding, so a sample
    /// `test` would pass is never skipped), and all of them at once when the bounds of all
    /// samples cannot reach the box's floor (the usual case for the heater block and the
    /// carriage, high above the tip).
    pub(super) fn query(
        &self,
        lo: &Vector3<f64>,
        hi: &Vector3<f64>,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
        mut test: impl FnMut(&Vector3<f64>, usize) -> bool,
    ) -> Option<usize> {
        if self.pts.is_empty() {
            return None;
        }
        let rabs = r.abs();
        // Whether bounds reach the box's floor (tip-frame z ≥ lo.z, the test that rejects the
        // beads beside and below the tip), with a margin of 1e-6 mm far above rounding: a
        // cheap first test before `overlaps` (which it never contradicts), and the test of a
        // run.
        // The highest tip-frame z over a box is nz · (its corner farthest along nz): per axis
        // the upper bound where nz's component is ≥ 0, else the lower one.
        let nz = r.row(2).transpose();
        let floor = lo.z - 1e-6 + nz.dot(tp);
        let corner = [0, 1, 2].map(|k| if nz[k] >= 0.0 { k + 3 } else { k });
        let near = |bb: &[f64; 6]| -> bool {
            nz.x * bb[corner[0]] + nz.y * bb[corner[1]] + nz.z * bb[corner[2]] >= floor
        };
        // the tighter test of a group's [`Slab`], after `near` (never contradicting it: each
        // rules out only groups none of whose samples reach the floor)
        let reaches = |bb: &[f64; 6], slab: &Slab| slab_reaches(&nz, floor, bb, slab);
        if !near(&self.all) {
            return None;
        }
        let rt = r.transpose();
        let centre = 0.5 * (lo + hi);
        let half = 0.5 * (hi - lo);
        let pc = tp + rt * centre;
        let mut pe = Vector3::zeros();
        for k in 0..3 {
            pe[k] = (0..3).map(|j| rt[(k, j)].abs() * half[j]).sum::<f64>();
        }
        let plo = pc - pe;
        let phi = pc + pe;
        let a = self.cell_of(&plo);
        let b = self.cell_of(&phi);
        // Does a part-frame AABB overlap the tip-frame box (conservatively)?
        let overlaps = |bb: &[f64; 6]| -> bool {
            let c = Vector3::new(
                0.5 * (bb[0] + bb[3]),
                0.5 * (bb[1] + bb[4]),
                0.5 * (bb[2] + bb[5]),
            );
            let e = Vector3::new(
                0.5 * (bb[3] - bb[0]),
                0.5 * (bb[4] - bb[1]),
                0.5 * (bb[5] - bb[2]),
            );
            let qc = r * (c - tp);
            let qe = rabs * e;
            (0..3).all(|k| qc[k] + qe[k] >= lo[k] && qc[k] - qe[k] <= hi[k])
        };
        for cz in a[2] / COARSE..=b[2] / COARSE {
            for cy in a[1] / COARSE..=b[1] / COARSE {
                for cx in a[0] / COARSE..=b[0] / COARSE {
                    let ci = cx + self.cdims[0] * (cy + self.cdims[1] * cz);
                    let cb = &self.cbounds[ci];
                    if self.ccount[ci] == 0
                        || !near(cb)
                        || !reaches(cb, &self.cslabs[ci])
                        || !overlaps(cb)
                    {
                        continue;
                    }
                    // the cells of this coarse cell in the query's range that hold samples,
                    // in z, y, x order
                    let range = |k: usize, c: usize| {
                        let base = c * COARSE;
                        [a[k].max(base) - base, b[k].min(base + COARSE - 1) - base]
                    };
                    let mut bits =
                        self.cocc[ci] & cell_bits(range(0, cx), range(1, cy), range(2, cz));
                    while bits != 0 {
                        let bit = bits.trailing_zeros() as usize;
                        bits &= bits - 1;
                        let (x, y, z) = (
                            cx * COARSE + bit % COARSE,
                            cy * COARSE + bit / COARSE % COARSE,
                            cz * COARSE + bit / (COARSE * COARSE),
                        );
                        let i = x + self.dims[0] * (y + self.dims[1] * z);
                        let bb = &self.bounds[i];
                        if !near(bb) || !reaches(bb, &self.slabs[i]) || !overlaps(bb) {
                            continue;
                        }
                        let runs = &self.runs[i];
                        let mut first_run = 0usize;
                        for (block_end, block_bb, block_slab) in &self.blocks[i] {
                            let block_end = *block_end as usize;
                            let block = first_run..block_end;
                            first_run = block_end;
                            if !near(block_bb) || !reaches(block_bb, block_slab) {
                                continue;
                            }
                            for &(first, len, ref bb, ref slab) in &runs[block] {
                                if !near(bb) || !reaches(bb, slab) {
                                    continue;
                                }
                                for pi in first as usize..(first + len) as usize {
                                    let q = self.tip_frame(pi, r, tp);
                                    if test(&q, pi) {
                                        return Some(pi);
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        None
    }
}

/// Distance from the origin to the convex hull of 2-D points (0 inside).
pub(super) fn hull_distance(pts: &mut [[f64; 2]]) -> f64 {
    if pts.is_empty() {
        return f64::INFINITY;
    }
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(pts.len() + 1);
    for &p in pts.iter() {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    let lower = hull.len() + 1;
    for &p in pts.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0 {
            hull.pop();
        }
        hull.push(p);
    }
    hull.pop();
    let seg_dist = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            ((-a[0]) * dx + (-a[1]) * dy) / l2
        } else {
            0.0
        }
        .clamp(0.0, 1.0);
        let (x, y) = (a[0] + t * dx, a[1] + t * dy);
        (x * x + y * y).sqrt()
    };
    if hull.len() < 3 {
        return match hull.as_slice() {
            [a] => (a[0] * a[0] + a[1] * a[1]).sqrt(),
            [a, b] => seg_dist(*a, *b),
            _ => f64::INFINITY,
        };
    }
    let mut inside = true;
    let mut d = f64::INFINITY;
    for i in 0..hull.len() {
        let a = hull[i];
        let b = hull[(i + 1) % hull.len()];
        if cross(a, b, [0.0, 0.0]) < 0.0 {
            inside = false;
        }
        d = d.min(seg_dist(a, b));
    }
    if inside {
        0.0
    } else {
        d
    }
}

#[allow(clippy::too_many_arguments)]
/// Deepest penetration (mm below the table surface) of a polytope into the table disc, if any.
pub(super) fn table_penetration(
    verts: &[Vector3<f64>],
    edges: &[(usize, usize)],
    tp: &Vector3<f64>,
    rt: &Matrix3<f64>,
    radius: f64,
    thickness: f64,
    tol: f64,
    buf: &mut Vec<[f64; 2]>,
) -> Option<f64> {
    let vp: Vec<Vector3<f64>> = verts.iter().map(|q| tp + rt * q).collect();
    let zmin = vp.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    let zmax = vp.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let top = -tol;
    let bottom = -thickness;
    if zmin >= top || zmax <= bottom {
        return None;
    }
    buf.clear();
    for p in &vp {
        if p.z <= top && p.z >= bottom {
            buf.push([p.x, p.y]);
        }
    }
    for &(i, j) in edges {
        let (p, q) = (vp[i], vp[j]);
        for plane in [top, bottom] {
            if (p.z - plane) * (q.z - plane) < 0.0 {
                let t = (plane - p.z) / (q.z - p.z);
                buf.push([p.x + t * (q.x - p.x), p.y + t * (q.y - p.y)]);
            }
        }
    }
    if hull_distance(buf) < radius {
        Some(-zmin.max(bottom))
    } else {
        None
    }
}

/// Collision checks: returns (bead samples, head positions checked).
pub(super) fn collisions(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    opts: &CheckOptions,
    f: &mut Findings,
) -> (usize, usize) {
    collisions_with(replay, profile, kin, opts, f, true)
}

/// [`collisions`] with its shortcuts (runs at one rotation, [`ActiveRun`]; the nozzle cone
/// tested slice by slice first, [`HeadGeom::cone_slices`]), or (`shortcuts` false, for the
/// tests that compare the two) every position querying the grid over each solid's whole box:
/// the same findings either way.
pub(super) fn collisions_with(
    replay: &Replay,
    profile: &Profile,
    kin: &Kinematics,
    opts: &CheckOptions,
    f: &mut Findings,
    shortcuts: bool,
) -> (usize, usize) {
    let head = HeadGeom::from_profile(profile);
    let polys = head.polytopes();
    let bead_step = profile.process.path_width.max(0.05);
    let step = opts.sample_step_mm.max(0.05);
    let ignore = opts
        .ignore_recent_mm
        .unwrap_or(0.5 * profile.head.nozzle_diameter + profile.process.path_width);
    let table_r = 0.5 * profile.table.diameter;
    let table_t = profile.table.thickness;
    // Pre-pass: bounds of the material in the part frame.
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    // Moves that leave the machine are limit violations already; the collision check skips
    // them (a G91 slip would otherwise make millions of samples).
    let lim = &profile.limits;
    let usable = |m: &ReplayMove| within_limits(lim, &m.from) && within_limits(lim, &m.to);
    let mut poses = crate::kinematics::PoseCache::default();
    for m in replay
        .moves
        .iter()
        .filter(|m| m.kind == ReplayKind::Extrude && usable(m))
    {
        for ax in [&m.from, &m.to] {
            let p = kin.inverse_at(poses.at(kin, ax.a, ax.c), &ax.xyz()).coords;
            if p.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
    }
    let any_material = lo.x.is_finite();
    if !any_material {
        lo = Vector3::zeros();
        hi = Vector3::zeros();
    }
    // Radius of the farthest material/table point from the rotation axes.
    let r_far = lo.abs().sup(&hi.abs()).norm() + profile.kinematics.table_offset.abs() + table_r;
    let mut mat = Material::new(lo, hi);
    // Head bounding spheres per polytope (tip frame) for the table pre-test.
    let spheres: Vec<(Vector3<f64>, f64)> = polys
        .iter()
        .map(|(_, v, _)| {
            let c = v.iter().fold(Vector3::zeros(), |a, b| a + b) / v.len() as f64;
            let r = v.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
            (c, r)
        })
        .collect();
    let mut buf: Vec<[f64; 2]> = Vec::new();
    let mut queries = 0usize;
    let mut path_id = 0u32;
    let mut in_path = false;
    let mut s_cum = 0.0f64;
    let solids = [Solid::Cone, Solid::Block, Solid::Carriage];
    let solid_boxes: Vec<(Vector3<f64>, Vector3<f64>)> =
        solids.iter().map(|s| head.bbox(*s)).collect();
    let cone_slices = head.cone_slices();
    // the run at one rotation the sweep is in, and the rotation of the last position
    let mut active: Option<ActiveRun> = None;
    let mut last: Option<((u64, u64), Vector3<f64>)> = None;
    let mut first = true;
    // the rotations of the last rotary position seen (most samples share their move's A/C)
    let mut at = Turned::new(kin.pose(0.0, 0.0));
    // the positions of the current extruding move: (t's bits, tip, nozzle axis), for its beads
    let mut seen: Vec<(u64, Vector3<f64>, Vector3<f64>)> = Vec::new();
    // the motion (as `n` below measures it) along the current path since its last position
    let mut carry: Option<f64> = None;
    // where along the current move its positions lie (t in [0, 1]: 0 only when the motion
    // carried on reaches a step exactly at the move's start, the last move's end)
    let mut ts: Vec<f64> = Vec::new();
    for (mi, m) in replay.moves.iter().enumerate() {
        let len = m.xyz_length();
        let is_extrude = m.kind == ReplayKind::Extrude;
        if is_extrude {
            if !in_path {
                path_id += 1;
                in_path = true;
            }
        } else if len > 0.0 || m.turns() || m.kind == ReplayKind::Retract {
            in_path = false;
            carry = None;
        }
        if !usable(m) {
            carry = None;
        }
        let moving = (len > 0.0 || m.turns()) && usable(m);
        let rot_disp = m.ac_length().to_radians() * r_far;
        let motion = len.max(rot_disp);
        let n = ((motion / step).ceil() as usize).clamp(1, 4000);
        // the beads of an extruding move take the tips and nozzle axes of the positions that
        // fall where they do (the same t, to the bit) instead of computing the pose again (on
        // a bent path every position has its own A and C)
        let nb = is_extrude.then(|| ((motion / bead_step).ceil() as usize).clamp(1, 100_000));
        seen.clear();
        if moving || first {
            let k0 = if m.from_known && !first { 1 } else { n };
            first = false;
            let mut hit_table = false;
            let mut hit_mat = false;
            // The positions: a path's first move (and any other move) at n equal steps, the
            // path's later moves one every `step` of motion carried on from the path's last
            // position (not n steps in each: an axial move of 1.0065 mm took three, 0.34 mm
            // apart), and the path's last move ending on one.
            ts.clear();
            let ends_path = replay
                .moves
                .get(mi + 1)
                .is_none_or(|next| next.kind != ReplayKind::Extrude);
            match carry.filter(|_| is_extrude) {
                Some(c) => {
                    let mut last = None;
                    for j in 1..=4000 {
                        let s = j as f64 * step - c;
                        if s >= motion {
                            break;
                        }
                        ts.push(s / motion);
                        last = Some(s);
                    }
                    if ends_path && ts.last() != Some(&1.0) {
                        ts.push(1.0);
                    }
                    carry = (!ends_path).then(|| last.map_or(c + motion, |s| motion - s));
                }
                None => {
                    ts.extend((k0..=n).map(|k| k as f64 / n as f64));
                    carry = (is_extrude && !ends_path).then_some(0.0);
                }
            }
            for &t in &ts {
                if hit_table && hit_mat {
                    break;
                }
                let ax = lerp_axes(&m.from, &m.to, t);
                at.turn(kin, ax.a, ax.c);
                let tp = kin.inverse_at(&at.pose, &ax.xyz()).coords;
                if !tp.iter().all(|v| v.is_finite()) {
                    break;
                }
                if is_extrude {
                    seen.push((t.to_bits(), tp, at.r.row(2).transpose()));
                }
                queries += 1;
                if !hit_table {
                    for (pi, (solid, verts, edges)) in polys.iter().enumerate() {
                        let (c, rad) = spheres[pi];
                        let pc = tp + at.rt * c;
                        let dz = (pc.z).max(-table_t - pc.z).max(0.0);
                        // the sphere's height over the table's slab alone puts it clear (the
                        // usual case, the head high over the table): no square roots
                        if dz > rad {
                            continue;
                        }
                        let dr = ((pc.x * pc.x + pc.y * pc.y).sqrt() - table_r).max(0.0);
                        if (dr * dr + dz * dz).sqrt() > rad {
                            continue;
                        }
                        if let Some(depth) = table_penetration(
                            verts,
                            edges,
                            &tp,
                            &at.rt,
                            table_r,
                            table_t,
                            opts.table_tolerance_mm,
                            &mut buf,
                        ) {
                            hit_table = true;
                            let name = solid.name();
                            f.push(m.line, FindingKind::TableCollision, || {
                                format!(
                                    "the {name} reaches {depth:.2} mm into the table at X {:.3} Y {:.3} Z {:.3} A {:.2} C {:.2}: raise the tip or keep the head off the table (lift before rotating, start axial paths farther from the base)",
                                    ax.x, ax.y, ax.z, ax.a, ax.c
                                )
                            });
                            break;
                        }
                    }
                }
                if !hit_mat && !mat.pts.is_empty() {
                    // a run at one rotation: begun at a position whose last one was at the
                    // same rotation and within the window (the second of a straight path's),
                    // ended where the rotation changes or the tip leaves the window
                    let turn = (ax.a.to_bits(), ax.c.to_bits());
                    let w = at.r * tp;
                    if active
                        .as_ref()
                        .is_some_and(|a| a.turn != turn || !in_window(&a.w0, &w))
                    {
                        active = None;
                    }
                    if active.is_none()
                        && shortcuts
                        && last.is_some_and(|(t, lw)| t == turn && in_window(&lw, &w))
                    {
                        active = Some(ActiveRun::gather(&mat, turn, w, at.r, &solid_boxes));
                    }
                    last = Some((turn, w));
                    let s_here = s_cum + if is_extrude { len * t } else { 0.0 };
                    let cur = if in_path { Some(path_id) } else { None };
                    for (si, solid) in solids.iter().enumerate() {
                        let (blo, bhi) = &solid_boxes[si];
                        let mut test = |q: &Vector3<f64>, idx: usize| -> bool {
                            head_meets(&head, *solid, &mat, cur, s_here, ignore, q, idx)
                        };
                        // a run's candidates hold every sample `test` could pass here, and
                        // the cone's slices every sample in the cone: when none passes, the
                        // query over the whole box finds none either
                        let possible = match active.as_ref().and_then(|a| a.cands[si].as_ref()) {
                            Some(c) => c.iter().any(|&pi| {
                                let pi = pi as usize;
                                let q = mat.tip_frame(pi, &at.r, &tp);
                                head_meets(&head, *solid, &mat, cur, s_here, ignore, &q, pi)
                            }),
                            None if shortcuts && *solid == Solid::Cone => {
                                cone_slices.iter().any(|(lo, hi)| {
                                    mat.query(lo, hi, &at.r, &tp, |q, pi| {
                                        inside(q, lo, hi)
                                            && head_meets(
                                                &head, *solid, &mat, cur, s_here, ignore, q, pi,
                                            )
                                    })
                                    .is_some()
                                })
                            }
                            None => true,
                        };
                        if !possible {
                            continue;
                        }
                        if let Some(idx) = mat.query(blo, bhi, &at.r, &tp, &mut test) {
                            hit_mat = true;
                            let q = at.r * (mat.pts[idx] - tp);
                            let from_line = mat.line[idx];
                            let name = solid.name();
                            f.push(m.line, FindingKind::Collision, || {
                                format!(
                                    "the {name} hits material printed at line {from_line} ({:.2} mm above the tip, {:.2} mm off the nozzle axis) at X {:.3} Y {:.3} Z {:.3} A {:.2} C {:.2}: lift before this move or reorder the paths",
                                    q.z,
                                    (q.x * q.x + q.y * q.y).sqrt(),
                                    ax.x,
                                    ax.y,
                                    ax.z,
                                    ax.a,
                                    ax.c
                                )
                            });
                            break;
                        }
                    }
                }
            }
        }
        if let (Some(nb), true) = (nb, usable(m)) {
            let j0 = if path_start(m, &mat, path_id) { 0 } else { 1 };
            // the positions' tips in order of t (positive: its bits are in the same order)
            let mut shared = seen.iter().peekable();
            for j in j0..=nb {
                let t = j as f64 / nb as f64;
                while shared.next_if(|s| s.0 < t.to_bits()).is_some() {}
                let (p, up) = match shared.peek() {
                    Some(&&(tb, tp, up)) if tb == t.to_bits() => (tp, up),
                    _ => {
                        let ax = lerp_axes(&m.from, &m.to, t);
                        at.turn(kin, ax.a, ax.c);
                        let p = kin.inverse_at(&at.pose, &ax.xyz()).coords;
                        (p, at.r.row(2).transpose())
                    }
                };
                if p.iter().all(|v| v.is_finite()) {
                    mat.insert(p, &up, path_id, s_cum + len * t, m.line);
                    if let Some(a) = active.as_mut() {
                        a.offer(&mat, mat.pts.len() - 1);
                    }
                }
            }
        }
        if is_extrude {
            s_cum += len;
        }
    }
    (mat.pts.len(), queries)
}

/// How far (mm) a run's tips may lie from its first along the tip frame's x and y, and along
/// its z (the nozzle axis: a tip that climbed, a travel to the next layer, would keep the
/// beads below as candidates).
pub(super) const SWEEP_RUN_WINDOW: [f64; 3] = [4.0, 4.0, 0.01];

/// Candidates per solid and run beyond which the run's positions query that solid one by one.
pub(super) const SWEEP_CANDIDATES: usize = 64;

/// A run of the sweep's positions at bitwise the same A and C (a straight path, the travel
/// beside it, a support layer) whose tips lie within [`SWEEP_RUN_WINDOW`] of the first's, in
/// the tip frame (r · tip, `w0`). Per solid: a box in that frame holding every sample the
/// solid's test could pass at one of the run's positions, and the samples in it (`None`: more
/// than [`SWEEP_CANDIDATES`]; the positions query that solid one by one). Samples laid down
/// during the run are offered as they come.
///
/// Why it holds them all: a sample p the test passes at a position with tip tp has
/// q = r (p − tp) in the solid's box [lo, hi], so r · p = q + r · tp lies in [lo, hi] + r · tp,
/// and r · tp lies within the window of `w0`: the box is [lo, hi] + `w0` grown by the window
/// and 1e-6 mm (far over the rounding of the two ways to compute r · p). A position with no
/// candidate passing its test therefore has no sample the query would return; one with a
/// candidate passing queries the grid, which returns the first in its order as before.
struct ActiveRun {
    turn: (u64, u64),
    w0: Vector3<f64>,
    r: Matrix3<f64>,
    boxes: [(Vector3<f64>, Vector3<f64>); 3],
    cands: [Option<Vec<u32>>; 3],
}

impl ActiveRun {
    /// The run at rotation `r` (A and C's bits `turn`) whose first tip is `w0` (r · tip), its
    /// candidates gathered from `mat`.
    fn gather(
        mat: &Material,
        turn: (u64, u64),
        w0: Vector3<f64>,
        r: Matrix3<f64>,
        solid_boxes: &[(Vector3<f64>, Vector3<f64>)],
    ) -> ActiveRun {
        let reach = Vector3::from(SWEEP_RUN_WINDOW).add_scalar(1e-6);
        let boxes = [0, 1, 2].map(|si| {
            let (lo, hi) = solid_boxes.get(si).copied().unwrap_or_default();
            (lo + w0 - reach, hi + w0 + reach)
        });
        let origin = Vector3::zeros();
        let cands = boxes.map(|(lo, hi)| {
            let mut c = Vec::new();
            // the query's pruning is conservative for any box and tip: with the tip at the
            // origin its tip frame is r · sample, the frame of `boxes`
            let over = mat
                .query(&lo, &hi, &r, &origin, |q, pi| {
                    if !inside(q, &lo, &hi) {
                        return false;
                    }
                    if c.len() == SWEEP_CANDIDATES {
                        return true;
                    }
                    c.push(pi as u32);
                    false
                })
                .is_some();
            (!over).then_some(c)
        });
        ActiveRun {
            turn,
            w0,
            r,
            boxes,
            cands,
        }
    }

    /// Sample `pi`, just laid down, joins the candidates of the solids whose box holds it.
    fn offer(&mut self, mat: &Material, pi: usize) {
        let q = mat.tip_frame(pi, &self.r, &Vector3::zeros());
        for (c, (lo, hi)) in self.cands.iter_mut().zip(&self.boxes) {
            if let Some(list) = c {
                if inside(&q, lo, hi) {
                    if list.len() == SWEEP_CANDIDATES {
                        *c = None;
                    } else {
                        list.push(pi as u32);
                    }
                }
            }
        }
    }
}

/// The sweep's test of sample `idx` at tip-frame point `q`: inside the (grown) `solid`, unless
/// it is one of the last `ignore` mm of the path `cur` the head is on (at `s_here` along it).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn head_meets(
    head: &HeadGeom,
    solid: Solid,
    mat: &Material,
    cur: Option<u32>,
    s_here: f64,
    ignore: f64,
    q: &Vector3<f64>,
    idx: usize,
) -> bool {
    if let Some(cp) = cur {
        if mat.path[idx] == cp && s_here - mat.s[idx] < ignore {
            return false;
        }
    }
    head.contains(solid, q)
}

/// Whether a position lies within the machine's limits, 1 mm (or degree) more (C is not
/// limited here).
#[inline]
fn within_limits(lim: &crate::profile::Limits, a: &Axes) -> bool {
    let ok = |v: f64, r: [f64; 2]| v >= r[0] - 1.0 && v <= r[1] + 1.0;
    ok(a.x, lim.x) && ok(a.y, lim.y) && ok(a.z, lim.z) && ok(a.a, lim.a)
}

/// Whether a tip at `w` (r · tip) lies within [`SWEEP_RUN_WINDOW`] of one at `w0` (the same
/// rotation r).
fn in_window(w0: &Vector3<f64>, w: &Vector3<f64>) -> bool {
    (0..3).all(|k| (w[k] - w0[k]).abs() <= SWEEP_RUN_WINDOW[k])
}

/// Whether `q` lies in the box [lo, hi].
fn inside(q: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> bool {
    (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k])
}

/// True when `m` starts a new path (its start point gets a sample too).
pub(super) fn path_start(m: &ReplayMove, mat: &Material, path_id: u32) -> bool {
    let _ = m;
    mat.path.last().is_none_or(|p| *p != path_id)
}

/// The table's pose at the A/C of the last sample, with its rotation and the transpose (the
/// samples of a move share them while A and C stand still).
struct Turned {
    pose: crate::kinematics::Pose,
    r: Matrix3<f64>,
    rt: Matrix3<f64>,
}

impl Turned {
    fn new(pose: crate::kinematics::Pose) -> Turned {
        let r = *pose.rotation.matrix();
        Turned {
            pose,
            r,
            rt: r.transpose(),
        }
    }

    /// Turns to A, C (degrees) unless already there.
    fn turn(&mut self, kin: &Kinematics, a_deg: f64, c_deg: f64) {
        if !self.pose.is_at(a_deg, c_deg) {
            *self = Turned::new(kin.pose(a_deg, c_deg));
        }
    }
}
