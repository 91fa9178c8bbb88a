use super::*;

proptest::proptest! {
    #![proptest_config(crate::proptest_config(2000))]
    /// The slicer's clearance model never lets the tip down where this check's head would
    /// touch material: for any point and any travel, the tip at the lowest height the
    /// planner allows (or anywhere, when it sees no head part over the point) is clean.
    #[test]
    fn planner_clearance_satisfies_the_check(
        qx in -45.0..45.0f64, qy in -45.0..45.0f64, qz in -5.0..80.0f64,
        bx in -30.0..30.0f64, by in -30.0..30.0f64, moving in proptest::bool::ANY,
        t in 0.0..1.0f64, dz in 0.0..5.0f64,
    ) {
        let profile = Profile::embedded_default();
        let planner =
            crate::kinematics::program::Clearance::new(std::iter::empty(), &profile);
        let head = HeadGeom::from_profile(&profile);
        let q = Vector3::new(qx, qy, qz);
        let b = if moving { (bx, by) } else { (0.0, 0.0) };
        let mut top = f64::NEG_INFINITY;
        planner.need(&q, (0.0, 0.0), b, &mut top);
        // the tip somewhere on the travel, at or above the planner's height
        let tip_xy = (b.0 * t, b.1 * t);
        let tip_z = if top.is_finite() {
            top + planner.margin + dz
        } else {
            qz - 100.0 + 20.0 * dz
        };
        let rel = q - Vector3::new(tip_xy.0, tip_xy.1, tip_z);
        for s in [Solid::Cone, Solid::Block, Solid::Carriage] {
            proptest::prop_assert!(
                !head.contains(s, &rel),
                "{:?} touches {:?} (tip z {}, planner top {})", s, rel, tip_z, top
            );
        }
    }
}
proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
    /// The planner's head (kinematics/head.rs) holds this check's: any tip-frame point of
    /// material inside a solid of the check's head is inside the planner's too, so a pose
    /// the planner finds clear is clear here.
    #[test]
    fn planner_head_holds_the_checks(
        qx in -45.0..45.0f64, qy in -45.0..45.0f64, qz in -1.0..70.0f64,
    ) {
        let profile = Profile::embedded_default();
        let planner = crate::kinematics::head::HeadShape::new(&profile);
        let head = HeadGeom::from_profile(&profile);
        let q = Vector3::new(qx, qy, qz);
        let check_hits = [Solid::Cone, Solid::Block, Solid::Carriage]
            .iter()
            .any(|s| head.contains(*s, &q));
        proptest::prop_assert!(!check_hits || planner.hit(&q).is_some(), "{:?}", q);
    }
}
use approx::assert_relative_eq;

#[test]
fn trapezoid_formulas() {
    // 100 mm at 100 mm/s, a = 1000: 5 mm up, 5 mm down, 90 mm cruise
    assert_relative_eq!(
        trapezoid_time(100.0, 0.0, 0.0, 100.0, 1000.0),
        1.1,
        epsilon = 1e-12
    );
    // triangle: 1 mm, peak sqrt(a L)
    let vp = (1000.0f64).sqrt();
    assert_relative_eq!(
        trapezoid_time(1.0, 0.0, 0.0, 100.0, 1000.0),
        2.0 * vp / 1000.0,
        epsilon = 1e-12
    );
    // cruise only
    assert_relative_eq!(
        trapezoid_time(10.0, 50.0, 50.0, 50.0, 1000.0),
        0.2,
        epsilon = 1e-12
    );
}

#[test]
fn hull_distance_inside_and_out() {
    let mut sq = vec![
        [1.0, 1.0],
        [-1.0, 1.0],
        [-1.0, -1.0],
        [1.0, -1.0],
        [0.0, 0.5],
    ];
    assert_eq!(hull_distance(&mut sq), 0.0);
    let mut off = vec![[2.0, -1.0], [3.0, -1.0], [3.0, 1.0], [2.0, 1.0]];
    assert_relative_eq!(hull_distance(&mut off), 2.0, epsilon = 1e-12);
}

fn cube() -> Mesh {
    // cube [0,2]^3, outward
    crate::mesh::Mesh::cuboid(Vector3::zeros(), Vector3::repeat(2.0))
}

#[test]
fn signed_distance_to_a_cube() {
    let md = MeshDistance::new(&cube());
    assert_relative_eq!(
        md.signed_distance(&Point3::new(1.0, 1.0, 1.0)),
        -1.0,
        epsilon = 1e-12
    );
    assert_relative_eq!(
        md.signed_distance(&Point3::new(1.0, 1.0, 3.5)),
        1.5,
        epsilon = 1e-12
    );
    assert_relative_eq!(
        md.signed_distance(&Point3::new(1.0, 0.5, 1.8)),
        -0.2,
        epsilon = 1e-12
    );
    // off an edge and a corner: pseudo-normals give the right sign
    assert_relative_eq!(
        md.signed_distance(&Point3::new(3.0, 1.0, 3.0)),
        2f64.sqrt(),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        md.signed_distance(&Point3::new(-1.0, -1.0, -1.0)),
        3f64.sqrt(),
        epsilon = 1e-12
    );
}

proptest::proptest! {
    #![proptest_config(crate::proptest_config(300))]
    /// The material store's query (cells, runs and blocks of runs skipped by their bounds)
    /// returns the sample a plain scan returns: of the samples inside the tip-frame box, the
    /// first in its visiting order (coarse cell, cell, insertion order).
    #[test]
    fn material_query_is_the_first_sample_inside_the_box(
        seed in 0u64..u64::MAX,
        a_deg in -90.0..90.0f64, c_deg in -180.0..180.0f64,
        tx in -5.0..25.0f64, ty in -5.0..25.0f64, tz in -5.0..25.0f64,
        lx in -6.0..0.0f64, ly in -6.0..0.0f64, lz in -3.0..4.0f64,
        ex in 0.1..8.0f64, ey in 0.1..8.0f64, ez in 0.1..10.0f64,
    ) {
        // paths of samples 0.45 mm apart wandering through a 20 mm cube (a small LCG for the
        // turns: the sample count stays in the thousands)
        let mut next = crate::unit_rng(seed);
        let mut mat = Material::new(Vector3::zeros(), Vector3::repeat(20.0));
        for path in 0..12u32 {
            let mut p = Vector3::new(20.0 * next(), 20.0 * next(), 20.0 * next());
            let mut d = Vector3::new(next() - 0.5, next() - 0.5, 0.2 * (next() - 0.5));
            // the nozzle axis each sample was laid down along: a direction per path, turned a
            // little at each sample (the slabs' bound holds for any unit direction)
            let mut up = Vector3::new(next() - 0.5, next() - 0.5, next() - 0.5);
            for k in 0..150 {
                up += 0.2 * Vector3::new(next() - 0.5, next() - 0.5, next() - 0.5);
                let up_unit = up.try_normalize(1e-9).unwrap_or_else(Vector3::z);
                mat.insert(p, &up_unit, path, k as f64 * 0.45, 0);
                d += 0.3 * Vector3::new(next() - 0.5, next() - 0.5, 0.1 * (next() - 0.5));
                p = (p + 0.45 * d.normalize()).map(|v| v.clamp(0.0, 20.0));
            }
        }
        let kin = Kinematics::from_config(&Profile::embedded_default().kinematics);
        let r = *kin.pose(a_deg, c_deg).rotation.matrix();
        let tp = Vector3::new(tx, ty, tz);
        let (lo, hi) = (Vector3::new(lx, ly, lz), Vector3::new(lx + ex, ly + ey, lz + ez));
        let inside = |q: &Vector3<f64>| (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k]);
        let got = mat.query(&lo, &hi, &r, &tp, |q, _| inside(q));
        let key = |i: usize| {
            let c = mat.cell_of(&mat.pts[i]);
            (c[2] / COARSE, c[1] / COARSE, c[0] / COARSE, c[2], c[1], c[0], i)
        };
        let want = (0..mat.pts.len())
            .filter(|&i| inside(&(r * (mat.pts[i] - tp))))
            .min_by_key(|&i| key(i));
        proptest::prop_assert_eq!(got, want);
    }
}

#[test]
fn kinds_are_listed_in_discriminant_order() {
    // `per_move_checks` counts moves in an array indexed by the discriminant
    for (i, k) in super::KINDS.iter().enumerate() {
        assert_eq!(*k as usize, i, "{k:?}");
    }
}

/// A program for the sweep's run tests: `beads` straight beads laid at A = C = 0 in a 20 mm
/// box, then `passes` straight passes at one rotation each (A and C from small sets, so some
/// follow each other at the same rotation), split into moves that sometimes extrude. Heights
/// are drawn so that some passes go through the beads (findings) and some clear them.
fn sweep_program(seed: u64, beads: usize, passes: usize) -> String {
    use std::fmt::Write as _;
    let mut next = crate::unit_rng(seed);
    let kin = Kinematics::from_config(&Profile::embedded_default().kinematics);
    let mut g = String::from("G21\nG90\nM83\n");
    let line_to = |g: &mut String, p: Vector3<f64>, a: f64, c: f64, e: bool| {
        let m = kin.forward(&Point3::from(p), a, c);
        let _ = write!(g, "G1 X{:.3} Y{:.3} Z{:.3} A{a:.3} C{c:.3}", m.x, m.y, m.z);
        if e {
            let _ = write!(g, " E0.05");
        }
        let _ = writeln!(g, " F1200");
    };
    // each pass starts from 30 mm over the part: up from the last pass's end, over, down
    let mut last: Option<(Vector3<f64>, f64, f64)> = None;
    let mut straight = |g: &mut String, next: &mut dyn FnMut() -> f64, a: f64, c: f64, z: f64| {
        let p0 = Vector3::new(20.0 * next(), 20.0 * next(), z);
        let d = Vector3::new(next() - 0.5, next() - 0.5, 0.0).normalize();
        let len = 5.0 + 15.0 * next();
        if let Some((p, la, lc)) = last {
            line_to(g, Vector3::new(p.x, p.y, 30.0), la, lc, false);
        }
        line_to(g, Vector3::new(p0.x, p0.y, 30.0), a, c, false);
        line_to(g, p0, a, c, false);
        let moves = 1 + (next() * 6.0) as usize;
        let mut end = p0;
        for k in 1..=moves {
            let e = next() < 0.6;
            end = p0 + d * (len * k as f64 / moves as f64);
            // now and then a ramp (samples laid down over and under the pass's later tips)
            if next() < 0.3 {
                end.z += 3.0 * (next() - 0.5);
            }
            line_to(g, end, a, c, e);
        }
        last = Some((end, a, c));
    };
    // the beads bottom up, so that laying them meets nothing
    let mut heights: Vec<f64> = (0..beads).map(|_| 1.0 + 4.0 * next()).collect();
    heights.sort_by(f64::total_cmp);
    for z in heights {
        straight(&mut g, &mut next, 0.0, 0.0, z);
    }
    for _ in 0..passes {
        let a = [0.0, 0.0, 0.0, 20.0][(next() * 4.0) as usize % 4];
        let c = [0.0, 30.0, 90.0, 200.0][(next() * 4.0) as usize % 4];
        // through the beads, or over them
        let z = if next() < 0.4 {
            5.5 * next()
        } else {
            6.0 + 6.0 * next()
        };
        straight(&mut g, &mut next, a, c, z);
    }
    g
}

/// The sweep's findings and counts, with or without its runs at one rotation.
fn sweep_findings(
    text: &str,
    runs: bool,
) -> (Vec<Finding>, BTreeMap<FindingKind, usize>, (usize, usize)) {
    let profile = Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    let replay = parse::parse(text);
    let mut f = Findings::new(100_000);
    let n = collisions_with(
        &replay,
        &profile,
        &kin,
        &CheckOptions::default(),
        &mut f,
        runs,
    );
    (f.list, f.counts, n)
}

proptest::proptest! {
    #![proptest_config(crate::proptest_config(200))]
    /// The sweep's shortcuts (runs at one rotation: candidates gathered once per run, samples
    /// laid down during it offered as they come; the cone tested slice by slice first) find
    /// what querying the grid over each solid's whole box at every position finds: the same
    /// findings, in the same order, with the same messages.
    #[test]
    fn sweep_runs_find_what_every_query_finds(
        seed in 0u64..u64::MAX, beads in 1usize..12, passes in 1usize..16,
    ) {
        let text = sweep_program(seed, beads, passes);
        let with = sweep_findings(&text, true);
        let without = sweep_findings(&text, false);
        proptest::prop_assert_eq!(with, without, "{}", text);
    }
}

/// The run tests' programs do what they are for: among them, runs that meet material (the
/// collision found inside a run at one rotation) and runs that clear it.
#[test]
fn sweep_run_programs_meet_and_clear_material() {
    let (mut met, mut clear) = (0, 0);
    for seed in 0..60u64 {
        let (found, _, _) = sweep_findings(&sweep_program(seed, 6, 2), true);
        if found.iter().any(|f| f.kind == FindingKind::Collision) {
            met += 1;
        } else {
            clear += 1;
        }
    }
    assert!(met >= 5 && clear >= 5, "met {met}, clear {clear}");
}

proptest::proptest! {
    #![proptest_config(crate::proptest_config(20000))]
    /// Every tip-frame point inside the (grown) nozzle cone lies in one of its slices, for the
    /// default head and for any cone a profile may give (one narrowing upwards included).
    #[test]
    fn cone_slices_hold_the_cone(
        x in -6.0..6.0f64, y in -6.0..6.0f64, z in -0.5..11.0f64, edge in proptest::bool::ANY,
        own in proptest::bool::ANY, tip_d in 0.2..10.0f64, top_d in 0.2..10.0f64,
        len in 1.0..10.0f64,
    ) {
        let mut profile = Profile::embedded_default();
        if own {
            profile.head.nozzle_tip_diameter = tip_d;
            profile.head.nozzle_diameter = top_d;
            profile.head.nozzle_length = len;
        }
        let head = HeadGeom::from_profile(&profile);
        // half the cases on the cone's surface, where a slice a hair too narrow would fail
        let q = if edge {
            let r = head.head.cone_radius_at(z) + head.grow_cone;
            let n = x.hypot(y).max(1e-9);
            Vector3::new(x / n * r, y / n * r, z)
        } else {
            Vector3::new(x, y, z)
        };
        if head.contains(Solid::Cone, &q) {
            let slices = head.cone_slices();
            proptest::prop_assert!(
                slices.iter().any(|(lo, hi)| (0..3).all(|k| q[k] >= lo[k] && q[k] <= hi[k])),
                "{:?} in none of {:?}", q, slices
            );
        }
    }
}

/// The sweep's positions along a path lie one every 0.5 mm of motion across its moves, not
/// ceil(length / 0.5) in each: a path of 50 straight moves of 1.0065 mm (an axial move's length
/// on the arc fixtures) after one travel takes 1 (the travel's end, the program's first move) +
/// 3 (the path's first move, in equal steps) + 98 (the 49 later moves' 49.3185 mm carried on in
/// steps of 0.5 mm) + 1 (the path's end) positions, where each move in its own steps took 150.
/// A path's end is a position wherever its last move stops: the same path one move shorter
/// takes 1 + 3 + 96 (48.312 mm carried on) + 1.
#[test]
fn sweep_positions_follow_the_path_across_moves() {
    use std::fmt::Write as _;
    let profile = Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    let program = |moves: usize| {
        let mut g = String::from("G21\nG90\nM83\n");
        let at = |g: &mut String, x: f64, e: bool| {
            let m = kin.forward(&Point3::new(x, 5.0, 20.0), 0.0, 0.0);
            let _ = write!(g, "G1 X{:.4} Y{:.4} Z{:.4} A0 C0", m.x, m.y, m.z);
            let _ = writeln!(g, "{} F1200", if e { " E0.05" } else { "" });
        };
        at(&mut g, 0.0, false);
        for k in 1..=moves {
            at(&mut g, 1.0065 * k as f64, true);
        }
        g
    };
    let (_, _, (samples, positions)) = sweep_findings(&program(50), true);
    assert_eq!(positions, 1 + 3 + 98 + 1);
    assert!(samples > 100, "{samples} bead samples");
    let (_, _, (_, positions)) = sweep_findings(&program(49), true);
    assert_eq!(positions, 1 + 3 + 96 + 1);
}
