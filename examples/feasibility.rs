//! The feasibility map: which plane bends (bend angle × bend radius / pipe radius) print on the
//! default profile and on `profiles/wide-trunnion.toml`, each cell computed by the whole
//! pipeline and its pre-flight check on an exact Ø16/Ø12 elbow: 10 mm legs and an arc between.
//!
//! `cargo run --release --example feasibility -- [docs/feasibility.svg]` writes the picture and
//! prints the table (Markdown) on stdout; `-- --cell ANGLE RATIO 0|1` runs one cell on the
//! default (0) or the wide-trunnion (1) profile and prints its outcome and reason.

use pipeslice::profile::Profile;
use pipeslice_testkit::{Centreline, Piece, PipeSpec, Section};
use std::fmt::Write as _;

const ANGLES: [f64; 11] = [
    10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0,
];
const RATIOS: [f64; 5] = [2.5, 3.75, 5.0, 7.5, 12.5];
const R_PIPE: f64 = 8.0;
/// Straight legs before and after the arc, mm (an elbow with its spigots).
const LEG: f64 = 10.0;

#[derive(Clone, Copy, PartialEq)]
enum Outcome {
    Prints,
    Lean,
    Collision,
    Fit,
    Support,
    Other,
}

impl Outcome {
    fn word(self) -> &'static str {
        match self {
            Outcome::Prints => "prints",
            Outcome::Lean => "lean",
            Outcome::Collision => "collides",
            Outcome::Fit => "too big",
            Outcome::Support => "support",
            Outcome::Other => "refused",
        }
    }
    fn colour(self) -> &'static str {
        match self {
            Outcome::Prints => "#4caf50",
            Outcome::Lean => "#ff9800",
            Outcome::Collision => "#e53935",
            Outcome::Fit => "#9e9e9e",
            Outcome::Support => "#8e24aa",
            Outcome::Other => "#616161",
        }
    }
}

fn run(profile: &Profile, angle_deg: f64, ratio: f64) -> (Outcome, String) {
    let spec = PipeSpec {
        name: format!("arc{angle_deg}_{ratio}"),
        centreline: Centreline {
            pieces: vec![
                Piece::Line { length: LEG },
                Piece::Arc {
                    radius: ratio * R_PIPE,
                    angle_rad: angle_deg.to_radians(),
                    toward_rad: 0.0,
                },
                Piece::Line { length: LEG },
            ],
        },
        outer: Section::Circle { radius: R_PIPE },
        bore: Some(Section::Circle { radius: 6.0 }),
        n_around: 96,
        ring_spacing: 1.0,
    };
    let mut stl = Vec::new();
    if pipeslice::stl::write_binary_stl(&mut stl, "feasibility", &spec.triangles()).is_err() {
        return (Outcome::Other, "cannot write the STL".into());
    }
    let opts = pipeslice::SliceOptions::default();
    let result = match pipeslice::run_stages(&stl[..], profile, &opts, &mut |_, _| {}) {
        Ok(r) => r,
        Err(e) => {
            let msg = e.to_string();
            let o = if msg.starts_with("part of the pipe cannot be reached") {
                Outcome::Lean
            } else if msg.starts_with("part of the pipe cannot be printed clear of the head") {
                // the planner found no orientation within the lean budget clear of collisions
                Outcome::Collision
            } else if msg.contains("does not fit the machine") {
                Outcome::Fit
            } else if msg.contains("turns downward") {
                Outcome::Support
            } else {
                Outcome::Other
            };
            return (o, msg);
        }
    };
    match pipeslice::pipeline::write_checked(
        &result,
        profile,
        &pipeslice::check::CheckOptions::default(),
    ) {
        Ok((_, report)) if report.is_clean() => (
            Outcome::Prints,
            if result.stats.avoided_paths > 0 {
                format!(
                    "(collision avoidance: {} paths, {} points, up to {:.1}° beyond the least lean)",
                    result.stats.avoided_paths,
                    result.stats.avoided_points,
                    result.stats.max_avoid_lean_deg
                )
            } else {
                String::new()
            },
        ),
        Ok((_, report)) => (
            Outcome::Collision,
            report
                .violations
                .first()
                .map(|f| f.message.clone())
                .unwrap_or_default(),
        ),
        Err(e) => (Outcome::Other, e.to_string()),
    }
}

fn main() -> anyhow::Result<()> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "docs/feasibility.svg".into());
    let wide_path = concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/wide-trunnion.toml");
    let profiles = [
        ("default (A ±90°)", Profile::embedded_default()),
        (
            "wide-trunnion (A ±130°)",
            Profile::from_toml_str(&std::fs::read_to_string(wide_path)?, wide_path)?,
        ),
    ];
    // `--cell ANGLE RATIO PROFILE_INDEX`: one cell only, its outcome and reason on stdout
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--cell") {
        let num = |i: usize| -> anyhow::Result<f64> {
            Ok(args.get(i).map_or(Ok(0.0), |a| a.parse::<f64>())?)
        };
        let pi = (num(4)? as usize).min(1);
        let (o, why) = run(&profiles[pi].1, num(2)?, num(3)?);
        println!("{}: {} {why}", profiles[pi].0, o.word());
        return Ok(());
    }
    let (cw, ch, left, top, gap) = (58.0, 30.0, 90.0, 60.0, 40.0);
    let panel_w = left + cw * ANGLES.len() as f64;
    let width = 2.0 * panel_w + gap + 20.0;
    let height = top + ch * RATIOS.len() as f64 + 100.0;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        svg,
        r##"<rect width="100%" height="100%" fill="#ffffff"/>"##
    );
    let mut md = String::from("| profile | R/r | ");
    for a in ANGLES {
        let _ = write!(md, "{a}° | ");
    }
    md.push('\n');
    md.push_str(&format!("|---|---|{}\n", "---|".repeat(ANGLES.len())));
    for (pi, (pname, profile)) in profiles.iter().enumerate() {
        let x0 = 10.0 + pi as f64 * (panel_w + gap);
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="20" font-size="14" font-weight="bold">{pname}</text>"#,
            x0
        );
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="40">bend angle →   (Ø16/Ø12 elbow, 10 mm legs; rows: bend radius ÷ pipe radius)</text>"#,
            x0 + left
        );
        for (ri, &ratio) in RATIOS.iter().enumerate() {
            let y = top + ri as f64 * ch;
            let _ = writeln!(
                svg,
                r#"<text x="{}" y="{}">R/r = {ratio}</text>"#,
                x0,
                y + ch * 0.6
            );
            let _ = write!(md, "| {pname} | {ratio} | ");
            for (ai, &angle) in ANGLES.iter().enumerate() {
                let (o, why) = run(profile, angle, ratio);
                eprintln!("{pname} {angle}° R/r {ratio}: {} {}", o.word(), why);
                let x = x0 + left + ai as f64 * cw;
                let _ = writeln!(
                    svg,
                    r##"<rect x="{x}" y="{y}" width="{}" height="{}" fill="{}" stroke="#ffffff"/>"##,
                    cw - 2.0,
                    ch - 2.0,
                    o.colour()
                );
                let _ = writeln!(
                    svg,
                    r##"<text x="{}" y="{}" fill="#ffffff" text-anchor="middle">{}</text>"##,
                    x + cw / 2.0,
                    y + ch * 0.6,
                    o.word()
                );
                let _ = write!(md, "{} | ", o.word());
            }
            md.push('\n');
        }
        for (ai, &angle) in ANGLES.iter().enumerate() {
            let _ = writeln!(
                svg,
                r#"<text x="{}" y="{}" text-anchor="middle">{angle}°</text>"#,
                x0 + left + ai as f64 * cw + cw / 2.0,
                top + ch * RATIOS.len() as f64 + 16.0
            );
        }
    }
    let ly = top + ch * RATIOS.len() as f64 + 45.0;
    for (i, o) in [
        Outcome::Prints,
        Outcome::Lean,
        Outcome::Collision,
        Outcome::Fit,
        Outcome::Support,
        Outcome::Other,
    ]
    .iter()
    .enumerate()
    {
        let x = 10.0 + (i % 3) as f64 * 290.0;
        let ly = ly + (i / 3) as f64 * 20.0;
        let what = match o {
            Outcome::Prints => "prints clean (pre-flight check)",
            Outcome::Lean => "refused: lean beyond the head's budget",
            Outcome::Collision => "refused: head meets part/support/table",
            Outcome::Fit => "refused: does not fit the machine",
            Outcome::Support => "refused: planar support cannot follow",
            Outcome::Other => "refused: other reason",
        };
        let _ = writeln!(
            svg,
            r#"<rect x="{x}" y="{}" width="14" height="14" fill="{}"/><text x="{}" y="{}">{what}</text>"#,
            ly - 11.0,
            o.colour(),
            x + 18.0,
            ly
        );
    }
    svg.push_str("</svg>\n");
    std::fs::write(&out, svg)?;
    print!("{md}");
    Ok(())
}
