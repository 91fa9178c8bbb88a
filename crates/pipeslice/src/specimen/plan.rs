//! Planning a specimen job: the layer count from the thickness, the specimens side by side on the
//! table, the table and `[limits]` checks, the perimeter and fill per layer as planar moves with
//! the structure comments, and the header's figures (volume, mass).

use super::fill::{fill_lines, order_segments};
use super::outline::{B_B, T_B1};
use super::{
    Beads, PlacedSpecimen, SpecimenError, SpecimenJob, SpecimenKind, SpecimenProgram, GAP_MM,
    THICKNESS_MM, THICKNESS_TOL_MM,
};
use crate::kinematics::program::{bead_area, Builder, ProgramError};
use crate::kinematics::{Axes, BeadRole, Mark, MoveKind, Phase};
use crate::profile::Profile;
use nalgebra::Point3;
use pipeslice_geom::polygon::{erode, ring_area, Ring};

/// Consecutive fill lines closer than this are joined by a travel at the layer height, without
/// retraction or hop, mm.
pub(super) const LINK_MM: f64 = 2.0;

/// Plans the program of `job` on `profile` (see the module docs).
pub fn plan_specimens(
    job: &SpecimenJob,
    profile: &Profile,
) -> Result<SpecimenProgram, SpecimenError> {
    let kind = job.kind;
    let kind_word = match kind {
        SpecimenKind::Tensile => "tensile",
        SpecimenKind::Bending => "bending",
    };
    if job.count == 0 || job.axial_layers.is_empty() {
        return Err(SpecimenError::Empty);
    }
    let h = profile.process.layer_height;
    let w = profile.process.path_width;
    let layers = ((THICKNESS_MM / h).round() as usize).max(1);
    let thickness = layers as f64 * h;
    if (thickness - THICKNESS_MM).abs() > THICKNESS_TOL_MM + 1e-9 {
        return Err(SpecimenError::Thickness {
            layer_height: h,
            layers,
            thickness,
        });
    }
    if let Some(&asked) = job.axial_layers.iter().find(|&&n| n > layers) {
        return Err(SpecimenError::TooManyAxial {
            asked,
            layers,
            thickness,
            layer_height: h,
        });
    }
    // ---- placement: side by side along Y, centred on the C axis
    let (length, width) = kind.size();
    let total = job.count * job.axial_layers.len();
    let pitch = width + GAP_MM;
    let specimens: Vec<PlacedSpecimen> = job
        .axial_layers
        .iter()
        .flat_map(|&n| std::iter::repeat_n(n, job.count))
        .enumerate()
        .map(|(i, n)| PlacedSpecimen {
            label: i + 1,
            axial_layers: n,
            centre_y: (i as f64 - 0.5 * (total as f64 - 1.0)) * pitch,
        })
        .collect();
    let outline = kind.outline();
    let reach_of = |k: usize| {
        let half = 0.5 * (k as f64 - 1.0) * pitch;
        outline
            .iter()
            .map(|p| p[0].hypot(p[1].abs() + half))
            .fold(0.0, f64::max)
    };
    let radius = 0.5 * profile.table.diameter;
    let reach = reach_of(total);
    if reach > radius + 1e-9 {
        let fit = (1..total).rev().find(|&k| reach_of(k) <= radius);
        return Err(SpecimenError::OffTable {
            count: total,
            kind: kind_word,
            length,
            reach,
            diameter: profile.table.diameter,
            radius,
            fit: fit.map_or("none".to_string(), |k| format!("at most {k}")),
            needed: (2.0 * reach).ceil(),
        });
    }
    // ---- the limits: the outlines at the layer heights and the clearance height above them
    let kin = crate::kinematics::Kinematics::from_config(&profile.kinematics);
    let clear_z = thickness + profile.process.clearance;
    let half_y = 0.5 * (total as f64 - 1.0) * pitch + 0.5 * width;
    let corners = [
        Point3::new(-0.5 * length, -half_y, h),
        Point3::new(0.5 * length, half_y, clear_z),
    ];
    let (m0, m1) = (
        kin.forward(&corners[0], 0.0, 0.0),
        kin.forward(&corners[1], 0.0, 0.0),
    );
    let l = &profile.limits;
    for (axis, axis_lower, lo, hi, lim) in [
        ("X", "x", m0.x.min(m1.x), m0.x.max(m1.x), l.x),
        ("Y", "y", m0.y.min(m1.y), m0.y.max(m1.y), l.y),
        ("Z", "z", m0.z.min(m1.z), m0.z.max(m1.z), l.z),
    ] {
        if lo < lim[0] - 1e-9 || hi > lim[1] + 1e-9 {
            return Err(SpecimenError::OutOfLimits {
                count: total,
                axis,
                axis_lower,
                lo,
                hi,
                min: lim[0],
                max: lim[1],
            });
        }
    }
    // ---- perimeter and fills of one specimen (centred), shared by all
    let bead_too_wide = || SpecimenError::BeadTooWide {
        path_width: w,
        kind: kind_word,
        width: match kind {
            SpecimenKind::Tensile => T_B1,
            SpecimenKind::Bending => B_B,
        },
    };
    let s0 = bead_area(w, h) / h;
    let perimeter: Vec<Ring> = erode(std::slice::from_ref(&outline), 0.5 * w)
        .into_iter()
        .filter(|r| ring_area(r) > 0.0)
        .collect();
    let fill_region = erode(std::slice::from_ref(&outline), s0);
    if perimeter.is_empty() || fill_region.is_empty() {
        return Err(bead_too_wide());
    }
    let (radial, s_radial) = fill_lines(&fill_region, Beads::Radial, s0);
    let (axial, s_axial) = fill_lines(&fill_region, Beads::Axial, s0);
    if radial.is_empty() || axial.is_empty() {
        return Err(bead_too_wide());
    }
    // each fill's order from its lowest corner, printed forward or backward per layer
    let corner = |segs: &[[[f64; 2]; 2]]| {
        segs.iter()
            .flatten()
            .copied()
            .min_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])))
            .unwrap_or([0.0, 0.0])
    };
    let radial = order_segments(&radial, corner(&radial));
    let axial = order_segments(&axial, corner(&axial));
    let fil = profile.filament_area();
    let e_perimeter = bead_area(w, h) / fil;
    let e_fill = |s: f64| bead_area(w, h) * (s / s0) / fil;

    // ---- the program
    let to_machine = |x: f64, y: f64, z: f64| {
        let m = kin.forward(&Point3::new(x, y, z), 0.0, 0.0);
        Axes {
            x: m.x,
            y: m.y,
            z: m.z,
            a: 0.0,
            c: 0.0,
        }
    };
    let start = to_machine(0.0, 0.0, clear_z);
    let mut b = Builder::planar(profile, start)?;
    b.mark(Mark::Phase(Phase::Support));
    let mut loops = 0usize;
    fn travel_to(b: &mut Builder<'_>, to: Axes, hop: f64) -> Result<(), ProgramError> {
        let pos = b.pos();
        let d = (pos.x - to.x).hypot(pos.y - to.y);
        if d <= LINK_MM && (pos.z - to.z).abs() < 1e-9 {
            return b.travel_xy(to.x, to.y, "specimen fill link");
        }
        if d > 1e-9 || (pos.z - to.z).abs() > 1e-9 {
            b.retract()?;
            if b.pos().z < to.z + hop {
                b.lift_to(to.z + hop, "specimen z-hop")?;
            }
            b.travel_xy(to.x, to.y, "specimen travel")?;
            b.lift_to(to.z, "specimen descent")?;
            b.unretract()?;
        }
        Ok(())
    }
    fn extrude(
        b: &mut Builder<'_>,
        to: Axes,
        e_per_mm: f64,
        feed: f64,
        what: &str,
    ) -> Result<(), ProgramError> {
        let len = (to.xyz() - b.pos().xyz()).norm();
        b.push(MoveKind::Support, to, len * e_per_mm, feed, what)
    }
    let hop = 2.0 * h;
    for i in 0..layers {
        let z = (i + 1) as f64 * h;
        b.mark(Mark::SupportLayer {
            index: i,
            z_mm: z,
            tilted: None,
        });
        let feed = if i == 0 {
            profile.speed.first_layer
        } else {
            profile.speed.support
        } * 60.0;
        // serpentine over the specimens, layer by layer
        let order: Vec<&PlacedSpecimen> = if i % 2 == 0 {
            specimens.iter().collect()
        } else {
            specimens.iter().rev().collect()
        };
        for sp in order {
            let beads = if i + sp.axial_layers >= layers {
                Beads::Axial
            } else {
                Beads::Radial
            };
            let dy = sp.centre_y;
            b.mark(Mark::Specimen {
                label: sp.label,
                layer: i,
                axial: beads == Beads::Axial,
            });
            b.mark(Mark::Bead(BeadRole::Perimeter));
            for ring in &perimeter {
                let pos = b.pos();
                let here = kin.inverse(&pos.xyz(), 0.0, 0.0);
                let first = (0..ring.len())
                    .min_by(|&p, &q| {
                        let dp = (ring[p][0] - here.x).hypot(ring[p][1] + dy - here.y);
                        let dq = (ring[q][0] - here.x).hypot(ring[q][1] + dy - here.y);
                        dp.total_cmp(&dq).then(p.cmp(&q))
                    })
                    .unwrap_or(0);
                let pt = |k: usize| {
                    let p = ring[(first + k) % ring.len()];
                    to_machine(p[0], p[1] + dy, z)
                };
                travel_to(&mut b, pt(0), hop)?;
                for k in 1..=ring.len() {
                    extrude(&mut b, pt(k), e_perimeter, feed, "specimen perimeter")?;
                }
                loops += 1;
            }
            b.mark(Mark::Bead(match beads {
                Beads::Radial => BeadRole::Radial,
                Beads::Axial => BeadRole::Axial,
            }));
            let (segs, s) = match beads {
                Beads::Radial => (&radial, s_radial),
                Beads::Axial => (&axial, s_axial),
            };
            let here = kin.inverse(&b.pos().xyz(), 0.0, 0.0);
            let dist = |p: [f64; 2]| (p[0] - here.x).hypot(p[1] + dy - here.y);
            let forward = match (segs.first(), segs.last()) {
                (Some(f), Some(l)) => dist(f[0]) <= dist(l[1]),
                _ => true,
            };
            let seq: Vec<[[f64; 2]; 2]> = if forward {
                segs.clone()
            } else {
                segs.iter().rev().map(|g| [g[1], g[0]]).collect()
            };
            for g in seq {
                travel_to(&mut b, to_machine(g[0][0], g[0][1] + dy, z), hop)?;
                let to = to_machine(g[1][0], g[1][1] + dy, z);
                extrude(&mut b, to, e_fill(s), feed, "specimen fill")?;
            }
        }
    }
    b.mark(Mark::Phase(Phase::End));
    b.retract()?;
    let top = to_machine(0.0, 0.0, clear_z).z;
    if b.pos().z < top {
        b.lift_to(top, "lift after the specimens")?;
    }
    let (program, stats) = b.finish(layers, loops);

    // ---- header
    let volume = kind.area_mm2() * thickness;
    let mass_one = volume * profile.filament.density / 1000.0;
    let expected_mass_g = mass_one * total as f64;
    let mut header = vec![
        format!(
            "pipeslice {}: test specimens, planar at A = 0, C = 0 (Zhang et al., Applied Sciences 2020, 10(13):4680, section 4.2.2)",
            env!("CARGO_PKG_VERSION")
        ),
        format!("standard: {}", kind.standard()),
        format!("dimensions: {}", kind.dimensions()),
        format!(
            "layers: {layers} of {h:.3} mm ({thickness:.3} mm); radial layers have their beads across the long axis (machine Y), axial layers along it (machine X); each specimen's first layers radial, its last N axial"
        ),
        format!(
            "beads: {w:.3} mm × {h:.3} mm, cross-section {:.5} mm²; one perimeter {:.3} mm inside the outline; fill spacing radial {s_radial:.4} mm, axial {s_axial:.4} mm (bead cross-section / layer height = {s0:.4} mm, rounded to whole lines)",
            bead_area(w, h),
            0.5 * w
        ),
    ];
    header.splice(1..1, crate::gcode::header::profile_lines(profile));
    for sp in &specimens {
        let c = to_machine(0.0, sp.centre_y, 0.0);
        let split = if sp.axial_layers == 0 {
            format!("all {layers} layers radial")
        } else if sp.axial_layers == layers {
            format!("all {layers} layers axial")
        } else {
            format!(
                "layers 1–{} radial, {}–{layers} axial",
                layers - sp.axial_layers,
                layers - sp.axial_layers + 1
            )
        };
        header.push(format!(
            "specimen {} of {total}: {} axial layers, {} radial ({split}); centre X {:.3} Y {:.3}",
            sp.label,
            sp.axial_layers,
            layers - sp.axial_layers,
            c.x,
            c.y
        ));
    }
    header.push(format!(
        "expected mass: {mass_one:.2} g per specimen ({volume:.1} mm³ at filament.density {} g/cm³), {expected_mass_g:.2} g for {total}",
        profile.filament.density
    ));
    header.push(format!(
        "filament: {:.1} mm, {:.2} g ({} extruding moves)",
        stats.filament_mm, stats.mass_g, stats.extrusions
    ));
    Ok(SpecimenProgram {
        program,
        stats,
        header,
        specimens,
        layers,
        spacing_mm: (s_radial, s_axial),
        volume_mm3: volume,
        expected_mass_g,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn refusals_say_what_to_change() {
        let p = Profile::embedded_default();
        let job = |kind, axial_layers: Vec<usize>, count| SpecimenJob {
            kind,
            axial_layers,
            count,
        };
        let e = plan_specimens(&job(SpecimenKind::Tensile, vec![0], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::OffTable { .. }), "{e}");
        assert!(
            e.to_string().contains("table.diameter of at least 172"),
            "{e}"
        );
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![21], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(e.to_string().contains("give 0 to 20"), "{e}");
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![], 1), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::Empty));
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![0, 5, 10, 15, 20], 5), &p)
            .map(|_| ())
            .unwrap_err();
        assert!(e.to_string().contains("at most 4"), "{e}");
        let mut q = p.clone();
        q.process.layer_height = 0.9; // 4 layers = 3.6 mm
        let e = plan_specimens(&job(SpecimenKind::Bending, vec![0], 1), &q)
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, SpecimenError::Thickness { .. }), "{e}");
    }

    #[test]
    fn the_extruded_volume_is_the_specimens_volume() {
        let mut p = Profile::embedded_default();
        p.table.diameter = 220.0;
        for kind in [SpecimenKind::Tensile, SpecimenKind::Bending] {
            let r = plan_specimens(
                &SpecimenJob {
                    kind,
                    axial_layers: vec![0, 10, 20],
                    count: 1,
                },
                &p,
            )
            .unwrap();
            let v = r.stats.filament_mm * p.filament_area();
            assert_relative_eq!(v, 3.0 * r.volume_mm3, max_relative = 0.01);
            assert_eq!(r.layers, 20);
            assert_eq!(r.stats.support_loops, 60);
        }
    }
}
