//! One benchmark per target of issue 12 (speed and scale). `cargo bench --bench targets`
//! (optionally `-- FILTER`) prints criterion's medians; sample counts are kept at criterion's
//! minimum so the whole run takes a few minutes on 2 cores.
//!
//! - `job_50k/*`: the whole job as the CLI runs it (STL bytes → slice → G-code text →
//!   pre-flight `check` with the model) on 50k-triangle pipes: hollow straight, hollow S-bend,
//!   hollow arc, and solid rods whose end caps are fans from the centre, straight and bent
//!   along the arc (target < 0.5 s each).
//! - `skeleton/*`: `skeleton::extract` after reading, on 5k, 50k and 1M meshes, hollow and
//!   solid with fan caps (target ≤ 0.3 s, nearly independent of triangle count and cap style).
//! - `gcode_text`, `check` and `check_with_model`: on the program of the 50k hollow straight
//!   pipe; criterion's
//!   throughput is in lines, so time per 100k lines = 100 000 / (lines per second)
//!   (targets ≤ 30 ms and ≤ 0.15 s per 100k lines).
//!
//! The 1M-triangle whole job and its peak memory are measured by the `scale` bench
//! (`cargo bench --bench scale`), one run in its own process so `VmHWM` means that job alone.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use pipeslice::profile::Profile;
use pipeslice::SliceOptions;
use pipeslice_testkit::{paper_fixtures, PipeSpec};
use std::time::Duration;

/// The binary's allocator, so the jobs run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

/// A paper fixture at about `n` triangles; `solid_fan`: without bore, end caps fanned.
fn stl(name: &str, n: usize, solid_fan: bool) -> Vec<u8> {
    let mut spec: PipeSpec = paper_fixtures()
        .into_iter()
        .find(|f| f.name == name)
        .expect("fixture");
    if solid_fan {
        spec.bore = None;
    }
    let spec = spec.with_triangle_count(n);
    let tris = if solid_fan {
        spec.triangles_fan_caps()
    } else {
        spec.triangles()
    };
    let mut out = Vec::new();
    pipeslice::stl::write_binary_stl(&mut out, name, &tris).expect("write STL");
    out
}

/// What `pipeslice MODEL.stl -o OUT` computes: [`pipeslice::slice`], the CLI's own entry (the
/// slice, then the G-code with its pre-flight check against the model, deviation and lean
/// included).
fn whole_job(stl: &[u8], profile: &Profile) -> usize {
    let s =
        pipeslice::slice(stl, profile, &SliceOptions::default(), &mut |_, _| {}).expect("slice");
    s.gcode.len() + usize::from(s.is_clean())
}

fn jobs(c: &mut Criterion) {
    let profile = Profile::embedded_default();
    let mut g = c.benchmark_group("job_50k");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    for (label, name, solid) in [
        ("hollow_straight", "straight", false),
        ("hollow_s_bend", "s_bend", false),
        ("hollow_arc", "arc_circle", false),
        ("solid_fan_straight", "straight", true),
        ("solid_fan_arc", "arc_circle", true),
    ] {
        let bytes = stl(name, 50_000, solid);
        g.bench_function(label, |b| b.iter(|| whole_job(&bytes, &profile)));
    }
    g.finish();
}

fn skeletons(c: &mut Criterion) {
    let profile = Profile::embedded_default();
    let opts = SliceOptions::default();
    let mut g = c.benchmark_group("skeleton");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    for (label, n, solid) in [
        ("hollow_5k", 5_000, false),
        ("hollow_50k", 50_000, false),
        ("solid_fan_5k", 5_000, true),
        ("solid_fan_50k", 50_000, true),
        ("hollow_1m", 1_000_000, false),
        ("solid_fan_1m", 1_000_000, true),
    ] {
        let bytes = stl("straight", n, solid);
        let (_, part) = pipeslice::pipeline::read_part(&bytes[..], &opts, &profile).expect("part");
        g.bench_function(label, |b| {
            b.iter(|| {
                pipeslice::skeleton::extract(&part, &opts.skeleton, &mut |_, _| {})
                    .expect("skeleton")
                    .refined
                    .points
                    .len()
            })
        });
    }
    g.finish();
}

fn text_and_check(c: &mut Criterion) {
    let profile = Profile::embedded_default();
    let bytes = stl("straight", 50_000, false);
    let r = pipeslice::run_stages(
        &bytes[..],
        &profile,
        &SliceOptions::default(),
        &mut |_, _| {},
    )
    .expect("slice");
    let mut out = Vec::new();
    pipeslice::gcode::write_gcode(&mut out, &r.program, &profile, &r.header).expect("G-code");
    let text = String::from_utf8(out).expect("UTF-8");
    let lines = text.lines().count() as u64;
    let mut g = c.benchmark_group("lines");
    g.sample_size(10).warm_up_time(Duration::from_millis(500));
    g.throughput(Throughput::Elements(lines));
    g.bench_function("gcode_text", |b| {
        b.iter(|| {
            let mut out = Vec::with_capacity(text.len());
            pipeslice::gcode::write_gcode(&mut out, &r.program, &profile, &r.header)
                .expect("G-code");
            out.len()
        })
    });
    g.bench_function("check", |b| {
        b.iter(|| pipeslice::check::check(&text, &profile, None).is_clean())
    });
    // `pipeslice check --model`: deviation and lean against the model as well
    let model = pipeslice::pipeline::table_frame_mesh(&r.part.mesh, profile.process.standoff);
    g.bench_function("check_with_model", |b| {
        b.iter(|| pipeslice::check::check(&text, &profile, Some(&model)).is_clean())
    });
    g.finish();
}

criterion_group!(benches, jobs, skeletons, text_and_check);
criterion_main!(benches);
