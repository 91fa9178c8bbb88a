//! The 1M-triangle target of issue 12: the whole job as the CLI runs it (STL bytes → slice →
//! G-code → pre-flight check with the model) on a hollow straight pipe of about a million triangles, once, in its own process, printing
//! the wall time of each part and the peak resident memory (`VmHWM`, Linux) — the target is
//! < 5 s and < 1 GB. `cargo bench --bench scale` (`-- COUNT` for another triangle count).

use pipeslice::profile::Profile;
use pipeslice::SliceOptions;
use pipeslice_testkit::paper_fixtures;
use std::time::Instant;

/// The binary's allocator, so the jobs run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn peak_rss() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l.trim_start_matches("VmHWM:").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".to_string())
}

fn main() {
    let n: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let profile = Profile::embedded_default();
    let spec = paper_fixtures()
        .into_iter()
        .find(|f| f.name == "straight")
        .expect("fixture")
        .with_triangle_count(n);
    let mut stl = Vec::new();
    pipeslice::stl::write_binary_stl(&mut stl, "scale", &spec.triangles()).expect("STL");
    let before = peak_rss();
    let t0 = Instant::now();
    // the whole job as the CLI runs it (`pipeslice::slice`): the stages, then the G-code text and
    // the pre-flight check against the part (its distance structure built beside the stages)
    let mut t1 = t0;
    let sliced = pipeslice::slice(
        &stl[..],
        &profile,
        &SliceOptions::default(),
        &mut |stage, _| {
            if stage == "pre-flight check" {
                t1 = Instant::now();
            }
        },
    )
    .expect("slice");
    let clean = sliced.is_clean();
    let text = String::from_utf8(sliced.gcode).expect("UTF-8");
    let t3 = Instant::now();
    println!(
        "scale/{}_triangles: slice {:.3} s, G-code text + pre-flight check with the model {:.3} s ({}), total {:.3} s; {} lines; peak RSS {} (after building the STL: {})",
        (stl.len() - 84) / 50,
        (t1 - t0).as_secs_f64(),
        (t3 - t1).as_secs_f64(),
        if clean { "clean" } else { "NOT clean" },
        (t3 - t0).as_secs_f64(),
        text.lines().count(),
        peak_rss(),
        before
    );
}
