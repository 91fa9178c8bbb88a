//! Checking against a model mesh: the signed distance of every extruding tip from the model's
//! surface (`deviation`), and the nozzle's lean off the surface normal and the tip's speed over
//! the part (histograms), the lean measured against the wall (the end faces left out).

#[allow(unused_imports)]
use super::*;
use pipeslice_geom::distance::{Scratch, Subset};

pub(super) const LEAN_EDGES: [f64; 10] = [0.0, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 90.0];

pub(super) const SPEED_EDGES: [f64; 9] = [0.0, 0.5, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 2.0];

pub(super) fn range_histogram(values: &[f64], edges: &[f64]) -> Vec<RangeBin> {
    edges
        .iter()
        .enumerate()
        .map(|(i, &from)| {
            let to = edges.get(i + 1).copied().unwrap_or(f64::INFINITY);
            RangeBin {
                from,
                to,
                count: values.iter().filter(|v| **v >= from && **v < to).count(),
            }
        })
        .collect()
}

/// The nozzle's lean off the model's surface normal at the end tip of the axial move `m`
/// (`end`: its index among `q.tips`), degrees: against the smooth normal of the wall's point
/// nearest the tip ([`super::overhang::Queried::wall_nearest`]), or of the whole model's
/// without a wall. `last` keeps the last A and C's rotation ([`crate::kinematics::LastRotation`]:
/// a path's moves share it on a straight pipe, and its sines and cosines were a third of this
/// measure's cost).
fn axial_lean(
    kin: &Kinematics,
    q: &super::overhang::Queried,
    m: &ReplayMove,
    end: usize,
    last: &mut crate::kinematics::LastRotation,
) -> Option<f64> {
    let n = match q.wall {
        Some(wall) => q.md.normal_at_in(wall, q.wall_nearest(end)?)?,
        None => q.md.normal_at((*q.nearest.get(end)?)?)?,
    };
    let axis = Kinematics::inverse_dir_by(last.at(kin, m.to.a, m.to.c), &Vector3::z());
    Some(axis.dot(&n).clamp(-1.0, 1.0).acos().to_degrees())
}

/// Whether [`motion`] measures move `m`: an extruding move of the axial phase that moves X, Y
/// or Z.
fn is_axial_extrusion(m: &ReplayMove) -> bool {
    m.kind == ReplayKind::Extrude && m.phase == Phase::Axial && m.xyz_length() > 0.0
}

/// The nozzle's lean off the model's surface normal at the end of every extruding move of the
/// axial phase, (G-code line, degrees), sorted by line, as [`motion`] measures it for the
/// lean histogram of `check --model` (against the wall, the end faces left out): what
/// `preview --color lean` colours the moves by. `model` is in the table frame.
pub fn lean_per_move(text: &str, profile: &Profile, model: ModelRef<'_>) -> Vec<(usize, f64)> {
    let replay = crate::gcode::parse::parse(text);
    let kin = Kinematics::from_config(&profile.kinematics);
    let built;
    let md = match model.distance {
        Some(md) => md,
        None => {
            built = MeshDistance::new(model.mesh);
            &built
        }
    };
    let answers = Answers::of(&replay, &kin, profile, model, md);
    let q = answers.queried(md);
    let mut last = crate::kinematics::LastRotation::default();
    let mut out: Vec<(usize, f64)> = replay
        .moves
        .iter()
        .enumerate()
        .filter(|(_, m)| is_axial_extrusion(m))
        .filter_map(|(i, m)| {
            let end = q.tips.end_of_move[i];
            Some((m.line, axial_lean(&kin, &q, m, end, &mut last)?))
        })
        .collect();
    out.sort_by_key(|x| x.0);
    out
}

/// Moves per parallel task of [`motion`] (fixed, so the split does not depend on the thread
/// count).
const MOVES_PER_TASK: usize = 8192;

/// Lean and tip speed of the extruding moves of the axial phase (see [`Motion`]). The lean is
/// measured at each move's end tip against the smooth normal of the nearest point of the
/// model's wall (`q.wall`): the answer in `q.nearest` when it lies on the wall, else the
/// wall's own nearest. The end faces are left out, as the paths run along the wall and end at
/// them: measured against the nearest end face, the last tips of every path read 50-80° (600
/// moves of a clean straight pipe, 12k of a solid rod). Without a wall (end faces not found),
/// the nearest point of the whole model.
///
/// Each move's lean and speed depend on that move alone: they are computed on
/// [`crate::par::default_threads`] threads in tasks of [`MOVES_PER_TASK`] moves and summed in
/// program order afterwards, so the sums are those of one pass.
pub(super) fn motion(
    replay: &Replay,
    kin: &Kinematics,
    q: &super::overhang::Queried,
    profile: &Profile,
) -> Motion {
    let tips = q.tips;
    let mf = profile.machine.max_feed;
    let v_axial = profile.speed.axial;
    // per axial move: its lean, and its speed ratio and length over the part when timed
    let of_move = |i: usize,
                   m: &ReplayMove,
                   last: &mut crate::kinematics::LastRotation|
     -> (Option<f64>, Option<(f64, f64)>) {
        let end = tips.end_of_move[i];
        // the move's start tip: the previous move's end tip when that move ended where this
        // one starts (the same axis values, so the same inverse kinematics), else computed
        let prev_end = i
            .checked_sub(1)
            .and_then(|k| Some((replay.moves.get(k)?, *tips.end_of_move.get(k)?)))
            .filter(|(pm, e)| *e != usize::MAX && pm.to == m.from)
            .and_then(|(_, e)| tips.tips.get(e));
        let p0 = match prev_end {
            Some(t) => t.0,
            None => kin.inverse(&m.from.xyz(), m.from.a, m.from.c),
        };
        // the move's end tip, as `extruding_tips` computed it
        let p1 = tips.tips[end].0;
        let lean = axial_lean(kin, q, m, end, last);
        let part_len = (p1 - p0).norm();
        let d = m.axis_delta();
        let f = m.feed.unwrap_or(1500.0) / 60.0;
        let mut t = if f > 0.0 { m.xyz_length() / f } else { 0.0 };
        for (di, lim) in d.iter().zip(mf) {
            if lim > 0.0 {
                t = t.max(di.abs() / lim);
            }
        }
        let speed = (t > 0.0 && v_axial > 0.0).then(|| (part_len / t / v_axial, part_len));
        (lean, speed)
    };
    let tasks: Vec<usize> = (0..replay.moves.len()).step_by(MOVES_PER_TASK).collect();
    let parts = crate::par::map_ordered(&tasks, 0, |&first| {
        let last = (first + MOVES_PER_TASK).min(replay.moves.len());
        let mut rotation = crate::kinematics::LastRotation::default();
        (first..last)
            .filter(|&i| is_axial_extrusion(&replay.moves[i]))
            .map(|i| of_move(i, &replay.moves[i], &mut rotation))
            .collect::<Vec<_>>()
    });
    let mut leans = Vec::new();
    let mut speeds = Vec::new();
    let (mut ok_mm, mut total_mm) = (0.0, 0.0);
    for (lean, speed) in parts.into_iter().flatten() {
        if let Some(lean) = lean {
            leans.push(lean);
        }
        if let Some((r, part_len)) = speed {
            speeds.push(r);
            total_mm += part_len;
            if (r - 1.0).abs() <= 0.05 {
                ok_mm += part_len;
            }
        }
    }
    let mut sorted = leans.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        if sorted.is_empty() {
            0.0
        } else {
            sorted[((sorted.len() as f64 * q) as usize).min(sorted.len() - 1)]
        }
    };
    Motion {
        moves: speeds.len().max(leans.len()),
        lean_max_deg: sorted.last().copied().unwrap_or(0.0),
        lean_p99_deg: pct(0.99),
        lean_histogram: range_histogram(&leans, &LEAN_EDGES),
        speed_ok_share: if total_mm > 0.0 {
            ok_mm / total_mm
        } else {
            1.0
        },
        speed_histogram: range_histogram(&speeds, &SPEED_EDGES),
    }
}

pub(super) const HIST_EDGES: [f64; 11] =
    [-2.0, -1.0, -0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5, 1.0, 2.0];

/// The histogram's counts of finite distances `ds`: bin k is [edge k−1, edge k) of
/// [`HIST_EDGES`], the outer edges ±∞, so a distance falls in the bin of the number of edges
/// at or below it (one pass, one binary search each).
fn bin_counts(ds: impl Iterator<Item = f64>) -> [usize; HIST_EDGES.len() + 1] {
    let mut counts = [0usize; HIST_EDGES.len() + 1];
    for d in ds {
        counts[HIST_EDGES.partition_point(|&e| e <= d)] += 1;
    }
    counts
}

/// How far outside the model's surface a tip may lie, mm: 0.1 mm plus half a bead
/// (`process.path_width`), the nozzle tip being the top of its bead.
pub fn deviation_tolerance_mm(profile: &Profile) -> f64 {
    0.1 + 0.5 * profile.process.path_width
}

/// The `thinnest_wall_mm` the slicer wrote in the header ([`crate::gcode::header`]), mm.
pub(super) fn header_wall_mm(text: &str) -> Option<f64> {
    crate::gcode::header::HeaderFields::read(text).thinnest_wall_mm
}

/// An extruding tip: (part-frame tip, line, of the standoff tube: a support tip below the
/// pipe's base face, `process.standoff` high, which the model does not hold and the deviation
/// does not judge).
pub(super) type Tip = (Point3<f64>, usize, bool);

/// The wall's nearest points to the tips whose nearest point of the model lies off it, (tip,
/// answer) in tip order ([`nearest_all`]).
pub(super) type OffWall = Vec<(usize, Option<Nearest>)>;

/// The extruding tips the deviation judges, in the order it judges them, and for each move
/// the index of its end tip among them (`usize::MAX`: not an extruding move).
pub(super) struct Tips {
    pub(super) tips: Vec<Tip>,
    pub(super) end_of_move: Vec<usize>,
}

/// The extruding tips of `replay` in the part frame; `base_z` is the pipe's base face
/// (`process.standoff`), below which a support tip is the standoff tube's.
pub(super) fn extruding_tips(replay: &Replay, kin: &Kinematics, base_z: f64) -> Tips {
    let mut tips = Vec::new();
    let mut end_of_move = vec![usize::MAX; replay.moves.len()];
    let mut prev_extrude = false;
    let mut poses = crate::kinematics::PoseCache::default();
    for (i, m) in replay.moves.iter().enumerate() {
        if m.kind == ReplayKind::Extrude {
            let support =
                m.phase == Phase::Support || (m.phase == Phase::Unknown && m.to.a.abs() < 1e-6);
            let standoff = |p: &Point3<f64>| support && p.z < base_z - 1e-3;
            if !prev_extrude && m.from_known {
                let p = kin.inverse_at(poses.at(kin, m.from.a, m.from.c), &m.from.xyz());
                tips.push((p, m.line, standoff(&p)));
            }
            let p = kin.inverse_at(poses.at(kin, m.to.a, m.to.c), &m.to.xyz());
            end_of_move[i] = tips.len();
            tips.push((p, m.line, standoff(&p)));
            prev_extrude = true;
        } else if m.kind != ReplayKind::Unretract {
            prev_extrude = false;
        }
    }
    Tips { tips, end_of_move }
}

/// What the model measures query once: the extruding tips, their nearest points of the model,
/// the model's wall ([`super::overhang::wall_of`]) and its nearest points where the model's
/// lies off it ([`nearest_all`]).
pub(super) struct Answers {
    tips: Tips,
    nearest: Vec<Option<Nearest>>,
    wall: Option<Subset>,
    off_wall: OffWall,
}

impl Answers {
    /// The answers for `replay`'s tips against `model`, whose distance structure is `md`.
    pub(super) fn of(
        replay: &Replay,
        kin: &Kinematics,
        profile: &Profile,
        model: ModelRef<'_>,
        md: &MeshDistance,
    ) -> Answers {
        let tips = extruding_tips(replay, kin, profile.process.standoff);
        let wall = super::overhang::wall_of(model, md);
        let (nearest, off_wall) = nearest_all(md, &tips, wall.as_ref());
        Answers {
            tips,
            nearest,
            wall,
            off_wall,
        }
    }

    /// The answers as the measures take them.
    pub(super) fn queried<'a>(&'a self, md: &'a MeshDistance) -> super::overhang::Queried<'a> {
        super::overhang::Queried {
            md,
            tips: &self.tips,
            nearest: &self.nearest,
            wall: self.wall.as_ref(),
            wall_only: &self.off_wall,
        }
    }
}

/// Tips per parallel task of [`nearest_all`] (fixed, so the split does not depend on the thread
/// count; the answers do not depend on it either).
pub(super) const TIPS_PER_TASK: usize = 4096;

/// [`MeshDistance::nearest`] of every tip but the standoff tube's (`None`: nothing uses
/// them, and a tip up to `process.standoff` below the base face is the costliest query there
/// is, every triangle of the base rim nearly as near as the nearest); and for every tip whose
/// nearest point lies off the `wall` (on an end face), the wall's nearest point, as (tip,
/// answer) in tip order (the lean and the support overhang are measured against the wall).
/// On [`crate::par::default_threads`] threads in tasks of [`TIPS_PER_TASK`] tips, each query
/// starting from the previous one's triangle (a wall query from the last wall triangle either
/// query answered: the previous tip's, where its nearest lay on the wall).
pub(super) fn nearest_all(
    md: &MeshDistance,
    tips: &Tips,
    wall: Option<&Subset>,
) -> (Vec<Option<Nearest>>, OffWall) {
    let mut full: Vec<Option<Nearest>> = vec![None; tips.tips.len()];
    let parts = crate::par::map_chunks_into(
        &tips.tips,
        &mut full,
        TIPS_PER_TASK,
        0,
        |first, chunk, answers| {
            let (mut hint, mut wall_hint) = (None, None);
            let mut scratch = Scratch::default();
            let mut off_wall = Vec::new();
            for (k, (&(p, _, standoff), answer)) in chunk.iter().zip(answers).enumerate() {
                if standoff {
                    continue;
                }
                let n = md.nearest_hinted_with(&p, hint, &mut scratch);
                hint = n.map(|n| n.0);
                if let (Some(wall), Some(near)) = (wall, n) {
                    if wall.keeps(near.0) {
                        // the wall's nearest triangle to this tip: the hint of the next tip
                        // whose nearest lies off the wall (usually the next along this path,
                        // near an end face)
                        wall_hint = Some(near.0);
                    } else {
                        let w = md.nearest_in(wall, &p, wall_hint, &mut scratch);
                        wall_hint = w.map(|w| w.0);
                        off_wall.push((first + k, w));
                    }
                }
                *answer = n;
            }
            off_wall
        },
    );
    let off_wall: OffWall = parts.into_iter().flatten().collect();
    (full, off_wall)
}

/// Distances of the extruding tips from the model, and a `deviation` finding for every tip of
/// the pipe's layers (every tip except the support's below the pipe's base face, the standoff
/// tube, `process.standoff` high) that lies outside the surface by more than
/// [`deviation_tolerance_mm`] or, when the header gives the thinnest wall, deeper inside than
/// that wall plus the tolerance. The statistics are those of the same tips: the standoff
/// tube's are only counted (they lie up to `process.standoff` below the model, and put a
/// maximum of +30 mm and a mean of +3.6 mm on a clean job).
pub(super) fn deviation(
    md: &MeshDistance,
    tips: &Tips,
    nearest: &[Option<Nearest>],
    profile: &Profile,
    text: &str,
    f: &mut Findings,
) -> Deviation {
    let tol = deviation_tolerance_mm(profile);
    let wall = header_wall_mm(text);
    let mut ds: Vec<(f64, usize)> = Vec::with_capacity(tips.tips.len());
    // one finding per line at most (a move's start and end both off would repeat it)
    let mut judge = |d: f64, line: usize| -> bool {
        if !d.is_finite() {
            return false;
        }
        if d > tol {
            f.push(line, FindingKind::Deviation, || {
                format!(
                    "tip {d:.3} mm outside the model's surface (tolerance {tol:.3} mm: 0.1 mm + half \
                     a bead): this G-code does not print this model; give the model it was sliced \
                     from, with the same --base and --scale"
                )
            });
        } else if let Some(w) = wall.filter(|w| -d > w + tol) {
            f.push(line, FindingKind::Deviation, || {
                format!(
                    "tip {:.3} mm inside the model's surface, deeper than its wall ({w:.3} mm, as \
                     the header says) plus {tol:.3} mm: this G-code does not print this model; give \
                     the model it was sliced from",
                    -d
                )
            });
        } else {
            return false;
        }
        true
    };
    let mut flagged = None;
    let mut standoff_tips = 0;
    for (&(p, line, standoff), near) in tips.tips.iter().zip(nearest) {
        if standoff {
            standoff_tips += 1;
            continue;
        }
        let d = md.signed(&p, *near);
        if flagged != Some(line) && judge(d, line) {
            flagged = Some(line);
        }
        ds.push((d, line));
    }
    let ds: Vec<(f64, usize)> = ds.into_iter().filter(|(d, _)| d.is_finite()).collect();
    let n = ds.len();
    let counts = bin_counts(ds.iter().map(|x| x.0));
    let mut histogram: Vec<Bin> = Vec::with_capacity(HIST_EDGES.len() + 1);
    let mut prev = f64::NEG_INFINITY;
    for (&e, &count) in HIST_EDGES
        .iter()
        .chain(std::iter::once(&f64::INFINITY))
        .zip(&counts)
    {
        histogram.push(Bin {
            from_mm: prev,
            to_mm: e,
            count,
        });
        prev = e;
    }
    if n == 0 {
        return Deviation {
            samples: 0,
            standoff_tips,
            min_mm: 0.0,
            max_mm: 0.0,
            mean_mm: 0.0,
            mean_abs_mm: 0.0,
            max_abs_mm: 0.0,
            worst_line: 0,
            histogram,
        };
    }
    let mut worst = (0.0f64, 0usize);
    for &(d, l) in &ds {
        if d.abs() > worst.0 {
            worst = (d.abs(), l);
        }
    }
    Deviation {
        samples: n,
        standoff_tips,
        min_mm: ds.iter().map(|x| x.0).fold(f64::INFINITY, f64::min),
        max_mm: ds.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max),
        mean_mm: ds.iter().map(|x| x.0).sum::<f64>() / n as f64,
        mean_abs_mm: ds.iter().map(|x| x.0.abs()).sum::<f64>() / n as f64,
        max_abs_mm: worst.0,
        worst_line: worst.1,
        histogram,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One pass with a binary search bins as the per-bin filter `prev <= d < edge` did: every
    /// edge, its neighbours one ulp away, and values between and beyond.
    #[test]
    fn bin_counts_are_the_per_bin_filters() {
        let mut ds = vec![-1e9, 0.0, -0.0, 0.05, 1e9, -2.5, 3.0];
        for &e in &HIST_EDGES {
            ds.extend([e, e.next_down(), e.next_up()]);
        }
        let counts = bin_counts(ds.iter().copied());
        let mut prev = f64::NEG_INFINITY;
        for (k, &e) in HIST_EDGES
            .iter()
            .chain(std::iter::once(&f64::INFINITY))
            .enumerate()
        {
            let filtered = ds.iter().filter(|&&d| d >= prev && d < e).count();
            assert_eq!(counts[k], filtered, "bin {k} [{prev}, {e})");
            prev = e;
        }
        assert_eq!(counts.iter().sum::<usize>(), ds.len());
    }
}
