use super::*;
use approx::assert_relative_eq;

#[test]
fn a_path_goes_in_the_whole_turn_that_fits_limits_c() {
    // a path over 170°…185° fits [-180, 180] one turn down
    assert_eq!(fit_turn(170.0, 185.0, [-180.0, 180.0], 0.0), None);
    assert_eq!(fit_turn(190.0, 200.0, [-180.0, 180.0], 0.0), Some(-360.0));
    assert_eq!(fit_turn(-10.0, 10.0, [-180.0, 180.0], 0.0), Some(0.0));
    // with room for several turns, the one nearest the current C
    assert_eq!(fit_turn(0.0, 10.0, [-720.0, 720.0], 350.0), Some(360.0));
    assert_eq!(fit_turn(0.0, 10.0, [-720.0, 720.0], -300.0), Some(-360.0));
    // the shortfall of a path wider than the limits
    // 400° of C: at best 180° over (one turn down: −360…40)
    assert!((c_shortfall(0.0, 400.0, [-180.0, 180.0]) - 180.0).abs() < 1e-12);
    // 0…300° fits no whole turn of [-180, 180] either: 120° over at best
    assert!((c_shortfall(0.0, 300.0, [-180.0, 180.0]) - 120.0).abs() < 1e-12);
    assert_eq!(c_shortfall(-100.0, 100.0, [-180.0, 180.0]), 0.0);
    // a path at 85…95° reaches 90° past [-5, 5] at the best turn
    assert!((c_shortfall(85.0, 95.0, [-5.0, 5.0]) - 90.0).abs() < 1e-12);
}

#[test]
fn c_goes_home_to_the_nearest_whole_turn() {
    assert_eq!(home_turn(725.0, None), 720.0);
    assert_eq!(home_turn(-190.0, None), -360.0);
    assert_eq!(home_turn(170.0, Some([-180.0, 180.0])), 0.0);
    assert_eq!(home_turn(300.0, Some([-10.0, 400.0])), 360.0);
}

#[test]
fn bead_area_formula() {
    assert_relative_eq!(
        bead_area(0.4, 0.2),
        0.2 * 0.2 + std::f64::consts::PI * 0.01,
        epsilon = 1e-15
    );
    assert!(bead_area(0.4, 0.2) < 0.08);
}

/// The layer split follows the cost of the layer below, by place around the section: even
/// costs cut where this thread's avoidance meets the other's insertions and avoidance; costs
/// heavy on one side put fewer of those paths on this thread, in either print order; without
/// costs (or with none measured) the fixed share.
#[test]
fn a_layer_splits_where_the_layer_below_cost_balances() {
    use super::plan::split_at;
    let n = 100;
    let order: Vec<usize> = (0..n).collect();
    let fixed = n * 16 / 25;
    assert_eq!(split_at(&order, &Vec::new()), fixed);
    assert_eq!(split_at(&order, &vec![(0.0, 0.0); 50]), fixed);
    assert_eq!(split_at(&order, &vec![(f64::NAN, 0.0); 50]), fixed);
    // even: avoidance 1, insertion 0.25 per path; cut c balances 1.25 c = 0.25 c + (n - c)·1.25
    let even = vec![(1.0, 0.25); 50];
    let c = split_at(&order, &even);
    assert!((c as f64 - 1.25 * n as f64 / 2.25).abs() <= 1.0, "{c}");
    // the first half of the section (paths 0..50 of 100, 0..25 of the 50 below) five times
    // dearer: fewer of them here
    let skewed: Vec<(f64, f64)> = (0..50)
        .map(|j| if j < 25 { (5.0, 0.25) } else { (1.0, 0.25) })
        .collect();
    let c = split_at(&order, &skewed);
    assert!(c < 50, "{c}");
    // the same layer printed the other way round: the dear paths come last, more here
    let back: Vec<usize> = (0..n).rev().collect();
    let c = split_at(&back, &skewed);
    assert!(c > 50 && c < n, "{c}");
}

/// Oriented points at `tips`, all at one A and C (a straight pipe's path) unless `turn` gives
/// each point its own C, with leans `lean` (forced lean 0).
fn path_at(
    tips: &[[f64; 3]],
    turn: bool,
    lean: &[f64],
) -> Vec<crate::kinematics::orient::Oriented> {
    tips.iter()
        .enumerate()
        .map(|(k, t)| crate::kinematics::orient::Oriented {
            tip: nalgebra::Point3::from(*t),
            surface: nalgebra::Point3::from(*t),
            normal: nalgebra::Vector3::z(),
            a_deg: 90.0,
            c_deg: if turn { 10.0 + k as f64 } else { 10.0 },
            lean_deg: lean[k % lean.len()],
            forced_lean_deg: 0.0,
            normal_from_c_axis_deg: 90.0,
        })
        .collect()
}

/// On a path at one A and C the points on one line are one move, from the first to the last,
/// passing each in order: a point off the line by more than `COLLINEAR_MM`, one back along it,
/// one that coincides with the one before and one that is not a number each end a run; within
/// it the rounding of points on a line does not.
#[test]
fn collinear_points_end_a_run_where_they_leave_the_line() {
    let line = |k: usize| {
        [
            1.0 + 0.8 * k as f64,
            -2.0 + 0.3 * k as f64,
            5.0 + 0.1 * k as f64,
        ]
    };
    let mut tips: Vec<[f64; 3]> = (0..6).map(line).collect();
    // rounding far below COLLINEAR_MM keeps the run
    tips[3][1] += 1e-9;
    let pts = path_at(&tips, false, &[0.0]);
    assert_eq!(collinear_end(&pts, 0), 5);
    assert_eq!(collinear_end(&pts, 3), 5);
    // off the line by 10 × COLLINEAR_MM: the run ends before it, and a new one starts there
    tips[3][1] += 10.0 * COLLINEAR_MM;
    let pts = path_at(&tips, false, &[0.0]);
    assert_eq!(collinear_end(&pts, 0), 2);
    assert_eq!(collinear_end(&pts, 2), 3);
    // back along the line, or standing still: not passed in order
    let mut back: Vec<[f64; 3]> = (0..4).map(line).collect();
    back.push(line(2));
    assert_eq!(collinear_end(&path_at(&back, false, &[0.0]), 0), 3);
    let mut still: Vec<[f64; 3]> = (0..4).map(line).collect();
    still.push(line(3));
    assert_eq!(collinear_end(&path_at(&still, false, &[0.0]), 0), 3);
    // the first two points coinciding: no line
    let twice = [line(0), line(0), line(1)];
    assert_eq!(collinear_end(&path_at(&twice, false, &[0.0]), 0), 1);
    // a point that is not a number is not passed over: the run ends before it
    let mut nan: Vec<[f64; 3]> = (0..6).map(line).collect();
    nan[3][2] = f64::NAN;
    assert_eq!(collinear_end(&path_at(&nan, false, &[0.0]), 0), 2);
}

/// A straight path at one A and C is one move: its end at the last point, its E that of the
/// whole length over the part, its lean the largest of the points it passes; a kinked one is a
/// move per straight piece; a path whose C turns keeps a move per stretch (at least: a stretch
/// is halved where the tip leaves the chord). The totals of E are those of a move per stretch.
#[test]
fn an_axial_path_at_one_rotation_is_a_move_per_straight_piece() {
    let profile = crate::profile::Profile::embedded_default();
    let kin = Kinematics::from_config(&profile.kinematics);
    let feed = AxialFeed {
        kin: &kin,
        max_feed: profile.machine.max_feed,
        lift: nalgebra::Vector3::new(0.0, 0.0, 5.0),
        e_per_mm: 0.03,
        v: 20.0,
    };
    let straight: Vec<[f64; 3]> = (0..40).map(|k| [0.5 * k as f64, 1.0, 2.0]).collect();
    let leans = [3.0, 4.5, 2.0, 3.5];
    let run = feed.moves(&path_at(&straight, false, &leans));
    assert_eq!(run.moves.len(), 1);
    let m = &run.moves[0];
    let end = kin.forward(
        &(nalgebra::Point3::new(19.5, 1.0, 2.0) + feed.lift),
        90.0,
        10.0,
    );
    assert_relative_eq!(m.to.x, end.x, epsilon = 1e-9);
    assert_relative_eq!(m.to.y, end.y, epsilon = 1e-9);
    assert_relative_eq!(m.to.z, end.z, epsilon = 1e-9);
    assert_relative_eq!(m.e, 19.5 * 0.03, epsilon = 1e-12);
    assert_eq!(m.lean_deg, 4.5);
    assert_eq!(m.excess_lean_deg, 4.5);
    // a kink after the 20th point: two moves, meeting there
    let mut kinked = straight.clone();
    for (k, t) in kinked.iter_mut().enumerate().skip(20) {
        t[1] += 0.25 * (k - 19) as f64;
    }
    let run = feed.moves(&path_at(&kinked, false, &leans));
    assert_eq!(run.moves.len(), 2);
    let bend = kin.forward(
        &(nalgebra::Point3::from(kinked[19]) + feed.lift),
        90.0,
        10.0,
    );
    assert_relative_eq!(run.moves[0].to.x, bend.x, epsilon = 1e-9);
    assert_relative_eq!(run.moves[0].to.y, bend.y, epsilon = 1e-9);
    let len: f64 = kinked
        .windows(2)
        .map(|w| (nalgebra::Point3::from(w[1]) - nalgebra::Point3::from(w[0])).norm())
        .sum();
    let e: f64 = run.moves.iter().map(|m| m.e).sum();
    assert_relative_eq!(e, len * 0.03, epsilon = 1e-12);
    // C turning at every point: a move per stretch at least
    let run = feed.moves(&path_at(&straight, true, &leans));
    assert!(run.moves.len() >= straight.len() - 1, "{}", run.moves.len());
}
