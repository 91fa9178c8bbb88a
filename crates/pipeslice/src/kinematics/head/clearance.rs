//! Clearance heights: how high the nozzle must lift before a turn so that nothing printed, the
//! support or the table meets the head while A and C turn, with the table's points for it.

use super::*;
#[allow(unused_imports)]
use pipeslice_geom::grid::floor_i64;

/// A box (low corner, high corner) and the range of a list it bounds.
pub(super) type BoxedRange = (Vector3<f64>, Vector3<f64>, std::ops::Range<usize>);

/// Obstacles for clearance heights, in the *table frame* (the part frame shifted up by the
/// standoff, so the table surface is z = 0): the part's surface, the support tube, and the table
/// disc, decimated to one representative per voxel.
///
/// The head is modelled as in `[head]`: a nozzle cone from the tip flat to `nozzle_diameter` at
/// `nozzle_length`, the heater block box above it and the carriage box above that, all centred on
/// the nozzle axis. A point at horizontal offset (dx, dy) from the axis needs the tip at least
/// `clearance` below its height minus the lowest head part above that offset.
pub(crate) struct Clearance {
    pub(super) points: Vec<Point3<f64>>,
    /// The same points grouped by [`CHUNK_MM`] cubes: (box low, box high, range into
    /// `chunk_points`), so [`Clearance::transition_z`] skips a cube that cannot raise the need.
    pub(super) chunks: Vec<BoxedRange>,
    pub(super) chunk_points: Vec<Point3<f64>>,
    /// The cubes grouped by [`GROUP_CHUNKS`]³ (`chunks` in group order): (box low, box high,
    /// range into `chunks`), so a group that cannot raise the need is skipped whole.
    pub(super) groups: Vec<BoxedRange>,
    /// Added to the highest need: `process.clearance` plus the voxel's diagonal, mm.
    pub(crate) margin: f64,
    pub(super) voxel: f64,
    pub(super) head: crate::profile::Head,
    /// `head.reach()`, the cone's largest radius and the heights of the heater block and the
    /// carriage above the tip, kept: `need` runs millions of times.
    pub(super) reach: f64,
    pub(super) cone_r: f64,
    pub(super) block_z: f64,
    pub(super) carriage_z: f64,
}

impl Clearance {
    pub(crate) fn new(
        table_points: impl Iterator<Item = Point3<f64>>,
        profile: &Profile,
    ) -> Clearance {
        const VOXEL: f64 = 1.0;
        // (which point represents a voxel is the first one in, whatever the set)
        let mut seen = rustc_hash::FxHashSet::default();
        let mut points = Vec::new();
        for v in table_points {
            let key = (
                floor_i64(v.x / VOXEL),
                floor_i64(v.y / VOXEL),
                floor_i64(v.z / VOXEL),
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
        let (groups, chunks) = grouped(chunks);
        Clearance {
            points,
            chunks,
            chunk_points,
            groups,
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

    /// The head's parts as [`Clearance::need`] sees them, lowest first: the half sizes (x, y)
    /// of the box around the nozzle axis within which the part can pass over a point (the
    /// cone's by its radius, the boxes' by their half sizes, all grown by the voxel) and the
    /// height of the part's bottom above the tip. A point farther off the nozzle's travel than
    /// a part's box is not under that part.
    fn parts(&self) -> [((f64, f64), f64); 3] {
        let v = self.voxel;
        let hd = &self.head;
        let cone = self.cone_r + v;
        [
            ((cone, cone), 0.0),
            (
                (0.5 * hd.heater_block[0] + v, 0.5 * hd.heater_block[1] + v),
                self.block_z,
            ),
            (
                (0.5 * hd.carriage[0] + v, 0.5 * hd.carriage[1] + v),
                self.carriage_z,
            ),
        ]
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
        let here = (from.x, from.y);
        let mut top = f64::NEG_INFINITY;
        // Only points near the head matter. A point's machine coordinate along the table normal
        // n = R_a·ez is off·n + p.z whatever C is; with n horizontal (A = ±90° throughout) a
        // point farther than the head's reach from the travel along n cannot be under the head.
        // The points are sorted by z, so that is a slice.
        let n = kin.rotation_a(a) * Vector3::z();
        let range = if n.z.abs() < 1e-9 && (a - from.a).abs() < 1e-9 {
            let off = table_origin(kin, a);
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
        // the points in `range` (the slice by z above), group by group and cube by cube: the
        // need is a maximum, so the order does not change it, and a group or a cube that
        // cannot raise it is skipped: its highest point at most the need so far, or, less the
        // bottom of the lowest head part that can pass over it ([`Clearance::parts`]: off the
        // travel by more than the cone's radius only the heater block or the carriage can), at
        // most that; or under no part
        let (z_lo, z_hi) = match (range.start, range.end) {
            (i0, i1) if i0 < i1 => (self.points[i0].z, self.points[i1 - 1].z),
            _ => return f64::NEG_INFINITY,
        };
        let whole = range.len() == self.points.len();
        let parts = self.parts();
        let sweep = |r: &Matrix3<f64>, off: &Vector3<f64>, b: (f64, f64), top: &mut f64| {
            let (seg_lo, seg_hi) = (
                (here.0.min(b.0), here.1.min(b.1)),
                (here.0.max(b.0), here.1.max(b.1)),
            );
            let ra = r.abs();
            // The lowest head part that can pass over the box [lo, hi] (table frame), when
            // its points could raise the need: not when the box lies outside the slice by z,
            // or its highest point is at most the need so far, or under no part, or less that
            // part's bottom at most the need (a point's need is its height minus the bottom
            // of the lowest part over it at most). A group's box holds its cubes' boxes, so
            // a group this rules out holds no cube it would not rule out.
            let reach = |lo: &Vector3<f64>, hi: &Vector3<f64>, top: f64| -> Option<f64> {
                if lo.z > z_hi || hi.z < z_lo {
                    return None;
                }
                let c = r * (0.5 * (lo + hi)) + off;
                let e = ra * (0.5 * (hi - lo));
                let slack = CHUNK_SLACK_MM;
                if c.z + e.z + slack <= top {
                    return None;
                }
                let near = |(hx, hy): (f64, f64)| {
                    c.x + e.x + slack >= seg_lo.0 - hx
                        && c.x - e.x - slack <= seg_hi.0 + hx
                        && c.y + e.y + slack >= seg_lo.1 - hy
                        && c.y - e.y - slack <= seg_hi.1 + hy
                };
                let floor = parts.iter().find(|(half, _)| near(*half)).map(|p| p.1)?;
                (c.z + e.z + slack - floor > top).then_some(floor)
            };
            for (glo, ghi, cubes) in &self.groups {
                if reach(glo, ghi, *top).is_none() {
                    continue;
                }
                for (clo, chi, rg) in &self.chunks[cubes.clone()] {
                    let Some(floor) = reach(clo, chi, *top) else {
                        continue;
                    };
                    for p in &self.chunk_points[rg.clone()] {
                        if whole || (p.z >= z_lo && p.z <= z_hi) {
                            // its height first: a point below the need so far (by the cubes'
                            // slack, far above rounding) is one `need` returns on at once
                            let z = r[(2, 0)] * p.x + r[(2, 1)] * p.y + r[(2, 2)] * p.z + off.z;
                            if z + CHUNK_SLACK_MM - floor <= *top {
                                continue;
                            }
                            self.need(&(r * p.coords + off), here, b, top);
                        }
                    }
                }
            }
        };
        for (r, off, b) in turn_poses(kin, from, (a, c), to) {
            sweep(&r, &off, b, &mut top);
        }
        if top.is_finite() {
            top + self.margin
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// The table's origin (the pivot plus the table offset turned by A) in machine coordinates.
pub(super) fn table_origin(kin: &Kinematics, a_deg: f64) -> Vector3<f64> {
    kin.pivot + kin.rotation_a(a_deg) * Vector3::new(0.0, 0.0, kin.table_offset)
}

/// What [`Clearance::transition_z`] sweeps, as (rotation, [`table_origin`], the end of the
/// nozzle's travel over XY, from `from`'s XY): the turn from `from`'s A, C to `(a, c)` at
/// `from`'s XY in steps of at most 1° (the last step is the new A, C), then at the new A, C
/// the travel to `to`'s XY and the descent there.
pub(super) fn turn_poses<'k>(
    kin: &'k Kinematics,
    from: Axes,
    (a, c): (f64, f64),
    to: &Point3<f64>,
) -> impl Iterator<Item = (Matrix3<f64>, Vector3<f64>, (f64, f64))> + 'k {
    let turn = (c - from.c).abs().max((a - from.a).abs());
    let steps = (turn.ceil() as usize).max(1);
    let here = (from.x, from.y);
    let to = (to.x, to.y);
    (0..=steps).map(move |s| {
        if s < steps {
            let f = s as f64 / steps as f64;
            let (as_, cs) = (from.a + (a - from.a) * f, from.c + (c - from.c) * f);
            (
                *kin.rotation(as_, cs).matrix(),
                table_origin(kin, as_),
                here,
            )
        } else {
            (*kin.rotation(a, c).matrix(), table_origin(kin, a), to)
        }
    })
}

/// Edge of the cubes of [`Clearance`]'s point groups, mm.
pub(super) const CHUNK_MM: f64 = 6.0;

/// Slack of a cube's bounds in [`Clearance::transition_z`], mm: far above their rounding.
pub(super) const CHUNK_SLACK_MM: f64 = 1e-6;

/// `points` grouped by [`CHUNK_MM`] cubes, in the order the cubes are first met: each cube's
/// bounding box and its range in the returned points.
#[allow(clippy::type_complexity)]
pub(super) fn chunked(points: &[Point3<f64>]) -> (Vec<BoxedRange>, Vec<Point3<f64>>) {
    let mut index: HashMap<[i64; 3], usize> = HashMap::default();
    let mut members: Vec<Vec<Point3<f64>>> = Vec::new();
    for p in points {
        let key = [p.x, p.y, p.z].map(|v| floor_i64(v / CHUNK_MM));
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

/// Cubes per group edge of [`Clearance`]'s groups of cubes.
pub(super) const GROUP_CHUNKS: i64 = 3;

/// `chunks` ([`chunked`]'s, each cube's box its points') in groups of [`GROUP_CHUNKS`]³
/// cubes: the groups in the order their first cubes come, each group's cubes in their order,
/// as (groups: box low, box high, range into the cubes; the cubes in group order).
pub(super) fn grouped(chunks: Vec<BoxedRange>) -> (Vec<BoxedRange>, Vec<BoxedRange>) {
    let mut index: HashMap<[i64; 3], usize> = HashMap::default();
    let mut members: Vec<Vec<BoxedRange>> = Vec::new();
    for ch in chunks {
        // a cube's points share its key, and its box's low corner is one of their minima
        let key =
            [ch.0.x, ch.0.y, ch.0.z].map(|v| floor_i64(v / CHUNK_MM).div_euclid(GROUP_CHUNKS));
        let k = *index.entry(key).or_insert_with(|| {
            members.push(Vec::new());
            members.len() - 1
        });
        members[k].push(ch);
    }
    let mut groups = Vec::with_capacity(members.len());
    let mut cubes = Vec::new();
    for m in members {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for (clo, chi, _) in &m {
            lo = lo.inf(clo);
            hi = hi.sup(chi);
        }
        let start = cubes.len();
        cubes.extend(m);
        groups.push((lo, hi, start..cubes.len()));
    }
    (groups, cubes)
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
