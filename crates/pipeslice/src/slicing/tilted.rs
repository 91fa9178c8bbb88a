//! The support's tilted layers: planes across the skeleton turned toward its tangent within the
//! thickness band (see the README's *The support tube*).

#[allow(unused_imports)]
use super::*;

/// A support layer's plane: its point on the skeleton (at arc length `s`, the skeleton extended
/// straight past its top end) and its unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportPlane {
    /// Arc length of the skeleton point, mm.
    pub s: f64,
    /// The skeleton point, part frame.
    pub origin: Point3<f64>,
    /// Unit normal (the build direction).
    pub normal: Vector3<f64>,
}

impl SupportPlane {
    /// Local thickness at `p` of a layer with normal `n` lying on this plane: the distance from
    /// `p` along −`n` down to this plane, mm.
    pub fn thickness_below(&self, p: &Point3<f64>, n: &Vector3<f64>) -> f64 {
        (p - self.origin).dot(&self.normal) / n.dot(&self.normal)
    }
}

/// S(s) and the unit tangent T(s) at arc length `s`, the skeleton extended straight past its ends.
pub(super) fn skeleton_at(
    curve: &SkeletonCurve,
    total: f64,
    s: f64,
) -> (Point3<f64>, Vector3<f64>) {
    let tangent = |u: f64| curve.d1(u).try_normalize(1e-300).unwrap_or_else(Vector3::z);
    if s >= total {
        let t = tangent(1.0);
        (curve.point(1.0) + t * (s - total), t)
    } else if s <= 0.0 {
        let t = tangent(0.0);
        (curve.point(0.0) + t * s, t)
    } else {
        let u = curve.u_at_length(s);
        (curve.point(u), tangent(u))
    }
}

/// `n` turned toward `t` (both unit) by at most `max_rad`, in their common plane.
pub fn turn_toward(n: &Vector3<f64>, t: &Vector3<f64>, max_rad: f64) -> Vector3<f64> {
    let ang = n.angle(t);
    if ang <= max_rad {
        return *t;
    }
    match Unit::try_new(n.cross(t), 1e-12) {
        Some(axis) => Rotation3::from_axis_angle(&axis, max_rad) * n,
        None => *n,
    }
}

/// The section of `mesh` by the plane through `origin` with unit normal `n`, shifted back along
/// `n` by `back`, as rings in the plane's own frame (`q` takes `n` onto +Z about `origin`): the
/// mesh near the origin (within `reach`) is turned so the plane is horizontal and cut by the
/// planar sectioner. Only the part of the section around the skeleton is kept: the outer rings
/// that contain the origin (or, where none does, at an oblique end, the nearest one within
/// `keep` of it) and the holes inside them.
pub(super) fn plane_rings(
    mesh: &Mesh,
    origin: &Point3<f64>,
    n: &Vector3<f64>,
    back: f64,
    reach: f64,
    keep: f64,
) -> (Rotation3<f64>, Vec<Ring>) {
    let q = Rotation3::rotation_between(n, &Vector3::z())
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let r2 = reach * reach;
    let mut map = vec![usize::MAX; mesh.vertices.len()];
    let mut local = Mesh {
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    for f in &mesh.faces {
        if f.iter()
            .all(|&i| (mesh.vertices[i] - origin).norm_squared() <= r2)
        {
            let mut g = [0usize; 3];
            for (k, &i) in f.iter().enumerate() {
                if map[i] == usize::MAX {
                    map[i] = local.vertices.len();
                    local
                        .vertices
                        .push(Point3::from(q * (mesh.vertices[i] - origin)));
                }
                g[k] = map[i];
            }
            local.faces.push(g);
        }
    }
    let rings: Vec<Ring> = loops_2d(&local, -back)
        .iter()
        .map(|r| simplify_ring(r, 0.002, 0.0))
        .collect();
    let o = [0.0, 0.0];
    let outers: Vec<&Ring> = rings.iter().filter(|r| ring_area(r) > 0.0).collect();
    let mut kept: Vec<&Ring> = outers
        .iter()
        .copied()
        .filter(|r| polygon::contains(r, o))
        .collect();
    if kept.is_empty() {
        let dist = |r: &Ring| {
            r.iter()
                .map(|p| p[0].hypot(p[1]))
                .fold(f64::INFINITY, f64::min)
        };
        if let Some(r) = outers
            .iter()
            .copied()
            .filter(|r| dist(r) <= keep)
            .min_by(|a, b| dist(a).total_cmp(&dist(b)))
        {
            kept.push(r);
        }
    }
    let mut out: Vec<Ring> = kept.iter().map(|r| (*r).clone()).collect();
    for h in rings.iter().filter(|r| ring_area(r) < 0.0) {
        if kept.iter().any(|r| polygon::contains(r, h[0])) {
            out.push(h.clone());
        }
    }
    (q, out)
}

/// The tilted support layers above the last planar one (top at `z_last`), indices from
/// `first_index`.
///
/// Each layer lies on a plane P_i through the skeleton point S(s_i) with unit normal n_i; its
/// perimeters fill the section of the support mesh by P_i (taken half a layer below it, in P_i's
/// own frame, by the planar sectioner and the same fill). The sequence is greedy from the last
/// planar layer P_0 (z = `z_last`, n_0 = +Z): n_{i+1} is n_i turned toward the tangent
/// T(s_{i+1}) by at most δ, and s_{i+1} is chosen (bisection) so the layer is one
/// `support_layer_height` thick at the skeleton. δ starts at the turn that keeps the wedge's
/// thickness within [`SUPPORT_BAND`] across the previous section, and is halved until the
/// thickness measured at every point of the new section (the distance along n_{i+1} down to
/// P_i) lies in the band. Once caught up, n_i = T(s_i): the paper's tangent planes (eq. 10–11),
/// and the last layer lies on the top end face. A layer whose normal lags the tangent by more
/// than `support_overhang` (a bend too tight for the band) is refused.
pub(super) fn tilted_layers(
    model: &PipeModel,
    mesh: &Mesh,
    z_last: f64,
    first_index: usize,
    params: &SliceParams,
    fill: impl Fn(&[Ring]) -> Vec<Ring>,
    warnings: &mut Vec<String>,
) -> Result<Vec<SupportLayer>, SlicingError> {
    let curve = &model.skeleton;
    let total = curve.length();
    let hs = params.support_layer_height;
    let band = [SUPPORT_BAND[0] * hs, SUPPORT_BAND[1] * hs];
    let overhang = params.support_overhang_deg.to_radians();
    // the support's largest radius about the skeleton (in a plane across it)
    let r_out = model.outer.max_radius();
    // a section across the tube at up to support_overhang from the tangent stays within `keep`
    let keep = r_out / overhang.cos().max(0.1) + 2.0 * hs;
    let reach = keep + r_out + 4.0 * hs + 2.0;
    // P_0: the top of the last planar layer, through the skeleton point at that height
    let s0 = {
        let (mut lo, mut hi) = (0.0f64, total);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if skeleton_at(curve, total, mid).0.z < z_last {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let mut prev = SupportPlane {
        s: s0,
        origin: skeleton_at(curve, total, s0).0,
        normal: Vector3::z(),
    };
    // distance of the previous section from its skeleton point
    let mut rho = r_out / (prev.normal.dot(&skeleton_at(curve, total, s0).1)).max(0.1);
    let mut layers = Vec::new();
    let mut last_xy = [0.0f64, 0.0f64];
    let mut at_end_face = false;
    for index in first_index..first_index + 1_000_000 {
        // the plane at arc length s with the turn limited to dmax
        let plane_at = |s: f64, dmax: f64| {
            let (o, t) = skeleton_at(curve, total, s);
            SupportPlane {
                s,
                origin: o,
                normal: turn_toward(&prev.normal, &t, dmax),
            }
        };
        let centre = |pl: &SupportPlane| prev.thickness_below(&pl.origin, &pl.normal);
        let mut dmax = (0.5 * (band[1] - band[0]) * 0.9 / rho).atan();
        let mut chosen = None;
        for _attempt in 0..12 {
            // the top end face, with the turn allowed now
            let end = plane_at(total, dmax);
            let t_end = centre(&end);
            // within three layers of it, the layers left share the rest evenly, so the last
            // one is not a sliver the wedge would push out of the band
            let target = if prev.s < total && t_end > 0.0 && t_end < 3.0 * hs {
                let k = (t_end / hs).round().max(1.0);
                (k > 1.0).then(|| t_end / k)
            } else {
                Some(hs)
            };
            let cand = match target {
                None => end,
                Some(target) => {
                    let (mut lo, mut hi) = (prev.s, prev.s + hs);
                    let mut grow = 0;
                    while centre(&plane_at(hi, dmax)) < target && grow < 40 {
                        lo = hi;
                        hi = prev.s + (hi - prev.s) * 2.0;
                        grow += 1;
                    }
                    for _ in 0..50 {
                        let mid = 0.5 * (lo + hi);
                        if centre(&plane_at(mid, dmax)) < target {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    plane_at(0.5 * (lo + hi), dmax)
                }
            };
            let tc = centre(&cand);
            let (q, rings) = plane_rings(mesh, &cand.origin, &cand.normal, 0.5 * tc, reach, keep);
            let back = q.inverse();
            let thick = |p: &[f64; 2]| {
                let top = cand.origin + back * Vector3::new(p[0], p[1], 0.0);
                prev.thickness_below(&top, &cand.normal)
            };
            let (lo_t, hi_t) = rings
                .iter()
                .flatten()
                .map(thick)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
                    (a.min(t), b.max(t))
                });
            let in_band = rings.is_empty() || (lo_t >= band[0] - 1e-9 && hi_t <= band[1] + 1e-9);
            if in_band || dmax < 1e-7 {
                chosen = Some((cand, q, rings));
                break;
            }
            dmax *= 0.5;
        }
        let Some((plane, q, rings)) = chosen else {
            break;
        };
        if rings.is_empty() {
            break;
        }
        let t_here = skeleton_at(curve, total, plane.s.min(total)).1;
        let lag = plane.normal.angle(&t_here);
        if lag > overhang + 1e-9 {
            // the layers turn at most `step` per layer while the skeleton advances about one
            // layer height: they keep up with a curvature of step / hs, a bend radius of
            // hs / step
            let step = (0.5 * (band[1] - band[0]) * 0.9 / rho).atan();
            return Err(SlicingError::SupportTooTight {
                s_from_mm: layers
                    .first()
                    .and_then(|l: &SupportLayer| l.s)
                    .unwrap_or(plane.s),
                s_to_mm: plane.s,
                step_deg: step.to_degrees(),
                band_lo: SUPPORT_BAND[0],
                band_hi: SUPPORT_BAND[1],
                radius_mm: rho,
                lag_deg: lag.to_degrees(),
                overhang_deg: params.support_overhang_deg,
                needed_radius_mm: hs / step.max(1e-9),
            });
        }
        let back = q.inverse();
        let loops = fill(&rings);
        if loops.is_empty() {
            break;
        }
        let to3 = |p: &[f64; 2]| plane.origin + back * Vector3::new(p[0], p[1], 0.0);
        let ordered = order_loops(loops, &mut last_xy, to3);
        rho = rings
            .iter()
            .flatten()
            .map(|p| p[0].hypot(p[1]))
            .fold(0.0, f64::max)
            .max(1e-3);
        let normal = Unit::new_normalize(plane.normal);
        layers.push(SupportLayer {
            index,
            z: plane.origin.z,
            origin: plane.origin,
            normal,
            s: Some(plane.s),
            loops: ordered
                .into_iter()
                .map(|points| SupportLoop {
                    thickness: points
                        .iter()
                        .map(|p| prev.thickness_below(p, &plane.normal))
                        .collect(),
                    points,
                })
                .collect(),
        });
        let t_end = skeleton_at(curve, total, total).1;
        if (plane.s - total).abs() < 1e-9 && plane.normal.angle(&t_end) < 1e-9 {
            at_end_face = true;
            break;
        }
        prev = plane;
    }
    if !at_end_face {
        let s_last = layers.last().and_then(|l| l.s).unwrap_or(s0);
        warnings.push(format!(
            "the support tube's tilted layers end at {s_last:.2} mm along the skeleton, still \
             turning toward the top end face's normal: a sliver of support up to {:.2} mm thick \
             there is not printed",
            band[1]
        ));
    }
    Ok(layers)
}
