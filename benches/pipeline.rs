//! The whole job on a 50k-triangle fixture (issue 2's performance target: under 1 s).
//! `cargo bench --bench pipeline` prints criterion's median.

use criterion::{criterion_group, criterion_main, Criterion};
use pipeslice::profile::Profile;
use pipeslice::SliceOptions;
use pipeslice_testkit::paper_fixtures;

/// The binary's allocator, so the jobs run as `pipeslice` runs them.
#[global_allocator]
static ALLOC: pipeslice_alloc::HugePageAlloc = pipeslice_alloc::HugePageAlloc;

fn whole_job(c: &mut Criterion) {
    let profile = Profile::embedded_default();
    let mut group = c.benchmark_group("slice_50k");
    group.sample_size(10);
    for spec in paper_fixtures() {
        let spec = spec.with_triangle_count(50_000);
        let mut stl = Vec::new();
        pipeslice::stl::write_binary_stl(&mut stl, "bench", &spec.triangles()).unwrap();
        let name = spec.name.clone();
        group.bench_function(&name, |b| {
            b.iter(|| {
                let r = pipeslice::run_stages(
                    &stl[..],
                    &profile,
                    &SliceOptions::default(),
                    &mut |_, _| {},
                )
                .unwrap();
                let mut out = Vec::with_capacity(1 << 23);
                pipeslice::gcode::write_gcode(&mut out, &r.program, &profile, &r.header).unwrap();
                out.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, whole_job);
criterion_main!(benches);
