//! Collision avoidance along a path: the pose test over azimuth and tilt candidates, and
//! [`avoid_path`], which re-plans the orientations whose head meets an obstacle.

#[allow(unused_imports)]
use super::*;

/// Azimuths sampled around the normal by [`avoid_path`].
pub const AZIMUTHS: usize = 12;

/// Tilt steps sampled from the normal out to the head's lean budget by [`avoid_path`].
pub const TILTS: usize = 5;

/// Points on each side of a colliding stretch that are re-planned with it, so the lean eases in
/// and out instead of jumping.
pub const EASE_POINTS: usize = 8;

/// Most poses [`avoid_path`] tests at one A and C, or at rotations within [`NEAR_ROTATION`],
/// after one search of the obstacles ([`PoseTest::hits_near_rotation`]). The search's box
/// spans their tips, so a longer run keeps blocks only a few of them could meet; a shorter one
/// searches more often (a 50k straight pipe's job, measured before the search grew its boxes
/// by the run's tips: 7.05 G instructions at 16, 6.90 G at 64, 6.89 G unlimited).
const RUN_POSES: usize = 64;

/// How far from the first pose's rotation (the Frobenius norm of the difference of the
/// matrices: √2 times the angle between them, in radians, for small angles) the rotations of
/// a run of poses [`avoid_path`] tests together may lie. The search of a run grows every
/// group by the rotations' spread times its reach from the tips, so a wide spread keeps too
/// many blocks and a narrow one searches too often. The 50k hollow arc's whole job took
/// 6.84 G instructions at 0 (runs at one rotation only), 6.47 G at 0.025, 6.49 G at 0.035 and
/// 6.54 G at 0.05; with the spread taken from the run's first pose (not its middle one) and as
/// the Frobenius norm (not the spectral one), 6.61 G at 0.01, 6.57 G at 0.015 and 6.89 G at
/// 0.1.
pub(super) const NEAR_ROTATION: f64 = 0.025;

/// Cost of a degree of lean beyond the least the A range forces, against the squared machine
/// rotation (|ΔA| + |ΔC|)², degrees², between consecutive points.
pub(super) const LEAN_WEIGHT: f64 = 4.0;

/// A nominal pose as [`PoseTest::hits_near_rotation`] takes it: the point, the path's own
/// samples before it (table frame, machine length; oldest first) and its machine length.
pub(super) type Pose<'a> = (&'a Oriented, &'a [(Vector3<f64>, f64)], f64);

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
pub(super) struct Candidate {
    pub(super) dir: Vector3<f64>,
    pub(super) a: f64,
    pub(super) c: Option<f64>,
    /// C used for the pose (the nominal path's where C is undefined), degrees.
    pub(super) c_pose: f64,
    pub(super) excess: f64,
}

impl PoseTest<'_> {
    /// The first obstacle the head meets with the nozzle along `dir` (lean `lean_rad` off the
    /// normal) at A, C over `o`'s layer point; `own` are this path's earlier samples
    /// (table frame, machine length along the path; oldest first) and `s_here` the length at
    /// this point.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn hit(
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
        let tp = self.tip(o, lean_rad);
        let r = *self.kin.rotation(a, c).matrix();
        for g in grids {
            if let Some(h) = g.first_hit(shape, &r, &tp) {
                return Some(h);
            }
        }
        self.own_hit(shape, &r, &tp, own, s_here)
    }

    /// The table-frame tip over `o`'s layer point with the nozzle `lean_rad` off the normal
    /// (raised by half the flat's drop).
    fn tip(&self, o: &Oriented, lean_rad: f64) -> Vector3<f64> {
        (o.surface + o.normal * (self.flat_r * lean_rad.sin()) + self.lift).coords
    }

    /// Whether [`PoseTest::hit`] finds anything at each of `poses` (nominal points in print
    /// order, each with its own samples and length as `hit` takes them), pose k at rotation
    /// `rots[k]` (its A and C, [`Kinematics::rotation`]), pushed to `out`: the same answers as
    /// `hit` pose by pose. The blocks each grid could put in the head's way from any of their
    /// tips, at any rotation within the poses' spread of the middle pose's (the largest
    /// spectral norm of `rots[k] − rots[mid]`), are found once
    /// ([`Obstacles::reachable_blocks`], into `among`, one list per grid) and each pose
    /// searches those alone at its own rotation ([`Obstacles::first_hit_in`]); of the path's
    /// own samples it searches only those that could rise more than `shape.above` over the
    /// lowest tip at one of those rotations (`hit` meets none lower).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn hits_near_rotation(
        &self,
        shape: &HeadShape,
        poses: &[Pose<'_>],
        rots: &[Matrix3<f64>],
        grids: &[&Obstacles],
        among: &mut [Vec<(u32, u32)>],
        out: &mut Vec<bool>,
    ) {
        let Some(r) = rots.get(rots.len() / 2) else {
            return;
        };
        let spread = rotation_spread(r, rots);
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let tips: Vec<Vector3<f64>> = poses
            .iter()
            .map(|(o, _, _)| self.tip(o, o.lean_deg.to_radians()))
            .collect();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        let mut floor = f64::INFINITY;
        for tp in &tips {
            lo = lo.inf(tp);
            hi = hi.sup(tp);
            floor = floor.min(up.dot(tp));
        }
        for (g, pts) in grids.iter().zip(among.iter_mut()) {
            g.reachable_blocks(shape, r, spread, floor, &lo, &hi, pts);
        }
        // the path's own samples (each pose's a prefix of the last one's): a sample p over a
        // tip t at rotation r′ stands at most spread·|p − t| higher than at `r`, and
        // |p − t| ≤ |p − centre| + the tips' box's half diagonal; one that, so raised, is not
        // more than `above` over the lowest tip (by the margin of `reachable_blocks`) is met
        // at no pose, so only the others are searched
        let level = floor + shape.above - 1e-6;
        let (tc, th) = (0.5 * (lo + hi), (0.5 * (hi - lo)).norm());
        let rise = |p: &Vector3<f64>| turned_by(spread, (p - tc).norm() + th);
        // those others, oldest first, as indices into the last pose's samples
        let risers: Vec<usize> = poses.last().map_or_else(Vec::new, |(_, own, _)| {
            own.iter()
                .enumerate()
                .filter(|(_, (p, _))| up.dot(p) + rise(p) > level)
                .map(|(i, _)| i)
                .collect()
        });
        for (((_, own, s_here), tp), rk) in poses.iter().zip(&tips).zip(rots) {
            let hit = grids
                .iter()
                .zip(among.iter())
                .any(|(g, blocks)| g.first_hit_in(blocks, shape, rk, tp).is_some())
                || (!risers.is_empty() && {
                    let newest_first = risers.iter().rev().filter_map(|&i| own.get(i));
                    self.own_hit_of(shape, rk, tp, newest_first, *s_here)
                        .is_some()
                });
            out.push(hit);
        }
    }

    /// The first of this path's own samples `own` (oldest first) the head meets at tip `tp`,
    /// rotation `r`, leaving out the stretch within `ignore_mm` behind `s_here`.
    pub(super) fn own_hit(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
        own: &[(Vector3<f64>, f64)],
        s_here: f64,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        self.own_hit_of(shape, r, tp, own.iter().rev(), s_here)
    }

    /// [`PoseTest::own_hit`] among `newest_first`: some of the path's own samples, newest first
    /// (their lengths never growing, so the stretch left out is where they begin).
    fn own_hit_of<'s>(
        &self,
        shape: &HeadShape,
        r: &Matrix3<f64>,
        tp: &Vector3<f64>,
        newest_first: impl Iterator<Item = &'s (Vector3<f64>, f64)>,
        s_here: f64,
    ) -> Option<(HeadPart, ObstacleKind, Vector3<f64>)> {
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // newest first: the stretch `check` ignores comes first
        for (p, _) in newest_first.skip_while(|(_, s)| s_here - s <= self.ignore_mm) {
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
    pub(super) fn candidates(&self, o: &Oriented, nominal_dir: &Vector3<f64>) -> Vec<Candidate> {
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
                    c_pose: c.map_or(o.c_deg, |c| super::super::nearest_turn(c, o.c_deg)),
                    excess: (lean - o.forced_lean_deg).max(0.0),
                });
            }
        }
        out
    }

    /// The nozzle length that clears the pose (by doubling, then halving to 0.25 mm).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn clearing_length(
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
/// `nominal` (the least-lean orientation, [`crate::kinematics::orient::orient_path`]) run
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
    let owns: Vec<&[(Vector3<f64>, f64)]> = (0..n).map(own_before).collect();
    // the nominal poses, a run of them at rotations within NEAR_ROTATION of the run's first
    // (a straight pipe's whole path at one A and C; a few points of a bent one's) at a time
    // (a straight pipe's path is at one A and C throughout: one pose)
    let mut poses = crate::kinematics::PoseCache::default();
    let rots: Vec<Matrix3<f64>> = order
        .iter()
        .map(|&i| {
            let o = &nominal[i];
            *poses.at(t.kin, o.a_deg, o.c_deg).rotation.matrix()
        })
        .collect();
    let mut colliding = Vec::with_capacity(n);
    let mut among = vec![Vec::new(); grids.len()];
    let mut k = 0;
    while k < n {
        let o = &nominal[order[k]];
        let last = n.min(k + RUN_POSES);
        // (a rotation that is not a number joins no run: its distance is no number either)
        let near = |kk: usize| (rots[kk] - rots[k]).norm() <= NEAR_ROTATION;
        let end = (k + 1..last).find(|&kk| !near(kk)).unwrap_or(last);
        if end == k + 1 {
            let lean = o.lean_deg.to_radians();
            let hit = t.hit(shape, o, lean, o.a_deg, o.c_deg, grids, owns[k], s_at[k]);
            colliding.push(hit.is_some());
            k = end;
            continue;
        }
        let poses: Vec<_> = (k..end)
            .map(|kk| (&nominal[order[kk]], owns[kk], s_at[kk]))
            .collect();
        t.hits_near_rotation(
            shape,
            &poses,
            &rots[k..end],
            grids,
            &mut among,
            &mut colliding,
        );
        k = end;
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
