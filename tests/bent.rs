//! Bent pipes with simultaneous A/C: every bent fixture × profile either prints clean and true or
//! is refused, where the physics says so, with the region and the reason. Printed programs are
//! measured move by move against the exact geometry, inside moves too (replayed as Marlin
//! interpolates X Y Z A C linearly together): the tip on its layer surface (lifted by the tilted
//! flat's drop), the lean no more than 1° beyond the least the A range forces, the tip's speed
//! over the part, E per part-frame length, and C travel.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pipeslice::fixtures::{bent_fixtures, PipeSpec};
use pipeslice::kinematics::{program::bead_area, Kinematics};
use pipeslice::profile::Profile;

#[derive(Debug, Default)]
struct Measured {
    moves: usize,
    tip_dev_max: f64,
    excess_lean: Vec<f64>,
    speed_ok_mm: f64,
    speed_total_mm: f64,
    speed_err_max: f64,
    e_err_max: f64,
    c_travel_deg: f64,
    c_range: (f64, f64),
    layers: usize,
    final_c: f64,
    /// largest (C turn between two paths) − (C change along the path before), degrees
    worst_return_excess_deg: f64,
    /// largest C turned between the paths of one layer, degrees
    worst_layer_sweep_deg: f64,
}

/// Slices `stl` with the profile file into `out`, quietly: (exit code, stderr).
fn slice_quietly(
    stl: &std::path::Path,
    profile: &std::path::Path,
    out: &std::path::Path,
) -> (i32, String) {
    let (code, _, err) = run(&[
        stl.to_str().unwrap(),
        "--profile",
        profile.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    (code, err)
}

fn profile_of(name: &str) -> Profile {
    let path = root().join("profiles").join(format!("{name}.toml"));
    Profile::from_toml_str(&read(&path), name).unwrap()
}

fn measure(spec: &PipeSpec, profile: &Profile, text: &str) -> Measured {
    let kin = Kinematics::from_config(&profile.kinematics);
    let lift = Vector3::new(0.0, 0.0, profile.process.standoff);
    // the slicer's part frame → the fixture's own frame
    let placed = placed(spec);
    let back = placed.to_part.inverse();
    let h = profile.process.layer_height;
    let e_per_mm = bead_area(profile.process.path_width, h) / profile.filament_area();
    let side_max = if profile.process.tilt >= 0.0 {
        profile.limits.a[1]
    } else {
        -profile.limits.a[0]
    };
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let mf = profile.machine.max_feed;
    let v_axial = profile.speed.axial;
    let mut m = Measured {
        c_range: (f64::INFINITY, f64::NEG_INFINITY),
        ..Measured::default()
    };
    // depth of the current axial layer, from its ;LAYER comment
    let mut depth_at: Vec<(usize, f64)> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if let Some(rest) = l.strip_prefix(";LAYER:axial ") {
            let d = rest.split("depth=").nth(1).unwrap();
            let d: f64 = d.split_whitespace().next().unwrap().parse().unwrap();
            depth_at.push((i + 1, d));
        }
    }
    m.layers = depth_at.len();
    let moves = replay(text);
    // the F in force at each line (modal)
    let mut feed_at = vec![0.0f64; text.lines().count() + 2];
    let mut f = 0.0;
    for (i, l) in text.lines().enumerate() {
        if !l.starts_with(';') {
            for w in l.split(';').next().unwrap().split_whitespace() {
                if let Some(v) = w.strip_prefix('F') {
                    f = v.parse().unwrap();
                }
            }
        }
        feed_at[i + 1] = f;
    }
    // per path (in print order): layer, C at its first and last extruding move
    let mut paths: Vec<((usize, usize), f64, f64)> = Vec::new();
    for mv in moves.iter().filter(|mv| mv.phase == "axial" && mv.e > 0.0) {
        let Some(kj) = mv.path else { continue };
        match paths.last_mut() {
            Some(last) if last.0 == kj => last.2 = mv.to.c,
            _ => paths.push((kj, mv.from.c, mv.to.c)),
        }
    }
    for w in paths.windows(2) {
        if w[0].0 .0 == w[1].0 .0 {
            let along = (w[0].2 - w[0].1).abs();
            let back = (w[1].1 - w[0].2).abs();
            m.worst_return_excess_deg = m.worst_return_excess_deg.max(back - along);
        }
    }
    // C turned between the paths of a layer (from one path's end to the next one's start)
    let mut by_layer: std::collections::BTreeMap<usize, f64> = Default::default();
    for w in paths.windows(2) {
        if w[0].0 .0 == w[1].0 .0 {
            *by_layer.entry(w[0].0 .0).or_default() += (w[1].1 - w[0].2).abs();
        }
    }
    for v in by_layer.values() {
        m.worst_layer_sweep_deg = m.worst_layer_sweep_deg.max(*v);
    }
    for mv in &moves {
        m.c_range = (m.c_range.0.min(mv.to.c), m.c_range.1.max(mv.to.c));
        m.c_travel_deg += (mv.to.c - mv.from.c).abs();
        m.final_c = mv.to.c;
        if mv.phase != "axial" || mv.e <= 0.0 {
            continue;
        }
        let (a0, a1) = (mv.from, mv.to);
        let same_xyz = (a0.x, a0.y, a0.z) == (a1.x, a1.y, a1.z);
        if same_xyz {
            continue; // un-retraction
        }
        m.moves += 1;
        let depth = depth_at
            .iter()
            .rev()
            .find(|(l, _)| *l < mv.line)
            .map(|d| d.1)
            .unwrap();
        let part = |t: f64| {
            let lerp = |u: f64, v: f64| u + (v - u) * t;
            let mpt = Point3::new(lerp(a0.x, a1.x), lerp(a0.y, a1.y), lerp(a0.z, a1.z));
            let (a, c) = (lerp(a0.a, a1.a), lerp(a0.c, a1.c));
            let p = kin.inverse(&mpt, a, c) - lift;
            let axis = kin.inverse_dir(&Vector3::z(), a, c);
            (back * p, back.transform_vector(&axis))
        };
        let (p0, _) = part(0.0);
        let (p1, _) = part(1.0);
        let part_len = (p1 - p0).norm();
        for k in 0..=4 {
            let (p, axis) = part(k as f64 / 4.0);
            let n = outward_normal(spec, &p);
            let lean = axis.dot(&n).clamp(-1.0, 1.0).acos();
            let forced = (n.z.clamp(-1.0, 1.0).acos().to_degrees() - side_max).max(0.0);
            m.excess_lean.push(lean.to_degrees() - forced);
            // on the layer surface, lifted along the normal by the tilted flat's drop
            let want = flat_r * lean.sin();
            let d = -(spec.signed_distance_outer(&p) + depth);
            m.tip_dev_max = m.tip_dev_max.max((d + want).abs());
        }
        // speed over the part as Marlin runs the move: F for X/Y/Z, each axis within its limit
        let d = [
            a1.x - a0.x,
            a1.y - a0.y,
            a1.z - a0.z,
            a1.a - a0.a,
            a1.c - a0.c,
            mv.e,
        ];
        let xyz = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let fmm = feed_at[mv.line] / 60.0;
        let t_feed = xyz / fmm;
        let mut t = t_feed;
        let mut limited = false;
        for (di, lim) in d.iter().zip(mf) {
            let ti = di.abs() / lim;
            if ti > t * 1.002 {
                limited = true;
            }
            t = t.max(ti);
        }
        let v = part_len / t;
        m.speed_total_mm += part_len;
        let err = (v / v_axial - 1.0).abs();
        if err <= 0.05 {
            m.speed_ok_mm += part_len;
        } else {
            // slower than asked only where an axis' own limit binds, and then planned so (the
            // firmware does not clamp the feed further)
            assert!(
                v < v_axial && !limited,
                "line {}: tip speed {v:.2} mm/s, F {} (limited by an axis: {limited})",
                mv.line,
                feed_at[mv.line]
            );
        }
        m.speed_err_max = m.speed_err_max.max(if v > v_axial { err } else { 0.0 });
        m.e_err_max = m.e_err_max.max((mv.e / (part_len * e_per_mm) - 1.0).abs());
    }
    m
}

fn p99(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    (v[(n * 99 / 100).min(n - 1)], v[n - 1])
}

/// (fixture, profile, prints): which bent fixture prints on which profile. The default's A
/// stops at 90°, so the inner side of a bend turns its normal past the A range by the bend
/// angle; the head tolerates 22° of lean (its 0.8 mm flat's edge dropping 3/4 of a layer).
const EXPECTED: &[(&str, &str, bool)] = &[
    ("bend60", "default", false),
    ("ellipse45", "default", false),
    ("s_bend30", "default", false),
    ("helix", "default", false),
    ("multi_segment", "default", true),
    ("elbow45", "default", false),
    ("elbow90", "default", false),
    ("bend60", "wide-trunnion", true),
    ("ellipse45", "wide-trunnion", true),
    ("s_bend30", "wide-trunnion", true),
    ("helix", "wide-trunnion", true),
    ("multi_segment", "wide-trunnion", true),
    ("elbow45", "wide-trunnion", true),
    ("elbow90", "wide-trunnion", false),
];

#[test]
fn bent_fixtures_print_true_or_are_refused_with_the_region() {
    let dir = tmpdir("bent");
    let specs = bent_fixtures();
    let mut report = String::new();
    for (name, prof, prints) in EXPECTED {
        let spec = specs.iter().find(|s| s.name == *name).unwrap();
        let stl = write_stl(&dir, name, &spec.triangles());
        let profile_path = root().join("profiles").join(format!("{prof}.toml"));
        let out = dir.join(format!("{name}-{prof}.gcode"));
        let (code, err) = slice_quietly(&stl, &profile_path, &out);
        if !prints {
            assert_eq!(code, 1, "{name} on {prof} should be refused: {err}");
            let first = err.lines().next().unwrap();
            assert!(
                first.starts_with("error: part of the pipe cannot be reached: from ")
                    && first.contains("mm along the skeleton, at section angles")
                    && first.contains("the A range must reach"),
                "{name} on {prof}: {first}"
            );
            assert!(!out.exists());
            report.push_str(&format!("{name} / {prof}: refused: {first}\n"));
            continue;
        }
        assert_eq!(code, 0, "{name} on {prof}: {err}");
        let profile = profile_of(prof);
        let text = read(&out);
        let mut m = measure(spec, &profile, &text);
        let (lean99, lean_max) = p99(&mut m.excess_lean);
        let share = m.speed_ok_mm / m.speed_total_mm;
        report.push_str(&format!(
            "{name} / {prof}: printed, {} axial moves, tip dev max {:.4} mm, excess lean p99 {:.3}° max {:.3}°, \
             speed ok {:.1}% of length (fast by ≤ {:.2}%), E err max {:.2}%, C {:.0}…{:.0}° travel {:.0}° ({:.1} turns/layer), final C {:.0}\n",
            m.moves,
            m.tip_dev_max,
            lean99,
            lean_max,
            100.0 * share,
            100.0 * m.speed_err_max,
            100.0 * m.e_err_max,
            m.c_range.0,
            m.c_range.1,
            m.c_travel_deg,
            m.c_travel_deg / 360.0 / m.layers as f64,
            m.final_c
        ));
        // the skeleton fit (≤ 0.007 mm on the paper fixtures) plus the 0.01 mm inside moves
        assert!(
            m.tip_dev_max < 0.02,
            "{name}/{prof}: tip {:.4}",
            m.tip_dev_max
        );
        assert!(lean_max <= 1.0, "{name}/{prof}: excess lean {lean_max:.3}°");
        assert!(m.e_err_max <= 0.05, "{name}/{prof}: E {:.3}", m.e_err_max);
        assert!(m.speed_err_max <= 0.05, "{name}/{prof}: speed");
        // every move is at speed.axial ±5 % or planned slower where an axis' own limit binds
        // (asserted move by move in `measure`); the share at speed is reported
        // C never spins: between two paths it turns by no more than the last path turned along
        // itself plus a few path spacings, and by about one turn per layer in all (the rest of
        // the C travel is along the paths, following the normal); at the end C goes back to
        // the nearest whole turn
        assert!(
            m.worst_return_excess_deg <= 15.0,
            "{name}/{prof}: a C turn between paths exceeds the last path's own C change by {:.1}°",
            m.worst_return_excess_deg
        );
        assert!(
            m.worst_layer_sweep_deg <= 370.0,
            "{name}/{prof}: C turns {:.1}° between the paths of a layer",
            m.worst_layer_sweep_deg
        );
        assert!((m.final_c / 360.0 - (m.final_c / 360.0).round()).abs() < 1e-6);
        assert!(
            m.final_c.abs() <= 360.0 * 2.0,
            "{name}/{prof}: ends at C {}",
            m.final_c
        );
        // and the check, with the model, finds nothing
        let (code, out_c, err_c) = run(&[
            "check",
            out.to_str().unwrap(),
            "--profile",
            profile_path.to_str().unwrap(),
            "--model",
            stl.to_str().unwrap(),
        ]);
        assert_eq!(
            code,
            0,
            "{name}/{prof}: {}{err_c}",
            String::from_utf8_lossy(&out_c)
        );
    }
    // the figures, for the record (cargo test -- --nocapture)
    use std::io::Write;
    let _ = std::io::stderr().write_all(report.as_bytes());
}

/// `limits.c` (issue 11, item 3): with c = [-180, 180] every path is put in the whole turn that
/// fits it, so the straight fixture slices with every C inside (it was refused as "beyond by
/// 179.2°" though its paths need 359.2° of the 360°); a range narrower than a path's own C
/// sweep is refused naming the path and the shortfall.
#[test]
fn c_limits_are_met_by_whole_turns() {
    let dir = tmpdir("climits");
    let base = read(&root().join("profiles").join("default.toml"));
    let with_c = |c: &str| {
        let text = base.replacen("\n[process]", &format!("c = {c}\n\n[process]"), 1);
        assert!(text.contains(&format!("c = {c}")));
        text
    };
    let p1 = dir.join("c180.toml");
    std::fs::write(&p1, with_c("[-180.0, 180.0]")).unwrap();
    let out = dir.join("straight.gcode");
    let (code, err) = slice_quietly(&fixture_path("straight"), &p1, &out);
    assert_eq!(code, 0, "{err}");
    let moves = replay(&read(&out));
    let (lo, hi) = moves
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, m| {
            (a.0.min(m.to.c), a.1.max(m.to.c))
        });
    assert!(lo >= -180.0 && hi <= 180.0, "C {lo}…{hi}");
    assert!(hi - lo > 350.0, "the paths go all round: C {lo}…{hi}");
    // the bent multi-segment pipe turns C along its paths: it fits too
    let spec = bent_fixtures()
        .into_iter()
        .find(|s| s.name == "multi_segment")
        .unwrap();
    let stl = write_stl(&dir, "multi_segment", &spec.triangles());
    let (code, err) = slice_quietly(&stl, &p1, &out);
    assert_eq!(code, 0, "{err}");
    for m in replay(&read(&out)) {
        assert!(
            m.to.c >= -180.0 && m.to.c <= 180.0,
            "line {}: C {}",
            m.line,
            m.to.c
        );
    }
    // a C range of 10° cannot hold a path of a bend whose C changes along it by more
    let p2 = dir.join("c10.toml");
    std::fs::write(&p2, with_c("[-5.0, 5.0]")).unwrap();
    let (code, err) = slice_quietly(&stl, &p2, &out);
    assert_eq!(code, 1);
    let first = err.lines().next().unwrap();
    assert!(
        first.starts_with("error: path ")
            && first.contains("fits limits.c = [-5, 5] in no whole turn (it overshoots them by"),
        "{first}"
    );
}
