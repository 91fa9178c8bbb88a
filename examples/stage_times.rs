//! Times each stage of the pipeline on one STL: `cargo run --release --example stage_times -- M.stl`,
//! or on a generated fixture: `… -- fixture:s_bend:50000` (name, triangle count), optionally
//! made a solid rod: `fixture:straight:50000:solid` (concentric-ring end caps) or
//! `fixture:straight:50000:fan` (end caps fanned from the centre, as many CAD exporters write).
//! Runs the whole job as the CLI does (`pipeslice::slice`) and prints the wall time spent in each
//! stage it reports (read + place, skeleton, fit, slicing, machine moves, then the G-code text and
//! the pre-flight check with the part as the model as one), so performance work starts from
//! measurements, and the process's peak resident memory (`VmHWM` from /proc/self/status, Linux
//! only). `cargo bench --bench targets` times the G-code text and the check apart.

use pipeslice::profile::Profile;
use pipeslice::SliceOptions;
use std::time::Instant;

/// The binary's allocator, so the stages run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: stage_times MODEL.stl")?;
    let bytes = if let Some(spec) = path.strip_prefix("fixture:") {
        let mut it = spec.split(':');
        let name = it.next().unwrap_or("straight");
        let n: usize = it.next().unwrap_or("50000").parse()?;
        let caps = it.next().unwrap_or("");
        let mut fx = pipeslice_testkit::paper_fixtures()
            .into_iter()
            .find(|f| f.name == name)
            .ok_or("no such fixture")?;
        if caps == "solid" || caps == "fan" {
            fx.bore = None;
        }
        let fx = fx.with_triangle_count(n);
        let tris = if caps == "fan" {
            fx.triangles_fan_caps()
        } else {
            fx.triangles()
        };
        let mut b = Vec::new();
        pipeslice::stl::write_binary_stl(&mut b, name, &tris)?;
        drop(tris);
        b
    } else {
        std::fs::read(&path)?
    };
    let profile = Profile::embedded_default();
    let t0 = Instant::now();
    let mut last = t0;
    let mut last_cpu = cpu_seconds();
    let mut stages: Vec<(String, f64, f64)> = Vec::new();
    let mut current = "read + place".to_string();
    // the whole job as the CLI runs it (`pipeslice::slice`): the stages, then the G-code text
    // and the pre-flight check against the part (whose distance structure is built beside the
    // stages), reported as one stage
    let sliced = pipeslice::slice(
        &bytes[..],
        &profile,
        &SliceOptions::default(),
        &mut |stage, _| {
            let name = stage.split(':').next().unwrap_or(stage).trim().to_string();
            if name != current {
                let now = Instant::now();
                let cpu = cpu_seconds();
                stages.push((
                    std::mem::replace(&mut current, name),
                    (now - last).as_secs_f64(),
                    cpu - last_cpu,
                ));
                last = now;
                last_cpu = cpu;
            }
        },
    )?;
    let t3 = Instant::now();
    // the stage the job ended in, unless it is the closing "done" report
    if current != "done" {
        stages.push((current, (t3 - last).as_secs_f64(), cpu_seconds() - last_cpu));
    }
    for (name, secs, cpu) in stages {
        let name = match name.as_str() {
            "pre-flight check" => "G-code + check",
            n => n,
        };
        println!("{name:16} {secs:8.3} s  (CPU {cpu:.2} s)");
    }
    println!(
        "{:16} {}",
        "verdict",
        if sliced.is_clean() {
            "clean"
        } else {
            "NOT clean"
        }
    );
    let text = sliced.gcode;
    println!("{:16} {:8.3} s", "total", (t3 - t0).as_secs_f64());
    println!(
        "{:16} {} lines, {} triangles in",
        "size",
        pipeslice::text::count_newlines(&text),
        bytes.len().saturating_sub(84) / 50
    );
    if let Some(hwm) = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(str::to_string)
        })
    {
        println!(
            "{:16} {}",
            "peak RSS",
            hwm.trim_start_matches("VmHWM:").trim()
        );
    }
    Ok(())
}

/// CPU time of the whole process so far (user + system, all threads), seconds: from
/// /proc/self/stat (Linux; clock ticks of 10 ms), 0 elsewhere.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // the fields after the command name in parentheses: utime and stime are the 12th and 13th
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}
