//! `pipeslice specimen`: the paper's flat tensile and bending specimens (section 4.2.2), driven
//! through the binary and measured from the G-code against the standards' exact geometry.

mod common;

use common::{bin, root};
use pipeslice::gcode::parse::{parse, ReplayKind, ReplayMove};
use pipeslice::kinematics::Kinematics;
use pipeslice::profile::Profile;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where the moves of a line belong: (specimen label, layer, `;TYPE:` word).
type Owner = (usize, usize, String);

struct Job {
    text: String,
    profile: Profile,
    stderr: String,
}

fn out_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipeslice-specimen-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], profile: Option<&Path>, name: &str) -> (std::process::Output, PathBuf) {
    let out = out_dir().join(name);
    let mut c = Command::new(bin());
    c.arg("specimen").args(args).arg("-o").arg(&out);
    if let Some(p) = profile {
        c.arg("--profile").arg(p);
    }
    (c.output().unwrap(), out)
}

fn job(args: &[&str], profile: Option<&Path>, name: &str) -> Job {
    let (o, out) = run(args, profile, name);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {stderr}");
    let profile = match profile {
        Some(p) => Profile::from_toml_str(&std::fs::read_to_string(p).unwrap(), "test").unwrap(),
        None => Profile::embedded_default(),
    };
    Job {
        text: std::fs::read_to_string(out).unwrap(),
        profile,
        stderr,
    }
}

fn table_profile() -> PathBuf {
    root().join("profiles").join("specimen-table.toml")
}

/// Line → owner, from the `;SPECIMEN:s layer=i beads=…` and `;TYPE:…` comments.
fn owners(text: &str) -> Vec<Option<Owner>> {
    let mut v = vec![None];
    let mut spec: Option<(usize, usize)> = None;
    let mut ty: Option<String> = None;
    for l in text.lines() {
        if let Some(r) = l.strip_prefix(";SPECIMEN:") {
            let mut it = r.split_whitespace();
            let s = it.next().unwrap().parse().unwrap();
            let layer = it
                .next()
                .and_then(|w| w.strip_prefix("layer="))
                .unwrap()
                .parse()
                .unwrap();
            spec = Some((s, layer));
            ty = None;
        } else if let Some(t) = l.strip_prefix(";TYPE:") {
            ty = Some(t.trim().to_string());
        } else if l.starts_with(";LAYER:") || l.starts_with(";PHASE:") {
            spec = None;
            ty = None;
        }
        v.push(match (spec, &ty) {
            (Some((s, i)), Some(t)) => Some((s, i, t.clone())),
            _ => None,
        });
    }
    v
}

/// Part-frame (table-frame) ends of an extruding move.
fn ends(kin: &Kinematics, m: &ReplayMove) -> ([f64; 3], [f64; 3]) {
    let a = kin.inverse(&m.from.xyz(), m.from.a, m.from.c);
    let b = kin.inverse(&m.to.xyz(), m.to.a, m.to.c);
    ([a.x, a.y, a.z], [b.x, b.y, b.z])
}

/// The exact ISO 527-2 1A area: 80 × 10 narrow, two 20 mm ends, four arcs of r = 24 rising 5 mm.
fn dumbbell_area() -> f64 {
    let r: f64 = 24.0;
    let a = (r * r - 19.0f64 * 19.0).sqrt();
    let prim = |u: f64| 0.5 * (u * (r * r - u * u).sqrt() + r * r * (u / r).asin());
    let under = 29.0 * a - prim(a);
    800.0 + 2.0 * (85.0 - 40.0 - a) * 20.0 + 4.0 * under
}

struct Measured {
    /// Per specimen: perimeter moves (x, y − centre at both ends), fill moves (layer, type,
    /// dx, dy), E.
    perimeter: BTreeMap<usize, Vec<[[f64; 2]; 2]>>,
    fills: BTreeMap<usize, Vec<(usize, String, f64, f64)>>,
    e: BTreeMap<usize, f64>,
    layers_z: Vec<f64>,
    /// Specimen centres (Y), from the header.
    centre: BTreeMap<usize, f64>,
    axial: BTreeMap<usize, usize>,
}

fn measure(j: &Job) -> Measured {
    let kin = Kinematics::from_config(&j.profile.kinematics);
    let own = owners(&j.text);
    let replay = parse(&j.text);
    // the header's specimen lines: "specimen s of K: N axial layers, … centre X … Y …"
    let mut centre = BTreeMap::new();
    let mut axial = BTreeMap::new();
    for l in j.text.lines().take_while(|l| l.starts_with(';')) {
        if let Some(r) = l.strip_prefix("; specimen ") {
            let s: usize = r.split_whitespace().next().unwrap().parse().unwrap();
            let n: usize = r
                .split(": ")
                .nth(1)
                .unwrap()
                .split_whitespace()
                .next()
                .unwrap()
                .parse()
                .unwrap();
            let y: f64 = r.rsplit(" Y ").next().unwrap().parse().unwrap();
            centre.insert(s, y - j.profile.kinematics.pivot[1]);
            axial.insert(s, n);
        }
    }
    let mut m = Measured {
        perimeter: BTreeMap::new(),
        fills: BTreeMap::new(),
        e: BTreeMap::new(),
        layers_z: Vec::new(),
        centre,
        axial,
    };
    for mv in &replay.moves {
        if mv.kind != ReplayKind::Extrude {
            continue;
        }
        let Some((s, layer, ty)) = own[mv.line].clone() else {
            panic!(
                "extruding move at line {} outside a specimen's ;TYPE: block",
                mv.line
            );
        };
        let (a, b) = ends(&kin, mv);
        let cy = m.centre[&s];
        *m.e.entry(s).or_default() += mv.e;
        if !m.layers_z.iter().any(|z| (z - b[2]).abs() < 1e-6) {
            m.layers_z.push(b[2]);
        }
        assert!((a[2] - b[2]).abs() < 1e-9, "planar moves");
        if ty == "perimeter" {
            m.perimeter
                .entry(s)
                .or_default()
                .push([[a[0], a[1] - cy], [b[0], b[1] - cy]]);
        } else {
            m.fills
                .entry(s)
                .or_default()
                .push((layer, ty, b[0] - a[0], b[1] - a[1]));
        }
    }
    m.layers_z.sort_by(f64::total_cmp);
    m
}

/// The extent along coordinate `k` of the moves' ends.
fn extent(segs: &[[[f64; 2]; 2]], k: usize) -> f64 {
    let (lo, hi) = segs
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[k]), hi.max(p[k]))
        });
    hi - lo
}

/// 20 layers 0.2 mm apart from 0.2 to 4.0 mm; each fill move's bead direction as its specimen's
/// layer split says; the extruded volume within ±3 % of the specimen's.
fn common_checks(m: &Measured, j: &Job, area: f64, labels: &[(usize, usize)]) {
    assert_eq!(m.layers_z.len(), 20, "{:?}", m.layers_z);
    for (i, z) in m.layers_z.iter().enumerate() {
        assert!(
            (z - 0.2 * (i + 1) as f64).abs() < 1e-3,
            "layer {i} at z {z}"
        );
    }
    assert_eq!(m.axial.len(), labels.len());
    let fil = j.profile.filament_area();
    for &(s, n) in labels {
        assert_eq!(m.axial[&s], n, "specimen {s}'s split in the header");
        let fills = &m.fills[&s];
        let mut per_layer = [0usize; 20];
        for (layer, ty, dx, dy) in fills {
            let want_axial = *layer >= 20 - n;
            per_layer[*layer] += 1;
            if want_axial {
                assert_eq!(ty, "axial", "specimen {s} layer {layer}");
                assert!(
                    dy.abs() < 1e-3 && dx.abs() > 1e-3,
                    "axial bead along X: {dx} {dy}"
                );
            } else {
                assert_eq!(ty, "radial", "specimen {s} layer {layer}");
                assert!(
                    dx.abs() < 1e-3 && dy.abs() > 1e-3,
                    "radial bead along Y: {dx} {dy}"
                );
            }
        }
        assert!(
            per_layer.iter().all(|&c| c > 10),
            "every layer filled: {per_layer:?}"
        );
        let v = m.e[&s] * fil;
        let want = area * 4.0;
        assert!(
            (v / want - 1.0).abs() < 0.03,
            "specimen {s}: extruded {v:.1} mm³, the specimen is {want:.1} mm³"
        );
        eprintln!(
            "specimen {s}: extruded {v:.1} mm³ of {want:.1} mm³ ({:+.2} %)",
            100.0 * (v / want - 1.0)
        );
    }
    // nothing outside the limits
    let l = &j.profile.limits;
    for mv in parse(&j.text).moves {
        let t = mv.to;
        assert!(t.x >= l.x[0] && t.x <= l.x[1] && t.y >= l.y[0] && t.y <= l.y[1]);
        assert!(t.z >= l.z[0] && t.z <= l.z[1], "line {}", mv.line);
        assert!(t.a == 0.0 && t.c == 0.0, "table flat");
    }
}

fn check_passes(gcode: &Path, profile: Option<&Path>) {
    let mut c = Command::new(bin());
    c.arg("check").arg(gcode);
    if let Some(p) = profile {
        c.arg("--profile").arg(p);
    }
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "check: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn tensile_series_0_10_20_measures_as_iso_527_2_type_1a() {
    let p = table_profile();
    let j = job(
        &["--kind", "tensile", "--axial-layers", "0,10,20"],
        Some(&p),
        "tensile.gcode",
    );
    assert!(
        j.text.contains("; standard: ISO 527-2 type 1A dumbbell"),
        "header"
    );
    assert!(j.text.contains("; expected mass: "), "header");
    assert!(j.text.contains(
        "; specimen 2 of 3: 10 axial layers, 10 radial (layers 1–10 radial, 11–20 axial)"
    ));
    assert!(
        j.stderr
            .contains("specimens  3 (0 axial, 10 axial, 20 axial)"),
        "{}",
        j.stderr
    );
    let m = measure(&j);
    common_checks(&m, &j, dumbbell_area(), &[(1, 0), (2, 10), (3, 20)]);
    let w = j.profile.process.path_width;
    for (s, segs) in &m.perimeter {
        // the outline is the perimeter's centreline offset outward by half a bead
        let l3 = extent(segs, 0) + w;
        let b2 = extent(segs, 1) + w;
        // the width across the middle: where the perimeter crosses x = 0
        let ys: Vec<f64> = segs
            .iter()
            .filter(|g| (g[0][0] <= 0.0) != (g[1][0] <= 0.0))
            .map(|g| g[0][1] + (g[1][1] - g[0][1]) * (0.0 - g[0][0]) / (g[1][0] - g[0][0]))
            .collect();
        assert_eq!(ys.len(), 40, "twice per layer: {ys:?}");
        let b1 = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - ys.iter().copied().fold(f64::INFINITY, f64::min)
            + w;
        // the narrow portion: the straight moves along its edges
        let l1 = segs
            .iter()
            .filter(|g| (g[0][1] - g[1][1]).abs() < 1e-6 && g[0][1].abs() < 5.0)
            .map(|g| (g[1][0] - g[0][0]).abs())
            .fold(0.0, f64::max);
        let radii: Vec<f64> = segs
            .iter()
            .flatten()
            .filter(|p| p[0].abs() > 41.0 && p[0].abs() < 53.0)
            .map(|p| (p[0].abs() - 40.0).hypot(29.0 - p[1].abs()) - 0.5 * w)
            .collect();
        let (r_lo, r_hi) = radii
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
                (a.min(*r), b.max(*r))
            });
        eprintln!(
            "specimen {s}: l3 {l3:.3}, b2 {b2:.3}, b1 {b1:.3}, l1 {l1:.3}, r {r_lo:.3}…{r_hi:.3} ({} arc points)",
            radii.len()
        );
        // ISO 527-2 1A: l1 80 ± 2, b1 10.0 ± 0.2, b2 20.0 ± 0.2, r 24 ± 1, l3 170; the program
        // is exact, so much tighter than that
        assert!((l3 - 170.0).abs() < 0.02, "l3 {l3}");
        assert!((b2 - 20.0).abs() < 0.02, "b2 {b2}");
        assert!((b1 - 10.0).abs() < 0.02, "b1 {b1}");
        assert!((l1 - 80.0).abs() < 0.05, "l1 {l1}");
        assert!(radii.len() > 40);
        assert!(r_lo > 24.0 - 0.05 && r_hi < 24.0 + 0.05, "r {r_lo}…{r_hi}");
    }
    check_passes(&out_dir().join("tensile.gcode"), Some(&p));
    // the preview colours the two bead directions (legend and beads)
    let pic = pipeslice::preview::render(&j.text, &j.profile, &Default::default()).unwrap();
    let svg = pic.svg_string();
    for label in ["RADIAL BEADS", "AXIAL BEADS", "PERIMETER"] {
        assert!(
            svg.contains(label) || svg.contains(&label.replace(' ', "&#32;")),
            "{label}"
        );
    }
    let strokes = |pred: &dyn Fn(u8, u8, u8) -> bool| {
        svg.split("stroke=\"#")
            .skip(1)
            .filter(|s| {
                let h = |i: usize| u8::from_str_radix(&s[i..i + 2], 16).unwrap();
                pred(h(0), h(2), h(4))
            })
            .count()
    };
    let orange = strokes(&|r, g, b| r > g && g > b && r as i32 - b as i32 > 60);
    let blue = strokes(&|r, _, b| b as i32 - r as i32 > 40);
    assert!(
        orange > 100 && blue > 100,
        "axial {orange} and radial {blue} polylines"
    );
    if let Ok(dir) = std::env::var("PIPESLICE_PREVIEW_DIR") {
        std::fs::write(
            format!("{dir}/specimens_tensile.png"),
            pic.png_bytes().unwrap(),
        )
        .unwrap();
    }
}

#[test]
fn bending_bars_on_the_default_profile_measure_as_iso_178() {
    let j = job(
        &["--kind", "bending", "--axial-layers", "5", "--count", "3"],
        None,
        "bending.gcode",
    );
    assert!(j.text.contains("; standard: ISO 178 bar"));
    let m = measure(&j);
    common_checks(&m, &j, 800.0, &[(1, 5), (2, 5), (3, 5)]);
    let w = j.profile.process.path_width;
    let mut ys: Vec<f64> = m.centre.values().copied().collect();
    ys.sort_by(f64::total_cmp);
    for p in ys.windows(2) {
        assert!((p[1] - p[0] - 15.0).abs() < 1e-3, "bars 5 mm apart: {ys:?}");
    }
    for (s, segs) in &m.perimeter {
        let l = extent(segs, 0) + w;
        let b = extent(segs, 1) + w;
        eprintln!("bar {s}: {l:.3} × {b:.3} mm");
        // ISO 178: l 80 ± 2, b 10.0 ± 0.2
        assert!(
            (l - 80.0).abs() < 0.02 && (b - 10.0).abs() < 0.02,
            "{l} × {b}"
        );
    }
    check_passes(&out_dir().join("bending.gcode"), None);
}

#[test]
fn specimens_that_do_not_fit_are_refused_with_what_to_change() {
    // a 170 mm dumbbell overhangs the default 100 mm table
    let (o, out) = run(
        &["--kind", "tensile", "--axial-layers", "0"],
        None,
        "refused.gcode",
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(
        e.starts_with("error: ") && e.contains("table.diameter of at least 172"),
        "{e}"
    );
    assert!(!out.exists());
    let (o, _) = run(
        &["--kind", "bending", "--axial-layers", "0,25"],
        None,
        "refused.gcode",
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("give 0 to 20"), "{e}");
    let (o, _) = run(
        &[
            "--kind",
            "bending",
            "--axial-layers",
            "0,5,10,15,20",
            "--count",
            "5",
        ],
        None,
        "refused.gcode",
    );
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("at most 4"), "{e}");
    let (o, _) = run(
        &["--kind", "plate", "--axial-layers", "0"],
        None,
        "refused.gcode",
    );
    assert_eq!(o.status.code(), Some(2), "usage");
}

#[test]
fn the_same_job_gives_the_same_bytes() {
    let p = table_profile();
    let a = job(
        &["--kind", "tensile", "--axial-layers", "5"],
        Some(&p),
        "det_a.gcode",
    );
    let b = job(
        &["--kind", "tensile", "--axial-layers", "5"],
        Some(&p),
        "det_b.gcode",
    );
    assert_eq!(a.text, b.text);
}
