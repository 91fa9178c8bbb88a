//! The print head as the motion planner sees it, and what is already there around it, in the
//! *table frame* (the part frame lifted by the standoff: the table surface is z = 0).
//!
//! - [`Clearance`]: how high the tip must be to turn A and C, travel and descend between paths.
//! - [`HeadShape`]: the head's solids in the tip frame (nozzle cone, heater block, carriage, as
//!   in `[head]`), grown as `pipeslice check` grows them (half a bead; the cone by half the
//!   bead's flat top) plus a planning margin, so a pose the planner finds clear is clear for the
//!   check too.
//! - [`Obstacles`]: points of what the head may meet (the table disc, the support tube, the axial
//!   layers and paths already printed) in a two-level grid, for pose tests.
//! - [`avoid_path`]: collision-aware orientation along one axial path. Where the nozzle on the
//!   normal (or at the least lean the A range allows) would meet something, orientations around
//!   it are sampled (azimuth × tilt in a cone up to the head's lean budget), the colliding ones
//!   dropped, and the smoothest sequence chosen by a shortest path over the samples per point
//!   (dynamic programming: least excess lean plus least |ΔA| + |ΔC| between points), after
//!   Zhang et al., "Singularity-aware motion planning for multi-axis additive manufacturing",
//!   IEEE RA-L 6(4), 2021 (their graph search over sampled orientations per waypoint).

use super::orient::{axes_for_direction, nearest_reachable, Oriented, TiltSide};
use super::{wrap_deg, Axes, Kinematics};
use crate::profile::{Head, Profile};
use nalgebra::{Matrix3, Point3, Vector3};
use std::collections::HashMap;

/// Obstacles for clearance heights, in the *table frame* (the part frame shifted up by the
/// standoff, so the table surface is z = 0): the part's surface, the support tube, and the table
/// disc, decimated to one representative per voxel.
///
/// The head is modelled as in `[head]`: a nozzle cone from the tip flat to `nozzle_diameter` at
/// `nozzle_length`, the heater block box above it and the carriage box above that, all centred on
/// the nozzle axis. A point at horizontal offset (dx, dy) from the axis needs the tip at least
/// `clearance` below its height minus the lowest head part above that offset.
pub(crate) struct Clearance {
    points: Vec<Point3<f64>>,
    /// The same points grouped by [`CHUNK_MM`] cubes: (box low, box high, range into
    /// `chunk_points`), so [`Clearance::transition_z`] skips a cube that cannot raise the need.
    chunks: Vec<(Vector3<f64>, Vector3<f64>, std::ops::Range<usize>)>,
    chunk_points: Vec<Point3<f64>>,
    /// Added to the highest need: `process.clearance` plus the voxel's diagonal, mm.
    pub(crate) margin: f64,
    voxel: f64,
    head: crate::profile::Head,
    /// `head.reach()`, the cone's largest radius and the heights of the heater block and the
    /// carriage above the tip, kept: `need` runs millions of times.
    reach: f64,
    cone_r: f64,
    block_z: f64,
    carriage_z: f64,
}

impl Clearance {
    pub(crate) fn new(
        table_points: impl Iterator<Item = Point3<f64>>,
        profile: &Profile,
    ) -> Clearance {
        const VOXEL: f64 = 1.0;
        let mut seen = std::collections::BTreeSet::new();
        let mut points = Vec::new();
        for v in table_points {
            let key = (
                (v.x / VOXEL).floor() as i64,
                (v.y / VOXEL).floor() as i64,
                (v.z / VOXEL).floor() as i64,
            );
            if seen.insert(key) {
                points.push(v);
            }
        }
        points.sort_by(|a, b| {
            a.z.total_cmp(&b.z)
                .then(a.x.total_cmp(&b.x))
                .then(a.y.total_cmp(&b.y))
        });
        let (chunks, chunk_points) = chunked(&points);
        Clearance {
            points,
            chunks,
            chunk_points,
            margin: profile.process.clearance + VOXEL * 3f64.sqrt(),
            voxel: VOXEL,
            head: profile.head.clone(),
            reach: profile.head.reach(),
            cone_r: 0.5
                * profile
                    .head
                    .nozzle_diameter
                    .max(profile.head.nozzle_tip_diameter),
            block_z: profile.head.block_z().0,
            carriage_z: profile.head.carriage_z().0,
        }
    }

    /// Raises `top` to what point `m` needs when the nozzle axis passes over the segment
    /// a–b (a point when both ends coincide): `m.z` minus the lowest head part that passes over
    /// it — the cone by the point's distance from the segment, the heater block and carriage as
    /// axis-aligned boxes swept along it — all grown by the voxel size.
    pub(crate) fn need(&self, m: &Vector3<f64>, a: (f64, f64), b: (f64, f64), top: &mut f64) {
        // no head part is below the tip: a point lower than the current need changes nothing
        if m.z <= *top {
            return;
        }
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let v = self.voxel;
        let hd = &self.head;
        let reach = self.reach;
        // quick reject: outside the swept bounding box of the widest head part
        let (lo_x, hi_x) = (a.0.min(b.0) - reach - v, a.0.max(b.0) + reach + v);
        let (lo_y, hi_y) = (a.1.min(b.1) - reach - v, a.1.max(b.1) + reach + v);
        if m.x < lo_x || m.x > hi_x || m.y < lo_y || m.y > hi_y {
            return;
        }
        // nozzle cone: radial, by the distance to the segment
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((m.x - a.0) * dx + (m.y - a.1) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (ex, ey) = (m.x - a.0 - t * dx, m.y - a.1 - t * dy);
        let e2 = ex * ex + ey * ey;
        let mut h = if e2 <= (self.cone_r + v).powi(2) {
            let d = (e2.sqrt() - v).max(0.0);
            hd.cone_height_at(d).unwrap_or(f64::INFINITY)
        } else {
            f64::INFINITY
        };
        let swept = |hx: f64, hy: f64| -> bool {
            let mut lo = 0.0f64;
            let mut hi = 1.0f64;
            for (mk, ak, dk, hk) in [(m.x, a.0, dx, hx + v), (m.y, a.1, dy, hy + v)] {
                if dk == 0.0 {
                    if (mk - ak).abs() > hk {
                        return false;
                    }
                } else {
                    let t0 = (mk - ak - hk) / dk;
                    let t1 = (mk - ak + hk) / dk;
                    lo = lo.max(t0.min(t1));
                    hi = hi.min(t0.max(t1));
                }
            }
            lo <= hi
        };
        let block_z = self.block_z;
        if h > block_z
            && m.z - block_z > *top
            && swept(0.5 * hd.heater_block[0], 0.5 * hd.heater_block[1])
        {
            h = block_z;
        }
        let carriage_z = self.carriage_z;
        if h > carriage_z && swept(0.5 * hd.carriage[0], 0.5 * hd.carriage[1]) {
            h = carriage_z;
        }
        if h.is_finite() && m.z - h > *top {
            *top = m.z - h;
        }
    }

    /// Lowest safe tip Z to turn A and C from `from`'s to `(a, c)` at `from`'s XY, travel to
    /// `to`'s XY and descend there.
    pub(crate) fn transition_z(
        &self,
        kin: &Kinematics,
        from: Axes,
        (a, c): (f64, f64),
        to: &Point3<f64>,
    ) -> f64 {
        let turn = (c - from.c).abs().max((a - from.a).abs());
        let steps = (turn.ceil() as usize).max(1);
        let off_at =
            |a: f64| kin.pivot + kin.rotation_a(a) * Vector3::new(0.0, 0.0, kin.table_offset);
        let here = (from.x, from.y);
        let mut top = f64::NEG_INFINITY;
        // Only points near the head matter. A point's machine coordinate along the table normal
        // n = R_a·ez is off·n + p.z whatever C is; with n horizontal (A = ±90° throughout) a
        // point farther than the head's reach from the travel along n cannot be under the head.
        // The points are sorted by z, so that is a slice.
        let n = kin.rotation_a(a) * Vector3::z();
        let range = if n.z.abs() < 1e-9 && (a - from.a).abs() < 1e-9 {
            let off = off_at(a);
            let r = self.reach + self.voxel;
            let a_n = here.0 * n.x + here.1 * n.y - off.dot(&n);
            let b_n = to.x * n.x + to.y * n.y - off.dot(&n);
            let lo = a_n.min(b_n) - r;
            let hi = a_n.max(b_n) + r;
            let i0 = self.points.partition_point(|p| p.z < lo);
            let i1 = self.points.partition_point(|p| p.z <= hi);
            i0..i1.max(i0)
        } else {
            0..self.points.len()
        };
        // the points in `range` (the slice by z above), cube by cube: the need is a maximum,
        // so the order does not change it, and a cube that cannot raise it (its highest point
        // at most the need so far, or outside the quick-reject box of `need`) is skipped
        let (z_lo, z_hi) = match (range.start, range.end) {
            (i0, i1) if i0 < i1 => (self.points[i0].z, self.points[i1 - 1].z),
            _ => return f64::NEG_INFINITY,
        };
        let whole = range.len() == self.points.len();
        let reach = self.reach + self.voxel;
        let sweep = |r: &Matrix3<f64>, off: &Vector3<f64>, b: (f64, f64), top: &mut f64| {
            let (lo_x, hi_x) = (here.0.min(b.0) - reach, here.0.max(b.0) + reach);
            let (lo_y, hi_y) = (here.1.min(b.1) - reach, here.1.max(b.1) + reach);
            let ra = r.abs();
            for (clo, chi, rg) in &self.chunks {
                if clo.z > z_hi || chi.z < z_lo {
                    continue;
                }
                let c = r * (0.5 * (clo + chi)) + off;
                let e = ra * (0.5 * (chi - clo));
                let slack = CHUNK_SLACK_MM;
                if c.z + e.z + slack <= *top
                    || c.x + e.x + slack < lo_x
                    || c.x - e.x - slack > hi_x
                    || c.y + e.y + slack < lo_y
                    || c.y - e.y - slack > hi_y
                {
                    continue;
                }
                for p in &self.chunk_points[rg.clone()] {
                    if whole || (p.z >= z_lo && p.z <= z_hi) {
                        // its height first: a point below the need so far (by the cubes'
                        // slack, far above rounding) is one `need` returns on at once
                        let z = r[(2, 0)] * p.x + r[(2, 1)] * p.y + r[(2, 2)] * p.z + off.z;
                        if z + CHUNK_SLACK_MM <= *top {
                            continue;
                        }
                        self.need(&(r * p.coords + off), here, b, top);
                    }
                }
            }
        };
        // the turn at the current XY, in steps of at most 1° (the last step is the new A, C)
        for s in 0..steps {
            let f = s as f64 / steps as f64;
            let (as_, cs) = (from.a + (a - from.a) * f, from.c + (c - from.c) * f);
            let r = *kin.rotation(as_, cs).matrix();
            let off = off_at(as_);
            sweep(&r, &off, here, &mut top);
        }
        // at the new A, C: the end of the turn, the travel over the segment, and the descent
        let r = *kin.rotation(a, c).matrix();
        let off = off_at(a);
        sweep(&r, &off, (to.x, to.y), &mut top);
        if top.is_finite() {
            top + self.margin
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// Edge of the cubes of [`Clearance`]'s point groups, mm.
const CHUNK_MM: f64 = 6.0;
/// Slack of a cube's bounds in [`Clearance::transition_z`], mm: far above their rounding.
const CHUNK_SLACK_MM: f64 = 1e-6;

/// `points` grouped by [`CHUNK_MM`] cubes, in the order the cubes are first met: each cube's
/// bounding box and its range in the returned points.
#[allow(clippy::type_complexity)]
fn chunked(
    points: &[Point3<f64>],
) -> (
    Vec<(Vector3<f64>, Vector3<f64>, std::ops::Range<usize>)>,
    Vec<Point3<f64>>,
) {
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    let mut members: Vec<Vec<Point3<f64>>> = Vec::new();
    for p in points {
        let key = [p.x, p.y, p.z].map(|v| (v / CHUNK_MM).floor() as i64);
        let k = *index.entry(key).or_insert_with(|| {
            members.push(Vec::new());
            members.len() - 1
        });
        members[k].push(*p);
    }
    let mut chunks = Vec::with_capacity(members.len());
    let mut flat = Vec::with_capacity(points.len());
    for m in members {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in &m {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let start = flat.len();
        flat.extend(m);
        chunks.push((lo, hi, start..flat.len()));
    }
    (chunks, flat)
}

/// Points on the table disc (table frame: its top at z = 0, its bottom at −`table.thickness`),
/// in rings `spacing` mm apart on both faces, and with `rim` also around its edge.
pub(crate) fn table_points(profile: &Profile, spacing: f64, rim: bool) -> Vec<Point3<f64>> {
    let table = &profile.table;
    let rt = 0.5 * table.diameter;
    let rings = (rt / spacing).ceil() as usize;
    let mut out = Vec::new();
    let ring = |r: f64, zs: &[f64], out: &mut Vec<Point3<f64>>| {
        let n = ((std::f64::consts::TAU * r / spacing).ceil() as usize).max(1);
        for k in 0..n {
            let phi = std::f64::consts::TAU * k as f64 / n as f64;
            for &z in zs {
                out.push(Point3::new(r * phi.cos(), r * phi.sin(), z));
            }
        }
    };
    for i in 0..=rings {
        let r = rt * i as f64 / rings.max(1) as f64;
        ring(r, &[0.0, -table.thickness], &mut out);
    }
    if rim {
        let nz = (table.thickness / spacing).ceil().max(1.0) as usize;
        let zs: Vec<f64> = (1..nz)
            .map(|i| -table.thickness * i as f64 / nz as f64)
            .collect();
        ring(rt, &zs, &mut out);
    }
    out
}

/// Which part of the head.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadPart {
    /// The nozzle cone, from the tip flat to the heater block.
    Cone,
    /// The heater block, `head.nozzle_length` above the tip.
    Block,
    /// The carriage, above the heater block.
    Carriage,
}

impl HeadPart {
    /// In words.
    pub fn name(self) -> &'static str {
        match self {
            HeadPart::Cone => "nozzle cone",
            HeadPart::Block => "heater block",
            HeadPart::Carriage => "carriage",
        }
    }
}

/// What an obstacle point belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleKind {
    /// The rotary table disc.
    Table,
    /// The support tube.
    Support,
    /// An axial layer printed before this one.
    EarlierLayer,
    /// A path of this layer printed before this one.
    EarlierPath,
    /// This path's own stretch printed before (more than the check's ignored distance back).
    ThisPath,
}

impl ObstacleKind {
    /// In words.
    pub fn name(self) -> &'static str {
        match self {
            ObstacleKind::Table => "the table",
            ObstacleKind::Support => "the support tube",
            ObstacleKind::EarlierLayer => "an axial layer printed before",
            ObstacleKind::EarlierPath => "a path of this layer printed before",
            ObstacleKind::ThisPath => "this path's own stretch printed before",
        }
    }
}

/// Planning margin added to the head's boxes (heater block, carriage) beyond the check's growth,
/// mm: half the 1 mm spacing of the obstacle samples along a path, plus the firmware's
/// interpolation between planned points.
pub const BOX_MARGIN_MM: f64 = 0.5;
/// Planning margin added to the nozzle cone's radius beyond the check's growth, mm (the cone
/// works beside the beads: a larger margin would make every pose next to a bead collide).
pub const CONE_MARGIN_MM: f64 = 0.1;

/// The head's solids in the tip frame (machine axes, origin at the tip), grown like
/// `pipeslice check`'s (boxes by half a bead width, the cone by half the bead's flat top, only
/// material more than a layer above the tip plane counts) plus [`BOX_MARGIN_MM`] and
/// [`CONE_MARGIN_MM`].
#[derive(Debug, Clone)]
pub struct HeadShape {
    head: Head,
    /// Growth of the boxes, mm.
    grow: f64,
    /// Growth of the cone's radius, mm.
    grow_cone: f64,
    /// Material counts only above this height over the tip, mm.
    above: f64,
    /// Largest horizontal reach of any grown solid from the nozzle axis, mm.
    lateral: f64,
    /// Highest point of the grown head above the tip, mm.
    top: f64,
    /// Per solid (cone, block, carriage): lowest and highest height above the tip and largest
    /// distance from the nozzle axis, grown, mm.
    zones: [(f64, f64, f64); 3],
    /// Per solid (cone, block, carriage): half sizes in x and y and the heights of a box that
    /// holds it, grown, mm.
    boxes: [(f64, f64, f64, f64); 3],
}

impl HeadShape {
    /// The head of `profile`.
    pub fn new(profile: &Profile) -> HeadShape {
        let p = &profile.process;
        let grow = 0.5 * p.path_width + BOX_MARGIN_MM;
        let grow_cone = 0.5 * (p.path_width - p.layer_height.min(p.support_layer_height)).max(0.0)
            + CONE_MARGIN_MM;
        let above = p.layer_height.max(p.support_layer_height);
        HeadShape::with_head(profile.head.clone(), grow, grow_cone, above)
    }

    fn with_head(head: Head, grow: f64, grow_cone: f64, above: f64) -> HeadShape {
        let lateral = (head.reach() + grow).max(head.cone_radius_at(f64::INFINITY) + grow_cone);
        let top = head.carriage_z().1 + grow;
        let (b0, b1) = head.block_z();
        let (c0, c1) = head.carriage_z();
        let half_diag = |s: [f64; 3]| (0.5 * s[0] + grow).hypot(0.5 * s[1] + grow);
        let zones = [
            (
                above,
                head.nozzle_length,
                head.cone_radius_at(f64::INFINITY)
                    .max(head.cone_radius_at(0.0))
                    + grow_cone,
            ),
            (b0 - grow, b1 + grow, half_diag(head.heater_block)),
            (c0 - grow, c1 + grow, half_diag(head.carriage)),
        ];
        let cone_r = zones[0].2;
        let g = grow;
        let boxes = [
            (cone_r, cone_r, above, head.nozzle_length),
            (
                0.5 * head.heater_block[0] + g,
                0.5 * head.heater_block[1] + g,
                b0 - g,
                b1 + g,
            ),
            (
                0.5 * head.carriage[0] + g,
                0.5 * head.carriage[1] + g,
                c0 - g,
                c1 + g,
            ),
        ];
        HeadShape {
            head,
            grow,
            grow_cone,
            above,
            lateral,
            top,
            zones,
            boxes,
        }
    }

    /// The same head with a nozzle `length` mm long (the heater block and carriage that far
    /// above the tip, the cone as wide at its top).
    pub fn with_nozzle_length(&self, length: f64) -> HeadShape {
        let mut head = self.head.clone();
        head.nozzle_length = length;
        HeadShape::with_head(head, self.grow, self.grow_cone, self.above)
    }

    /// The nozzle length, mm.
    pub fn nozzle_length(&self) -> f64 {
        self.head.nozzle_length
    }

    /// The head part a tip-frame point `q` lies in, if any.
    pub fn hit(&self, q: &Vector3<f64>) -> Option<HeadPart> {
        if q.z <= self.above || q.z > self.top {
            return None;
        }
        let h = &self.head;
        let g = self.grow;
        if q.z <= h.nozzle_length {
            let r = h.cone_radius_at(q.z) + self.grow_cone;
            if q.x * q.x + q.y * q.y <= r * r {
                return Some(HeadPart::Cone);
            }
        }
        let in_box = |size: [f64; 3], z0: f64, z1: f64| {
            q.x.abs() <= 0.5 * size[0] + g && q.y.abs() <= 0.5 * size[1] + g && {
                q.z >= z0 - g && q.z <= z1 + g
            }
        };
        let (b0, b1) = h.block_z();
        if in_box(h.heater_block, b0, b1) {
            return Some(HeadPart::Block);
        }
        let (c0, c1) = h.carriage_z();
        if in_box(h.carriage, c0, c1) {
            return Some(HeadPart::Carriage);
        }
        None
    }

    /// Whether an axis-aligned tip-frame box (centre `q`, half extents `e`) certainly misses
    /// the head: it misses the cone's bounding box (a square of the cone's top radius from
    /// `above` to the nozzle length) and the heater block's and the carriage's grown boxes.
    /// Tighter than [`HeadShape::misses_sphere`] where a box's corner is not the
    /// circumscribed cylinder's (beside the carriage's corners, the table disc).
    fn misses_box(&self, q: &Vector3<f64>, e: &Vector3<f64>) -> bool {
        let s = PLANE_SLACK_MM;
        let (ax, ay) = (q.x.abs() - e.x - s, q.y.abs() - e.y - s);
        let (zlo, zhi) = (q.z - e.z - s, q.z + e.z + s);
        self.boxes
            .iter()
            .all(|&(hx, hy, z0, z1)| ax > hx || ay > hy || zhi < z0 || zlo > z1)
    }

    /// Whether a sphere (centre `q` in the tip frame, radius `rho`) certainly misses the head.
    fn misses_sphere(&self, q: &Vector3<f64>, rho: f64) -> bool {
        if q.z + rho <= self.above
            || q.z - rho > self.top
            || q.x * q.x + q.y * q.y > (self.lateral + rho).powi(2)
        {
            return true;
        }
        let lat2 = q.x * q.x + q.y * q.y;
        self.zones.iter().all(|&(z0, z1, lat)| {
            q.z + rho < z0 || q.z - rho > z1 || lat2 > (lat + rho) * (lat + rho)
        })
    }
}

/// A group of points with its bounding box and the box's bounding sphere (kept up to date on
/// every insert: a pose test reads them millions of times).
#[derive(Debug, Clone)]
struct Group {
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    /// Centre of the box (and of the sphere).
    c: Vector3<f64>,
    /// Half the box's extent per axis.
    half: Vector3<f64>,
    /// Radius of the sphere: half the box's diagonal.
    rho: f64,
    /// Indices: into `Obstacles::pts` for cells, into `Obstacles::cells` for blocks.
    members: Vec<u32>,
}

/// Slack of the plane pre-test in [`Obstacles::first_hit`], mm: far above the rounding of the
/// box's projection, far below any distance that matters.
const PLANE_SLACK_MM: f64 = 1e-9;

impl Group {
    fn new() -> Group {
        Group {
            lo: Vector3::repeat(f64::INFINITY),
            hi: Vector3::repeat(f64::NEG_INFINITY),
            c: Vector3::zeros(),
            half: Vector3::zeros(),
            rho: 0.0,
            members: Vec::new(),
        }
    }
    fn grow(&mut self, p: &Vector3<f64>) {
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
    fn misses(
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
    pts: Vec<Vector3<f64>>,
    kind: Vec<ObstacleKind>,
    /// Level 0: cells (members: points); 1: blocks (members: cells); 2: super-blocks (blocks).
    levels: [Vec<Group>; 3],
    index: [HashMap<[i64; 3], u32>; 3],
    /// Super-blocks in the order they were made (iteration order, deterministic).
    roots: Vec<u32>,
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
            index: [HashMap::new(), HashMap::new(), HashMap::new()],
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
        let key0 = p.map(|v| (v / Self::CELL_MM).floor() as i64);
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

/// Azimuths sampled around the normal by [`avoid_path`].
pub const AZIMUTHS: usize = 12;
/// Tilt steps sampled from the normal out to the head's lean budget by [`avoid_path`].
pub const TILTS: usize = 5;
/// Points on each side of a colliding stretch that are re-planned with it, so the lean eases in
/// and out instead of jumping.
pub const EASE_POINTS: usize = 8;
/// Cost of a degree of lean beyond the least the A range forces, against the squared machine
/// rotation (|ΔA| + |ΔC|)², degrees², between consecutive points.
const LEAN_WEIGHT: f64 = 4.0;

/// What [`avoid_path`] needs to test poses along a path.
pub struct PoseTest<'a> {
    /// The machine.
    pub kin: &'a Kinematics,
    /// The head.
    pub shape: &'a HeadShape,
    /// Part frame → table frame (the standoff).
    pub lift: Vector3<f64>,
    /// The A range on the tilt's side.
    pub side: TiltSide,
    /// Half the nozzle flat, mm: the tip is raised by `flat_r·sin(lean)`.
    pub flat_r: f64,
    /// The head's lean budget, degrees.
    pub budget_deg: f64,
    /// The path's own material this far behind the tip (machine X/Y/Z length, as `check`
    /// measures it) is ignored, mm.
    pub ignore_mm: f64,
}

/// A path point where no orientation within the lean budget is clear of obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Blocked {
    /// Index of the point along the path (bottom to top).
    pub index: usize,
    /// The head part that meets an obstacle at the least-lean orientation.
    pub part: HeadPart,
    /// What it meets.
    pub kind: ObstacleKind,
    /// Where, in the tip frame, mm.
    pub q: Vector3<f64>,
    /// The nozzle length (heater block and carriage that far above the tip) that would clear
    /// the least-lean orientation there, mm; `None` when no length up to 256 mm more does (the
    /// cone itself meets it).
    pub nozzle_length_mm: Option<f64>,
}

/// The orientations [`avoid_path`] chose for a path.
#[derive(Debug, Clone, PartialEq)]
pub struct Avoidance {
    /// The nozzle direction at every point (part frame, bottom to top).
    pub dirs: Vec<Vector3<f64>>,
    /// Points oriented off the least lean.
    pub moved: usize,
    /// Largest lean chosen beyond the least the A range forces, degrees.
    pub max_excess_deg: f64,
}

/// One sampled orientation at a path point.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    dir: Vector3<f64>,
    a: f64,
    c: Option<f64>,
    /// C used for the pose (the nominal path's where C is undefined), degrees.
    c_pose: f64,
    excess: f64,
}

impl PoseTest<'_> {
    /// The first obstacle the head meets with the nozzle along `dir` (lean `lean_rad` off the
    /// normal) at A, C over `o`'s layer point; `own` are this path's earlier samples
    /// (table frame, machine length along the path; oldest first) and `s_here` the length at
    /// this point.
    #[allow(clippy::too_many_arguments)]
    fn hit(
        &self,
        shape: &HeadShape,
        o: &Oriented,
        lean_rad: f64,
        a: f64,
        c: f64,
        grids: &[&Obstacles],
        own: &[(Vector3<f64>, f64)],
        s_here: f64,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        let tip = o.surface + o.normal * (self.flat_r * lean_rad.sin()) + self.lift;
        let tp = tip.coords;
        let r = *self.kin.rotation(a, c).matrix();
        for g in grids {
            if let Some(h) = g.first_hit(shape, &r, &tp) {
                return Some(h);
            }
        }
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // newest first: the stretch `check` ignores comes first
        for (p, _) in own
            .iter()
            .rev()
            .skip_while(|(_, s)| s_here - s <= self.ignore_mm)
        {
            let d = p - tp;
            if d.dot(&up) <= shape.above {
                continue;
            }
            let q = r * d;
            if let Some(part) = shape.hit(&q) {
                return Some((part, ObstacleKind::ThisPath, q));
            }
        }
        None
    }

    /// The orientations sampled around the normal at `o`: the least lean first, then tilts of
    /// budget·t/[`TILTS`] toward [`AZIMUTHS`] azimuths, each turned into the A range where it is
    /// out of it, those leaning more than the budget dropped, near-duplicates (0.5°) merged.
    fn candidates(&self, o: &Oriented, nominal_dir: &Vector3<f64>) -> Vec<Candidate> {
        let n = o.normal;
        let side = self.side;
        let mut out = vec![Candidate {
            dir: *nominal_dir,
            a: o.a_deg,
            c: Some(o.c_deg),
            c_pose: o.c_deg,
            excess: (o.lean_deg - o.forced_lean_deg).max(0.0),
        }];
        let helper = if n.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = n.cross(&helper).normalize();
        let v = n.cross(&u);
        let fallback = Vector3::new(n.x, n.y, 0.0)
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let dup = (0.5f64).to_radians().cos();
        for t in 1..=TILTS {
            let tau = (self.budget_deg * t as f64 / TILTS as f64).to_radians();
            for k in 0..AZIMUTHS {
                let phi = std::f64::consts::TAU * k as f64 / AZIMUTHS as f64;
                let d = n * tau.cos() + (u * phi.cos() + v * phi.sin()) * tau.sin();
                let d = nearest_reachable(&d, side.a_max_deg, &fallback);
                let lean = d.dot(&n).clamp(-1.0, 1.0).acos().to_degrees();
                if lean > self.budget_deg + 1e-6 || out.iter().any(|c| c.dir.dot(&d) > dup) {
                    continue;
                }
                let (a, c) = axes_for_direction(self.kin, &d, side.sign);
                out.push(Candidate {
                    dir: d,
                    a,
                    c,
                    c_pose: c.map_or(o.c_deg, |c| super::nearest_turn(c, o.c_deg)),
                    excess: (lean - o.forced_lean_deg).max(0.0),
                });
            }
        }
        out
    }

    /// The nozzle length that clears the pose (by doubling, then halving to 0.25 mm).
    #[allow(clippy::too_many_arguments)]
    fn clearing_length(
        &self,
        o: &Oriented,
        grids: &[&Obstacles],
        own: &[(Vector3<f64>, f64)],
        s_here: f64,
    ) -> Option<f64> {
        let l0 = self.shape.nozzle_length();
        let lean = o.lean_deg.to_radians();
        let clear = |l: f64| {
            self.hit(
                &self.shape.with_nozzle_length(l),
                o,
                lean,
                o.a_deg,
                o.c_deg,
                grids,
                own,
                s_here,
            )
            .is_none()
        };
        let mut bad = l0;
        let mut step = 1.0;
        let mut good = loop {
            if step > 256.0 {
                return None;
            }
            if clear(l0 + step) {
                break l0 + step;
            }
            bad = l0 + step;
            step *= 2.0;
        };
        while good - bad > 0.25 {
            let mid = 0.5 * (good + bad);
            if clear(mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        Some(good)
    }
}

/// Collision-aware orientation of one axial path (item 2 of issue 9).
///
/// `nominal` (the least-lean orientation, [`super::orient::orient_path`]) run
/// bottom to top; the path is printed top to bottom when `reverse`. Every point's nominal pose
/// is tested against `grids` (the table, the support, what is printed already) and against the
/// path's own earlier stretch. `Ok(None)`: all clear, keep the nominal. Otherwise each colliding
/// stretch, widened by [`EASE_POINTS`] on both sides, is re-planned: at each point the clear
/// samples of [`PoseTest::candidates`], and through them the sequence of least
/// Σ [`LEAN_WEIGHT`]·(lean − forced lean) + Σ (|ΔA| + |ΔC|)² (a shortest path over the
/// samples, dynamic programming; the stretch's ends stay at the nominal where they are inside
/// the path). `Err`: the points where no sample within the lean budget is clear.
pub fn avoid_path(
    t: &PoseTest<'_>,
    nominal: &[Oriented],
    nominal_dirs: &[Vector3<f64>],
    reverse: bool,
    grids: &[&Obstacles],
) -> Result<Option<Avoidance>, Vec<Blocked>> {
    let n = nominal.len().min(nominal_dirs.len());
    if n == 0 {
        return Ok(None);
    }
    // print order
    let order: Vec<usize> = if reverse {
        (0..n).rev().collect()
    } else {
        (0..n).collect()
    };
    // this path's own material: tips (and midpoints) in the table frame, with the machine
    // X/Y/Z length printed up to them (how `check` measures the stretch it ignores)
    let mut own: Vec<(Vector3<f64>, f64)> = Vec::with_capacity(2 * n);
    let mut s_at = vec![0.0f64; n];
    let mut s = 0.0;
    let mut prev: Option<(Vector3<f64>, Point3<f64>)> = None;
    for (k, &i) in order.iter().enumerate() {
        let o = &nominal[i];
        let tp = (o.tip + t.lift).coords;
        let m = t.kin.forward(&(o.tip + t.lift), o.a_deg, o.c_deg);
        if let Some((ptp, pm)) = prev {
            s += (m - pm).norm();
            own.push((0.5 * (ptp + tp), s - 0.5 * (m - pm).norm()));
        }
        s_at[k] = s;
        own.push((tp, s));
        prev = Some((tp, m));
    }
    // the samples behind position k (`own` runs in print order)
    let own_before = |k: usize| -> &[(Vector3<f64>, f64)] {
        let s_k = s_at[k];
        &own[..own.partition_point(|(_, s)| *s < s_k)]
    };
    let shape = t.shape;
    let mut colliding = vec![false; n];
    let mut owns: Vec<&[(Vector3<f64>, f64)]> = Vec::with_capacity(n);
    for (k, &i) in order.iter().enumerate() {
        let o = &nominal[i];
        let ob = own_before(k);
        colliding[k] = t
            .hit(
                shape,
                o,
                o.lean_deg.to_radians(),
                o.a_deg,
                o.c_deg,
                grids,
                ob,
                s_at[k],
            )
            .is_some();
        owns.push(ob);
    }
    if !colliding.iter().any(|c| *c) {
        return Ok(None);
    }
    // the stretches to re-plan (print positions)
    let mut in_window = vec![false; n];
    for k in (0..n).filter(|&k| colliding[k]) {
        for w in in_window
            .iter_mut()
            .take((k + EASE_POINTS + 1).min(n))
            .skip(k.saturating_sub(EASE_POINTS))
        {
            *w = true;
        }
    }
    let mut chosen: Vec<Vector3<f64>> = order.iter().map(|&i| nominal_dirs[i]).collect();
    let mut blocked = Vec::new();
    let mut moved = 0usize;
    let mut max_excess = 0.0f64;
    let mut k = 0;
    while k < n {
        if !in_window[k] {
            k += 1;
            continue;
        }
        let k0 = k;
        while k < n && in_window[k] {
            k += 1;
        }
        let k1 = k; // exclusive
                    // the clear samples at every point of the stretch
        let mut layers: Vec<Vec<Candidate>> = Vec::with_capacity(k1 - k0);
        for kk in k0..k1 {
            let i = order[kk];
            let o = &nominal[i];
            let pinned = (kk == k0 && k0 > 0) || (kk + 1 == k1 && k1 < n);
            let all = t.candidates(o, &nominal_dirs[i]);
            let clear: Vec<Candidate> = all
                .into_iter()
                .take(if pinned { 1 } else { usize::MAX })
                .filter(|c| {
                    let lean = c.dir.dot(&o.normal).clamp(-1.0, 1.0).acos();
                    t.hit(shape, o, lean, c.a, c.c_pose, grids, owns[kk], s_at[kk])
                        .is_none()
                })
                .collect();
            if clear.is_empty() {
                let lean = o.lean_deg.to_radians();
                let (part, kind, q) = t
                    .hit(shape, o, lean, o.a_deg, o.c_deg, grids, owns[kk], s_at[kk])
                    .unwrap_or((HeadPart::Cone, ObstacleKind::ThisPath, Vector3::zeros()));
                blocked.push(Blocked {
                    index: i,
                    part,
                    kind,
                    q,
                    nozzle_length_mm: t.clearing_length(o, grids, owns[kk], s_at[kk]),
                });
            }
            layers.push(clear);
        }
        if !blocked.is_empty() {
            continue;
        }
        // shortest path over the samples
        let step_cost = |p: &Candidate, c: &Candidate| {
            let da = (c.a - p.a).abs();
            let dc = match (p.c, c.c) {
                (Some(x), Some(y)) => wrap_deg(y - x).abs(),
                _ => 0.0,
            };
            (da + dc).powi(2)
        };
        let mut cost: Vec<Vec<f64>> = Vec::with_capacity(layers.len());
        let mut from: Vec<Vec<usize>> = Vec::with_capacity(layers.len());
        for (li, cands) in layers.iter().enumerate() {
            let mut cl = Vec::with_capacity(cands.len());
            let mut fl = Vec::with_capacity(cands.len());
            for c in cands {
                let node = LEAN_WEIGHT * c.excess;
                if li == 0 {
                    cl.push(node);
                    fl.push(0);
                    continue;
                }
                let (best, arg) = layers[li - 1]
                    .iter()
                    .zip(&cost[li - 1])
                    .enumerate()
                    .map(|(pi, (p, pc))| (pc + step_cost(p, c), pi))
                    .fold(
                        (f64::INFINITY, 0),
                        |acc, x| if x.0 < acc.0 { x } else { acc },
                    );
                cl.push(best + node);
                fl.push(arg);
            }
            cost.push(cl);
            from.push(fl);
        }
        let last = cost.len() - 1;
        let mut arg = cost[last]
            .iter()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |acc, (i, c)| {
                    if *c < acc.1 {
                        (i, *c)
                    } else {
                        acc
                    }
                },
            )
            .0;
        for li in (0..=last).rev() {
            let c = layers[li][arg];
            let kk = k0 + li;
            if arg != 0 {
                moved += 1;
                max_excess = max_excess.max(c.excess);
            }
            chosen[kk] = c.dir;
            arg = from[li][arg];
        }
    }
    if !blocked.is_empty() {
        return Err(blocked);
    }
    let mut dirs = vec![Vector3::zeros(); n];
    for (k, &i) in order.iter().enumerate() {
        dirs[i] = chosen[k];
    }
    Ok(Some(Avoidance {
        dirs,
        moved,
        max_excess_deg: max_excess,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::orient::{nearest_directions, orient_path};
    use crate::slicing::PathPoint;
    use nalgebra::Unit;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(9), cases: 64, ..ProptestConfig::default() })]
        /// The grid finds a point inside the head exactly when a brute-force scan does.
        #[test]
        fn first_hit_agrees_with_a_scan(
            seed in 0u64..1000, a in -130.0..130.0f64, c in -360.0..360.0f64,
            tx in -20.0..20.0f64, ty in -20.0..20.0f64, tz in -5.0..40.0f64,
        ) {
            let profile = Profile::embedded_default();
            let shape = HeadShape::new(&profile);
            let mut obs = Obstacles::new();
            let mut pts = Vec::new();
            let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let mut rnd = || {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((x >> 11) as f64 / (1u64 << 53) as f64) * 80.0 - 40.0
            };
            for _ in 0..400 {
                let p = Vector3::new(rnd(), rnd(), rnd() + 20.0);
                obs.insert(p, ObstacleKind::Support);
                pts.push(p);
            }
            let kin = Kinematics {
                a_axis: crate::profile::AAxis::X,
                pivot: Vector3::zeros(),
                table_offset: 0.0,
                a_sign: 1.0,
                c_sign: 1.0,
            };
            let r = *kin.rotation(a, c).matrix();
            let tp = Vector3::new(tx, ty, tz);
            let scan = pts.iter().any(|p| shape.hit(&(r * (p - tp))).is_some());
            prop_assert_eq!(obs.first_hit(&shape, &r, &tp).is_some(), scan);
        }
    }

    #[test]
    fn head_parts_and_growth() {
        let profile = Profile::embedded_default();
        let s = HeadShape::new(&profile);
        let h = &profile.head;
        // just above the tip plane on the axis: the cone; below it: nothing
        assert_eq!(s.hit(&Vector3::new(0.0, 0.0, 0.5)), Some(HeadPart::Cone));
        assert_eq!(s.hit(&Vector3::new(0.0, 0.0, 0.1)), None);
        // the heater block's corner, grown by half a bead and the margin
        let g = 0.5 * profile.process.path_width + BOX_MARGIN_MM;
        let z = h.nozzle_length + 1.0;
        let x = 0.5 * h.heater_block[0] + g - 1e-6;
        assert_eq!(s.hit(&Vector3::new(x, 0.0, z)), Some(HeadPart::Block));
        assert_eq!(s.hit(&Vector3::new(x + 2e-6, 0.0, z)), None);
        // the carriage, and a longer nozzle lifts it
        let zc = h.carriage_z().0 + 1.0;
        assert_eq!(
            s.hit(&Vector3::new(25.0, 0.0, zc)),
            Some(HeadPart::Carriage)
        );
        let longer = s.with_nozzle_length(h.nozzle_length + 5.0);
        assert_eq!(longer.hit(&Vector3::new(25.0, 0.0, zc)), None);
    }

    /// A straight row of points along +Y, normals +X (the nozzle on the normal needs A = 90°),
    /// and a post of material standing beside the middle of the row: the least-lean pose hits
    /// it, the planner leans the nozzle away within the budget, easing in and out; with the
    /// post over the row itself no orientation is clear.
    #[test]
    fn leans_around_a_post_or_refuses() {
        let profile = Profile::embedded_default();
        let kin = Kinematics::from_config(&profile.kinematics);
        let side = TiltSide::new(90.0, profile.limits.a);
        let shape = HeadShape::new(&profile);
        let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
        let budget = profile.head.lean_budget_deg(profile.process.layer_height);
        let points: Vec<PathPoint> = (0..41)
            .map(|i| PathPoint {
                tip: Point3::new(10.0, 0.0, i as f64),
                normal: Unit::new_normalize(Vector3::x()),
            })
            .collect();
        let nominal = orient_path(&kin, &points, side, flat_r, 0.0);
        let dirs = nearest_directions(&points, side);
        let test = PoseTest {
            kin: &kin,
            shape: &shape,
            lift: Vector3::zeros(),
            side,
            flat_r,
            budget_deg: budget,
            ignore_mm: 5.0,
        };
        // nothing there: the nominal stays
        let empty = Obstacles::new();
        assert_eq!(
            avoid_path(&test, &nominal, &dirs, false, &[&empty]),
            Ok(None)
        );
        // a post 8 mm off the tip, from 6 mm to 8 mm above the surface at z = 20: inside the
        // heater block of the upright nozzle, not of one leaning away from it
        let mut post = Obstacles::new();
        let p_at = |o: &Oriented| kin.forward_dir(&Vector3::x(), o.a_deg, o.c_deg);
        assert!((p_at(&nominal[20]) - Vector3::z()).norm() < 1e-9);
        for k in 0..=10 {
            let h = 6.5 + 0.2 * k as f64;
            for dz in [-0.5, 0.0, 0.5] {
                post.insert(
                    Vector3::new(10.0 + h, 8.5, 20.0 + dz),
                    ObstacleKind::EarlierPath,
                );
            }
        }
        let av = avoid_path(&test, &nominal, &dirs, false, &[&post])
            .expect("a clear orientation within the budget")
            .expect("the nominal collides");
        assert!(av.moved > 0 && av.max_excess_deg <= budget + 1e-9);
        // every chosen pose is clear, and the change from point to point is gradual
        let chosen = crate::kinematics::orient::orient_directions(
            &kin, &points, &av.dirs, side, flat_r, 0.0,
        );
        for (i, o) in chosen.iter().enumerate() {
            let lean = o.lean_deg.to_radians();
            assert!(
                test.hit(
                    &shape,
                    &nominal[i],
                    lean,
                    o.a_deg,
                    o.c_deg,
                    &[&post],
                    &[],
                    0.0
                )
                .is_none(),
                "point {i}"
            );
        }
        for w in chosen.windows(2) {
            assert!(
                (w[1].lean_deg - w[0].lean_deg).abs() <= 2.0 * budget / TILTS as f64,
                "{w:?}"
            );
        }
        // far from the post the nozzle is back on the normal
        assert!(chosen[0].lean_deg < 1e-9 && chosen[40].lean_deg < 1e-9);
        // material right over the surface, 1 mm above it where the tip will be: refused
        let mut wall = Obstacles::new();
        for dy in [-0.4, 0.0, 0.4] {
            wall.insert(Vector3::new(11.0, dy, 20.0), ObstacleKind::Support);
        }
        let blocked = avoid_path(&test, &nominal, &dirs, false, &[&wall]).unwrap_err();
        assert!(blocked.iter().any(|b| b.index == 20));
        assert!(blocked
            .iter()
            .all(|b| b.part == HeadPart::Cone && b.kind == ObstacleKind::Support));
    }

    /// A path around half a circle with the normals inward (the inner side of a very tight
    /// bend): at its end its own start stands 20 mm up the nozzle axis, in the carriage, and the
    /// planner sees it (nothing else is there).
    #[test]
    fn a_path_meets_its_own_earlier_stretch() {
        let profile = Profile::embedded_default();
        let kin = Kinematics::from_config(&profile.kinematics);
        let side = TiltSide {
            sign: 1.0,
            a_max_deg: 180.0,
        };
        let shape = HeadShape::new(&profile);
        let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
        let points: Vec<PathPoint> = (0..=31)
            .map(|i| {
                let phi = std::f64::consts::PI * i as f64 / 31.0;
                let (c, s) = (phi.cos(), phi.sin());
                PathPoint {
                    // centred off the rotary axes, so the machine tip moves along the path
                    // (the stretch ignored is measured in machine X/Y/Z, as `check` does)
                    tip: Point3::new(10.0 * c, 0.0, 40.0 + 10.0 * s),
                    normal: Unit::new_normalize(Vector3::new(-c, 0.0, -s)),
                }
            })
            .collect();
        let nominal = orient_path(&kin, &points, side, flat_r, 0.0);
        let dirs = nearest_directions(&points, side);
        let test = PoseTest {
            kin: &kin,
            shape: &shape,
            lift: Vector3::zeros(),
            side,
            flat_r,
            budget_deg: profile.head.lean_budget_deg(profile.process.layer_height),
            ignore_mm: 5.0,
        };
        let empty = Obstacles::new();
        match avoid_path(&test, &nominal, &dirs, false, &[&empty]) {
            Ok(None) => panic!("the path's own stretch was not seen"),
            Ok(Some(av)) => assert!(av.moved > 0),
            Err(blocked) => {
                assert!(
                    blocked.iter().all(|b| b.kind == ObstacleKind::ThisPath),
                    "{blocked:?}"
                );
                assert!(blocked.iter().any(|b| b.index == 31));
            }
        }
    }
}
