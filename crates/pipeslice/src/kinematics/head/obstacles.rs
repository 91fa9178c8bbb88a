//! The obstacles (printed beads, support, table points) in groups with boxes and spheres, and the
//! first one a head pose meets.

use super::*;
#[allow(unused_imports)]
use pipeslice_geom::grid::floor_i64;

/// A group of points with its bounding box and the box's bounding sphere (kept up to date on
/// every insert: a pose test reads them millions of times).
#[derive(Debug, Clone)]
pub(super) struct Group {
    pub(super) lo: Vector3<f64>,
    pub(super) hi: Vector3<f64>,
    /// Centre of the box (and of the sphere).
    pub(super) c: Vector3<f64>,
    /// Half the box's extent per axis.
    pub(super) half: Vector3<f64>,
    /// Radius of the sphere: half the box's diagonal.
    pub(super) rho: f64,
    /// Indices: into `Obstacles::pts` for cells, into `Obstacles::cells` for blocks.
    pub(super) members: Vec<u32>,
}

/// Slack of the plane pre-test in [`Obstacles::first_hit`], mm: far above the rounding of the
/// box's projection, far below any distance that matters.
pub(super) const PLANE_SLACK_MM: f64 = 1e-9;

impl Group {
    pub(super) fn new() -> Group {
        Group {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
            c: Vector3::zeros(),
            half: Vector3::zeros(),
            rho: 0.0,
            members: Vec::new(),
        }
    }
    pub(super) fn grow(&mut self, p: &Vector3<f64>) {
        self.lo = self.lo.inf(p);
        self.hi = self.hi.sup(p);
        self.c = 0.5 * (self.lo + self.hi);
        self.half = 0.5 * (self.hi - self.lo);
        self.rho = 0.5 * (self.hi - self.lo).norm();
    }

    /// Whether the group certainly misses `shape` with the tip at `tp`, `r` the rotation and
    /// `up` its last row (the nozzle axis in the table frame). First the box's highest point
    /// over the tip plane along `up` (no point of it counts when that is at most
    /// `shape.above`: the test every point makes first), then the sphere against the head's
    /// parts ([`HeadShape::misses_sphere`]).
    #[inline]
    pub(super) fn misses(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        up: &Vector3<f64>,
        tp: &Vector3<f64>,
    ) -> bool {
        let d = self.c - tp;
        let reach = up.x.abs() * self.half.x + up.y.abs() * self.half.y + up.z.abs() * self.half.z;
        if up.dot(&d) + reach + PLANE_SLACK_MM <= shape.above {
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

/// Obstacle points in the table frame in a three-level grid (cells of [`Obstacles::CELL_MM`],
/// blocks of 4³ cells, super-blocks of 4³ blocks); a pose test rejects whole groups by their
/// bounding spheres against each head part's extent.
#[derive(Debug, Clone)]
pub struct Obstacles {
    pub(super) pts: Vec<Vector3<f64>>,
    pub(super) kind: Vec<ObstacleKind>,
    /// Level 0: cells (members: points); 1: blocks (members: cells); 2: super-blocks (blocks).
    pub(super) levels: [Vec<Group>; 3],
    pub(super) index: [HashMap<[i64; 3], u32>; 3],
    /// Super-blocks in the order they were made (iteration order, deterministic).
    pub(super) roots: Vec<u32>,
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
        if !p.iter().all(|v| v.is_finite()) {
            return;
        }
        let key0 = p.map(|v| floor_i64(v / Self::CELL_MM));
        let keys = [
            [key0.x, key0.y, key0.z],
            [key0.x, key0.y, key0.z].map(|k| k.div_euclid(4)),
            [key0.x, key0.y, key0.z].map(|k| k.div_euclid(16)),
        ];
        let idx = self.pts.len() as u32;
        self.pts.push(p);
        self.kind.push(kind);
        // the group of each level, made (and linked into its parent) when new
        let mut child = Some(idx);
        for (lv, key) in keys.iter().enumerate() {
            let (gi, created) = match self.index[lv].get(key) {
                Some(&gi) => (gi, false),
                None => {
                    let gi = self.levels[lv].len() as u32;
                    self.levels[lv].push(Group::new());
                    self.index[lv].insert(*key, gi);
                    if lv == 2 {
                        self.roots.push(gi);
                    }
                    (gi, true)
                }
            };
            let g = &mut self.levels[lv][gi as usize];
            if let Some(m) = child {
                g.members.push(m);
            }
            g.grow(&p);
            child = created.then_some(gi);
        }
    }

    /// Adds the points of a polyline, sampled at most `step` mm apart.
    pub fn insert_polyline(&mut self, pts: &[Vector3<f64>], step: f64, kind: ObstacleKind) {
        if let Some(p0) = pts.first() {
            self.insert(*p0, kind);
        }
        for w in pts.windows(2) {
            let n = ((w[1] - w[0]).norm() / step).ceil().max(1.0) as usize;
            for k in 1..=n {
                self.insert(w[0] + (w[1] - w[0]) * (k as f64 / n as f64), kind);
            }
        }
    }

    /// Moves every point of `other` in here, as `kind`.
    pub fn absorb(&mut self, other: &Obstacles, kind: ObstacleKind) {
        for p in &other.pts {
            self.insert(*p, kind);
        }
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
        for &si in &self.roots {
            let sb = &self.levels[2][si as usize];
            if sb.misses(shape, r, &up, tp) {
                continue;
            }
            for &bi in &sb.members {
                let b = &self.levels[1][bi as usize];
                if b.misses(shape, r, &up, tp) {
                    continue;
                }
                for &ci in &b.members {
                    let cell = &self.levels[0][ci as usize];
                    if cell.misses(shape, r, &up, tp) {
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
            }
        }
        None
    }
}
