//! Issue 4: every input ends in G-code or in one clear error. Random exact pipes (lines, arcs
//! and helices of random size and direction, circular or elliptic sections, hollow or solid)
//! through the binary: exit 0 with a complete file, or exit 1 with one `error:` line and no
//! file; never a panic (exit 101) or anything else. The outcomes of a run are printed
//! (`-- --nocapture`).

mod common;

use common::*;
use pipeslice_testkit::{Centreline, Piece, PipeSpec, Section};
use proptest::prelude::*;

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        (2.0..40.0f64).prop_map(|length| Piece::Line { length }),
        (20.0..300.0f64, 0.02..0.6f64, 0.0..std::f64::consts::TAU).prop_map(
            |(radius, angle_rad, toward_rad)| {
                Piece::Arc {
                    radius,
                    angle_rad,
                    toward_rad,
                }
            }
        ),
        (
            15.0..60.0f64,
            100.0..600.0f64,
            0.3..2.0f64,
            0.0..std::f64::consts::TAU
        )
            .prop_map(|(radius, pitch, angle_rad, toward_rad)| Piece::Helix {
                radius,
                pitch,
                angle_rad,
                toward_rad,
            }),
    ]
}

/// Ten cases from a fixed seed (`common::seeded_proptest`), so CI runs the same pipes every
/// time; set `PROPTEST_RNG_SEED` (any u64) and `PROPTEST_CASES` to explore others. Besides the
/// outcome of each pipe, the run counts them: a slicer that refused every pipe with a clear
/// message would pass each case, so enough of them must print.
#[test]
fn random_pipes_end_in_gcode_or_one_clear_error() {
    use proptest::test_runner::TestRunner;
    use std::cell::Cell;
    let printed = Cell::new(0usize);
    let refused = Cell::new(0usize);
    let strategy = (
        proptest::collection::vec(piece(), 1..4),
        4.0..12.0f64,
        0.6..1.0f64,
        0.8..4.0f64,
        proptest::bool::weighted(0.8),
        24usize..64,
    );
    let mut runner = TestRunner::new(seeded_proptest(10));
    let result = runner.run(&strategy, |(pieces, r, aspect, wall, hollow, n_around)| {
        let ellipse = aspect < 0.85;
        let outer = if ellipse {
            Section::Ellipse {
                a: r,
                b: r * aspect,
            }
        } else {
            Section::Circle { radius: r }
        };
        let bore = hollow.then(|| {
            if ellipse {
                Section::Ellipse {
                    a: r - wall,
                    b: (r * aspect - wall).max(0.5),
                }
            } else {
                Section::Circle { radius: r - wall }
            }
        });
        let spec = PipeSpec {
            name: "random".into(),
            centreline: Centreline { pieces },
            outer,
            bore,
            n_around,
            ring_spacing: 1.0,
        };
        let dir = tmpdir("random");
        let out = dir.join("p.gcode");
        let _ = std::fs::remove_file(&out);
        let stl = write_stl(&dir, "p", &spec.triangles());
        let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
        eprintln!(
            "exit {code}: {}",
            err.lines()
                .next()
                .unwrap_or("")
                .chars()
                .take(150)
                .collect::<String>()
        );
        match code {
            0 => {
                prop_assert!(
                    read(&out).contains("; end of pipeslice G-code"),
                    "incomplete file"
                );
                printed.set(printed.get() + 1);
            }
            1 => {
                let first = err.lines().next().unwrap_or("");
                prop_assert!(
                    first.starts_with("error: ") && first.len() > 40,
                    "unclear: {}",
                    err
                );
                prop_assert!(!out.exists(), "a file was left after: {}", first);
                refused.set(refused.get() + 1);
            }
            _ => prop_assert!(false, "exit {}: {}", code, err),
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    let (p, n) = (printed.get(), printed.get() + refused.get());
    eprintln!("{p} of {n} random pipes printed, {} refused", n - p);
    // measured: 2 of the seed's 10 print on the default profile; most random bends turn more
    // than the ±90° A range reaches (about 20°, docs/feasibility.svg) and are refused for it
    assert!(
        5 * p >= n,
        "only {p} of {n} random pipes printed: the slicer refuses too much"
    );
}
