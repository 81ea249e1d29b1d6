//! Benches for plot export: a 100 000-sample run drawn to a 1600×1000 PNG
//! (target: under 1 s), the same render without PNG encoding, and reading
//! the run's CSV back.

#[path = "../tests/support/export.rs"]
mod export_support;

use ballstriker::export::{export_plot, render_rgb, Caption, RunData};
use criterion::{criterion_group, criterion_main, Criterion};
use std::time::Duration;

fn benches(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let (rows, result) = export_support::step_rows(100_000);
    let step_dir =
        export_support::record(&logs, "step", export_support::STEP_COLUMNS, &rows, result);
    let step = RunData::load(&step_dir).unwrap();
    assert_eq!(step.rows(), 100_000);
    let enc_dir = export_support::record(
        &logs,
        "console",
        export_support::ENCODER_COLUMNS,
        &export_support::encoder_rows(100_000),
        serde_json::Value::Null,
    );
    let enc = RunData::load(&enc_dir).unwrap();

    let mut g = c.benchmark_group("export");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    let out = tmp.path().join("step.png");
    g.bench_function("step_100k_rows_png_1600x1000", |b| {
        b.iter(|| export_plot(&step, "step", &out, (1600, 1000)).unwrap())
    });
    let out = tmp.path().join("encoders.png");
    g.bench_function("encoders_100k_rows_8_traces_png_1600x1000", |b| {
        b.iter(|| export_plot(&enc, "encoders", &out, (1600, 1000)).unwrap())
    });
    let out = tmp.path().join("step.svg");
    g.bench_function("step_100k_rows_svg_1600x1000", |b| {
        b.iter(|| export_plot(&step, "step", &out, (1600, 1000)).unwrap())
    });
    let caption = Caption::from_manifest(&step.manifest);
    let series = step.series();
    g.bench_function("step_100k_rows_render_only_1600x1000", |b| {
        b.iter(|| {
            render_rgb(
                "step",
                &series,
                &step.manifest.result,
                &caption,
                (1600, 1000),
            )
            .unwrap()
        })
    });
    g.bench_function("load_100k_rows_5_columns", |b| {
        b.iter(|| RunData::load(&step_dir).unwrap())
    });
    g.finish();
}

criterion_group!(export_benches, benches);
criterion_main!(export_benches);
