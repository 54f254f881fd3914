//! Frame rendering cost: one 800-pixel frame of the seed's Fig. 2 scenario (512-cell grid,
//! 16 vehicles, 40 iterations of trajectories), drawn alone and drawn plus PNG-encoded.
//! The budget is 20 ms a frame on a 2-core machine (docs/RENDERING.md).
//!
//! Run with `cargo bench --bench render`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DVec2;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::render::{encode_png, Backdrop, FrameRenderer, History, Snapshot};
use covgrid::scenario;
use covgrid::simulation::{simulate, IterationState, Observer};

/// Keeps the history and the last state's centroids.
#[derive(Default)]
struct Record {
    history: History,
    centroids: Vec<DVec2>,
}

impl Observer for Record {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        self.history
            .push(s.iteration, s.cost, s.max_step, s.positions);
        self.centroids = s.sums.iter().map(|v| v.centroid).collect();
        Ok(())
    }
}

fn frame(c: &mut Criterion) {
    let mut s = scenario::default_scenario();
    s.file.control.iterations = 40;
    s.file.control.tolerance = 0.0;
    let mut backend = CpuBackend::new(&s.problem, s.positions.len());
    let mut record = Record::default();
    let result = simulate(&s, &mut backend, &mut record).expect("the built-in scenario runs");
    let owners = backend.owners().expect("cpu owners");
    let last = Snapshot {
        iteration: result.iterations,
        cost: result.final_cost,
        owners,
        positions: result.positions.clone(),
        centroids: record.centroids.clone(),
    };
    let output = &s.file.output;
    let backdrop = Backdrop::new(&s.problem, 800, output.colormap_scale, &last.owners);
    let renderer = FrameRenderer::new(backdrop);
    let caption = last.caption("", renderer.view());

    let mut group = c.benchmark_group("frame_800px");
    group.sample_size(30);
    group.throughput(Throughput::Elements(renderer.view().pixels() as u64));
    group.bench_function("draw", |b| {
        b.iter(|| black_box(renderer.render(&last, &record.history.trails, &caption)))
    });
    group.bench_function("draw_and_encode", |b| {
        b.iter(|| {
            let pixmap = renderer.render(&last, &record.history.trails, &caption);
            black_box(encode_png(&pixmap).expect("encodes"))
        })
    });
    group.finish();

    c.bench_function("backdrop_800px", |b| {
        b.iter(|| {
            black_box(Backdrop::new(
                &s.problem,
                800,
                output.colormap_scale,
                &last.owners,
            ))
        })
    });
}

criterion_group!(benches, frame);
criterion_main!(benches);
