//! Does the placed part fit the machine? Checked from the part's size alone, before the
//! skeleton, so a part too big for the printer is refused at once (and never planned: planning
//! allocates in proportion to its size).
//!
//! Three bounds that [`super::build_program`] must meet for any part, each computed the way the
//! program computes it (so a part refused here would be refused there, only later):
//!
//! * **tilting**: before A turns the tip lifts over everything the tilt can sweep,
//!   `pivot.z + max √(ρ² + (z + standoff + table_offset)²) + clearance` over the part's
//!   vertices and the table disc (ρ the distance from the C axis) — the first move of every
//!   program, and the one that a long part or a high pivot breaks;
//! * **the pipe's length during the axial phase**: at A = tilt (±90°) the pipe lies along a
//!   horizontal machine axis; its bottom end face's tips are `standoff + table_offset` from the
//!   pivot along it and the top end face's tips straddle `standoff + table_offset + z_top`;
//! * **the first support layer** lies on the table: `pivot.z + table_offset +
//!   support_layer_height` must be above limits.z's minimum.

use super::Kinematics;
use crate::mesh::Part;
use crate::profile::{AAxis, Profile};
use nalgebra::{Point3, Vector3};
use thiserror::Error;

/// The part does not fit the machine.
#[derive(Debug, Error)]
#[error(
    "the part does not fit the machine: {what} needs {axis} = {value:.1} mm, {excess:.1} mm \
     beyond limits.{axis_lower} = [{min:.1}, {max:.1}]; {cause}"
)]
pub struct FitError {
    /// Which move or phase.
    pub what: String,
    /// Axis name, upper case.
    pub axis: &'static str,
    /// Axis name, lower case.
    pub axis_lower: &'static str,
    /// The value needed, mm.
    pub value: f64,
    /// Lower limit, mm.
    pub min: f64,
    /// Upper limit, mm.
    pub max: f64,
    /// By how much, mm.
    pub excess: f64,
    /// What makes up the value (which profile values) and what to change.
    pub cause: String,
}

/// Sizes of a placed part that decide whether it fits (part frame, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartExtent {
    /// Largest distance of a vertex from the part's Z axis (the C axis).
    pub radius: f64,
    /// Highest vertex above the base face.
    pub height: f64,
    /// Largest √(ρ² + (z + lift)²) over the vertices, for `lift` = standoff + table_offset.
    pub reach: f64,
    /// Height of the top end face's centre.
    pub top_z: f64,
}

/// The extent of `part` standing on `lift` mm (standoff + table offset) above the pivot.
pub fn part_extent(part: &Part, lift: f64) -> PartExtent {
    let mut e = PartExtent {
        radius: 0.0,
        height: 0.0,
        reach: 0.0,
        top_z: part.top.centre.z,
    };
    for v in &part.mesh.vertices {
        let rho = v.x.hypot(v.y);
        e.radius = e.radius.max(rho);
        e.height = e.height.max(v.z);
        e.reach = e.reach.max(rho.hypot(v.z + lift));
    }
    e
}

fn f1(v: f64) -> String {
    crate::text::num(v, 1)
}

/// Refuses a part that cannot fit the machine of `profile` (see the module docs), naming the
/// move, the axis, the amount and the profile values that drive it.
pub fn check_fit(part: &Part, profile: &Profile) -> Result<(), FitError> {
    let kin = Kinematics::from_config(&profile.kinematics);
    let pr = &profile.process;
    let lim = &profile.limits;
    let (s, to) = (pr.standoff, kin.table_offset);
    let ext = part_extent(part, s + to);
    let pz = kin.pivot.z;

    // 1. tilting: the clearance height over the pivot (the program's first move)
    let rt = 0.5 * profile.table.diameter;
    let table_reach = rt.hypot(to).max(rt.hypot(to - profile.table.thickness));
    let reach = ext.reach.max(table_reach);
    let tilt_z = pz + reach + pr.clearance;
    if tilt_z > lim.z[1] + 1e-9 {
        let excess = tilt_z - lim.z[1];
        let span = reach + pr.clearance - (to + pr.support_layer_height);
        let room = lim.z[1] - lim.z[0];
        let driver = if ext.reach >= table_reach {
            format!(
                "the part reaches {} mm from the pivot ({} mm high on process.standoff = {} mm \
                 of support tube{}, {} mm from the C axis)",
                f1(ext.reach),
                f1(ext.height),
                f1(s),
                if to != 0.0 {
                    format!(" and kinematics.table_offset = {}", f1(to))
                } else {
                    String::new()
                },
                f1(ext.radius)
            )
        } else {
            format!(
                "the table disc (table.diameter = {}) reaches {} mm from the pivot",
                f1(profile.table.diameter),
                f1(table_reach)
            )
        };
        let fix = if span <= room {
            format!(
                "lower kinematics.pivot's z by at least {} mm (to {} or less)",
                f1(excess),
                f1(pz - excess)
            )
        } else {
            format!(
                "no pivot height fits it: the machine's Z travel is {} mm and the tilt needs {} \
                 mm; shorten the part (or lower process.standoff, if the head still clears the \
                 tilted table with less)",
                f1(room),
                f1(span)
            )
        };
        return Err(FitError {
            what: "tilting the table (the nozzle first lifts over everything the tilt sweeps)"
                .into(),
            axis: "Z",
            axis_lower: "z",
            value: tilt_z,
            min: lim.z[0],
            max: lim.z[1],
            excess,
            cause: format!(
                "that is kinematics.pivot's z ({}) + {} mm the tilt sweeps + process.clearance \
                 ({}): {driver}; {fix}",
                f1(pz),
                f1(reach),
                f1(pr.clearance)
            ),
        });
    }

    // 2. the first support layer on the table
    let first_z = pz + to + pr.support_layer_height;
    if first_z < lim.z[0] - 1e-9 {
        return Err(FitError {
            what: "the first support layer".into(),
            axis: "Z",
            axis_lower: "z",
            value: first_z,
            min: lim.z[0],
            max: lim.z[1],
            excess: lim.z[0] - first_z,
            cause: format!(
                "the table surface is at kinematics.pivot's z ({}) + kinematics.table_offset \
                 ({}): raise the pivot",
                f1(pz),
                f1(to)
            ),
        });
    }

    // 3. the pipe's length along the horizontal axis during the axial phase
    let tilt = pr.tilt;
    let n = kin.rotation_a(tilt) * Vector3::z();
    let k = match kin.a_axis {
        AAxis::X => 1,
        AAxis::Y => 0,
    };
    if n[k].abs() > 1.0 - 1e-6 {
        let (name, lower, range) = if k == 1 {
            ("Y", "y", lim.y)
        } else {
            ("X", "x", lim.x)
        };
        for (what, z) in [
            ("the axial paths' start at the bottom end face", 0.0),
            ("the axial paths' end at the top end face", ext.top_z),
        ] {
            let m = kin.forward(&Point3::new(0.0, 0.0, z + s), tilt, 0.0);
            let v = m[k];
            // the program's own tolerance
            let excess = if v < range[0] - 1e-9 {
                range[0] - v
            } else if v > range[1] + 1e-9 {
                v - range[1]
            } else {
                continue;
            };
            return Err(FitError {
                what: format!("{what} (A = {tilt}, the pipe lying along {name})"),
                axis: name,
                axis_lower: lower,
                value: v,
                min: range[0],
                max: range[1],
                excess,
                cause: format!(
                    "that is kinematics.pivot's {lower} ({}) {} {} mm: process.standoff ({}){}{}; \
                     {} kinematics.pivot's {lower} by {} mm (the pipe needs {} mm of {name} \
                     travel beside the pivot), or shorten the part",
                    f1(kin.pivot[k]),
                    if (v - kin.pivot[k]) < 0.0 { "−" } else { "+" },
                    f1((v - kin.pivot[k]).abs()),
                    f1(s),
                    if to != 0.0 {
                        format!(" + kinematics.table_offset ({})", f1(to))
                    } else {
                        String::new()
                    },
                    if z > 0.0 {
                        format!(" + the pipe's {} mm along its axis", f1(z))
                    } else {
                        String::new()
                    },
                    if v < range[0] { "increase" } else { "decrease" },
                    f1(excess),
                    f1(s + to + ext.top_z)
                ),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use pipeslice_testkit::paper_fixtures;

    fn straight(scale: f64) -> Part {
        let spec = paper_fixtures()
            .into_iter()
            .find(|s| s.name == "straight")
            .unwrap_or_else(|| unreachable!());
        let tris: Vec<crate::stl::Triangle> = spec
            .triangles()
            .iter()
            .map(|t| crate::stl::Triangle { vertices: *t })
            .collect();
        crate::mesh::prepare(
            &tris,
            &crate::mesh::PrepareOptions {
                scale: Some(scale),
                ..Default::default()
            },
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn the_fixture_fits_the_default_machine() {
        check_fit(&straight(1.0), &Profile::embedded_default()).unwrap();
    }

    #[test]
    fn the_tilt_height_is_the_programs() {
        // the bound is the value build_program computes for its first move: one mm less Z
        // travel than needed is refused by exactly that mm
        let part = straight(1.0);
        let mut p = Profile::embedded_default();
        let e = part_extent(&part, p.process.standoff);
        let need = p.kinematics.pivot[2] + e.reach + p.process.clearance;
        p.limits.z[1] = need - 1.0;
        let err = check_fit(&part, &p).unwrap_err();
        assert_eq!(err.axis, "Z");
        assert!((err.excess - 1.0).abs() < 1e-9, "{err}");
        let msg = err.to_string();
        assert!(msg.contains("process.standoff = 30.0"), "{msg}");
        assert!(msg.contains("process.clearance (5.0)"), "{msg}");
        assert!(
            msg.contains("lower kinematics.pivot's z by at least 1.0 mm"),
            "{msg}"
        );
        p.limits.z[1] = need;
        check_fit(&part, &p).unwrap();
    }

    #[test]
    fn a_long_pipe_is_refused_along_y() {
        let part = straight(1.0);
        let mut p = Profile::embedded_default();
        // the top end's tips at pivot.y − standoff − 60
        p.kinematics.pivot[1] = 70.0;
        let err = check_fit(&part, &p).unwrap_err();
        assert_eq!(err.axis, "Y", "{err}");
        assert!((err.value - (70.0 - 30.0 - 60.0)).abs() < 1e-6, "{err}");
        assert!((err.excess - 20.0).abs() < 1e-6, "{err}");
        assert!(err.to_string().contains("process.standoff (30.0)"), "{err}");
    }
}
