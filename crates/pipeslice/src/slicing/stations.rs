//! Arc-length stations along the skeleton (eq. 2–3) with rotation-minimizing frames, the
//! thinnest wall, and the check that each station's section matches the fitted contour.

#[allow(unused_imports)]
use super::*;

/// Equal arc-length stations (eq. 2–3): LayerNums = 1 + round(S/S_m), S_m = S/(LayerNums − 1),
/// u_i with arc length i·S_m, and rotation-minimizing section frames starting from the identity.
pub fn stations(curve: &SkeletonCurve, spacing: f64) -> Result<(Vec<Station>, f64), SlicingError> {
    let total = curve.length();
    if !(total.is_finite() && total > spacing * 0.5) || total <= 1e-6 {
        return Err(SlicingError::TooShort { length_mm: total });
    }
    let layer_nums = 1 + ((total / spacing).round() as usize).max(1);
    let sm = total / (layer_nums - 1) as f64;
    let mut us = Vec::with_capacity(layer_nums);
    for i in 0..layer_nums {
        let u = if i == 0 {
            0.0
        } else if i == layer_nums - 1 {
            1.0
        } else {
            curve.u_at_length(i as f64 * sm)
        };
        us.push(u);
    }
    let frames = rotation_minimizing_frames(curve, &us);
    let out = us
        .iter()
        .zip(frames)
        .enumerate()
        .map(|(i, (&u, frame))| {
            let d = curve.d1(u);
            let (theta, delta) = theta_delta(&d);
            Station {
                index: i,
                u,
                s: i as f64 * sm,
                point: curve.point(u),
                tangent: Unit::new_normalize(d),
                theta_rad: theta,
                delta_rad: delta,
                frame,
            }
        })
        .collect();
    Ok((out, sm))
}

/// Rotation-minimizing frames at the parameters `us` (increasing), by the double reflection
/// method with 16 sub-steps per interval; the first frame is the one closest to the identity
/// whose third column is the tangent.
pub fn rotation_minimizing_frames(curve: &SkeletonCurve, us: &[f64]) -> Vec<Rotation3<f64>> {
    let mut frames = Vec::with_capacity(us.len());
    if us.is_empty() {
        return frames;
    }
    let t_at = |u: f64| curve.d1(u).try_normalize(1e-300).unwrap_or_else(Vector3::z);
    let mut x = curve.point(us[0]);
    let mut t = t_at(us[0]);
    let mut r = {
        let e = Vector3::x();
        let r = e - t * t.dot(&e);
        r.try_normalize(1e-9).unwrap_or_else(|| {
            let e = Vector3::y();
            (e - t * t.dot(&e)).normalize()
        })
    };
    let frame_of = |r: &Vector3<f64>, t: &Vector3<f64>| {
        let y = t.cross(r);
        Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[*r, y, *t]))
    };
    frames.push(frame_of(&r, &t));
    const SUB: usize = 16;
    for w in us.windows(2) {
        for k in 1..=SUB {
            let u = w[0] + (w[1] - w[0]) * k as f64 / SUB as f64;
            let x1 = curve.point(u);
            let t1 = t_at(u);
            let v1 = x1 - x;
            let c1 = v1.dot(&v1);
            if c1 > 1e-300 {
                let rl = r - v1 * (2.0 / c1 * v1.dot(&r));
                let tl = t - v1 * (2.0 / c1 * v1.dot(&t));
                let v2 = t1 - tl;
                let c2 = v2.dot(&v2);
                r = if c2 > 1e-300 {
                    rl - v2 * (2.0 / c2 * v2.dot(&rl))
                } else {
                    rl
                };
            }
            // re-orthonormalise against drift
            r = (r - t1 * t1.dot(&r)).normalize();
            x = x1;
            t = t1;
        }
        frames.push(frame_of(&r, &t));
    }
    frames
}

/// Thinnest wall between the outer contour and the bore (or the outer contour's inradius about
/// the origin for a solid section), mm.
pub fn thinnest_wall(outer: &ClosedCurve, bore: Option<&ClosedCurve>) -> f64 {
    const N: usize = 720;
    let outer_pts: Vec<Point2<f64>> = (0..N)
        .map(|i| outer.point(i as f64 * std::f64::consts::TAU / N as f64))
        .collect();
    match bore {
        None => outer_pts
            .iter()
            .map(|p| p.coords.norm())
            .fold(f64::INFINITY, f64::min),
        Some(b) => {
            let bore_pts: Vec<Point2<f64>> = (0..N)
                .map(|i| b.point(i as f64 * std::f64::consts::TAU / N as f64))
                .collect();
            let seg_dist = |p: &Point2<f64>| {
                let mut best = f64::INFINITY;
                for i in 0..N {
                    let a = bore_pts[i];
                    let c = bore_pts[(i + 1) % N];
                    let ab = c - a;
                    let l2 = ab.norm_squared();
                    let s = if l2 > 0.0 {
                        ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    best = best.min((p - (a + ab * s)).norm());
                }
                best
            };
            outer_pts.iter().map(seg_dist).fold(f64::INFINITY, f64::min)
        }
    }
}

/// Checks that the model's cross-sections match the bottom section swept along the skeleton:
/// at every `every`-th station, the model's outer section loop around the skeleton must lie
/// within `tol` of the swept outer contour. Catches tapers, flanges and bulges.
pub fn check_sections(
    mesh: &Mesh,
    model: &PipeModel,
    stations: &[Station],
    tol: f64,
) -> Result<f64, SlicingError> {
    let mut worst = 0.0f64;
    let bottom_r = model.outer.mean_radius();
    let m = stations.len();
    if m < 3 {
        return Ok(0.0);
    }
    // skip the stations right at the end faces (the cut there runs through the caps); the
    // stations are cut on one thread per core, then judged in order (the first one off is the
    // error, whatever the thread count)
    let inner = &stations[1..m - 1];
    let index = SectionIndex::new(mesh);
    let measured = crate::par::map_ordered(inner, 0, |st| {
        let loops = index.section(mesh, &st.point, &st.tangent);
        // the loop with the largest area that contains the skeleton point: the outer wall
        let inv = st.frame.inverse();
        let mut best: Option<(f64, Vec<Point2<f64>>)> = None;
        for l in loops.iter().filter(|l| l.closed) {
            let pts: Vec<Point2<f64>> = l
                .points
                .iter()
                .map(|p| {
                    let v = inv * (p - st.point);
                    Point2::new(v.x, v.y)
                })
                .collect();
            let area = ring_area(&pts.iter().map(|q| [q.x, q.y]).collect());
            if area <= 0.0 || !polygon::contains(&pts, [0.0, 0.0]) {
                continue;
            }
            if best.as_ref().is_none_or(|(a, _)| area > *a) {
                best = Some((area, pts));
            }
        }
        let (_, pts) = best?;
        let mut dev = 0.0f64;
        let mut rsum = 0.0;
        for p in &pts {
            let t = p.y.atan2(p.x).rem_euclid(std::f64::consts::TAU);
            let r_model = p.coords.norm();
            let r_swept = model.outer.point(t).coords.norm();
            dev = dev.max((r_model - r_swept).abs());
            rsum += r_model;
        }
        Some((dev, rsum / pts.len() as f64))
    });
    for (st, m) in inner.iter().zip(measured) {
        let Some((dev, radius_here_mm)) = m else {
            continue;
        };
        worst = worst.max(dev);
        if dev > tol {
            return Err(SlicingError::SectionChanges {
                s_mm: st.s,
                deviation_mm: dev,
                radius_here_mm,
                radius_bottom_mm: bottom_r,
            });
        }
    }
    Ok(worst)
}
