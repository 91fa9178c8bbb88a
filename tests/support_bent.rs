//! The support tube of the bent fixtures (issue 10): planar layers at A = C = 0 while the wall
//! overhangs them by at most `process.support_overhang`, then layers tilted toward the
//! skeleton's tangent, each printed with A and C bringing its normal onto the nozzle axis.
//!
//! The support phase is built on its own (the toolpath's axial layers dropped), so it is measured
//! even where the axial phase is refused (the 90° elbow), and every support move of the machine
//! program is read back through the kinematics and measured against the fixture's exact
//! geometry: the tip inside the support wall, the local layer thickness (the distance along the
//! layer's normal down to the plane of the layer below) within the band, E from that thickness,
//! the build direction within `support_overhang` of the exact tangent, and the first tilted
//! layer resting on the last planar one.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pipeslice::kinematics::{
    build_program, program::bead_area, Item, Kinematics, Mark, MoveKind, Phase,
};
use pipeslice::profile::Profile;
use pipeslice::slicing::{plan, SliceParams, SUPPORT_BAND};
use pipeslice_testkit::{bent_fixtures, PipeSpec};

fn profile_of(name: &str) -> Profile {
    let path = root().join("profiles").join(format!("{name}.toml"));
    Profile::from_toml_str(&read(&path), name).unwrap()
}

#[derive(Debug, Default)]
struct Measured {
    planar: usize,
    tilted: usize,
    moves: usize,
    /// local thickness range over every support tip, mm
    t_min: f64,
    t_max: f64,
    /// largest angle between a layer's normal and the exact tangent at its tips, degrees
    worst_overhang_deg: f64,
    /// least depth of a tip inside the support wall (negative: outside), mm
    wall_margin_min: f64,
    /// largest relative error of E against the bead of the local thickness
    e_err_max: f64,
    /// the first tilted layer's thickness range over the last planar layer, mm
    first_tilted_on_planar: Option<(f64, f64)>,
    /// largest distance of the last layer's tips from the top end face's plane, mm
    top_gap: f64,
    /// largest A of a support layer, degrees
    a_max: f64,
    support_time_s: f64,
    collisions: usize,
    /// the tilted layers end short of the top end face (warned)
    short_of_top: bool,
    /// tips more than 0.01 mm outside the support wall
    outside_tips: usize,
    /// the support phase's G-code
    gcode: String,
    /// where the wall margin is least
    worst_tip: String,
    /// `check`'s support_overhang measures: from the G-code alone, and against the model's
    /// wall, worst overhang in degrees, and their findings (without, with the model)
    check_overhang_deg: f64,
    check_model_overhang_deg: f64,
    overhang_findings: (usize, usize),
}

/// The support phase of `spec` on `profile`, measured.
fn measure(spec: &PipeSpec, profile: &Profile) -> Measured {
    let part = placed(spec);
    let skeleton =
        pipeslice::skeleton::extract(&part, &Default::default(), &mut |_, _| {}).unwrap();
    let model = pipeslice::pipeline::fit_model(&part, &skeleton, 0.005).unwrap();
    let params = SliceParams::from_profile(profile);
    let mut toolpath = plan(&model, &params).unwrap();
    toolpath.axial.clear();
    let short_of_top = toolpath
        .warnings
        .iter()
        .any(|w| w.contains("tilted layers end"));
    let (program, _) = build_program(&toolpath, &part.mesh, profile).unwrap();
    let kin = Kinematics::from_config(&profile.kinematics);
    let lift = Vector3::new(0.0, 0.0, toolpath.standoff);
    let back = part.to_part.inverse();
    let fil = profile.filament_area();
    let bead = toolpath.support_bead_width;
    let mut m = Measured {
        t_min: f64::INFINITY,
        wall_margin_min: f64::INFINITY,
        ..Measured::default()
    };
    // the plane of the layer below (origin, normal): the table first
    let mut below = (Point3::new(0.0, 0.0, -toolpath.standoff), Vector3::z());
    let mut current: Option<(Point3<f64>, Vector3<f64>)> = None;
    let mut current_tilted = false;
    let mut last_planar = true;
    let mut first_tilted: Option<(f64, f64)> = None;
    let mut in_first_tilted = false;
    let mut last_layer_tips: Vec<Point3<f64>> = Vec::new();
    let mut pos = None;
    let mut in_support = false;
    for item in &program.items {
        match item {
            Item::Mark(Mark::Phase(p)) => in_support = *p == Phase::Support,
            Item::Mark(Mark::SupportLayer { tilted, .. }) => {
                if let Some(cur) = current.take() {
                    below = cur;
                }
                let tilted = tilted.is_some();
                in_first_tilted = tilted && last_planar;
                if tilted {
                    m.tilted += 1;
                } else {
                    m.planar += 1;
                }
                last_planar = !tilted;
                current_tilted = tilted;
                last_layer_tips.clear();
            }
            Item::Move(mv) => {
                let from = pos.replace(mv.to);
                if !in_support || mv.kind != MoveKind::Support {
                    continue;
                }
                let Some(from) = from else { continue };
                let (a, c) = (mv.to.a, mv.to.c);
                assert_eq!((from.a, from.c), (a, c), "A/C turn inside a support layer");
                m.a_max = m.a_max.max(a.abs());
                let tip = |x: &pipeslice::kinematics::Axes| {
                    kin.inverse(&Point3::new(x.x, x.y, x.z), a, c) - lift
                };
                let (p0, p1) = (tip(&from), tip(&mv.to));
                let n = kin.inverse_dir(&Vector3::z(), a, c);
                if !current_tilted {
                    assert!(
                        (n - Vector3::z()).norm() < 1e-12,
                        "a planar layer off A = C = 0"
                    );
                }
                let cur = *current.get_or_insert((p1, n));
                assert!(
                    (p1 - cur.0).dot(&cur.1).abs() < 1e-9,
                    "a support tip off its layer's plane"
                );
                let thick = |p: &Point3<f64>| (p - below.0).dot(&below.1) / n.dot(&below.1);
                let (t0, t1) = (thick(&p0), thick(&p1));
                for t in [t0, t1] {
                    m.t_min = m.t_min.min(t);
                    m.t_max = m.t_max.max(t);
                    if in_first_tilted {
                        let r = first_tilted.get_or_insert((t, t));
                        *r = (r.0.min(t), r.1.max(t));
                    }
                }
                let len = (p1 - p0).norm();
                if len > 1e-6 {
                    m.moves += 1;
                    let want = len * bead_area(bead, 0.5 * (t0 + t1)) / fil;
                    m.e_err_max = m.e_err_max.max((mv.e / want - 1.0).abs());
                }
                last_layer_tips.push(p1);
                // against the exact geometry, in the fixture's own frame
                let q = back * p1;
                let depth = toolpath.support_depth;
                let inside_outer = -spec.signed_distance_outer(&q) - depth;
                let inside_bore = spec.signed_distance_bore(&q);
                if inside_outer.min(inside_bore) < -0.01 {
                    m.outside_tips += 1;
                }
                if inside_outer.min(inside_bore) < m.wall_margin_min {
                    m.wall_margin_min = inside_outer.min(inside_bore);
                    m.worst_tip = format!(
                        "{} layer {}, tip {p1:?} (outer {inside_outer:.3}, bore {inside_bore:.3})",
                        if current_tilted { "tilted" } else { "planar" },
                        m.planar + m.tilted - 1
                    );
                }
                if p1.z > 0.0 {
                    let (s, _) = spec.project(&q);
                    let t = spec.centreline.tangent(s);
                    let nb = back.transform_vector(&n);
                    let ang = nb.dot(&t).clamp(-1.0, 1.0).acos().to_degrees();
                    m.worst_overhang_deg = m.worst_overhang_deg.max(ang);
                }
            }
            _ => {}
        }
    }
    m.first_tilted_on_planar = first_tilted;
    m.short_of_top = short_of_top;
    // the last layer on the top end face (in the fixture's frame)
    let l = spec.centreline.length();
    let (ct, tt) = (spec.centreline.point(l), spec.centreline.tangent(l));
    m.top_gap = last_layer_tips
        .iter()
        .map(|p| ((back * p) - ct).dot(&tt).abs())
        .fold(0.0, f64::max);
    let mut text = Vec::new();
    pipeslice::gcode::write_gcode(&mut text, &program, profile, &[]).unwrap();
    let report = pipeslice::check::check(std::str::from_utf8(&text).unwrap(), profile, None);
    let oh = report.support_overhang.as_ref().unwrap();
    m.check_overhang_deg = oh.worst_deg;
    let model = pipeslice::pipeline::table_frame_mesh(&part.mesh, toolpath.standoff);
    let opts = pipeslice::check::CheckOptions {
        collisions: false,
        ..Default::default()
    };
    let with_model = pipeslice::check::check_with(
        std::str::from_utf8(&text).unwrap(),
        profile,
        Some(&model),
        &opts,
    );
    let mo = with_model.support_overhang.as_ref().unwrap();
    m.check_model_overhang_deg = mo.model_worst_deg.unwrap();
    let count =
        |r: &pipeslice::check::CheckReport| r.counts.get("support_overhang").copied().unwrap_or(0);
    m.overhang_findings = (count(&report), count(&with_model));
    m.support_time_s = report.stats.support_time_s;
    m.collisions = report.counts.get("collision").copied().unwrap_or(0)
        + report.counts.get("support_gap").copied().unwrap_or(0)
        + report.counts.get("table_collision").copied().unwrap_or(0)
        + report.counts.get("limit").copied().unwrap_or(0);
    m.gcode = String::from_utf8(text).unwrap();
    m
}

/// Every bent fixture's support, on both profiles, measured against the exact geometry.
#[test]
fn the_support_of_every_bent_fixture_is_true() {
    for profile_name in ["default", "wide-trunnion"] {
        let profile = profile_of(profile_name);
        let hs = profile.process.support_layer_height;
        let overhang = profile.process.support_overhang;
        for spec in bent_fixtures() {
            let m = measure(&spec, &profile);
            eprintln!(
                "{:>13} {profile_name:>13}: {} planar + {} tilted layers, thickness {:.3}…{:.3} mm, \
                 worst overhang {:.1}°, A up to {:.1}°, wall margin {:.3} mm ({} tips beyond 0.01 mm), E err {:.2e}, \
                 first tilted on planar {:?}, top gap {:.4} mm (short of it: {}), support {:.0} s, {} collisions; check's overhang {:.2}° (model {:.2}°, findings {:?}); least margin at {}",
                spec.name,
                m.planar,
                m.tilted,
                m.t_min,
                m.t_max,
                m.worst_overhang_deg,
                m.a_max,
                m.wall_margin_min,
                m.outside_tips,
                m.e_err_max,
                m.first_tilted_on_planar,
                m.top_gap,
                m.short_of_top,
                m.support_time_s,
                m.collisions,
                m.check_overhang_deg,
                m.check_model_overhang_deg,
                m.overhang_findings,
                m.worst_tip
            );
            let name = &spec.name;
            assert!(m.moves > 1000, "{name}: {} support moves", m.moves);
            // inside the support wall: the tip is half a bead inside its boundary in the layer's
            // plane (sectioned half a layer below the tip, so on a leaning planar wall up to
            // half a layer × tan(lean) less at the tip's height); every tip, no exception (the
            // offsetting's spikes are dropped: slicing::drop_spikes)
            assert!(
                m.wall_margin_min > 0.0,
                "{name}: a support tip {:.3} mm outside the support wall: {}",
                -m.wall_margin_min,
                m.worst_tip
            );
            assert_eq!(
                m.outside_tips, 0,
                "{name}: support tips outside the support wall"
            );
            assert!(
                m.t_min >= SUPPORT_BAND[0] * hs - 1e-6 && m.t_max <= SUPPORT_BAND[1] * hs + 1e-6,
                "{name}: thickness {:.4}…{:.4} mm outside the band",
                m.t_min,
                m.t_max
            );
            // the exact tangent differs from the fitted skeleton's by a fraction of a degree
            assert!(
                m.worst_overhang_deg <= overhang + 0.5,
                "{name}: the wall overhangs a layer by {:.2}°",
                m.worst_overhang_deg
            );
            assert!(
                m.e_err_max < 1e-9,
                "{name}: E off the local bead by {:.2e}",
                m.e_err_max
            );
            // check's support_overhang: no finding, by either measure, and both measures agree
            // with the exact geometry's worst overhang (the G-code's from the beads' offsets,
            // within 2°; the model's from its faceted wall's normals, within 1°)
            assert_eq!(
                m.overhang_findings,
                (0, 0),
                "{name}: support_overhang findings (G-code, with the model)"
            );
            assert!(
                (m.check_overhang_deg - m.worst_overhang_deg).abs() <= 2.0,
                "{name}: check measures {:.2}° from the G-code, the exact overhang is {:.2}°",
                m.check_overhang_deg,
                m.worst_overhang_deg
            );
            assert!(
                (m.check_model_overhang_deg - m.worst_overhang_deg).abs() <= 1.0,
                "{name}: check measures {:.2}° against the model, the exact overhang is {:.2}°",
                m.check_model_overhang_deg,
                m.worst_overhang_deg
            );
            assert_eq!(
                m.collisions, 0,
                "{name}: the support phase collides, leaves the limits or has a support_gap"
            );
            if name == "elbow90" && profile_name == "default" {
                // `check` sees a tilted layer taken out: the next one lies in the air
                let text = &m.gcode;
                let starts: Vec<usize> = text
                    .match_indices(";LAYER:support")
                    .map(|(i, _)| i)
                    .collect();
                let k = starts
                    .iter()
                    .position(|&i| text[i..].lines().next().unwrap().ends_with("tilted"))
                    .unwrap()
                    + 100;
                let cut = format!("{}{}", &text[..starts[k]], &text[starts[k + 1]..]);
                let report = pipeslice::check::check(&cut, &profile, None);
                let gaps = report.counts.get("support_gap").copied().unwrap_or(0);
                assert!(
                    gaps > 100,
                    "{name}: {gaps} support_gap findings without layer {k}"
                );
                let f = report
                    .violations
                    .iter()
                    .find(|f| f.kind == pipeslice::check::FindingKind::SupportGap)
                    .unwrap();
                assert!(f.message.contains("laid into the air"), "{}", f.message);
            }
            // the exact tangent's largest angle from +Z decides whether tilted layers are due
            let l = spec.centreline.length();
            let steepest = (0..=1000)
                .map(|i| {
                    let t = spec.centreline.tangent(l * i as f64 / 1000.0);
                    t.z.clamp(-1.0, 1.0).acos().to_degrees()
                })
                .fold(0.0, f64::max);
            let bends_far = steepest > overhang - pipeslice::slicing::SUPPORT_RAMP_MARGIN_DEG;
            if bends_far {
                assert!(m.tilted > 0, "{name}: no tilted layers");
                let (lo, hi) = m.first_tilted_on_planar.unwrap();
                assert!(
                    lo >= SUPPORT_BAND[0] * hs - 1e-6 && hi <= SUPPORT_BAND[1] * hs + 1e-6,
                    "{name}: the first tilted layer does not rest on the last planar one ({lo:.3}…{hi:.3} mm)"
                );
                // the last layer lies on the top end face, where the layers have caught up
                // the last layer lies on the top end face where the layers have caught up with
                // its normal; else (warned) the sliver left is thinner than the band's top
                let gap = if m.short_of_top {
                    SUPPORT_BAND[1] * hs
                } else {
                    0.02
                };
                assert!(
                    m.top_gap < gap,
                    "{name}: the last layer is {:.3} mm off the top end face",
                    m.top_gap
                );
            } else {
                assert_eq!(m.tilted, 0, "{name}: gentle bends stay planar");
            }
        }
    }
}

/// `check`'s support_overhang fires where the wall overhangs too far: the planar support of
/// `s_bend30` (its wall leans 30° off +Z) checked with `support_overhang` = 20°, by both
/// measures; and the same support with 20 of its layers drifting sideways by 0.3 mm a layer
/// (56° at 0.2 mm layers, past the default's 45°), by the G-code measure, in those layers only,
/// while a drift of 0.1 mm a layer (27°) stays clean.
#[test]
fn check_finds_a_support_wall_that_overhangs_too_far() {
    let profile = profile_of("default");
    let spec = bent_fixtures()
        .into_iter()
        .find(|s| s.name == "s_bend30")
        .unwrap();
    let m = measure(&spec, &profile);
    let part = placed(&spec);
    let model = pipeslice::pipeline::table_frame_mesh(&part.mesh, profile.process.standoff);
    let opts = pipeslice::check::CheckOptions {
        collisions: false,
        ..Default::default()
    };
    let count =
        |r: &pipeslice::check::CheckReport| r.counts.get("support_overhang").copied().unwrap_or(0);
    let messages = |r: &pipeslice::check::CheckReport| -> Vec<String> {
        r.violations
            .iter()
            .filter(|f| f.kind == pipeslice::check::FindingKind::SupportOverhang)
            .map(|f| f.message.clone())
            .collect()
    };
    // a profile whose limit the planar wall exceeds
    let mut strict = profile.clone();
    strict.process.support_overhang = 20.0;
    let r = pipeslice::check::check_with(&m.gcode, &strict, Some(&model), &opts);
    let o = r.support_overhang.as_ref().unwrap();
    eprintln!(
        "s_bend30 at support_overhang 20°: {} findings, worst {:.2}° (G-code), {:.2}° (model)",
        count(&r),
        o.worst_deg,
        o.model_worst_deg.unwrap()
    );
    let msgs = messages(&r);
    assert!(
        msgs.iter()
            .any(|m| m.contains("out beyond the wall's bead")),
        "no G-code finding at 20°"
    );
    assert!(msgs.iter().all(|m| m.contains("process.support_overhang")));
    // without the model, only the G-code measure's (the list keeps the first 200 of a kind)
    let alone = pipeslice::check::check_with(&m.gcode, &strict, None, &opts);
    assert!(
        count(&alone) > 0 && count(&r) > count(&alone),
        "no model finding at 20° ({} with the model, {} without)",
        count(&r),
        count(&alone)
    );
    assert!((o.worst_deg - 30.0).abs() < 2.0 && (o.model_worst_deg.unwrap() - 30.0).abs() < 1.0);
    // layers 200..220 drift sideways by `step` a layer (and stay shifted above)
    let drift = |step: f64| -> String {
        let mut layer: Option<usize> = None;
        let mut out = String::with_capacity(m.gcode.len());
        for line in m.gcode.lines() {
            if let Some(rest) = line.strip_prefix(";LAYER:support ") {
                layer = rest.split_whitespace().next().and_then(|v| v.parse().ok());
            } else if line.starts_with(";PHASE:") && !line.ends_with("support") {
                layer = None;
            }
            let shift = layer.map_or(0.0, |l| (l.clamp(200, 220) - 200) as f64 * step);
            if shift > 0.0 && (line.starts_with("G1 ") || line.starts_with("G0 ")) {
                let words: Vec<String> = line
                    .split_whitespace()
                    .map(|w| match w.strip_prefix('X') {
                        Some(v) => format!("X{:.3}", v.parse::<f64>().unwrap() + shift),
                        None => w.to_string(),
                    })
                    .collect();
                out.push_str(&words.join(" "));
            } else {
                out.push_str(line);
            }
            out.push('\n');
        }
        out
    };
    let r = pipeslice::check::check_with(&drift(0.1), &profile, None, &opts);
    assert_eq!(
        count(&r),
        0,
        "a drift of 0.1 mm a layer: {:?}",
        messages(&r)
    );
    let text = drift(0.3);
    let r = pipeslice::check::check_with(&text, &profile, None, &opts);
    let o = r.support_overhang.as_ref().unwrap();
    eprintln!(
        "s_bend30 drifting 0.3 mm a layer: {} findings, worst {:.2}°",
        count(&r),
        o.worst_deg
    );
    assert!(count(&r) > 20, "{} findings", count(&r));
    let lines: Vec<&str> = text.lines().collect();
    for f in r
        .violations
        .iter()
        .filter(|f| f.kind == pipeslice::check::FindingKind::SupportOverhang)
    {
        let layer = lines[..f.line]
            .iter()
            .rev()
            .find_map(|l| l.strip_prefix(";LAYER:support "))
            .and_then(|r| r.split_whitespace().next())
            .and_then(|v| v.parse::<usize>().ok())
            .unwrap();
        assert!(
            (201..=220).contains(&layer),
            "a finding in layer {layer}: {}",
            f.message
        );
    }
    // the wall leans atan(0.3 / 0.2) = 56° off +Z plus the bend's own lean on one side
    assert!(o.worst_deg > 56.0 - 2.0, "worst {:.2}°", o.worst_deg);
}

/// `SlicingError::SupportTooTight` from a mesh (issue 10): no shipped bent fixture triggers it
/// on either profile, at any `support_overhang` from 5° to 80° (their bends are at least 5
/// outer radii: the layers, turning up to atan(0.45·h/ρ) a layer, keep up with a bend radius
/// of about ρ/0.45, ρ the section's reach), so the fixtures' 16/12 mm pipe is bent on a radius
/// of 12 mm here, meshed as the fixtures are and taken through the whole front end (mesh,
/// skeleton, fitted model): with 20° allowed the tilted layers lag the tangent past it.
#[test]
fn a_bend_too_tight_for_the_support_layers_is_refused_from_its_mesh() {
    use pipeslice::slicing::SlicingError;
    use pipeslice_testkit::Piece;
    let mut spec = bent_fixtures()
        .into_iter()
        .find(|s| s.name == "bend60")
        .unwrap();
    spec.name = "tight90".to_string();
    spec.centreline.pieces = vec![
        Piece::Line { length: 8.0 },
        Piece::Arc {
            radius: 12.0,
            angle_rad: std::f64::consts::FRAC_PI_2,
            toward_rad: 0.0,
        },
        Piece::Line { length: 8.0 },
    ];
    let part = placed(&spec);
    let skeleton =
        pipeslice::skeleton::extract(&part, &Default::default(), &mut |_, _| {}).unwrap();
    let model = pipeslice::pipeline::fit_model(&part, &skeleton, 0.005).unwrap();
    let mut profile = profile_of("default");
    profile.process.support_overhang = 20.0;
    let params = SliceParams::from_profile(&profile);
    let e = match plan(&model, &params) {
        Err(e) => e,
        Ok(t) => panic!(
            "tight90 at 20°: planned, {} tilted layers",
            t.support.iter().filter(|l| l.is_tilted()).count()
        ),
    };
    eprintln!("tight90: {e}");
    let SlicingError::SupportTooTight {
        s_to_mm,
        lag_deg,
        needed_radius_mm,
        ..
    } = &e
    else {
        panic!("tight90 at 20°: {e}");
    };
    assert!(*lag_deg > 20.0, "{lag_deg}");
    // refused inside the arc (or just past it), asking for a wider bend
    let arc_end = 8.0 + 12.0 * std::f64::consts::FRAC_PI_2;
    assert!(*s_to_mm > 8.0 && *s_to_mm < arc_end + 8.0, "{s_to_mm}");
    assert!(*needed_radius_mm > 12.0, "{needed_radius_mm}");
    assert!(e.to_string().contains("support_overhang"), "{e}");
    // the default's 45° is refused too, or printed within it; either way never silently worse
    profile.process.support_overhang = 45.0;
    if let Ok(tp) = plan(&model, &SliceParams::from_profile(&profile)) {
        assert!(tp.support.iter().any(|l| l.is_tilted()));
    }
}
