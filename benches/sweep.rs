//! A sweep's own overhead: 64 runs of a small scenario through `sweep` with one job,
//! against the same 64 runs one by one in-process (`run_to_folder`, as `covgrid run` does),
//! both on the CPU backend into fresh folders. The difference, divided by 64, is what the
//! sweep adds per run: planning and validating every run, the resume check, the progress
//! reporting, `sweep.json`, `results.csv` and `sweep.png`.
//!
//! `cargo bench --bench sweep`; the figures are in docs/PERFORMANCE.md.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};

use covgrid::backend::{self, BackendChoice};
use covgrid::sweep::plan;
use covgrid::sweep::run::{run, SweepOptions};

/// 8 counts × 8 seeds of a 48² unit square, 5 Lloyd iterations, small figures, no frames.
const SWEEP: &str = r#"
combine = "product"
[base]
name = "overhead"
[base.domain]
boundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
[base.grid]
resolution = 48
[base.vehicles]
count = 4
[base.control]
iterations = 5
tolerance = 0.0
[base.output]
frame_size = 64
[axes]
"vehicles.count" = [2, 3, 4, 5, 6, 7, 8, 9]
"vehicles.seed" = [1, 2, 3, 4, 5, 6, 7, 8]
"#;

fn scratch(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("sweep-bench")
        .join(name)
}

fn fresh(dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).expect("a scratch folder");
}

fn overhead(c: &mut Criterion) {
    let file = scratch("overhead.toml");
    fresh(file.parent().expect("a folder"));
    std::fs::write(&file, SWEEP).expect("the sweep file");
    let sweep = plan::load(&file).expect("the sweep is valid");
    assert_eq!(sweep.runs.len(), 64);
    let never = AtomicBool::new(false);
    let mut group = c.benchmark_group("sweep_overhead_64_runs");
    group.sample_size(10);

    let one = scratch("one-by-one");
    group.bench_function("one_by_one_in_process", |b| {
        b.iter_batched(
            || fresh(&one),
            |()| {
                for r in &sweep.runs {
                    let s = &r.scenario;
                    let (mut backend, _) =
                        backend::create(BackendChoice::Cpu, &s.problem, s.positions.len())
                            .expect("a CPU backend");
                    covgrid::run_folder::run_to_folder(
                        s,
                        &one.join(&r.id),
                        backend.as_mut(),
                        &mut (),
                        &never,
                    )
                    .expect("the run");
                }
            },
            BatchSize::PerIteration,
        )
    });

    let out = scratch("sweep");
    let options = SweepOptions {
        out: out.clone(),
        jobs: Some(1),
        threads: Some(rayon::current_num_threads()),
        shard: None,
        backend: BackendChoice::Cpu,
        quiet: true,
    };
    group.bench_function("sweep_jobs_1", |b| {
        b.iter_batched(
            || fresh(&out),
            |()| {
                // The plan read and validated again, as `covgrid sweep` does each time.
                let sweep = plan::load(&file).expect("the sweep is valid");
                run(&sweep, &options, &never).expect("the sweep")
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, overhead);
criterion_main!(benches);
