//! The committed fixtures are regenerable (byte-identical) and closed, manifold and outward.

use nalgebra::Point3;
use pipeslice_testkit::paper_fixtures;
use std::collections::BTreeMap;

fn fixture_bytes(name: &str) -> Vec<u8> {
    let path = format!("{}/fixtures/{name}.stl", env!("CARGO_MANIFEST_DIR"));
    std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}; run `cargo run --release --example gen_fixtures`"))
}

/// Parses a binary STL into triangles (f32 corners as f64).
fn parse(bytes: &[u8]) -> Vec<[Point3<f64>; 3]> {
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    assert_eq!(bytes.len(), 84 + 50 * n);
    (0..n)
        .map(|i| {
            let rec = &bytes[84 + 50 * i..84 + 50 * (i + 1)];
            let f = |k: usize| f32::from_le_bytes(rec[4 * k..4 * k + 4].try_into().unwrap()) as f64;
            [
                Point3::new(f(3), f(4), f(5)),
                Point3::new(f(6), f(7), f(8)),
                Point3::new(f(9), f(10), f(11)),
            ]
        })
        .collect()
}

#[test]
fn fixtures_are_regenerable() {
    for spec in paper_fixtures() {
        let mut fresh = Vec::new();
        pipeslice::stl::write_binary_stl(
            &mut fresh,
            &format!("pipeslice fixture {}", spec.name),
            &spec.triangles(),
        )
        .unwrap();
        assert!(
            fresh == fixture_bytes(&spec.name),
            "fixtures/{}.stl differs from the generator: run `cargo run --release --example gen_fixtures`",
            spec.name
        );
    }
}

#[test]
fn fixtures_are_closed_manifold_outward() {
    for spec in paper_fixtures() {
        let tris = parse(&fixture_bytes(&spec.name));
        // Weld by exact f32 coordinates.
        let mut ids: BTreeMap<[u32; 3], usize> = BTreeMap::new();
        let mut faces = Vec::new();
        for t in &tris {
            let f = t.map(|p| {
                let key = [p.x as f32, p.y as f32, p.z as f32].map(f32::to_bits);
                let next = ids.len();
                *ids.entry(key).or_insert(next)
            });
            faces.push(f);
        }
        let edges = pipeslice_testkit::closed_edge_count(&faces)
            .unwrap_or_else(|e| panic!("{}: {e}", spec.name));
        // Euler characteristic of a closed hollow pipe (torus) is 0.
        let chi = ids.len() as i64 - edges as i64 + faces.len() as i64;
        assert_eq!(chi, 0, "{}", spec.name);
        let vol: f64 = tris
            .iter()
            .map(|[a, b, c]| a.coords.dot(&b.coords.cross(&c.coords)) / 6.0)
            .sum();
        let exact = spec.exact_volume();
        assert!(vol > 0.0, "{}: inward-oriented", spec.name);
        assert!(
            (vol - exact).abs() < 0.01 * exact,
            "{}: volume {vol} vs exact {exact}",
            spec.name
        );
    }
}
