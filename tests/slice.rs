//! End to end: drive the binary on every paper fixture and read the G-code back through the
//! kinematics, against the exact geometry the fixture was generated from: tips on their layer
//! surfaces (lifted by the tilted flat's drop where the nozzle must lean), the nozzle within 1°
//! of the least lean the A range forces at every move end (A and C follow the normal), path
//! spacing, ends, E per part-frame length, support inside its wall.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use pipeslice::kinematics::{program::bead_area, Kinematics};
use pipeslice::profile::Profile;
use pipeslice_testkit::{paper_fixtures, PipeSpec};
use std::collections::BTreeMap;

struct Measured {
    tip_err_max: f64,
    tip_err_line: usize,
    normal_err_max_deg: f64,
    spacing_err_max: f64,
    end_gap_max: f64,
    e_err_max: f64,
    support_violation_max: f64,
    paths: usize,
    layers: usize,
}

fn slice_fixture(spec: &PipeSpec) -> (String, Measured) {
    let profile = Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    // the kinematics work in the table frame; the part frame is the standoff lower
    let lift = Vector3::new(0.0, 0.0, profile.process.standoff);
    // the part frame the slicer chose (canonical rotation about Z) → the fixture's own frame
    let placed = placed(spec);
    let back = placed.to_part.inverse();
    let dir = tmpdir(&spec.name);
    let out = dir.join("part.gcode");
    let (code, _, err) = run(&[
        fixture_path(&spec.name).to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{}: {err}", spec.name);
    let text = read(&out);
    let moves = replay(&text);
    let h = profile.process.layer_height;
    let w = profile.process.path_width;
    let e_per_mm = bead_area(w, h) / profile.filament_area();
    let l = &profile.limits;
    let mut m = Measured {
        tip_err_max: 0.0,
        tip_err_line: 0,
        normal_err_max_deg: 0.0,
        spacing_err_max: 0.0,
        end_gap_max: 0.0,
        e_err_max: 0.0,
        support_violation_max: 0.0,
        paths: 0,
        layers: 0,
    };
    // per path: its part-frame tips
    let mut paths: BTreeMap<(usize, usize), Vec<Point3<f64>>> = BTreeMap::new();
    let total_len = spec.centreline.length();
    let top = spec.centreline.point(total_len);
    let top_t = spec.centreline.tangent(total_len);
    let support_depth = {
        // K from the header comment "axial: K layers"
        let line = text.lines().find(|l| l.starts_with("; axial: ")).unwrap();
        let k: usize = line["; axial: ".len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        m.layers = k;
        k as f64 * h
    };
    for mv in &moves {
        let t = mv.to;
        assert!(
            t.x >= l.x[0] && t.x <= l.x[1],
            "line {}: X {}",
            mv.line,
            t.x
        );
        assert!(
            t.y >= l.y[0] && t.y <= l.y[1],
            "line {}: Y {}",
            mv.line,
            t.y
        );
        assert!(
            t.z >= l.z[0] && t.z <= l.z[1],
            "line {}: Z {}",
            mv.line,
            t.z
        );
        assert!(
            t.a >= l.a[0] && t.a <= l.a[1],
            "line {}: A {}",
            mv.line,
            t.a
        );
        if mv.e > 0.0 && (mv.from.x, mv.from.y, mv.from.z) != (t.x, t.y, t.z) {
            // A and C may turn along an axial path (the nozzle follows the normal); the tip and
            // the length are measured in the part frame
            let p = back * (kin.inverse(&Point3::new(t.x, t.y, t.z), t.a, t.c) - lift);
            let p_from = back
                * (kin.inverse(
                    &Point3::new(mv.from.x, mv.from.y, mv.from.z),
                    mv.from.a,
                    mv.from.c,
                ) - lift);
            let len = (p - p_from).norm();
            if mv.phase == "axial" {
                let (k, j) = mv.path.unwrap();
                // the nozzle on the surface normal at every point, but for the lean the A
                // range forces (the inner side of a bend turns its normal past 90° from the C
                // axis), with the tip lifted along the normal by the tilted flat's drop
                let n_fix = outward_normal(spec, &p);
                let n = placed.to_part.rotation * n_fix;
                let up = kin.forward_dir(&n, t.a, t.c);
                let lean = up.dot(&Vector3::z()).clamp(-1.0, 1.0).acos();
                let a_max = profile.limits.a[1];
                let forced = (n.z.clamp(-1.0, 1.0).acos().to_degrees() - a_max).max(0.0);
                m.normal_err_max_deg = m.normal_err_max_deg.max(lean.to_degrees() - forced);
                let lifted = 0.5 * profile.head.nozzle_tip_diameter * lean.sin();
                let d = (spec.signed_distance_outer(&p) + k as f64 * h - lifted).abs();
                if d > m.tip_err_max {
                    m.tip_err_max = d;
                    m.tip_err_line = mv.line;
                }
                let e_err = (mv.e / len - e_per_mm).abs() / e_per_mm;
                m.e_err_max = m.e_err_max.max(e_err);
                let entry = paths.entry((k, j)).or_default();
                if entry.is_empty() {
                    entry.push(p_from);
                }
                entry.push(p);
            } else if mv.phase == "support" {
                // the bead centre, half a layer below the tip, must lie in the support wall
                let hs = profile.process.support_layer_height;
                let c = p - Vector3::z() * (0.5 * hs);
                let outer = spec.signed_distance_outer(&c); // negative inside
                let bore = spec.signed_distance_bore(&c); // negative inside the bore
                let v1 = (outer + support_depth).max(0.0);
                let v2 = (-bore).max(0.0);
                m.support_violation_max = m.support_violation_max.max(v1).max(v2);
                let e_err = (mv.e / len - bead_area_support(&text, hs) / profile.filament_area())
                    .abs()
                    / (bead_area_support(&text, hs) / profile.filament_area());
                m.e_err_max = m.e_err_max.max(e_err);
            }
        }
    }
    m.paths = paths.len();
    // normals at the path starts, spacing between neighbouring starts, end gaps
    let mut starts: BTreeMap<usize, Vec<(usize, Point3<f64>)>> = BTreeMap::new();
    for (&(k, j), tips) in &paths {
        // paths alternate in direction: `first` is the end on the base face
        let (first, last) = if tips[0].z.abs() <= tips.last().unwrap().z.abs() {
            (tips[0], *tips.last().unwrap())
        } else {
            (*tips.last().unwrap(), tips[0])
        };
        // the C and A of this path: from the extruding moves
        let mv = moves
            .iter()
            .find(|mv| mv.path == Some((k, j)) && mv.e > 0.0 && mv.g == 1)
            .unwrap();
        let n = placed.to_part.rotation * outward_normal(spec, &tips[0]);
        let up = kin.forward_dir(&n, mv.to.a, mv.to.c);
        let ang = up.dot(&Vector3::z()).clamp(-1.0, 1.0).acos().to_degrees();
        let forced = (n.z.clamp(-1.0, 1.0).acos().to_degrees() - profile.limits.a[1]).max(0.0);
        m.normal_err_max_deg = m.normal_err_max_deg.max(ang - forced);
        m.end_gap_max = m.end_gap_max.max(first.z.abs());
        m.end_gap_max = m.end_gap_max.max((last - top).dot(&top_t).abs());
        starts.entry(k).or_default().push((j, first));
    }
    for (_, mut v) in starts {
        v.sort_by_key(|e| e.0);
        let n = v.len();
        for i in 0..n {
            let d = (v[(i + 1) % n].1 - v[i].1).norm();
            m.spacing_err_max = m.spacing_err_max.max((d - w).abs() / w);
        }
    }
    (text, m)
}

fn bead_area_support(text: &str, hs: f64) -> f64 {
    let line = text.lines().find(|l| l.starts_with("; support: ")).unwrap();
    let bead: f64 = line
        .split("bead ")
        .nth(1)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    bead_area(bead, hs)
}

#[test]
fn every_fixture_slices_to_the_exact_geometry() {
    let mut report = String::new();
    for spec in paper_fixtures() {
        let t0 = std::time::Instant::now();
        let (text, m) = slice_fixture(&spec);
        let secs = t0.elapsed().as_secs_f64();
        report.push_str(&format!(
            "{:12} layers {} paths {:5} tip {:.4} mm normal {:.3}° spacing {:.1}% ends {:.3} mm E {:.2}% support {:.4} mm {:.2} s\n",
            spec.name,
            m.layers,
            m.paths,
            m.tip_err_max,
            m.normal_err_max_deg,
            100.0 * m.spacing_err_max,
            m.end_gap_max,
            100.0 * m.e_err_max,
            m.support_violation_max,
            secs
        ));
        assert!(m.layers >= 1 && m.paths > 100, "{}", spec.name);
        assert!(
            m.tip_err_max < 0.05,
            "{}: tip error {} at line {}",
            spec.name,
            m.tip_err_max,
            m.tip_err_line
        );
        assert!(
            m.normal_err_max_deg < 1.0,
            "{}: normal error {}°",
            spec.name,
            m.normal_err_max_deg
        );
        assert!(
            m.spacing_err_max < 0.10,
            "{}: spacing error {}",
            spec.name,
            m.spacing_err_max
        );
        assert!(
            m.end_gap_max < 1.0,
            "{}: end gap {}",
            spec.name,
            m.end_gap_max
        );
        assert!(m.e_err_max < 0.05, "{}: E error {}", spec.name, m.e_err_max);
        assert!(
            m.support_violation_max < 0.05,
            "{}: support outside its wall by {}",
            spec.name,
            m.support_violation_max
        );
        assert!(!text.contains("-0.000"), "{}", spec.name);
        assert!(
            !text.contains("NaN") && !text.contains("nan") && !text.contains("inf"),
            "{}",
            spec.name
        );
    }
    eprintln!("{report}");
}

#[test]
fn output_is_deterministic() {
    let dir = tmpdir("determinism");
    let a = dir.join("a.gcode");
    let b = dir.join("b.gcode");
    for p in [&a, &b] {
        let (code, _, err) = run(&[
            fixture_path("arc_ellipse").to_str().unwrap(),
            "-o",
            p.to_str().unwrap(),
            "-q",
        ]);
        assert_eq!(code, 0, "{err}");
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

/// Golden summaries (issue 13: small goldens): for each paper fixture a snapshot of the program
/// (`tests/golden/NAME.summary`, a few kB): per phase the line and move counts, extents of every
/// axis, E, travel and extrusion lengths and a checksum of its lines, plus every 1000th line of
/// the file. Any change of the output shows as a changed checksum, and the counts, extents and
/// sampled lines say where. `UPDATE_GOLDEN=1 cargo test --release --test slice golden` refreshes
/// them; never by hand.
#[test]
fn golden_summaries() {
    let update = std::env::var("UPDATE_GOLDEN").is_ok_and(|v| v == "1");
    let dir = tmpdir("golden");
    for spec in paper_fixtures() {
        let out = dir.join(format!("{}.gcode", spec.name));
        let (code, _, err) = run(&[
            fixture_path(&spec.name).to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ]);
        assert_eq!(code, 0, "{err}");
        let got = summary(&spec.name, &read(&out));
        let golden = root()
            .join("tests")
            .join("golden")
            .join(format!("{}.summary", spec.name));
        if update {
            std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
            std::fs::write(&golden, &got).unwrap();
            continue;
        }
        let want = std::fs::read_to_string(&golden)
            .unwrap_or_else(|_| panic!("missing {}; run with UPDATE_GOLDEN=1", golden.display()));
        // the first differing line says where the output changed
        for (i, (w, g)) in want.lines().zip(got.lines()).enumerate() {
            assert_eq!(w, g, "{}: summary line {} differs", spec.name, i + 1);
        }
        assert_eq!(
            want.lines().count(),
            got.lines().count(),
            "{}: summary length differs",
            spec.name
        );
    }
}

/// FNV-1a, 64 bits: a checksum that needs no crate and never changes.
fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

#[derive(Default)]
struct PhaseSummary {
    lines: usize,
    g0: usize,
    g1: usize,
    e_mm: f64,
    travel_mm: f64,
    extrude_mm: f64,
    /// min and max of X Y Z A C over the phase's move ends
    lo: [f64; 5],
    hi: [f64; 5],
    hash: u64,
}

/// The snapshot [`golden_summaries`] compares (see there).
fn summary(name: &str, text: &str) -> String {
    const AXES: [char; 5] = ['X', 'Y', 'Z', 'A', 'C'];
    let mut out = format!(
        "# golden summary of {name}.gcode: UPDATE_GOLDEN=1 cargo test --release --test slice golden\n"
    );
    let mut phases: Vec<(String, PhaseSummary)> = Vec::new();
    let new_phase = |name: &str| {
        (
            name.to_string(),
            PhaseSummary {
                lo: [f64::INFINITY; 5],
                hi: [f64::NEG_INFINITY; 5],
                hash: 0xcbf2_9ce4_8422_2325,
                ..PhaseSummary::default()
            },
        )
    };
    phases.push(new_phase("header"));
    let mut pos = [f64::NAN; 5];
    let mut total = 0u64;
    let mut samples = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if let Some(p) = line.strip_prefix(";PHASE:") {
            phases.push(new_phase(p));
        }
        if i % 1000 == 0 {
            samples.push(format!("{:>7} {line}", i + 1));
        }
        let Some((_, ph)) = phases.last_mut() else {
            unreachable!("the header phase is always there")
        };
        ph.lines += 1;
        fnv1a(&mut ph.hash, line.as_bytes());
        fnv1a(&mut ph.hash, b"\n");
        total += 1;
        let code = line.split(';').next().unwrap_or("");
        let mut words = code.split_whitespace();
        let g = words.next().unwrap_or("");
        if g != "G0" && g != "G1" {
            continue;
        }
        let before = pos;
        let mut e = 0.0;
        for w in words {
            let (k, v) = w.split_at(1);
            let v: f64 = v
                .parse()
                .unwrap_or_else(|_| panic!("{name} line {}: {line}", i + 1));
            if let Some(ax) = AXES.iter().position(|a| k.starts_with(*a)) {
                pos[ax] = v;
            } else if k == "E" {
                e = v;
            }
        }
        // an axis not yet named counts as not moving
        let step = |k: usize| {
            let d = pos[k] - before[k];
            if d.is_nan() {
                0.0
            } else {
                d * d
            }
        };
        let d = (step(0) + step(1) + step(2)).sqrt();
        if g == "G0" {
            ph.g0 += 1;
            ph.travel_mm += d;
        } else {
            ph.g1 += 1;
            if e > 0.0 {
                ph.extrude_mm += d;
            } else {
                ph.travel_mm += d;
            }
        }
        ph.e_mm += e;
        for (k, v) in pos.iter().enumerate() {
            if !v.is_nan() {
                ph.lo[k] = ph.lo[k].min(*v);
                ph.hi[k] = ph.hi[k].max(*v);
            }
        }
    }
    out += &format!("lines {total}\n");
    for (name, p) in &phases {
        out += &format!(
            "phase {name}: {} lines, {} G0, {} G1, E {:.3}, extruding {:.3} mm, other {:.3} mm, checksum {:016x}\n",
            p.lines, p.g0, p.g1, p.e_mm, p.extrude_mm, p.travel_mm, p.hash
        );
        if p.g0 + p.g1 > 0 {
            for (k, axis) in AXES.iter().enumerate() {
                out += &if p.lo[k] <= p.hi[k] {
                    format!("  {axis} {:.3} … {:.3}\n", p.lo[k], p.hi[k])
                } else {
                    format!("  {axis} not named\n")
                };
            }
        }
    }
    out += "every 1000th line:\n";
    for s in samples {
        out += &s;
        out += "\n";
    }
    out
}

/// Issue 5: `pipeslice check` is clean on every fixture's G-code, with the model.
#[test]
fn check_is_clean_on_every_fixture() {
    let dir = tmpdir("check_clean");
    for spec in paper_fixtures() {
        let gcode = dir.join(format!("{}.gcode", spec.name));
        let (code, _, err) = run(&[
            fixture_path(&spec.name).to_str().unwrap(),
            "-o",
            gcode.to_str().unwrap(),
            "-q",
        ]);
        assert_eq!(code, 0, "{}: {err}", spec.name);
        let (code, out, err) = run(&[
            "check",
            gcode.to_str().unwrap(),
            "--model",
            fixture_path(&spec.name).to_str().unwrap(),
        ]);
        let table = String::from_utf8_lossy(&out);
        assert_eq!(code, 0, "{}: {table}{err}", spec.name);
        assert!(table.contains("CLEAN"), "{}: {table}", spec.name);
    }
}
