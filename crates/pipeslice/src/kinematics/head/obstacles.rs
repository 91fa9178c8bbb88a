//! The obstacles (printed beads, support, table points) in groups with boxes and spheres, and the
//! first one a head pose meets.

use super::*;
#[allow(unused_imports)]
use pipeslice_geom::grid::floor_i64;
use pipeslice_geom::slab::{grow_slab, slab_top, Slab, EMPTY_SLAB};

/// A bounding box with its centre, half extents and bounding sphere (a pose test reads them
/// millions of times). An insert grows the box alone ([`Bounds::grow`]); the centre, half
/// extents and sphere follow from the box ([`Bounds::settle`]) once a batch of inserts is in,
/// before any pose test.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Bounds {
    pub(super) lo: Vector3<f64>,
    pub(super) hi: Vector3<f64>,
    /// Centre of the box (and of the sphere).
    pub(super) c: Vector3<f64>,
    /// Half the box's extent per axis.
    pub(super) half: Vector3<f64>,
    /// Radius of the sphere: half the box's diagonal.
    pub(super) rho: f64,
}

/// A group of points (a cell, a block or a super-block) with its bounds, its members, and the
/// bounds of each run of [`RUN`] consecutive members (blocks and super-blocks).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Group {
    pub(super) bounds: Bounds,
    /// Indices: into `Obstacles::pts` for cells, into `Obstacles::levels` one level down for
    /// blocks and super-blocks.
    pub(super) members: Vec<u32>,
    /// Per run of [`RUN`] consecutive members (`members[RUN·k ..]`), the bounds of their
    /// points; empty for cells.
    pub(super) runs: Vec<Bounds>,
    /// This group's index among its parent's members (among `Obstacles::roots` for a
    /// super-block).
    pub(super) slot: u32,
    /// Its key in `Obstacles::index` (its cell coordinates at its level).
    key: [i64; 3],
    /// A cell's [`Slab`] (its points' greatest height along the direction the first was laid
    /// down along, [`Obstacles::insert_polyline_along`]; a direction of zero, the box's own
    /// bound, for points given without one); empty for blocks and super-blocks.
    pub(super) slab: Slab,
}

/// Room made for members in a new cell, block and super-block: a cell of a layer's grid holds
/// about a dozen points, of the earlier layers' a few dozen, and growing a vector from empty
/// to that by doubling was 1.4 % of a 50k solid rod's job (its reallocations).
const MEMBERS_AT_FIRST: [usize; 3] = [16, 8, 4];

/// Members per run of a [`Group`] (and roots per run of [`Obstacles`]): a run whose bounds
/// certainly miss the head is passed over at once, its members in the order they would have
/// been visited.
pub(super) const RUN: usize = 8;

/// Slack of the plane pre-test in [`Obstacles::first_hit`], mm: far above the rounding of the
/// box's projection, far below any distance that matters.
pub(super) const PLANE_SLACK_MM: f64 = 1e-9;

impl Bounds {
    pub(super) fn new() -> Bounds {
        Bounds {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
            c: Vector3::zeros(),
            half: Vector3::zeros(),
            rho: 0.0,
        }
    }

    /// Grows the box to hold `p` (the rest is [`Bounds::settle`]'s).
    pub(super) fn grow(&mut self, p: &Vector3<f64>) {
        self.lo = self.lo.inf(p);
        self.hi = self.hi.sup(p);
    }

    /// Grows the box to hold `other`'s: the box its points grow it to, one by one, in any
    /// order (minima and maxima are exact).
    fn grow_box(&mut self, other: &Bounds) {
        self.lo = self.lo.inf(&other.lo);
        self.hi = self.hi.sup(&other.hi);
    }

    /// [`Bounds::grow_box`], then [`Bounds::settle`].
    fn take_box(&mut self, other: &Bounds) {
        self.grow_box(other);
        self.settle();
    }

    /// The centre, half extents and sphere of the box as it is now.
    pub(super) fn settle(&mut self) {
        self.c = 0.5 * (self.lo + self.hi);
        self.half = 0.5 * (self.hi - self.lo);
        self.rho = 0.5 * (self.hi - self.lo).norm();
    }

    /// [`slab_top`] of `slab` over this box along `up`: a bound on up · p over the box's
    /// points when `slab` is theirs.
    #[inline]
    pub(super) fn slab_top(&self, slab: &Slab, up: &Vector3<f64>) -> f64 {
        slab_top(slab, up, self.lo.into(), self.hi.into())
    }

    /// How far the box reaches from its centre along the unit direction `up`.
    #[inline]
    pub(super) fn reach_along(&self, up: &Vector3<f64>) -> f64 {
        up.x.abs() * self.half.x + up.y.abs() * self.half.y + up.z.abs() * self.half.z
    }

    /// Whether every point in the box certainly misses `shape` with the tip at `tp`, `r` the
    /// rotation and `up` its last row (the nozzle axis in the table frame). First the box's
    /// highest point over the tip plane along `up` (no point of it counts when that is at most
    /// `shape.above`: the test every point makes first), then the sphere against the head's
    /// parts ([`HeadShape::misses_sphere`]), then the box in the tip frame against the head's
    /// boxes ([`HeadShape::misses_box`]).
    #[inline]
    pub(super) fn misses(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        up: &Vector3<f64>,
        tp: &Vector3<f64>,
    ) -> bool {
        let d = self.c - tp;
        if up.dot(&d) + self.reach_along(up) + PLANE_SLACK_MM <= shape.above {
            return true;
        }
        let q = r * d;
        if shape.misses_sphere(&q, self.rho) {
            return true;
        }
        // the box in the tip frame: centre q, half extents |r|·half
        let e = r.abs() * self.half;
        shape.misses_box(&q, &e)
    }
}

impl Group {
    /// A group with room for `cap` members.
    pub(super) fn new(slot: u32, key: [i64; 3], cap: usize) -> Group {
        Group {
            bounds: Bounds::new(),
            members: Vec::with_capacity(cap),
            runs: Vec::new(),
            slot,
            key,
            slab: EMPTY_SLAB,
        }
    }
}

/// The members of `members` whose run (of [`RUN`]) is not certainly missed, in order: a run of
/// one is its member, whose own test follows.
#[inline]
fn unmissed_runs<'a>(
    members: &'a [u32],
    runs: &'a [Bounds],
    shape: &'a HeadShape,
    r: &'a Matrix3<f64>,
    up: &'a Vector3<f64>,
    tp: &'a Vector3<f64>,
) -> impl Iterator<Item = u32> + 'a {
    kept_runs(members, runs, move |b| b.misses(shape, r, up, tp))
}

/// The members of `members` whose run (of [`RUN`]) `out` does not rule out, in order (a run of
/// one is its member, whose own test follows).
#[inline]
fn kept_runs<'a>(
    members: &'a [u32],
    runs: &'a [Bounds],
    out: impl Fn(&Bounds) -> bool + 'a,
) -> impl Iterator<Item = u32> + 'a {
    members
        .chunks(RUN)
        .zip(runs)
        .filter(move |(run, b)| run.len() == 1 || !out(b))
        .flat_map(|(run, _)| run.iter().copied())
}

/// A bound on the spectral norm of `q − r` over the rotation matrices `q` of `rots`: the
/// `spread` of [`Obstacles::reachable_blocks`] for poses at those rotations searched at `r`
/// (0 when every one is `r` to the bit).
///
/// For rotations, ‖q − r‖ = 2 sin(θ/2), θ the angle of qrᵀ, and the Frobenius norm is √2 times
/// that (q − r = (qrᵀ − I)r, whose singular values are 2 sin(θ/2) twice and 0). The margins
/// (a relative 1e-9 and 1e-12) cover matrices orthogonal only to the rounding of their sines
/// and cosines.
pub(super) fn rotation_spread(r: &Matrix3<f64>, rots: &[Matrix3<f64>]) -> f64 {
    let frobenius = rots.iter().map(|q| (q - r).norm()).fold(0.0, f64::max);
    if frobenius == 0.0 {
        0.0
    } else {
        frobenius * std::f64::consts::FRAC_1_SQRT_2 * (1.0 + 1e-9) + 1e-12
    }
}

/// How far a point at most `reach` mm from a tip may seem to move under rotations within
/// `spread` of the one it is searched at ([`rotation_spread`]): `spread`·`reach`, with a
/// relative 1e-9 and 1e-9 mm over the rounding of that bound; exactly 0 for a spread of 0 (one
/// rotation), so the tests at one rotation are unchanged.
pub(super) fn turned_by(spread: f64, reach: f64) -> f64 {
    if spread == 0.0 {
        0.0
    } else {
        spread * reach * (1.0 + 1e-9) + 1e-9
    }
}

/// Obstacle points in the table frame in a three-level grid (cells of [`Obstacles::CELL_MM`],
/// blocks of 4³ cells, super-blocks of 4³ blocks), each block's and super-block's members and
/// the super-blocks themselves in runs of [`RUN`] with their own bounds; a pose test rejects
/// whole runs and groups by their bounds against each head part's extent.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacles {
    pub(super) pts: Vec<Vector3<f64>>,
    pub(super) kind: Vec<ObstacleKind>,
    /// Level 0: cells (members: points); 1: blocks (members: cells); 2: super-blocks (blocks).
    pub(super) levels: [Vec<Group>; 3],
    pub(super) index: [HashMap<[i64; 3], u32>; 3],
    /// Super-blocks in the order they were made (iteration order, deterministic).
    pub(super) roots: Vec<u32>,
    /// Per run of [`RUN`] consecutive roots, the bounds of their points.
    pub(super) root_runs: Vec<Bounds>,
    /// The (cell, block, super-block) of every cell grown since the last
    /// [`Obstacles::settle`] (duplicates allowed): only a cell's own box grows with its points;
    /// the settle grows the block's, the super-block's and the runs holding them by the cell's
    /// box (the union of boxes is the box of the union, exactly).
    stale: Vec<[u32; 3]>,
    /// The last point's cell key and its (cell, block, super-block): the next point in the same
    /// cell (most points of a polyline) needs no lookup and is stale already.
    last: Option<([i64; 3], [u32; 3])>,
}

impl Default for Obstacles {
    fn default() -> Self {
        Obstacles::new()
    }
}

impl Obstacles {
    /// Cell size, mm.
    pub const CELL_MM: f64 = 1.5;

    /// No obstacles.
    pub fn new() -> Obstacles {
        Obstacles {
            pts: Vec::new(),
            kind: Vec::new(),
            levels: [Vec::new(), Vec::new(), Vec::new()],
            index: [HashMap::default(), HashMap::default(), HashMap::default()],
            roots: Vec::new(),
            root_runs: Vec::new(),
            stale: Vec::new(),
            last: None,
        }
    }

    /// How many points.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// Adds a table-frame point.
    pub fn insert(&mut self, p: Vector3<f64>, kind: ObstacleKind) {
        self.insert_along(p, &Vector3::zeros(), kind);
    }

    /// Adds a table-frame point laid down along `up` (the nozzle axis or the surface normal
    /// there, table frame): its cell's [`Slab`] takes that direction when it is the cell's
    /// first point. Any direction gives the same answers; one near the nozzle axes of the
    /// poses tested lets them pass over the cell without looking at its points.
    pub fn insert_along(&mut self, p: Vector3<f64>, up: &Vector3<f64>, kind: ObstacleKind) {
        self.push(p, up, kind);
        self.settle();
    }

    /// Adds table-frame points in order (as [`Obstacles::insert`] of each, the bounds settled
    /// once).
    pub fn extend(&mut self, pts: impl IntoIterator<Item = Vector3<f64>>, kind: ObstacleKind) {
        self.extend_along(pts.into_iter().map(|p| (p, Vector3::zeros())), kind);
    }

    /// [`Obstacles::extend`] of points each laid down along its direction (as
    /// [`Obstacles::insert_along`]).
    pub fn extend_along(
        &mut self,
        pts: impl IntoIterator<Item = (Vector3<f64>, Vector3<f64>)>,
        kind: ObstacleKind,
    ) {
        for (p, up) in pts {
            self.push(p, &up, kind);
        }
        self.settle();
    }

    /// Grows the groups and runs over every cell grown since the last call by the cell's box,
    /// and settles them all ([`Bounds::settle`]).
    fn settle(&mut self) {
        for at in std::mem::take(&mut self.stale) {
            let [c, bl, sb] = at.map(|g| g as usize);
            let cell = &mut self.levels[0][c];
            cell.bounds.settle();
            let (b, mut slot) = (cell.bounds.clone(), cell.slot as usize);
            // the block and the super-block, each with its run holding the group below
            for (lv, gi) in [(1, bl), (2, sb)] {
                let g = &mut self.levels[lv][gi];
                g.bounds.take_box(&b);
                g.runs[slot / RUN].take_box(&b);
                slot = g.slot as usize;
            }
            self.root_runs[slot / RUN].take_box(&b);
        }
        self.last = None;
    }

    /// Adds a point laid down along `up`, growing (not settling) its cell's box, and its
    /// cell's [`Slab`].
    fn push(&mut self, p: Vector3<f64>, up: &Vector3<f64>, kind: ObstacleKind) {
        if !p.iter().all(|v| v.is_finite()) {
            return;
        }
        let key0 = p.map(|v| floor_i64(v / Self::CELL_MM));
        let key0 = [key0.x, key0.y, key0.z];
        let idx = self.pts.len() as u32;
        self.pts.push(p);
        self.kind.push(kind);
        let at = match self.last {
            Some((key, at)) if key == key0 => {
                // the same cell as the last point: stale already
                self.levels[0][at[0] as usize].members.push(idx);
                at[0] as usize
            }
            _ => {
                let at = self.link(key0, Some(idx));
                self.last = Some((key0, at.map(|g| g as u32)));
                at[0]
            }
        };
        let cell = &mut self.levels[0][at];
        cell.bounds.grow(&p);
        grow_slab(&mut cell.slab, &p, up);
    }

    /// Puts point `idx` (if any) into the cell of key `key0`, making the cell, block and
    /// super-block (each linked into its parent) when new; marks the cell stale. Returns the
    /// (cell, block, super-block).
    fn link(&mut self, key0: [i64; 3], idx: Option<u32>) -> [usize; 3] {
        let keys = [
            key0,
            key0.map(|k| k.div_euclid(4)),
            key0.map(|k| k.div_euclid(16)),
        ];
        // the group of each level, made (and linked into its parent) when new
        let mut child = idx;
        let mut at = [0usize; 3];
        for (lv, key) in keys.iter().enumerate() {
            let (gi, created) = match self.index[lv].get(key) {
                Some(&gi) => (gi, false),
                None => {
                    let gi = self.levels[lv].len() as u32;
                    // a super-block's slot is among the roots; a lower group's is set when
                    // its parent takes it in, one level up
                    let slot = if lv == 2 { self.roots.len() as u32 } else { 0 };
                    self.levels[lv].push(Group::new(slot, *key, MEMBERS_AT_FIRST[lv]));
                    self.index[lv].insert(*key, gi);
                    if lv == 2 {
                        if self.roots.len() % RUN == 0 {
                            self.root_runs.push(Bounds::new());
                        }
                        self.roots.push(gi);
                    }
                    (gi, true)
                }
            };
            at[lv] = gi as usize;
            let g = &mut self.levels[lv][gi as usize];
            let taken = child.map(|m| {
                let slot = g.members.len();
                g.members.push(m);
                if lv > 0 && slot % RUN == 0 {
                    g.runs.push(Bounds::new());
                }
                (m, slot as u32)
            });
            if let (Some((m, slot)), true) = (taken, lv > 0) {
                self.levels[lv - 1][m as usize].slot = slot;
            }
            child = created.then_some(gi);
        }
        self.stale.push(at.map(|g| g as u32));
        at
    }

    /// Adds the points of a polyline, sampled at most `step` mm apart.
    pub fn insert_polyline(&mut self, pts: &[Vector3<f64>], step: f64, kind: ObstacleKind) {
        self.insert_polyline_along(pts, &[], step, kind);
    }

    /// [`Obstacles::insert_polyline`] of a polyline whose vertex k was laid down along
    /// `ups[k]` (as [`Obstacles::insert_along`]; a sample between two vertices along the
    /// nearer one's, zero past the end of `ups`).
    pub fn insert_polyline_along(
        &mut self,
        pts: &[Vector3<f64>],
        ups: &[Vector3<f64>],
        step: f64,
        kind: ObstacleKind,
    ) {
        let up = |k: usize| ups.get(k).copied().unwrap_or_else(Vector3::zeros);
        if let Some(p0) = pts.first() {
            self.push(*p0, &up(0), kind);
        }
        for (i, w) in pts.windows(2).enumerate() {
            let n = ((w[1] - w[0]).norm() / step).ceil().max(1.0) as usize;
            let (u0, u1) = (up(i), up(i + 1));
            for k in 1..=n {
                let u = if 2 * k <= n { &u0 } else { &u1 };
                self.push(w[0] + (w[1] - w[0]) * (k as f64 / n as f64), u, kind);
            }
        }
        self.settle();
    }

    /// Moves every point of `other` in here, as `kind` (`None`: each as the kind it has there).
    /// The same structure as inserting them one by one in `other`'s order, built a cell at a
    /// time: `other`'s cells in the order it made them (the order of their first points) are
    /// made here in that order where new, each block and super-block where its first cell is
    /// (its first point's), and every cell's points are appended in order, its box grown by
    /// the other cell's (and the groups and runs over it by the settle).
    pub fn absorb(&mut self, other: &Obstacles, kind: Option<ObstacleKind>) {
        let off = self.pts.len() as u32;
        self.pts.extend_from_slice(&other.pts);
        match kind {
            Some(k) => self.kind.extend(std::iter::repeat_n(k, other.kind.len())),
            None => self.kind.extend_from_slice(&other.kind),
        }
        self.last = None;
        for cell in &other.levels[0] {
            let at = self.link(cell.key, None);
            let here = &mut self.levels[0][at[0]];
            here.members.extend(cell.members.iter().map(|&m| m + off));
            here.bounds.grow_box(&cell.bounds);
            // the slab its points, added one by one, would have grown it to: the other
            // cell's own where this one is new (its first point's direction), else this one's
            // direction over those points in order
            if here.slab[3] == f64::NEG_INFINITY {
                here.slab = cell.slab;
            } else {
                let n = Vector3::new(here.slab[0], here.slab[1], here.slab[2]);
                for &m in &cell.members {
                    grow_slab(&mut here.slab, &other.pts[m as usize], &n);
                }
            }
        }
        self.settle();
    }

    /// The blocks holding a point [`Obstacles::first_hit`] could return at any pose whose
    /// rotation lies within `spread` of `r` (a bound on the spectral norm of the difference of
    /// the two matrices; 0 for poses at `r` itself) with the tip in the box `[lo, hi]` (table
    /// frame) and at least `floor` high along `r`'s third row (machine up, in the table frame),
    /// into `out` (cleared first) as (super-block, block) in the order `first_hit` visits them:
    /// blocks with a point more than `shape.above` over that floor (less 1e-6 mm, far above the
    /// rounding of either side) that the head does not certainly miss from every tip of the box
    /// (each group's box grown by the tips' box's half extents and tested from its centre,
    /// [`Bounds::misses`]; the same margins as `first_hit`'s own tests, and 1e-9 mm more on the
    /// growth).
    ///
    /// A pose at rotation r′ sees a point p where a pose at `r` with the same tip sees
    /// p′ = tip + rᵀr′(p − tip), and |p′ − p| = |(r′ − r)(p − tip)| ≤ `spread`·|p − tip|. So
    /// every group is grown by `spread` times its farthest reach from the tips' box (and a
    /// relative 1e-9, over the rounding of that bound) before the tests at `r`: what they rule
    /// out, no pose of the spread meets. With `spread` 0 the growth is 0 and the tests are
    /// those of one rotation.
    ///
    /// `first_hit` meets only points more than `shape.above` over its tip and inside the head,
    /// and returns the first it meets in its order (its pruning skips only points it cannot
    /// meet); so searching these blocks alone in that order ([`Obstacles::first_hit_in`], at
    /// each pose's own rotation) gives its answer. For a run of poses at one rotation (a
    /// straight pipe's path), or at rotations a little apart (a bent one's), one such pass
    /// leaves out, for all of them, the cells of beads beside and below the tip, whose boxes
    /// reach over the tip plane though none of their points do: on a convex part only the
    /// table rises over it.
    #[allow(clippy::too_many_arguments)]
    pub fn reachable_blocks(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        spread: f64,
        floor: f64,
        lo: &Vector3<f64>,
        hi: &Vector3<f64>,
        out: &mut Vec<(u32, u32)>,
    ) {
        out.clear();
        let up = &Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let level = floor + shape.above - 1e-6;
        // a group's box grown by the tips' box's half extents (and 1e-9 mm, over the rounding
        // of the growth) holds it as seen from every tip of that box, measured from the box's
        // centre
        let (tc, th) = (0.5 * (lo + hi), 0.5 * (hi - lo) + Vector3::repeat(1e-9));
        let th_norm = th.norm();
        // how far a point of the box `b` may seem to move under the spread of rotations: its
        // farthest distance from a tip, times the spread
        let moved = |b: &Bounds| {
            // `rho` is the half diagonal |half|
            turned_by(spread, (b.c - tc).norm() + b.rho + th_norm)
        };
        // certainly holds no such point: wholly under the level, or missed from every tip
        let out_of = |b: &Bounds| {
            let e = moved(b);
            up.dot(&b.c) + b.reach_along(up) + e <= level || {
                let grow = th + Vector3::repeat(e);
                let mut g = Bounds {
                    lo: b.lo - grow,
                    hi: b.hi + grow,
                    ..Bounds::new()
                };
                g.settle();
                g.misses(shape, r, up, &tc)
            }
        };
        for si in kept_runs(&self.roots, &self.root_runs, &out_of) {
            let sb = &self.levels[2][si as usize];
            if out_of(&sb.bounds) {
                continue;
            }
            for bi in kept_runs(&sb.members, &sb.runs, &out_of) {
                let b = &self.levels[1][bi as usize];
                if out_of(&b.bounds) {
                    continue;
                }
                let holds = kept_runs(&b.members, &b.runs, &out_of).any(|ci| {
                    let cell = &self.levels[0][ci as usize];
                    let e = moved(&cell.bounds);
                    // its slab bounds up · p over its points: none rises over the level when
                    // the bound, so raised, does not
                    cell.bounds.slab_top(&cell.slab, up) + e > level
                        && !out_of(&cell.bounds)
                        && cell
                            .members
                            .iter()
                            .any(|&pi| up.dot(&self.pts[pi as usize]) + e > level)
                });
                if holds {
                    out.push((si, bi));
                }
            }
        }
    }

    /// [`Obstacles::first_hit`] in the blocks `blocks` alone ((super-block, block) in its order),
    /// with the same tests: its answer when they hold every point it could return
    /// ([`Obstacles::reachable_blocks`]).
    pub fn first_hit_in(
        &self,
        blocks: &[(u32, u32)],
        shape: &HeadShape,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let mut k = 0;
        while k < blocks.len() {
            let si = blocks[k].0;
            let same = blocks[k..].iter().take_while(|b| b.0 == si).count();
            let run = &blocks[k..k + same];
            k += same;
            if self.levels[2][si as usize].bounds.misses(shape, r, &up, tp) {
                continue;
            }
            for &(_, bi) in run {
                if let Some(h) = self.hit_in_block(bi, shape, r, &up, tp) {
                    return Some(h);
                }
            }
        }
        None
    }

    /// The first point of block `bi` inside `shape` ([`Obstacles::first_hit`]'s search of
    /// one block).
    #[inline]
    fn hit_in_block(
        &self,
        bi: u32,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        up: &Vector3<f64>,
        tp: &Vector3<f64>,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        let b = &self.levels[1][bi as usize];
        if b.bounds.misses(shape, r, up, tp) {
            return None;
        }
        for ci in unmissed_runs(&b.members, &b.runs, shape, r, up, tp) {
            let cell = &self.levels[0][ci as usize];
            // no point of the cell more than `shape.above` over the tip (by its slab, with the
            // margin of `misses`' own plane test), or the head certainly misses its box
            if cell.bounds.slab_top(&cell.slab, up) - up.dot(tp) + PLANE_SLACK_MM <= shape.above
                || cell.bounds.misses(shape, r, up, tp)
            {
                continue;
            }
            for &pi in &cell.members {
                let d = self.pts[pi as usize] - tp;
                // height over the tip first: most points are below the tip plane
                if up.dot(&d) <= shape.above {
                    continue;
                }
                let q = r * d;
                if let Some(part) = shape.hit(&q) {
                    return Some((part, self.kind[pi as usize], q));
                }
            }
        }
        None
    }

    /// The first obstacle point inside `shape` with the tip at table-frame `tp` and `r` the
    /// rotation from table-frame to machine directions: (head part, what, tip-frame point).
    pub fn first_hit(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // every level's members in order, a run of them passed over when its bounds miss
        for si in unmissed_runs(&self.roots, &self.root_runs, shape, r, &up, tp) {
            let sb = &self.levels[2][si as usize];
            if sb.bounds.misses(shape, r, &up, tp) {
                continue;
            }
            for bi in unmissed_runs(&sb.members, &sb.runs, shape, r, &up, tp) {
                if let Some(h) = self.hit_in_block(bi, shape, r, &up, tp) {
                    return Some(h);
                }
            }
        }
        None
    }
}
