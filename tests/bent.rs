//! Bent pipes with simultaneous A/C: every bent fixture × profile either prints clean and true or
//! is refused, where the physics says so, with the region and the reason. Printed programs are
//! measured move by move against the exact geometry, inside moves too (replayed as Marlin
//! interpolates X Y Z A C linearly together): the tip on its layer surface (lifted by the tilted
//! flat's drop), the lean no more than 1° beyond the least the A range forces, the tip's speed
//! over the part, E per part-frame length, and C travel.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pipeslice::kinematics::{program::bead_area, Kinematics};
use pipeslice::profile::Profile;
use pipeslice_testkit::{bent_fixtures, PipeSpec};

#[derive(Debug, Default)]
struct Measured {
    moves: usize,
    tip_dev_max: f64,
    /// lean beyond the least the A range forces, at every quarter of every move of the paths
    /// oriented on the least lean
    excess_lean: Vec<f64>,
    /// the same on the paths the planner re-oriented around a collision (`;AVOID`): deliberate
    avoid_excess_lean: Vec<f64>,
    /// on those, the largest lean inside a move beyond the larger of its two ends' (what the
    /// firmware's interpolation adds to the chosen orientations), degrees
    avoid_interp_max: f64,
    avoided_paths: usize,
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
    // the paths the planner re-oriented around a collision: `;AVOID` after their `;PATH`
    let mut avoided: std::collections::BTreeSet<(usize, usize)> = Default::default();
    let mut last_path = None;
    for l in text.lines() {
        if let Some(p) = l.strip_prefix(";PATH:") {
            let mut it = p.split_whitespace();
            let k: usize = it.next().unwrap().parse().unwrap();
            let j: usize = it.next().unwrap().parse().unwrap();
            last_path = Some((k, j));
        } else if l.starts_with(";AVOID:") {
            avoided.insert(last_path.unwrap());
        }
    }
    m.avoided_paths = avoided.len();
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
        let deliberate = mv.path.is_some_and(|kj| avoided.contains(&kj));
        let mut leans = [0.0f64; 5];
        for (k, lean_k) in leans.iter_mut().enumerate() {
            let (p, axis) = part(k as f64 / 4.0);
            let n = outward_normal(spec, &p);
            let lean = axis.dot(&n).clamp(-1.0, 1.0).acos();
            *lean_k = lean.to_degrees();
            let forced = (n.z.clamp(-1.0, 1.0).acos().to_degrees() - side_max).max(0.0);
            if deliberate {
                m.avoid_excess_lean.push(lean.to_degrees() - forced);
            } else {
                m.excess_lean.push(lean.to_degrees() - forced);
            }
            // on the layer surface, lifted along the normal by the tilted flat's drop
            let want = flat_r * lean.sin();
            let d = -(spec.signed_distance_outer(&p) + depth);
            m.tip_dev_max = m.tip_dev_max.max((d + want).abs());
        }
        if deliberate {
            let ends = leans[0].max(leans[4]);
            for l in &leans[1..4] {
                m.avoid_interp_max = m.avoid_interp_max.max(l - ends);
            }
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

/// Measures a printed program move by move (see the module doc), asserts it true, runs
/// `check --model` on it (clean), and returns the figures as one line.
fn measure_printed(
    spec: &PipeSpec,
    name: &str,
    prof: &str,
    profile: &Profile,
    profile_path: &std::path::Path,
    stl: &std::path::Path,
    out: &std::path::Path,
) -> String {
    let text = read(out);
    let mut m = measure(spec, profile, &text);
    let (lean99, lean_max) = p99(&mut m.excess_lean);
    let share = m.speed_ok_mm / m.speed_total_mm;
    let mut line = format!(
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
    );
    if m.avoided_paths > 0 {
        let (a99, a_max) = p99(&mut m.avoid_excess_lean);
        line.push_str(&format!(
            "    collision avoidance on {} paths: lean beyond the forced minimum p99 {a99:.2}° max \
             {a_max:.2}° (deliberate), inside moves at most {:.3}° beyond the ends' lean\n",
            m.avoided_paths, m.avoid_interp_max
        ));
        // the chosen orientations stay within the head's lean budget, and the firmware's
        // interpolation between them adds no more than 1°
        let budget = profile.head.lean_budget_deg(profile.process.layer_height);
        assert!(
            a_max <= budget + 1.0,
            "{name}/{prof}: avoiding lean {a_max:.2}°"
        );
        assert!(
            m.avoid_interp_max <= 1.0,
            "{name}/{prof}: lean inside moves {:.3}° beyond the ends'",
            m.avoid_interp_max
        );
    }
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
    line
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
        let t0 = std::time::Instant::now();
        let (code, err) = slice_quietly(&stl, &profile_path, &out);
        let secs = t0.elapsed().as_secs_f64();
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
        report.push_str(&format!("[slice {secs:.1} s] "));
        report.push_str(&measure_printed(
            spec,
            name,
            prof,
            &profile,
            &profile_path,
            &stl,
            &out,
        ));
    }
    // the figures, for the record (cargo test -- --nocapture)
    use std::io::Write;
    let _ = std::io::stderr().write_all(report.as_bytes());
}

/// Collision-aware orientation (issue 9, item 2). A 60° bend on R = 3.75 r (the feasibility
/// map's Ø16/Ø12 elbow with 10 mm legs) on the wide trunnion: at the least lean the carriage
/// meets the layers already printed on the inner side, so the planner leans the nozzle around
/// them (`;AVOID` paths); the program is measured like the fixtures and `check --model` finds it
/// clean. With the heater block 2 mm above the tip (`head.nozzle_length = 2`) no orientation
/// within the lean budget is clear: refused with the region, the head part, what it meets and
/// the nozzle length that would clear it, and with that length it prints.
#[test]
fn a_tight_bend_prints_by_leaning_around_the_head() {
    let dir = tmpdir("bent-avoid");
    let spec = pipeslice_testkit::tight60();
    let stl = write_stl(&dir, "tight60", &spec.triangles());
    let prof = "wide-trunnion";
    let profile_path = root().join("profiles").join(format!("{prof}.toml"));
    let out = dir.join("tight60.gcode");
    let (code, err) = slice_quietly(&stl, &profile_path, &out);
    assert_eq!(code, 0, "{err}");
    let text = read(&out);
    assert!(text.contains(";AVOID: "), "no path needed avoiding");
    assert!(text.contains("; collision avoidance: "));
    let line = measure_printed(
        &spec,
        "tight60",
        prof,
        &profile_of(prof),
        &profile_path,
        &stl,
        &out,
    );
    assert!(line.contains("collision avoidance on "), "{line}");
    // the heater block 2 mm above the tip: refused, saying which nozzle length would do
    let base = read(&profile_path);
    let with_length = |l: &str| {
        let t = base.replacen("nozzle_length = 6.0", &format!("nozzle_length = {l}"), 1);
        assert!(t.contains(&format!("nozzle_length = {l}")));
        t
    };
    let short = dir.join("short.toml");
    std::fs::write(&short, with_length("2.0")).unwrap();
    let (code, err) = slice_quietly(&stl, &short, &out);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap();
    assert!(
        first.starts_with("error: part of the pipe cannot be printed clear of the head: from ")
            && first.contains("mm along the skeleton, at section angles")
            && first.contains("in every orientation within the head's lean budget"),
        "{first}"
    );
    let needed: f64 = first
        .split("a nozzle at least ")
        .nth(1)
        .and_then(|r| r.split(" mm long").next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no nozzle length in: {first}"));
    // the length that clears the least-lean orientation: more than the 6 mm with which the
    // planner finds a way by leaning
    assert!(needed > 2.0 && needed < 30.0, "{first}");
    let fixed = dir.join("fixed.toml");
    std::fs::write(&fixed, with_length(&format!("{needed:.1}"))).unwrap();
    let (code, err) = slice_quietly(&stl, &fixed, &out);
    assert_eq!(
        code, 0,
        "with the nozzle length it asked for ({needed} mm): {err}"
    );
    use std::io::Write;
    let _ = std::io::stderr().write_all(format!("{line}short nozzle: {first}\n").as_bytes());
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
