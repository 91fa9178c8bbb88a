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
//!
//! | module | owns |
//! |---|---|
//! | `mod.rs` | [`SliceParams`], [`PipeModel`], the [`Toolpath`] types, [`plan`] and the axial layers (eq. 5–14) |
//! | `stations` | arc-length stations with their frames, the thinnest wall, the section check |
//! | `support` | the support mesh, the planar layers' sections and fills, where tilting starts |
//! | `tilted` | the tilted support layers: the plane sequence and its sections |
//!
//! The polygon operations (area, containment, erosion, simplification) are the kernel's
//! (`pipeslice_geom::polygon`).

/// The curve stage's output, the slicing's input (re-exported from [`crate::curve`]).
pub use crate::curve::PipeModel;
use crate::curve::{ClosedCurve, SkeletonCurve};
use crate::mesh::{plane_section, Mesh, SectionIndex};
use nalgebra::{Point2, Point3, Rotation3, Unit, Vector3};
pub use pipeslice_geom::polygon::Ring;
use pipeslice_geom::polygon::{self, drop_spikes, erode, inradius_bound, ring_area, simplify_ring};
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
    /// Worker threads for the support sections and fills (0: one per core). The output does not
    /// depend on it.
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

mod stations;
mod support;
mod tilted;
#[allow(unused_imports)]
use stations::*;
pub use stations::{check_sections, rotation_minimizing_frames, stations, thinnest_wall};
#[allow(unused_imports)]
use support::*;
pub use support::{support_mesh, SUPPORT_DEVIATION_MM};
#[allow(unused_imports)]
use tilted::*;
pub use tilted::{turn_toward, SupportPlane};

#[cfg(test)]
mod tests;
