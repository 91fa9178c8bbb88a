//! The whole job, STL → machine program, stage by stage (paper section 3.1, Fig. 5):
//! read ([`crate::stl`]), weld and place ([`crate::mesh`]), skeleton ([`crate::skeleton`]),
//! fit S(u) and L(t) ([`crate::curve`]), slice ([`crate::slicing`]), machine moves
//! ([`crate::kinematics`]). Writing the G-code text is [`crate::gcode::write_gcode`].

use crate::curve::PipeModel;
use crate::curve::{fit_contour, fit_skeleton, CurveError, EndConstraints, SkeletonCurve};
use crate::gcode::header::{field, sanitize, HeaderFields, Placement, THINNEST_WALL_MM};
use crate::kinematics::{build_program_with, MachineProgram, ProgramError, ProgramStats};
use crate::mesh::{BaseEnd, MeshError, Part, PrepareOptions};
use crate::profile::Profile;
use crate::skeleton::{SkeletonError, SkeletonOptions, SkeletonResult};
use crate::slicing::{check_sections, plan, SliceParams, SlicingError, Toolpath};
use crate::stl::{StlData, StlError};
use nalgebra::{Point2, Unit};
use thiserror::Error;

/// Any reason the pipeline stops. Every message says what is wrong and how to fix it.
#[derive(Debug, Error)]
pub enum Error {
    /// The file is not readable STL.
    #[error(transparent)]
    Stl(#[from] StlError),
    /// The mesh is unusable.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// No skeleton.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
    /// A curve fit failed.
    #[error("fitting the {what} failed: {source}")]
    Curve {
        /// Which curve.
        what: &'static str,
        /// Why.
        source: CurveError,
    },
    /// The pipe cannot be sliced.
    #[error(transparent)]
    Slicing(#[from] SlicingError),
    /// The machine cannot run it.
    #[error(transparent)]
    Program(#[from] ProgramError),
    /// The part is too big for the machine.
    #[error(transparent)]
    Fit(#[from] crate::kinematics::FitError),
    /// The model's size is implausible for the printer: wrong units.
    #[error(
        "the model is {size_mm:.4} mm across, implausibly {adjective} for this printer (its \
         working volume is {machine_mm:.0} mm across): if the file is in {unit}, pass --scale {scale}"
    )]
    Units {
        /// Size of the model, file units.
        size_mm: f64,
        /// "small" or "large".
        adjective: &'static str,
        /// Size of the machine, mm.
        machine_mm: f64,
        /// Likely unit.
        unit: &'static str,
        /// Suggested scale.
        scale: &'static str,
    },
    /// A wall too thin, on a model small enough to be in inches.
    #[error(
        "{wall}; the whole model is only {size_mm:.2} mm across: if the file is in inches, \
         pass --scale 25.4 (the wall would then be {wall_inch_mm:.2} mm)"
    )]
    ThinWallInches {
        /// The wall error.
        wall: SlicingError,
        /// Size of the model (bounding-box diagonal), mm.
        size_mm: f64,
        /// The wall after --scale 25.4, mm.
        wall_inch_mm: f64,
    },
    /// The G-code text could not be written (a number the G-code cannot carry).
    #[error(
        "cannot write the G-code: {0}; this is a bug in pipeslice, please report it with the model"
    )]
    Gcode(#[source] std::io::Error),
    /// `check --model`/`preview --model` was given another model, or another placement, than the
    /// G-code was sliced with.
    #[error(
        "the model does not match the G-code: the G-code was sliced with the base end face \
         centred at {sliced} in the model's file, this model's base is centred at {here}; give \
         the model that was sliced, with the same base end and scale"
    )]
    ModelMismatch {
        /// The base centre the G-code's header records, formatted.
        sliced: String,
        /// The base centre of the model given, formatted.
        here: String,
    },
    /// The bottom face has several bores.
    #[error("the bottom end face has {holes} holes; a pipe has one bore (or none): the model is not a pipe")]
    SeveralBores {
        /// Number of holes.
        holes: usize,
    },
}

/// Options of the pipeline.
#[derive(Debug, Clone)]
pub struct SliceOptions {
    /// Which end face is the base.
    pub base: BaseEnd,
    /// Scale applied to the file's coordinates.
    pub scale: Option<f64>,
    /// Skeleton options.
    pub skeleton: SkeletonOptions,
    /// Tolerance of the Bezier fit of S(u), mm.
    pub fit_tolerance: f64,
    /// Name of the model for the header.
    pub model_name: String,
    /// Skip the unit plausibility check.
    pub trust_units: bool,
    /// Where no orientation within the lean budget keeps the head clear, keep the least lean
    /// and leave the collision to the pre-flight check instead of refusing (`--force`).
    pub keep_collisions: bool,
}

impl Default for SliceOptions {
    fn default() -> Self {
        SliceOptions {
            base: BaseEnd::Lowest,
            scale: None,
            skeleton: SkeletonOptions::default(),
            fit_tolerance: 0.005,
            model_name: "model".to_string(),
            trust_units: false,
            keep_collisions: false,
        }
    }
}

/// Everything the pipeline produced, stage by stage.
#[derive(Debug, Clone)]
pub struct SliceResult {
    /// The placed part.
    pub part: Part,
    /// The skeleton (raw MCF path and refined).
    pub skeleton: SkeletonResult,
    /// The fitted geometry.
    pub model: PipeModel,
    /// Largest deviation of the model's sections from the swept bottom section, mm.
    pub section_deviation: f64,
    /// The part-frame toolpath.
    pub toolpath: Toolpath,
    /// Machine moves.
    pub program: MachineProgram,
    /// Totals.
    pub stats: ProgramStats,
    /// Header comment lines for the G-code.
    pub header: Vec<String>,
    /// Warnings of all stages.
    pub warnings: Vec<String>,
}

/// Reads and places a model.
pub fn read_part(
    reader: impl std::io::Read,
    opts: &SliceOptions,
    profile: &Profile,
) -> Result<(StlData, Part), Error> {
    let data = crate::stl::read_stl(reader)?;
    // The mesh's own problems first: a unit hint for a broken file would mislead.
    let part = crate::mesh::prepare(
        &data.triangles,
        &PrepareOptions {
            base: opts.base,
            scale: opts.scale,
        },
    )?;
    if !opts.trust_units {
        check_units(&data, opts.scale.unwrap_or(1.0), profile)?;
    }
    Ok((data, part))
}

fn check_units(data: &StlData, scale: f64, profile: &Profile) -> Result<(), Error> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for t in &data.triangles {
        for v in &t.vertices {
            for k in 0..3 {
                if v[k].is_finite() {
                    lo[k] = lo[k].min(v[k] * scale);
                    hi[k] = hi[k].max(v[k] * scale);
                }
            }
        }
    }
    let size = (0..3)
        .map(|k| (hi[k] - lo[k]).max(0.0).powi(2))
        .sum::<f64>()
        .sqrt();
    if !size.is_finite() || size == 0.0 {
        return Ok(()); // the mesh stage reports empty/degenerate input
    }
    let l = &profile.limits;
    let machine =
        ((l.x[1] - l.x[0]).powi(2) + (l.y[1] - l.y[0]).powi(2) + (l.z[1] - l.z[0]).powi(2)).sqrt();
    if size < 2.0 {
        return Err(Error::Units {
            size_mm: size,
            adjective: "small",
            machine_mm: machine,
            unit: if size < 0.5 { "metres" } else { "inches" },
            scale: if size < 0.5 { "1000" } else { "25.4" },
        });
    }
    if size > 20.0 * machine {
        return Err(Error::Units {
            size_mm: size,
            adjective: "large",
            machine_mm: machine,
            unit: "micrometres",
            scale: "0.001",
        });
    }
    Ok(())
}

/// Fits S(u) to the refined skeleton and L(t) to the bottom face (paper 3.2.1 and 3.3.1).
pub fn fit_model(part: &Part, skeleton: &SkeletonResult, tol: f64) -> Result<PipeModel, Error> {
    let ends = EndConstraints {
        start: part.bottom.centre,
        start_dir: Unit::new_normalize(-part.bottom.normal.into_inner()),
        end: part.top.centre,
        end_dir: part.top.normal,
    };
    let curve: SkeletonCurve =
        fit_skeleton(&skeleton.refined.points, &ends, tol).map_err(|source| Error::Curve {
            what: "skeleton curve S(u)",
            source,
        })?;
    let to2 = |pts: &[nalgebra::Point3<f64>]| -> Vec<Point2<f64>> {
        pts.iter()
            .map(|p| Point2::new(p.x - part.bottom.centre.x, p.y - part.bottom.centre.y))
            .collect()
    };
    let outer = fit_contour(&to2(&part.bottom.outer)).map_err(|source| Error::Curve {
        what: "bottom contour L(t)",
        source,
    })?;
    let bore = match part.bottom.holes.len() {
        0 => None,
        1 => Some(
            fit_contour(&to2(&part.bottom.holes[0])).map_err(|source| Error::Curve {
                what: "bore contour",
                source,
            })?,
        ),
        n => return Err(Error::SeveralBores { holes: n }),
    };
    Ok(PipeModel {
        skeleton: curve,
        outer,
        bore,
    })
}

/// The front of the pipeline, without the machine: what `pipeslice skeleton` writes.
#[derive(Debug, Clone)]
pub struct SkeletonStages {
    /// The placed part.
    pub part: Part,
    /// The skeleton (raw MCF path and refined).
    pub skeleton: SkeletonResult,
    /// The fitted geometry.
    pub model: PipeModel,
    /// The equal arc-length stations (eq. 2–3) at the profile's slice spacing.
    pub stations: Vec<crate::slicing::Station>,
    /// Warnings of the reader and the mesh stage.
    pub warnings: Vec<String>,
}

/// Reads and places a model, extracts its skeleton, fits S(u) and L(t) and places the stations
/// (eq. 2–3): the stages up to slicing. The machine is not asked: a pipe the printer cannot
/// reach (or that does not fit it) still has a skeleton, and this is how to look at it.
pub fn skeleton_stages(
    reader: impl std::io::Read,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SkeletonStages, Error> {
    let (data, part) = read_part(reader, opts, profile)?;
    let (skeleton, model, stations) = skeleton_of(&part, profile, opts, progress)?;
    let mut warnings = data.warnings.clone();
    warnings.extend(part.warnings.iter().cloned());
    Ok(SkeletonStages {
        part,
        skeleton,
        model,
        stations,
        warnings,
    })
}

/// The skeleton, the fitted S(u) and L(t), and the stations (eq. 2–3) of a placed part: the
/// stages [`skeleton_stages`] and [`slice_part`] share.
fn skeleton_of(
    part: &Part,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<(SkeletonResult, PipeModel, Vec<crate::slicing::Station>), Error> {
    progress("skeleton", 0.0);
    let skeleton = crate::skeleton::extract(part, &opts.skeleton, progress)?;
    progress("fitting", 0.0);
    let model = fit_model(part, &skeleton, opts.fit_tolerance)?;
    let spacing = SliceParams::from_profile(profile).slice_spacing;
    let (stations, _) = crate::slicing::stations(&model.skeleton, spacing)?;
    Ok((skeleton, model, stations))
}

/// Runs the whole pipeline on a placed part.
pub fn slice_part(
    part: Part,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SliceResult, Error> {
    // the part's size decides whether it fits: refuse before any stage allocates in proportion
    // to it
    crate::kinematics::check_fit(&part, profile)?;
    let (skeleton, model, stations) = skeleton_of(&part, profile, opts, progress)?;
    progress("slicing", 0.0);
    let params = SliceParams::from_profile(profile);
    // constant section first (the stations are placed): a model that is not a swept section
    // makes every later message (a skeleton that turns down, a wall too thin) a symptom rather
    // than the cause
    let mean_r = model.outer.mean_radius();
    // a facet of the mesh lies up to its chordal deviation inside the smooth fitted section
    let bottom2: Vec<Point2<f64>> = part
        .bottom
        .outer
        .iter()
        .map(|p| Point2::new(p.x, p.y))
        .collect();
    let section_tol = (0.02 * mean_r).max(0.1) + crate::curve::chordal_deviation(&bottom2);
    let section_deviation = check_sections(&part.mesh, &model, &stations, section_tol)?;
    let toolpath = plan(&model, &params).map_err(|e| inches_hint(e, &part, opts, profile))?;
    progress("machine moves", 0.0);
    let (program, stats) =
        build_program_with(&toolpath, &part.mesh, profile, opts.keep_collisions)?;
    let mut warnings = part.warnings.clone();
    warnings.extend(toolpath.warnings.iter().cloned());
    let header = header_lines(
        &part,
        &model,
        &toolpath,
        &stats,
        profile,
        opts,
        section_deviation,
        &warnings,
    );
    Ok(SliceResult {
        part,
        skeleton,
        model,
        section_deviation,
        toolpath,
        program,
        stats,
        header,
        warnings,
    })
}

/// A wall too thin on a model that would fit the machine 25.4 times larger, and whose wall
/// would then be thick enough, was probably drawn in inches: say so.
fn inches_hint(e: SlicingError, part: &Part, opts: &SliceOptions, profile: &Profile) -> Error {
    let SlicingError::WallTooThin {
        wall_mm,
        support_mm,
        layer_mm,
    } = e
    else {
        return e.into();
    };
    let (lo, hi) = part.bbox();
    let size = (hi - lo).norm();
    let l = &profile.limits;
    let machine =
        ((l.x[1] - l.x[0]).powi(2) + (l.y[1] - l.y[0]).powi(2) + (l.z[1] - l.z[0]).powi(2)).sqrt();
    let inch = 25.4;
    if opts.scale.is_none() && wall_mm * inch >= support_mm + layer_mm && size * inch <= machine {
        Error::ThinWallInches {
            wall: e,
            size_mm: size,
            wall_inch_mm: wall_mm * inch,
        }
    } else {
        e.into()
    }
}

/// Reads an STL and runs every stage up to the machine program, without writing or checking
/// G-code ([`slice`] does both).
pub fn run_stages(
    reader: impl std::io::Read,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SliceResult, Error> {
    let (data, part) = read_part(reader, opts, profile)?;
    stages_after_reading(&data, part, profile, opts, progress)
}

/// [`run_stages`] after [`read_part`]: slices `part` and puts the reader's warnings and the
/// input line in the result.
fn stages_after_reading(
    data: &StlData,
    part: Part,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<SliceResult, Error> {
    let mut r = slice_part(part, profile, opts, progress)?;
    let mut w = data.warnings.clone();
    w.append(&mut r.warnings);
    r.warnings = w;
    r.header.insert(
        1,
        format!(
            "input: {} triangles, {} STL",
            data.triangles.len(),
            match data.format {
                crate::stl::StlFormat::Binary => "binary",
                crate::stl::StlFormat::Ascii => "ASCII",
            }
        ),
    );
    Ok(r)
}

/// The whole job: the stages' outputs, the G-code text, and the pre-flight check's report on
/// that very text (whose header carries the verdict). What to do with a G-code that is not
/// clean is the caller's decision: the CLI refuses to write it unless `--force`.
#[derive(Debug, Clone)]
pub struct Sliced {
    /// Every stage's output.
    pub result: SliceResult,
    /// The G-code text, header with the check's verdict and estimates included.
    pub gcode: Vec<u8>,
    /// The pre-flight check ([`crate::check::CheckOptions::preflight`], with the part as the
    /// model) of [`Sliced::gcode`]; its line numbers are the text's.
    pub report: crate::check::CheckReport,
}

impl Sliced {
    /// The pre-flight check found no violation.
    pub fn is_clean(&self) -> bool {
        self.report.is_clean()
    }
}

/// Reads an STL, runs every stage, writes the G-code and runs the pre-flight check on it with
/// the part as the model ([`write_checked`]): paper section 3.1, Fig. 5, end to end.
pub fn slice(
    reader: impl std::io::Read,
    profile: &Profile,
    opts: &SliceOptions,
    progress: &mut dyn FnMut(&str, f64),
) -> Result<Sliced, Error> {
    let (data, part) = read_part(reader, opts, profile)?;
    let model = PlacedModel::of(&part, profile);
    // The check's distance structure depends on the part alone: with a core to spare it is
    // built beside the skeleton, slicing and machine stages (mostly on one thread: the
    // skeleton's refinement and the support's fills use more) instead of after them, itself on
    // all threads (its two halves and the normals apart: at 1M triangles it takes longer than
    // the stages, and on one thread it finished alone with the other core idle). The same
    // structure either way.
    let (result, distance) = std::thread::scope(|s| {
        let distance = (crate::par::default_threads() > 1).then(|| {
            s.spawn(|| {
                crate::check::MeshDistance::with_threads(&model.mesh, crate::par::default_threads())
            })
        });
        let result = stages_after_reading(&data, part, profile, opts, progress);
        let distance = distance.map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)));
        (result, distance)
    });
    let result = result?;
    progress("pre-flight check", 0.0);
    let model_ref = crate::check::ModelRef {
        distance: distance.as_ref(),
        ..model.as_ref()
    };
    let (gcode, report) = write_checked_program(
        &result.program,
        &result.header,
        profile,
        Some(model_ref),
        &crate::check::CheckOptions::preflight(),
    )
    .map_err(Error::Gcode)?;
    progress("done", 1.0);
    Ok(Sliced {
        result,
        gcode,
        report,
    })
}

/// The model placed in the table frame as the G-code's header says it was placed for slicing
/// (the header's placement fields, [`crate::gcode::header`]), for `check --model` and
/// `preview --model`. `base` and `scale` override the header's; without placement fields (another
/// slicer's G-code) they, or the defaults, are used as given. Refused
/// ([`Error::ModelMismatch`]) when the model's base centre is not where the header says: another
/// model, or another base end or scale.
pub fn place_as_sliced(
    gcode: &str,
    model: impl std::io::Read,
    base: Option<BaseEnd>,
    scale: Option<f64>,
    profile: &Profile,
) -> Result<PlacedModel, Error> {
    let placed = HeaderFields::read(gcode).placement;
    let opts = SliceOptions {
        base: base.unwrap_or(placed.as_ref().map_or(BaseEnd::Lowest, |p| p.base)),
        scale: scale.or(placed.as_ref().and_then(|p| p.scale)),
        ..SliceOptions::default()
    };
    let (_, part) = read_part(model, &opts, profile)?;
    if let Some(p) = &placed {
        let here = part.to_part.inverse() * nalgebra::Point3::origin();
        if !p.same_base_centre(&here) {
            let f = |q: &nalgebra::Point3<f64>| format!("({}, {}, {})", f3(q.x), f3(q.y), f3(q.z));
            return Err(Error::ModelMismatch {
                sliced: f(&p.base_centre),
                here: f(&here),
            });
        }
    }
    Ok(PlacedModel::of(&part, profile))
}

/// A G-code file sliced with another profile than the one given to `check`.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "the G-code was sliced with the profile \"{sliced_name}\" (profile_hash 0x{sliced_hash:016x}), \
     not with this one, \"{given_name}\" (0x{given_hash:016x}): its findings would be false; pass \
     the profile it was sliced with (--profile), or --ignore-profile-mismatch to check it anyway"
)]
pub struct ProfileMismatch {
    /// Name in the G-code's header.
    pub sliced_name: String,
    /// Hash in the G-code's header.
    pub sliced_hash: u64,
    /// Name of the profile given.
    pub given_name: String,
    /// Its hash.
    pub given_hash: u64,
}

/// `Some` when the G-code's header records a profile hash that differs from `profile`'s.
pub fn profile_mismatch(gcode: &str, profile: &Profile) -> Option<ProfileMismatch> {
    let h = HeaderFields::read(gcode);
    let sliced_hash = h.profile_hash?;
    let given_hash = profile.hash();
    (sliced_hash != given_hash).then(|| ProfileMismatch {
        sliced_name: h.profile_name,
        sliced_hash,
        given_name: sanitize(&profile.name),
        given_hash,
    })
}

/// The part mesh lifted by the standoff onto the table frame, where `check` maps the tips back
/// (the model of the pre-flight check and of `pipeslice check --model`).
pub fn table_frame_mesh(mesh: &crate::mesh::Mesh, standoff: f64) -> crate::mesh::Mesh {
    let lift = nalgebra::Vector3::new(0.0, 0.0, standoff);
    crate::mesh::Mesh {
        vertices: mesh.vertices.iter().map(|v| v + lift).collect(),
        faces: mesh.faces.clone(),
    }
}

/// Writes the G-code of `result`, runs the pre-flight check ([`crate::check::check_with`]) on that
/// text with `model` (the part mesh in the table frame), then writes it again with the check's
/// verdict and estimates in the header: line 2 `pre-flight check: clean` or a `WARNING` with
/// the number of violations, and after the `filament:` line the tags host software reads
/// ([`estimate_lines`]). Only comment lines differ between the two texts and their line count
/// is the same, so the report's line numbers are those of the returned text. The body after the
/// header is written once: the final text is the final header followed by the draft's body.
pub fn write_checked(
    result: &SliceResult,
    profile: &Profile,
    opts: &crate::check::CheckOptions,
) -> std::io::Result<(Vec<u8>, crate::check::CheckReport)> {
    let model = PlacedModel::of(&result.part, profile);
    write_checked_program(
        &result.program,
        &result.header,
        profile,
        Some(model.as_ref()),
        opts,
    )
}

/// A part placed in the table frame as it is printed, with the face indices of its two end
/// faces as the mesh stage found them: the model of the pre-flight check, `check --model` and
/// `preview --model`.
#[derive(Debug, Clone)]
pub struct PlacedModel {
    /// The part mesh, table frame ([`table_frame_mesh`]).
    pub mesh: crate::mesh::Mesh,
    /// Indices into `mesh.faces` of the bottom and the top end face.
    pub end_faces: [Vec<usize>; 2],
}

impl PlacedModel {
    /// `part` in the table frame (raised by `process.standoff`).
    pub fn of(part: &Part, profile: &Profile) -> PlacedModel {
        PlacedModel {
            mesh: table_frame_mesh(&part.mesh, profile.process.standoff),
            end_faces: [part.bottom_faces.clone(), part.top_faces.clone()],
        }
    }

    /// The model as [`crate::check::check_model`] takes it.
    pub fn as_ref(&self) -> crate::check::ModelRef<'_> {
        crate::check::ModelRef {
            mesh: &self.mesh,
            end_faces: Some([&self.end_faces[0], &self.end_faces[1]]),
            distance: None,
        }
    }
}

/// [`write_checked`] for any machine program and its header lines (e.g. a
/// [`crate::specimen`] program, checked without a model).
pub fn write_checked_program(
    program: &MachineProgram,
    header: &[String],
    profile: &Profile,
    model: Option<crate::check::ModelRef<'_>>,
    opts: &crate::check::CheckOptions,
) -> std::io::Result<(Vec<u8>, crate::check::CheckReport)> {
    let draft = final_header(header, None, &crate::check::PrintStats::default());
    let text = crate::gcode::gcode_text(program, profile, &draft)?;
    let report = crate::check::check_model(&text, profile, model, opts);
    let header = final_header(header, Some(report.violation_count()), &report.stats);
    let mut draft_header = Vec::new();
    crate::gcode::write_header(&mut draft_header, &draft)?;
    let mut out = text.into_bytes();
    if out.starts_with(&draft_header) {
        // the final header in place of the draft's: the body moves within its own buffer
        // instead of being copied into a new one
        let mut final_header = Vec::new();
        crate::gcode::write_header(&mut final_header, &header)?;
        out.splice(..draft_header.len(), final_header);
    } else {
        out.clear();
        crate::gcode::write_gcode(&mut out, program, profile, &header)?;
    }
    Ok((out, report))
}

fn final_header(
    header: &[String],
    violations: Option<usize>,
    stats: &crate::check::PrintStats,
) -> Vec<String> {
    let mut h = header.to_vec();
    let verdict = match violations {
        None | Some(0) => "pre-flight check: clean (pipeslice check found no violations)".into(),
        Some(n) => format!(
            "WARNING: written with --force although the pre-flight check found {n} violations"
        ),
    };
    h.insert(1.min(h.len()), verdict);
    let at = h
        .iter()
        .position(|l| l.starts_with("filament: "))
        .map_or(h.len(), |i| i + 1);
    let est = estimate_lines(stats.time_s, stats.filament_mm, stats.filament_g);
    h.splice(at..at, est);
    h
}

/// The estimate in the tags host software reads: PrusaSlicer's `estimated printing time
/// (normal mode) = 1h 2m 3s`, `filament used [mm] = …`, `filament used [g] = …`, and Cura's
/// `;TIME:<s>` and `;Filament used: <m>m` (written without the leading "; ").
pub fn estimate_lines(time_s: f64, filament_mm: f64, filament_g: f64) -> Vec<String> {
    let t = if time_s.is_finite() {
        time_s.max(0.0).round() as u64
    } else {
        0
    };
    vec![
        format!("estimated printing time (normal mode) = {}", dhms(t)),
        format!("filament used [mm] = {filament_mm:.1}"),
        format!("filament used [g] = {filament_g:.2}"),
        format!(";TIME:{t}"),
        format!(";Filament used: {:.5}m", filament_mm / 1000.0),
    ]
}

/// PrusaSlicer's time format: `1d 2h 3m 4s`, leading zero units left out.
pub fn dhms(t: u64) -> String {
    let (d, h, m, s) = (t / 86400, (t / 3600) % 24, (t / 60) % 60, t % 60);
    if d > 0 {
        format!("{d}d {h}h {m}m {s}s")
    } else if h > 0 {
        format!("{h}h {m}m {s}s")
    } else if m > 0 {
        format!("{m}m {s}s")
    } else {
        format!("{s}s")
    }
}

/// The prose line saying which end face is the base (the fields are [`Placement::lines`]).
fn base_line(base: BaseEnd, file_base: &nalgebra::Point3<f64>, scale: Option<f64>) -> String {
    format!(
        "base end face: {} (its centre was at ({}, {}, {}) in the file{})",
        match base {
            BaseEnd::Lowest => "the one lowest in the file's Z",
            BaseEnd::Other => "the other one (--base other)",
        },
        f3(file_base.x),
        f3(file_base.y),
        f3(file_base.z),
        match scale {
            Some(s) => format!(", after --scale {s}"),
            None => String::new(),
        }
    )
}

#[allow(clippy::too_many_arguments)]
fn header_lines(
    part: &Part,
    model: &PipeModel,
    tp: &Toolpath,
    stats: &ProgramStats,
    profile: &Profile,
    opts: &SliceOptions,
    section_deviation: f64,
    warnings: &[String],
) -> Vec<String> {
    let mut h = vec![format!(
        "pipeslice {}: axial 5-axis G-code (Zhang et al., Applied Sciences 2020, 10(13):4680)",
        env!("CARGO_PKG_VERSION")
    )];
    h.push(format!("model: {}", sanitize(&opts.model_name)));
    let file_base = part.to_part.inverse() * nalgebra::Point3::origin();
    h.push(base_line(part.base, &file_base, opts.scale));
    h.extend(crate::gcode::header::profile_lines(profile));
    h.extend(
        Placement {
            base: part.base,
            scale: opts.scale,
            base_centre: file_base,
        }
        .lines(),
    );
    h.push(format!(
        "skeleton: S = {:.3} mm, {} tangent-plane slices, S_m = {:.4} mm, {} Bezier segments",
        tp.skeleton_length,
        tp.stations.len(),
        tp.slice_spacing,
        model.skeleton.segments.len()
    ));
    h.push(format!(
        "section: outer perimeter L = {:.3} mm, {}, thinnest wall {:.3} mm, sections within {:.3} mm of the swept bottom section",
        model.outer.length(),
        if model.bore.is_some() { "hollow" } else { "solid" },
        tp.wall,
        section_deviation
    ));
    h.push(field(THINNEST_WALL_MM, &f3(tp.wall)));
    let tilted = if stats.support_tilted_layers > 0 {
        format!(
            " and {} tilted ones (beyond process.support_overhang = {}°)",
            stats.support_tilted_layers, profile.process.support_overhang
        )
    } else {
        String::new()
    };
    h.push(format!(
        "support: {} planar layers of {:.3} mm{tilted}, {} perimeters, bead {:.3} mm, wall {:.3} mm",
        stats.support_layers - stats.support_tilted_layers,
        profile.process.support_layer_height,
        stats.support_loops,
        tp.support_bead_width,
        tp.wall - tp.support_depth
    ));
    h.push(format!(
        "axial: {} layers of {:.3} mm, {} paths, path spacing {}",
        stats.axial_layers,
        profile.process.layer_height,
        stats.axial_paths,
        tp.axial
            .iter()
            .map(|l| format!("{:.4}", l.spacing))
            .collect::<Vec<_>>()
            .join("/")
    ));
    h.push(format!(
        "clearance heights: axial phase Z {:.3}, tilting Z {:.3}; tilt A = {:.1}",
        stats.axial_safe_z, stats.tilt_safe_z, profile.process.tilt
    ));
    if stats.avoided_paths > 0 {
        h.push(format!(
            "collision avoidance: {} axial paths ({} points) oriented off the least lean to keep \
             the head clear, by up to {:.1} deg beyond it (;AVOID lines)",
            stats.avoided_paths, stats.avoided_points, stats.max_avoid_lean_deg
        ));
    }
    h.push(format!(
        "filament: {:.1} mm, {:.2} g ({} extruding moves)",
        stats.filament_mm, stats.mass_g, stats.extrusions
    ));
    for w in warnings {
        h.push(format!("warning: {}", sanitize(w)));
    }
    h
}

fn f3(v: f64) -> String {
    crate::text::num(v, 3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_format_and_estimate_tags() {
        assert_eq!(dhms(0), "0s");
        assert_eq!(dhms(59), "59s");
        assert_eq!(dhms(60), "1m 0s");
        assert_eq!(dhms(3723), "1h 2m 3s");
        assert_eq!(dhms(90061), "1d 1h 1m 1s");
        let l = estimate_lines(3722.6, 2211.44, 6.651);
        assert_eq!(
            l,
            vec![
                "estimated printing time (normal mode) = 1h 2m 3s",
                "filament used [mm] = 2211.4",
                "filament used [g] = 6.65",
                ";TIME:3723",
                ";Filament used: 2.21144m",
            ]
        );
    }

    #[test]
    fn a_profile_mismatch_is_found_from_the_header_fields() {
        let p = Profile::embedded_default();
        let [name, hash] = crate::gcode::header::profile_lines(&p);
        let text = format!("; pipeslice\n; {name}\n; {hash}\nG28\n");
        assert_eq!(profile_mismatch(&text, &p), None);
        let mut q = p.clone();
        q.process.standoff = 20.0;
        let m = profile_mismatch(&text, &q).unwrap();
        assert_eq!(m.sliced_hash, p.hash());
        assert_eq!(m.sliced_name, p.name);
        assert!(m.to_string().contains("--ignore-profile-mismatch"), "{m}");
        // another slicer's G-code (no hash) is no mismatch
        assert_eq!(profile_mismatch("; profile: x\nG28\n", &q), None);
        assert_eq!(profile_mismatch("; profile_hash = 0xnothex\n", &q), None);
    }
}
