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
