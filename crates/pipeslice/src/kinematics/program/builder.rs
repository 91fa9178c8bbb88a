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

/// How far (mm) the points of an axial path at one A and C may lie from one line to be one move
/// ([`AxialFeed::moves`]): far below the G-code's 0.001 mm, far above the rounding of points on
/// a straight skeleton.
pub const COLLINEAR_MM: f64 = 1e-6;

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

    /// Pushes the moves of one axial path ([`AxialFeed::moves`]) in order, with their stats, each
    /// checked against `[limits]` as it is pushed (the first that leaves them is the error).
    pub(super) fn push_axial(&mut self, run: &AxialRun) -> Result<(), ProgramError> {
        self.stats.axial_splits += run.splits;
        for m in &run.moves {
            if let Some(len) = m.slowed_mm {
                self.stats.axial_slowed_mm += len;
            }
            self.stats.max_lean_deg = self.stats.max_lean_deg.max(m.lean_deg);
            self.stats.max_excess_lean_deg = self.stats.max_excess_lean_deg.max(m.excess_lean_deg);
            self.push(MoveKind::Axial, m.to, m.e, m.feed, "axial path")?;
        }
        Ok(())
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

/// The last point of the run of `pts` from `i` (< `pts.len() - 1`) that lies on one line: the
/// line from point `i` through point `i + 1`, each later point within [`COLLINEAR_MM`] of it
/// and farther along it than the one before (so the move from point `i` to the run's last passes
/// every point of the run in order). `i + 1` where the next point turns off the line, or where
/// points `i` and `i + 1` coincide; a point with a coordinate that is not a number is never
/// passed over.
pub(super) fn collinear_end(pts: &[Oriented], i: usize) -> usize {
    let a = pts[i].tip;
    let first = pts[i + 1].tip - a;
    let Some(u) = first.try_normalize(1e-9) else {
        return i + 1;
    };
    let mut along = first.dot(&u);
    let mut j = i + 1;
    while let Some(next) = pts.get(j + 1) {
        let d = next.tip - a;
        let t = d.dot(&u);
        // written so that a point that is not a number ends the run (and meets the builder's
        // limit check as a move of its own, as it did before runs were merged)
        let on_line = t > along && (d - u * t).norm() <= COLLINEAR_MM;
        if !on_line {
            break;
        }
        along = t;
        j += 1;
    }
    j
}

/// One move of an axial path, as [`AxialFeed::moves`] plans it.
#[derive(Debug, Clone, Copy)]
pub(super) struct AxialMove {
    pub(super) to: Axes,
    pub(super) e: f64,
    pub(super) feed: f64,
    /// The stretch's length over the part when an axis' feed limit slowed it, mm.
    pub(super) slowed_mm: Option<f64>,
    /// The lean at its end, and the lean beyond the forced one there, degrees.
    pub(super) lean_deg: f64,
    pub(super) excess_lean_deg: f64,
}

/// The moves of one axial path, and how many times a stretch was halved.
#[derive(Debug, Default)]
pub(super) struct AxialRun {
    pub(super) moves: Vec<AxialMove>,
    pub(super) splits: usize,
}

/// What every stretch of the axial paths shares: the machine, its axes' feed limits
/// (`machine.max_feed`), the standoff (part → table frame), E per mm over the part and the
/// speed over the part, mm/s.
pub(super) struct AxialFeed<'a> {
    pub(super) kin: &'a Kinematics,
    pub(super) max_feed: [f64; 6],
    pub(super) lift: nalgebra::Vector3<f64>,
    pub(super) e_per_mm: f64,
    pub(super) v: f64,
}

impl AxialFeed<'_> {
    /// The moves of an axial path through `pts` (print order) from its first point, where the
    /// machine is: every stretch between two points as [`AxialFeed::stretch`] plans it. On a
    /// path all at one A and C (a straight pipe's), a run of points on one line
    /// ([`collinear_end`]) is one stretch: the same motion (Marlin moves X Y Z in a straight line
    /// when A and C stand still) and the same extrusion (E by the length over the part) in
    /// fewer, longer moves, which Marlin's planner on an ATmega2560 takes at full speed where a
    /// flood of short ones makes it stutter (a 50k straight solid rod's program: 203k lines
    /// → 54k); the move's lean is the largest of the points it passes, so the program's lean
    /// figures are the same. A path's moves depend on its points alone, so paths are planned
    /// on all threads and pushed in order ([`Builder::push_axial`]).
    pub(super) fn moves(&self, pts: &[Oriented]) -> AxialRun {
        let mut run = AxialRun {
            moves: Vec::with_capacity(pts.len()),
            splits: 0,
        };
        let Some(first) = pts.first() else {
            return run;
        };
        // a straight path's points are all at one A and C, and so are its stretches' midpoints
        // and replayed tips (the same numbers interpolated): its rotations are made once
        // ([`Kinematics::forward_at`] and `inverse_at` are the same arithmetic); a bent one's
        // change at every point
        let one = self.kin.pose_of_path(pts);
        let one = one.as_ref();
        let mut m0 = self.machine(first, one);
        let mut i = 0;
        while i + 1 < pts.len() {
            let j = if one.is_some() {
                collinear_end(pts, i)
            } else {
                i + 1
            };
            let m1 = self.machine(&pts[j], one);
            self.stretch((&pts[i], m0), (&pts[j], m1), 0, &mut run, one);
            if let Some(m) = run.moves.last_mut() {
                for o in &pts[i + 1..j] {
                    m.lean_deg = m.lean_deg.max(o.lean_deg);
                    m.excess_lean_deg = m.excess_lean_deg.max(o.lean_deg - o.forced_lean_deg);
                }
            }
            m0 = m1;
            i = j;
        }
        run
    }

    /// The machine point of an oriented tip ([`Kinematics::forward`]), by `one`'s rotations when
    /// the whole path is at one A and C.
    fn machine(
        &self,
        o: &Oriented,
        one: Option<&crate::kinematics::Pose>,
    ) -> nalgebra::Point3<f64> {
        let p = o.tip + self.lift;
        match one {
            Some(pose) => self.kin.forward_at(pose, &p),
            None => self.kin.forward(&p, o.a_deg, o.c_deg),
        }
    }

    /// One stretch of an axial path from `o0` (where the machine is, at machine point `m0`)
    /// to `o1` (at `m1`), with A and C turning along. Marlin interpolates X Y Z A C linearly
    /// together, so the tip's path over the part is not the chord o0→o1: the stretch is halved
    /// until the tip, replayed as the firmware moves it, stays within [`TIP_TOLERANCE_MM`] of
    /// the chord. F is the X/Y/Z feed in which the tip crosses the part at `v` mm/s, slowed
    /// (the move planned longer) where an axis' own `machine.max_feed` would bind; E is from
    /// the part-frame length.
    fn stretch(
        &self,
        (o0, m0): (&Oriented, nalgebra::Point3<f64>),
        (o1, m1): (&Oriented, nalgebra::Point3<f64>),
        depth: usize,
        run: &mut AxialRun,
        one: Option<&crate::kinematics::Pose>,
    ) {
        let (kin, lift) = (self.kin, self.lift);
        let part_len = (o1.tip - o0.tip).norm();
        let mut dev = 0.0f64;
        for t in [0.25, 0.5, 0.75] {
            let m = m0 + (m1 - m0) * t;
            let a = o0.a_deg + (o1.a_deg - o0.a_deg) * t;
            let c = o0.c_deg + (o1.c_deg - o0.c_deg) * t;
            let p = match one {
                Some(pose) => kin.inverse_at(pose, &m),
                None => kin.inverse(&m, a, c),
            } - lift;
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
            let half = (&mid, self.machine(&mid, one));
            run.splits += 1;
            self.stretch((o0, m0), half, depth + 1, run, one);
            self.stretch(half, (o1, m1), depth + 1, run, one);
            return;
        }
        let d = [
            m1.x - m0.x,
            m1.y - m0.y,
            m1.z - m0.z,
            o1.a_deg - o0.a_deg,
            o1.c_deg - o0.c_deg,
            part_len * self.e_per_mm,
        ];
        let nominal = part_len / self.v;
        let mut t = nominal;
        for (di, mf) in d.iter().zip(self.max_feed) {
            if mf > 0.0 {
                t = t.max(di.abs() / mf);
            }
        }
        let mut slowed_mm = None;
        if t > nominal * (1.0 + 1e-9) {
            // 0.5 % to spare, so the printed (rounded) F and positions never let the firmware
            // find an axis over its limit and clamp the move itself
            t *= 1.005;
            slowed_mm = Some(part_len);
        }
        let xyz = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        // Marlin's rule: F is the X/Y/Z feed when they move, else the rotary one
        let feed = if xyz > 1e-4 {
            xyz / t * 60.0
        } else {
            d[3].hypot(d[4]) / t * 60.0
        };
        run.moves.push(AxialMove {
            to: Axes {
                x: m1.x,
                y: m1.y,
                z: m1.z,
                a: o1.a_deg,
                c: o1.c_deg,
            },
            e: part_len * self.e_per_mm,
            feed,
            slowed_mm,
            lean_deg: o1.lean_deg,
            excess_lean_deg: o1.lean_deg - o1.forced_lean_deg,
        });
    }
}
