//! Times the front of the pipeline on one STL: `cargo run --release --example front_times --
//! M.stl [REPEATS]`. Prints per run the wall time of reading the file into triangles (parse),
//! reading and placing (parse again, then weld, repair, end faces, placement: what
//! stage_times calls read + place), the skeleton (remesh, contraction,
//! refinement) then the process's peak resident memory: the stages issue 12's
//! mesh and skeleton work is measured on, without the seconds of the later stages.

use pipeslice::profile::Profile;
use pipeslice::SliceOptions;
use std::time::Instant;

/// The binary's allocator, so the stages run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: front_times MODEL.stl [REPEATS]")?;
    let repeats: usize = args.next().map_or(Ok(1), |s| s.parse())?;
    let bytes = std::fs::read(&path)?;
    let profile = Profile::embedded_default();
    let opts = SliceOptions::default();
    for _ in 0..repeats {
        let t0 = Instant::now();
        let data = pipeslice::stl::parse_stl(&bytes)?;
        let t1 = Instant::now();
        let (_, part) = pipeslice::pipeline::read_part(&bytes[..], &opts, &profile)?;
        let t2 = Instant::now();
        // when each progress label first shows: the skeleton's own stages
        let mut marks: Vec<(String, Instant)> = Vec::new();
        let skeleton = pipeslice::skeleton::extract(&part, &opts.skeleton, &mut |label, _| {
            if marks.last().is_none_or(|(l, _)| l != label) {
                marks.push((label.to_string(), Instant::now()));
            }
        })?;
        let t3 = Instant::now();
        let mut split = format!(
            "before {:.3}",
            marks
                .first()
                .map_or(t3, |m| m.1)
                .duration_since(t2)
                .as_secs_f64()
        );
        for (i, (label, at)) in marks.iter().enumerate() {
            let end = marks.get(i + 1).map_or(t3, |m| m.1);
            split.push_str(&format!(", {label} {:.3}", (end - *at).as_secs_f64()));
        }
        println!(
            "parse {:.3} s  read+place {:.3} s  skeleton {:.3} s  ({} faces, {} refined points)",
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64(),
            part.mesh.faces.len(),
            skeleton.refined.points.len(),
        );
        println!("  skeleton: {split}");
        drop(data);
    }
    if let Ok(s) = std::fs::read_to_string("/proc/self/status") {
        if let Some(l) = s.lines().find(|l| l.starts_with("VmHWM")) {
            println!("peak RSS {}", l.trim_start_matches("VmHWM:").trim());
        }
    }
    Ok(())
}
