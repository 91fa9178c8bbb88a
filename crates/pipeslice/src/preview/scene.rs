//! The scene: the G-code replayed (through the inverse kinematics at each move's A/C, eq. 15–16)
//! into part-frame and machine-frame segments coloured by phase, layer, bead type, lean or mark,
//! plus the rotary table and the print head as machine-frame outlines; [`render`] lays both
//! panels out on a picture.

use crate::gcode::parse::{self, Phase, ReplayKind};
use crate::kinematics::Kinematics;
use crate::profile::Profile;
use nalgebra::{Point3, Vector3};

use super::colour::{bead_type_colors, ramp, GREY, SUPPORT, TRAVEL};
use super::picture::{view_name, Seg};
use super::{
    PhaseFilter, Picture, PreviewError, PreviewOptions, Rgb, HEAD, MARK, SPECIMEN_AXIAL,
    SPECIMEN_PERIMETER, SPECIMEN_RADIAL, TABLE,
};

/// Renders a program (see the module docs).
pub fn render(
    text: &str,
    profile: &Profile,
    opts: &PreviewOptions,
) -> Result<Picture, PreviewError> {
    if !(400..=8000).contains(&opts.width) || !(200..=8000).contains(&opts.height) {
        return Err(PreviewError::Size(opts.width, opts.height));
    }
    let replay = parse::parse(text);
    let kin = Kinematics::from_config(&profile.kinematics);
    let phase_of = |m: &parse::ReplayMove| match m.phase {
        Phase::Support => Phase::Support,
        Phase::Axial => Phase::Axial,
        Phase::End => Phase::End,
        Phase::Tilt => Phase::Tilt,
        Phase::Unknown => {
            if m.to.a.abs() < 1e-6 {
                Phase::Support
            } else {
                Phase::Axial
            }
        }
    };
    let wanted = |ph: Phase| match opts.phase {
        PhaseFilter::All => true,
        PhaseFilter::Support => ph == Phase::Support,
        PhaseFilter::Axial => ph == Phase::Axial,
    };
    let extrude: Vec<&parse::ReplayMove> = replay
        .moves
        .iter()
        .filter(|m| m.kind == ReplayKind::Extrude && wanted(phase_of(m)))
        .collect();
    if extrude.is_empty() {
        return Err(PreviewError::Empty(match opts.phase {
            PhaseFilter::All => "whole",
            PhaseFilter::Support => "support",
            PhaseFilter::Axial => "axial",
        }));
    }
    let axial_layers = || {
        extrude
            .iter()
            .filter(|m| phase_of(m) == Phase::Axial)
            .filter_map(|m| m.layer)
    };
    let max_layer = axial_layers().max();
    let min_layer = axial_layers().min();
    let n_axial = extrude
        .iter()
        .filter(|m| phase_of(m) == Phase::Axial)
        .count()
        .max(1);
    let bead_types = bead_type_colors(text);
    // the lean ramp: 0° to the head's lean budget (more is drawn in the ramp's last colour: at
    // the end faces the nearest surface normal is the face's own, along the pipe)
    let lean_scale = profile
        .head
        .lean_budget_deg(profile.process.layer_height)
        .max(1.0);
    let mut part = Vec::new();
    let mut machine = Vec::new();
    let mut k_axial = 0usize;
    let (w_half, height) = (opts.width as f32 / 2.0, opts.height as f32);
    let bead = (1.4f32 * opts.width as f32 / 1600.0).max(0.8);
    let marked = |line: usize| opts.marks.binary_search(&line).is_ok();
    let mut n_marked = 0usize;
    // where the head and the table are drawn: the first marked move, else the last extruding one
    let mut head_at: Option<&parse::ReplayMove> = None;
    for m in &replay.moves {
        let ph = phase_of(m);
        let is_marked = marked(m.line) && wanted(ph);
        if is_marked {
            n_marked += 1;
            if head_at.is_none_or(|h| !marked(h.line)) {
                head_at = Some(m);
            }
        }
        if is_marked && !matches!(m.kind, ReplayKind::Extrude | ReplayKind::Travel) {
            // a rotation or a retraction: a cross at the tip
            let t = m.to.xyz();
            for d in [Vector3::new(1.5, 0.0, 1.5), Vector3::new(1.5, 0.0, -1.5)] {
                machine.push(Seg {
                    a: t - d,
                    b: t + d,
                    color: MARK,
                    width: 2.0 * bead,
                });
            }
        }
        if m.kind == ReplayKind::Extrude && wanted(ph) {
            if head_at.is_none_or(|h| !marked(h.line)) {
                head_at = Some(m);
            }
            let color = if let (Phase::Axial, Some(leans)) = (ph, &opts.lean_deg) {
                match leans.binary_search_by_key(&m.line, |x| x.0) {
                    Ok(i) => ramp(leans[i].1 / lean_scale),
                    Err(_) => GREY,
                }
            } else if ph == Phase::Axial {
                let t = match (m.layer, min_layer, max_layer) {
                    (Some(l), Some(lo), Some(hi)) if hi > lo => {
                        (l.saturating_sub(lo)) as f64 / (hi - lo) as f64
                    }
                    (Some(_), Some(_), Some(_)) => 0.0,
                    _ => k_axial as f64 / n_axial as f64,
                };
                k_axial += 1;
                ramp(t)
            } else {
                bead_types.get(m.line).copied().flatten().unwrap_or(SUPPORT)
            };
            let color = if is_marked { MARK } else { color };
            let width = if is_marked { 2.0 * bead } else { bead };
            let pa = kin.inverse(&m.from.xyz(), m.from.a, m.from.c);
            let pb = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
            part.push(Seg {
                a: pa,
                b: pb,
                color,
                width,
            });
            machine.push(Seg {
                a: m.from.xyz(),
                b: m.to.xyz(),
                color,
                width,
            });
        } else if m.from_known
            && matches!(m.kind, ReplayKind::Travel)
            && wanted(ph)
            && (opts.travels || is_marked)
        {
            machine.push(Seg {
                a: m.from.xyz(),
                b: m.to.xyz(),
                color: if is_marked { MARK } else { TRAVEL },
                width: if is_marked { 2.0 * bead } else { 0.7 },
            });
        }
    }
    if let Some(h) = head_at {
        machine_outlines(&mut machine, &kin, profile, h);
    }
    let mut pic = Picture::new(opts.width, opts.height);
    let phase_label = match opts.phase {
        PhaseFilter::All => "ALL",
        PhaseFilter::Support => "SUPPORT",
        PhaseFilter::Axial => "AXIAL",
    };
    let has_support = extrude.iter().any(|m| phase_of(m) == Phase::Support);
    let has_axial = extrude.iter().any(|m| phase_of(m) == Phase::Axial);
    let mut legend: Vec<(Rgb, String)> = Vec::new();
    if !bead_types.is_empty() {
        legend.push((SPECIMEN_RADIAL, "RADIAL BEADS".into()));
        legend.push((SPECIMEN_AXIAL, "AXIAL BEADS".into()));
        legend.push((SPECIMEN_PERIMETER, "PERIMETER".into()));
    } else if has_support {
        legend.push((SUPPORT, "SUPPORT".into()));
    }
    let ramp_n = match (has_axial, &opts.lean_deg) {
        (false, _) => None,
        (true, None) => Some((
            "AXIAL LAYER",
            min_layer.unwrap_or(0).to_string(),
            max_layer.unwrap_or(0).to_string(),
        )),
        (true, Some(_)) => Some((
            "LEAN OFF NORMAL",
            "0°".to_string(),
            format!("{lean_scale:.0}°+"),
        )),
    };
    if n_marked > 0 {
        legend.push((MARK, format!("VIOLATIONS {n_marked}")));
    }
    let sub = format!(
        "VIEW {}  PHASE {}  {} EXTRUDING MOVES",
        view_name(opts.view),
        phase_label,
        extrude.len()
    );
    pic.panel(
        0.0,
        w_half,
        height,
        "PART FRAME - WHAT GETS BUILT",
        &sub,
        &part,
        opts.view,
        &legend,
        ramp_n.as_ref(),
    );
    let mut legend_m = legend.clone();
    if opts.travels {
        legend_m.push((TRAVEL, "TRAVEL".into()));
    }
    legend_m.push((TABLE, "TABLE".into()));
    legend_m.push((HEAD, "HEAD".into()));
    let a_vals: Vec<f64> = extrude.iter().map(|m| m.to.a).collect();
    let a_min = a_vals.iter().copied().fold(f64::INFINITY, f64::min);
    let a_max = a_vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sub_m = format!(
        "VIEW {}  NOZZLE TIP X Y Z  A {:.0}..{:.0}°",
        view_name(opts.view),
        a_min,
        a_max
    );
    pic.panel(
        w_half,
        w_half,
        height,
        "MACHINE FRAME - WHAT THE NOZZLE DOES",
        &sub_m,
        &machine,
        opts.view,
        &legend_m,
        ramp_n.as_ref(),
    );
    Ok(pic)
}

/// The rotary table (disc `[table]` at the move's A and C) and the print head (`[head]`: nozzle
/// cone, heater block, carriage, at the move's tip) as machine-frame outlines.
fn machine_outlines(
    segs: &mut Vec<Seg>,
    kin: &Kinematics,
    profile: &Profile,
    at: &parse::ReplayMove,
) {
    let (a, c) = (at.to.a, at.to.c);
    let r = 0.5 * profile.table.diameter;
    let n = 48;
    let circle = |z: f64, k: usize| {
        let t = k as f64 * std::f64::consts::TAU / n as f64;
        kin.forward(&Point3::new(r * t.cos(), r * t.sin(), z), a, c)
    };
    let bottom = -profile.table.thickness;
    for k in 0..n {
        for z in [0.0, bottom] {
            segs.push(Seg {
                a: circle(z, k),
                b: circle(z, k + 1),
                color: TABLE,
                width: 1.2,
            });
        }
        if k % 6 == 0 {
            segs.push(Seg {
                a: circle(0.0, k),
                b: circle(bottom, k),
                color: TABLE,
                width: 1.2,
            });
        }
    }
    // the C axis through the table's centre
    segs.push(Seg {
        a: kin.forward(&Point3::new(0.0, 0.0, bottom), a, c),
        b: kin.forward(&Point3::new(0.0, 0.0, 0.3 * r), a, c),
        color: TABLE,
        width: 1.2,
    });
    let h = &profile.head;
    let tip = at.to.xyz();
    let mut push = |p: Point3<f64>, q: Point3<f64>| {
        segs.push(Seg {
            a: p,
            b: q,
            color: HEAD,
            width: 1.2,
        })
    };
    // nozzle cone: two circles and four generators
    let (r0, r1) = (0.5 * h.nozzle_tip_diameter, 0.5 * h.nozzle_diameter);
    let ring = |rad: f64, z: f64, k: usize| {
        let t = k as f64 * std::f64::consts::TAU / 24.0;
        tip + Vector3::new(rad * t.cos(), rad * t.sin(), z)
    };
    for k in 0..24 {
        push(ring(r0, 0.0, k), ring(r0, 0.0, k + 1));
        push(
            ring(r1, h.nozzle_length, k),
            ring(r1, h.nozzle_length, k + 1),
        );
        if k % 6 == 0 {
            push(ring(r0, 0.0, k), ring(r1, h.nozzle_length, k));
        }
    }
    // heater block and carriage: boxes centred on the nozzle axis
    let (b0, b1) = h.block_z();
    let (c0, c1) = h.carriage_z();
    for (size, z0, z1) in [(h.heater_block, b0, b1), (h.carriage, c0, c1)] {
        let (hx, hy) = (0.5 * size[0], 0.5 * size[1]);
        let corner = |i: usize, z: f64| {
            let (sx, sy) = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)][i % 4];
            tip + Vector3::new(sx * hx, sy * hy, z)
        };
        for i in 0..4 {
            push(corner(i, z0), corner(i + 1, z0));
            push(corner(i, z1), corner(i + 1, z1));
            push(corner(i, z0), corner(i, z1));
        }
    }
}
