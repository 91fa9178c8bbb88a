//! Test helpers: run the binary, replay our own G-code.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_pipeslice"))
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The corpus files vendored in the repository (MIT and BSD licences, notices beside them).
pub fn vendored_corpus() -> PathBuf {
    root().join("tests").join("data").join("corpus")
}

/// The whole corpus (with the files under licences the repository does not vendor), when the
/// environment variable `PIPESLICE_CORPUS` names it; `.ci/run` sets it to `../shared/corpus`.
pub fn external_corpus() -> Option<PathBuf> {
    let dir = PathBuf::from(std::env::var_os("PIPESLICE_CORPUS")?);
    assert!(
        dir.join("real").is_dir() && dir.join("bad").is_dir(),
        "PIPESLICE_CORPUS={} has no real/ and bad/ folders",
        dir.display()
    );
    Some(dir)
}

/// Where the corpus file `rel` (e.g. `bad/npstl_bwb.stl`) is: vendored, or in the external
/// corpus; `None` when it is only in an external corpus that was not given (the caller skips it
/// and says so).
pub fn corpus_file(rel: &str) -> Option<PathBuf> {
    let v = vendored_corpus().join(rel);
    if v.is_file() {
        return Some(v);
    }
    let p = external_corpus()?.join(rel);
    assert!(
        p.is_file(),
        "{} is missing from PIPESLICE_CORPUS",
        p.display()
    );
    Some(p)
}

/// Says on stderr that a test skipped corpus files for want of `PIPESLICE_CORPUS`.
pub fn say_skipped(test: &str, files: &[&str]) {
    if !files.is_empty() {
        // written to the stderr handle itself, not through eprintln!, which the test harness
        // captures and shows only for failing tests: a skip must be seen
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "{test}: skipped {} corpus file(s) not vendored in the repository (set PIPESLICE_CORPUS \
             to a folder with them, e.g. ../shared/corpus): {}",
            files.len(),
            files.join(", ")
        );
    }
}

/// The `.stl` files of a corpus folder, as `real/…` and `bad/…`, sorted.
pub fn corpus_listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = ["real", "bad"]
        .iter()
        .flat_map(|sub| {
            std::fs::read_dir(dir.join(sub))
                .into_iter()
                .flatten()
                .filter_map(|e| e.ok())
                .map(move |e| format!("{sub}/{}", e.file_name().to_string_lossy()))
        })
        .filter(|n| n.ends_with(".stl"))
        .collect();
    v.sort();
    v
}

/// Writes a triangle soup as `dir/<name>.stl` (binary) and returns the path.
pub fn write_stl(dir: &Path, name: &str, soup: &[[nalgebra::Point3<f64>; 3]]) -> PathBuf {
    let mut bytes = Vec::new();
    pipeslice::stl::write_binary_stl(&mut bytes, name, soup).unwrap();
    let p = dir.join(format!("{name}.stl"));
    std::fs::write(&p, bytes).unwrap();
    p
}

pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipeslice-test-{}-{}", name, std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs the binary; returns (exit code, stdout, stderr).
pub fn run(args: &[&str]) -> (i32, Vec<u8>, String) {
    let out = Command::new(bin()).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        out.stdout,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pos {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub a: f64,
    pub c: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Mv {
    pub line: usize,
    pub g: u32,
    pub from: Pos,
    pub to: Pos,
    pub e: f64,
    pub phase: String,
    /// (k, j) of the current axial path
    pub path: Option<(usize, usize)>,
    pub support_layer: Option<usize>,
}

/// pipeslice's own G-code replayed by the library's reader (`pipeslice::gcode::parse`, the one
/// place besides the writer that knows the dialect's words), as the tests' moves. Panics on
/// anything the reader flags: our own output must read back cleanly.
pub fn replay(text: &str) -> Vec<Mv> {
    use pipeslice::gcode::parse::{parse, Phase};
    let r = parse(text);
    assert!(
        r.issues.is_empty(),
        "the G-code does not read back: {:?}",
        &r.issues[..r.issues.len().min(5)]
    );
    let pos = |a: &pipeslice::kinematics::Axes| Pos {
        x: a.x,
        y: a.y,
        z: a.z,
        a: a.a,
        c: a.c,
    };
    r.moves
        .iter()
        .map(|m| {
            for v in [m.to.x, m.to.y, m.to.z, m.to.a, m.to.c, m.e] {
                assert!(v.is_finite(), "line {}: a non-finite position", m.line);
            }
            Mv {
                line: m.line,
                g: if m.rapid { 0 } else { 1 },
                from: pos(&m.from),
                to: pos(&m.to),
                e: m.e,
                phase: match m.phase {
                    Phase::Unknown => "",
                    Phase::Support => "support",
                    Phase::Tilt => "tilt",
                    Phase::Axial => "axial",
                    Phase::End => "end",
                }
                .to_string(),
                path: m.path.map(|(k, j)| (k as usize, j as usize)),
                support_layer: if m.phase == Phase::Support {
                    m.layer.map(|l| l as usize)
                } else {
                    None
                },
            }
        })
        .collect()
}

pub fn fixture_path(name: &str) -> PathBuf {
    root().join("fixtures").join(format!("{name}.stl"))
}

pub fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// The outward normal of a fixture's outer surface at `p` (its own frame), by central
/// differences of the exact signed distance.
pub fn outward_normal(
    spec: &pipeslice_testkit::PipeSpec,
    p: &nalgebra::Point3<f64>,
) -> nalgebra::Vector3<f64> {
    use nalgebra::Vector3;
    let h = 1e-5;
    let f = |q: nalgebra::Point3<f64>| spec.signed_distance_outer(&q);
    Vector3::new(
        f(p + Vector3::x() * h) - f(p - Vector3::x() * h),
        f(p + Vector3::y() * h) - f(p - Vector3::y() * h),
        f(p + Vector3::z() * h) - f(p - Vector3::z() * h),
    )
    .normalize()
}

/// The fixture placed as the slicer places it: the part frame (canonical rotation about Z) it
/// slices in; `to_part.inverse()` takes part-frame points back to the fixture's own frame.
pub fn placed(spec: &pipeslice_testkit::PipeSpec) -> pipeslice::mesh::Part {
    let tris: Vec<pipeslice::stl::Triangle> = spec
        .triangles()
        .into_iter()
        .map(|v| pipeslice::stl::Triangle { vertices: v })
        .collect();
    pipeslice::mesh::prepare(&tris, &Default::default()).unwrap()
}

/// Property-test settings: `cases` cases from a fixed seed, so CI tests the same inputs every
/// time; `PROPTEST_RNG_SEED` (any u64) explores others, `PROPTEST_CASES` sets the count.
pub fn seeded_proptest(cases: u32) -> proptest::test_runner::Config {
    let mut c = proptest::test_runner::Config {
        cases,
        ..proptest::test_runner::Config::default()
    };
    if std::env::var_os("PROPTEST_RNG_SEED").is_none() {
        c.rng_seed = proptest::test_runner::RngSeed::Fixed(20_261_213);
    }
    if let Some(n) = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        c.cases = n;
    }
    c
}
