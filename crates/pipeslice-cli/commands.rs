//! The subcommands: each reads its inputs, calls the library once, and decides what to write
//! and what to say. Policy only; the work is the library's.

use crate::args::{
    Base, CheckArgs, ColorArg, ModelArgs, PhaseArg, PreviewArgs, SkeletonArgs, SliceArgs,
    SlicedModelArgs, SpecimenArg, SpecimenArgs, ViewArg,
};
use crate::output::{picture_format, refuse_overwriting_input, write_atomically, PictureFormat};
use crate::progress::progress_reporter;
use crate::{Usage, WithDetails};
use anyhow::{anyhow, Context, Result};
use pipeslice::check::CheckOptions;
use pipeslice::mesh::BaseEnd;
use pipeslice::profile::{Profile, DEFAULT_PROFILE_TOML};
use pipeslice::SliceOptions;
use std::io::Write;
use std::path::Path;

/// `pipeslice profile`: the embedded default profile on stdout.
pub fn run_profile() -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(DEFAULT_PROFILE_TOML.as_bytes())?;
    Ok(())
}

/// `pipeslice MODEL -o OUT`: slice, refuse a G-code that fails the pre-flight check unless
/// `--force`, write it atomically, optionally a preview, and summarise on stderr.
pub fn run_slice(a: &SliceArgs, warnings: &mut Vec<String>) -> Result<()> {
    let (Some(model), Some(output)) = (a.model.as_deref(), a.output.as_deref()) else {
        return Err(anyhow!("a model and -o OUTPUT are required (see --help)"));
    };
    let (common, force) = (&a.common, a.force);
    let preview = a.preview.as_deref();
    refuse_overwriting_input(model, output)?;
    let preview_format = match preview {
        Some(p) => {
            if p == Path::new("-") && output == Path::new("-") {
                return Err(Usage(
                    "-o - and --preview - would both write to stdout, mixing the picture into \
                     the G-code: write one of them to a file"
                        .into(),
                )
                .into());
            }
            refuse_overwriting_input(model, p)?;
            Some(picture_format(p)?)
        }
        None => None,
    };
    let profile = load_profile(common.profile.as_deref())?;
    let opts = SliceOptions {
        keep_collisions: force,
        ..options(model, common)?
    };
    let mut progress = progress_reporter(common.quiet);
    let sliced = pipeslice::slice(open_model(model)?, &profile, &opts, &mut *progress)
        .with_context(|| format!("cannot slice {}", model.display()))?;
    progress("done", 1.0);
    warnings.extend(sliced.result.warnings.iter().cloned());
    let report = &sliced.report;
    if !report.is_clean() {
        if !force {
            let first = &report.violations[0];
            return Err(WithDetails {
                reason: format!(
                    "the G-code would collide or leave the machine's limits ({} findings, the \
                     first at line {}: {}); nothing was written. Change the profile (pivot, \
                     standoff, clearance, head) or pass --force to write it anyway",
                    report.violation_count(),
                    first.line,
                    first.message
                ),
                details: report.to_table(),
            }
            .into());
        }
        warnings.push(format!(
            "--force: writing G-code that fails the pre-flight check ({} violations, the first at \
             line {})",
            report.violation_count(),
            report.violations[0].line
        ));
    }
    write_atomically(output, &sliced.gcode)?;
    if let (Some(p), Some(format)) = (preview, preview_format) {
        write_preview(
            &String::from_utf8_lossy(&sliced.gcode),
            &profile,
            p,
            format,
            ViewArg::Iso,
            PhaseArg::All,
            report.violation_lines(),
            None,
        )?;
    }
    if !common.quiet {
        let mut err = std::io::stderr().lock();
        for w in warnings.drain(..) {
            let _ = writeln!(err, "warning: {w}");
        }
        let _ = write!(
            err,
            "{}",
            summary(output, &sliced.result, report, &sliced.gcode)
        );
    }
    warnings.clear();
    // The process exits after this command: freeing the job's thousands of blocks one by one
    // (1.5-2 ms on a 50k-triangle pipe) would only come before the kernel drops them all.
    std::mem::forget(sliced);
    Ok(())
}

/// `pipeslice preview`: render a G-code file, marking what `check` finds (unless it was
/// sliced for another printer), coloured by lean off the model when asked.
pub fn run_preview(a: &PreviewArgs, warnings: &mut Vec<String>) -> Result<()> {
    let format = picture_format(&a.output)?;
    if a.color == ColorArg::Lean && a.sliced_from.model.is_none() {
        return Err(Usage(
            "--color lean needs the model (--model M.stl): the lean is measured off its \
             surface normal"
                .to_string(),
        )
        .into());
    }
    let profile = load_profile(a.profile.as_deref())?;
    let text = std::fs::read_to_string(&a.gcode)
        .map_err(|e| anyhow!("cannot read the G-code {}: {e}", a.gcode.display()))?;
    let lean = match (a.color, &a.sliced_from.model) {
        (ColorArg::Lean, Some(m)) => {
            let model = placed_model(&text, &a.gcode, m, &a.sliced_from, &profile)?;
            Some(pipeslice::preview::lean_per_move(
                &text,
                &profile,
                model.as_ref(),
            ))
        }
        _ => None,
    };
    // mark what `check` finds, unless the G-code was sliced for another printer
    let marks = match pipeslice::pipeline::profile_mismatch(&text, &profile) {
        Some(m) => {
            warnings.push(format!("{m}; collisions are not marked in the preview"));
            Vec::new()
        }
        None => pipeslice::check::check_with(&text, &profile, None, &CheckOptions::preflight())
            .violation_lines(),
    };
    write_preview(
        &text, &profile, &a.output, format, a.view, a.phase, marks, lean,
    )?;
    for w in warnings.drain(..) {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// `pipeslice skeleton`: the skeleton curve (or the raw MCF path) as `x y z` lines.
pub fn run_skeleton(a: &SkeletonArgs) -> Result<()> {
    refuse_overwriting_input(&a.model, &a.output)?;
    let profile = load_profile(a.common.profile.as_deref())?;
    let opts = options(&a.model, &a.common)?;
    let mut progress = progress_reporter(a.common.quiet);
    // the stages up to the stations only: the skeleton of a pipe the machine cannot print is
    // still worth looking at
    let result = pipeslice::skeleton_stages(open_model(&a.model)?, &profile, &opts, &mut *progress)
        .with_context(|| format!("cannot find the skeleton of {}", a.model.display()))?;
    progress("done", 1.0);
    let mut text = String::new();
    if a.raw {
        for p in &result.skeleton.raw.points {
            text.push_str(&xyz_line(p));
        }
    } else {
        for st in &result.stations {
            text.push_str(&xyz_line(&st.point));
        }
    }
    write_atomically(&a.output, text.as_bytes())
}

/// `pipeslice specimen`: plan, check (without a model), write, summarise.
pub fn run_specimen(a: &SpecimenArgs) -> Result<()> {
    let job = pipeslice::specimen::SpecimenJob {
        kind: match a.kind {
            SpecimenArg::Tensile => pipeslice::specimen::SpecimenKind::Tensile,
            SpecimenArg::Bending => pipeslice::specimen::SpecimenKind::Bending,
        },
        axial_layers: a.axial_layers.clone(),
        count: a.count,
    };
    let (output, quiet) = (a.output.as_path(), a.quiet);
    let profile = load_profile(a.profile.as_deref())?;
    let plan =
        pipeslice::specimen::plan_specimens(&job, &profile).context("cannot plan the specimens")?;
    let (text, report) = pipeslice::pipeline::write_checked_program(
        &plan.program,
        &plan.header,
        &profile,
        None,
        &CheckOptions::preflight(),
    )?;
    if let Some(first) = report.violations.first() {
        return Err(WithDetails {
            reason: format!(
                "the specimen program would collide or leave the machine's limits ({} findings, \
                 the first at line {}: {}); nothing was written. Change the profile (pivot, \
                 clearance, head) or print fewer specimens",
                report.violation_count(),
                first.line,
                first.message
            ),
            details: report.to_table(),
        }
        .into());
    }
    write_atomically(output, &text)?;
    if !quiet {
        let st = &report.stats;
        let lines = pipeslice::text::count_newlines(&text);
        let t = st.time_s.max(0.0).round() as u64;
        eprint!(
            "wrote {}: {lines} lines\n  \
             specimens  {} ({})\n  \
             layers     {} of {:.3} mm\n  \
             time       {} (estimated)\n  \
             filament   {:.2} m, {:.2} g (expected mass {:.2} g)\n",
            if output == Path::new("-") {
                "stdout".to_string()
            } else {
                output.display().to_string()
            },
            plan.specimens.len(),
            plan.specimens
                .iter()
                .map(|s| format!("{} axial", s.axial_layers))
                .collect::<Vec<_>>()
                .join(", "),
            plan.layers,
            profile.process.layer_height,
            pipeslice::pipeline::dhms(t),
            st.filament_mm / 1000.0,
            st.filament_g,
            plan.expected_mass_g
        );
    }
    Ok(())
}

pub fn run_check(a: &CheckArgs) -> Result<()> {
    let gcode = a.gcode.as_path();
    let profile = load_profile(a.profile.as_deref())?;
    let text = std::fs::read_to_string(gcode)
        .with_context(|| format!("cannot read the G-code {}", gcode.display()))?;
    if let Some(m) = pipeslice::pipeline::profile_mismatch(&text, &profile) {
        if !a.ignore_profile_mismatch {
            return Err(anyhow::Error::new(m).context(format!(
                "cannot check {} with this profile",
                gcode.display()
            )));
        }
        eprintln!("warning: {m} (checking anyway: --ignore-profile-mismatch)");
    }
    let model = match &a.sliced_from.model {
        None => None,
        Some(m) => Some(placed_model(&text, gcode, m, &a.sliced_from, &profile)?),
    };
    let report = pipeslice::check::check_model(
        &text,
        &profile,
        model.as_ref().map(|m| m.as_ref()),
        &CheckOptions::default(),
    );
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", report.to_json())?;
    } else {
        write!(out, "{}", report.to_table())?;
    }
    out.flush()?;
    if report.is_clean() {
        Ok(())
    } else {
        Err(anyhow!(
            "{}: {} violations",
            gcode.display(),
            report.violation_count()
        ))
    }
}

/// The lines stderr shows after a successful slice.
fn summary(
    output: &Path,
    result: &pipeslice::SliceResult,
    report: &pipeslice::check::CheckReport,
    text: &[u8],
) -> String {
    let st = &report.stats;
    let name = if output == Path::new("-") {
        "stdout".to_string()
    } else {
        output.display().to_string()
    };
    let lines = pipeslice::text::count_newlines(text);
    let t = if st.time_s.is_finite() {
        st.time_s.max(0.0).round() as u64
    } else {
        0
    };
    let n_warn = result.warnings.len() + usize::from(!report.is_clean());
    format!(
        "wrote {name}: {lines} lines\n  \
         layers     {} support{}, {} axial ({} paths)\n  \
         time       {} (estimated)\n  \
         filament   {:.2} m, {:.2} g\n  \
         warnings   {}\n",
        result.stats.support_layers,
        match result.stats.support_tilted_layers {
            0 => String::new(),
            n => format!(" ({n} tilted)"),
        },
        result.stats.axial_layers,
        result.stats.axial_paths,
        pipeslice::pipeline::dhms(t),
        st.filament_mm / 1000.0,
        st.filament_g,
        if n_warn == 0 {
            "none".to_string()
        } else if report.is_clean() {
            format!("{n_warn} (above)")
        } else {
            format!(
                "{n_warn} (above; NOT CLEAN: {} pre-flight violations)",
                report.violation_count()
            )
        }
    )
}

/// The model placed in the table frame as the G-code's header says it was placed for slicing
/// (`--base`/`--scale` override it), refused when it is not the model that was sliced.
fn placed_model(
    text: &str,
    gcode: &Path,
    m: &Path,
    placing: &SlicedModelArgs,
    profile: &Profile,
) -> Result<pipeslice::pipeline::PlacedModel> {
    let (base, scale) = (placing.base, placing.scale);
    if let Some(s) = scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(anyhow!("--scale must be a positive number, not {s}"));
        }
    }
    let base = base.map(|b| match b {
        Base::Lowest => BaseEnd::Lowest,
        Base::Other => BaseEnd::Other,
    });
    pipeslice::pipeline::place_as_sliced(text, open_model(m)?, base, scale, profile).with_context(
        || {
            format!(
                "cannot use the model {} with {}",
                m.display(),
                gcode.display()
            )
        },
    )
}

#[allow(clippy::too_many_arguments)] // the preview command's options, passed through
pub fn write_preview(
    text: &str,
    profile: &Profile,
    output: &Path,
    format: PictureFormat,
    view: ViewArg,
    phase: PhaseArg,
    marks: Vec<usize>,
    lean_deg: Option<Vec<(usize, f64)>>,
) -> Result<()> {
    use pipeslice::preview::{render, PhaseFilter, PreviewOptions, View};
    let opts = PreviewOptions {
        view: match view {
            ViewArg::Iso => View::Iso,
            ViewArg::Front => View::Front,
            ViewArg::Top => View::Top,
            ViewArg::Side => View::Side,
        },
        phase: match phase {
            PhaseArg::Support => PhaseFilter::Support,
            PhaseArg::Axial => PhaseFilter::Axial,
            PhaseArg::All => PhaseFilter::All,
        },
        marks,
        lean_deg,
        ..PreviewOptions::default()
    };
    let pic = render(text, profile, &opts)?;
    let bytes = match format {
        PictureFormat::Svg => pic.svg_string().into_bytes(),
        PictureFormat::Png => pic.png_bytes()?,
    };
    write_atomically(output, &bytes)
}

fn load_profile(path: Option<&Path>) -> Result<Profile> {
    match path {
        None => Ok(Profile::embedded_default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| anyhow!("cannot read the profile {}: {e}", p.display()))?;
            Ok(Profile::from_toml_str(&text, &p.display().to_string())?)
        }
    }
}

fn options(model: &Path, common: &ModelArgs) -> Result<SliceOptions> {
    if let Some(s) = common.scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(anyhow!("--scale must be a positive number, not {s}"));
        }
    }
    Ok(SliceOptions {
        base: match common.base {
            Base::Lowest => BaseEnd::Lowest,
            Base::Other => BaseEnd::Other,
        },
        scale: common.scale,
        model_name: model
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "model".into()),
        ..SliceOptions::default()
    })
}

fn open_model(path: &Path) -> Result<std::io::BufReader<std::fs::File>> {
    let f = std::fs::File::open(path)
        .map_err(|e| anyhow!("cannot open the model {}: {e}", path.display()))?;
    Ok(std::io::BufReader::new(f))
}

fn xyz_line(p: &nalgebra::Point3<f64>) -> String {
    let f = |v: f64| pipeslice::gcode::fmt_num(v, 6).unwrap_or_else(|| "nan".into());
    format!("{} {} {}\n", f(p.x), f(p.y), f(p.z))
}
