//! Slicing: equal arc-length tangent-plane slices along S(u) (eq. 2–3), equal arc-length paths
//! along each axial layer's contour (eq. 5–6), the tangent-plane points (eq. 7–14), and the
//! planar layers of the support tube.
//!
//! All output is in the *part frame* (bottom end face on z = 0, centred at the origin, pipe up +Z).
//!
//! **Section frame.** Eq. 14 places the bottom contour on slice i by RotY(θ_i)·RotZ(δ_i) (row
//! vectors; `Rz(δ)·Ry(θ)` in column form, [`paper_rotation`]). That rotation takes +Z onto the
//! tangent, but it twists the section about the tangent by an angle that depends on δ (at θ → 0 it
//! is a turn by δ), so it is only right for sections with the symmetry of the paper's examples or
//! bends in the XZ plane. We carry the bottom section along the skeleton by parallel transport
//! (the rotation-minimizing frame, double reflection method of Wang et al. 2008), which also takes
//! +Z onto the tangent, equals eq. 14 for XZ-plane bends, and is the frame in which a swept pipe's
//! surface normal lies in the section plane.

use crate::curve::{ClosedCurve, SkeletonCurve};
use crate::mesh::{plane_section, Mesh};
use nalgebra::{Point2, Point3, Rotation3, Unit, Vector3};
use thiserror::Error;

/// Overhang of the support tube's planar layers from vertical above which a warning is given,
/// degrees (unsupported FDM layers sag beyond about 45°).
pub const MAX_OVERHANG_DEG: f64 = 45.0;

/// A skeleton tangent this far past horizontal still counts as horizontal, degrees.
pub const TURN_SLACK_DEG: f64 = 1.0;

/// Most moves (axial path points plus support perimeter points) a toolpath may have: about
/// 300 MB of G-code, and the memory to plan it stays around a gigabyte.
pub const MAX_MOVES: usize = 8_000_000;

/// Why a pipe cannot be sliced.
#[derive(Debug, Error)]
pub enum SlicingError {
    /// The wall is too thin for the support plus one axial layer.
    #[error(
        "the pipe's wall is {wall_mm:.3} mm thick at its thinnest, but the support tube needs \
         {support_mm:.3} mm (process.support_wall) plus at least one axial layer of {layer_mm:.3} mm \
         (process.layer_height): lower support_wall or layer_height, or thicken the wall"
    )]
    WallTooThin {
        /// Thinnest wall, mm.
        wall_mm: f64,
        /// support_wall, mm.
        support_mm: f64,
        /// layer_height, mm.
        layer_mm: f64,
    },
    /// The skeleton curve is degenerate.
    #[error("the skeleton curve is only {length_mm:.3} mm long: the model is not a pipe")]
    TooShort {
        /// Length, mm.
        length_mm: f64,
    },
    /// The bore and the outer contour cross or the bore is outside.
    #[error("the bore contour is not inside the outer contour of the bottom face: the model is not a pipe of constant section")]
    BoreOutside,
    /// The model's cross-sections do not match the swept bottom section.
    #[error(
        "the section changes along the pipe: at {s_mm:.1} mm along the skeleton the model's outer \
         surface is {deviation_mm:.2} mm from the bottom section carried along the skeleton \
         (mean radius {radius_here_mm:.2} mm there, {radius_bottom_mm:.2} mm at the bottom); \
         pipeslice prints pipes of constant section only (no flanges, tapers or branches)"
    )]
    SectionChanges {
        /// Arc length of the offending slice, mm.
        s_mm: f64,
        /// Largest distance between the model and the swept section, mm.
        deviation_mm: f64,
        /// Mean radius of the model's section there, mm.
        radius_here_mm: f64,
        /// Mean radius of the bottom section, mm.
        radius_bottom_mm: f64,
    },
    /// The support tube would have to be printed with layers that turn back down (the skeleton's
    /// tangent more than 90° from +Z somewhere).
    #[error(
        "the skeleton turns downward ({angle_deg:.1}° from +Z at {s_mm:.1} mm along it): the support \
         tube cannot be printed in planar layers; {}",
        if *other_end_deg < 90.0 {
            format!(
                "with the other end as the base it turns at most {other_end_deg:.0}° from +Z: \
                 slice with --base other (or, if you did, without it)"
            )
        } else {
            format!(
                "from the other end it turns {other_end_deg:.0}° too: split the pipe into pieces \
                 that each keep rising from their base"
            )
        }
    )]
    TurnsDown {
        /// Angle of the tangent from +Z, degrees.
        angle_deg: f64,
        /// Where, mm along the skeleton.
        s_mm: f64,
        /// Largest angle of the tangent from the other end's +Z, degrees.
        other_end_deg: f64,
    },
    /// The toolpath would be too large to plan in memory.
    #[error(
        "the toolpath would have about {moves} moves ({axial} on {layers} axial layers of \
         {paths} paths × {stations} slices, {support} in the support), more than the {limit} \
         pipeslice plans at once: check the model's units (--scale), or raise \
         process.slice_spacing, process.path_width or process.layer_height"
    )]
    TooLarge {
        /// Estimated moves in all.
        moves: usize,
        /// Of which axial.
        axial: usize,
        /// Of which support.
        support: usize,
        /// Axial layers.
        layers: usize,
        /// Paths of the outermost layer.
        paths: usize,
        /// Slices.
        stations: usize,
        /// The limit.
        limit: usize,
    },
    /// Polygon offsetting of the support failed.
    #[error("the support layer at z = {z_mm:.3} mm has no printable perimeter: {reason}")]
    Support {
        /// Height of the layer, mm.
        z_mm: f64,
        /// Why.
        reason: String,
    },
}

/// Slicing parameters (from the profile's `[process]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceParams {
    /// Radial thickness of an axial layer, mm.
    pub layer_height: f64,
    /// Path spacing L_m and bead width, mm.
    pub path_width: f64,
    /// Minimum support wall, mm.
    pub support_wall: f64,
    /// Slice spacing S_m, mm.
    pub slice_spacing: f64,
    /// Planar layer height of the support, mm.
    pub support_layer_height: f64,
    /// Support tube between the table (z = −standoff) and the base face (z = 0), mm.
    pub standoff: f64,
    /// Worker threads for the support fill (0: one per core). The output does not depend on it.
    pub threads: usize,
}

impl SliceParams {
    /// From a profile.
    pub fn from_profile(p: &crate::profile::Profile) -> SliceParams {
        SliceParams {
            layer_height: p.process.layer_height,
            path_width: p.process.path_width,
            support_wall: p.process.support_wall,
            slice_spacing: p.process.slice_spacing,
            support_layer_height: p.process.support_layer_height,
            standoff: p.process.standoff,
            threads: 0,
        }
    }
}

/// The fitted geometry of a pipe of constant section: S(u), and the bottom section's outer
/// contour L(t) and bore (part frame, z = 0).
#[derive(Debug, Clone)]
pub struct PipeModel {
    /// The skeleton curve S(u), S(0) = origin, S′(0) ∥ +Z.
    pub skeleton: SkeletonCurve,
    /// Outer contour of the bottom section, L(t).
    pub outer: ClosedCurve,
    /// Bore contour of the bottom section, if hollow.
    pub bore: Option<ClosedCurve>,
}

/// One tangent-plane slice (eq. 3, 10–13).
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    /// Index i.
    pub index: usize,
    /// Curve parameter u_i.
    pub u: f64,
    /// Arc length i·S_m, mm.
    pub s: f64,
    /// Section point P(u_i).
    pub point: Point3<f64>,
    /// Unit tangent τ_i / |τ_i| (eq. 10–11).
    pub tangent: Unit<Vector3<f64>>,
    /// θ_i = arccos(z′/|P′|) (eq. 12).
    pub theta_rad: f64,
    /// δ_i = atan2(y′, x′) (eq. 13, with the quadrant kept).
    pub delta_rad: f64,
    /// Section frame: columns local x, local y, tangent (rotation-minimizing).
    pub frame: Rotation3<f64>,
}

/// A point of an axial path: the nozzle tip and the outward surface normal there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Nozzle tip, part frame.
    pub tip: Point3<f64>,
    /// Outward unit normal of the layer's surface.
    pub normal: Unit<Vector3<f64>>,
}

/// One axial path: from the bottom end face to the top end face at one contour parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct AxialPath {
    /// Index j around the layer.
    pub j: usize,
    /// Contour parameter t_j (polar angle of the bottom contour, radians).
    pub t_rad: f64,
    /// One point per station, bottom to top.
    pub points: Vec<PathPoint>,
}

/// One axial layer.
#[derive(Debug, Clone, PartialEq)]
pub struct AxialLayer {
    /// k, counted from the outside (0 = outermost).
    pub k: usize,
    /// Depth of the nozzle tip below the outer surface, k·layer_height, mm.
    pub depth: f64,
    /// Perimeter of the layer's contour, mm (eq. 5 on the offset contour).
    pub perimeter: f64,
    /// Path spacing L_m = perimeter / PathNums, mm.
    pub spacing: f64,
    /// Paths in order of j.
    pub paths: Vec<AxialPath>,
}

/// One closed perimeter of the support.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportLoop {
    /// Points (first not repeated), part frame, all at the layer's tip height.
    pub points: Vec<Point3<f64>>,
}

/// One planar layer of the support tube.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportLayer {
    /// Index from the table.
    pub index: usize,
    /// Height of the nozzle tip (top of the layer), mm.
    pub z: f64,
    /// Perimeters, in print order.
    pub loops: Vec<SupportLoop>,
}

/// Everything to print, part frame.
#[derive(Debug, Clone)]
pub struct Toolpath {
    /// The slices.
    pub stations: Vec<Station>,
    /// Adjusted slice spacing S_m = S / (LayerNums − 1), mm.
    pub slice_spacing: f64,
    /// Skeleton length S, mm.
    pub skeleton_length: f64,
    /// Thinnest wall of the bottom section, mm.
    pub wall: f64,
    /// Depth below the outer surface of the support's outer boundary, K·layer_height, mm.
    pub support_depth: f64,
    /// Axial layers in print order (inside-out: k = K−1 first).
    pub axial: Vec<AxialLayer>,
    /// Support layers, bottom up; the first lies on the table at z = −standoff.
    pub support: Vec<SupportLayer>,
    /// Support tube below the base face, mm: the table surface is at z = −standoff.
    pub standoff: f64,
    /// Bead width of the support perimeters, mm.
    pub support_bead_width: f64,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// The paper's tangent-plane rotation RotY(θ)·RotZ(δ) of eq. 7, 8 and 14 (row vectors), as a
/// column-vector rotation `Rz(δ)·Ry(θ)`: it takes +Z onto (sinθ cosδ, sinθ sinδ, cosθ).
pub fn paper_rotation(theta_rad: f64, delta_rad: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), delta_rad)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), theta_rad)
}

/// θ and δ of a tangent vector (eq. 11–13; δ by atan2 so the quadrant is kept).
pub fn theta_delta(d: &Vector3<f64>) -> (f64, f64) {
    let n = d.norm();
    if n == 0.0 {
        return (0.0, 0.0);
    }
    let theta = (d.z / n).clamp(-1.0, 1.0).acos();
    let delta = if d.x == 0.0 && d.y == 0.0 {
        0.0
    } else {
        d.y.atan2(d.x)
    };
    (theta, delta)
}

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

/// Plans the whole print in the part frame.
pub fn plan(model: &PipeModel, params: &SliceParams) -> Result<Toolpath, SlicingError> {
    let (stations, sm) = stations(&model.skeleton, params.slice_spacing)?;
    let total = model.skeleton.length();
    if let Some(b) = &model.bore {
        // the bore must lie inside the outer contour
        for i in 0..360 {
            let t = i as f64 * std::f64::consts::TAU / 360.0;
            if b.point(t).coords.norm() >= model.outer.point(t).coords.norm() {
                return Err(SlicingError::BoreOutside);
            }
        }
    }
    let wall = thinnest_wall(&model.outer, model.bore.as_ref());
    let h = params.layer_height;
    // a slack of 1e-3 layers absorbs the rounding of fitted contours (a 2.000 mm wall is 2.000)
    let k_layers = ((wall - params.support_wall) / h + 1e-3).floor();
    if k_layers.is_nan() || k_layers < 1.0 {
        return Err(SlicingError::WallTooThin {
            wall_mm: wall,
            support_mm: params.support_wall,
            layer_mm: h,
        });
    }
    let k_layers = k_layers as usize;
    // bound the memory before allocating: every layer has about perimeter / path_width paths of
    // one point per station; the support about (standoff + height) / layer height layers of
    // perimeters with points at least 0.5 mm apart
    {
        let perim = model.outer.length();
        let paths = ((perim / params.path_width).round() as usize).max(3);
        let axial = k_layers
            .saturating_mul(paths)
            .saturating_mul(stations.len());
        let zmax = stations.iter().map(|st| st.point.z).fold(0.0, f64::max);
        let support_layers = (params.standoff + zmax) / params.support_layer_height;
        let support_loops = ((wall - h * k_layers as f64) / params.path_width).max(1.0);
        let support = support_layers * support_loops * (perim / 0.5 + 4.0);
        let support = if support.is_finite() && support < usize::MAX as f64 {
            support as usize
        } else {
            usize::MAX
        };
        let moves = axial.saturating_add(support);
        if moves > MAX_MOVES {
            return Err(SlicingError::TooLarge {
                moves,
                axial,
                support,
                layers: k_layers,
                paths,
                stations: stations.len(),
                limit: MAX_MOVES,
            });
        }
    }
    // the support tube is printed in planar layers: the skeleton must keep rising from the base.
    // With the other end as base, "up" is minus the tangent at the top and the curve runs
    // backwards, so the angles there are those between each tangent and the top's tangent.
    let (worst, worst_s) = stations
        .iter()
        .map(|st| (st.theta_rad.to_degrees(), st.s))
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    // a tangent within TURN_SLACK_DEG of horizontal is a horizontal end (an elbow's), not one
    // that turns down: the fitted curve's tangent wobbles by that much about the true one
    if worst > 90.0 + TURN_SLACK_DEG {
        let t_top = stations
            .last()
            .map_or(Vector3::z(), |st| st.tangent.into_inner());
        let other_end_deg = stations
            .iter()
            .map(|st| st.tangent.dot(&t_top).clamp(-1.0, 1.0).acos().to_degrees())
            .fold(0.0, f64::max);
        return Err(SlicingError::TurnsDown {
            angle_deg: worst,
            s_mm: worst_s,
            other_end_deg,
        });
    }
    let mut axial = Vec::with_capacity(k_layers);
    for k in (0..k_layers).rev() {
        axial.push(axial_layer(
            model,
            &stations,
            k,
            h * k as f64,
            params.path_width,
        ));
    }
    let support_depth = h * k_layers as f64;
    let mut warnings = Vec::new();
    if worst > MAX_OVERHANG_DEG {
        warnings.push(format!(
            "the support tube's planar layers overhang up to {worst:.0}° from vertical (at \
             {worst_s:.1} mm along the skeleton); beyond about {MAX_OVERHANG_DEG:.0}° unsupported \
             FDM layers sag: check the support in the preview"
        ));
    }
    let (support, support_bead_width) = support_layers(
        model,
        &stations,
        support_depth,
        wall - support_depth,
        params,
        &mut warnings,
    )?;
    Ok(Toolpath {
        stations,
        slice_spacing: sm,
        skeleton_length: total,
        wall,
        support_depth,
        axial,
        support,
        standoff: params.standoff,
        support_bead_width,
        warnings,
    })
}

/// One axial layer at `depth` below the outer surface (eq. 5–6 on the offset contour, eq. 14).
fn axial_layer(
    model: &PipeModel,
    stations: &[Station],
    k: usize,
    depth: f64,
    width: f64,
) -> AxialLayer {
    let perimeter = model.outer.offset_length(depth);
    let path_nums = ((perimeter / width).round() as usize).max(3);
    let spacing = perimeter / path_nums as f64;
    let lengths: Vec<f64> = (0..path_nums).map(|j| j as f64 * spacing).collect();
    let ts = model.outer.offset_t_at_lengths(&lengths, depth);
    let paths = (0..path_nums)
        .map(|j| {
            let t = if j == 0 { 0.0 } else { ts[j] };
            let q = model.outer.offset_point(t, depth);
            let n2 = model.outer.outward_normal(t);
            let local = Vector3::new(q.x, q.y, 0.0);
            let nl = Vector3::new(n2.x, n2.y, 0.0);
            let points = stations
                .iter()
                .map(|st| PathPoint {
                    tip: st.point + st.frame * local,
                    normal: Unit::new_normalize(st.frame * nl),
                })
                .collect();
            AxialPath {
                j,
                t_rad: t,
                points,
            }
        })
        .collect();
    AxialLayer {
        k,
        depth,
        perimeter,
        spacing,
        paths,
    }
}

/// Builds the closed support-tube mesh: the outer contour offset inward by `depth`, the bore
/// (or nothing for a solid section), swept through the stations and extended straight down by
/// `standoff` to the table, capped at both ends.
pub fn support_mesh(model: &PipeModel, stations: &[Station], depth: f64, standoff: f64) -> Mesh {
    let mut rings: Vec<Station> = Vec::with_capacity(stations.len() + 1);
    if standoff > 0.0 {
        if let Some(first) = stations.first() {
            let mut foot = first.clone();
            foot.point = first.point - Vector3::z() * standoff;
            rings.push(foot);
        }
    }
    rings.extend(stations.iter().cloned());
    let stations = &rings[..];
    let perim = model.outer.length();
    let n = ((perim / 0.5).ceil() as usize).clamp(64, 2048);
    let ts: Vec<f64> = (0..n)
        .map(|i| i as f64 * std::f64::consts::TAU / n as f64)
        .collect();
    let outer2: Vec<Point2<f64>> = ts
        .iter()
        .map(|&t| model.outer.offset_point(t, depth))
        .collect();
    let bore2: Option<Vec<Point2<f64>>> = model
        .bore
        .as_ref()
        .map(|b| ts.iter().map(|&t| b.point(t)).collect());
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    let m = stations.len();
    let lift = |st: &Station, p: &Point2<f64>| st.point + st.frame * Vector3::new(p.x, p.y, 0.0);
    // outer rings: index o(i, j) = i*n + j
    for st in stations {
        for p in &outer2 {
            vertices.push(lift(st, p));
        }
    }
    let o = |i: usize, j: usize| i * n + (j % n);
    for i in 0..m - 1 {
        for j in 0..n {
            // outward: counter-clockwise seen from outside
            faces.push([o(i, j), o(i, j + 1), o(i + 1, j + 1)]);
            faces.push([o(i, j), o(i + 1, j + 1), o(i + 1, j)]);
        }
    }
    match &bore2 {
        Some(bore2) => {
            let base = vertices.len();
            for st in stations {
                for p in bore2 {
                    vertices.push(lift(st, p));
                }
            }
            let b = |i: usize, j: usize| base + i * n + (j % n);
            for i in 0..m - 1 {
                for j in 0..n {
                    faces.push([b(i, j), b(i + 1, j + 1), b(i, j + 1)]);
                    faces.push([b(i, j), b(i + 1, j), b(i + 1, j + 1)]);
                }
            }
            for j in 0..n {
                // bottom annulus (normal −tangent), top annulus (normal +tangent)
                faces.push([o(0, j), b(0, j), b(0, j + 1)]);
                faces.push([o(0, j), b(0, j + 1), o(0, j + 1)]);
                faces.push([o(m - 1, j), o(m - 1, j + 1), b(m - 1, j + 1)]);
                faces.push([o(m - 1, j), b(m - 1, j + 1), b(m - 1, j)]);
            }
        }
        None => {
            let c0 = vertices.len();
            vertices.push(stations[0].point);
            let c1 = vertices.len();
            vertices.push(stations[m - 1].point);
            for j in 0..n {
                faces.push([c0, o(0, j + 1), o(0, j)]);
                faces.push([c1, o(m - 1, j), o(m - 1, j + 1)]);
            }
        }
    }
    Mesh { vertices, faces }
}

type Ring = Vec<[f64; 2]>;

fn loops_2d(mesh: &Mesh, z: f64) -> Vec<Ring> {
    let n = Unit::new_unchecked(Vector3::z());
    plane_section(mesh, &Point3::new(0.0, 0.0, z), &n)
        .into_iter()
        .filter(|l| l.closed && l.points.len() >= 3)
        .map(|l| l.points.iter().map(|p| [p.x, p.y]).collect())
        .collect()
}

fn ring_area(r: &Ring) -> f64 {
    let n = r.len();
    let mut a = 0.0;
    for i in 0..n {
        let p = r[i];
        let q = r[(i + 1) % n];
        a += p[0] * q[1] - q[0] * p[1];
    }
    0.5 * a
}

/// Erodes the region bounded by `rings` (outer CCW, holes CW) by `d`.
fn erode(rings: &[Ring], d: f64) -> Vec<Ring> {
    use i_overlay::mesh::float::outline::offset::OutlineOffset;
    use i_overlay::mesh::float::style::{LineJoin, OutlineStyle};
    let style = OutlineStyle::new(-d).line_join(LineJoin::Bevel);
    let shapes = rings.to_vec().outline(&style);
    shapes
        .into_iter()
        .flatten()
        .filter(|r| r.len() >= 3)
        .collect()
}

/// Douglas–Peucker on a closed ring, then drops vertices that make segments shorter than
/// `min_seg` while the deviation stays under `tol`.
fn simplify_ring(r: &Ring, tol: f64, min_seg: f64) -> Ring {
    let n = r.len();
    if n < 8 {
        return r.clone();
    }
    // split at the farthest pair: vertex 0 and the vertex farthest from it
    let far = (1..n)
        .max_by(|&a, &b| {
            let da = (r[a][0] - r[0][0]).hypot(r[a][1] - r[0][1]);
            let db = (r[b][0] - r[0][0]).hypot(r[b][1] - r[0][1]);
            da.total_cmp(&db)
        })
        .unwrap_or(n / 2);
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[far] = true;
    fn dp(r: &Ring, idx: &[usize], tol: f64, keep: &mut [bool]) {
        if idx.len() < 3 {
            return;
        }
        let a = r[idx[0]];
        let b = r[idx[idx.len() - 1]];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy);
        let mut best = (0.0, 0);
        for (k, &i) in idx.iter().enumerate().take(idx.len() - 1).skip(1) {
            let p = r[i];
            let d = if l > 0.0 {
                ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx).abs() / l
            } else {
                (p[0] - a[0]).hypot(p[1] - a[1])
            };
            if d > best.0 {
                best = (d, k);
            }
        }
        if best.0 > tol {
            keep[idx[best.1]] = true;
            dp(r, &idx[..=best.1], tol, keep);
            dp(r, &idx[best.1..], tol, keep);
        }
    }
    let first: Vec<usize> = (0..=far).collect();
    let second: Vec<usize> = (far..n).chain(std::iter::once(0)).collect();
    dp(r, &first, tol, &mut keep);
    let mut keep2 = keep.clone();
    {
        // indices of `second` wrap: 0 appears at the end
        dp(r, &second, tol, &mut keep2);
    }
    let kept: Ring = (0..n)
        .filter(|&i| keep[i] || keep2[i])
        .map(|i| r[i])
        .collect();
    // merge very short segments when the geometry allows
    let mut out: Ring = Vec::with_capacity(kept.len());
    for p in kept {
        if let Some(last) = out.last() {
            if (p[0] - last[0]).hypot(p[1] - last[1]) < min_seg * 0.2 {
                continue;
            }
        }
        out.push(p);
    }
    let _ = min_seg;
    if out.len() >= 3 {
        out
    } else {
        r.clone()
    }
}

/// An upper bound on the radius of any disk inside the region bounded by `rings`: the disk lies
/// inside one ring, so its area is at most that ring's and its width in every direction at most
/// the ring's width (checked in 90 directions).
fn inradius_bound(rings: &[Ring]) -> f64 {
    rings
        .iter()
        .map(|r| {
            let by_area = (ring_area(r).abs() / std::f64::consts::PI).sqrt();
            let by_width = (0..90)
                .map(|k| {
                    let (sn, cs) = (k as f64 * std::f64::consts::PI / 90.0).sin_cos();
                    let (lo, hi) =
                        r.iter()
                            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                                let x = p[0] * cs + p[1] * sn;
                                (lo.min(x), hi.max(x))
                            });
                    0.5 * (hi - lo)
                })
                .fold(f64::INFINITY, f64::min);
            by_area.min(by_width)
        })
        .fold(0.0, f64::max)
}

/// The closed perimeters filling one support section bounded by `rings`: successive inward
/// erosions by (r + ½)·`bead`, `rounds` of them at most (until nothing is left for a solid
/// section), the odd middle perimeter of a hollow one kept only where it is an outer loop;
/// outermost erosion first.
fn fill_section(
    rings: &[Ring],
    solid: bool,
    p_count: usize,
    rounds: usize,
    support_thickness: f64,
    bead: f64,
) -> Vec<Ring> {
    // An erosion deeper than the largest inscribed disk's radius leaves nothing; skipping it
    // saves most of a solid rod's slicing time (that last, empty erosion costs ten times the
    // others: all the offset edges cross one another).
    let deepest = inradius_bound(rings) * (1.0 + 1e-6) + 1e-6;
    let mut loops = Vec::new();
    let mut r = 0usize;
    while r < rounds {
        let odd_middle = !solid && p_count % 2 == 1 && r == p_count / 2;
        let d = if odd_middle {
            0.5 * support_thickness - 0.05 * bead
        } else {
            (r as f64 + 0.5) * bead
        };
        if d > deepest {
            break; // what `erode` would find, at a fraction of the cost
        }
        let eroded = erode(rings, d);
        if eroded.is_empty() {
            break;
        }
        for ring in eroded {
            if odd_middle && ring_area(&ring) < 0.0 {
                continue;
            }
            let ring = simplify_ring(&ring, 0.005, 0.5);
            loops.push(ring);
        }
        r += 1;
        if r > 10_000 {
            break;
        }
    }
    loops
}

/// The planar support layers: slices of the support tube at the middle of each layer, filled
/// with closed perimeters offset inward from the support's boundary.
fn support_layers(
    model: &PipeModel,
    stations: &[Station],
    depth: f64,
    support_thickness: f64,
    params: &SliceParams,
    warnings: &mut Vec<String>,
) -> Result<(Vec<SupportLayer>, f64), SlicingError> {
    let mesh = support_mesh(model, stations, depth, params.standoff);

    let zmax = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let hs = params.support_layer_height;
    let solid = model.bore.is_none();
    // perimeter count and bead width that fill the support wall exactly
    let p_count = ((support_thickness / params.path_width).round() as usize).max(1);
    let bead = support_thickness / p_count as f64;
    let rounds = if solid {
        usize::MAX
    } else {
        p_count.div_ceil(2)
    };
    // The sections of every layer (cheap), then their fills (the erosions: most of a solid
    // rod's slicing time) on worker threads, then the layers in order. Each fill is a pure
    // function of its section, so the output is the same whatever the thread count.
    let mut sections: Vec<Vec<Ring>> = Vec::new();
    loop {
        let z_top = hs * (sections.len() + 1) as f64 - params.standoff;
        let z_mid = z_top - 0.5 * hs;
        if z_mid >= zmax {
            break;
        }
        let rings: Vec<Ring> = loops_2d(&mesh, z_mid)
            .iter()
            .map(|r| simplify_ring(r, 0.002, 0.0))
            .collect();
        if rings.is_empty() {
            break;
        }
        sections.push(rings);
    }
    let fill =
        |rings: &Vec<Ring>| fill_section(rings, solid, p_count, rounds, support_thickness, bead);
    let fills = crate::par::map_ordered(&sections, params.threads, fill);
    let mut layers = Vec::new();
    let mut last_xy = [0.0f64, 0.0f64];
    for (index, loops) in fills.into_iter().enumerate() {
        let z_top = hs * (index + 1) as f64 - params.standoff;
        if loops.is_empty() {
            // The slice is thinner than a bead: only at an oblique end face, where the support's
            // section shrinks as z rises, so nothing above is printable either.
            if index == 0 {
                return Err(SlicingError::Support {
                    z_mm: z_top,
                    reason: format!(
                        "the support wall ({support_thickness:.3} mm) is too thin for a bead of {bead:.3} mm"
                    ),
                });
            }
            warnings.push(format!(
                "the support tube's top {:.2} mm (above z = {:.2} mm, at an oblique end face) is thinner than a bead and is not printed",
                zmax - (z_top - hs),
                z_top - hs
            ));
            break;
        }
        // print order: as produced (outermost erosion first); start each loop near the nozzle
        let mut ordered = Vec::with_capacity(loops.len());
        for ring in loops {
            let start = (0..ring.len())
                .min_by(|&a, &b| {
                    let da = (ring[a][0] - last_xy[0]).hypot(ring[a][1] - last_xy[1]);
                    let db = (ring[b][0] - last_xy[0]).hypot(ring[b][1] - last_xy[1]);
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(0);
            let pts: Vec<Point3<f64>> = (0..ring.len())
                .map(|i| {
                    let p = ring[(start + i) % ring.len()];
                    Point3::new(p[0], p[1], z_top)
                })
                .collect();
            last_xy = [pts[0].x, pts[0].y];
            ordered.push(SupportLoop { points: pts });
        }
        layers.push(SupportLayer {
            index,
            z: z_top,
            loops: ordered,
        });
    }
    if layers.is_empty() {
        warnings.push("the support tube has no layer".to_string());
    }
    Ok((layers, bead))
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
    let bottom_r = mean_radius(&model.outer);
    let m = stations.len();
    if m < 3 {
        return Ok(0.0);
    }
    // skip the stations right at the end faces (the cut there runs through the caps); the
    // stations are cut on one thread per core, then judged in order (the first one off is the
    // error, whatever the thread count)
    let inner = &stations[1..m - 1];
    let measured = crate::par::map_ordered(inner, 0, |st| {
        let loops = plane_section(mesh, &st.point, &st.tangent);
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
            let area = polygon_area(&pts);
            if area <= 0.0 || !contains(&pts, &Point2::origin()) {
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

fn mean_radius(c: &ClosedCurve) -> f64 {
    (0..360)
        .map(|i| {
            c.point(i as f64 * std::f64::consts::TAU / 360.0)
                .coords
                .norm()
        })
        .sum::<f64>()
        / 360.0
}

fn polygon_area(p: &[Point2<f64>]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let a = p[i];
            let b = p[(i + 1) % n];
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        * 0.5
}

fn contains(poly: &[Point2<f64>], q: &Point2<f64>) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > q.y) != (b.y > q.y) && q.x < (b.x - a.x) * (q.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn paper_rotation_takes_z_onto_the_tangent(x in -1.0..1.0f64, y in -1.0..1.0f64, z in 0.05..1.0f64) {
            let d = Vector3::new(x, y, z);
            let (th, de) = theta_delta(&d);
            let r = paper_rotation(th, de);
            prop_assert!((r * Vector3::z() - d.normalize()).norm() < 1e-12);
            let m = r.matrix();
            prop_assert!((m * m.transpose() - nalgebra::Matrix3::identity()).norm() < 1e-12);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn delta_keeps_the_quadrant() {
        let (_, d) = theta_delta(&Vector3::new(-1.0, -1.0, 1.0));
        assert_relative_eq!(d, -0.75 * std::f64::consts::PI, epsilon = 1e-12);
        // eq. 13's arctan would give +45°, the opposite direction
    }

    #[test]
    fn ring_simplification_keeps_shape() {
        let ring: Ring = (0..400)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 400.0;
                [7.0 * a.cos(), 7.0 * a.sin()]
            })
            .collect();
        let s = simplify_ring(&ring, 0.005, 0.5);
        assert!(s.len() < 200 && s.len() > 20, "{}", s.len());
        for p in &s {
            assert_relative_eq!(p[0].hypot(p[1]), 7.0, epsilon = 1e-9);
        }
        // every chord within tolerance of the circle
        for i in 0..s.len() {
            let a = s[i];
            let b = s[(i + 1) % s.len()];
            let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
            assert!(7.0 - mid[0].hypot(mid[1]) < 0.0051);
        }
    }

    #[test]
    fn erosion_of_an_annulus_gives_two_rings() {
        let n = 256;
        let outer: Ring = (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                [7.0 * a.cos(), 7.0 * a.sin()]
            })
            .collect();
        let hole: Ring = outer
            .iter()
            .rev()
            .map(|p| [p[0] * 6.0 / 7.0, p[1] * 6.0 / 7.0])
            .collect();
        let e = erode(&[outer, hole], 0.25);
        assert_eq!(e.len(), 2);
        let mut radii: Vec<f64> = e
            .iter()
            .map(|r| r.iter().map(|p| p[0].hypot(p[1])).sum::<f64>() / r.len() as f64)
            .collect();
        radii.sort_by(f64::total_cmp);
        assert!((radii[0] - 6.25).abs() < 0.01, "{radii:?}");
        assert!((radii[1] - 6.75).abs() < 0.01, "{radii:?}");
    }
}
