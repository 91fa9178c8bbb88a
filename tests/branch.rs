//! Issue 4: a branched pipe (a tee, exactly meshed by `fixtures::tee_triangles`) is refused with
//! one clear error, exit 1 and no output file, never sliced as if it were one pipe.

mod common;

use common::*;

fn write_tee(dir: &std::path::Path, name: &str, r_in: f64, cone: bool) -> std::path::PathBuf {
    write_stl(
        dir,
        name,
        &pipeslice_testkit::tee_triangles(8.0, r_in, 30.0, 48, cone),
    )
}

#[test]
fn tees_are_refused_as_branches() {
    let dir = tmpdir("branch");
    for (name, r_in) in [("tee_hollow", 6.0), ("tee_solid", 0.0)] {
        let stl = write_tee(&dir, name, r_in, false);
        let out = dir.join(format!("{name}.gcode"));
        let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_eq!(code, 1, "{name}: {err}");
        let first = err.lines().next().unwrap_or("");
        assert!(
            first.contains("the model branches") && first.contains("3 planar end faces"),
            "{name}: {first}"
        );
        // the three end faces are located
        for at in [
            "(30.000, 0.000, 0.000)",
            "(-30.000, 0.000, 0.000)",
            "(0.000, 30.000, 0.000)",
        ] {
            assert!(first.contains(at), "{name}: {at} missing in {first}");
        }
        assert!(!first.contains("-0.000"), "{first}");
        assert!(!out.exists(), "{name}: output written");
    }
}

#[test]
fn tee_with_a_closed_branch_is_refused() {
    // the branch ends in a cone: two planar end faces remain, so the mesh stage lets it
    // through; the skeleton's side arm stops the job (MCF shortens the 38 mm arm and folds
    // part of it into the main path, but it still reaches 18.6 mm off the path)
    let dir = tmpdir("branch-cone");
    let stl = write_tee(&dir, "tee_cone", 0.0, true);
    let out = dir.join("tee_cone.gcode");
    let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(first.contains("the pipe branches near"), "{first}");
    assert!(first.contains("a side branch reaches"), "{first}");
    assert!(!out.exists());
}
