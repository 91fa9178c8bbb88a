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
use crate::mesh::{plane_section, Mesh, SectionIndex};
use nalgebra::{Point2, Point3, Rotation3, Unit, Vector3};
use thiserror::Error;

/// The tilted support layers start where the skeleton's tangent first comes within this much of
/// `process.support_overhang` from +Z, degrees: the wedge between the last planar layer and the
/// first tilted one is then small, and the layers have turned toward the tangent before the wall
/// overhangs them by the limit.
pub const SUPPORT_RAMP_MARGIN_DEG: f64 = 2.0;

/// The band of local support layer thickness, in `process.support_layer_height`: a tilted
/// layer's thickness at every point (the distance along its normal down to the layer below) lies
/// within it.
pub const SUPPORT_BAND: [f64; 2] = [0.5, 1.5];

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
    /// The support's tilted layers cannot turn toward the skeleton's tangent fast enough: the
    /// bend is too tight for the thickness band.
    #[error(
        "the support tube cannot follow the bend from {s_from_mm:.1} to {s_to_mm:.1} mm along the \
         skeleton: its tilted layers turn at most {step_deg:.2}° per layer (so that their \
         thickness stays within {band_lo}–{band_hi} × process.support_layer_height across the \
         {radius_mm:.1} mm wide tube), the tangent turns faster, and the wall would overhang the \
         layers by {lag_deg:.1}°, beyond process.support_overhang = {overhang_deg:.1}°; a gentler \
         bend (a bend radius of at least about {needed_radius_mm:.0} mm), a larger \
         support_overhang, or splitting the pipe at the bend would print it"
    )]
    SupportTooTight {
        /// Where the tilted layers start, mm along the skeleton.
        s_from_mm: f64,
        /// Where the overhang exceeds the limit, mm along the skeleton.
        s_to_mm: f64,
        /// The turn per layer the band allows there, degrees.
        step_deg: f64,
        /// Band, lower factor.
        band_lo: f64,
        /// Band, upper factor.
        band_hi: f64,
        /// Largest distance of the layer's section from the skeleton, mm.
        radius_mm: f64,
        /// The overhang the layer would have, degrees.
        lag_deg: f64,
        /// process.support_overhang, degrees.
        overhang_deg: f64,
        /// A bend radius the layers could follow, mm.
        needed_radius_mm: f64,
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
    /// Largest overhang of the support's wall from its layers' build direction, degrees
    /// (`process.support_overhang`).
    pub support_overhang_deg: f64,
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
            support_overhang_deg: p.process.support_overhang,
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
    /// Points (first not repeated), part frame, all in the layer's plane (the nozzle tip, the
    /// top of the layer).
    pub points: Vec<Point3<f64>>,
    /// The local layer thickness at each point: its distance along the layer's normal down to
    /// the plane of the layer below (the table for the first), mm. `support_layer_height` on
    /// planar layers.
    pub thickness: Vec<f64>,
}

/// One layer of the support tube: planar (normal +Z, printed at A = C = 0) or tilted (its plane
/// across the skeleton, printed with A and C bringing its normal onto the nozzle axis).
#[derive(Debug, Clone, PartialEq)]
pub struct SupportLayer {
    /// Index from the table.
    pub index: usize,
    /// Height of the nozzle tip (top of the layer) on a planar layer; on a tilted one the
    /// height of its plane's point on the skeleton, mm.
    pub z: f64,
    /// A point of the layer's plane (its skeleton point on a tilted layer), part frame.
    pub origin: Point3<f64>,
    /// Unit normal of the layer's plane: the build direction (+Z on planar layers).
    pub normal: Unit<Vector3<f64>>,
    /// On a tilted layer, the arc length along the skeleton of its plane's skeleton point (the
    /// skeleton extended straight past its top end), mm; `None` on a planar layer.
    pub s: Option<f64>,
    /// Perimeters, in print order.
    pub loops: Vec<SupportLoop>,
}

impl SupportLayer {
    /// Whether the layer is tilted (printed with A/C off zero).
    pub fn is_tilted(&self) -> bool {
        self.s.is_some()
    }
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

/// A closed polygon, `[x, y]` points (outer CCW, holes CW).
pub(crate) type Ring = Vec<[f64; 2]>;

fn loops_2d(mesh: &Mesh, z: f64) -> Vec<Ring> {
    let n = Unit::new_unchecked(Vector3::z());
    rings_of(plane_section(mesh, &Point3::new(0.0, 0.0, z), &n))
}

/// [`loops_2d`] through a [`SectionIndex`] of `mesh` (many layers of one mesh).
fn loops_2d_indexed(mesh: &Mesh, index: &SectionIndex, z: f64) -> Vec<Ring> {
    let n = Unit::new_unchecked(Vector3::z());
    rings_of(index.section(mesh, &Point3::new(0.0, 0.0, z), &n))
}

fn rings_of(loops: Vec<crate::mesh::SectionLoop>) -> Vec<Ring> {
    loops
        .into_iter()
        .filter(|l| l.closed && l.points.len() >= 3)
        .map(|l| l.points.iter().map(|p| [p.x, p.y]).collect())
        .collect()
}

/// Signed area (positive CCW).
pub(crate) fn ring_area(r: &Ring) -> f64 {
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
pub(crate) fn erode(rings: &[Ring], d: f64) -> Vec<Ring> {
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

/// Drops the vertices where a ring (material on its left: outer CCW, holes CW) turns left,
/// round a convex corner of the material, by more than 120°: the slivers the polygon offsetting
/// (i_overlay's outline) now and then leaves at a join of an erosion, a spike out to the
/// original boundary's vertex and back (the offset distance long each way, the vertex on the
/// boundary: a support tip on the support's surface instead of half a bead inside it). A
/// dropped convex vertex is replaced by the chord between its neighbours, which lies inside
/// the region, so no point of the ring comes nearer the boundary; a true corner that sharp
/// loses only its tip. Rings of fewer than 4 points are kept as they are.
pub(crate) fn drop_spikes(ring: &Ring) -> Ring {
    let mut r = ring.clone();
    let spike = |r: &Ring, i: usize| {
        let n = r.len();
        let (a, v, b) = (r[(i + n - 1) % n], r[i], r[(i + 1) % n]);
        let (u, w) = ([v[0] - a[0], v[1] - a[1]], [b[0] - v[0], b[1] - v[1]]);
        let (lu, lw) = (u[0].hypot(u[1]), w[0].hypot(w[1]));
        if lu <= 0.0 || lw <= 0.0 {
            return false;
        }
        let cross = u[0] * w[1] - u[1] * w[0];
        let dot = u[0] * w[0] + u[1] * w[1];
        cross > 0.0 && dot < -0.5 * lu * lw
    };
    let mut i = 0;
    let mut steps = 0;
    while r.len() >= 4 && steps < 4 * ring.len() + 8 {
        steps += 1;
        if i >= r.len() {
            // one more pass: a removal near the end may have made the start a spike
            if (0..r.len()).all(|k| !spike(&r, k)) {
                break;
            }
            i = 0;
        }
        if spike(&r, i) {
            r.remove(i);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    r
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
            let ring = simplify_ring(&drop_spikes(&ring), 0.005, 0.5);
            loops.push(ring);
        }
        r += 1;
        if r > 10_000 {
            break;
        }
    }
    loops
}

/// The support layers: planar slices of the support tube at the middle of each layer, filled
/// with closed perimeters offset inward from the support's boundary, up to where the skeleton's
/// tangent comes within [`SUPPORT_RAMP_MARGIN_DEG`] of `support_overhang` from +Z; above, tilted
/// layers ([`tilted_layers`]).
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
    // Where the planar layers stop: below every point of the support's wall at a station whose
    // tangent is steeper than the ramp's start (a planar layer there would overhang the wall by
    // nearly support_overhang).
    let ramp_deg = params.support_overhang_deg - SUPPORT_RAMP_MARGIN_DEG;
    let s_ramp = ramp_start(model, stations, params);
    let z_limit = stations
        .iter()
        .filter(|st| st.theta_rad.to_degrees() > ramp_deg || st.s >= s_ramp)
        .map(|st| {
            (0..64)
                .map(|k| {
                    let q = model
                        .outer
                        .offset_point(k as f64 * std::f64::consts::TAU / 64.0, depth);
                    (st.point + st.frame * Vector3::new(q.x, q.y, 0.0)).z
                })
                .fold(f64::INFINITY, f64::min)
        })
        .fold(f64::INFINITY, f64::min);
    let tilted = z_limit.is_finite();
    // The sections of every layer (cheap), then their fills (the erosions: most of a solid
    // rod's slicing time) on worker threads, then the layers in order. Each fill is a pure
    // function of its section, so the output is the same whatever the thread count.
    let mut sections: Vec<Vec<Ring>> = Vec::new();
    let index = SectionIndex::new(&mesh);
    loop {
        let z_top = hs * (sections.len() + 1) as f64 - params.standoff;
        let z_mid = z_top - 0.5 * hs;
        if z_mid >= zmax || (tilted && z_top > z_limit) {
            break;
        }
        let rings: Vec<Ring> = loops_2d_indexed(&mesh, &index, z_mid)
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
        let origin = Point3::new(0.0, 0.0, z_top);
        let ordered = order_loops(loops, &mut last_xy, |p| Point3::new(p[0], p[1], z_top));
        layers.push(SupportLayer {
            index,
            z: z_top,
            origin,
            normal: Vector3::z_axis(),
            s: None,
            loops: ordered
                .into_iter()
                .map(|points| SupportLoop {
                    thickness: vec![hs; points.len()],
                    points,
                })
                .collect(),
        });
    }
    if layers.is_empty() {
        warnings.push("the support tube has no layer".to_string());
    } else if tilted {
        let z_last = layers.last().map_or(-params.standoff, |l| l.z);
        // fill the whole section (a tilted section across an oblique wall is wider than the
        // wall), dropping the specks the last erosions leave in the middle of the wall
        let fill_tilted = |rings: &[Ring]| {
            let mut loops = fill_section(rings, true, p_count, usize::MAX, 0.0, bead);
            loops.retain(|r| ring_area(r).abs() >= bead * bead);
            loops
        };
        let more = tilted_layers(
            model,
            &mesh,
            z_last,
            layers.len(),
            params,
            fill_tilted,
            warnings,
        )?;
        layers.extend(more);
    }
    Ok((layers, bead))
}

/// Where the tilted layers must start at the latest, mm along the skeleton: far enough before
/// the top end that, turning by at most the band's turn per layer (less what the tangent turns
/// meanwhile), they reach the top end face's normal — so a pipe that ends in a steep bend gets
/// its last layer on its end face. Infinite when the top end is within the ramp's angle of +Z.
fn ramp_start(model: &PipeModel, stations: &[Station], params: &SliceParams) -> f64 {
    let (Some(first), Some(last)) = (stations.first(), stations.last()) else {
        return f64::INFINITY;
    };
    let ramp_deg = params.support_overhang_deg - SUPPORT_RAMP_MARGIN_DEG;
    let theta_end = last.theta_rad;
    if theta_end.to_degrees() <= ramp_deg {
        return f64::INFINITY;
    }
    let hs = params.support_layer_height;
    let r_out = model.outer.max_radius();
    let rho = r_out / params.support_overhang_deg.to_radians().cos().max(0.1);
    let step = (0.5 * (SUPPORT_BAND[1] - SUPPORT_BAND[0]) * hs * 0.9 / rho).atan();
    // the tangent's fastest turn per layer
    let turn = stations
        .windows(2)
        .map(|w| w[0].tangent.angle(&w[1].tangent) / (w[1].s - w[0].s).max(1e-9))
        .fold(0.0, f64::max)
        * hs;
    let gain = (step - turn).max(0.25 * step);
    let length = 1.25 * theta_end / gain * hs;
    (last.s - length).max(first.s)
}

/// Puts the loops of one layer in print order (as produced: outermost erosion first), each
/// starting at its point nearest the nozzle, as 3-D points by `to3`.
fn order_loops(
    loops: Vec<Ring>,
    last_xy: &mut [f64; 2],
    to3: impl Fn(&[f64; 2]) -> Point3<f64>,
) -> Vec<Vec<Point3<f64>>> {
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
            .map(|i| to3(&ring[(start + i) % ring.len()]))
            .collect();
        *last_xy = ring[start];
        ordered.push(pts);
    }
    ordered
}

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
fn skeleton_at(curve: &SkeletonCurve, total: f64, s: f64) -> (Point3<f64>, Vector3<f64>) {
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
fn plane_rings(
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
        .filter(|r| ring_contains(r, &o))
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
        if kept.iter().any(|r| ring_contains(r, &h[0])) {
            out.push(h.clone());
        }
    }
    (q, out)
}

fn ring_contains(poly: &Ring, q: &[f64; 2]) -> bool {
    let n = poly.len();
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > q[1]) != (b[1] > q[1])
            && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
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
fn tilted_layers(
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
        #![proptest_config(crate::proptest_config(256))]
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

    /// A pipe of outer radius 10, bore 8, along a vertical leg of `leg` mm, an arc of `deg`
    /// degrees and radius `radius` in the XZ plane and a straight leg of `leg` mm.
    fn elbow_model(radius: f64, leg: f64, deg: f64) -> PipeModel {
        let arc = deg.to_radians();
        use crate::curve::{fit_contour, fit_skeleton, EndConstraints};
        let mut pts = Vec::new();
        let n_leg = (leg / 0.5).ceil() as usize;
        for i in 0..n_leg {
            pts.push(Point3::new(0.0, 0.0, leg * i as f64 / n_leg as f64));
        }
        let n_arc = (radius * arc / 0.5).ceil() as usize;
        for i in 0..=n_arc {
            let a = arc * i as f64 / n_arc as f64;
            pts.push(Point3::new(
                radius * (1.0 - a.cos()),
                0.0,
                leg + radius * a.sin(),
            ));
        }
        let (top, dir) = (pts[pts.len() - 1], Vector3::new(arc.sin(), 0.0, arc.cos()));
        for i in 1..=n_leg {
            pts.push(top + dir * (leg * i as f64 / n_leg as f64));
        }
        let ends = EndConstraints {
            start: pts[0],
            start_dir: Vector3::z_axis(),
            end: pts[pts.len() - 1],
            end_dir: Unit::new_normalize(dir),
        };
        let skeleton = fit_skeleton(&pts, &ends, 0.005).unwrap();
        let circle = |r: f64| -> Vec<Point2<f64>> {
            (0..256)
                .map(|k| {
                    let t = k as f64 * std::f64::consts::TAU / 256.0;
                    Point2::new(r * t.cos(), r * t.sin())
                })
                .collect()
        };
        PipeModel {
            skeleton,
            outer: fit_contour(&circle(10.0)).unwrap(),
            bore: Some(fit_contour(&circle(8.0)).unwrap()),
        }
    }

    fn params(overhang_deg: f64) -> SliceParams {
        SliceParams {
            layer_height: 0.2,
            path_width: 0.4,
            support_wall: 1.0,
            slice_spacing: 1.0,
            support_layer_height: 0.2,
            standoff: 5.0,
            support_overhang_deg: overhang_deg,
            threads: 1,
        }
    }

    #[test]
    fn tilted_support_layers_follow_the_tangent_within_the_band() {
        let model = elbow_model(40.0, 8.0, 90.0);
        let p = params(45.0);
        let tp = plan(&model, &p).unwrap();
        let hs = p.support_layer_height;
        let planar = tp.support.iter().filter(|l| !l.is_tilted()).count();
        let tilted: Vec<&SupportLayer> = tp.support.iter().filter(|l| l.is_tilted()).collect();
        assert!(
            planar > 20 && tilted.len() > 100,
            "{planar} planar, {}",
            tilted.len()
        );
        // planar first, then tilted: never back
        assert!(tp.support[..planar].iter().all(|l| !l.is_tilted()));
        let total = model.skeleton.length();
        let mut prev = &tp.support[planar - 1];
        for l in &tilted {
            // every point on the layer's plane, its thickness in the band and what it says
            for lp in &l.loops {
                for (q, t) in lp.points.iter().zip(&lp.thickness) {
                    assert!((q - l.origin).dot(&l.normal).abs() < 1e-9);
                    let want = (q - prev.origin).dot(&prev.normal) / l.normal.dot(&prev.normal);
                    assert_relative_eq!(*t, want, epsilon = 1e-9);
                    assert!(
                        *t >= SUPPORT_BAND[0] * hs - 1e-9 && *t <= SUPPORT_BAND[1] * hs + 1e-9,
                        "layer {}: thickness {t}",
                        l.index
                    );
                }
            }
            // the build direction within support_overhang of the fitted tangent
            let s = l.s.unwrap();
            let (o, t) = skeleton_at(&model.skeleton, total, s);
            assert!((o - l.origin).norm() < 1e-9);
            assert!(l.normal.angle(&t).to_degrees() <= p.support_overhang_deg + 1e-9);
            // s rises, and the normal turns little from layer to layer
            if let Some(ps) = prev.s {
                assert!(s > ps);
            }
            assert!(l.normal.angle(&prev.normal).to_degrees() < 1.0);
            prev = l;
        }
        // the last layer is the top end face
        let last = tilted[tilted.len() - 1];
        assert_relative_eq!(last.s.unwrap(), total, epsilon = 1e-9);
        assert!(last.normal.angle(&Vector3::x()).to_degrees() < 0.1);
        assert!(
            !tp.warnings.iter().any(|w| w.contains("tilted")),
            "{:?}",
            tp.warnings
        );
    }

    #[test]
    fn a_gentle_bend_stays_planar_and_a_tight_bend_is_refused() {
        // 30° of bend: the tangent stays below support_overhang minus the margin: planar layers
        // only, every one support_layer_height thick, up to the top
        let gentle = elbow_model(40.0, 8.0, 30.0);
        let tp = plan(&gentle, &params(45.0)).unwrap();
        assert!(tp.support.len() > 100);
        assert!(tp.support.iter().all(|l| !l.is_tilted()
            && l.normal.into_inner() == Vector3::z()
            && l.loops
                .iter()
                .all(|lp| lp.thickness.iter().all(|t| *t == 0.2))));
        // with 20° allowed it is tilted
        let tp = plan(&gentle, &params(20.0)).unwrap();
        assert!(tp.support.iter().any(|l| l.is_tilted()));
        // a bend of radius 12 on a support tube of radius 9: the tangent turns about 1° per
        // layer, the band lets the layers turn about 0.5°: the lag passes 20°
        let tight = elbow_model(12.0, 8.0, 90.0);
        match plan(&tight, &params(20.0)) {
            Err(SlicingError::SupportTooTight {
                s_to_mm, lag_deg, ..
            }) => {
                assert!(lag_deg > 20.0);
                let arc_end = 8.0 + 12.0 * std::f64::consts::FRAC_PI_2;
                assert!(s_to_mm > 8.0 && s_to_mm < arc_end + 8.0, "{s_to_mm}");
            }
            other => panic!("{:?}", other.map(|t| t.support.len())),
        }
    }

    #[test]
    fn turn_toward_is_limited_and_lands_on_the_target() {
        let z = Vector3::z();
        let t = Vector3::new(1.0, 0.0, 1.0).normalize();
        let n = turn_toward(&z, &t, 0.1);
        assert_relative_eq!(n.angle(&z), 0.1, epsilon = 1e-12);
        assert_relative_eq!(
            n.angle(&t),
            std::f64::consts::FRAC_PI_4 - 0.1,
            epsilon = 1e-12
        );
        assert_eq!(turn_toward(&z, &t, 1.0), t);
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
    fn spikes_out_of_the_material_are_dropped() {
        // a square (CCW) with a spike out of its right side and one into it
        let r: Ring = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 0.9],
            [2.5, 1.0],
            [2.0, 1.1],
            [2.0, 2.0],
            [1.0, 2.0],
            [1.0, 1.5],
            [0.9, 2.0],
            [0.0, 2.0],
        ];
        let out = drop_spikes(&r);
        assert!(!out.contains(&[2.5, 1.0]), "{out:?}");
        // the spike into the material (a right turn) and the square's corners stay
        for p in [[1.0, 1.5], [0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]] {
            assert!(out.contains(&p), "{p:?} dropped: {out:?}");
        }
        assert_eq!(out.len(), r.len() - 1);
        // a ring without spikes is unchanged
        let sq: Ring = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(drop_spikes(&sq), sq);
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
