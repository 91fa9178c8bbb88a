//! The machine program: the part-frame toolpath sequenced into machine moves.
//!
//! 1. Support phase at A = 0, C = 0: planar perimeters, first layer on the table.
//! 2. Lift above everything the tilt can sweep, turn A to the profile's `process.tilt` (±90°).
//! 3. Axial phase: for each layer (inside-out), for each path (serpentine in C from layer to
//!    layer, so C stays within one turn): retract, lift to the clearance height, turn C so the
//!    path's starting surface normal points up the nozzle (machine +Z), travel over the start,
//!    come down, un-retract, extrude from the bottom end face to the top end face.
//! 4. Lift, turn A and C back to 0.
//!
//! Every extruding move feeds E = length × bead cross-section ÷ filament cross-section, with the
//! bead a rectangle of width w and height h with semicircular sides: (w − h)·h + π h²/4.

use super::{nearest_turn, Axes, Item, Kinematics, MachineProgram, Move, MoveKind};
use crate::mesh::Mesh;
use crate::profile::Profile;
use crate::slicing::Toolpath;
use thiserror::Error;

/// Why a toolpath cannot be turned into machine moves.
#[derive(Debug, Error)]
pub enum ProgramError {
    /// A move would leave the machine's limits.
    #[error(
        "the print does not fit the machine: {what} needs {axis} = {value:.3}, beyond the limit \
         limits.{axis_lower} = [{min:.3}, {max:.3}] by {excess:.3}; move kinematics.pivot, \
         shorten the part or lower process.clearance"
    )]
    OutOfLimits {
        /// Which move.
        what: String,
        /// Axis name, upper case.
        axis: &'static str,
        /// Axis name, lower case.
        axis_lower: &'static str,
        /// The value needed.
        value: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
        /// By how much.
        excess: f64,
    },
    /// C cannot turn the path's normal up.
    #[error("path {j} of axial layer {k} starts with a surface normal that has a component along the pipe's axis; no C turns it up the nozzle (internal error: please report it with the model)")]
    NoC {
        /// Layer.
        k: usize,
        /// Path.
        j: usize,
    },
    /// The C range is too small.
    #[error("the axial paths need C to sweep {span_deg:.1}° but limits.c allows only {allowed_deg:.1}°; widen limits.c (at least 360°) or remove it for a slip ring")]
    CRange {
        /// Needed sweep.
        span_deg: f64,
        /// Allowed sweep.
        allowed_deg: f64,
    },
}

/// Totals of a machine program.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProgramStats {
    /// Filament used, mm: the sum of the extruding moves' E, retractions and un-retractions
    /// excluded; the same figure as `check`'s [`crate::check::PrintStats::filament_mm`] (the
    /// high-water mark of E), the last retraction not subtracted.
    pub filament_mm: f64,
    /// Filament mass, g.
    pub mass_g: f64,
    /// Support layers.
    pub support_layers: usize,
    /// Support perimeters.
    pub support_loops: usize,
    /// Axial layers.
    pub axial_layers: usize,
    /// Axial paths.
    pub axial_paths: usize,
    /// Extruding moves.
    pub extrusions: usize,
    /// Clearance height of the axial phase (machine Z), mm.
    pub axial_safe_z: f64,
    /// Clearance height for tilting (machine Z), mm.
    pub tilt_safe_z: f64,
}

/// Bead cross-section, mm²: width `w`, height `h`, semicircular sides.
pub fn bead_area(w: f64, h: f64) -> f64 {
    if w <= h {
        std::f64::consts::PI * 0.25 * w * h
    } else {
        (w - h) * h + std::f64::consts::PI * 0.25 * h * h
    }
}

struct Builder<'a> {
    kin: Kinematics,
    profile: &'a Profile,
    items: Vec<Item>,
    pos: Axes,
    retracted: bool,
    stats: ProgramStats,
}

impl Builder<'_> {
    fn check(&self, to: &Axes, what: &str) -> Result<(), ProgramError> {
        let l = &self.profile.limits;
        let tol = 1e-9;
        let axes: [(&'static str, &'static str, f64, [f64; 2]); 4] = [
            ("X", "x", to.x, l.x),
            ("Y", "y", to.y, l.y),
            ("Z", "z", to.z, l.z),
            ("A", "a", to.a, l.a),
        ];
        let c = l.c.map(|c| ("C", "c", to.c, c));
        for (axis, axis_lower, value, r) in axes.into_iter().chain(c) {
            if value < r[0] - tol || value > r[1] + tol {
                let excess = if value < r[0] {
                    r[0] - value
                } else {
                    value - r[1]
                };
                return Err(ProgramError::OutOfLimits {
                    what: what.to_string(),
                    axis,
                    axis_lower,
                    value,
                    min: r[0],
                    max: r[1],
                    excess,
                });
            }
        }
        Ok(())
    }

    fn push(
        &mut self,
        kind: MoveKind,
        to: Axes,
        e: f64,
        feed: f64,
        what: &str,
    ) -> Result<(), ProgramError> {
        self.check(&to, what)?;
        if matches!(kind, MoveKind::Support | MoveKind::Axial) {
            self.stats.filament_mm += e;
            self.stats.extrusions += 1;
        }
        self.items.push(Item::Move(Move { kind, to, e, feed }));
        self.pos = to;
        Ok(())
    }

    fn comment(&mut self, s: impl Into<String>) {
        self.items.push(Item::Comment(s.into()));
    }

    fn retract(&mut self) -> Result<(), ProgramError> {
        let r = &self.profile.retraction;
        if !self.retracted && r.length > 0.0 {
            self.push(
                MoveKind::Retract,
                self.pos,
                -r.length,
                r.speed * 60.0,
                "retraction",
            )?;
        }
        self.retracted = true;
        Ok(())
    }

    fn unretract(&mut self) -> Result<(), ProgramError> {
        let r = &self.profile.retraction;
        if self.retracted && r.length > 0.0 {
            self.push(
                MoveKind::Unretract,
                self.pos,
                r.length,
                r.speed * 60.0,
                "un-retraction",
            )?;
        }
        self.retracted = false;
        Ok(())
    }

    fn lift_to(&mut self, z: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.z - z).abs() > 1e-9 {
            let to = Axes { z, ..self.pos };
            self.push(MoveKind::Travel, to, 0.0, self.profile.speed.z * 60.0, what)?;
        }
        Ok(())
    }

    fn travel_xy(&mut self, x: f64, y: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.x - x).abs() > 1e-9 || (self.pos.y - y).abs() > 1e-9 {
            let to = Axes { x, y, ..self.pos };
            self.push(
                MoveKind::Travel,
                to,
                0.0,
                self.profile.speed.travel * 60.0,
                what,
            )?;
        }
        Ok(())
    }

    fn rotate(&mut self, a: f64, c: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.a - a).abs() > 1e-9 || (self.pos.c - c).abs() > 1e-9 {
            let to = Axes { a, c, ..self.pos };
            self.push(
                MoveKind::Rotate,
                to,
                0.0,
                self.profile.speed.rotary * 60.0,
                what,
            )?;
        }
        Ok(())
    }
}

/// Obstacles for clearance heights, in the *table frame* (the part frame shifted up by the
/// standoff, so the table surface is z = 0): the part's surface, the support tube, and the table
/// disc, decimated to one representative per voxel.
///
/// The head is modelled as in `[head]`: a nozzle cone from the tip flat to `nozzle_diameter` at
/// `nozzle_length`, the heater block box above it and the carriage box above that, all centred on
/// the nozzle axis. A point at horizontal offset (dx, dy) from the axis needs the tip at least
/// `clearance` below its height minus the lowest head part above that offset.
pub(crate) struct Clearance {
    points: Vec<nalgebra::Point3<f64>>,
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
        table_points: impl Iterator<Item = nalgebra::Point3<f64>>,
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
        Clearance {
            points,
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
    pub(crate) fn need(
        &self,
        m: &nalgebra::Vector3<f64>,
        a: (f64, f64),
        b: (f64, f64),
        top: &mut f64,
    ) {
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

    /// Lowest safe tip Z to turn C from `from.c` to `c` at `from`'s XY, travel to `to`'s XY and
    /// descend there.
    fn transition_z(
        &self,
        kin: &Kinematics,
        a: f64,
        from: Axes,
        c: f64,
        to: &nalgebra::Point3<f64>,
    ) -> f64 {
        let steps = ((c - from.c).abs().ceil() as usize).max(1);
        let off =
            kin.pivot + kin.rotation_a(a) * nalgebra::Vector3::new(0.0, 0.0, kin.table_offset);
        let here = (from.x, from.y);
        let mut top = f64::NEG_INFINITY;
        // Only points near the head matter. A point's machine coordinate along the table normal
        // n = R_a·ez is off·n + p.z whatever C is; with n horizontal (A = ±90°) a point farther
        // than the head's reach from the travel along n cannot be under the head. The points are
        // sorted by z, so that is a slice.
        let n = kin.rotation_a(a) * nalgebra::Vector3::z();
        let range = if n.z.abs() < 1e-9 {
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
        let pts = &self.points[range];
        // the C turn at the current XY, in steps of at most 1° (the last step is the new C)
        for s in 0..steps {
            let cs = from.c + (c - from.c) * s as f64 / steps as f64;
            let r = kin.rotation(a, cs);
            for p in pts {
                self.need(&(r * p.coords + off), here, here, &mut top);
            }
        }
        // at the new C: the end of the turn, the travel over the segment, and the descent
        let r = kin.rotation(a, c);
        for p in pts {
            self.need(&(r * p.coords + off), here, (to.x, to.y), &mut top);
        }
        if top.is_finite() {
            top + self.margin
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// The order in which a layer's paths are printed.
///
/// Each path prints at its own fixed C, so along a bent pipe the surface under the nozzle tilts
/// sideways and one neighbouring path lies higher than the tip, the other lower. A path printed
/// next to a neighbour that is already there and higher would drag the nozzle through it, so:
/// when neighbour j+1, seen at path j's C, rises more than `rise_limit` above path j's tips, j
/// must be printed before j+1 (and likewise for j−1). The paths form a ring of such precedences;
/// Kahn's algorithm orders them, always taking the next allowed path in the sweep direction `dir`
/// (+1: increasing C).
/// A straight pipe has no precedences and prints in order around the ring.
#[allow(clippy::too_many_arguments)] // one call site; the arguments are the layer and its context
fn path_order(
    kin: &Kinematics,
    tilt: f64,
    layer: &crate::slicing::AxialLayer,
    cs: &[f64],
    lift: nalgebra::Vector3<f64>,
    rise_limit: f64,
    c_start: f64,
    dir: f64,
) -> Vec<(usize, f64)> {
    let n = layer.paths.len();
    if n == 0 {
        return Vec::new();
    }
    // rise[j][0]: neighbour j−1 above path j (at C_j); rise[j][1]: neighbour j+1.
    let z_at = |j: usize, c: f64, i: usize| -> f64 {
        let p = &layer.paths[j].points;
        kin.forward(&(p[i.min(p.len() - 1)].tip + lift), tilt, c).z
    };
    let mut rise = vec![[0.0f64; 2]; n];
    for j in 0..n {
        let m = layer.paths[j].points.len();
        let (jm, jp) = ((j + n - 1) % n, (j + 1) % n);
        for i in 0..m {
            let z0 = z_at(j, cs[j], i);
            rise[j][0] = rise[j][0].max(z_at(jm, cs[j], i) - z0);
            rise[j][1] = rise[j][1].max(z_at(jp, cs[j], i) - z0);
        }
    }
    // precedence edges on the ring: before[j] lists paths that must come after j
    let mut indeg = vec![0usize; n];
    let mut after: Vec<Vec<usize>> = vec![Vec::new(); n];
    if n > 2 {
        for j in 0..n {
            let jp = (j + 1) % n;
            // j+1 high seen from j → j first; j high seen from j+1 → j+1 first
            let a = rise[j][1] - rise_limit;
            let b = rise[jp][0] - rise_limit;
            if a > 0.0 && a >= b {
                after[j].push(jp);
                indeg[jp] += 1;
            } else if b > 0.0 {
                after[jp].push(j);
                indeg[j] += 1;
            }
        }
    }
    let mut done = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut c_now = c_start;
    for _ in 0..n {
        // the allowed path nearest in C (a cycle of precedences, impossible on a ring of
        // alternating slopes, would leave none allowed: then take the nearest undone one)
        let pick = |need_free: bool| {
            (0..n)
                .filter(|&j| !done[j] && (!need_free || indeg[j] == 0))
                .min_by(|&x, &y| {
                    // the next allowed path in the sweep direction (C runs one way per layer)
                    let step = |j: usize| ((cs[j] - c_now) * dir).rem_euclid(360.0);
                    step(x).total_cmp(&step(y)).then(x.cmp(&y))
                })
        };
        let Some(j) = pick(true).or_else(|| pick(false)) else {
            break;
        };
        done[j] = true;
        for &k in &after[j] {
            indeg[k] = indeg[k].saturating_sub(1);
        }
        c_now = nearest_turn(cs[j], c_now);
        order.push((j, cs[j]));
    }
    order
}

/// Sequences a part-frame toolpath into machine moves through the profile's kinematics.
///
/// `mesh` is the part (part frame); with the support and the table it bounds the clearance
/// heights. Part points are lifted by the toolpath's standoff onto the table frame (table surface
/// z = 0) before the kinematics.
pub fn build_program(
    toolpath: &Toolpath,
    mesh: &Mesh,
    profile: &Profile,
) -> Result<(MachineProgram, ProgramStats), ProgramError> {
    let kin = Kinematics::from_config(&profile.kinematics);
    let tilt = profile.process.tilt;
    let clearance = profile.process.clearance;
    let to = kin.table_offset;
    let standoff = toolpath.standoff;
    let lift = nalgebra::Vector3::new(0.0, 0.0, standoff);
    // Everything that moves with the table, in the table frame: the part, the support tube
    // (down to the table) and the table disc.
    let mut obstacles: Vec<nalgebra::Point3<f64>> =
        mesh.vertices.iter().map(|v| v + lift).collect();
    for layer in &toolpath.support {
        for lp in &layer.loops {
            obstacles.extend(lp.points.iter().map(|p| p + lift));
        }
    }
    let table = &profile.table;
    let rt = 0.5 * table.diameter;
    let rings = (rt / 2.0).ceil() as usize;
    for i in 0..=rings {
        let r = rt * i as f64 / rings as f64;
        let n = ((std::f64::consts::TAU * r / 2.0).ceil() as usize).max(1);
        for k in 0..n {
            let phi = std::f64::consts::TAU * k as f64 / n as f64;
            for z in [0.0, -table.thickness] {
                obstacles.push(nalgebra::Point3::new(r * phi.cos(), r * phi.sin(), z));
            }
        }
    }
    // Highest machine Z anything reaches: during the axial phase (A = tilt, any C) and while
    // tilting (any A between 0 and tilt, any C).
    let mut rho_max = 0.0f64;
    let mut reach_max = 0.0f64;
    let mut top0 = f64::NEG_INFINITY;
    for v in &obstacles {
        let rho = v.x.hypot(v.y);
        rho_max = rho_max.max(rho);
        reach_max = reach_max.max(rho.hypot(v.z + to));
        top0 = top0.max(v.z + to);
    }
    let (s, c) = tilt.to_radians().sin_cos();
    let axial_top = kin.pivot.z + rho_max * s.abs() + (top0.max(0.0)) * c.abs();
    let axial_safe_z = axial_top + clearance;
    let tilt_safe_z = kin.pivot.z + reach_max + clearance;
    let pos0 = Axes {
        x: kin.pivot.x,
        y: kin.pivot.y,
        z: tilt_safe_z,
        a: 0.0,
        c: 0.0,
    };
    let clear = Clearance::new(obstacles.into_iter(), profile);
    let mut b = Builder {
        kin,
        profile,
        items: Vec::new(),
        pos: pos0,
        retracted: false,
        stats: ProgramStats {
            axial_safe_z,
            tilt_safe_z,
            ..ProgramStats::default()
        },
    };
    let fil = profile.filament_area();
    let w = profile.process.path_width;

    // ---- support phase
    b.comment("PHASE:support");
    b.check(&pos0, "the start position over the pivot")?;
    b.items.push(Item::LiftZ {
        z: pos0.z,
        feed: profile.speed.z * 60.0,
    });
    b.push(
        MoveKind::Travel,
        pos0,
        0.0,
        profile.speed.travel * 60.0,
        "start position",
    )?;
    let hs = profile.process.support_layer_height;
    let e_support = bead_area(toolpath.support_bead_width, hs) / fil;
    b.stats.support_layers = toolpath.support.len();
    for layer in &toolpath.support {
        b.comment(format!("LAYER:support {} z={:.3}", layer.index, layer.z));
        let feed = if layer.index == 0 {
            profile.speed.first_layer
        } else {
            profile.speed.support
        } * 60.0;
        for lp in &layer.loops {
            b.stats.support_loops += 1;
            let ms: Vec<_> = lp
                .points
                .iter()
                .map(|p| b.kin.forward(&(p + lift), 0.0, 0.0))
                .collect();
            let Some(first) = ms.first().copied() else {
                continue;
            };
            let d = ((b.pos.x - first.x).powi(2) + (b.pos.y - first.y).powi(2)).sqrt();
            if d > 1e-9 || (b.pos.z - first.z).abs() > 1e-9 {
                b.retract()?;
                // hop two layers above the loop start (or stay higher, e.g. right after the start)
                let hop = first.z + 2.0 * hs;
                if b.pos.z < hop {
                    b.lift_to(hop, "support z-hop")?;
                }
                b.travel_xy(first.x, first.y, "support travel")?;
                b.lift_to(first.z, "support descent")?;
                b.unretract()?;
            }
            for m in ms.iter().skip(1).chain(std::iter::once(&first)) {
                let len = (m - b.pos.xyz()).norm();
                let to = Axes {
                    x: m.x,
                    y: m.y,
                    z: m.z,
                    a: 0.0,
                    c: 0.0,
                };
                b.push(
                    MoveKind::Support,
                    to,
                    len * e_support,
                    feed,
                    "support perimeter",
                )?;
            }
        }
    }

    // ---- tilt
    b.comment("PHASE:tilt");
    b.retract()?;
    b.lift_to(tilt_safe_z.max(b.pos.z), "lift before tilting")?;
    b.rotate(tilt, 0.0, "tilt")?;

    // ---- axial phase: C for every path, unwrapped serpentine
    b.comment("PHASE:axial");
    let e_axial = bead_area(w, profile.process.layer_height) / fil;
    let mut plan: Vec<(usize, usize, f64)> = Vec::new(); // (layer idx, path idx, C)
    let mut c_prev = 0.0;
    let rise_limit = 0.5 * profile.process.layer_height;
    for (li, layer) in toolpath.axial.iter().enumerate() {
        let mut cs = Vec::with_capacity(layer.paths.len());
        for (j, path) in layer.paths.iter().enumerate() {
            let Some(p0) = path.points.first() else {
                return Err(ProgramError::NoC { k: layer.k, j });
            };
            cs.push(
                b.kin
                    .c_for_normal(&p0.normal, tilt)
                    .ok_or(ProgramError::NoC { k: layer.k, j })?,
            );
        }
        // serpentine: C sweeps up on even layers and back down on odd ones, so it stays within
        // about one turn
        let dir = if li % 2 == 0 { 1.0 } else { -1.0 };
        for (j, c) in path_order(&b.kin, tilt, layer, &cs, lift, rise_limit, c_prev, dir) {
            // consecutive paths are a fraction of a degree apart: unwrap to the nearest turn
            let c = nearest_turn(c, c_prev);
            c_prev = c;
            plan.push((li, j, c));
        }
    }
    // shift by whole turns to respect a bounded C
    if let (Some(lim), false) = (profile.limits.c, plan.is_empty()) {
        let lo = plan.iter().map(|p| p.2).fold(f64::INFINITY, f64::min);
        let hi = plan.iter().map(|p| p.2).fold(f64::NEG_INFINITY, f64::max);
        if hi - lo > lim[1] - lim[0] {
            return Err(ProgramError::CRange {
                span_deg: hi - lo,
                allowed_deg: lim[1] - lim[0],
            });
        }
        let mid = 0.5 * (lim[0] + lim[1]) - 0.5 * (lo + hi);
        let turns = (mid / 360.0).round();
        let mut shift = turns * 360.0;
        if lo + shift < lim[0] {
            shift += 360.0;
        }
        if hi + shift > lim[1] {
            shift -= 360.0;
        }
        for p in &mut plan {
            p.2 += shift;
        }
    }
    b.stats.axial_layers = toolpath.axial.len();
    let mut current_layer = usize::MAX;
    for &(li, j, c) in &plan {
        let layer = &toolpath.axial[li];
        if li != current_layer {
            b.comment(format!(
                "LAYER:axial {} depth={:.3} paths={} spacing={:.4}",
                layer.k,
                layer.depth,
                layer.paths.len(),
                layer.spacing
            ));
            current_layer = li;
        }
        let path = &layer.paths[j];
        b.stats.axial_paths += 1;
        b.comment(format!("PATH:{} {} c={:.3}", layer.k, j, c));
        let ms: Vec<_> = path
            .points
            .iter()
            .map(|p| b.kin.forward(&(p.tip + lift), tilt, c))
            .collect();
        let Some(first) = ms.first().copied() else {
            continue;
        };
        b.retract()?;
        let safe = clear
            .transition_z(&b.kin, tilt, b.pos, c, &first)
            .min(axial_safe_z)
            .max(b.pos.z);
        b.lift_to(safe, "lift before turning C")?;
        b.rotate(tilt, c, "C turn")?;
        b.travel_xy(first.x, first.y, "travel over the path start")?;
        b.lift_to(first.z, "descent to the path start")?;
        b.unretract()?;
        for m in ms.iter().skip(1) {
            let len = (m - b.pos.xyz()).norm();
            let to = Axes {
                x: m.x,
                y: m.y,
                z: m.z,
                a: tilt,
                c,
            };
            b.push(
                MoveKind::Axial,
                to,
                len * e_axial,
                profile.speed.axial * 60.0,
                "axial path",
            )?;
        }
    }

    // ---- back to A = 0, C = 0
    b.comment("PHASE:end");
    b.retract()?;
    b.lift_to(
        tilt_safe_z.max(axial_safe_z).max(b.pos.z),
        "lift before tilting back",
    )?;
    b.rotate(b.pos.a, 0.0, "C back to 0")?;
    b.rotate(0.0, 0.0, "tilt back")?;
    b.stats.mass_g = b.stats.filament_mm * fil * profile.filament.density / 1000.0;
    Ok((MachineProgram { items: b.items }, b.stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn bead_area_formula() {
        assert_relative_eq!(
            bead_area(0.4, 0.2),
            0.2 * 0.2 + std::f64::consts::PI * 0.01,
            epsilon = 1e-15
        );
        assert!(bead_area(0.4, 0.2) < 0.08);
    }
}
