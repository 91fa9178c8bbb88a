//! The command line's arguments (clap derive): what `pipeslice --help` shows.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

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
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub slice: SliceArgs,
}

#[derive(Args, Debug)]
pub struct SliceArgs {
    /// The pipe model (binary or ASCII STL).
    #[arg(required = true)]
    pub model: Option<PathBuf>,
    /// Output G-code file; `-` writes to stdout.
    #[arg(short, long, required = true)]
    pub output: Option<PathBuf>,
    #[command(flatten)]
    pub common: ModelArgs,
    /// Also render a preview picture (PNG or SVG by extension) of the G-code.
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// Write the G-code even if the pre-flight check finds collisions or limit violations.
    #[arg(long)]
    pub force: bool,
}

#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// Printer profile (TOML); the embedded default describes the paper's machine.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Which planar end face becomes the base on the table.
    #[arg(long, value_enum, default_value_t = Base::Lowest)]
    pub base: Base,
    /// Scale the model's coordinates first (e.g. 25.4 for inches, 1000 for metres).
    #[arg(long)]
    pub scale: Option<f64>,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Base {
    /// The end face lowest in the file's Z.
    Lowest,
    /// The other end face.
    Other,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewArg {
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
pub enum PhaseArg {
    /// The support tube only.
    Support,
    /// The axial layers only.
    Axial,
    /// Everything.
    All,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpecimenArg {
    /// ISO 527-2 type 1A dumbbell (the tensile test).
    Tensile,
    /// ISO 178 bar 80 × 10 mm (the three-point bending test).
    Bending,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorArg {
    /// Axial layers shaded by layer.
    Layer,
    /// Axial moves by the nozzle's lean off the model's surface normal (needs --model).
    Lean,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Replay any G-code through the kinematics and Marlin's feed rule: limits, parse errors,
    /// extrusion while A/C turn, head collisions, time, filament; exit 1 on any violation.
    Check(CheckArgs),
    /// Render the toolpath of a G-code file in the part frame and the machine frame (PNG or SVG).
    Preview(PreviewArgs),
    /// Print the embedded default profile as commented TOML, to start one's own.
    Profile,
    /// Write the program of the paper's flat test specimens (section 4.2.2): ISO 527-2 type 1A
    /// dumbbells or ISO 178 bars, 4 mm thick, printed table-flat, the lower layers with radial
    /// beads (across), the last N with axial beads (along the specimen).
    Specimen(SpecimenArgs),
    /// Write the skeleton curve S(u) sampled at the slice points (part frame, `x y z` per line).
    Skeleton(SkeletonArgs),
}

// The arguments of `pipeslice check` (no doc comment: the variant's is its help).
#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The G-code file.
    pub gcode: PathBuf,
    /// Printer profile (TOML); default: the embedded one.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    #[command(flatten)]
    pub sliced_from: SlicedModelArgs,
    /// Machine-readable JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Check even though the G-code's header records another profile than the one given
    /// (its findings may be false).
    #[arg(long)]
    pub ignore_profile_mismatch: bool,
}

// The arguments of `pipeslice preview` (no doc comment: the variant's is its help).
#[derive(Args, Debug)]
pub struct PreviewArgs {
    /// The G-code file.
    pub gcode: PathBuf,
    /// Output picture, `.png` or `.svg`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Printer profile (TOML); default: the embedded one.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Projection.
    #[arg(long, value_enum, default_value_t = ViewArg::Iso)]
    pub view: ViewArg,
    /// Which phases to draw.
    #[arg(long, value_enum, default_value_t = PhaseArg::All)]
    pub phase: PhaseArg,
    /// What the colours of the axial moves say.
    #[arg(long, value_enum, default_value_t = ColorArg::Layer)]
    pub color: ColorArg,
    #[command(flatten)]
    pub sliced_from: SlicedModelArgs,
}

/// The model a G-code was sliced from, as `check` and `preview` take it: placed as the G-code's
/// header says it was sliced, `--base` and `--scale` unless given.
#[derive(Args, Debug)]
pub struct SlicedModelArgs {
    /// The model (STL): `check` reports the distance of every extruding tip from its surface,
    /// `preview` needs it for `--color lean`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Which end face of the model was the base; default: as the G-code's header says.
    #[arg(long, value_enum)]
    pub base: Option<Base>,
    /// Scale of the model; default: as the G-code's header says.
    #[arg(long)]
    pub scale: Option<f64>,
}

// The arguments of `pipeslice specimen` (no doc comment: the variant's is its help).
#[derive(Args, Debug)]
pub struct SpecimenArgs {
    /// Which specimen.
    #[arg(long, value_enum)]
    pub kind: SpecimenArg,
    /// Axial layers (the last ones) of each specimen: one number, or a series such as
    /// 0,5,10,15,20 (one specimen, or --count specimens, per number).
    #[arg(long, value_delimiter = ',', required = true, num_args = 1..)]
    pub axial_layers: Vec<usize>,
    /// Specimens of each --axial-layers number, side by side on the table.
    #[arg(long, default_value_t = 1)]
    pub count: usize,
    /// Output G-code file; `-` writes to stdout.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Printer profile (TOML); default: the embedded one.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// No summary on stderr.
    #[arg(short, long)]
    pub quiet: bool,
}

// The arguments of `pipeslice skeleton` (no doc comment: the variant's is its help).
#[derive(Args, Debug)]
pub struct SkeletonArgs {
    /// The pipe model (STL).
    pub model: PathBuf,
    /// Output text file; `-` writes to stdout.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write the raw MCF skeleton's main path instead of the fitted curve.
    #[arg(long)]
    pub raw: bool,
    #[command(flatten)]
    pub common: ModelArgs,
}
