//! Determinism across thread counts: the same STL sliced with `PIPESLICE_THREADS=1` and `=3`
//! gives byte-identical G-code (the support fill runs on worker threads, `src/par.rs`).

use pipeslice_testkit::paper_fixtures;
use std::process::Command;

fn slice_with_threads(stl: &std::path::Path, out: &std::path::Path, threads: usize) -> Vec<u8> {
    let o = Command::new(env!("CARGO_BIN_EXE_pipeslice"))
        .arg(stl)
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
    let base = paper_fixtures()
        .into_iter()
        .find(|f| f.name == "s_bend")
        .expect("s_bend fixture");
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
