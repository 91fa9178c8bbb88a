//! Every corpus file (vendored in tests/data/corpus, plus those of `PIPESLICE_CORPUS` when given) through the binary: each ends in G-code or in one clear error
//! (exit 1, the reason on the first line), never a panic, a hang or a partial output file.

mod common;

use common::*;
use std::time::Instant;

/// (file, expected first-line substring). None of the corpus files is a printable pipe.
const EXPECTED: &[(&str, &str)] = &[
    ("real/gliax_eartube.stl", "no two planar end faces found"),
    ("real/gliax_y_piece.stl", "no two planar end faces found"),
    ("real/nozzle_elbow.stl", "overlap each other"),
    ("real/nozzle_tube.stl", "overlap each other"),
    ("real/trimesh_torus.stl", "none is planar"),
    ("bad/admesh_block_fill-holes-bad.stl", "a box or block"),
    ("bad/admesh_block_nearby-good.stl", "a box or block"),
    (
        "bad/admesh_block_normal-directions-bad.stl",
        "a box or block",
    ),
    (
        "bad/admesh_block_remove-unconnected-bad.stl",
        "2 separate bodies",
    ),
    (
        "bad/admesh_conveyor_nearby-bad.stl",
        "1 hole(s) too large to close",
    ),
    ("bad/npstl_CubeInvalidUnicode.stl", "a box or block"),
    (
        "bad/npstl_StarWithEmptyHeader.stl",
        "no two planar end faces found",
    ),
    ("bad/npstl_ascii_HalfDonut.stl", "only 1 planar end face"),
    (
        "bad/npstl_ascii_Moon_Chinese.stl",
        "this is a disc, not a pipe",
    ),
    ("bad/npstl_bin_HalfDonut.stl", "only 1 planar end face"),
    ("bad/npstl_bwb.stl", "slender slivers"),
    ("bad/npstl_mac_CR.stl", "this is a disc, not a pipe"),
    ("bad/npstl_triamid.stl", "no two planar end faces found"),
    ("bad/trimesh_busted.stl", "the model branches"),
    ("bad/trimesh_empty.stl", "no triangles"),
    ("bad/trimesh_multibody.stl", "2 separate bodies"),
    ("bad/trimesh_shared.stl", "not manifold"),
    ("bad/trimesh_soup.stl", "separate bodies"),
    ("bad/trimesh_stl_empty_ascii.stl", "no triangles"),
    ("bad/trimesh_stl_empty_bin.stl", "no triangles"),
    (
        "bad/trimesh_two_objects_mixed_case.stl",
        "2 separate bodies",
    ),
];

#[test]
fn every_corpus_file_has_its_expected_outcome() {
    let listed: Vec<String> = {
        let mut v: Vec<String> = EXPECTED.iter().map(|(f, _)| f.to_string()).collect();
        v.sort();
        v
    };
    // every vendored file is listed, and with the whole corpus, every file of it
    for f in corpus_listing(&vendored_corpus()) {
        assert!(listed.contains(&f), "vendored {f} has no expectation");
    }
    if let Some(dir) = external_corpus() {
        assert_eq!(
            corpus_listing(&dir),
            listed,
            "the corpus and the expectations differ"
        );
    }
    let out_dir = tmpdir("corpus");
    let mut skipped = Vec::new();
    let mut ran = 0;
    for (file, expect) in EXPECTED {
        let Some(path) = corpus_file(file) else {
            skipped.push(*file);
            continue;
        };
        ran += 1;
        let out = out_dir.join("out.gcode");
        let t0 = Instant::now();
        let (code, _, err) = run(&[path.to_str().unwrap(), "-o", out.to_str().unwrap(), "-q"]);
        let secs = t0.elapsed().as_secs_f64();
        assert_eq!(code, 1, "{file}: exit {code}: {err}");
        let first = err.lines().next().unwrap_or("");
        assert!(
            first.starts_with("error: ") && first.contains(expect),
            "{file}: {first}"
        );
        assert!(!err.contains("panicked"), "{file}: {err}");
        assert!(!out.exists(), "{file}: a partial output file was left");
        assert!(secs < 10.0, "{file}: {secs:.1} s");
    }
    // the vendored files alone: 17 of the 26
    assert!(ran >= 17, "only {ran} corpus files ran");
    say_skipped("every_corpus_file_has_its_expected_outcome", &skipped);
}
