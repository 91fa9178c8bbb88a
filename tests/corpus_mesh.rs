//! Every corpus file (vendored in `tests/data/corpus`, see its SOURCES.md; the others from
//! `PIPESLICE_CORPUS` when given, else skipped with a note) through
//! `read_stl`, `repair` and `prepare`, each with its expected outcome written out.

use pipeslice::mesh::{prepare, repair, MeshError, Part, PrepareOptions};
use pipeslice::stl::{read_stl, StlData, StlError, StlFormat};

mod common;

/// True (and a note on stderr) when a file the test needs is not vendored and no
/// `PIPESLICE_CORPUS` is given: the test then skips.
fn skip(test: &str, files: &[&str]) -> bool {
    let missing: Vec<&str> = files
        .iter()
        .copied()
        .filter(|f| common::corpus_file(f).is_none())
        .collect();
    common::say_skipped(test, &missing);
    !missing.is_empty()
}

#[derive(Debug)]
enum Outcome {
    Read(StlError),
    Mesh(StlData, MeshError),
    Part(Box<Part>),
}

fn run(rel: &str) -> Outcome {
    let t0 = std::time::Instant::now();
    let path = common::corpus_file(rel)
        .unwrap_or_else(|| panic!("{rel}: not vendored; the test should have skipped it"));
    let f = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let out = match read_stl(std::io::BufReader::new(f)) {
        Err(e) => Outcome::Read(e),
        Ok(d) => match prepare(&d.triangles, &PrepareOptions::default()) {
            Err(e) => Outcome::Mesh(d, e),
            Ok(p) => Outcome::Part(Box::new(p)),
        },
    };
    let dt = t0.elapsed().as_secs_f64();
    assert!(dt < 10.0, "{rel} took {dt:.1} s");
    out
}

/// The mesh error, checking the read format and read warnings on the way.
fn mesh_err(rel: &str, format: StlFormat, read_warnings: usize) -> (StlData, MeshError) {
    match run(rel) {
        Outcome::Mesh(d, e) => {
            assert_eq!(d.format, format, "{rel}");
            assert_eq!(d.warnings.len(), read_warnings, "{rel}: {:?}", d.warnings);
            let msg = e.to_string();
            assert!(
                msg.contains(':') || msg.contains(';'),
                "{rel}: terse message {msg}"
            );
            (d, e)
        }
        Outcome::Part(p) => panic!("{rel}: expected a mesh error, got a part: {:?}", p.warnings),
        Outcome::Read(e) => panic!("{rel}: expected a mesh error, got {e}"),
    }
}

/// Repair warnings (steps before the end-face search).
fn repairs(d: &StlData) -> Vec<String> {
    repair(&d.triangles, None).unwrap().warnings
}

fn not_a_pipe(e: &MeshError, what: &str) {
    match e {
        MeshError::NoEndFaces { found } => {
            let msg = e.to_string();
            assert!(msg.starts_with("no two planar end faces found"), "{msg}");
            assert!(found.contains(what), "expected {what:?} in {found:?}");
        }
        other => panic!("expected NoEndFaces, got {other:?}"),
    }
}

const BOX: &str = "each borders another planar region";

#[test]
fn real_gliax_eartube() {
    if skip("real_gliax_eartube", &["real/gliax_eartube.stl"]) {
        return;
    }
    // A flat-printing model: a tube of stadium section (flat strips top and bottom, z = ±3.33
    // outside, ±1.90 in the bore), so its wall has sharp edges along its length. The end near
    // (168, 63, 0) is a planar annulus (normal (-0.34, 0.94, 0), 24.6 mm², an 8-edge bore) but
    // it borders those flat strips; the end near x = 0 is only faceted pieces. 0.5 mm printing
    // tabs lie on the bed (z = -3.33 .. -2.83): one fused to the tube at x = -8, one separate.
    // Repairs: collapsed triangles dropped (their neighbours split), the separate tab dropped
    // as debris. Then no two planar end faces between smooth walls: not a pipe for pipeslice.
    let (d, e) = mesh_err("real/gliax_eartube.stl", StlFormat::Ascii, 0);
    assert_eq!(d.triangles.len(), 3736);
    let w = repairs(&d);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w[0].starts_with("dropped 123 degenerate"), "{w:?}");
    assert!(
        w[1].starts_with("dropped 1 small separate body (48 triangles"),
        "{w:?}"
    );
    not_a_pipe(&e, "the wall is split by sharp edges");
}

#[test]
fn real_gliax_y_piece() {
    if skip("real_gliax_y_piece", &["real/gliax_y_piece.stl"]) {
        return;
    }
    // A Y branch whose ends carry printing tabs: one clean planar end, not a pipe.
    let (d, e) = mesh_err("real/gliax_y_piece.stl", StlFormat::Ascii, 0);
    assert_eq!(d.triangles.len(), 5198);
    let w = repairs(&d);
    assert!(w[0].starts_with("dropped 147 degenerate"), "{w:?}");
    not_a_pipe(&e, "only 1 planar end face");
}

#[test]
fn real_nozzles_never_merged() {
    if skip(
        "real_nozzles_never_merged",
        &["real/nozzle_tube.stl", "real/nozzle_elbow.stl"],
    ) {
        return;
    }
    for (rel, n) in [
        ("real/nozzle_tube.stl", 6848),
        ("real/nozzle_elbow.stl", 6468),
    ] {
        let (d, e) = mesh_err(rel, StlFormat::Binary, 0);
        assert_eq!(d.triangles.len(), n);
        match &e {
            MeshError::OverlappingBodies { count, .. } => assert!(*count > 10, "{e}"),
            other => panic!("{rel}: {other:?}"),
        }
        assert!(e.to_string().contains("never merged"));
    }
}

#[test]
fn real_torus_binary_with_solid_header() {
    let (d, e) = mesh_err("real/trimesh_torus.stl", StlFormat::Binary, 0);
    assert_eq!(d.triangles.len(), 8700);
    assert!(repairs(&d).is_empty());
    not_a_pipe(&e, "none is planar");
}

#[test]
fn bad_admesh_blocks() {
    if skip(
        "bad_admesh_blocks",
        &[
            "bad/admesh_block_fill-holes-bad.stl",
            "bad/admesh_block_nearby-good.stl",
            "bad/admesh_block_normal-directions-bad.stl",
            "bad/admesh_block_remove-unconnected-bad.stl",
        ],
    ) {
        return;
    }
    let (d, e) = mesh_err("bad/admesh_block_fill-holes-bad.stl", StlFormat::Ascii, 0);
    let w = repairs(&d);
    assert_eq!(w.len(), 1);
    assert!(
        w[0].starts_with("closed 1 small hole(s)") && w[0].contains("3 edges"),
        "{w:?}"
    );
    not_a_pipe(&e, BOX);

    let (d, e) = mesh_err("bad/admesh_block_nearby-good.stl", StlFormat::Ascii, 0);
    let w = repairs(&d);
    assert!(w[0].starts_with("closed 1 small hole(s)"), "{w:?}");
    not_a_pipe(&e, BOX);

    let (d, e) = mesh_err(
        "bad/admesh_block_normal-directions-bad.stl",
        StlFormat::Ascii,
        0,
    );
    assert_eq!(
        repairs(&d),
        vec!["1 face(s) had a winding inconsistent with their neighbours; flipped".to_string()]
    );
    not_a_pipe(&e, BOX);

    let (_, e) = mesh_err(
        "bad/admesh_block_remove-unconnected-bad.stl",
        StlFormat::Ascii,
        0,
    );
    match &e {
        MeshError::MultipleBodies { bodies } => {
            assert_eq!(bodies.len(), 2);
            assert!(bodies.iter().all(|b| b.triangles == 12));
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("body 2: 12 triangles"));
}

#[test]
fn bad_admesh_conveyor() {
    if skip(
        "bad_admesh_conveyor",
        &["bad/admesh_conveyor_nearby-bad.stl"],
    ) {
        return;
    }
    // a 305 mm, 4-edge hole, neither flat (its fan is 1.5× its projected area) nor a crack:
    // refused with its place, not closed blindly
    let (d, e) = mesh_err("bad/admesh_conveyor_nearby-bad.stl", StlFormat::Ascii, 0);
    assert_eq!(d.triangles.len(), 856);
    match &e {
        MeshError::LargeHoles {
            count: 1,
            perimeter,
            edges: 4,
            ..
        } => assert!((perimeter - 304.875).abs() < 0.01, "{perimeter}"),
        other => panic!("expected one large hole, got {other:?}"),
    }
}

#[test]
fn bad_numpy_stl_files() {
    let (d, e) = mesh_err("bad/npstl_CubeInvalidUnicode.stl", StlFormat::Binary, 0);
    assert_eq!(d.triangles.len(), 12);
    not_a_pipe(&e, BOX);
    let (d, e) = mesh_err("bad/npstl_StarWithEmptyHeader.stl", StlFormat::Binary, 0);
    assert_eq!(d.triangles.len(), 68);
    not_a_pipe(&e, BOX);
    // the same half donut in ASCII (upper-case keywords) and binary ("solid" header, one
    // trailing byte): same triangles, same verdict
    let (a, e) = mesh_err("bad/npstl_ascii_HalfDonut.stl", StlFormat::Ascii, 0);
    not_a_pipe(&e, "only 1 planar end face");
    let (b, e) = mesh_err("bad/npstl_bin_HalfDonut.stl", StlFormat::Binary, 1);
    assert!(b.warnings[0].contains("1 trailing byte"));
    not_a_pipe(&e, "only 1 planar end face");
    assert_eq!(a.triangles.len(), 288);
    assert_eq!(b.triangles.len(), 288);
    for (s, t) in a.triangles.iter().zip(&b.triangles) {
        for k in 0..3 {
            assert!((s.vertices[k] - t.vertices[k]).norm() < 1e-5);
        }
    }
    // the moon, CR-only line ends and a non-ASCII name: same triangles, a crescent prism
    // 0.35 mm thick. Its horns are sharp, so its wall is not one smooth region, but its two
    // flat faces border the curved wall with sharp rims and are compact: the coarse-wall rule
    // takes them as end faces, and the skeleton stage refuses the plate ("a disc, not a pipe",
    // tests/corpus.rs)
    for rel in ["bad/npstl_mac_CR.stl", "bad/npstl_ascii_Moon_Chinese.stl"] {
        match run(rel) {
            Outcome::Part(p) => {
                assert!(
                    (p.top.centre.z - 0.35).abs() < 1e-3,
                    "{rel}: {:?}",
                    p.top.centre
                );
                assert_eq!(p.mesh.faces.len(), 116, "{rel}");
            }
            Outcome::Mesh(_, e) => panic!("{rel}: {e}"),
            Outcome::Read(e) => panic!("{rel}: {e}"),
        }
    }
    // the wing: two planar faces (root and tip) between a smooth skin, but airfoil-shaped
    let (d, e) = mesh_err("bad/npstl_bwb.stl", StlFormat::Ascii, 0);
    assert_eq!(d.triangles.len(), 4464);
    not_a_pipe(&e, "slender slivers");
    // inconsistent winding repaired, then inward normals flipped; a tetrahedron-like solid
    let (d, e) = mesh_err("bad/npstl_triamid.stl", StlFormat::Binary, 0);
    let w = repairs(&d);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w[0].contains("winding inconsistent"));
    assert!(w[1].contains("inwards"));
    not_a_pipe(&e, BOX);
}

#[test]
fn bad_trimesh_files() {
    for rel in [
        "bad/trimesh_empty.stl",
        "bad/trimesh_stl_empty_ascii.stl",
        "bad/trimesh_stl_empty_bin.stl",
    ] {
        match run(rel) {
            Outcome::Read(StlError::Empty) => {}
            other => panic!("{rel}: {other:?}"),
        }
    }
    let (d, e) = mesh_err("bad/trimesh_busted.stl", StlFormat::Binary, 0);
    assert_eq!(d.triangles.len(), 3878);
    // four tiny planar faces between curved walls: reported as a branch, with where they are
    match &e {
        MeshError::Branch { ends: 4, found } => assert_eq!(found.matches("around (").count(), 4),
        other => panic!("expected Branch with 4 ends, got {other:?}"),
    }

    let (_, e) = mesh_err("bad/trimesh_multibody.stl", StlFormat::Ascii, 1);
    assert!(
        matches!(&e, MeshError::MultipleBodies { bodies } if bodies.len() == 2),
        "{e}"
    );
    let (d, e) = mesh_err(
        "bad/trimesh_two_objects_mixed_case.stl",
        StlFormat::Ascii,
        1,
    );
    assert!(d.warnings[0].contains("2 solids"));
    assert!(
        matches!(&e, MeshError::MultipleBodies { bodies } if bodies.len() == 2),
        "{e}"
    );

    let (_, e) = mesh_err("bad/trimesh_shared.stl", StlFormat::Binary, 0);
    match e {
        MeshError::NonManifold { edges, faces, at } => {
            assert_eq!((edges, faces), (1, 4));
            assert!((at - nalgebra::Point3::new(0.5, 0.5, 0.0)).norm() < 1e-6);
        }
        other => panic!("{other:?}"),
    }
    let (d, e) = mesh_err("bad/trimesh_soup.stl", StlFormat::Binary, 0);
    assert_eq!(d.triangles.len(), 100);
    assert!(
        matches!(&e, MeshError::MultipleBodies { bodies } if bodies.len() == 100),
        "{e}"
    );
}

/// Every file in the corpus is covered by a test above; the vendored files are the 17 MIT/BSD
/// ones.
#[test]
fn every_corpus_file_is_listed() {
    let src = include_str!("corpus_mesh.rs");
    let check = |dir: &std::path::Path| {
        let files = common::corpus_listing(dir);
        for f in &files {
            assert!(src.contains(&format!("\"{f}\"")), "{f} has no test");
        }
        files.len()
    };
    assert_eq!(check(&common::vendored_corpus()), 17);
    if let Some(dir) = common::external_corpus() {
        assert_eq!(check(&dir), 26);
    }
}
