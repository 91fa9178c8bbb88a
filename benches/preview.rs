//! Preview render time on a ~100k-line program (the synthetic straight pipe of
//! `pipeslice_testkit::SyntheticPipe`): PNG and SVG. `cargo bench --bench preview`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use pipeslice::preview::{render, PreviewOptions};
use pipeslice::profile::Profile;
use pipeslice_testkit::SyntheticPipe;
use std::time::Duration;

fn preview(c: &mut Criterion) {
    let p = Profile::embedded_default();
    let sp = SyntheticPipe {
        radius: 10.0,
        height: 68.0,
        support_perimeters: 3,
        axial_layers: 3,
        ..SyntheticPipe::default()
    };
    let g = sp.program(&p);
    let mut group = c.benchmark_group("preview");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500));
    group.throughput(Throughput::Elements(g.lines().count() as u64));
    group.bench_function("png", |b| {
        b.iter(|| {
            render(&g, &p, &PreviewOptions::default())
                .and_then(|pic| pic.png_bytes())
                .map(|png| png.len())
        })
    });
    group.bench_function("svg", |b| {
        b.iter(|| render(&g, &p, &PreviewOptions::default()).map(|pic| pic.svg_string().len()))
    });
    group.finish();
}

criterion_group!(benches, preview);
criterion_main!(benches);
