//! Determinism across thread counts: the same STL sliced with `PIPESLICE_THREADS=1` and `=3`
//! gives byte-identical G-code (the support's sections and fill run on worker threads,
//! `src/par.rs`, and so do the machine stage's transitions and each layer's collision avoidance,
//! and the G-code text's tasks).

use pipeslice_testkit::{paper_fixtures, PipeSpec};
use std::process::Command;

/// The paper's S-bend fixture.
fn s_bend() -> PipeSpec {
    paper_fixtures()
        .into_iter()
        .find(|f| f.name == "s_bend")
        .expect("s_bend fixture")
}

fn slice_with_threads(stl: &std::path::Path, out: &std::path::Path, threads: usize) -> Vec<u8> {
    slice_with(stl, out, threads, &[])
}

fn slice_with(
    stl: &std::path::Path,
    out: &std::path::Path,
    threads: usize,
    args: &[&std::ffi::OsStr],
) -> Vec<u8> {
    let o = Command::new(env!("CARGO_BIN_EXE_pipeslice"))
        .arg(stl)
        .args(args)
        .arg("-o")
        .arg(out)
        .arg("-q")
        .env("PIPESLICE_THREADS", threads.to_string())
        .output()
        .expect("run pipeslice");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out).expect("read G-code")
}

#[test]
fn same_bytes_with_one_and_three_threads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let base = s_bend();
    let hollow = base.clone().with_triangle_count(4_000);
    let mut solid = base;
    solid.bore = None;
    let solid = solid.with_triangle_count(4_000);
    for (name, tris) in [
        ("hollow", hollow.triangles()),
        ("solid_fan", solid.triangles_fan_caps()),
    ] {
        let stl = dir.path().join(format!("{name}.stl"));
        let mut bytes = Vec::new();
        pipeslice::stl::write_binary_stl(&mut bytes, name, &tris).expect("write STL");
        std::fs::write(&stl, bytes).expect("write STL file");
        let one = slice_with_threads(&stl, &dir.path().join(format!("{name}_1.gcode")), 1);
        let three = slice_with_threads(&stl, &dir.path().join(format!("{name}_3.gcode")), 3);
        assert!(!one.is_empty());
        assert!(
            one == three,
            "{name}: G-code differs between 1 and 3 threads"
        );
    }
}

/// The machine stage takes each axial layer's collision avoidance in two halves at once, the
/// second from the first half's nominal orientations, and again after the first when the first
/// moved a path (`plan::avoid_layer`): a tight bend whose paths lean around the head (the
/// `pipeslice_testkit::tight60` elbow of `tests/bent.rs`, `;AVOID` paths) gives the same bytes on 1 and 3 threads.
#[test]
fn same_bytes_with_one_and_three_threads_where_paths_lean_around_the_head() {
    let dir = tempfile::tempdir().expect("temp dir");
    let spec = pipeslice_testkit::tight60();
    let stl = dir.path().join("tight60.stl");
    let mut bytes = Vec::new();
    pipeslice::stl::write_binary_stl(&mut bytes, "tight60", &spec.triangles()).expect("write STL");
    std::fs::write(&stl, bytes).expect("write STL file");
    let profile = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("profiles")
        .join("wide-trunnion.toml");
    let args = [std::ffi::OsStr::new("--profile"), profile.as_os_str()];
    let one = slice_with(&stl, &dir.path().join("one.gcode"), 1, &args);
    let three = slice_with(&stl, &dir.path().join("three.gcode"), 3, &args);
    assert!(
        String::from_utf8_lossy(&one).contains(";AVOID: "),
        "no path leans around the head"
    );
    assert!(one == three, "G-code differs between 1 and 3 threads");
}

/// `pipeslice check --model --json` reports the same bytes on 1 and 3 threads: the parse (its
/// lexing on a thread of its own, in blocks, for programs from 64 KB), the collision sweep, the
/// support overhang's G-code measure and the time estimate beside the other checks, and the
/// model's distance queries and motion statistics in tasks. The program carries a few broken
/// lines in its middle, so lexing issues, replay issues and their line numbers cross block
/// boundaries too.
#[test]
fn check_reports_the_same_bytes_with_one_and_three_threads() {
    let dir = tempfile::tempdir().expect("temp dir");
    let spec = s_bend().with_triangle_count(4_000);
    let stl = dir.path().join("s_bend.stl");
    let mut bytes = Vec::new();
    pipeslice::stl::write_binary_stl(&mut bytes, "s_bend", &spec.triangles()).expect("write STL");
    std::fs::write(&stl, bytes).expect("write STL file");
    let gcode = slice_with_threads(&stl, &dir.path().join("s_bend.gcode"), 1);
    let text = String::from_utf8(gcode).expect("UTF-8");
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        text.len() > 4 << 16,
        "{} bytes: too small to be lexed in blocks",
        text.len()
    );
    let mut broken = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        broken.push(l.to_string());
        if i % 5000 == 4095 {
            broken.extend([
                "G1 X1.2.3".into(),
                "G1 B5".into(),
                "X5".into(),
                "G1 X(c)nan".into(),
            ]);
        }
    }
    let g = dir.path().join("broken.gcode");
    std::fs::write(&g, broken.join("\n") + "\n").expect("write G-code");
    let check = |threads: usize| {
        let o = Command::new(env!("CARGO_BIN_EXE_pipeslice"))
            .args(["check", "--json", "--model"])
            .arg(&stl)
            .arg(&g)
            .env("PIPESLICE_THREADS", threads.to_string())
            .output()
            .expect("run pipeslice check");
        assert!(
            !o.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        o.stdout
    };
    let one = check(1);
    assert!(
        String::from_utf8_lossy(&one).contains("is not a number"),
        "the broken lines were not reported"
    );
    assert!(
        one == check(3),
        "check --json differs between 1 and 3 threads"
    );
}
