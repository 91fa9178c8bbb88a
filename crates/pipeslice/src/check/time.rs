//! The time model (see the module docs of [`super`]): per-move trapezoids under Marlin's feed rule,
//! per-axis feed and acceleration limits and junction deviation.

#[allow(unused_imports)]
use super::*;

// ---------------------------------------------------------------------------------------------
// Time estimate

/// Result of [`estimate_time`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimeEstimate {
    /// Motion + dwells, s.
    pub total_s: f64,
    /// Dwells, s.
    pub dwell_s: f64,
    /// Motion of `;PHASE:support` moves, s.
    pub support_s: f64,
    /// Motion of `;PHASE:axial` moves, s.
    pub axial_s: f64,
}

pub(super) struct Block {
    pub(super) len: f64,
    pub(super) v_nom: f64,
    pub(super) accel: f64,
    pub(super) unit: Option<Vector3<f64>>,
    /// Max entry speed from the junction with the previous block.
    pub(super) v_junction: f64,
    pub(super) phase: Phase,
}

/// Duration of a trapezoid of length `len` from `v0` to `v1` with cruise `vmax`, accel `a`.
pub fn trapezoid_time(len: f64, v0: f64, v1: f64, vmax: f64, a: f64) -> f64 {
    if len <= 0.0 || vmax <= 0.0 {
        return 0.0;
    }
    if a <= 0.0 || !a.is_finite() {
        return len / vmax;
    }
    let v0 = v0.min(vmax);
    let v1 = v1.min(vmax);
    let d_acc = (vmax * vmax - v0 * v0) / (2.0 * a);
    let d_dec = (vmax * vmax - v1 * v1) / (2.0 * a);
    if d_acc + d_dec <= len {
        (vmax - v0) / a + (vmax - v1) / a + (len - d_acc - d_dec) / vmax
    } else {
        let vp = ((2.0 * a * len + v0 * v0 + v1 * v1) / 2.0)
            .sqrt()
            .max(v0.max(v1));
        (vp - v0) / a + (vp - v1) / a
    }
}

/// Estimated print time (see the module docs for the model).
pub fn estimate_time(replay: &Replay, profile: &Profile, opts: &CheckOptions) -> TimeEstimate {
    let mf = profile.machine.max_feed;
    let ma = profile.machine.max_accel;
    // Lines where the planner empties (dwell, homing).
    let mut stops: Vec<usize> = replay.dwells.iter().map(|d| d.line).collect();
    stops.extend(
        replay
            .modes
            .iter()
            .filter(|m| m.kind == parse::ModeKind::Home)
            .map(|m| m.line),
    );
    stops.sort_unstable();
    let mut blocks: Vec<Block> = Vec::with_capacity(replay.moves.len());
    let mut stop_i = 0;
    let mut prev_line = 0;
    for m in &replay.moves {
        let mut stopped = false;
        while stop_i < stops.len() && stops[stop_i] <= m.line {
            if stops[stop_i] > prev_line {
                stopped = true;
            }
            stop_i += 1;
        }
        prev_line = m.line;
        let d = m.axis_delta();
        let (len, unit) = match m.basis {
            FeedBasis::Linear => {
                let v = Vector3::new(d[0], d[1], d[2]);
                let n = v.norm();
                (n, Some(v / n))
            }
            FeedBasis::Rotary => ((d[3] * d[3] + d[4] * d[4]).sqrt(), None),
            FeedBasis::Filament => (d[5].abs(), None),
        };
        if len.is_nan() || len <= 0.0 || !len.is_finite() {
            continue;
        }
        let mut v = m.feed.unwrap_or(opts.default_feed_mm_min) / 60.0;
        let mut a = f64::INFINITY;
        for i in 0..6 {
            let di = d[i].abs();
            if di > 1e-12 {
                v = v.min(mf[i] * len / di);
                a = a.min(ma[i] * len / di);
            }
        }
        let prev = blocks.last();
        let v_junction = match (prev, unit, stopped) {
            (Some(p), Some(u), false) => match p.unit {
                Some(pu) => {
                    let cos_theta = -pu.dot(&u);
                    let vj = if cos_theta > 0.999_999 {
                        0.0
                    } else if cos_theta < -0.999_999 {
                        f64::INFINITY
                    } else {
                        let sin_half = (0.5 * (1.0 - cos_theta)).sqrt();
                        (a * opts.junction_deviation_mm * sin_half / (1.0 - sin_half)).sqrt()
                    };
                    vj.min(v).min(p.v_nom)
                }
                None => 0.0,
            },
            _ => 0.0,
        };
        blocks.push(Block {
            len,
            v_nom: v,
            accel: a,
            unit,
            v_junction,
            phase: m.phase,
        });
    }
    let n = blocks.len();
    // entry[i]: speed at the start of block i; entry[n] = 0.
    let mut entry = vec![0.0; n + 1];
    for i in 0..n {
        entry[i] = blocks[i].v_junction;
    }
    for i in (0..n).rev() {
        let b = &blocks[i];
        let reach = (entry[i + 1] * entry[i + 1] + 2.0 * b.accel * b.len).sqrt();
        entry[i] = entry[i].min(reach);
    }
    for i in 0..n {
        let b = &blocks[i];
        let reach = (entry[i] * entry[i] + 2.0 * b.accel * b.len).sqrt();
        entry[i + 1] = entry[i + 1].min(reach);
    }
    let mut est = TimeEstimate::default();
    for (i, b) in blocks.iter().enumerate() {
        let t = trapezoid_time(b.len, entry[i], entry[i + 1], b.v_nom, b.accel);
        est.total_s += t;
        match b.phase {
            Phase::Support => est.support_s += t,
            Phase::Axial => est.axial_s += t,
            _ => {}
        }
    }
    est.dwell_s = replay.dwells.iter().map(|d| d.seconds).sum::<f64>() + 0.0;
    est.total_s += est.dwell_s;
    est
}
