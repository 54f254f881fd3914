//! One full iteration (assign, reduce, update) per backend over grids 512²..4096² and
//! 16..100,000 vehicles (and 1,000,000 at 4096²), Gaussian-mixture density; throughput in
//! cells. And each CPU stage on its own. GPU groups run when wgpu finds an adapter (on
//! lavapipe the numbers say nothing about a real GPU); GPU stage times come from
//! `covgrid bench --backend gpu`, which reads timestamp queries.
//!
//! `cargo bench --bench iteration`; `COVGRID_BENCH_QUICK=1` keeps to 512² and 1024².

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

use covgrid::backend::Backend;
use covgrid::bench::bench_scenario;
use covgrid::buckets::Buckets;
use covgrid::cpu::sweep::RowCandidates;
use covgrid::cpu::{assign, rasterize, reduce, spans, CpuBackend};
use covgrid::grid::LatticePoint;
use covgrid::scenario::Scenario;
use covgrid::simulation::update;

fn sizes() -> Vec<(u32, usize)> {
    let quick = std::env::var("COVGRID_BENCH_QUICK").is_ok();
    let mut list = Vec::new();
    for r in [512u32, 1024, 2048, 4096] {
        if quick && r > 1024 {
            continue;
        }
        for n in [16usize, 1_000, 10_000, 100_000] {
            list.push((r, n));
        }
    }
    if !quick {
        list.push((4096, 1_000_000));
    }
    list
}

/// One iteration: evaluate, then move every vehicle (as `simulate` does).
fn iterate(s: &Scenario, backend: &mut dyn Backend, positions: &mut Vec<glam::DVec2>) {
    let grid = &s.problem.grid;
    let lattice: Vec<LatticePoint> = positions.iter().map(|&p| grid.snap(p)).collect();
    let sums = covgrid::backend::cell_integrals(backend, &s.problem, &lattice).expect("evaluate");
    *positions = update(s, positions, &sums).0;
}

fn iteration(c: &mut Criterion) {
    for (name, gpu) in [("iteration/cpu", false), ("iteration/gpu", true)] {
        let mut group = c.benchmark_group(name);
        group
            .sample_size(10)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(3));
        for (r, n) in sizes() {
            let s = bench_scenario(r, n).expect("bench scenario");
            let mut backend: Box<dyn Backend> = if gpu {
                match covgrid::gpu::GpuBackend::new(&s.problem, n, false) {
                    Ok(b) => Box::new(b),
                    Err(e) => {
                        eprintln!("SKIPPED {name}: {e}");
                        break;
                    }
                }
            } else {
                Box::new(CpuBackend::new(&s.problem, n))
            };
            let mut positions = s.positions.clone();
            group.throughput(Throughput::Elements(s.problem.grid.cells() as u64));
            group.bench_with_input(BenchmarkId::new(format!("{r}x{r}"), n), &n, |b, _| {
                b.iter(|| iterate(&s, backend.as_mut(), &mut positions))
            });
        }
        group.finish();
    }
}

fn stages(c: &mut Criterion) {
    let mut group = c.benchmark_group("stage/cpu");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2));
    for (r, n) in [
        (1024u32, 16usize),
        (1024, 1_000),
        (1024, 100_000),
        (2048, 16),
        (2048, 100_000),
    ] {
        let s = bench_scenario(r, n).expect("bench scenario");
        let p = &s.problem;
        let lattice: Vec<LatticePoint> = s.positions.iter().map(|&q| p.grid.snap(q)).collect();
        let params = p.params(n as u32);
        let buckets = Buckets::build(&lattice);
        let mut owners = rasterize::rasterize(&params, &p.edges, &p.polygon_starts);
        let id = |stage: &str| BenchmarkId::new(stage, format!("{r}x{r}/{n}"));
        group.throughput(Throughput::Elements(p.grid.cells() as u64));
        group.bench_function(id("rasterize"), |b| {
            b.iter(|| rasterize::rasterize(&params, &p.edges, &p.polygon_starts))
        });
        // As the backend rebuilds them each iteration: into the last iteration's vectors.
        let mut rebuilt = buckets.clone();
        group.bench_function(id("buckets"), |b| b.iter(|| rebuilt.build_into(&lattice)));
        group.bench_function(id("assign-twin"), |b| {
            b.iter(|| assign::assign(&params, &mut owners, &lattice, &buckets))
        });
        group.bench_function(id("reduce-twin"), |b| {
            b.iter(|| reduce::reduce(&params, p, &owners, &lattice))
        });
        let mut candidates = RowCandidates::default();
        group.bench_function(id("sweep"), |b| {
            b.iter(|| candidates.build(&lattice, params.width, params.height))
        });
        let mut fast = spans::FastPath::new(&params, p, &owners);
        group.bench_function(id("sweep+assign+reduce-spans"), |b| {
            b.iter(|| spans::assign_reduce(&params, p, &mut owners, &lattice, &mut fast, false))
        });
    }
    group.finish();
}

criterion_group!(benches, iteration, stages);
criterion_main!(benches);
