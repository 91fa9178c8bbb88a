//! Issue 11, "a user's first hour": what a slice says, errors first, fan and homing, the
//! profile recorded in the header and checked, `check --model` with the wrong model, preview.

mod common;

use common::{fixture_path, run, tmpdir, write_stl};
use pipeslice::profile::{Profile, DEFAULT_PROFILE_TOML};
use std::path::{Path, PathBuf};

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap()
}

/// Slices `straight` (the quickest fixture) into `dir/<name>.gcode` with extra arguments.
fn slice_straight(dir: &Path, name: &str, extra: &[&str]) -> (i32, PathBuf, String) {
    let out = dir.join(format!("{name}.gcode"));
    let model = fixture_path("straight");
    let mut args = vec![model.to_str().unwrap(), "-o", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (code, _, err) = run(&args);
    (code, out, err)
}

/// A profile file: the embedded default with `(from, to)` replacements.
fn profile_file(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = DEFAULT_PROFILE_TOML.to_string();
    for (a, b) in edits {
        assert!(text.contains(a), "{a}");
        text = text.replace(a, b);
    }
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The value after `key` on the first header line starting with it.
fn header_value<'a>(g: &'a str, key: &str) -> &'a str {
    g.lines()
        .take(100)
        .find_map(|l| l.strip_prefix(key))
        .unwrap_or_else(|| panic!("no {key} in the header"))
        .trim()
}

// ---------------------------------------------------------------------------------------------
// 4. A successful slice prints a summary; the header has the estimate in host software's tags

#[test]
fn a_successful_slice_prints_a_summary_and_q_silences_it() {
    let dir = tmpdir("fh-summary");
    let (code, out, err) = slice_straight(&dir, "s", &[]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    let lines = err.lines().collect::<Vec<_>>();
    assert_eq!(
        lines[0],
        format!("wrote {}: {} lines", out.display(), g.lines().count()),
        "{err}"
    );
    assert!(
        err.contains("layers     450 support, 5 axial (597 paths)"),
        "{err}"
    );
    let time = header_value(&g, "; estimated printing time (normal mode) = ");
    assert!(
        err.contains(&format!("time       {time} (estimated)")),
        "{err}"
    );
    let mm: f64 = header_value(&g, "; filament used [mm] = ").parse().unwrap();
    let grams: f64 = header_value(&g, "; filament used [g] = ").parse().unwrap();
    assert!(
        err.contains(&format!("filament   {:.2} m, {:.2} g", mm / 1000.0, grams)),
        "{err}"
    );
    assert!(err.contains("warnings   none"), "{err}");
    let (code, _, err) = slice_straight(&dir, "q", &["-q"]);
    assert_eq!(code, 0);
    assert_eq!(err, "", "-q prints nothing");
}

#[test]
fn the_header_carries_time_and_filament_as_check_computes_them() {
    let dir = tmpdir("fh-header");
    let (code, out, err) = slice_straight(&dir, "h", &["-q"]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    let (code, json, err) = run(&["check", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
    let st = &v["stats"];
    let time_s = st["time_s"].as_f64().unwrap();
    let fil_mm = st["filament_mm"].as_f64().unwrap();
    let fil_g = st["filament_g"].as_f64().unwrap();
    // Cura's tags, written without a space after the ';'
    let secs: u64 = header_value(&g, ";TIME:").parse().unwrap();
    assert_eq!(secs, time_s.round() as u64);
    assert!(time_s > 600.0, "{time_s}");
    assert_eq!(
        header_value(&g, ";Filament used: "),
        format!("{:.5}m", fil_mm / 1000.0)
    );
    // PrusaSlicer's
    assert_eq!(
        header_value(&g, "; estimated printing time (normal mode) = "),
        pipeslice::pipeline::dhms(time_s.round() as u64)
    );
    assert_eq!(
        header_value(&g, "; filament used [mm] = "),
        format!("{fil_mm:.1}")
    );
    assert_eq!(
        header_value(&g, "; filament used [g] = "),
        format!("{fil_g:.2}")
    );
    // the slicer's own figure means the same: filament of the extruding moves, the last
    // retraction not subtracted
    let own = header_value(&g, "; filament: ");
    assert!(
        own.starts_with(&format!("{fil_mm:.1} mm, {fil_g:.2} g")),
        "{own} vs check {fil_mm:.1} mm {fil_g:.2} g"
    );
    // and it ends retracted: net E is a retraction less than the filament used
    let net: f64 = common::replay(&g).iter().map(|m| m.e).sum();
    assert!((fil_mm - net - 1.0).abs() < 1e-3, "{fil_mm} {net}");
    assert!(g
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("; pre-flight check: clean"));
}

// ---------------------------------------------------------------------------------------------
// 5. Errors first

#[test]
fn on_failure_the_error_comes_first_and_the_warnings_follow() {
    let dir = tmpdir("fh-errors-first");
    // a model with a repair warning: one triangle twice
    let data =
        pipeslice::stl::read_stl(std::fs::File::open(fixture_path("straight")).unwrap()).unwrap();
    let mut soup: Vec<_> = data.triangles.iter().map(|t| t.vertices).collect();
    soup.push(soup[0]);
    let model = write_stl(&dir, "dup", &soup);
    let good = dir.join("dup.gcode");
    let (code, _, err) = run(&[model.to_str().unwrap(), "-o", good.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.starts_with("warning: removed 1 duplicate face(s)\nwrote "),
        "{err}"
    );
    assert!(err.contains("warnings   1 (above)"), "{err}");
    // the same model into a directory that does not exist: fails after slicing
    let bad = dir.join("no-such-dir").join("x.gcode");
    let (code, _, err) = run(&[model.to_str().unwrap(), "-o", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    let lines: Vec<&str> = err.lines().collect();
    assert!(lines[0].starts_with("error: the output directory"), "{err}");
    assert!(
        lines
            .last()
            .unwrap()
            .starts_with("warning: removed 1 duplicate face(s)"),
        "{err}"
    );
    assert!(!err.contains("wrote "), "{err}");
}

// ---------------------------------------------------------------------------------------------
// 6. Cooling and homing

#[test]
fn the_fan_goes_on_after_the_first_layers_and_homing_is_the_profiles() {
    let dir = tmpdir("fh-fan");
    let (code, out, err) = slice_straight(&dir, "default", &["-q"]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    let lines: Vec<&str> = g.lines().collect();
    let at = |pat: &str| lines.iter().position(|l| l.starts_with(pat));
    let home = at("G28").unwrap();
    assert_eq!(lines[home], "G28");
    assert_eq!(lines[home + 1], "M107 ; fan off for the first layers");
    let on = at("M106").unwrap();
    assert_eq!(lines[on], "M106 S255 ; fan on");
    assert!(
        lines[on - 1].starts_with(";LAYER:support 1 "),
        "{}",
        lines[on - 1]
    );
    assert_eq!(g.matches("\nM106").count(), 1);
    let off = lines.iter().rposition(|l| l.starts_with("M107")).unwrap();
    assert!(
        off > on && lines[off + 1] == "M104 S0",
        "{}",
        lines[off + 1]
    );

    let p = profile_file(
        &dir,
        "nohome",
        &[
            ("off_layers = 1 ", "off_layers = 3 "),
            ("speed = 100 ", "speed = 80 "),
            ("home = \"G28\"", "home = \"G28 X Y Z\\nG92 A0 C0\""),
        ],
    );
    let (code, out, err) =
        slice_straight(&dir, "custom", &["-q", "--profile", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    assert!(
        g.contains("\nM83 ; relative E\nG28 X Y Z\nG92 A0 C0\nM107 "),
        "homing as the profile says"
    );
    assert!(!g.lines().any(|l| l.trim() == "G28"), "no bare G28");
    assert!(
        g.contains(";LAYER:support 3 z=-29.200\nM106 S204 ; fan on\n"),
        "fan after 3 layers"
    );

    let p = profile_file(&dir, "nofan", &[("speed = 100 ", "speed = 0 ")]);
    let (code, out, err) = slice_straight(&dir, "nofan", &["-q", "--profile", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    assert!(!g.contains("M106") && !g.contains("M107"));

    let p = profile_file(&dir, "badfan", &[("speed = 100 ", "speed = 101 ")]);
    let (code, _, err) = slice_straight(&dir, "badfan", &["--profile", p.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.starts_with("error: profile "), "{err}");
    let line = DEFAULT_PROFILE_TOML
        .lines()
        .position(|l| l.starts_with("speed = 100 "))
        .unwrap()
        + 1;
    assert!(
        err.contains("`fan.speed`") && err.contains(&format!("line {line}")),
        "{err}"
    );
}

// ---------------------------------------------------------------------------------------------
// 12. The header records the profile; check with another one says so

#[test]
fn check_with_another_profile_says_so_first_and_exits_1() {
    let dir = tmpdir("fh-profile");
    let p = profile_file(&dir, "other", &[("clearance = 5.0 ", "clearance = 6.0 ")]);
    let (code, out, err) = slice_straight(&dir, "other", &["-q", "--profile", p.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let g = read(&out);
    let loaded = Profile::from_toml_str(&read(&p), "p").unwrap();
    assert_eq!(header_value(&g, "; profile_hash = "), loaded.hash_hex());
    assert_ne!(loaded.hash(), Profile::embedded_default().hash());

    // without the profile: refused, and the report is not printed
    let (code, stdout, err) = run(&["check", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{err}");
    assert!(stdout.is_empty(), "{}", String::from_utf8_lossy(&stdout));
    let first = err.lines().next().unwrap();
    assert!(
        first.starts_with("error: the G-code was sliced with the profile \"Zhang et al."),
        "{err}"
    );
    assert!(first.contains(&loaded.hash_hex()), "{first}");
    assert!(first.contains("--ignore-profile-mismatch"), "{first}");
    // told to go on: says so first, then checks
    let (_, stdout, err) = run(&["check", out.to_str().unwrap(), "--ignore-profile-mismatch"]);
    assert!(
        err.starts_with("warning: the G-code was sliced with the profile"),
        "{err}"
    );
    assert!(String::from_utf8_lossy(&stdout).starts_with("pipeslice check: "));
    // with its own profile: no word about it
    let (code, stdout, err) = run(&[
        "check",
        out.to_str().unwrap(),
        "--profile",
        p.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(err, "");
    assert!(String::from_utf8_lossy(&stdout).contains("no findings: CLEAN"));
    // preview draws it, without marks, and says why
    let svg = dir.join("other.svg");
    let (code, _, err) = run(&[
        "preview",
        out.to_str().unwrap(),
        "-o",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.starts_with("warning: the G-code was sliced with the profile")
            && err.contains("collisions are not marked"),
        "{err}"
    );
    // the same values under another name and layout are the same profile
    let renamed = profile_file(
        &dir,
        "renamed",
        &[
            ("clearance = 5.0 ", "clearance = 6.00 "),
            ("name = \"Zhang", "name = \"my copy of Zhang"),
        ],
    );
    let (code, _, err) = run(&[
        "check",
        out.to_str().unwrap(),
        "--profile",
        renamed.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}

// ---------------------------------------------------------------------------------------------
// 13. check --model with the wrong model

#[test]
fn check_with_the_wrong_model_finds_the_tips_off_its_surface() {
    let dir = tmpdir("fh-wrong-model");
    let (code, out, err) = slice_straight(&dir, "w", &["-q"]);
    assert_eq!(code, 0, "{err}");
    // its own model: clean
    let (code, stdout, err) = run(&[
        "check",
        out.to_str().unwrap(),
        "--model",
        fixture_path("straight").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}{}", String::from_utf8_lossy(&stdout));
    // another pipe with its base at the same place: refused by the tips' distances
    let (code, stdout, err) = run(&[
        "check",
        out.to_str().unwrap(),
        "--model",
        fixture_path("arc_circle").to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&stdout);
    assert_eq!(code, 1, "{table}{err}");
    assert!(table.contains("NOT CLEAN"), "{table}");
    let row = table
        .lines()
        .find(|l| l.starts_with("deviation "))
        .unwrap_or_else(|| panic!("{table}"));
    let n: usize = row.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(n > 1000, "{row}");
    assert!(
        table.contains("outside the model's surface (tolerance 0.300 mm"),
        "{table}"
    );
    assert!(
        err.starts_with(&format!("error: {}: {n} violations", out.display())),
        "{err}"
    );
}

// ---------------------------------------------------------------------------------------------
// 14. preview

#[test]
fn preview_refuses_unknown_extensions_and_stdout_twice() {
    let dir = tmpdir("fh-preview-ext");
    let g = pipeslice_testkit::SyntheticPipe::default().program(&Profile::embedded_default());
    let gcode = dir.join("s.gcode");
    std::fs::write(&gcode, g).unwrap();
    let jpg = dir.join("x.jpg");
    let (code, _, err) = run(&[
        "preview",
        gcode.to_str().unwrap(),
        "-o",
        jpg.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.starts_with("error: cannot write the preview"), "{err}");
    assert!(err.contains(".png or .svg"), "{err}");
    assert!(!jpg.exists());
    let png = dir.join("x.PNG");
    let (code, _, err) = run(&[
        "preview",
        gcode.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    // the slicer refuses before slicing
    let model = fixture_path("straight");
    let out = dir.join("p.gcode");
    let (code, _, err) = run(&[
        model.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--preview",
        jpg.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(!out.exists() && !jpg.exists());
    let (code, stdout, err) = run(&[model.to_str().unwrap(), "-o", "-", "--preview", "-"]);
    assert_eq!(code, 2, "{err}");
    assert!(stdout.is_empty());
    assert!(
        err.starts_with("error: -o - and --preview - would both write to stdout"),
        "{err}"
    );
}

/// Number of SVG polylines of `color` in the left and right halves of a 1600-px picture.
fn polylines(svg: &str, color: &str) -> [usize; 2] {
    let mut halves = [0usize; 2];
    for l in svg
        .lines()
        .filter(|l| l.starts_with(&format!("<polyline stroke=\"{color}\"")))
    {
        let pts = l.split("points=\"").nth(1).unwrap();
        let x: f32 = pts.split(',').next().unwrap().parse().unwrap();
        halves[(x >= 800.0) as usize] += 1;
    }
    halves
}

fn hex(c: pipeslice::preview::Rgb) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

#[test]
fn forced_collisions_are_red_and_the_machine_panel_has_table_and_head() {
    use pipeslice::preview::{HEAD, MARK, TABLE};
    let dir = tmpdir("fh-preview-force");
    // a heater block wider than the standoff: it runs into the tilted table
    let p = profile_file(
        &dir,
        "block",
        &[(
            "heater_block = [20.0, 16.0, 12.0]",
            "heater_block = [80.0, 80.0, 12.0]",
        )],
    );
    let svg = dir.join("f.svg");
    let (code, out, err) = slice_straight(
        &dir,
        "f",
        &[
            "--profile",
            p.to_str().unwrap(),
            "--force",
            "--preview",
            svg.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        err.starts_with("warning: --force: writing G-code that fails the pre-flight check"),
        "{err}"
    );
    let g = read(&out);
    assert!(
        g.lines()
            .nth(1)
            .unwrap()
            .starts_with("; WARNING: written with --force"),
        "{g:.300}"
    );
    let s = read(&svg);
    let red = polylines(&s, &hex(MARK));
    assert!(
        red[0] > 10 && red[1] > 10,
        "collisions marked in both panels: {red:?}"
    );
    assert!(s.contains("<title>VIOLATIONS "), "legend");
    assert!(polylines(&s, &hex(TABLE))[1] > 0, "table drawn");
    assert!(polylines(&s, &hex(HEAD))[1] > 0, "head drawn");
    assert_eq!(polylines(&s, &hex(TABLE))[0], 0, "not in the part panel");
    // `preview` of the file marks them too (it runs the check)
    let svg2 = dir.join("f2.svg");
    let (code, _, err) = run(&[
        "preview",
        out.to_str().unwrap(),
        "--profile",
        p.to_str().unwrap(),
        "-o",
        svg2.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(polylines(&read(&svg2), &hex(MARK)), red);
    // a clean slice has no red
    let svg3 = dir.join("clean.svg");
    let (code, _, err) =
        slice_straight(&dir, "clean", &["-q", "--preview", svg3.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let s = read(&svg3);
    assert_eq!(polylines(&s, &hex(MARK)), [0, 0]);
    assert!(polylines(&s, &hex(TABLE))[1] > 0 && polylines(&s, &hex(HEAD))[1] > 0);
}
