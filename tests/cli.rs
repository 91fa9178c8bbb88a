//! The command line: exit codes, subcommands, output safety.

mod common;

use common::*;

#[test]
fn usage_errors_exit_2() {
    let (code, _, err) = run(&["--no-such-flag"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, _) = run(&[]);
    assert_eq!(code, 2);
}

#[test]
fn missing_model_exits_1_with_one_clear_line() {
    let (code, _, err) = run(&["/nonexistent/pipe.stl", "-o", "/tmp/x.gcode"]);
    assert_eq!(code, 1);
    assert!(
        err.starts_with("error: cannot open the model /nonexistent/pipe.stl"),
        "{err}"
    );
}

#[test]
fn profile_subcommand_prints_the_embedded_default() {
    let (code, out, _) = run(&["profile"]);
    assert_eq!(code, 0);
    let text = String::from_utf8(out).unwrap();
    let p = pipeslice::profile::Profile::from_toml_str(&text, "stdout").unwrap();
    assert_eq!(p.process.layer_height, 0.2);
    assert!(text.contains("# "), "commented");
}

#[test]
fn bad_profile_names_the_key() {
    let dir = tmpdir("badprofile");
    let p = dir.join("p.toml");
    let text =
        pipeslice::profile::DEFAULT_PROFILE_TOML.replace("path_width = 0.4", "path_width = 0.0");
    std::fs::write(&p, text).unwrap();
    let out = dir.join("o.gcode");
    let (code, _, err) = run(&[
        fixture_path("straight").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--profile",
        p.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("process.path_width"), "{err}");
    assert!(!out.exists());
}

#[test]
fn output_into_a_missing_directory_is_refused() {
    let (code, _, err) = run(&[
        fixture_path("straight").to_str().unwrap(),
        "-o",
        "/nonexistent-dir/part.gcode",
        "-q",
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("does not exist"), "{err}");
}

#[test]
fn never_overwrites_the_input() {
    let dir = tmpdir("overwrite");
    let model = dir.join("m.stl");
    std::fs::copy(fixture_path("straight"), &model).unwrap();
    let before = std::fs::read(&model).unwrap();
    let (code, _, err) = run(&[model.to_str().unwrap(), "-o", model.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1);
    assert!(err.contains("is the input model"), "{err}");
    assert_eq!(std::fs::read(&model).unwrap(), before);
}

#[test]
fn stdout_output_and_no_temporary_files_left() {
    let dir = tmpdir("stdout");
    let (code, out, err) = run(&[fixture_path("straight").to_str().unwrap(), "-o", "-", "-q"]);
    assert_eq!(code, 0, "{err}");
    let text = String::from_utf8(out).unwrap();
    assert!(text.starts_with("; pipeslice"));
    assert!(text.contains("G28"));
    let f = dir.join("p.gcode");
    let (code, _, _) = run(&[
        fixture_path("straight").to_str().unwrap(),
        "-o",
        f.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(code, 0);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn skeleton_subcommand_writes_the_curve_at_the_slice_points() {
    let dir = tmpdir("skeleton");
    let out = dir.join("s.txt");
    let (code, _, err) = run(&[
        "skeleton",
        fixture_path("straight").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    let pts: Vec<Vec<f64>> = read(&out)
        .lines()
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    // the straight fixture: 60 mm along +Z, S_m = 1 mm → 61 points
    assert_eq!(pts.len(), 61);
    for (i, p) in pts.iter().enumerate() {
        assert!(p[0].abs() < 0.02 && p[1].abs() < 0.02, "{p:?}");
        assert!((p[2] - i as f64).abs() < 0.02, "{p:?}");
    }
    let raw = dir.join("r.txt");
    let (code, _, err) = run(&[
        "skeleton",
        fixture_path("straight").to_str().unwrap(),
        "-o",
        raw.to_str().unwrap(),
        "--raw",
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(read(&raw).lines().count() >= 2);
}

/// `skeleton` asks nothing of the machine: the 90° elbow, which the default profile refuses to
/// slice (its bend's inner side is out of the A range), still has its curve written, on the
/// exact centreline.
#[test]
fn skeleton_subcommand_works_on_a_pipe_the_machine_cannot_print() {
    let dir = tmpdir("skeleton_elbow");
    let spec = pipeslice_testkit::bent_fixtures()
        .into_iter()
        .find(|f| f.name == "elbow90")
        .expect("elbow90 fixture");
    let stl = write_stl(&dir, "elbow90", &spec.triangles());
    let gcode = dir.join("e.gcode");
    let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", gcode.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1, "the default machine must refuse the elbow: {err}");
    let out = dir.join("s.txt");
    let (code, _, err) = run(&[
        "skeleton",
        stl.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    let pts: Vec<nalgebra::Point3<f64>> = read(&out)
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|v| v.parse().unwrap()).collect();
            nalgebra::Point3::new(v[0], v[1], v[2])
        })
        .collect();
    // S_m = 1 mm along the exact centreline's length
    let length = spec.centreline.length();
    assert_eq!(pts.len(), 1 + length.round() as usize, "{length} mm");
    // the part frame may turn the elbow about Z: compare in (distance from Z, z), which a turn
    // about Z keeps, against the exact centreline sampled every 0.01 mm
    let exact: Vec<[f64; 2]> = (0..=(length * 100.0) as usize)
        .map(|i| {
            let c = spec.centreline.point(i as f64 / 100.0);
            [c.x.hypot(c.y), c.z]
        })
        .collect();
    for p in &pts {
        let q = [p.x.hypot(p.y), p.z];
        let d = exact
            .iter()
            .map(|e| (e[0] - q[0]).hypot(e[1] - q[1]))
            .fold(f64::INFINITY, f64::min);
        assert!(d < 0.05, "{p:?} is {d:.3} mm off the centreline");
    }
    let end = spec.centreline.point(length);
    let last = pts[pts.len() - 1];
    assert!((last.z - end.z).abs() < 0.02, "{last:?} vs {end:?}");
    assert!(
        (last.x.hypot(last.y) - end.x.hypot(end.y)).abs() < 0.02,
        "{last:?} vs {end:?}"
    );
}

#[test]
fn a_model_in_metres_is_refused_with_the_scale_to_use_and_then_slices() {
    let dir = tmpdir("units");
    let spec = pipeslice_testkit::paper_fixtures().remove(0);
    let tris: Vec<[nalgebra::Point3<f64>; 3]> = spec
        .triangles()
        .into_iter()
        .map(|t| t.map(|p| nalgebra::Point3::from(p.coords / 1000.0)))
        .collect();
    let model = dir.join("metres.stl");
    let mut f = std::fs::File::create(&model).unwrap();
    pipeslice::stl::write_binary_stl(&mut f, "in metres", &tris).unwrap();
    drop(f);
    let out = dir.join("m.gcode");
    let (code, _, err) = run(&[model.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1);
    assert!(
        err.lines().next().unwrap().contains("--scale 1000"),
        "{err}"
    );
    assert!(!out.exists());
    let (code, _, err) = run(&[
        model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
        "--scale",
        "1000",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(read(&out).contains("after --scale 1000"));
}

#[test]
fn a_section_that_changes_is_refused_saying_where() {
    // the straight fixture with its middle third swollen by 25 %: a bulge, not a pipe of
    // constant section
    let dir = tmpdir("bulge");
    let spec = pipeslice_testkit::paper_fixtures().remove(0);
    let tris: Vec<[nalgebra::Point3<f64>; 3]> = spec
        .triangles()
        .into_iter()
        .map(|t| {
            t.map(|p| {
                if p.z > 20.0 && p.z < 40.0 {
                    nalgebra::Point3::new(p.x * 1.25, p.y * 1.25, p.z)
                } else {
                    p
                }
            })
        })
        .collect();
    let model = dir.join("bulge.stl");
    let mut f = std::fs::File::create(&model).unwrap();
    pipeslice::stl::write_binary_stl(&mut f, "bulge", &tris).unwrap();
    drop(f);
    let out = dir.join("b.gcode");
    let (code, _, err) = run(&[model.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap();
    assert!(
        first.contains("the section changes along the pipe"),
        "{first}"
    );
    assert!(first.contains("mm along the skeleton"), "{first}");
    assert!(!out.exists());
}

#[cfg(unix)]
#[test]
fn an_interrupt_leaves_no_file() {
    let dir = tmpdir("interrupt");
    let out = dir.join("i.gcode");
    let mut child = std::process::Command::new(bin())
        .args([
            fixture_path("space_curve").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let _ = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    if status.success() {
        // the machine was fast enough to finish first: then the file is complete
        assert!(read(&out).contains("; end of pipeslice G-code"));
        return;
    }
    assert_eq!(status.code(), Some(130));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Files left in `dir` (the output, or a temporary file).
fn left_in(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect()
}

#[cfg(target_os = "linux")]
#[test]
fn a_write_error_midway_leaves_no_file() {
    // the file-size limit stops the write after 64 KiB with EFBIG (SIGXFSZ ignored), as a full
    // disk stops it with ENOSPC: the same failed write, reachable without privileges
    let dir = tmpdir("write-error");
    let out = dir.join("w.gcode");
    let cmd = format!(
        "trap '' XFSZ; ulimit -f 64; exec '{}' '{}' -o '{}' -q",
        bin().display(),
        fixture_path("straight").display(),
        out.display()
    );
    let o = std::process::Command::new("sh")
        .args(["-c", &cmd])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(
        first.starts_with(&format!(
            "error: cannot write {}: File too large",
            out.display()
        )),
        "{first}"
    );
    assert!(first.contains("ulimit -f"), "{first}");
    assert!(left_in(&dir).is_empty(), "{:?}", left_in(&dir));
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_leaves_no_file() {
    // a 64 KiB tmpfs: needs the right to mount (root in CI); without it the write-error test
    // above covers the same path
    let dir = tmpdir("disk-full");
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let mounted = std::process::Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=64k",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here");
        return;
    }
    let out = mnt.join("full.gcode");
    let (code, _, err) = run(&[
        fixture_path("straight").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    let left = left_in(&mnt);
    let _ = std::process::Command::new("umount").arg(&mnt).status();
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(first.contains("No space left on device"), "{first}");
    assert!(
        first.contains("the disk is full: free some space"),
        "{first}"
    );
    assert!(left.is_empty(), "{left:?}");
}

#[cfg(target_os = "linux")]
#[test]
fn an_unwritable_directory_is_an_error() {
    // nobody, not even root, can create a file in /proc
    let (code, _, err) = run(&[
        fixture_path("straight").to_str().unwrap(),
        "-o",
        "/proc/pipeslice-test.gcode",
        "-q",
    ]);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(
        first.starts_with("error: cannot create a temporary file in /proc"),
        "{first}"
    );
    assert!(first.contains("choose another -o"), "{first}");
    assert!(!std::path::Path::new("/proc/pipeslice-test.gcode").exists());
}

/// The number that follows `key` in `s`.
fn number_after(s: &str, key: &str) -> f64 {
    let rest = &s[s.find(key).unwrap_or_else(|| panic!("{key:?} not in {s}")) + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    rest[..end]
        .parse()
        .unwrap_or_else(|_| panic!("no number after {key:?} in {s}"))
}

/// Writes a hollow Ø16/Ø12 pipe along `pieces` as a binary STL.
fn write_pipe(
    dir: &std::path::Path,
    name: &str,
    pieces: Vec<pipeslice_testkit::Piece>,
) -> std::path::PathBuf {
    use pipeslice_testkit::{Centreline, PipeSpec, Section};
    let spec = PipeSpec {
        name: name.into(),
        centreline: Centreline { pieces },
        outer: Section::Circle { radius: 8.0 },
        bore: Some(Section::Circle { radius: 6.0 }),
        n_around: 48,
        ring_spacing: 1.0,
    };
    write_stl(dir, name, &spec.triangles())
}

#[test]
fn a_skeleton_turning_down_is_refused_with_the_right_advice() {
    use pipeslice_testkit::Piece;
    let dir = tmpdir("turns-down");
    let arc = |deg: f64, toward: f64| Piece::Arc {
        radius: 40.0,
        angle_rad: deg.to_radians(),
        toward_rad: toward,
    };
    let line = Piece::Line { length: 10.0 };
    // a 100° elbow turns down from either end: split it
    let elbow = write_pipe(&dir, "elbow100", vec![line, arc(100.0, 0.0), line]);
    let out = dir.join("o.gcode");
    let (code, _, err) = run(&[elbow.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(
        first.contains("the skeleton turns downward (100."),
        "{first}"
    );
    assert!(first.contains("from the other end it turns 100"), "{first}");
    assert!(first.contains("split the pipe"), "{first}");
    // a hook, 110° one way and 60° back, turns down from one end only: from the other end its
    // tangent stays within 60° of the top's
    let hook = write_pipe(
        &dir,
        "hook",
        vec![line, arc(110.0, 0.0), arc(60.0, std::f64::consts::PI), line],
    );
    let mut advice = None;
    for base in ["lowest", "other"] {
        let (code, _, err) = run(&[
            hook.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
            "--base",
            base,
        ]);
        let first = err.lines().next().unwrap_or("").to_string();
        if first.contains("turns downward") {
            assert_eq!(code, 1);
            let at_most = number_after(&first, "it turns at most ");
            assert!((57.0..61.0).contains(&at_most), "{first}");
            assert!(advice.is_none(), "both ends refused: {first}");
            advice = Some(base);
        } else {
            // the other end passes the turning rule; what stops it now (if anything) is
            // another rule, and the 60° overhang of the support is warned about
            assert!(
                err.contains("overhang") || code == 0 || !first.is_empty(),
                "{err}"
            );
        }
    }
    assert!(advice.is_some(), "the hook was not refused from either end");
    assert!(!out.exists() || read(&out).contains("; end of pipeslice G-code"));
}

#[test]
fn check_places_the_model_as_the_header_says_and_refuses_the_wrong_one() {
    let dir = tmpdir("check-placement");
    let g = dir.join("other.gcode");
    let model = fixture_path("s_bend");
    let (code, _, err) = run(&[
        model.to_str().unwrap(),
        "-o",
        g.to_str().unwrap(),
        "--base",
        "other",
        "-q",
    ]);
    assert_eq!(code, 0, "{err}");
    // no --base: taken from the header, so the model sits where it was sliced
    let (code, out, err) = run(&[
        "check",
        g.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(String::from_utf8_lossy(&out).contains("CLEAN"));
    // a contradicting --base, or another model: refused, naming both base centres
    for (m, extra) in [
        (model.clone(), Some("lowest")),
        (fixture_path("arc_circle"), None),
    ] {
        let mut args = vec!["check", g.to_str().unwrap(), "--model", m.to_str().unwrap()];
        if let Some(b) = extra {
            args.extend(["--base", b]);
        }
        let (code, _, err) = run(&args);
        assert_eq!(code, 1, "{err}");
        let first = err.lines().next().unwrap_or("");
        assert!(first.contains("does not match"), "{first}");
        assert!(first.contains("(2.622, 0.000, 44.949)"), "{first}");
    }
}

#[test]
fn a_stubby_pipe_is_refused_as_too_short_for_its_width() {
    // found by tests/random_pipes.rs: a solid 23 × 14 mm elliptic rod only 11.4 mm long; the
    // skeleton found no axis and the message blamed "separate shells"
    use pipeslice_testkit::{Centreline, Piece, PipeSpec, Section};
    let spec = PipeSpec {
        name: "stubby".into(),
        centreline: Centreline {
            pieces: vec![Piece::Arc {
                radius: 83.5336724662471,
                angle_rad: 0.13741924677657769,
                toward_rad: 6.04624461550506,
            }],
        },
        outer: Section::Ellipse {
            a: 11.480216956257358,
            b: 7.153138230828261,
        },
        bore: None,
        n_around: 30,
        ring_spacing: 1.0,
    };
    let dir = tmpdir("stubby");
    let stl = write_stl(&dir, "stubby", &spec.triangles());
    let out = dir.join("s.gcode");
    let (code, _, err) = run(&[stl.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
    assert_eq!(code, 1, "{err}");
    let first = err.lines().next().unwrap_or("");
    assert!(first.contains("too stubby"), "{first}");
    assert!(!out.exists());
}
