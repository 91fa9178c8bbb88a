use super::*;
use crate::kinematics::orient::{nearest_directions, orient_path};
use crate::slicing::PathPoint;
use nalgebra::Unit;
use proptest::prelude::*;

/// A table-tilting machine with the pivot at the origin and no table offset.
fn plain_kin() -> Kinematics {
    Kinematics {
        a_axis: crate::profile::AAxis::X,
        pivot: Vector3::zeros(),
        table_offset: 0.0,
        a_sign: 1.0,
        c_sign: 1.0,
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(9), cases: 64, ..ProptestConfig::default() })]
    /// The grid finds a point inside the head exactly when a brute-force scan does.
    #[test]
    fn first_hit_agrees_with_a_scan(
        seed in 0u64..1000, a in -130.0..130.0f64, c in -360.0..360.0f64,
        tx in -20.0..20.0f64, ty in -20.0..20.0f64, tz in -5.0..40.0f64,
    ) {
        let profile = Profile::embedded_default();
        let shape = HeadShape::new(&profile);
        let mut obs = Obstacles::new();
        let mut pts = Vec::new();
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut rnd = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64) * 80.0 - 40.0
        };
        let kin = plain_kin();
        let r = *kin.rotation(a, c).matrix();
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        for k in 0..1200 {
            // scattered points, and a polyline's worth of close ones (cells, blocks and runs of
            // them with several members); laid down along no direction, a random one, or one
            // near the nozzle axis searched with (where the cells' slabs prune)
            let p = if k % 2 == 0 {
                Vector3::new(rnd(), rnd(), rnd() + 20.0)
            } else {
                let t = k as f64 * 0.05;
                Vector3::new(10.0 * t.cos(), 10.0 * t.sin(), t + rnd() * 0.05)
            };
            let kind = if k % 3 == 0 { ObstacleKind::Table } else { ObstacleKind::Support };
            let along = match k % 3 {
                0 => Vector3::zeros(),
                1 => Vector3::new(rnd(), rnd(), rnd()) / 40.0,
                _ => up + Vector3::new(rnd(), rnd(), rnd()) / 200.0,
            };
            obs.insert_along(p, &along, kind);
            pts.push(p);
        }
        // and a polyline whose consecutive points share cells, inserted as a batch (the bounds
        // settled once, after the last)
        let line: Vec<Vector3<f64>> = (0..400)
            .map(|k| {
                let t = k as f64 * 0.02;
                Vector3::new(-15.0 + 8.0 * t.cos(), 8.0 * t.sin(), 5.0 + 2.0 * t + rnd() * 0.02)
            })
            .collect();
        let ups: Vec<Vector3<f64>> = line.iter().map(|_| up + Vector3::new(rnd(), rnd(), rnd()) / 400.0).collect();
        obs.extend_along(line.iter().copied().zip(ups), ObstacleKind::EarlierPath);
        pts.extend(line);
        let tp = Vector3::new(tx, ty, tz);
        let scan = pts.iter().any(|p| shape.hit(&(r * (p - tp))).is_some());
        let got = obs.first_hit(&shape, &r, &tp);
        prop_assert_eq!(got.is_some(), scan);
        // and it is the first hit in the grid's visiting order (super-blocks, blocks, cells,
        // points, each in insertion order): skipping runs and groups changes nothing
        let first = obs.roots.iter().flat_map(|&si| obs.levels[2][si as usize].members.iter())
            .flat_map(|&bi| obs.levels[1][bi as usize].members.iter())
            .flat_map(|&ci| obs.levels[0][ci as usize].members.iter())
            .find_map(|&pi| {
                let d = obs.pts[pi as usize] - tp;
                if up.dot(&d) <= shape.above {
                    return None;
                }
                let q = r * d;
                shape.hit(&q).map(|part| (part, obs.kind[pi as usize], q))
            });
        prop_assert_eq!(got, first);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(11), cases: 64, ..ProptestConfig::default() })]
    /// Absorbing a grid (a cell at a time) builds the very structure that inserting its points
    /// one by one after the others builds: the same cells, blocks and super-blocks in the same
    /// order, the same members, runs and bounds to the bit, and the kinds as asked.
    #[test]
    fn absorb_is_insertion_in_order(seed in 0u64..1000, split in 0usize..900, relabel in proptest::bool::ANY) {
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut rnd = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        // scattered points and polylines through shared cells, blocks and super-blocks
        // (each laid down along a direction of its own: the cells' slabs are grown to the
        // same bits either way too)
        let pts: Vec<(Vector3<f64>, Vector3<f64>, ObstacleKind)> = (0..900)
            .map(|k| {
                let kind = [ObstacleKind::Table, ObstacleKind::Support, ObstacleKind::EarlierPath][k % 3];
                let p = if k % 4 == 0 {
                    Vector3::new(rnd() * 60.0 - 30.0, rnd() * 60.0 - 30.0, rnd() * 40.0)
                } else {
                    let t = (k % 300) as f64 * 0.04 + (k / 300) as f64;
                    Vector3::new(12.0 * t.cos(), 12.0 * t.sin(), 3.0 * t + rnd() * 0.1)
                };
                (p, Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5), kind)
            })
            .collect();
        let mut all = Obstacles::new();
        for (p, up, kind) in &pts {
            all.insert_along(*p, up, *kind);
        }
        let (head, tail) = pts.split_at(split);
        let mut a = Obstacles::new();
        for (p, up, kind) in head {
            a.insert_along(*p, up, *kind);
        }
        let mut b = Obstacles::new();
        for (p, up, kind) in tail {
            b.insert_along(*p, up, *kind);
        }
        let kind = relabel.then_some(ObstacleKind::EarlierLayer);
        a.absorb(&b, kind);
        if let Some(k) = kind {
            all.kind[split..].iter_mut().for_each(|x| *x = k);
        }
        prop_assert!(a == all);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(10), cases: 96, ..ProptestConfig::default() })]
    /// `transition_z` (cubes skipped by their height and by the lowest head part that can pass
    /// over them, the slice by z when A stays horizontal) is bit for bit the scan of every point
    /// through `need` at every step of the turn and over the travel.
    #[test]
    fn transition_z_agrees_with_a_scan(
        seed in 0u64..1000, horizontal in proptest::bool::ANY,
        a0 in -100.0..100.0f64, a1 in -100.0..100.0f64, c0 in -200.0..200.0f64, dc in -40.0..40.0f64,
        fx in -30.0..30.0f64, fy in -30.0..30.0f64, tx in -30.0..30.0f64, ty in -30.0..30.0f64,
        fz in 0.0..60.0f64,
    ) {
        let profile = Profile::embedded_default();
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut rnd = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        // a pipe's surface (r 12 mm, 60 mm long, its base on the table) and a table disc
        let mut pts: Vec<Point3<f64>> = Vec::new();
        for _ in 0..1500 {
            let (phi, z) = (std::f64::consts::TAU * rnd(), 60.0 * rnd());
            pts.push(Point3::new(12.0 * phi.cos(), 12.0 * phi.sin(), z + 3.0));
        }
        pts.extend(table_points(&profile, 4.0, true));
        let clear = Clearance::new(pts.iter().copied(), &profile);
        let kin = Kinematics {
            a_axis: crate::profile::AAxis::X,
            pivot: Vector3::new(0.0, 0.0, 40.0),
            table_offset: 5.0,
            a_sign: 1.0,
            c_sign: 1.0,
        };
        let (a0, a1) = if horizontal { (90.0, 90.0) } else { (a0, a1) };
        let from = Axes { x: fx, y: fy, z: fz, a: a0, c: c0 };
        let to = Point3::new(tx, ty, fz - 5.0);
        let (a, c) = (a1, c0 + dc);
        let got = clear.transition_z(&kin, from, (a, c), &to);
        // the scan: every point through `need` at every pose of the turn and the travel
        let here = (from.x, from.y);
        let mut top = f64::NEG_INFINITY;
        for (r, off, b) in turn_poses(&kin, from, (a, c), &to) {
            for p in &clear.points {
                clear.need(&(r * p.coords + off), here, b, &mut top);
            }
        }
        let want = if top.is_finite() { top + clear.margin } else { f64::NEG_INFINITY };
        prop_assert_eq!(got.to_bits(), want.to_bits(), "got {} want {}", got, want);
    }
}

/// A point that joins a cell after others widens the runs that hold the cell (and its block and
/// super-block): in a cell whose first point lies below the tip plane, a later one inside the
/// nozzle cone is still found.
#[test]
fn a_later_point_of_a_cell_is_found() {
    let profile = Profile::embedded_default();
    let shape = HeadShape::new(&profile);
    let kin = plain_kin();
    let r = *kin.rotation(0.0, 0.0).matrix();
    let mut obs = Obstacles::new();
    // earlier groups in the same runs, below the tip plane
    for k in 0..20 {
        obs.insert(
            Vector3::new(1.6 * k as f64 - 16.0, 0.1, 0.05),
            ObstacleKind::EarlierPath,
        );
    }
    obs.insert(Vector3::new(0.1, 0.1, 0.05), ObstacleKind::EarlierPath);
    assert!(obs.first_hit(&shape, &r, &Vector3::zeros()).is_none());
    // the same cell, 1.35 mm higher: inside the cone
    obs.insert(Vector3::new(0.1, 0.1, 1.4), ObstacleKind::Support);
    let hit = obs.first_hit(&shape, &r, &Vector3::zeros());
    assert_eq!(
        hit.map(|h| (h.0, h.1)),
        Some((HeadPart::Cone, ObstacleKind::Support))
    );
}

#[test]
fn head_parts_and_growth() {
    let profile = Profile::embedded_default();
    let s = HeadShape::new(&profile);
    let h = &profile.head;
    // just above the tip plane on the axis: the cone; below it: nothing
    assert_eq!(s.hit(&Vector3::new(0.0, 0.0, 0.5)), Some(HeadPart::Cone));
    assert_eq!(s.hit(&Vector3::new(0.0, 0.0, 0.1)), None);
    // the heater block's corner, grown by half a bead and the margin
    let g = 0.5 * profile.process.path_width + BOX_MARGIN_MM;
    let z = h.nozzle_length + 1.0;
    let x = 0.5 * h.heater_block[0] + g - 1e-6;
    assert_eq!(s.hit(&Vector3::new(x, 0.0, z)), Some(HeadPart::Block));
    assert_eq!(s.hit(&Vector3::new(x + 2e-6, 0.0, z)), None);
    // the carriage, and a longer nozzle lifts it
    let zc = h.carriage_z().0 + 1.0;
    assert_eq!(
        s.hit(&Vector3::new(25.0, 0.0, zc)),
        Some(HeadPart::Carriage)
    );
    let longer = s.with_nozzle_length(h.nozzle_length + 5.0);
    assert_eq!(longer.hit(&Vector3::new(25.0, 0.0, zc)), None);
}

/// A point in a grown box's corner is inside the head, and no sphere round it is ruled out:
/// the lateral pre-test reaches the corner's half diagonal (it stopped g·(√2 − 1) short of
/// it, so obstacles there went untested).
#[test]
fn the_grown_corners_are_in_reach() {
    let profile = Profile::embedded_default();
    let s = HeadShape::new(&profile);
    let h = &profile.head;
    let g = 0.5 * profile.process.path_width + BOX_MARGIN_MM;
    for (size, (z0, z1)) in [(h.carriage, h.carriage_z()), (h.heater_block, h.block_z())] {
        let q = Vector3::new(
            0.5 * size[0] + g - 1e-3,
            0.5 * size[1] + g - 1e-3,
            0.5 * (z0 + z1),
        );
        assert!(s.hit(&q).is_some(), "{q:?}");
        assert!(!s.misses_sphere(&q, 1e-3), "{q:?}");
        assert!(!s.misses_box(&q, &Vector3::repeat(1e-3)), "{q:?}");
    }
}

/// A straight row of points along +Y, normals +X (the nozzle on the normal needs A = 90°),
/// and a post of material standing beside the middle of the row: the least-lean pose hits
/// it, the planner leans the nozzle away within the budget, easing in and out; with the
/// post over the row itself no orientation is clear.
#[test]
fn leans_around_a_post_or_refuses() {
    let profile = Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    let side = TiltSide::new(90.0, profile.limits.a);
    let shape = HeadShape::new(&profile);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let budget = profile.head.lean_budget_deg(profile.process.layer_height);
    let points: Vec<PathPoint> = (0..41)
        .map(|i| PathPoint {
            tip: Point3::new(10.0, 0.0, i as f64),
            normal: Unit::new_normalize(Vector3::x()),
        })
        .collect();
    let nominal = orient_path(&kin, &points, side, flat_r, 0.0);
    let dirs = nearest_directions(&points, side);
    let test = PoseTest {
        kin: &kin,
        shape: &shape,
        lift: Vector3::zeros(),
        side,
        flat_r,
        budget_deg: budget,
        ignore_mm: 5.0,
    };
    // nothing there: the nominal stays
    let empty = Obstacles::new();
    assert_eq!(
        avoid_path(&test, &nominal, &dirs, false, &[&empty]),
        Ok(None)
    );
    // a post 8 mm off the tip, from 6 mm to 8 mm above the surface at z = 20: inside the
    // heater block of the upright nozzle, not of one leaning away from it
    let mut post = Obstacles::new();
    let p_at = |o: &Oriented| kin.forward_dir(&Vector3::x(), o.a_deg, o.c_deg);
    assert!((p_at(&nominal[20]) - Vector3::z()).norm() < 1e-9);
    for k in 0..=10 {
        let h = 6.5 + 0.2 * k as f64;
        for dz in [-0.5, 0.0, 0.5] {
            post.insert(
                Vector3::new(10.0 + h, 8.5, 20.0 + dz),
                ObstacleKind::EarlierPath,
            );
        }
    }
    let av = avoid_path(&test, &nominal, &dirs, false, &[&post])
        .expect("a clear orientation within the budget")
        .expect("the nominal collides");
    assert!(av.moved > 0 && av.max_excess_deg <= budget + 1e-9);
    // every chosen pose is clear, and the change from point to point is gradual
    let chosen =
        crate::kinematics::orient::orient_directions(&kin, &points, &av.dirs, side, flat_r, 0.0);
    for (i, o) in chosen.iter().enumerate() {
        let lean = o.lean_deg.to_radians();
        assert!(
            test.hit(
                &shape,
                &nominal[i],
                lean,
                o.a_deg,
                o.c_deg,
                &[&post],
                &[],
                0.0
            )
            .is_none(),
            "point {i}"
        );
    }
    for w in chosen.windows(2) {
        assert!(
            (w[1].lean_deg - w[0].lean_deg).abs() <= 2.0 * budget / TILTS as f64,
            "{w:?}"
        );
    }
    // far from the post the nozzle is back on the normal
    assert!(chosen[0].lean_deg < 1e-9 && chosen[40].lean_deg < 1e-9);
    // material right over the surface, 1 mm above it where the tip will be: refused
    let mut wall = Obstacles::new();
    for dy in [-0.4, 0.0, 0.4] {
        wall.insert(Vector3::new(11.0, dy, 20.0), ObstacleKind::Support);
    }
    let blocked = avoid_path(&test, &nominal, &dirs, false, &[&wall]).unwrap_err();
    assert!(blocked.iter().any(|b| b.index == 20));
    assert!(blocked
        .iter()
        .all(|b| b.part == HeadPart::Cone && b.kind == ObstacleKind::Support));
}

/// A path around half a circle with the normals inward (the inner side of a very tight
/// bend): at its end its own start stands 20 mm up the nozzle axis, in the carriage, and the
/// planner sees it (nothing else is there).
#[test]
fn a_path_meets_its_own_earlier_stretch() {
    let profile = Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    let side = TiltSide {
        sign: 1.0,
        a_max_deg: 180.0,
    };
    let shape = HeadShape::new(&profile);
    let flat_r = 0.5 * profile.head.nozzle_tip_diameter;
    let points: Vec<PathPoint> = (0..=31)
        .map(|i| {
            let phi = std::f64::consts::PI * i as f64 / 31.0;
            let (c, s) = (phi.cos(), phi.sin());
            PathPoint {
                // centred off the rotary axes, so the machine tip moves along the path
                // (the stretch ignored is measured in machine X/Y/Z, as `check` does)
                tip: Point3::new(10.0 * c, 0.0, 40.0 + 10.0 * s),
                normal: Unit::new_normalize(Vector3::new(-c, 0.0, -s)),
            }
        })
        .collect();
    let nominal = orient_path(&kin, &points, side, flat_r, 0.0);
    let dirs = nearest_directions(&points, side);
    let test = PoseTest {
        kin: &kin,
        shape: &shape,
        lift: Vector3::zeros(),
        side,
        flat_r,
        budget_deg: profile.head.lean_budget_deg(profile.process.layer_height),
        ignore_mm: 5.0,
    };
    let empty = Obstacles::new();
    match avoid_path(&test, &nominal, &dirs, false, &[&empty]) {
        Ok(None) => panic!("the path's own stretch was not seen"),
        Ok(Some(av)) => assert!(av.moved > 0),
        Err(blocked) => {
            assert!(
                blocked.iter().all(|b| b.kind == ObstacleKind::ThisPath),
                "{blocked:?}"
            );
            assert!(blocked.iter().any(|b| b.index == 31));
        }
    }
}

/// Obstacles for the run tests: scattered points, a helix of close ones (cells, blocks and runs
/// of several members), a flat disc like the table's, seeded, and `near` (beads beside the
/// tips, just under and over the height where they start to count).
fn scattered_obstacles(seed: u64, near: &[Vector3<f64>], up: &Vector3<f64>) -> Obstacles {
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut rnd = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut obs = Obstacles::new();
    for k in 0..900 {
        let p = if k % 2 == 0 {
            Vector3::new(rnd() * 80.0 - 40.0, rnd() * 80.0 - 40.0, rnd() * 60.0)
        } else {
            let t = k as f64 * 0.05;
            Vector3::new(10.0 * t.cos(), 10.0 * t.sin(), t + rnd() * 0.05)
        };
        obs.insert(p, ObstacleKind::Support);
    }
    let disc: Vec<Vector3<f64>> = (0..40)
        .flat_map(|i| (0..40).map(move |j| (i, j)))
        .map(|(i, j)| Vector3::new(-60.0 + 3.0 * i as f64, -60.0 + 3.0 * j as f64, -2.0))
        .filter(|p| p.x.hypot(p.y) < 60.0)
        .collect();
    obs.extend(disc, ObstacleKind::Table);
    // the beads beside the tips laid down along about the nozzle axis (their cells' slabs
    // bound their heights within a few hundredths of a millimetre there)
    let along: Vec<(Vector3<f64>, Vector3<f64>)> = near
        .iter()
        .map(|p| {
            (
                *p,
                up + Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) / 100.0,
            )
        })
        .collect();
    obs.extend_along(along, ObstacleKind::EarlierPath);
    obs
}

/// Points round each tip, `up` its nozzle axis: `shape.above` − 0.3 to + 0.6 mm over it and up
/// to 1.5 mm off the axis (inside the cone's grown radius or just out of it), seeded.
fn beside_tips(
    tips: &[Vector3<f64>],
    up: &Vector3<f64>,
    above: f64,
    seed: u64,
) -> Vec<Vector3<f64>> {
    let side = up.cross(&Vector3::new(0.31, 0.57, 0.76)).normalize();
    let other = up.cross(&side);
    tips.iter()
        .enumerate()
        .flat_map(|(k, tp)| {
            (0..3).map(move |j| {
                let u = ((seed as usize + 7 * k + 3 * j) % 10) as f64 / 10.0;
                let h = above - 0.3 + 0.9 * u;
                let off = 1.5 * ((j * 5 + k) % 7) as f64 / 7.0;
                let phi = u * 6.0 + j as f64;
                tp + up * h + (side * phi.cos() + other * phi.sin()) * off
            })
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(13), cases: 64, ..ProptestConfig::default() })]
    /// Searching only the blocks `reachable_blocks` keeps for a run of tips, at one rotation
    /// or at rotations up to a few degrees apart (searched at the middle one's, with their
    /// spread), gives `first_hit`'s answer at every tip of the run at its own rotation: the
    /// same point, part and kind.
    #[test]
    fn the_blocks_a_run_can_reach_hold_every_hit(
        seed in 0u64..1000, a in -130.0..130.0f64, c in -360.0..360.0f64,
        tx in -30.0..30.0f64, ty in -30.0..30.0f64, tz in -5.0..50.0f64,
        dx in -8.0..8.0f64, dy in -8.0..8.0f64, dz in -8.0..8.0f64, alone in proptest::bool::ANY, level in proptest::bool::ANY,
        height in -0.05..0.25f64, lateral in 0.0..1.2f64, turn in prop_oneof![Just(0.0), -3.0..3.0f64],
    ) {
        let profile = Profile::embedded_default();
        let shape = HeadShape::new(&profile);
        // tip k at A, C turned by up to `turn` degrees (A one way, C the other, unevenly)
        let rots: Vec<Matrix3<f64>> = (0..12)
            .map(|k| {
                let t = k as f64 / 11.0;
                *plain_kin().rotation(a + turn * t, c - turn * t * t).matrix()
            })
            .collect();
        let r = rots[rots.len() / 2];
        let spread = rotation_spread(&r, &rots);
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let tips: Vec<Vector3<f64>> = (0..12)
            .map(|k| {
                let t = k as f64 / 11.0;
                // along a segment (across the nozzle axis when `level`, as a straight pipe's
                // path is), a little off it now and then
                let d = Vector3::new(dx, dy, dz);
                let d = if level { d - up * up.dot(&d) } else { d };
                Vector3::new(tx, ty, tz) + d * t + up * (0.03 * (k % 3) as f64)
            })
            .collect();
        let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
        let mut floor = f64::INFINITY;
        for tp in &tips {
            lo = lo.inf(tp);
            hi = hi.sup(tp);
            floor = floor.min(up.dot(tp));
        }
        // the beads beside the tips in the cloud, or alone (where they alone can be met)
        let beside = beside_tips(&tips[..6], &up, shape.above, seed);
        let obs = if alone {
            // one bead alone in its block, a hair under or over the height that counts at
            // its tip, on the nozzle axis or off it
            let mut obs = Obstacles::new();
            let tp = tips[seed as usize % tips.len()];
            let off = up.cross(&Vector3::new(0.31, 0.57, 0.76)).normalize() * lateral;
            // (laid down along the middle pose's nozzle axis: its cell's slab is its height
            // there to the bit, so only the spread's allowance keeps it for the others)
            obs.insert_along(tp + up * (shape.above + height) + off, &up, ObstacleKind::EarlierPath);
            obs
        } else {
            scattered_obstacles(seed, &beside, &up)
        };
        let mut blocks = Vec::new();
        obs.reachable_blocks(&shape, &r, spread, floor, &lo, &hi, &mut blocks);
        for (tp, rk) in tips.iter().zip(&rots) {
            prop_assert_eq!(obs.first_hit_in(&blocks, &shape, rk, tp), obs.first_hit(&shape, rk, tp));
        }
    }
}

/// The spread of rotations bounds how far they move a vector (|qv − rv| ≤ spread·|v|), and is
/// not much more than the angle between them (2 sin(θ/2), the least such bound).
#[test]
fn the_rotation_spread_bounds_the_motion() {
    let kin = plain_kin();
    for k in 0..200 {
        let (a, c) = (-120.0 + 1.2 * k as f64, 7.0 * k as f64);
        let (da, dc) = (0.01 * (k % 7) as f64, -0.02 * (k % 5) as f64);
        let r = *kin.rotation(a, c).matrix();
        let q = *kin.rotation(a + da, c + dc).matrix();
        let spread = rotation_spread(&r, &[q]);
        let theta = ((((q * r.transpose()).trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos();
        assert!(
            spread >= 2.0 * (theta / 2.0).sin() - 1e-12,
            "{spread} {theta}"
        );
        assert!(
            spread <= 2.0 * (theta / 2.0).sin() * 1.0001 + 1e-9,
            "{spread} {theta}"
        );
        for j in 0..20 {
            let v = Vector3::new(
                (j as f64).sin(),
                (2.0 * j as f64).cos(),
                0.3 * j as f64 - 3.0,
            );
            assert!((q * v - r * v).norm() <= spread * v.norm() + 1e-12);
        }
    }
    assert_eq!(
        rotation_spread(&Matrix3::identity(), &[Matrix3::identity()]),
        0.0
    );
}

/// Over many seeds, some runs meet obstacles and some do not, and the kept blocks are fewer
/// than all (so the property above tests both answers and the pruning does something).
#[test]
fn runs_meet_obstacles_and_the_search_prunes() {
    let profile = Profile::embedded_default();
    let shape = HeadShape::new(&profile);
    let obs = scattered_obstacles(3, &[], &Vector3::z());
    let all_blocks = obs.levels[1].len();
    let (mut met, mut clear, mut pruned) = (0, 0, 0);
    for k in 0..200 {
        let (a, c) = (-120.0 + 1.2 * k as f64, 7.0 * k as f64);
        let r = *plain_kin().rotation(a, c).matrix();
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // in the cloud, or (at k % 4 == 3) far beside it
        let off = if k % 4 == 3 { 300.0 } else { 0.0 };
        let tp = Vector3::new(
            -20.0 + 0.2 * k as f64 + off,
            10.0 - 0.1 * k as f64,
            5.0 + 0.2 * k as f64,
        );
        let mut blocks = Vec::new();
        obs.reachable_blocks(&shape, &r, 0.0, up.dot(&tp), &tp, &tp, &mut blocks);
        if blocks.len() < all_blocks {
            pruned += 1;
        }
        match obs.first_hit(&shape, &r, &tp) {
            Some(h) => {
                met += 1;
                assert_eq!(obs.first_hit_in(&blocks, &shape, &r, &tp), Some(h));
            }
            None => clear += 1,
        }
    }
    assert!(
        met > 10 && clear > 10 && pruned > 100,
        "{met} {clear} {pruned}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(17), cases: 48, ..ProptestConfig::default() })]
    /// A run of poses at one A and C, or at A and C turning by up to a few degrees along it,
    /// tested together (the obstacles' blocks found once, the path's own samples ruled out at
    /// once when none can rise over the lowest tip) collides exactly where `PoseTest::hit`
    /// says pose by pose.
    #[test]
    fn a_run_near_one_rotation_collides_where_each_pose_does(
        seed in 0u64..1000, a in -100.0..100.0f64, c in -360.0..360.0f64,
        y0 in -20.0..20.0f64, z0 in 0.0..40.0f64, rise in -3.0..3.0f64, ignore in 0.5..6.0f64,
        turn in prop_oneof![Just(0.0), -2.0..2.0f64],
    ) {
        let profile = Profile::embedded_default();
        let shape = HeadShape::new(&profile);
        let kin = plain_kin();
        let test = run_pose_test(&kin, &shape, &profile, Vector3::new(0.0, 0.0, 1.5), ignore);
        let normal = Vector3::new(0.3, -0.2, 1.0).normalize();
        let nominal: Vec<Oriented> = (0..20)
            .map(|k| {
                let surface = Point3::new(-10.0 + 1.0 * k as f64, y0, z0 + rise * k as f64 / 19.0);
                let t = k as f64 / 19.0;
                Oriented {
                    tip: surface,
                    surface,
                    normal,
                    a_deg: a + turn * t,
                    c_deg: c + 0.5 * turn * t * t,
                    lean_deg: 3.0 * (k % 4) as f64,
                    forced_lean_deg: 0.0,
                    normal_from_c_axis_deg: 0.0,
                }
            })
            .collect();
        let r = *kin.rotation(a, c).matrix();
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let tips: Vec<Vector3<f64>> = nominal
            .iter()
            .map(|o| (o.surface + o.normal * (test.flat_r * o.lean_deg.to_radians().sin()) + test.lift).coords)
            .collect();
        // beads beside the last tips alone: the first poses can only meet their own samples
        let mut obs = Obstacles::new();
        obs.extend(beside_tips(&tips[14..], &up, shape.above, seed), ObstacleKind::EarlierPath);
        // the path's own samples in print order with their lengths (1 mm apart), each pose's
        // a prefix: sample k over the tip two poses on, just under or over the height that
        // counts and a little off the nozzle axis
        let side = up.cross(&Vector3::new(0.31, 0.57, 0.76)).normalize();
        let own: Vec<(Vector3<f64>, f64)> = (0..nominal.len())
            .map(|k| {
                let h = shape.above - 0.3 + 0.9 * ((k * 3 + seed as usize) % 10) as f64 / 10.0;
                let p = tips[(k + 2).min(nominal.len() - 1)] + up * h + side * (0.5 * (k % 3) as f64);
                (p, k as f64)
            })
            .collect();
        let owns: Vec<&[(Vector3<f64>, f64)]> = (0..nominal.len()).map(|k| &own[..k]).collect();
        let grids = [&obs];
        let poses: Vec<_> = nominal
            .iter()
            .enumerate()
            .map(|(k, o)| (o, owns[k], k as f64))
            .collect();
        let rots: Vec<Matrix3<f64>> = nominal
            .iter()
            .map(|o| *kin.rotation(o.a_deg, o.c_deg).matrix())
            .collect();
        let mut among = vec![Vec::new(); 1];
        let mut got = Vec::new();
        test.hits_near_rotation(&shape, &poses, &rots, &grids, &mut among, &mut got);
        let want: Vec<bool> = nominal
            .iter()
            .enumerate()
            .map(|(k, o)| {
                test.hit(&shape, o, o.lean_deg.to_radians(), o.a_deg, o.c_deg, &grids, owns[k], k as f64)
                    .is_some()
            })
            .collect();
        prop_assert_eq!(got, want);
    }
}

/// The pose test of the run tests: the profile's tilt side, a 0.4 mm half flat, a 20° lean
/// budget, `lift` from the part frame to the table frame, `ignore_mm` of the path's own stretch.
fn run_pose_test<'a>(
    kin: &'a Kinematics,
    shape: &'a HeadShape,
    profile: &Profile,
    lift: Vector3<f64>,
    ignore_mm: f64,
) -> PoseTest<'a> {
    PoseTest {
        kin,
        shape,
        lift,
        side: TiltSide::new(profile.process.tilt, profile.limits.a),
        flat_r: 0.4,
        budget_deg: 20.0,
        ignore_mm,
    }
}

/// Tips a hair apart at rotations turning by `turn_deg` (A one way, C the other), and the
/// rotations: the run the two tests below search at its middle rotation.
fn turning_run(a: f64, c: f64, turn_deg: f64) -> (Vec<Vector3<f64>>, Vec<Matrix3<f64>>) {
    let kin = plain_kin();
    (0..5)
        .map(|k| {
            let t = k as f64 / 4.0 - 0.5;
            (
                Vector3::new(3.0 + 0.001 * k as f64, -2.0, 10.0),
                *kin.rotation(a + turn_deg * t, c - turn_deg * t).matrix(),
            )
        })
        .unzip()
}

/// What a run's search takes from a [`turning_run`]: the middle pose's rotation and nozzle
/// axis, the tips' box, and the lowest tip along that axis.
fn run_frame(
    tips: &[Vector3<f64>],
    rots: &[Matrix3<f64>],
) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>, f64) {
    let r = rots[rots.len() / 2];
    let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
    let (lo, hi) = tips.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), t| (lo.inf(t), hi.sup(t)),
    );
    let floor = tips.iter().map(|t| up.dot(t)).fold(f64::INFINITY, f64::min);
    (r, up, lo, hi, floor)
}

/// The blocks [`Obstacles::reachable_blocks`] keeps for a [`turning_run`], searched at its
/// middle pose's rotation with the run's spread.
fn spread_blocks(
    obs: &Obstacles,
    shape: &HeadShape,
    tips: &[Vector3<f64>],
    rots: &[Matrix3<f64>],
) -> Vec<(u32, u32)> {
    let (r, _, lo, hi, floor) = run_frame(tips, rots);
    let mut blocks = Vec::new();
    obs.reachable_blocks(
        shape,
        &r,
        rotation_spread(&r, rots),
        floor,
        &lo,
        &hi,
        &mut blocks,
    );
    blocks
}

/// A bead laid down along the middle pose's nozzle axis a hair under the height that counts
/// there, beside the tip, in a run turning by 3°: its cell's slab puts it under the middle
/// pose's level to the bit, yet turned poses see it rise into the cone. The run's search
/// keeps its block (the slab's bound is raised by the spread's allowance as the box's is) and
/// finds it wherever `first_hit` does.
#[test]
fn a_bead_under_the_middle_pose_rises_into_a_turned_one() {
    let profile = Profile::embedded_default();
    let shape = HeadShape::new(&profile);
    let mut risen = 0;
    for k in 0..48 {
        let (a, c) = (-80.0 + 3.5 * k as f64, 17.0 * k as f64);
        let (tips, rots) = turning_run(a, c, 3.0);
        let up = run_frame(&tips, &rots).1;
        let side = up.cross(&Vector3::new(0.31, 0.57, 0.76)).normalize();
        let other = up.cross(&side);
        let phi = 0.7 * k as f64;
        let off = (side * phi.cos() + other * phi.sin()) * (0.3 + 0.3 * (k % 3) as f64 / 2.0);
        let p = tips[2] + up * (shape.above - 0.004) + off;
        let mut obs = Obstacles::new();
        obs.insert_along(p, &up, ObstacleKind::EarlierPath);
        let blocks = spread_blocks(&obs, &shape, &tips, &rots);
        for (tp, rk) in tips.iter().zip(&rots) {
            let want = obs.first_hit(&shape, rk, tp);
            risen += usize::from(want.is_some());
            assert_eq!(obs.first_hit_in(&blocks, &shape, rk, tp), want, "case {k}");
        }
    }
    assert!(risen > 0, "no turned pose met its bead");
}

/// A bead just inside a face of the carriage's grown box at the first pose of a run turning
/// by 3°: seen at the middle pose's rotation it lies up to a few millimetres outside, so only
/// the spread's growth keeps its block. With the spread the run's search finds it where
/// `first_hit` does; searched as if the run were at one rotation (spread 0), it is lost for
/// most of these poses (so the growth is what the property above rests on).
#[test]
fn the_spread_keeps_a_bead_the_middle_rotation_misses() {
    let profile = Profile::embedded_default();
    let shape = HeadShape::new(&profile);
    let (c0, c1) = shape.head.carriage_z();
    let (mut lost, mut cases) = (0, 0);
    for k in 0..60 {
        let (a, c) = (-90.0 + 3.0 * k as f64, 11.0 * k as f64);
        let (tips, rots) = turning_run(a, c, 3.0);
        let (r, _, lo, hi, floor) = run_frame(&tips, &rots);
        // inside the +x or −y face of the carriage, half way up it, at the first pose
        let q = if k % 2 == 0 {
            Vector3::new(
                0.5 * shape.head.carriage[0] + shape.grow - 0.01,
                1.0,
                0.5 * (c0 + c1),
            )
        } else {
            Vector3::new(
                -2.0,
                -(0.5 * shape.head.carriage[1] + shape.grow - 0.01),
                0.5 * (c0 + c1),
            )
        };
        let p = tips[0] + rots[0].transpose() * q;
        let mut obs = Obstacles::new();
        obs.insert(p, ObstacleKind::EarlierPath);
        let want = obs.first_hit(&shape, &rots[0], &tips[0]);
        assert_eq!(want.map(|h| h.0), Some(HeadPart::Carriage));
        let mut blocks = spread_blocks(&obs, &shape, &tips, &rots);
        assert_eq!(obs.first_hit_in(&blocks, &shape, &rots[0], &tips[0]), want);
        obs.reachable_blocks(&shape, &r, 0.0, floor, &lo, &hi, &mut blocks);
        cases += 1;
        if obs
            .first_hit_in(&blocks, &shape, &rots[0], &tips[0])
            .is_none()
        {
            lost += 1;
        }
    }
    assert!(lost * 2 > cases, "lost {lost} of {cases}");
}

/// The path's own sample just over the height that counts, inside the cone, at the first pose
/// of a run turning by 2°, and under that height at the middle pose's rotation: the run's
/// test meets it at that pose as `PoseTest::hit` does (were its rise under the spread left
/// out, it would seem to lie under the lowest tip and would not be tested).
#[test]
fn a_sample_that_rises_under_the_spread_is_met() {
    let profile = Profile::embedded_default();
    let shape = HeadShape::new(&profile);
    let kin = plain_kin();
    let test = run_pose_test(&kin, &shape, &profile, Vector3::zeros(), 1.0);
    let mut met = 0;
    for k in 0..40 {
        let (a, c) = (-80.0 + 4.0 * k as f64, 13.0 * k as f64);
        let (tips, rots) = turning_run(a, c, 2.0);
        let r = rots[rots.len() / 2];
        let up = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // the direction off the nozzle axis in which a point over the first tip stands lowest
        // at the middle rotation, and a point there just over the height that counts, inside
        // the cone's grown radius
        let z = shape.above + 0.002;
        let rad = 0.9 * (shape.head.cone_radius_at(z) + shape.grow_cone);
        let q = (0..72)
            .map(|j| {
                let phi = (5.0 * j as f64).to_radians();
                Vector3::new(rad * phi.cos(), rad * phi.sin(), z)
            })
            .min_by(|x, y| {
                let h = |q: &Vector3<f64>| up.dot(&(rots[0].transpose() * q));
                h(x).total_cmp(&h(y))
            })
            .unwrap_or_else(Vector3::zeros);
        let p = tips[0] + rots[0].transpose() * q;
        let floor = tips.iter().map(|t| up.dot(t)).fold(f64::INFINITY, f64::min);
        assert!(shape.hit(&q).is_some());
        if up.dot(&p) > floor + shape.above - 1e-6 {
            continue;
        }
        met += 1;
        let nominal: Vec<Oriented> = tips
            .iter()
            .zip(&rots)
            .map(|(t, _)| Oriented {
                tip: Point3::from(*t),
                surface: Point3::from(*t),
                normal: Vector3::z(),
                a_deg: 0.0,
                c_deg: 0.0,
                lean_deg: 0.0,
                forced_lean_deg: 0.0,
                normal_from_c_axis_deg: 0.0,
            })
            .collect();
        let own = [(p, -100.0)];
        let poses: Vec<_> = nominal.iter().map(|o| (o, &own[..], 0.0)).collect();
        let empty = Obstacles::new();
        let mut got = Vec::new();
        test.hits_near_rotation(
            &shape,
            &poses,
            &rots,
            &[&empty],
            &mut [Vec::new()],
            &mut got,
        );
        assert!(got[0], "pose 0 at A {a} C {c}");
        for ((t, rk), g) in tips.iter().zip(&rots).zip(&got) {
            let want = test.own_hit(&shape, rk, t, &own, 0.0).is_some();
            assert_eq!(*g, want);
        }
    }
    assert!(met > 20, "{met}");
}
