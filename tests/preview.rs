//! `pipeslice preview`: PNG and SVG pictures with both panels, deterministic.

use pipeslice::preview::{render, PhaseFilter, PreviewError, PreviewOptions, View};
use pipeslice::profile::Profile;
use pipeslice_testkit::SyntheticPipe;

fn program() -> (String, Profile) {
    let mut p = Profile::embedded_default();
    p.table.diameter = 24.0;
    let sp = SyntheticPipe {
        radius: 10.0,
        height: 12.0,
        axial_layers: 3,
        ..SyntheticPipe::default()
    };
    (sp.program(&p), p)
}

/// Counts pixels that differ from white in the columns [x0, x1), skipping the frame and titles.
fn ink(png: &[u8], x0: u32, x1: u32) -> (usize, u32, u32) {
    let pm = tiny_skia::Pixmap::decode_png(png).unwrap();
    let (w, h) = (pm.width(), pm.height());
    let mut n = 0;
    for y in 160..h - 100 {
        for x in x0.max(12)..x1.min(w - 12) {
            let c = pm.pixel(x, y).unwrap();
            if c.red() < 240 || c.green() < 240 || c.blue() < 240 {
                n += 1;
            }
        }
    }
    (n, w, h)
}

#[test]
fn png_has_both_panels_and_is_deterministic() {
    let (g, p) = program();
    let pic = render(&g, &p, &PreviewOptions::default()).unwrap();
    let a = pic.png_bytes().unwrap();
    let b = render(&g, &p, &PreviewOptions::default())
        .unwrap()
        .png_bytes()
        .unwrap();
    assert_eq!(a, b, "same bytes twice");
    assert_eq!(&a[1..4], b"PNG");
    let (left, w, h) = ink(&a, 0, 800);
    let (right, _, _) = ink(&a, 800, 1600);
    assert_eq!((w, h), (1600, 800));
    assert!(left > 5000, "part panel drawn: {left}");
    assert!(right > 2000, "machine panel drawn: {right}");
    if let Ok(dir) = std::env::var("PIPESLICE_PREVIEW_DIR") {
        std::fs::write(format!("{dir}/preview-iso.png"), &a).unwrap();
    }
}

#[test]
fn svg_has_both_panels_and_is_deterministic() {
    let (g, p) = program();
    let s = render(&g, &p, &PreviewOptions::default())
        .unwrap()
        .svg_string();
    assert_eq!(
        s,
        render(&g, &p, &PreviewOptions::default())
            .unwrap()
            .svg_string()
    );
    assert!(s.starts_with("<svg"));
    assert!(s.trim_end().ends_with("</svg>"));
    assert!(s.contains("<title>PART FRAME - WHAT GETS BUILT</title>"));
    assert!(s.contains("<title>MACHINE FRAME - WHAT THE NOZZLE DOES</title>"));
    // bead polylines in both halves
    let mut halves = [0usize; 2];
    for l in s
        .lines()
        .filter(|l| l.starts_with("<polyline") && l.contains("stroke-width=\"1.4\""))
    {
        let pts = l.split("points=\"").nth(1).unwrap();
        let x: f32 = pts.split(',').next().unwrap().parse().unwrap();
        halves[(x >= 800.0) as usize] += 1;
    }
    assert!(halves[0] > 10 && halves[1] > 10, "{halves:?}");
}

#[test]
fn views_and_phases() {
    let (g, p) = program();
    let mut seen = Vec::new();
    for view in [View::Iso, View::Front, View::Top, View::Side] {
        for phase in [PhaseFilter::Support, PhaseFilter::Axial, PhaseFilter::All] {
            let o = PreviewOptions {
                width: 800,
                height: 400,
                view,
                phase,
                travels: false,
                marks: Vec::new(),
                lean_deg: None,
            };
            let png = render(&g, &p, &o).unwrap().png_bytes().unwrap();
            let (l, _, _) = ink(&png, 0, 400);
            assert!(l > 100, "{view:?} {phase:?}");
            seen.push(png);
        }
    }
    // different views and phases give different pictures
    for i in 0..seen.len() {
        for j in i + 1..seen.len() {
            assert_ne!(seen[i], seen[j], "{i} {j}");
        }
    }
    if let Ok(dir) = std::env::var("PIPESLICE_PREVIEW_DIR") {
        let o = PreviewOptions {
            view: View::Front,
            ..PreviewOptions::default()
        };
        std::fs::write(
            format!("{dir}/preview-front.png"),
            render(&g, &p, &o).unwrap().png_bytes().unwrap(),
        )
        .unwrap();
    }
}

#[test]
fn errors() {
    let (_, p) = program();
    assert!(matches!(
        render("G28\nG0 X1\n", &p, &PreviewOptions::default()),
        Err(PreviewError::Empty(_))
    ));
    let o = PreviewOptions {
        width: 10,
        ..PreviewOptions::default()
    };
    let (g, _) = program();
    assert!(matches!(
        render(&g, &p, &o),
        Err(PreviewError::Size(10, 800))
    ));
}

/// Issue 11 item 14: the layer ramp is labelled with the layers' own numbers (the slicer
/// numbers axial layers from 0).
#[test]
fn layer_legend_shows_the_layer_numbers() {
    let (g, p) = program();
    let svg = |g: &str| {
        render(g, &p, &PreviewOptions::default())
            .unwrap()
            .svg_string()
    };
    let labels = |s: &str| -> Vec<String> {
        let titles: Vec<&str> = s
            .split("<title>")
            .skip(1)
            .map(|t| t.split("</title>").next().unwrap())
            .collect();
        let i = titles.iter().position(|t| *t == "AXIAL LAYER").unwrap();
        vec![titles[i + 1].to_string(), titles[i + 2].to_string()]
    };
    // the synthetic program numbers its three layers 1..3
    assert_eq!(labels(&svg(&g)), ["1", "3"]);
    // the slicer's 0..2
    let zero_based: String = g
        .lines()
        .map(|l| {
            for tag in [";LAYER:axial ", ";PATH:"] {
                if let Some(rest) = l.strip_prefix(tag) {
                    let (n, tail) = rest.split_once(' ').unwrap_or((rest, ""));
                    let n: u32 = n.parse().unwrap();
                    let sep = if tail.is_empty() { "" } else { " " };
                    return format!("{tag}{}{sep}{tail}\n", n - 1);
                }
            }
            format!("{l}\n")
        })
        .collect();
    assert_ne!(zero_based, g);
    assert_eq!(labels(&svg(&zero_based)), ["0", "2"]);
}

/// `lean_deg` colours the axial moves by their lean: 0° at the ramp's first colour, the head's
/// lean budget (and beyond) at its last; support moves keep theirs; the legend's ramp is there.
#[test]
fn lean_colours_follow_the_lean() {
    let (g, p) = program();
    let replay = pipeslice::gcode::parse::parse(&g);
    let axial: Vec<usize> = replay
        .moves
        .iter()
        .filter(|m| {
            m.kind == pipeslice::gcode::parse::ReplayKind::Extrude
                && m.phase == pipeslice::gcode::parse::Phase::Axial
        })
        .map(|m| m.line)
        .collect();
    assert!(!axial.is_empty());
    let svg = |lean: f64| {
        let opts = PreviewOptions {
            lean_deg: Some(axial.iter().map(|&l| (l, lean)).collect()),
            ..PreviewOptions::default()
        };
        render(&g, &p, &opts).unwrap().svg_string()
    };
    // the beads' stroke colours, lightened with depth toward white: the ramp's first colour
    // (violet, 110 30 110) keeps blue above green, its last (yellow, 245 190 30) green above blue
    let families = |s: &str| {
        let (mut violet, mut yellow) = (0usize, 0usize);
        for part in s.split("<polyline stroke=\"#").skip(1) {
            let hex = |i: usize| u8::from_str_radix(&part[i..i + 2], 16).unwrap();
            let (r, g, b) = (hex(0), hex(2), hex(4));
            if b > g && r > g {
                violet += 1;
            } else if g > b && r > g {
                yellow += 1;
            }
        }
        (violet, yellow)
    };
    let upright = svg(0.0);
    let leaning = svg(40.0);
    let (uv, uy) = families(&upright);
    let (lv, ly) = families(&leaning);
    assert!(
        uv > lv + 10 && ly > uy + 10,
        "upright {uv}/{uy}, leaning {lv}/{ly}"
    );
    // without lean figures the axial layers are shaded by layer as before
    let by_layer = render(&g, &p, &PreviewOptions::default())
        .unwrap()
        .svg_string();
    assert_ne!(by_layer, upright);
}

#[test]
fn color_lean_needs_the_model() {
    let dir = std::env::temp_dir().join(format!("pipeslice-preview-lean-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (g, _) = program();
    let gcode = dir.join("p.gcode");
    std::fs::write(&gcode, g).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pipeslice"))
        .args(["preview", gcode.to_str().unwrap(), "-o"])
        .arg(dir.join("p.svg"))
        .args(["--color", "lean"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--color lean needs the model (--model"),
        "{err}"
    );
    assert!(!dir.join("p.svg").exists());
}
