//! The catalogues of fixtures: the paper's pipes (Fig. 14–16), the bent pipes, and the tubes of the
//! skeleton tests.

use crate::{Centreline, Piece, PipeSpec, Section};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

pub(crate) fn circle(radius: f64) -> Section {
    Section::Circle { radius }
}

fn paper_spec(name: &str, pieces: Vec<Piece>, outer: Section, bore: Section) -> PipeSpec {
    let centreline = Centreline { pieces };
    // ≈ 1 mm rings, but at most 64 ring segments so that a fixture stays ≲ 25k triangles.
    let l = centreline.length();
    PipeSpec {
        name: name.to_string(),
        centreline,
        outer,
        bore: Some(bore),
        n_around: 96,
        ring_spacing: (l / 64.0).max(1.0),
    }
}

/// The five paper-style fixtures: outer circle radius 8 and bore radius 6 unless said,
/// bends mild (the surface normal turns ≤ 12° along any path: they were chosen when each path
/// printed at fixed A and C, the paper's method; [`bent_fixtures`] has real bends),
/// 96 vertices a ring, rings ≈ 1 mm apart (wider where needed to stay ≲ 25k triangles).
/// Every fixture's z rises monotonically along the centreline and every surface generator line.
pub fn paper_fixtures() -> Vec<PipeSpec> {
    let o = circle(8.0);
    let b = circle(6.0);
    vec![
        paper_spec("straight", vec![Piece::Line { length: 60.0 }], o, b),
        paper_spec(
            "arc_circle",
            vec![Piece::Arc {
                radius: 250.0,
                angle_rad: 12f64.to_radians(),
                toward_rad: 0.0,
            }],
            o,
            b,
        ),
        paper_spec(
            "arc_ellipse",
            vec![Piece::Arc {
                radius: 250.0,
                angle_rad: 12f64.to_radians(),
                toward_rad: 0.0,
            }],
            Section::Ellipse { a: 10.0, b: 7.0 },
            Section::Ellipse { a: 8.0, b: 5.0 },
        ),
        paper_spec(
            "s_bend",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 60.0,
                    angle_rad: 12f64.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Arc {
                    radius: 60.0,
                    angle_rad: 12f64.to_radians(),
                    toward_rad: PI,
                },
                Piece::Line { length: 10.0 },
            ],
            o,
            b,
        ),
        paper_spec(
            "space_curve",
            vec![
                Piece::Line { length: 5.0 },
                Piece::Helix {
                    radius: 20.0,
                    pitch: 400.0,
                    angle_rad: 0.72,
                    toward_rad: 0.0,
                },
            ],
            o,
            b,
        ),
    ]
}

/// The paper's bent cases with real bends (Fig. 14 and 16), and elbows, for the simultaneous A/C
/// planner: outer circle radius 8 and bore radius 6 unless said.
///
/// - `bend60`: a plane arc of 60° on R 60 (Ø16/Ø12);
/// - `ellipse45`: the 10 × 7 mm ellipse (bore 8 × 5) on a 45° arc of R 80;
/// - `s_bend30`: 10 mm line, ±30° arcs of R 60, 10 mm line;
/// - `helix`: 5 mm line and one turn of a helix of radius 10 and pitch 150;
/// - `multi_segment`: a plane curve of lines and arcs of 20°, 20° and 15° (R 50, 50, 70), bending
///   both ways;
/// - `elbow45`, `elbow90`: OD 20, ID 16 on a bend radius of 2.5 × OD (50 mm).
pub fn bent_fixtures() -> Vec<PipeSpec> {
    let o = circle(8.0);
    let b = circle(6.0);
    let arc = |radius: f64, deg: f64, toward_rad: f64| Piece::Arc {
        radius,
        angle_rad: deg.to_radians(),
        toward_rad,
    };
    let line = |length: f64| Piece::Line { length };
    vec![
        paper_spec("bend60", vec![arc(60.0, 60.0, 0.0)], o, b),
        paper_spec(
            "ellipse45",
            vec![arc(80.0, 45.0, 0.0)],
            Section::Ellipse { a: 10.0, b: 7.0 },
            Section::Ellipse { a: 8.0, b: 5.0 },
        ),
        paper_spec(
            "s_bend30",
            vec![
                line(10.0),
                arc(60.0, 30.0, 0.0),
                arc(60.0, 30.0, PI),
                line(10.0),
            ],
            o,
            b,
        ),
        paper_spec(
            "helix",
            vec![
                line(5.0),
                Piece::Helix {
                    radius: 10.0,
                    pitch: 150.0,
                    angle_rad: TAU,
                    toward_rad: 0.0,
                },
            ],
            o,
            b,
        ),
        paper_spec(
            "multi_segment",
            vec![
                line(8.0),
                arc(50.0, 20.0, 0.0),
                line(8.0),
                arc(50.0, 20.0, PI),
                arc(70.0, 15.0, 0.0),
                line(8.0),
            ],
            o,
            b,
        ),
        paper_spec(
            "elbow45",
            vec![arc(50.0, 45.0, 0.0)],
            circle(10.0),
            circle(8.0),
        ),
        paper_spec(
            "elbow90",
            vec![arc(50.0, 90.0, 0.0)],
            circle(10.0),
            circle(8.0),
        ),
    ]
}

/// The 16 skeletonizer test tubes: outer radius 10, solid or hollow (bore radius 8); straight,
/// 90° bend, S-bend and helix; each at about 5k and 50k triangles. Names like
/// `straight_solid_5k`.
pub fn skeleton_tubes() -> Vec<PipeSpec> {
    let shapes: [(&str, Vec<Piece>); 4] = [
        ("straight", vec![Piece::Line { length: 100.0 }]),
        (
            "bend90",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: FRAC_PI_2,
                    toward_rad: 0.0,
                },
                Piece::Line { length: 10.0 },
            ],
        ),
        (
            "sbend",
            vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: 60f64.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Arc {
                    radius: 40.0,
                    angle_rad: 60f64.to_radians(),
                    toward_rad: PI,
                },
                Piece::Line { length: 10.0 },
            ],
        ),
        (
            "helix",
            vec![Piece::Helix {
                radius: 25.0,
                pitch: 120.0,
                angle_rad: 4.0,
                toward_rad: 0.0,
            }],
        ),
    ];
    let mut out = Vec::new();
    for (name, pieces) in shapes {
        for (kind, bore) in [("solid", None), ("hollow", Some(circle(8.0)))] {
            for (tag, count) in [("5k", 5_000), ("50k", 50_000)] {
                let spec = PipeSpec {
                    name: format!("{name}_{kind}_{tag}"),
                    centreline: Centreline {
                        pieces: pieces.clone(),
                    },
                    outer: circle(10.0),
                    bore,
                    n_around: 32,
                    ring_spacing: 1.0,
                };
                out.push(spec.with_triangle_count(count));
            }
        }
    }
    out
}

/// The tight elbow of the collision-aware orientation (issue 9): a 60° bend on a radius of
/// 3.75 outer radii (Ø16/Ø12, 30 mm bend radius) with 10 mm legs. On the wide trunnion the
/// carriage meets the layers already printed on its inner side at the least lean, so the planner
/// leans the nozzle around them (`;AVOID` paths).
pub fn tight60() -> PipeSpec {
    PipeSpec {
        name: "tight60".into(),
        centreline: Centreline {
            pieces: vec![
                Piece::Line { length: 10.0 },
                Piece::Arc {
                    radius: 30.0,
                    angle_rad: 60f64.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Line { length: 10.0 },
            ],
        },
        outer: Section::Circle { radius: 8.0 },
        bore: Some(Section::Circle { radius: 6.0 }),
        n_around: 96,
        ring_spacing: 1.0,
    }
}
