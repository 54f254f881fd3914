//! Frame rendering cost: one 800-pixel frame of the seed's Fig. 2 scenario (512-cell grid,
//! 16 vehicles, 40 iterations of trajectories), drawn alone and drawn plus PNG-encoded.
//! The budget is 20 ms a frame on a 2-core machine (docs/RENDERING.md). Also the final
//! figure of the same state: its scene, and that scene as PNG, SVG and PDF; and the exact
//! Voronoi cells of 1,000 and 10,000 vehicles.
//!
//! Run with `cargo bench --bench render`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DVec2;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::render::options::FigureFormat;
use covgrid::render::{encode_png, figures, Backdrop, FrameRenderer, History, Snapshot};
use covgrid::scenario;
use covgrid::simulation::{simulate, IterationState, Need, Observer};

/// Keeps the history and the last state's centroids.
#[derive(Default)]
struct Record {
    history: History,
    centroids: Vec<DVec2>,
}

impl Observer for Record {
    fn iteration(&mut self, s: &IterationState, _: &mut dyn Backend) -> covgrid::Result<()> {
        let d = s.detail()?;
        self.history
            .push(s.iteration, s.cost, s.max_step, d.positions);
        self.centroids = d.sums.iter().map(|v| v.centroid).collect();
        Ok(())
    }
    fn need(&self, _: u32) -> Need {
        Need::Sums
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

    // The final figure from one description: built, rasterized (PNG), written as SVG and
    // converted to PDF (exact Voronoi polygons, the heat map embedded).
    let mut figure = c.benchmark_group("final_figure_800px");
    figure.sample_size(10);
    figure.bench_function("scene", |b| {
        b.iter(|| black_box(figures::partition(&renderer, &last, &caption)))
    });
    let scene = figures::partition(&renderer, &last, &caption);
    figure.bench_function("png", |b| {
        b.iter(|| black_box(figures::encode(&scene, FigureFormat::Png).expect("png")))
    });
    figure.bench_function("svg", |b| {
        b.iter(|| black_box(figures::encode(&scene, FigureFormat::Svg).expect("svg")))
    });
    figure.bench_function("pdf", |b| {
        b.iter(|| black_box(figures::encode(&scene, FigureFormat::Pdf).expect("pdf")))
    });
    figure.finish();

    // Exact cells of 1,000 and 10,000 random vehicles in the unit square: the cost per
    // cell should not grow with n.
    let mut cells = c.benchmark_group("voronoi_cells");
    cells.sample_size(10);
    let square = [
        DVec2::ZERO,
        DVec2::new(1.0, 0.0),
        DVec2::ONE,
        DVec2::new(0.0, 1.0),
    ];
    for n in [1_000u64, 10_000] {
        let mut rng = covgrid::rng::SplitMix64::new(n);
        let sites: Vec<DVec2> = (0..n)
            .map(|_| DVec2::new(rng.next_f64(), rng.next_f64()))
            .collect();
        cells.throughput(Throughput::Elements(n));
        cells.bench_function(format!("{n}"), |b| {
            b.iter(|| black_box(covgrid::voronoi::cells(&square, &sites)))
        });
    }
    cells.finish();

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
