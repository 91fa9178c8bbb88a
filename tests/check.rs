//! `pipeslice check` on hand-made programs: faults are caught at the right line, a clean
//! synthetic program is clean, the time estimate matches a hand calculation.

use nalgebra::Point3;
use pipeslice::check::{
    check, check_with, trapezoid_time, CheckOptions, CheckReport, Finding, FindingKind,
};
use pipeslice::mesh::Mesh;
use pipeslice::profile::Profile;
use pipeslice_testkit::SyntheticPipe;

/// The default profile with a table no wider than the test pipe (the default 100 mm table
/// reaches the heater block and carriage when the table is tilted to 90°).
fn profile() -> Profile {
    let mut p = Profile::embedded_default();
    p.table.diameter = 24.0;
    p
}

fn pipe() -> SyntheticPipe {
    SyntheticPipe {
        radius: 10.0,
        height: 12.0,
        support_perimeters: 2,
        axial_layers: 1,
        axial_start: 2.0,
        segment: 1.0,
    }
}

/// 1-based number of the first line containing `pat`.
fn line_of(g: &str, pat: &str) -> usize {
    g.lines().position(|l| l.contains(pat)).unwrap() + 1
}

/// Inserts `new` after line `after` (1-based); returns the text and the new line's number.
fn insert_after(g: &str, after: usize, new: &str) -> (String, usize) {
    let mut lines: Vec<&str> = g.lines().collect();
    lines.insert(after, new);
    (lines.join("\n") + "\n", after + 1)
}

fn first_line(r: &CheckReport, kind: FindingKind) -> Option<usize> {
    r.violations
        .iter()
        .filter(|f| f.kind == kind)
        .map(|f| f.line)
        .min()
}

/// The lines of `findings` of `kind`, in report order.
fn lines_of(findings: &[Finding], kind: FindingKind) -> Vec<usize> {
    findings
        .iter()
        .filter(|f| f.kind == kind)
        .map(|f| f.line)
        .collect()
}

fn first_violation(r: &CheckReport) -> Option<usize> {
    r.violations.iter().map(|f| f.line).min()
}

#[test]
fn clean_synthetic_program_is_clean() {
    let p = profile();
    let sp = pipe();
    let g = sp.program(&p);
    let r = check(&g, &p, None);
    assert!(r.is_clean(), "{}", r.to_table());
    assert!(r.stats.bead_samples > 1000);
    // Filament: support perimeters (polygons of 1 mm chords, ≈ 2πr) and axial paths.
    let w = p.process.path_width;
    let area = p.filament_area();
    let layers = (sp.height / p.process.support_layer_height).round();
    let support: f64 = [sp.radius - 0.5 * w, sp.radius - 1.5 * w]
        .iter()
        .map(|r| std::f64::consts::TAU * r)
        .sum::<f64>()
        * layers
        * w
        * p.process.support_layer_height
        / area;
    let rr = sp.radius + p.process.layer_height;
    let n_paths = (std::f64::consts::TAU * rr / w).floor();
    let axial = n_paths * (sp.height - sp.axial_start) * w * p.process.layer_height / area;
    let expect = support + axial;
    assert!(
        (r.stats.filament_mm - expect).abs() < 0.005 * expect,
        "filament {} vs {}",
        r.stats.filament_mm,
        expect
    );
    let expect_g = expect * area / 1000.0 * p.filament.density;
    assert!((r.stats.filament_g - expect_g).abs() < 0.005 * expect_g);
    // the JSON is valid and deterministic
    let j = r.to_json();
    let v: serde_json::Value = serde_json::from_str(&j).unwrap();
    assert_eq!(v["violations"].as_array().unwrap().len(), 0);
    assert_eq!(j, check(&g, &p, None).to_json());
}

#[test]
fn default_table_is_reported_against_the_tilted_head() {
    // With the 100 mm table of the default profile, the tilted table reaches the head.
    let p = Profile::embedded_default();
    let g = pipe().program(&p);
    let r = check(&g, &p, None);
    assert!(
        first_line(&r, FindingKind::TableCollision).is_some(),
        "{}",
        r.to_table()
    );
}

#[test]
fn move_past_a_limit() {
    let p = profile();
    let g = pipe().program(&p);
    let at = line_of(&g, ";PHASE:axial");
    let (g, bad) = insert_after(&g, at, "G0 X350 F3000");
    let r = check(&g, &p, None);
    assert_eq!(
        first_line(&r, FindingKind::Limit),
        Some(bad),
        "{}",
        r.to_table()
    );
    assert_eq!(first_violation(&r), Some(bad));
    let f = r
        .violations
        .iter()
        .find(|f| f.kind == FindingKind::Limit)
        .unwrap();
    assert!(f.message.contains("X = 350.000"), "{}", f.message);
}

#[test]
fn bounded_c_limit() {
    let mut p = profile();
    p.limits.c = Some([-30.0, 30.0]);
    let g = pipe().program(&p);
    let r = check(&g, &p, None);
    let first_big_c = g
        .lines()
        .position(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix('C'))
                .and_then(|v| v.parse::<f64>().ok())
                .is_some_and(|c| c.abs() > 30.0)
        })
        .unwrap()
        + 1;
    assert_eq!(first_line(&r, FindingKind::Limit), Some(first_big_c));
}

#[test]
fn nozzle_driven_down_into_the_support_tube() {
    let p = profile();
    let sp = pipe();
    let g = sp.program(&p);
    // after the last support layer the writer lifts to top + clearance; go 2 mm below the top
    let at = line_of(&g, ";PHASE:axial") - 2;
    let z_top = p.kinematics.pivot[2] + sp.height;
    let (g, bad) = insert_after(&g, at, &format!("G0 Z{:.3} F600", z_top - 2.0));
    let r = check(&g, &p, None);
    assert_eq!(first_violation(&r), Some(bad), "{}", r.to_table());
    assert_eq!(first_line(&r, FindingKind::Collision), Some(bad));
    let f = r
        .violations
        .iter()
        .find(|f| f.kind == FindingKind::Collision)
        .unwrap();
    assert!(f.message.contains("nozzle cone"), "{}", f.message);
}

#[test]
fn nozzle_lowered_onto_the_layer_just_printed_is_fine_but_one_mm_lower_is_not() {
    let p = profile();
    let sp = pipe();
    let g = sp.program(&p);
    let at = line_of(&g, ";PHASE:axial") - 2;
    let z_top = p.kinematics.pivot[2] + sp.height;
    // back down exactly onto the top layer: touching by design
    let (g1, _) = insert_after(&g, at, &format!("G0 Z{z_top:.3} F600"));
    assert!(check(&g1, &p, None).is_clean());
    let (g2, bad) = insert_after(&g, at, &format!("G0 Z{:.3} F600", z_top - 1.0));
    assert_eq!(
        first_line(&check(&g2, &p, None), FindingKind::Collision),
        Some(bad)
    );
}

#[test]
fn nozzle_into_the_table() {
    let p = profile();
    let g = pipe().program(&p);
    let at = line_of(&g, ";PHASE:support");
    let pv = p.kinematics.pivot;
    let (g, bad) = insert_after(
        &g,
        at,
        &format!(
            "G0 X{:.3} Y{:.3} Z{:.3} F3000",
            pv[0] + 5.0,
            pv[1],
            pv[2] - 1.0
        ),
    );
    let r = check(&g, &p, None);
    assert_eq!(first_violation(&r), Some(bad), "{}", r.to_table());
    assert_eq!(first_line(&r, FindingKind::TableCollision), Some(bad));
}

#[test]
fn nan_and_bad_words() {
    let p = profile();
    let g = pipe().program(&p);
    let at = line_of(&g, ";LAYER:support 3") + 3;
    let mut lines: Vec<String> = g.lines().map(String::from).collect();
    assert!(lines[at - 1].starts_with("G1 X"), "{}", lines[at - 1]);
    lines[at - 1] = "G1 XNaN Y100 E0.1 F1200".to_string();
    lines[at + 1] = lines[at + 1].replace("G1 X", "G1 B1 X");
    let g = lines.join("\n");
    let r = check(&g, &p, None);
    let parse = lines_of(&r.violations, FindingKind::Parse);
    assert_eq!(parse, vec![at, at + 2], "{}", r.to_table());
    assert!(
        r.violations[0].message.contains("NaN"),
        "{}",
        r.violations[0].message
    );
}

#[test]
fn absolute_e_values_under_m83() {
    // Without retraction, rewrite every E as the running total while keeping M83.
    let mut p = profile();
    p.retraction.length = 0.0;
    let g = pipe().program(&p);
    let bead_per_mm = p.process.path_width
        * p.process.layer_height.max(p.process.support_layer_height)
        / p.filament_area();
    let mut total = 0.0;
    let mut expect = None;
    let mut out = Vec::new();
    let mut pos = (0.0f64, 0.0f64, 0.0f64);
    for (i, l) in g.lines().enumerate() {
        let get = |c: char| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix(c))
                .and_then(|v| v.parse::<f64>().ok())
        };
        let new_pos = (
            get('X').unwrap_or(pos.0),
            get('Y').unwrap_or(pos.1),
            get('Z').unwrap_or(pos.2),
        );
        let len = ((new_pos.0 - pos.0).powi(2)
            + (new_pos.1 - pos.1).powi(2)
            + (new_pos.2 - pos.2).powi(2))
        .sqrt();
        if l.starts_with("G0") || l.starts_with("G1") {
            pos = new_pos;
        }
        match get('E') {
            Some(e) if l.starts_with("G1") => {
                total += e;
                if expect.is_none() && total > 5.0 * bead_per_mm * len + 2.0 {
                    expect = Some(i + 1);
                }
                let w = l.split_whitespace().find(|w| w.starts_with('E')).unwrap();
                out.push(l.replace(w, &format!("E{total:.5}")));
            }
            _ => out.push(l.to_string()),
        }
    }
    let g = out.join("\n");
    let r = check(&g, &p, None);
    assert!(expect.is_some());
    assert_eq!(
        first_line(&r, FindingKind::ModeSlip),
        expect,
        "{}",
        r.to_table()
    );
    assert_eq!(first_violation(&r), expect);
}

#[test]
fn e_jump_and_missing_g92_under_m82() {
    let p = profile();
    let base = "G21\nG90\nM82\nG28\nG0 X110 Y100 Z60 F3000\nG92 E0\nG1 X111 E0.03 F1200\nG1 X112 E0.06\nG1 X113 E153.2\nG1 X114 E153.23\nG1 X115 E0.5\n";
    let r = check(base, &p, None);
    let slips = lines_of(&r.violations, FindingKind::ModeSlip);
    assert_eq!(slips, vec![9, 11], "{}", r.to_table());
}

#[test]
fn a_move_without_a_feed_is_a_warning_at_the_first_feedless_move() {
    let p = profile();
    let no_feed = |text: &str| -> Vec<usize> {
        let r = check(text, &p, None);
        let lines = lines_of(&r.warnings, FindingKind::NoFeed);
        assert!(
            r.violations.iter().all(|f| f.kind != FindingKind::NoFeed),
            "a warning, not a violation: {}",
            r.to_table()
        );
        lines
    };
    let head = "G21\nG90\nM83\nG28\n";
    // a turn of A alone without F, then a move without F: the finding names the turn's line,
    // the first move without a feed
    assert_eq!(
        no_feed(&format!(
            "{head}G0 A10\nG0 X110 Y100 Z60\nG1 X111 E0.03 F1200\n"
        )),
        vec![5]
    );
    // every move has its F, or only a turn lacks one: nothing to say
    assert!(no_feed(&format!(
        "{head}G0 X110 Y100 Z60 F3000\nG1 X111 E0.03 F1200\n"
    ))
    .is_empty());
    assert!(no_feed(&format!("{head}G0 A10\nG0 X110 Y100 Z60 F3000\n")).is_empty());
    // a G1 without F after a G0 with one keeps that feed (F is modal): nothing to say
    assert_eq!(
        no_feed(&format!(
            "{head}G0 X110 Y100 Z60 F3000\nG92 E0\nG1 X111 E0.03\n"
        )),
        Vec::<usize>::new(),
        "F is modal: the G1 keeps the G0's feed"
    );
}

#[test]
fn g91_left_on() {
    let p = profile();
    let g = pipe().program(&p);
    let at = line_of(&g, ";PHASE:axial") - 2;
    let (g, _) = insert_after(&g, at, "G91");
    let (g, lift) = insert_after(&g, at + 1, "G0 Z5 F600");
    let r = check(&g, &p, None);
    let first = first_violation(&r).unwrap();
    assert!(first > lift, "the relative lift itself is fine");
    let f = r
        .violations
        .iter()
        .find(|f| f.kind == FindingKind::Limit)
        .unwrap();
    assert!(
        f.message.contains(&format!(
            "G91 (relative positions) is in force since line {}",
            at + 1
        )),
        "{}",
        f.message
    );
}

#[test]
fn extrusion_during_a_c_turn_is_replayed_not_refused() {
    // simultaneous A/C: an axial path may turn A and C while it extrudes; the check replays
    // the move as Marlin interpolates it instead of refusing it
    let p = profile();
    let g = pipe().program(&p);
    let at = line_of(&g, ";PATH:1 5");
    let clean = check(&g, &p, None);
    assert!(clean.is_clean(), "{}", clean.to_table());
    let (g2, _) = insert_after(&g, at, "G1 C0.5 E0.01 F600");
    let r = check(&g2, &p, None);
    assert!(
        r.violations
            .iter()
            .all(|f| !f.message.contains("while A") && !f.message.contains("turns")),
        "{}",
        r.to_table()
    );
}

#[test]
fn time_estimate_matches_the_trapezoid_formulas() {
    let p = profile();
    let g = "G21\nG90\nM83\nG28\nG0 X10 Y100 Z10 F6000\n\
             G1 X110 F6000\nG1 X10\nG4 P0\nG1 Z20 F1200\nG4 P500\nG0 A90 F3600\nG4 P0\n\
             G1 X60 F6000\nG1 X110\nG4 P0\nG1 X120 Z30 F6000\nG4 P0\nG1 Y101 F6000\nG4 P0\nG1 E-1 F1800\n";
    let [fx, _, fz, fa, _, fe] = p.machine.max_feed;
    let [ax, _, az, aa, _, ae] = p.machine.max_accel;
    // independent trapezoid: rest to rest
    let trap = |l: f64, v: f64, a: f64| {
        let d = v * v / a;
        if d <= l {
            2.0 * v / a + (l - d) / v
        } else {
            2.0 * (a * l).sqrt() / a
        }
    };
    let mut expect = 0.0;
    expect += 2.0 * trap(100.0, (100.0f64).min(fx), ax); // out and back (reversal: stop)
    expect += trap(10.0, (20.0f64).min(fz), az); // Z at the Z feed limit
    expect += 0.5; // G4 P500
    expect += trap(90.0, (60.0f64).min(fa), aa); // A in deg/s
    expect += trap(100.0, 100.0, ax); // two collinear 50 mm moves = one 100 mm trapezoid
                                      // diagonal X+Z: the Z axis limits both speed and acceleration
    let l = 200f64.sqrt();
    let v = (100.0f64).min(fz * l / 10.0).min(fx * l / 10.0);
    let a = (ax * l / 10.0).min(az * l / 10.0);
    expect += trap(l, v, a);
    expect += trap(1.0, 100.0, ax); // 1 mm Y: a triangle
    expect += trap(1.0, (30.0f64).min(fe), ae); // retraction at the E feed limit
    let r = check_with(
        g,
        &p,
        None,
        &CheckOptions {
            collisions: false,
            ..CheckOptions::default()
        },
    );
    let t = r.stats.time_s;
    assert!(
        (t - expect).abs() < 0.05 * expect,
        "estimate {t} s vs hand {expect} s"
    );
    // and in fact exactly, since every junction here is a stop or straight
    assert!(
        (t - expect).abs() < 1e-9,
        "estimate {t} s vs hand {expect} s"
    );
    assert!((trapezoid_time(100.0, 0.0, 0.0, 100.0, 1000.0) - 1.1).abs() < 1e-12);
}

#[test]
fn junction_deviation_lets_a_polygon_flow() {
    // A 64-gon of radius 20 at 50 mm/s: near-straight junctions keep the speed, so the time is
    // close to perimeter / speed, and clearly below the stop-at-every-corner time.
    let p = profile();
    let mut g = String::from("G21\nG90\nM83\nG28\nG0 X120 Y100 Z60 F3000\n");
    let n = 64;
    let mut per = 0.0;
    let mut prev = (120.0f64, 100.0f64);
    for i in 1..=n {
        let t = std::f64::consts::TAU * i as f64 / n as f64;
        let q = (100.0 + 20.0 * t.cos(), 100.0 + 20.0 * t.sin());
        per += ((q.0 - prev.0).powi(2) + (q.1 - prev.1).powi(2)).sqrt();
        prev = q;
        g.push_str(&format!("G1 X{:.4} Y{:.4} F3000\n", q.0, q.1));
    }
    let r = check_with(
        &g,
        &p,
        None,
        &CheckOptions {
            collisions: false,
            ..CheckOptions::default()
        },
    );
    let t = r.stats.time_s;
    let ideal = per / 50.0;
    let seg = per / n as f64;
    // rest to rest on every 1.96 mm side: a triangle of peak sqrt(a·L)
    let stop_every = n as f64 * 2.0 * (1000.0 * seg).sqrt() / 1000.0;
    assert!(t > ideal && t < ideal * 1.05, "{t} vs ideal {ideal}");
    assert!(t < stop_every * 0.9, "{t} vs {stop_every}");
}

/// A closed tube mesh (outward normals).
fn tube(r_out: f64, r_in: f64, h: f64, n: usize) -> Mesh {
    let mut vertices = Vec::new();
    for (r, z) in [(r_out, 0.0), (r_out, h), (r_in, 0.0), (r_in, h)] {
        for i in 0..n {
            let t = std::f64::consts::TAU * i as f64 / n as f64;
            vertices.push(Point3::new(r * t.cos(), r * t.sin(), z));
        }
    }
    let (ob, ot, ib, it) = (0, n, 2 * n, 3 * n);
    let mut faces = Vec::new();
    for i in 0..n {
        let j = (i + 1) % n;
        faces.push([ob + i, ob + j, ot + j]);
        faces.push([ob + i, ot + j, ot + i]);
        faces.push([ib + i, it + j, ib + j]);
        faces.push([ib + i, it + i, it + j]);
        faces.push([ot + i, ot + j, it + j]);
        faces.push([ot + i, it + j, it + i]);
        faces.push([ob + i, ib + j, ob + j]);
        faces.push([ob + i, ib + i, ib + j]);
    }
    Mesh { vertices, faces }
}

#[test]
fn distance_of_the_support_tips_from_the_tube_model() {
    // the synthetic pipe stands on the table: no standoff tube below its base face
    let mut p = profile();
    p.process.standoff = 0.0;
    let sp = SyntheticPipe {
        axial_layers: 0,
        ..pipe()
    };
    let g = sp.program(&p);
    let w = p.process.path_width;
    let model = tube(sp.radius, sp.radius - 2.0 * w, sp.height, 720);
    let r = check_with(
        &g,
        &p,
        Some(&model),
        &CheckOptions {
            collisions: false,
            ..CheckOptions::default()
        },
    );
    let d = r.deviation.unwrap();
    assert!(d.samples > 1000);
    // every tip is half a bead inside the wall, the top layer's on the top face
    assert!(
        d.min_mm > -0.5 * w - 1e-3 && d.min_mm < -0.5 * w + 1e-3,
        "{d:?}"
    );
    assert!(d.max_mm.abs() < 1e-3, "{d:?}");
    let half_bead: usize = d
        .histogram
        .iter()
        .filter(|b| b.from_mm >= -0.5 && b.to_mm <= -0.1)
        .map(|b| b.count)
        .sum();
    assert!(half_bead as f64 >= 0.9 * d.samples as f64, "{d:?}");
    assert!(d.mean_mm < 0.0 && d.mean_mm > -0.5 * w - 1e-3);
}

#[test]
fn the_writers_output_replays_to_its_moves() {
    use pipeslice::gcode::parse::{parse, ReplayKind};
    use pipeslice::kinematics::{Axes, Item, MachineProgram, Mark, Move, MoveKind, Phase};
    let p = profile();
    let ax = |x: f64, y: f64, z: f64, a: f64, c: f64| Axes { x, y, z, a, c };
    let mv = |kind, to, e, feed| Item::Move(Move { kind, to, e, feed });
    let prog = MachineProgram {
        items: vec![
            Item::Mark(Mark::Phase(Phase::Support)),
            Item::LiftZ {
                z: 80.0,
                feed: 600.0,
            },
            mv(
                MoveKind::Travel,
                ax(110.0, 100.0, 50.2, 0.0, 0.0),
                0.0,
                3600.0,
            ),
            mv(
                MoveKind::Unretract,
                ax(110.0, 100.0, 50.2, 0.0, 0.0),
                1.0,
                1800.0,
            ),
            mv(
                MoveKind::Support,
                ax(110.0, 101.0, 50.2, 0.0, 0.0),
                0.03326,
                1200.0,
            ),
            mv(
                MoveKind::Support,
                ax(109.5, 101.5, 50.2, 0.0, 0.0),
                0.02352,
                1200.0,
            ),
            mv(
                MoveKind::Retract,
                ax(109.5, 101.5, 50.2, 0.0, 0.0),
                -1.0,
                1800.0,
            ),
            Item::Mark(Mark::Phase(Phase::Tilt)),
            Item::LiftZ {
                z: 90.0,
                feed: 600.0,
            },
            mv(
                MoveKind::Rotate,
                ax(109.5, 101.5, 90.0, 90.0, 12.5),
                0.0,
                1800.0,
            ),
            Item::Mark(Mark::Phase(Phase::Axial)),
            Item::Mark(Mark::AxialLayer {
                k: 1,
                depth_mm: 0.2,
                paths: 1,
                spacing_mm: 0.4,
            }),
            Item::Mark(Mark::Path {
                k: 1,
                j: 0,
                c_deg: 12.5,
                a_deg: 90.0,
                from_top: false,
            }),
            mv(
                MoveKind::Travel,
                ax(100.0, 98.0, 60.4, 90.0, 12.5),
                0.0,
                3600.0,
            ),
            mv(
                MoveKind::Axial,
                ax(100.0, 90.0, 60.4, 90.0, 12.5),
                0.26,
                900.0,
            ),
        ],
    };
    let mut out = Vec::new();
    pipeslice::gcode::write_gcode(&mut out, &prog, &p, &["round trip".to_string()]).unwrap();
    let text = String::from_utf8(out).unwrap();
    let r = parse(&text);
    assert!(r.issues.is_empty(), "{:?}\n{text}", r.issues);
    let want: Vec<(ReplayKind, Axes, f64)> = prog
        .items
        .iter()
        .filter_map(|i| match i {
            Item::Move(m) => {
                let k = match m.kind {
                    MoveKind::Travel => ReplayKind::Travel,
                    MoveKind::Support | MoveKind::Axial => ReplayKind::Extrude,
                    MoveKind::Rotate => ReplayKind::Rotate,
                    MoveKind::Retract => ReplayKind::Retract,
                    MoveKind::Unretract => ReplayKind::Unretract,
                };
                Some((k, m.to, m.e))
            }
            Item::LiftZ { z, .. } => Some((
                ReplayKind::Travel,
                Axes {
                    x: f64::NAN,
                    y: f64::NAN,
                    z: *z,
                    a: f64::NAN,
                    c: f64::NAN,
                },
                0.0,
            )),
            Item::Comment(_) | Item::Mark(_) => None,
        })
        .collect();
    // the first lift follows G28 (unknown XY): the replay knows only its Z
    assert_eq!(r.moves.len(), want.len(), "{text}");
    for (m, (k, to, e)) in r.moves.iter().zip(&want) {
        assert_eq!(m.kind, *k, "line {}", m.line);
        for (got, w) in [
            (m.to.x, to.x),
            (m.to.y, to.y),
            (m.to.z, to.z),
            (m.to.a, to.a),
            (m.to.c, to.c),
        ] {
            if w.is_finite() {
                assert!((got - w).abs() < 5e-4, "line {}: {got} vs {w}", m.line);
            }
        }
        assert!((m.e - e).abs() < 5e-6, "line {}", m.line);
    }
    let axial = r.moves.last().unwrap();
    assert_eq!(axial.path, Some((1, 0)));
    assert_eq!(axial.phase, pipeslice::gcode::parse::Phase::Axial);
    assert!(r
        .moves
        .iter()
        .any(|m| m.phase == pipeslice::gcode::parse::Phase::Tilt));
}

/// The head meets the table when axial paths start near the base face, and the finding names
/// the part of the head that reaches into it: the closer to the table, the lower the part (the
/// default head's cone is 2 mm wide at the tip and 6 mm long, the heater block 20 mm wide, the
/// carriage 60 mm). Far enough from the base, nothing reaches it.
#[test]
fn table_collisions_name_the_head_part_and_vanish_away_from_the_base() {
    let p = Profile::embedded_default();
    let mut last = usize::MAX;
    for (start, part) in [
        (2.0, Some("nozzle cone")),
        (5.0, Some("heater block")),
        (10.0, Some("carriage")),
        (20.0, Some("carriage")),
        (26.0, None),
        (30.0, None),
    ] {
        let sp = SyntheticPipe {
            height: 40.0,
            axial_start: start,
            ..pipe()
        };
        let r = check(&sp.program(&p), &p, None);
        let n = r.counts.get("table_collision").copied().unwrap_or(0);
        match part {
            Some(part) => {
                let first = r
                    .violations
                    .iter()
                    .find(|f| f.kind == FindingKind::TableCollision)
                    .map(|f| f.message.clone())
                    .unwrap_or_default();
                assert!(
                    first.starts_with(&format!("the {part} reaches")),
                    "start {start}: {first}"
                );
                assert!(n > 0 && n <= last, "start {start}: {n} after {last}");
                last = n;
            }
            None => assert!(r.is_clean(), "start {start}: {}", r.to_table()),
        }
    }
}

#[test]
fn a_runaway_g91_program_is_reported_quickly() {
    let p = profile();
    let mut g = String::from("G21\nG90\nM83\nG28\nG0 X100 Y100 Z60 F3000\nG91\n");
    for i in 0..5000 {
        g.push_str(&format!("G1 X{} Y100 Z0.2 E0.03 F1200\n", 100 + i % 7));
    }
    let t0 = std::time::Instant::now();
    let r = check(&g, &p, None);
    assert!(t0.elapsed().as_secs_f64() < 5.0);
    assert_eq!(
        first_line(&r, FindingKind::Limit),
        Some(8),
        "{}",
        r.to_table()
    );
    assert_eq!(r.counts["limit"], 4999);
}

/// A program with one of each kind of fault planted (a parse error, a limit, a lift into the
/// support, an extruding C turn into the neighbours, a model it does not print) gives a table
/// with each kind; `-- --nocapture` prints it.
#[test]
fn a_faulty_program_reports_every_kind_it_has() {
    let p = profile();
    let sp = pipe();
    let g = sp.program(&p);
    let at = line_of(&g, ";PHASE:axial") - 2;
    let z_top = p.kinematics.pivot[2] + sp.height;
    let (g, _) = insert_after(&g, at, &format!("G0 Z{:.3} F600", z_top - 2.0));
    let at = line_of(&g, ";PATH:1 5");
    let (g, _) = insert_after(&g, at, "G1 C3 E0.5 F600");
    let at = line_of(&g, ";LAYER:support 3") + 3;
    let (g, _) = insert_after(&g, at, "G1 X1.2.3 E0.1");
    let (g, _) = insert_after(&g, at + 2, "G1 X350 E0.1");
    let model = {
        let w = p.process.path_width;
        let n = 360;
        let mut vertices = Vec::new();
        for (r, z) in [
            (sp.radius + w, 0.0),
            (sp.radius + w, sp.height),
            (sp.radius - 2.0 * w, 0.0),
            (sp.radius - 2.0 * w, sp.height),
        ] {
            for i in 0..n {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                vertices.push(Point3::new(r * t.cos(), r * t.sin(), z));
            }
        }
        let (ob, ot, ib, it) = (0, n, 2 * n, 3 * n);
        let mut faces = Vec::new();
        for i in 0..n {
            let j = (i + 1) % n;
            faces.extend([
                [ob + i, ob + j, ot + j],
                [ob + i, ot + j, ot + i],
                [ib + i, it + j, ib + j],
                [ib + i, it + i, it + j],
            ]);
            faces.extend([
                [ot + i, ot + j, it + j],
                [ot + i, it + j, it + i],
                [ob + i, ib + j, ob + j],
                [ob + i, ib + i, ib + j],
            ]);
        }
        Mesh { vertices, faces }
    };
    let r = check(&g, &p, Some(&model));
    let table = r.to_table();
    println!("{table}");
    for kind in ["parse", "limit", "collision", "deviation"] {
        assert!(
            r.counts.get(kind).copied().unwrap_or(0) > 0,
            "{kind}: {table}"
        );
    }
    assert!(table.contains("NOT CLEAN"), "{table}");
    // each finding once per line and kind
    let mut seen = std::collections::BTreeSet::new();
    for f in &r.violations {
        assert!(
            seen.insert((f.line, f.kind, f.message.clone())),
            "line {} repeated: {}",
            f.line,
            f.message
        );
    }
}

/// Issue 11 item 13: with a model, tips of the pipe's layers off its surface are violations.
#[test]
fn tips_off_the_model_are_deviation_violations() {
    let mut p = profile();
    p.process.standoff = 0.0;
    let sp = SyntheticPipe {
        axial_layers: 0,
        ..pipe()
    };
    let g = sp.program(&p);
    let w = p.process.path_width;
    let opts = CheckOptions {
        collisions: false,
        ..CheckOptions::default()
    };
    let deviations = |g: &str, p: &Profile, model: &Mesh| {
        let r = check_with(g, p, Some(model), &opts);
        let n = r.counts.get("deviation").copied().unwrap_or(0);
        (n, r)
    };
    // its own model: every tip within half a bead
    let own = tube(sp.radius, sp.radius - 2.0 * w, sp.height, 720);
    let (n, r) = deviations(&g, &p, &own);
    assert_eq!(n, 0, "{}", r.to_table());
    assert!(r.is_clean());
    // a pipe 1 mm thinner outside: the outer perimeter's tips are 0.8 mm outside it
    let thin = tube(sp.radius - 1.0, sp.radius - 2.0 * w - 1.0, sp.height, 720);
    let (n, r) = deviations(&g, &p, &thin);
    assert!(n > 100, "{}", r.to_table());
    assert!(!r.is_clean());
    let f = r
        .violations
        .iter()
        .find(|f| f.kind == FindingKind::Deviation)
        .unwrap();
    assert!(
        f.message.contains("outside the model's surface"),
        "{}",
        f.message
    );
    // the tips below the base face (the standoff tube) are not the pipe's
    let mut q = p.clone();
    q.process.standoff = sp.height + 1.0;
    assert_eq!(deviations(&g, &q, &thin).0, 0);
    // a much thicker pipe: the tips lie 5 mm deep, deeper than the wall the header gives
    let thick = tube(sp.radius + 5.0, sp.radius - 2.0 * w - 5.0, sp.height, 720);
    assert_eq!(
        deviations(&g, &p, &thick).0,
        0,
        "no wall in the header: not judged"
    );
    let with_wall = format!(
        "; {}\n{g}",
        pipeslice::gcode::header::field(
            pipeslice::gcode::header::THINNEST_WALL_MM,
            &format!("{:.3}", 2.0 * w)
        )
    );
    let (n, r) = deviations(&with_wall, &p, &thick);
    assert!(n > 100, "{}", r.to_table());
    assert!(
        r.violations[0].message.contains("deeper than its wall"),
        "{}",
        r.violations[0].message
    );
    assert_eq!(deviations(&with_wall, &p, &own).0, 0);
}

/// Issue 11 item 4: the filament used is the high-water mark of E, not net E, so a retraction
/// left pending at the end does not make it shorter than the slicer's sum of extrusions.
#[test]
fn filament_used_does_not_subtract_the_last_retraction() {
    let p = profile();
    let g = "G90\nM83\nG1 X0 Y0 Z1 F600\nG1 X10 E1\nG1 E-1 F1800\nG0 X20 F3000\nG1 E1 F1800\n\
             G1 X30 E0.5 F600\nG1 E-1 F1800\n";
    let r = check_with(
        g,
        &p,
        None,
        &CheckOptions {
            collisions: false,
            ..CheckOptions::default()
        },
    );
    assert!(
        (r.stats.filament_mm - 1.5).abs() < 1e-9,
        "{}",
        r.stats.filament_mm
    );
    let area = p.filament_area();
    assert!((r.stats.filament_cm3 - 1.5 * area / 1000.0).abs() < 1e-12);
}

/// The pre-flight check and `check --model` take the model's end faces from the mesh stage
/// (`PlacedModel`) instead of finding them again in the placed mesh: the two must agree, on the
/// paper's fixtures and the bent ones (oblique end faces), or the support overhang's wall would
/// differ between `check --model` on a foreign G-code and on ours.
#[test]
fn the_mesh_stage_end_faces_are_those_of_the_placed_model() {
    let profile = Profile::embedded_default();
    for spec in pipeslice_testkit::paper_fixtures()
        .into_iter()
        .chain(pipeslice_testkit::bent_fixtures())
    {
        let mut stl = Vec::new();
        pipeslice::stl::write_binary_stl(&mut stl, &spec.name, &spec.triangles()).unwrap();
        // no header: placed as the defaults say
        let placed = pipeslice::pipeline::place_as_sliced("", &stl[..], None, None, &profile)
            .unwrap_or_else(|e| panic!("{}: {e}", spec.name));
        let found = pipeslice::mesh::end_faces_of(&placed.mesh).unwrap();
        for (k, (mine, again)) in placed.end_faces.iter().zip(&found).enumerate() {
            let (mut a, mut b) = (mine.clone(), again.clone());
            a.sort_unstable();
            b.sort_unstable();
            assert!(!a.is_empty(), "{}: end face {k} empty", spec.name);
            assert_eq!(a, b, "{}: end face {k}", spec.name);
        }
    }
}

/// The nozzle's lean is measured against the model's wall, not the nearest surface: a path's
/// last tips lie nearer its end face (whose normal runs along the pipe) than the wall, and
/// measured there they read 50-80° (600 moves of the straight fixture, 12k of a solid rod, when
/// every station was a move; now a straight path is one move, whose last tip is at an end face),
/// where the nozzle stands on the wall's normal. The straight fixture, hollow and as a solid
/// rod with fan caps: every axial move within half a facet's angle (and 0.5°) of the wall's
/// normal, in the pre-flight check and in `preview --color lean`'s figures alike. (Deep in a
/// solid rod the foot of a tip on its nearest facet lies off the tip's own direction from the
/// axis, towards the facet's middle: the normal there is off by up to half a facet's angle.)
#[test]
fn the_lean_is_measured_against_the_wall_not_the_end_faces() {
    let profile = Profile::embedded_default();
    let spec = pipeslice_testkit::paper_fixtures()
        .into_iter()
        .find(|f| f.name == "straight")
        .expect("straight fixture");
    let mut solid = spec.clone();
    solid.bore = None;
    let (hollow, solid) = (
        spec.with_triangle_count(5_000),
        solid.with_triangle_count(5_000),
    );
    for (name, tris, around) in [
        ("hollow", hollow.triangles(), hollow.n_around),
        ("solid_fan", solid.triangles_fan_caps(), solid.n_around),
    ] {
        let half_facet_deg = 180.0 / around as f64;
        let mut stl = Vec::new();
        pipeslice::stl::write_binary_stl(&mut stl, name, &tris).unwrap();
        let sliced = pipeslice::slice(
            &stl[..],
            &profile,
            &pipeslice::SliceOptions::default(),
            &mut |_, _| {},
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(sliced.is_clean(), "{name}: {:?}", sliced.report.violations);
        let m = sliced
            .report
            .motion
            .as_ref()
            .expect("motion with the model");
        // a straight path at one A and C is one move: its last tip is at the far end face
        assert!(m.moves >= 500, "{name}: {} moves", m.moves);
        eprintln!(
            "{name}: lean max {:.2}° p99 {:.2}°, half a facet {half_facet_deg:.2}°",
            m.lean_max_deg, m.lean_p99_deg
        );
        assert!(
            m.lean_max_deg < half_facet_deg + 0.5,
            "{name}: lean max {:.2}°, half a facet {half_facet_deg:.2}°",
            m.lean_max_deg
        );
        let text = String::from_utf8(sliced.gcode.clone()).unwrap();
        let placed =
            pipeslice::pipeline::place_as_sliced(&text, &stl[..], None, None, &profile).unwrap();
        let leans = pipeslice::preview::lean_per_move(&text, &profile, placed.as_ref());
        assert_eq!(leans.len(), m.moves, "{name}");
        let worst = leans.iter().map(|x| x.1).fold(0.0, f64::max);
        assert!(
            (worst - m.lean_max_deg).abs() < 1e-9,
            "{name}: {worst} vs {}",
            m.lean_max_deg
        );
    }
}
