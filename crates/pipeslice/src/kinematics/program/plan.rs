//! The axial phase's plan: the print order of the paths, each path oriented and re-planned
//! around what it would meet, or the refusal naming the region and what would clear it.

#[allow(unused_imports)]
use super::*;

/// The order in which a layer's paths are printed.
///
/// On a bent pipe the surface under the nozzle can tilt sideways even with the nozzle on the
/// normal (where the A range forces a lean, and through the section's own curvature), so one
/// neighbouring path may lie higher than the tip. A path printed next to a neighbour that is
/// already there and higher would drag the nozzle through it, so: when neighbour j+1, seen at
/// path j's own A and C at each point, rises more than `rise_limit` above path j's tip, j must be
/// printed before j+1 (and likewise for j−1). The paths form a ring of such precedences; Kahn's
/// algorithm orders them, always taking the next allowed path in the sweep direction `dir` (+1:
/// increasing C) from `c_start`, by its start C `cs[j]`: modulo a turn when C is unbounded
/// (`wrap`), else straight along the bounded C range (turning back only when nothing is left
/// ahead). A straight pipe has no precedences and prints in order around the ring.
#[allow(clippy::too_many_arguments)] // one call site; the arguments are the layer and its context
pub(super) fn path_order(
    kin: &Kinematics,
    paths: &[Vec<Oriented>],
    cs: &[f64],
    lift: nalgebra::Vector3<f64>,
    rise_limit: f64,
    c_start: f64,
    dir: f64,
    wrap: bool,
) -> Vec<usize> {
    let n = paths.len();
    if n == 0 {
        return Vec::new();
    }
    // rise[j][0]: neighbour j−1 above path j (at path j's axes); rise[j][1]: neighbour j+1.
    let mut rise = vec![[0.0f64; 2]; n];
    for j in 0..n {
        let (jm, jp) = ((j + n - 1) % n, (j + 1) % n);
        // (a straight path's points share one A and C: one pose for the path; a bent one's
        // change at every point)
        let one = kin.pose_of_path(&paths[j]);
        for (i, o) in paths[j].iter().enumerate() {
            // the point and its neighbours' at this point's A and C: one pose for the three
            let own;
            let pose = match &one {
                Some(p) => p,
                None => {
                    own = kin.pose(o.a_deg, o.c_deg);
                    &own
                }
            };
            let z = |q: &Oriented| kin.forward_at(pose, &(q.tip + lift)).z;
            let z0 = z(o);
            let at = |k: usize| paths[k].get(i).or(paths[k].last());
            if let Some(q) = at(jm) {
                rise[j][0] = rise[j][0].max(z(q) - z0);
            }
            if let Some(q) = at(jp) {
                rise[j][1] = rise[j][1].max(z(q) - z0);
            }
        }
    }
    // precedence edges on the ring: after[j] lists paths that must come after j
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
                    let step = |j: usize| {
                        let d = (cs[j] - c_now) * dir;
                        if wrap {
                            d.rem_euclid(360.0)
                        } else if d >= -1e-9 {
                            d
                        } else {
                            1e6 - d
                        }
                    };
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
        c_now = if wrap {
            nearest_turn(cs[j], c_now)
        } else {
            cs[j]
        };
        order.push(j);
    }
    order
}

/// One axial path in print order: (layer index, path index, whole turns added to its C,
/// printed top to bottom).
pub(super) type PlanEntry = (usize, usize, f64, bool);

/// What the collision-aware orientation changed.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct AvoidStats {
    pub(super) paths: usize,
    pub(super) points: usize,
    pub(super) max_excess_deg: f64,
}

/// Each path's whole turn (nearest the C so far when C is unbounded; with `limits.c`, the turn
/// that puts the path's whole C range inside them) and its start C with that turn.
pub(super) fn layer_turns(
    layer: &[Vec<Oriented>],
    c_lim: Option<[f64; 2]>,
    c_prev: f64,
    k: usize,
) -> Result<(Vec<f64>, Vec<f64>), ProgramError> {
    let mut shifts = Vec::with_capacity(layer.len());
    for (j, path) in layer.iter().enumerate() {
        let (lo, hi) = c_span(path);
        let shift = match c_lim {
            None => 0.0,
            Some(lim) => fit_turn(lo, hi, lim, c_prev).ok_or(ProgramError::CRange {
                k,
                j,
                lo_deg: lo,
                hi_deg: hi,
                min_deg: lim[0],
                max_deg: lim[1],
            })?,
        };
        shifts.push(shift);
    }
    let cs = layer
        .iter()
        .zip(&shifts)
        .map(|(p, sh)| p.first().map_or(0.0, |o| o.c_deg) + sh)
        .collect();
    Ok((shifts, cs))
}

/// The section angles of a set of paths as an arc of the circle (the complement of the widest
/// gap), degrees, the start in (−180, 180].
pub(super) fn section_arc(mut ts: Vec<f64>) -> (f64, f64) {
    if ts.is_empty() {
        return (0.0, 0.0);
    }
    ts.sort_by(f64::total_cmp);
    ts.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let mut t_rng = (ts[0], ts[ts.len() - 1]);
    let mut gap = 360.0 - (ts[ts.len() - 1] - ts[0]);
    for w2 in ts.windows(2) {
        if w2[1] - w2[0] > gap {
            gap = w2[1] - w2[0];
            t_rng = (w2[1], w2[0] + 360.0);
        }
    }
    if t_rng.0 > 180.0 {
        (t_rng.0 - 360.0, t_rng.1 - 360.0)
    } else {
        t_rng
    }
}

/// The refusal for points of a layer where no orientation within the lean budget is clear.
pub(super) fn collision_refusal(
    toolpath: &Toolpath,
    li: usize,
    blocked: &[(usize, Blocked)],
    profile: &Profile,
    budget_deg: f64,
    samples: usize,
) -> ProgramError {
    let layer = &toolpath.axial[li];
    let mut s_rng = (f64::INFINITY, f64::NEG_INFINITY);
    let mut ts = Vec::new();
    for (j, b) in blocked {
        let s = toolpath.stations.get(b.index).map_or(0.0, |st| st.s);
        s_rng = (s_rng.0.min(s), s_rng.1.max(s));
        if let Some(p) = layer.paths.get(*j) {
            ts.push(p.t_rad.to_degrees().rem_euclid(360.0));
        }
    }
    let t_rng = section_arc(ts);
    // the hit reported: the one needing the longest nozzle (none at all first)
    let worst = blocked
        .iter()
        .map(|(_, b)| b)
        .max_by(|x, y| {
            let key = |b: &Blocked| b.nozzle_length_mm.unwrap_or(f64::INFINITY);
            key(x).total_cmp(&key(y))
        })
        .cloned();
    let Some(w) = worst else {
        return ProgramError::Collides {
            s_from_mm: s_rng.0,
            s_to_mm: s_rng.1,
            t_from_deg: t_rng.0,
            t_to_deg: t_rng.1,
            k: layer.k,
            part: HeadPart::Cone,
            what: ObstacleKind::Table,
            above_mm: 0.0,
            off_axis_mm: 0.0,
            budget_deg,
            samples,
            fix: String::new(),
        };
    };
    let now = profile.head.nozzle_length;
    let fix = match w.nozzle_length_mm {
        Some(l) => format!(
            "a nozzle at least {l:.1} mm long (head.nozzle_length, now {now:.1} mm: the heater \
             block and carriage that far above the tip) would clear it; or a slimmer {} \
             (it meets it {:.1} mm off the nozzle axis)",
            w.part.name(),
            w.q.x.hypot(w.q.y)
        ),
        None => format!(
            "no nozzle length clears it (the {} is in the way right above the tip); a gentler \
             bend or the pipe split there would",
            w.part.name()
        ),
    };
    ProgramError::Collides {
        s_from_mm: s_rng.0,
        s_to_mm: s_rng.1,
        t_from_deg: t_rng.0,
        t_to_deg: t_rng.1,
        k: layer.k,
        part: w.part,
        what: w.kind,
        above_mm: w.q.z,
        off_axis_mm: w.q.x.hypot(w.q.y),
        budget_deg,
        samples,
        fix,
    }
}

/// One path's avoidance: `None` when its nominal orientations are clear, the avoidance and
/// the path oriented along it, or the points where nothing within the lean budget is clear.
type AvoidStep = Result<Option<(crate::kinematics::head::Avoidance, Vec<Oriented>)>, Vec<Blocked>>;

/// Axial paths per layer below which [`avoid_layer`] stays on one thread.
const SPLIT_LAYER_PATHS: usize = 8;

/// The share of a layer's paths [`avoid_layer`] takes on this thread, in 25ths, when there is
/// no cost of an earlier layer to split by ([`split_at`]). The other thread first fills its
/// grid with this thread's paths' nominal tips, which takes about 0.44 of the time their
/// avoidance takes (a 50k solid rod's layers of 19–126 paths), so the two finish together when
/// this thread takes a / (2a − p) = 1 / (2 − 0.44) = 0.64 of the paths (an even split left this
/// thread idle for a third of the layer's time). The answer does not depend on the share.
const FIRST_SHARE_25THS: usize = 16;

/// What [`avoid_layer`] measured of each path of a layer (by path index): the seconds its
/// avoidance took, and those its tips' insertion into the layer's grid took.
pub(super) type PathCosts = Vec<(f64, f64)>;

/// Where [`avoid_layer`] cuts `order` (the layer's `n` paths in print order): the first cut
/// positions on this thread, the rest on the other, which first inserts the first part's tips.
///
/// From `prior` (the costs of the layer below, [`PathCosts`]), each path's cost estimated as
/// that of the path at the same place around the section there (path j of n is path
/// j·m/n of m: the paths of a layer go around the section in index order), the cut where this
/// thread's avoidance first costs at least the other's insertions and avoidance. The cost along
/// the order is far from even on a bend (the paths on its inner side meet more material): a
/// fixed share left one thread idle for up to 60 % of a layer (the 50k hollow arc's layers took
/// 18 and 7 ms on the two sides). Without `prior`, [`FIRST_SHARE_25THS`]. The answer does not
/// depend on the cut, only the time does.
pub(super) fn split_at(order: &[usize], prior: &PathCosts) -> usize {
    let n = order.len();
    let fixed = n * FIRST_SHARE_25THS / 25;
    let m = prior.len();
    if m == 0 || n < 2 {
        return fixed;
    }
    let est = |j: usize| prior[(j * m / n).min(m - 1)];
    let total: f64 = order.iter().map(|&j| est(j).0 + est(j).1).sum();
    if !(total > 0.0 && total.is_finite()) {
        return fixed;
    }
    // this thread's part against the other's, as the cut moves along
    let (mut mine, mut theirs) = (0.0, total);
    for (c, &j) in order.iter().enumerate().take(n - 1) {
        let (avoid, insert) = est(j);
        mine += avoid + insert;
        theirs -= avoid;
        if mine >= theirs {
            return c + 1;
        }
    }
    n - 1
}

/// [`avoid_path`] of every path of layer `li` in `order` (directions alternating from
/// `reverse`), each against `base` and the paths before it in the layer (their tips as
/// oriented, in a grid of their own), and that grid after the last, with what each path cost
/// ([`PathCosts`], for the next layer's [`split_at`] from `prior`, this layer's below's).
///
/// The avoidance of one path depends on the material before it, not on the avoidance of the
/// others unless one of them is moved (a leaning nozzle's flat puts the tip elsewhere). So the
/// second part of the order is taken on another thread from the first part's nominal tips,
/// while this thread takes the first part ([`split_at`]); when no path of the first part is
/// moved that is the sequential answer exactly (the same grid, filled in the same order), else
/// the second part is taken again after the first. The same steps and grid either way (issue
/// 12: the avoidance was a sixth of a solid rod's job, on one core).
#[allow(clippy::too_many_arguments)]
fn avoid_layer(
    test: &PoseTest<'_>,
    toolpath: &Toolpath,
    li: usize,
    nominal: &[Vec<Oriented>],
    order: &[usize],
    reverse: bool,
    base: &Obstacles,
    lift: nalgebra::Vector3<f64>,
    prior: &PathCosts,
) -> (Vec<AvoidStep>, Obstacles, PathCosts) {
    let side = test.side;
    // a path's tips (table frame) into a grid, each along its surface normal (the direction
    // its cell's slab bounds heights along: near the nozzle axes of the paths printed over and
    // beside it)
    let insert_path = |grid: &mut Obstacles, o: &[Oriented]| {
        let tips: Vec<nalgebra::Vector3<f64>> = o.iter().map(|o| (o.tip + lift).coords).collect();
        let normals: Vec<nalgebra::Vector3<f64>> = o.iter().map(|o| o.normal).collect();
        grid.insert_polyline_along(&tips, &normals, 0.5, ObstacleKind::EarlierPath);
    };
    // the paths `order[range]` in turn, from `grid`; `rev` is the direction before the first
    let run = |range: std::ops::Range<usize>,
               grid: &mut Obstacles,
               costs: &mut Vec<(usize, f64, f64)>|
     -> Vec<AvoidStep> {
        let mut rev = if range.start % 2 == 0 {
            reverse
        } else {
            !reverse
        };
        order[range]
            .iter()
            .map(|&j| {
                rev = !rev;
                let t0 = std::time::Instant::now();
                let points = &toolpath.axial[li].paths[j].points;
                let dirs = nearest_directions(points, side);
                let step = match avoid_path(test, &nominal[j], &dirs, rev, &[base, grid]) {
                    Ok(None) => Ok(None),
                    Ok(Some(av)) => {
                        let o =
                            orient_directions(test.kin, points, &av.dirs, side, test.flat_r, 0.0);
                        Ok(Some((av, o)))
                    }
                    Err(b) => Err(b),
                };
                let laid = match &step {
                    Ok(Some((_, o))) => &o[..],
                    _ => &nominal[j][..],
                };
                let t1 = std::time::Instant::now();
                insert_path(grid, laid);
                let (avoid, insert) = ((t1 - t0).as_secs_f64(), t1.elapsed().as_secs_f64());
                costs.push((j, avoid, insert));
                step
            })
            .collect()
    };
    // the costs by path index
    let by_path = |parts: &[&Vec<(usize, f64, f64)>]| -> PathCosts {
        let mut out = vec![(0.0, 0.0); toolpath.axial[li].paths.len()];
        for &(j, a, i) in parts.iter().flat_map(|p| p.iter()) {
            if let Some(c) = out.get_mut(j) {
                *c = (a, i);
            }
        }
        out
    };
    let n = order.len();
    if crate::par::default_threads() < 2 || n < SPLIT_LAYER_PATHS {
        let mut grid = Obstacles::new();
        let mut costs = Vec::with_capacity(n);
        let steps = run(0..n, &mut grid, &mut costs);
        return (steps, grid, by_path(&[&costs]));
    }
    let cut = split_at(order, prior);
    let ((second, grid_b, costs_b), (first, mut grid_a, costs_a)) = crate::par::join(
        true,
        || {
            let mut grid = Obstacles::new();
            for &j in &order[..cut] {
                insert_path(&mut grid, &nominal[j]);
            }
            let mut costs = Vec::with_capacity(n - cut);
            let steps = run(cut..n, &mut grid, &mut costs);
            (steps, grid, costs)
        },
        || {
            let mut grid = Obstacles::new();
            let mut costs = Vec::with_capacity(cut);
            let steps = run(0..cut, &mut grid, &mut costs);
            (steps, grid, costs)
        },
    );
    let mut steps = first;
    if steps.iter().all(|s| !matches!(s, Ok(Some(_)))) {
        steps.extend(second);
        (steps, grid_b, by_path(&[&costs_a, &costs_b]))
    } else {
        let mut costs_c = Vec::with_capacity(n - cut);
        steps.extend(run(cut..n, &mut grid_a, &mut costs_c));
        (steps, grid_a, by_path(&[&costs_a, &costs_c]))
    }
}

/// What is there before the first axial path: the table's points, then the support tube's
/// loops (closed, sampled every 0.5 mm), in that order. With threads to spare the loops of the
/// upper layers go into a grid of their own beside the rest, absorbed after it: the same
/// structure ([`Obstacles::absorb`]), so the split is only about time (it puts about half the
/// points on each side).
fn base_obstacles(
    toolpath: &Toolpath,
    profile: &Profile,
    lift: nalgebra::Vector3<f64>,
) -> Obstacles {
    let table = table_points(profile, 1.0, true);
    let layers = &toolpath.support;
    let add_layers = |grid: &mut Obstacles, layers: &[crate::slicing::SupportLayer]| {
        for layer in layers {
            for lp in &layer.loops {
                let mut pts: Vec<_> = lp.points.iter().map(|p| (p + lift).coords).collect();
                if let Some(p0) = pts.first().copied() {
                    pts.push(p0);
                }
                grid.insert_polyline(&pts, 0.5, ObstacleKind::Support);
            }
        }
    };
    let with_table = |layers: &[crate::slicing::SupportLayer]| {
        let mut grid = Obstacles::new();
        grid.extend(table.iter().map(|p| p.coords), ObstacleKind::Table);
        add_layers(&mut grid, layers);
        grid
    };
    if crate::par::default_threads() < 2 || layers.len() < 2 {
        return with_table(layers);
    }
    // the first layer index of the upper half, by points (the loops' points stand for their
    // samples)
    let points =
        |l: &crate::slicing::SupportLayer| l.loops.iter().map(|lp| lp.points.len()).sum::<usize>();
    let total = table.len() + layers.iter().map(points).sum::<usize>();
    let mut below = table.len();
    let split = layers
        .iter()
        .position(|l| {
            below += points(l);
            2 * below >= total
        })
        .map_or(layers.len(), |k| k + 1)
        .clamp(1, layers.len());
    let (lower, upper) = layers.split_at(split);
    let (mut base, rest) = crate::par::join(
        true,
        || with_table(lower),
        || {
            let mut grid = Obstacles::new();
            add_layers(&mut grid, upper);
            grid
        },
    );
    base.absorb(&rest, None);
    base
}

/// The print order of every axial path, and orientations clear of collisions.
///
/// Per layer (inside-out): the paths' order ([`path_order`], serpentine in C), then along that
/// order every path's least-lean orientation is tested against what is there when it is printed
/// — the table, the support tube, the earlier layers, the paths of this layer printed before it
/// and its own earlier stretch — and re-planned around collisions ([`avoid_path`]). The order is
/// recomputed with the new orientations; when it changes, the layer is re-planned once in the
/// new order (which is then kept). A point with no clear orientation within the lean budget
/// refuses the pipe ([`ProgramError::Collides`]), unless `keep_collisions` (`--force`)
/// keeps it at the least lean for the pre-flight check to report.
#[allow(clippy::too_many_arguments)] // one call site; the planner's inputs and its two outputs
pub(super) fn plan_axial(
    toolpath: &Toolpath,
    oriented: &mut [Vec<Vec<Oriented>>],
    kin: &Kinematics,
    profile: &Profile,
    lift: nalgebra::Vector3<f64>,
    keep_collisions: bool,
    stats: &mut AvoidStats,
    avoided: &mut Vec<Vec<Option<(usize, f64)>>>,
) -> Result<Vec<PlanEntry>, ProgramError> {
    avoided.clear();
    avoided.extend(oriented.iter().map(|l| vec![None; l.len()]));
    let rise_limit = 0.5 * profile.process.layer_height;
    let c_lim = profile.limits.c;
    let side = TiltSide::new(profile.process.tilt, profile.limits.a);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let budget = profile.head.lean_budget_deg(profile.process.layer_height);
    let shape = HeadShape::new(profile);
    let test = PoseTest {
        kin,
        shape: &shape,
        lift,
        side,
        flat_r,
        budget_deg: budget,
        ignore_mm: 0.5 * profile.head.nozzle_diameter + profile.process.path_width,
    };
    let mut base = base_obstacles(toolpath, profile, lift);
    let mut plan: Vec<PlanEntry> = Vec::new();
    let mut c_prev = 0.0;
    // Paths alternate in direction along the pipe (bottom → top, then top → bottom): along a
    // bend or a helix each path turns C by as much as the normal turns, so the next path picks
    // up where the last one ended instead of turning C all the way back (and the head does not
    // travel back along the pipe).
    let mut reverse = true;
    // The order of layer `li`'s paths as planned from `c_prev` (the C the last layer ended at).
    let order_of =
        |li: usize, layer: &[Vec<Oriented>], c_prev: f64| -> Result<Vec<usize>, ProgramError> {
            let k = toolpath.axial[li].k;
            // serpentine: C sweeps up on even layers and back down on odd ones, so it stays within
            // about one turn
            let dir = if li % 2 == 0 { 1.0 } else { -1.0 };
            let (_, cs) = layer_turns(layer, c_lim, c_prev, k)?;
            Ok(path_order(
                kin,
                layer,
                &cs,
                lift,
                rise_limit,
                c_prev,
                dir,
                c_lim.is_none(),
            ))
        };
    // the next layer's nominal orientations and their order, made beside the last layer's
    // absorption into `base`
    let mut next: Option<(Vec<Vec<Oriented>>, Vec<usize>)> = None;
    // what the layer below cost, path by path (where the next layer's split falls)
    let mut prior = PathCosts::new();
    for li in 0..oriented.len() {
        let k = toolpath.axial[li].k;
        let (nominal, mut order) = match next.take() {
            Some(n) => n,
            None => {
                let nominal = oriented[li].clone();
                let order = order_of(li, &nominal, c_prev)?;
                (nominal, order)
            }
        };
        let mut layer_grid = Obstacles::new();
        let mut layer_costs = PathCosts::new();
        for attempt in 0..2 {
            oriented[li].clone_from(&nominal);
            let mut layer_stats = AvoidStats::default();
            avoided[li].iter_mut().for_each(|a| *a = None);
            let mut blocked: Vec<(usize, Blocked)> = Vec::new();
            let (steps, grid, costs) = avoid_layer(
                &test, toolpath, li, &nominal, &order, reverse, &base, lift, &prior,
            );
            layer_grid = grid;
            layer_costs = costs;
            for (&j, step) in order.iter().zip(steps) {
                match step {
                    Ok(None) => {}
                    Ok(Some((av, o))) => {
                        oriented[li][j] = o;
                        avoided[li][j] = Some((av.moved, av.max_excess_deg));
                        layer_stats.paths += 1;
                        layer_stats.points += av.moved;
                        layer_stats.max_excess_deg =
                            layer_stats.max_excess_deg.max(av.max_excess_deg);
                    }
                    Err(b) => blocked.extend(b.into_iter().map(|b| (j, b))),
                }
            }
            // (kept: the blocked paths stay at the least lean, for check to report)
            if !blocked.is_empty() && !keep_collisions {
                let samples = 1 + AZIMUTHS * TILTS;
                return Err(collision_refusal(
                    toolpath, li, &blocked, profile, budget, samples,
                ));
            }
            let changed = layer_stats.paths > 0;
            if attempt == 1 || !changed {
                stats.paths += layer_stats.paths;
                stats.points += layer_stats.points;
                stats.max_excess_deg = stats.max_excess_deg.max(layer_stats.max_excess_deg);
                break;
            }
            let again = order_of(li, &oriented[li], c_prev)?;
            if again == order {
                stats.paths += layer_stats.paths;
                stats.points += layer_stats.points;
                stats.max_excess_deg = stats.max_excess_deg.max(layer_stats.max_excess_deg);
                break;
            }
            order = again;
        }
        prior = layer_costs;
        // The layer's paths go into `base` for the layers after it. Beside that, which needs
        // only `base` and the layer's grid: the layer's plan entries and the C it ends at, then
        // the next layer's nominal orientations and order, which need only those. The same
        // values as one after the other.
        let (oriented, base, plan) = (&*oriented, &mut base, &mut plan);
        let ((), rest) = pipeslice_geom::par::join(
            crate::par::default_threads() > 1,
            || base.absorb(&layer_grid, Some(ObstacleKind::EarlierLayer)),
            || -> Result<_, ProgramError> {
                let layer = &oriented[li];
                let (shifts, _) = layer_turns(layer, c_lim, c_prev, k)?;
                let (mut c, mut rev) = (c_prev, reverse);
                for j in order {
                    rev = !rev;
                    let (Some(first), Some(last)) = (layer[j].first(), layer[j].last()) else {
                        continue;
                    };
                    let (entry, exit) = if rev {
                        (last.c_deg, first.c_deg)
                    } else {
                        (first.c_deg, last.c_deg)
                    };
                    let shift = if c_lim.is_none() {
                        // consecutive paths are a few degrees apart: the turn nearest the last
                        // one
                        nearest_turn(entry, c) - entry
                    } else {
                        shifts[j]
                    };
                    c = exit + shift;
                    plan.push((li, j, shift, rev));
                }
                let upcoming = match oriented.get(li + 1) {
                    Some(layer) => {
                        let nominal = layer.clone();
                        let order = order_of(li + 1, &nominal, c)?;
                        Some((nominal, order))
                    }
                    None => None,
                };
                Ok((c, rev, upcoming))
            },
        );
        let (c, rev, upcoming) = rest?;
        (c_prev, reverse, next) = (c, rev, upcoming);
    }
    Ok(plan)
}
