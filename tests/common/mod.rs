//! Test harness shared by the integration tests: every case is written once and run on
//! each backend. The CPU backend always runs, and its shader twins too where the CPU's fast
//! path is what it would use. The GPU backend runs when wgpu finds an
//! adapter (lavapipe counts); without one the case prints `SKIPPED <test>: <reason>` on
//! the real stderr (past the test harness's capture, so it shows in `cargo test` output),
//! and with `COVGRID_REQUIRE_GPU=1` it fails instead. The cases of one test binary share
//! one GPU device ([`shared_gpu`]); each has its own backend and buffers.

#![allow(dead_code)]

pub mod exact;
pub mod polygon;
pub mod trace;

use std::io::Write;
use std::path::Path;
use std::sync::OnceLock;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::gpu::{choose_adapter, Gpu, GpuBackend};
use covgrid::problem::Problem;
use covgrid::scenario::{self, Scenario};

/// Whether `stage`'s WGSL (default configuration) parses and validates under naga with
/// `capabilities`; the error names what failed.
pub fn validate_stage(
    stage: &covgrid::gpu::pipelines::Stage,
    capabilities: naga::valid::Capabilities,
) -> Result<(), String> {
    let wgsl = stage
        .wgsl(&covgrid::gpu::pipelines::ShaderConfig::default())
        .map_err(|e| e.to_string())?;
    let module = naga::front::wgsl::parse_str(&wgsl).map_err(|e| e.emit_to_string(&wgsl))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), capabilities)
        .validate(&module)
        .map(|_| ())
        .map_err(|e| e.emit_to_string(&wgsl))
}

/// Which backend a case runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// The CPU backend as `covgrid run` uses it (the fast path where it applies).
    Cpu,
    /// The CPU twins of the shaders, where the fast path is what `Cpu` runs.
    CpuTwin,
    Gpu,
}

/// Whether CI demands the GPU tests run.
pub fn gpu_required() -> bool {
    std::env::var("COVGRID_REQUIRE_GPU").is_ok_and(|v| v == "1")
}

/// Prints a visible skip line, or fails when the GPU is required.
pub fn skip(test: &str, reason: &str) {
    if gpu_required() {
        panic!("{test}: COVGRID_REQUIRE_GPU=1 but the GPU backend is unavailable: {reason}");
    }
    // Written to the process's stderr directly: libtest captures only print!/eprint!.
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {reason}");
}

/// The test binary's one GPU device, opened by the first case that asks (opening a device
/// costs more than most cases), or why there is none.
pub fn shared_gpu() -> Result<Gpu, String> {
    static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();
    GPU.get_or_init(|| {
        choose_adapter(false)
            .and_then(Gpu::open)
            .map_err(|e| e.to_string())
    })
    .clone()
}

/// A GPU backend for `problem` on the shared device, or `None` after reporting the skip.
pub fn gpu_backend(test: &str, problem: &Problem, vehicles: usize) -> Option<GpuBackend> {
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => {
            skip(test, &e);
            return None;
        }
    };
    match GpuBackend::with_gpu(gpu, problem, vehicles) {
        Ok(b) => Some(b),
        Err(e) => panic!("{test}: the GPU backend failed to start: {e}"),
    }
}

/// The backends to run `test` on: the CPU, and the GPU when available.
pub fn backends(test: &str, problem: &Problem, vehicles: usize) -> Vec<(Kind, Box<dyn Backend>)> {
    let cpu = CpuBackend::new(problem, vehicles);
    let fast = !matches!(cpu.strategy(), covgrid::cpu::Strategy::Twin);
    let mut list: Vec<(Kind, Box<dyn Backend>)> = vec![(Kind::Cpu, Box::new(cpu))];
    if fast {
        list.push((Kind::CpuTwin, Box::new(CpuBackend::twin(problem))));
    }
    if let Some(gpu) = gpu_backend(test, problem, vehicles) {
        list.push((Kind::Gpu, Box::new(gpu)));
    }
    list
}

/// Runs `case` on every backend.
pub fn on_every_backend(
    test: &str,
    problem: &Problem,
    vehicles: usize,
    mut case: impl FnMut(Kind, &mut dyn Backend),
) {
    for (kind, mut backend) in backends(test, problem, vehicles) {
        case(kind, backend.as_mut());
    }
}

/// A scenario from TOML text (panics with the error: test inputs are meant to be valid).
pub fn scenario(text: &str) -> Scenario {
    scenario::parse(text, Path::new("test.toml")).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

/// The unit square at `resolution` with these vehicle positions and extra TOML sections.
pub fn unit_square(resolution: u32, positions: &[[f64; 2]], extra: &str) -> Scenario {
    let list: Vec<String> = positions
        .iter()
        .map(|p| format!("[{:?}, {:?}]", p[0], p[1]))
        .collect();
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {resolution}\n[vehicles]\npositions = [{}]\n{extra}\n",
        list.join(", ")
    ))
}

/// The reference definitions of REFERENCE.md, in `f64` and by brute force: the owner of
/// every cell (nearest vehicle in the problem's norm, ties to the lowest index) and each
/// vehicle's mass, centroid, cost and gradient from the exact φ and f at t = 0.
pub fn reference(
    problem: &Problem,
    positions: &[glam::DVec2],
) -> (Vec<u32>, Vec<covgrid::backend::CellIntegrals>) {
    reference_at(problem, positions, 0.0)
}

/// Whether lattice point `(x, y)` is inside the polygon of `edges`, by the reference's own
/// even-odd rule (not the crate's `cpu::rasterize`): the ray from the point towards +x
/// crosses an edge when the edge's ends lie on either side of the row, half-open (one end's
/// y above the point's, the other's not), and the edge meets the row strictly right of the
/// point, which is the sign of an exact 128-bit product.
fn reference_inside(edges: &[covgrid::shader_data::Edge], x: i32, y: i32) -> bool {
    let mut odd = false;
    for e in edges {
        let ([ax, ay], [bx, by]) = (e.a.map(i128::from), e.b.map(i128::from));
        let (x, y) = (i128::from(x), i128::from(y));
        if (ay > y) == (by > y) {
            continue;
        }
        // The edge meets the row at ax + (y - ay)(bx - ax)/(by - ay); right of x when this
        // numerator has the sign of by - ay.
        let numerator = (ax - x) * (by - ay) + (y - ay) * (bx - ax);
        if numerator.signum() == (by - ay).signum() && numerator != 0 {
            odd = !odd;
        }
    }
    odd
}

/// The owner of every cell by the reference's own brute force (not the crate's
/// `metric::key` or `cpu::assign`): `OUTSIDE` unless the cell's centre is inside the
/// boundary and outside every obstacle, else the vehicle at the smallest exact distance in
/// the problem's norm (squared for L2), ties to the lowest index.
pub fn reference_owners(problem: &Problem, lattice: &[[i32; 2]]) -> Vec<u32> {
    use covgrid::grid::Grid;
    use covgrid::metric::Norm;
    use rayon::prelude::*;
    let grid = &problem.grid;
    let polygon = |k: usize| {
        &problem.edges[problem.polygon_starts[k] as usize..problem.polygon_starts[k + 1] as usize]
    };
    let polygons = problem.polygon_starts.len() - 1;
    let distance = |dx: i128, dy: i128| match problem.metric {
        Norm::L2 => dx * dx + dy * dy,
        Norm::L1 => dx.abs() + dy.abs(),
        Norm::Linf => dx.abs().max(dy.abs()),
    };
    (0..grid.height)
        .into_par_iter()
        .flat_map_iter(|j| {
            let y = Grid::centre_lattice(j);
            (0..grid.width).map(move |i| {
                let x = Grid::centre_lattice(i);
                let inside = reference_inside(polygon(0), x, y)
                    && (1..polygons).all(|k| !reference_inside(polygon(k), x, y));
                if !inside {
                    return covgrid::shader_data::OUTSIDE;
                }
                let mut best = (i128::MAX, 0u32);
                for (v, p) in lattice.iter().enumerate() {
                    let d = distance(
                        i128::from(p[0]) - i128::from(x),
                        i128::from(p[1]) - i128::from(y),
                    );
                    if d < best.0 {
                        best = (d, v as u32);
                    }
                }
                best.1
            })
        })
        .collect()
}

/// [`reference`] at time `time`. Distances and ∂d/∂p come from the exact lattice offsets
/// (so L∞ ties are ties), φ from `PackedDensity::value`, f and f' from `PackedCost`. Slow;
/// for small test grids.
pub fn reference_at(
    problem: &Problem,
    positions: &[glam::DVec2],
    time: f64,
) -> (Vec<u32>, Vec<covgrid::backend::CellIntegrals>) {
    use covgrid::grid::Grid;
    use glam::DVec2;
    let grid = &problem.grid;
    let lattice: Vec<_> = positions.iter().map(|&p| grid.snap(p)).collect();
    let owners = reference_owners(problem, &lattice);
    let h2 = grid.cell_size * grid.cell_size;
    let unit = grid.unit();
    let mut mass = vec![0.0; positions.len()];
    let mut moment = vec![DVec2::ZERO; positions.len()];
    let mut cost = vec![0.0; positions.len()];
    let mut gradient = vec![DVec2::ZERO; positions.len()];
    let mut cells = vec![0u32; positions.len()];
    for (k, &o) in owners.iter().enumerate() {
        if o as usize >= positions.len() {
            continue;
        }
        let (i, j) = (
            (k % grid.width as usize) as u32,
            (k / grid.width as usize) as u32,
        );
        let q = grid.cell_centre(i, j);
        let o = o as usize;
        // p − q, exactly on the lattice.
        let vx = i64::from(lattice[o][0]) - i64::from(Grid::centre_lattice(i));
        let vy = i64::from(lattice[o][1]) - i64::from(Grid::centre_lattice(j));
        let v = DVec2::new(vx as f64, vy as f64) * unit;
        let w = problem.density.value(grid, q, time) * h2;
        let d = problem.metric.length(v);
        mass[o] += w;
        moment[o] += q * w;
        cost[o] += problem.cost.value(d) * w;
        if d > 0.0 {
            gradient[o] += problem.cost.derivative(d) * problem.metric.gradient(vx, vy, v) * w;
        }
        cells[o] += 1;
    }
    let sums = (0..positions.len())
        .map(|v| covgrid::backend::CellIntegrals {
            mass: mass[v],
            centroid: if mass[v] > 0.0 {
                moment[v] / mass[v]
            } else {
                grid.to_world(lattice[v])
            },
            cost: cost[v],
            gradient: gradient[v],
            cells: cells[v],
        })
        .collect();
    (owners, sums)
}

/// Compares two backends' (or a backend's and the reference's) per-vehicle results.
///
/// Cell counts must be equal; masses and costs agree to `tol` relative (elementwise, with a
/// floor of `tol` times the largest value, for near-empty cells); centroids to `tol` times
/// the domain's size; gradients to `tol` times the largest gradient norm (normwise
/// relative: gradients cancel to near zero at a fixed point, where elementwise relative
/// error means nothing).
pub fn compare_sums(
    a: &[covgrid::backend::CellIntegrals],
    b: &[covgrid::backend::CellIntegrals],
    domain_size: f64,
    tol: f64,
) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} vehicles against {}", a.len(), b.len()));
    }
    let largest = |f: &dyn Fn(&covgrid::backend::CellIntegrals) -> f64| {
        a.iter().chain(b).map(f).fold(0.0f64, f64::max)
    };
    let max_mass = largest(&|v| v.mass.abs());
    let max_cost = largest(&|v| v.cost.abs());
    let max_grad = largest(&|v| v.gradient.length());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        let close =
            |p: f64, q: f64, floor: f64| (p - q).abs() <= tol * p.abs().max(q.abs()).max(floor);
        if x.cells != y.cells {
            return Err(format!(
                "vehicle {k}: {} cells against {}",
                x.cells, y.cells
            ));
        }
        if !close(x.mass, y.mass, max_mass) {
            return Err(format!("vehicle {k}: mass {} against {}", x.mass, y.mass));
        }
        if !close(x.cost, y.cost, max_cost) {
            return Err(format!("vehicle {k}: cost {} against {}", x.cost, y.cost));
        }
        if (x.centroid - y.centroid).length() > tol * domain_size {
            return Err(format!(
                "vehicle {k}: centroid {} against {}",
                x.centroid, y.centroid
            ));
        }
        if (x.gradient - y.gradient).length() > tol * max_grad {
            return Err(format!(
                "vehicle {k}: gradient {} against {}",
                x.gradient, y.gradient
            ));
        }
    }
    Ok(())
}

/// Compares two owner grids cell by cell.
pub fn compare_owners(a: &[u32], b: &[u32], width: usize) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("{} cells against {}", a.len(), b.len()));
    }
    match a.iter().zip(b).position(|(x, y)| x != y) {
        None => Ok(()),
        Some(k) => Err(format!(
            "cell ({}, {}): owner {} against {} ({} cells differ)",
            k % width,
            k / width,
            a[k],
            b[k],
            a.iter().zip(b).filter(|(x, y)| x != y).count()
        )),
    }
}

/// A path for a test's scratch file, unique to this process, under the build's own
/// temporary folder (`target/tmp`, which `cargo clean` removes), not the system's.
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("covgrid-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir.join(name)
}

/// Writes a 16-bit grayscale PNG of `cols × rows` texels, texel `(c, r)` (row 0 at the top)
/// holding `value(c, r)` in [0, 1], and returns its path.
pub fn write_gray16(
    name: &str,
    cols: u32,
    rows: u32,
    value: impl Fn(u32, u32) -> f64,
) -> std::path::PathBuf {
    let path = scratch(name);
    let image = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(cols, rows, |c, r| {
        image::Luma([(value(c, r).clamp(0.0, 1.0) * 65535.0).round() as u16])
    });
    image.save(&path).expect("write the PNG");
    path
}

/// Per-vehicle sums of `s` on `backend` at lattice positions `lattice`.
pub fn sums_at(
    s: &Scenario,
    backend: &mut dyn Backend,
    lattice: &[covgrid::grid::LatticePoint],
) -> Vec<covgrid::backend::CellIntegrals> {
    covgrid::backend::cell_integrals(backend, &s.problem, lattice).expect("evaluate")
}

/// Per-vehicle sums of `s` on `backend` with its vehicles where the scenario starts them.
pub fn sums_at_start(
    s: &Scenario,
    backend: &mut dyn Backend,
) -> Vec<covgrid::backend::CellIntegrals> {
    let lattice: Vec<_> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    sums_at(s, backend, &lattice)
}

/// `a` on every backend gives the sums `b` gives (evaluated on every backend too, the last
/// one kept), at `a`'s vehicles, to `tol` (`compare_sums`, domain size `size`).
pub fn assert_same_sums(test: &str, a: &Scenario, b: &Scenario, size: f64, tol: f64) {
    let lattice: Vec<_> = a
        .positions
        .iter()
        .map(|&p| a.problem.grid.snap(p))
        .collect();
    let mut expected = None;
    on_every_backend(test, &b.problem, lattice.len(), |_, backend| {
        expected = Some(sums_at(b, backend, &lattice));
    });
    let expected = expected.expect("the CPU backend always runs");
    on_every_backend(test, &a.problem, lattice.len(), |kind, backend| {
        compare_sums(&sums_at(a, backend, &lattice), &expected, size, tol)
            .unwrap_or_else(|e| panic!("{test}: {kind:?}: {e}"));
    });
}

/// A fresh scratch folder for one test under target/tmp, named after the test binary and
/// `name`, removed when dropped.
pub struct TempDir(pub std::path::PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
            "{}-{name}-{}",
            env!("CARGO_CRATE_NAME"),
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the test folder");
        TempDir(dir)
    }

    pub fn join(&self, name: &str) -> std::path::PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The covgrid binary: `COVGRID_BIN` where the test executable was carried to another
/// machine (scripts/gpu-check.sh), else the one built beside it.
pub fn covgrid_bin() -> std::ffi::OsString {
    std::env::var_os("COVGRID_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_covgrid").into())
}

/// The shared device when it can run the update stage; otherwise `None`, with the skip
/// reported (a failure with `COVGRID_REQUIRE_GPU=1`).
pub fn update_gpu(test: &str) -> Option<Gpu> {
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => {
            skip(test, &e);
            return None;
        }
    };
    if !gpu.has_update() {
        skip(test, &format!("{} has no f64 arithmetic", gpu.describe()));
        return None;
    }
    Some(gpu)
}
