//! `pipeslice`: the command line. Parses arguments, loads the profile, calls the library, writes
//! output files atomically, maps errors to exit codes (0 success, 1 the model, profile or output
//! cannot be used, 2 usage).

use anyhow::{anyhow, Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use pipeslice::mesh::BaseEnd;
use pipeslice::profile::{Profile, DEFAULT_PROFILE_TOML};
use pipeslice::{SliceOptions, SliceResult};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "pipeslice",
    version,
    about = "Axial 5-axis slicer for pipes: STL in, Marlin G-code with A and C words out",
    long_about = "Axial 5-axis slicer for pipes (Zhang et al., Applied Sciences 2020, 10(13):4680).\n\n\
        pipeslice MODEL.stl -o part.gcode prints a support tube (planar layers, tilted beyond process.support_overhang), tilts the table \
        (A) so the pipe lies horizontal, and lays every path along the pipe from end face to end \
        face, turning C so each path's surface normal points up the nozzle.\n\n\
        Exit codes: 0 success; 1 the model, profile or output cannot be used (one line saying \
        what and how to fix it, then details); 2 usage errors; 130 interrupted (nothing written).",
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    slice: SliceArgs,
}

#[derive(Args, Debug)]
struct SliceArgs {
    /// The pipe model (binary or ASCII STL).
    #[arg(required = true)]
    model: Option<PathBuf>,
    /// Output G-code file; `-` writes to stdout.
    #[arg(short, long, required = true)]
    output: Option<PathBuf>,
    #[command(flatten)]
    common: ModelArgs,
    /// Also render a preview picture (PNG or SVG by extension) of the G-code.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Write the G-code even if the pre-flight check finds collisions or limit violations.
    #[arg(long)]
    force: bool,
}

#[derive(Args, Debug, Clone)]
struct ModelArgs {
    /// Printer profile (TOML); the embedded default describes the paper's machine.
    #[arg(long)]
    profile: Option<PathBuf>,
    /// Which planar end face becomes the base on the table.
    #[arg(long, value_enum, default_value_t = Base::Lowest)]
    base: Base,
    /// Scale the model's coordinates first (e.g. 25.4 for inches, 1000 for metres).
    #[arg(long)]
    scale: Option<f64>,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Base {
    /// The end face lowest in the file's Z.
    Lowest,
    /// The other end face.
    Other,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ViewArg {
    /// Three-quarter view.
    Iso,
    /// Along +Y.
    Front,
    /// From above.
    Top,
    /// Along −X.
    Side,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum PhaseArg {
    /// The support tube only.
    Support,
    /// The axial layers only.
    Axial,
    /// Everything.
    All,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum SpecimenArg {
    /// ISO 527-2 type 1A dumbbell (the tensile test).
    Tensile,
    /// ISO 178 bar 80 × 10 mm (the three-point bending test).
    Bending,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ColorArg {
    /// Axial layers shaded by layer.
    Layer,
    /// Axial moves by the nozzle's lean off the model's surface normal (needs --model).
    Lean,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Replay any G-code through the kinematics and Marlin's feed rule: limits, parse errors,
    /// extrusion while A/C turn, head collisions, time, filament; exit 1 on any violation.
    Check {
        /// The G-code file.
        gcode: PathBuf,
        /// Printer profile (TOML); default: the embedded one.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// The model: also report the distance of every extruding tip from its surface.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Which end face of the model was the base; default: as the G-code's header says.
        #[arg(long, value_enum)]
        base: Option<Base>,
        /// Scale of the model; default: as the G-code's header says.
        #[arg(long)]
        scale: Option<f64>,
        /// Machine-readable JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Check even though the G-code's header records another profile than the one given
        /// (its findings may be false).
        #[arg(long)]
        ignore_profile_mismatch: bool,
    },
    /// Render the toolpath of a G-code file in the part frame and the machine frame (PNG or SVG).
    Preview {
        /// The G-code file.
        gcode: PathBuf,
        /// Output picture, `.png` or `.svg`.
        #[arg(short, long)]
        output: PathBuf,
        /// Printer profile (TOML); default: the embedded one.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// Projection.
        #[arg(long, value_enum, default_value_t = ViewArg::Iso)]
        view: ViewArg,
        /// Which phases to draw.
        #[arg(long, value_enum, default_value_t = PhaseArg::All)]
        phase: PhaseArg,
        /// What the colours of the axial moves say.
        #[arg(long, value_enum, default_value_t = ColorArg::Layer)]
        color: ColorArg,
        /// The model, for `--color lean` (placed as for `check --model`).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Which end face of the model was the base; default: as the G-code's header says.
        #[arg(long, value_enum)]
        base: Option<Base>,
        /// Scale of the model; default: as the G-code's header says.
        #[arg(long)]
        scale: Option<f64>,
    },
    /// Print the embedded default profile as commented TOML, to start one's own.
    Profile,
    /// Write the program of the paper's flat test specimens (section 4.2.2): ISO 527-2 type 1A
    /// dumbbells or ISO 178 bars, 4 mm thick, printed table-flat, the lower layers with radial
    /// beads (across), the last N with axial beads (along the specimen).
    Specimen {
        /// Which specimen.
        #[arg(long, value_enum)]
        kind: SpecimenArg,
        /// Axial layers (the last ones) of each specimen: one number, or a series such as
        /// 0,5,10,15,20 (one specimen, or --count specimens, per number).
        #[arg(long, value_delimiter = ',', required = true, num_args = 1..)]
        axial_layers: Vec<usize>,
        /// Specimens of each --axial-layers number, side by side on the table.
        #[arg(long, default_value_t = 1)]
        count: usize,
        /// Output G-code file; `-` writes to stdout.
        #[arg(short, long)]
        output: PathBuf,
        /// Printer profile (TOML); default: the embedded one.
        #[arg(long)]
        profile: Option<PathBuf>,
        /// No summary on stderr.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Write the skeleton curve S(u) sampled at the slice points (part frame, `x y z` per line).
    Skeleton {
        /// The pipe model (STL).
        model: PathBuf,
        /// Output text file; `-` writes to stdout.
        #[arg(short, long)]
        output: PathBuf,
        /// Write the raw MCF skeleton's main path instead of the fitted curve.
        #[arg(long)]
        raw: bool,
        #[command(flatten)]
        common: ModelArgs,
    },
}

/// The temporary output file being written, removed by the Ctrl-C handler.
static PENDING: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);

fn main() -> ExitCode {
    let cli = Cli::parse();
    // An interrupt never leaves a partial output (the rename is atomic), and this removes the
    // temporary file too. Failing to install the handler only loses that clean-up.
    let _ = ctrlc::set_handler(|| {
        if let Ok(mut p) = PENDING.lock() {
            if let Some(path) = p.take() {
                let _ = std::fs::remove_file(path);
            }
        }
        eprintln!("interrupted: nothing was written");
        std::process::exit(130);
    });
    // warnings of a job that then fails are printed after its error, so the first line of
    // stderr is always the `error:` line
    let mut warnings: Vec<String> = Vec::new();
    match run(cli, &mut warnings) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut err = std::io::stderr().lock();
            // The innermost cause says what is wrong and how to fix it: it goes first, on one
            // line; the contexts (which file, which step) follow as details.
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            let _ = writeln!(
                err,
                "error: {}",
                chain.last().map(String::as_str).unwrap_or("unknown error")
            );
            for context in chain.iter().rev().skip(1) {
                let _ = writeln!(err, "  while: {context}");
            }
            if let Some(d) = e.chain().find_map(|c| c.downcast_ref::<WithDetails>()) {
                let _ = write!(err, "{}", d.details);
            }
            for w in &warnings {
                let _ = writeln!(err, "warning: {w}");
            }
            if e.chain().any(|c| c.downcast_ref::<Usage>().is_some()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// A usage error found after parsing (conflicting outputs, an unknown picture format): exit 2,
/// like clap's own.
#[derive(Debug)]
struct Usage(String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

/// An error whose one-line reason goes first and whose long details (a check report) follow
/// the context lines.
#[derive(Debug)]
struct WithDetails {
    reason: String,
    details: String,
}

impl std::fmt::Display for WithDetails {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

impl std::error::Error for WithDetails {}

fn run(cli: Cli, warnings: &mut Vec<String>) -> Result<()> {
    match cli.command {
        Some(Command::Profile) => {
            let mut out = std::io::stdout().lock();
            out.write_all(DEFAULT_PROFILE_TOML.as_bytes())?;
            Ok(())
        }
        Some(Command::Specimen {
            kind,
            axial_layers,
            count,
            output,
            profile,
            quiet,
        }) => {
            let job = pipeslice::specimen::SpecimenJob {
                kind: match kind {
                    SpecimenArg::Tensile => pipeslice::specimen::SpecimenKind::Tensile,
                    SpecimenArg::Bending => pipeslice::specimen::SpecimenKind::Bending,
                },
                axial_layers,
                count,
            };
            run_specimen(&job, &output, profile.as_deref(), quiet)
        }
        Some(Command::Skeleton {
            model,
            output,
            raw,
            common,
        }) => run_skeleton(&model, &output, raw, &common),
        Some(Command::Check {
            gcode,
            profile,
            model,
            base,
            scale,
            json,
            ignore_profile_mismatch,
        }) => run_check(
            &gcode,
            profile.as_deref(),
            model.as_deref(),
            base,
            scale,
            json,
            ignore_profile_mismatch,
        ),
        Some(Command::Preview {
            gcode,
            output,
            profile,
            view,
            phase,
            color,
            model,
            base,
            scale,
        }) => {
            let format = picture_format(&output)?;
            if color == ColorArg::Lean && model.is_none() {
                return Err(Usage(
                    "--color lean needs the model (--model M.stl): the lean is measured off its \
                     surface normal"
                        .to_string(),
                )
                .into());
            }
            let profile = load_profile(profile.as_deref())?;
            let text = std::fs::read_to_string(&gcode)
                .map_err(|e| anyhow!("cannot read the G-code {}: {e}", gcode.display()))?;
            let lean = match (color, model) {
                (ColorArg::Lean, Some(m)) => {
                    let mesh = placed_model(&text, &gcode, &m, base, scale, &profile)?;
                    Some(pipeslice::preview::lean_per_move(&text, &profile, &mesh))
                }
                _ => None,
            };
            // mark what `check` finds, unless the G-code was sliced for another printer
            let marks = match pipeslice::pipeline::profile_mismatch(&text, &profile) {
                Some(m) => {
                    warnings.push(format!("{m}; collisions are not marked in the preview"));
                    Vec::new()
                }
                None => violation_lines(&pipeslice::check::check_with(
                    &text,
                    &profile,
                    None,
                    &marking_check(),
                )),
            };
            write_preview(&text, &profile, &output, format, view, phase, marks, lean)?;
            for w in warnings.drain(..) {
                eprintln!("warning: {w}");
            }
            Ok(())
        }
        None => {
            let a = cli.slice;
            let (Some(model), Some(output)) = (a.model, a.output) else {
                return Err(anyhow!("a model and -o OUTPUT are required (see --help)"));
            };
            run_slice(
                &model,
                &output,
                &a.common,
                a.preview.as_deref(),
                a.force,
                warnings,
            )
        }
    }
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

/// A progress reporter on stderr: an indicatif spinner when stderr is a terminal.
type Progress = Box<dyn FnMut(&str, f64)>;

fn progress_reporter(quiet: bool) -> Progress {
    if quiet || !std::io::stderr().is_terminal() {
        return Box::new(|_, _| {});
    }
    // hidden until the job has run for a second, so quick jobs print nothing
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(1000),
        indicatif::ProgressDrawTarget::hidden(),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} [{bar:30}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let start = std::time::Instant::now();
    let mut shown = false;
    Box::new(move |stage: &str, frac: f64| {
        if stage == "done" {
            bar.finish_and_clear();
            return;
        }
        if !shown && start.elapsed() > std::time::Duration::from_secs(1) {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            shown = true;
        }
        bar.set_message(stage.to_string());
        bar.set_position((frac.clamp(0.0, 1.0) * 1000.0) as u64);
    })
}

fn open_model(path: &Path) -> Result<std::io::BufReader<std::fs::File>> {
    let f = std::fs::File::open(path)
        .map_err(|e| anyhow!("cannot open the model {}: {e}", path.display()))?;
    Ok(std::io::BufReader::new(f))
}

fn compute(model: &Path, common: &ModelArgs, force: bool) -> Result<(Profile, SliceResult)> {
    let profile = load_profile(common.profile.as_deref())?;
    let opts = SliceOptions {
        keep_collisions: force,
        ..options(model, common)?
    };
    let reader = open_model(model)?;
    let mut progress = progress_reporter(common.quiet);
    let result = pipeslice::slice(reader, &profile, &opts, &mut *progress)
        .with_context(|| format!("cannot slice {}", model.display()))?;
    progress("done", 1.0);
    Ok((profile, result))
}

fn run_slice(
    model: &Path,
    output: &Path,
    common: &ModelArgs,
    preview: Option<&Path>,
    force: bool,
    warnings: &mut Vec<String>,
) -> Result<()> {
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
    let (profile, result) = compute(model, common, force)?;
    warnings.extend(result.warnings.iter().cloned());
    // Pre-flight: the same check as `pipeslice check`, on the very text to be written; the
    // final text carries its verdict and estimates in the header.
    let table_mesh =
        pipeslice::pipeline::table_frame_mesh(&result.part.mesh, profile.process.standoff);
    let (text, report) =
        pipeslice::pipeline::write_checked(&result, &profile, Some(&table_mesh), &marking_check())?;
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
    write_atomically(output, &text)?;
    if let (Some(p), Some(format)) = (preview, preview_format) {
        write_preview(
            &String::from_utf8_lossy(&text),
            &profile,
            p,
            format,
            ViewArg::Iso,
            PhaseArg::All,
            violation_lines(&report),
            None,
        )?;
    }
    if !common.quiet {
        let mut err = std::io::stderr().lock();
        for w in warnings.drain(..) {
            let _ = writeln!(err, "warning: {w}");
        }
        let _ = write!(err, "{}", summary(output, &result, &report, &text));
    }
    warnings.clear();
    Ok(())
}

/// `pipeslice specimen`: plan, check (without a model), write, summarise.
fn run_specimen(
    job: &pipeslice::specimen::SpecimenJob,
    output: &Path,
    profile: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let profile = load_profile(profile)?;
    let plan =
        pipeslice::specimen::plan_specimens(job, &profile).context("cannot plan the specimens")?;
    let (text, report) = pipeslice::pipeline::write_checked_program(
        &plan.program,
        &plan.header,
        &profile,
        None,
        &marking_check(),
    )?;
    if let Some(first) = report.violations.first() {
        return Err(WithDetails {
            reason: format!(
                "the specimen program would collide or leave the machine's limits ({} findings,                  the first at line {}: {}); nothing was written. Change the profile (pivot,                  clearance, head) or print fewer specimens",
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
        let lines = text.iter().filter(|b| **b == b'\n').count();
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

/// The lines stderr shows after a successful slice.
fn summary(
    output: &Path,
    result: &SliceResult,
    report: &pipeslice::check::CheckReport,
    text: &[u8],
) -> String {
    let st = &report.stats;
    let name = if output == Path::new("-") {
        "stdout".to_string()
    } else {
        output.display().to_string()
    };
    let lines = text.iter().filter(|b| **b == b'\n').count();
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

/// The check whose findings the preview marks: the default one keeping up to 100 000
/// findings of each kind (the table lists the first few of each either way).
fn marking_check() -> pipeslice::check::CheckOptions {
    pipeslice::check::CheckOptions {
        max_findings_per_kind: 100_000,
        ..pipeslice::check::CheckOptions::default()
    }
}

/// Lines of the report's violations, for the preview's red marks.
fn violation_lines(report: &pipeslice::check::CheckReport) -> Vec<usize> {
    let mut v: Vec<usize> = report.violations.iter().map(|f| f.line).collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// The model placed in the table frame as the G-code's header says it was placed for slicing
/// (`--base`/`--scale` unless given), refused when its base centre is not where the header says.
fn placed_model(
    text: &str,
    gcode: &Path,
    m: &Path,
    base: Option<Base>,
    scale: Option<f64>,
    profile: &Profile,
) -> Result<pipeslice::mesh::Mesh> {
    // place the model as it was placed for slicing: the header says how, and where
    // its base centre was, which tells a wrong model or a wrong --base / --scale
    let placed = pipeslice::pipeline::header_placement(text);
    let common = ModelArgs {
        profile: None,
        base: base.unwrap_or(match placed.as_ref().map(|p| p.base) {
            Some(BaseEnd::Other) => Base::Other,
            _ => Base::Lowest,
        }),
        scale: scale.or(placed.as_ref().and_then(|p| p.scale)),
        quiet: true,
    };
    let opts = options(m, &common)?;
    let (_, part) = pipeslice::pipeline::read_part(open_model(m)?, &opts, profile)
        .with_context(|| format!("cannot use the model {}", m.display()))?;
    if let Some(p) = &placed {
        let here = part.to_part.inverse() * nalgebra::Point3::origin();
        // the header prints 3 decimals
        if (here - p.base_centre).norm() > 2e-3 + 1e-6 * here.coords.norm() {
            let f = |q: &nalgebra::Point3<f64>| {
                let c = |v: f64| pipeslice::gcode::fmt_num(v, 3).unwrap_or_default();
                format!("({}, {}, {})", c(q.x), c(q.y), c(q.z))
            };
            return Err(anyhow!(
                "the model {} does not match {}: the G-code was sliced with the base end \
                 face centred at {} in the model's file, this model's base is centred at \
                 {}; give the model that was sliced, with the same --base and --scale",
                m.display(),
                gcode.display(),
                f(&p.base_centre),
                f(&here)
            ));
        }
    }
    Ok(pipeslice::pipeline::table_frame_mesh(
        &part.mesh,
        profile.process.standoff,
    ))
}

fn run_check(
    gcode: &Path,
    profile: Option<&Path>,
    model: Option<&Path>,
    base: Option<Base>,
    scale: Option<f64>,
    json: bool,
    ignore_profile_mismatch: bool,
) -> Result<()> {
    let profile = load_profile(profile)?;
    let text = std::fs::read_to_string(gcode)
        .with_context(|| format!("cannot read the G-code {}", gcode.display()))?;
    if let Some(m) = pipeslice::pipeline::profile_mismatch(&text, &profile) {
        if !ignore_profile_mismatch {
            return Err(anyhow::Error::new(m).context(format!(
                "cannot check {} with this profile",
                gcode.display()
            )));
        }
        eprintln!("warning: {m} (checking anyway: --ignore-profile-mismatch)");
    }
    let mesh = match model {
        None => None,
        Some(m) => Some(placed_model(&text, gcode, m, base, scale, &profile)?),
    };
    let report = pipeslice::check::check(&text, &profile, mesh.as_ref());
    let mut out = std::io::stdout().lock();
    if json {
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

/// A picture format, chosen by the output's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PictureFormat {
    Png,
    Svg,
}

/// `.png` or `.svg` (any case); `-` (stdout) is PNG; anything else is a usage error rather
/// than a PNG under another name.
fn picture_format(path: &Path) -> Result<PictureFormat> {
    if path == Path::new("-") {
        return Ok(PictureFormat::Png);
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("png") => Ok(PictureFormat::Png),
        Some(e) if e.eq_ignore_ascii_case("svg") => Ok(PictureFormat::Svg),
        other => Err(Usage(format!(
            "cannot write the preview {}: {} is not a picture format pipeslice writes; name \
             the file .png or .svg",
            path.display(),
            match other {
                Some(e) => format!(".{e}"),
                None => "a name without an extension".to_string(),
            }
        ))
        .into()),
    }
}

#[allow(clippy::too_many_arguments)] // the preview command's options, passed through
fn write_preview(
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

fn run_skeleton(model: &Path, output: &Path, raw: bool, common: &ModelArgs) -> Result<()> {
    refuse_overwriting_input(model, output)?;
    let (_profile, result) = compute(model, common, false)?;
    let mut text = String::new();
    if raw {
        for p in &result.skeleton.raw.points {
            text.push_str(&xyz_line(p));
        }
    } else {
        for st in &result.toolpath.stations {
            text.push_str(&xyz_line(&st.point));
        }
    }
    write_atomically(output, text.as_bytes())
}

fn xyz_line(p: &nalgebra::Point3<f64>) -> String {
    let f = |v: f64| pipeslice::gcode::fmt_num(v, 6).unwrap_or_else(|| "nan".into());
    format!("{} {} {}\n", f(p.x), f(p.y), f(p.z))
}

fn refuse_overwriting_input(model: &Path, output: &Path) -> Result<()> {
    if output == Path::new("-") {
        return Ok(());
    }
    if let (Ok(a), Ok(b)) = (model.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(anyhow!(
                "the output {} is the input model: choose another -o file",
                output.display()
            ));
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// failure never leaves a half-written file; `-` is stdout.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    if path == Path::new("-") {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes)?;
        out.flush()?;
        return Ok(());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(anyhow!(
            "the output directory {} does not exist: create it or choose another -o",
            dir.display()
        ));
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(".pipeslice-")
        .suffix(".tmp")
        .tempfile_in(&dir)
        .map_err(|e| {
            anyhow!(
                "cannot create a temporary file in {}: {}{}",
                dir.display(),
                e,
                io_hint(&e)
            )
        })?;
    if let Ok(mut p) = PENDING.lock() {
        *p = Some(tmp.path().to_path_buf());
    }
    tmp.write_all(bytes)
        .and_then(|_| tmp.as_file().sync_all())
        .map_err(|e| anyhow!("cannot write {}: {}{}", path.display(), e, io_hint(&e)))?;
    // tempfile creates 0600; give the result the permissions of the file it replaces, or the
    // usual 0644 (less the umask's effect, which we cannot read portably) for a new file
    let perms = match std::fs::metadata(path) {
        Ok(m) => m.permissions(),
        Err(_) => default_permissions(tmp.as_file())?,
    };
    tmp.as_file()
        .set_permissions(perms)
        .with_context(|| format!("cannot set the permissions of {}", path.display()))?;
    let persisted = tmp.persist(path);
    if let Ok(mut p) = PENDING.lock() {
        *p = None;
    }
    persisted.map_err(|e| {
        anyhow!(
            "cannot write {}: {}{}",
            path.display(),
            e.error,
            io_hint(&e.error)
        )
    })?;
    Ok(())
}

/// What to do about a failed write, by its kind.
fn io_hint(e: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::StorageFull => "; the disk is full: free some space or write elsewhere with -o",
        K::FileTooLarge => "; the file is larger than this system allows (ulimit -f?)",
        K::PermissionDenied | K::ReadOnlyFilesystem => {
            "; you may not write there: choose another -o"
        }
        K::NotFound => "; the directory does not accept new files: choose another -o",
        _ => "",
    }
}

#[cfg(unix)]
fn default_permissions(f: &std::fs::File) -> Result<std::fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    let mut p = f.metadata()?.permissions();
    p.set_mode(0o644);
    Ok(p)
}

#[cfg(not(unix))]
fn default_permissions(f: &std::fs::File) -> Result<std::fs::Permissions> {
    Ok(f.metadata()?.permissions())
}
