//! The program builder: moves with their feed (Marlin's rule: tip speed over the part), E from
//! the bead's cross-section, retraction, lifts and travels.

#[allow(unused_imports)]
use super::*;

/// Forced lean tolerated beyond the head's budget, degrees: the angular error of the fitted
/// skeleton's tangent (its 0.005 mm fit tolerance over 1 mm slices), so a bend exactly at the
/// budget is not refused by rounding.
pub const LEAN_SLACK_DEG: f64 = 0.25;

/// Support layers below a tilted one whose material the turn to it must clear (older layers lie
/// farther below its plane).
pub const SUPPORT_CLEAR_LAYERS: usize = 25;

/// Tip deviation allowed inside a move from the straight path between its end points, mm.
pub const TIP_TOLERANCE_MM: f64 = 0.01;

/// Bead cross-section, mm²: width `w`, height `h`, semicircular sides.
pub fn bead_area(w: f64, h: f64) -> f64 {
    if w <= h {
        std::f64::consts::PI * 0.25 * w * h
    } else {
        (w - h) * h + std::f64::consts::PI * 0.25 * h * h
    }
}

/// Sequences machine moves, checking each against `[limits]` (also used by
/// [`crate::specimen`] for its planar program).
pub(crate) struct Builder<'a> {
    pub(super) kin: Kinematics,
    pub(super) profile: &'a Profile,
    pub(super) items: Vec<Item>,
    pub(super) pos: Axes,
    pub(super) retracted: bool,
    pub(super) stats: ProgramStats,
}

impl Builder<'_> {
    pub(crate) fn check(&self, to: &Axes, what: &str) -> Result<(), ProgramError> {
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

    pub(crate) fn push(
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

    pub(crate) fn mark(&mut self, m: Mark) {
        self.items.push(Item::Mark(m));
    }

    pub(crate) fn retract(&mut self) -> Result<(), ProgramError> {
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

    pub(crate) fn unretract(&mut self) -> Result<(), ProgramError> {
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

    pub(crate) fn lift_to(&mut self, z: f64, what: &str) -> Result<(), ProgramError> {
        if (self.pos.z - z).abs() > 1e-9 {
            let to = Axes { z, ..self.pos };
            self.push(MoveKind::Travel, to, 0.0, self.profile.speed.z * 60.0, what)?;
        }
        Ok(())
    }

    pub(crate) fn travel_xy(&mut self, x: f64, y: f64, what: &str) -> Result<(), ProgramError> {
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

    /// One stretch of an axial path from `o0` (where the machine is) to `o1`, with A and C
    /// turning along. Marlin interpolates X Y Z A C linearly together, so the tip's path over
    /// the part is not the chord o0→o1: the stretch is halved until the tip, replayed as the
    /// firmware moves it, stays within [`TIP_TOLERANCE_MM`] of the chord. F is the X/Y/Z feed in
    /// which the tip crosses the part at `v` mm/s, slowed (the move planned longer) where an
    /// axis' own `machine.max_feed` would bind; E is from the part-frame length.
    pub(super) fn axial_segment(
        &mut self,
        o0: &Oriented,
        o1: &Oriented,
        lift: nalgebra::Vector3<f64>,
        e_per_mm: f64,
        v: f64,
        depth: usize,
    ) -> Result<(), ProgramError> {
        let kin = &self.kin;
        let m0 = kin.forward(&(o0.tip + lift), o0.a_deg, o0.c_deg);
        let m1 = kin.forward(&(o1.tip + lift), o1.a_deg, o1.c_deg);
        let part_len = (o1.tip - o0.tip).norm();
        let mut dev = 0.0f64;
        for t in [0.25, 0.5, 0.75] {
            let m = m0 + (m1 - m0) * t;
            let a = o0.a_deg + (o1.a_deg - o0.a_deg) * t;
            let c = o0.c_deg + (o1.c_deg - o0.c_deg) * t;
            let p = kin.inverse(&m, a, c) - lift;
            let want = o0.tip + (o1.tip - o0.tip) * t;
            dev = dev.max((p - want).norm());
        }
        if dev > TIP_TOLERANCE_MM && depth < 12 && part_len > 1e-3 {
            let mid = Oriented {
                tip: nalgebra::center(&o0.tip, &o1.tip),
                surface: nalgebra::center(&o0.surface, &o1.surface),
                normal: (o0.normal + o1.normal)
                    .try_normalize(1e-12)
                    .unwrap_or(o0.normal),
                a_deg: 0.5 * (o0.a_deg + o1.a_deg),
                c_deg: 0.5 * (o0.c_deg + o1.c_deg),
                lean_deg: 0.5 * (o0.lean_deg + o1.lean_deg),
                forced_lean_deg: o0.forced_lean_deg.max(o1.forced_lean_deg),
                normal_from_c_axis_deg: 0.5
                    * (o0.normal_from_c_axis_deg + o1.normal_from_c_axis_deg),
            };
            self.stats.axial_splits += 1;
            self.axial_segment(o0, &mid, lift, e_per_mm, v, depth + 1)?;
            return self.axial_segment(&mid, o1, lift, e_per_mm, v, depth + 1);
        }
        let d = [
            m1.x - m0.x,
            m1.y - m0.y,
            m1.z - m0.z,
            o1.a_deg - o0.a_deg,
            o1.c_deg - o0.c_deg,
            part_len * e_per_mm,
        ];
        let nominal = part_len / v;
        let mut t = nominal;
        for (di, mf) in d.iter().zip(self.profile.machine.max_feed) {
            if mf > 0.0 {
                t = t.max(di.abs() / mf);
            }
        }
        if t > nominal * (1.0 + 1e-9) {
            // 0.5 % to spare, so the printed (rounded) F and positions never let the firmware
            // find an axis over its limit and clamp the move itself
            t *= 1.005;
            self.stats.axial_slowed_mm += part_len;
        }
        let xyz = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        // Marlin's rule: F is the X/Y/Z feed when they move, else the rotary one
        let feed = if xyz > 1e-4 {
            xyz / t * 60.0
        } else {
            d[3].hypot(d[4]) / t * 60.0
        };
        self.stats.max_lean_deg = self.stats.max_lean_deg.max(o1.lean_deg);
        self.stats.max_excess_lean_deg = self
            .stats
            .max_excess_lean_deg
            .max(o1.lean_deg - o1.forced_lean_deg);
        let to = Axes {
            x: m1.x,
            y: m1.y,
            z: m1.z,
            a: o1.a_deg,
            c: o1.c_deg,
        };
        self.push(MoveKind::Axial, to, part_len * e_per_mm, feed, "axial path")
    }

    pub(super) fn rotate(&mut self, a: f64, c: f64, what: &str) -> Result<(), ProgramError> {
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

impl<'a> Builder<'a> {
    /// A builder for a planar program at A = C = 0 starting over `start` (machine
    /// coordinates): the first item lifts Z there ([`Item::LiftZ`]), then X and Y travel to it.
    pub(crate) fn planar(profile: &'a Profile, start: Axes) -> Result<Builder<'a>, ProgramError> {
        let mut b = Builder {
            kin: Kinematics::from_config(&profile.kinematics),
            profile,
            items: Vec::new(),
            pos: start,
            retracted: false,
            stats: ProgramStats::default(),
        };
        b.begin(start, "the start position")?;
        Ok(b)
    }

    /// The first moves of every program: Z alone up to `start.z` ([`Item::LiftZ`]: X and Y are
    /// wherever homing left them), then X and Y over to `start`.
    pub(super) fn begin(&mut self, start: Axes, what: &str) -> Result<(), ProgramError> {
        self.check(&start, what)?;
        self.items.push(Item::LiftZ {
            z: start.z,
            feed: self.profile.speed.z * 60.0,
        });
        self.push(
            MoveKind::Travel,
            start,
            0.0,
            self.profile.speed.travel * 60.0,
            "start position",
        )
    }

    /// Where the machine is.
    pub(crate) fn pos(&self) -> Axes {
        self.pos
    }

    /// The program and its totals (the mass from the filament used), with `layers` planar
    /// layers and `loops` perimeters counted as the support phase's.
    pub(crate) fn finish(mut self, layers: usize, loops: usize) -> (MachineProgram, ProgramStats) {
        self.stats.support_layers = layers;
        self.stats.support_loops = loops;
        self.stats.mass_g =
            self.stats.filament_mm * self.profile.filament_area() * self.profile.filament.density
                / 1000.0;
        (MachineProgram { items: self.items }, self.stats)
    }
}
