//! The GPU's reduce stage and its two integer paths: the native 64-bit stages
//! (shaders/native64.wgsl) and the emulated ones give the same owners and the same
//! fixed-point sums, bit for bit, on the same problems; tiles with more owners than the
//! reduce stage's table take the direct path and still sum exactly; `COVGRID_GPU_INT64`
//! picks the path and `covgrid bench` names it. Needs a GPU adapter (lavapipe counts);
//! without one each case prints `SKIPPED` (fails with `COVGRID_REQUIRE_GPU=1`). Without
//! 64-bit support in the adapter the native half is skipped the same way.

mod common;

use covgrid::backend::Backend;
use covgrid::cpu::CpuBackend;
use covgrid::gpu::pipelines::IntPath;
use covgrid::gpu::{Gpu, GpuBackend};
use covgrid::grid::LatticePoint;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;
use covgrid::shader_data::TABLE_CAPACITY;

use common::{compare_owners, compare_sums, scenario, shared_gpu, skip, sums_at};

/// The shared device, if it has 64-bit integers and atomics; otherwise reports the skip.
fn int64_gpu(test: &str) -> Option<Gpu> {
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => {
            skip(test, &e);
            return None;
        }
    };
    if !gpu.has_int64() {
        skip(
            test,
            &format!("{} has no 64-bit integers and atomics", gpu.describe()),
        );
        return None;
    }
    Some(gpu)
}

fn backend(gpu: &Gpu, s: &Scenario, n: usize, path: IntPath) -> GpuBackend {
    let b = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n, path)
        .unwrap_or_else(|e| panic!("{path:?}: {e}"));
    assert_eq!(b.int_path(), path);
    b
}

fn size(s: &Scenario) -> f64 {
    let g = &s.problem.grid;
    f64::from(g.width.max(g.height)) * g.cell_size
}

/// A scenario on a non-convex domain with an obstacle, with these sections.
fn case(k: usize, n: u32, resolution: u32) -> Scenario {
    const DENSITIES: [&str; 4] = [
        "kind = \"uniform\"",
        "kind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.4], sigma = 0.25, weight = 2.0, velocity = [0.1, 0.0] }]",
        "kind = \"exponential\"\ncenter = [0.1, 0.1]\nrate = 3.0",
        "kind = \"expression\"\nexpr = \"1.5 + sin(3 * x) * cos(2 * y - t)\"",
    ];
    const COSTS: [&str; 4] = [
        "kind = \"squared\"",
        "kind = \"distance\"",
        "kind = \"power\"\nexponent = 0.7",
        "kind = \"expression\"\nexpr = \"x^2 + 0.5 * x^3\"",
    ];
    const NORMS: [&str; 3] = ["l2", "l1", "linf"];
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.8, 0.6], [1.1, 1.2], [0.0, 1.3]]\nobstacles = [[[0.2, 0.2], [0.5, 0.2], [0.4, 0.5]]]\n[grid]\nresolution = {resolution}\n[density]\n{}\n[cost]\n{}\n[metric]\nnorm = \"{}\"\n[vehicles]\ncount = {n}\nseed = {}\n",
        DENSITIES[k % 4],
        COSTS[(k / 4) % 4],
        NORMS[k % 3],
        k + 7
    ))
}

/// The scenario's lattice positions with a few vehicles moved onto others (coincident
/// vehicles, ties to the lowest index).
fn lattice(s: &Scenario, rng: &mut SplitMix64) -> Vec<LatticePoint> {
    let mut lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let n = lattice.len();
    for k in 0..n / 8 {
        lattice[k] = lattice[(rng.next_u64() % n as u64) as usize];
    }
    lattice
}

/// Both paths on `s` at `lattice` and `time`: the same owners and the same fixed sums,
/// bit for bit; and both agree with the CPU's twins (owners exactly, sums to 1e-6).
fn paths_agree(test: &str, gpu: &Gpu, s: &Scenario, lattice: &[LatticePoint], time: f64) {
    let n = lattice.len();
    let mut native = backend(gpu, s, n, IntPath::Native);
    let mut emulated = backend(gpu, s, n, IntPath::Emulated);
    native.set_time(time);
    emulated.set_time(time);
    let a = native.evaluate(lattice).unwrap();
    let b = emulated.evaluate(lattice).unwrap();
    assert_eq!(a.len(), n);
    for (v, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "{test}: vehicle {v}: native and emulated sums differ");
    }
    let width = s.problem.grid.width as usize;
    let owners = native.owners().unwrap();
    compare_owners(&owners, &emulated.owners().unwrap(), width)
        .unwrap_or_else(|e| panic!("{test}: native against emulated: {e}"));
    let mut cpu = CpuBackend::twin(&s.problem);
    cpu.set_time(time);
    let c = sums_at(s, &mut cpu, lattice);
    compare_owners(&owners, &cpu.owners().unwrap(), width)
        .unwrap_or_else(|e| panic!("{test}: GPU against the CPU twin: {e}"));
    compare_sums(&sums_at(s, &mut native, lattice), &c, size(s), 1e-6)
        .unwrap_or_else(|e| panic!("{test}: GPU against the CPU twin: {e}"));
}

#[test]
fn both_integer_paths_give_identical_owners_and_sums() {
    let test = "both_integer_paths_give_identical_owners_and_sums";
    let Some(gpu) = int64_gpu(test) else {
        return;
    };
    let mut rng = SplitMix64::new(5);
    for k in 0..16 {
        let n = [3, 40, 700, 2500][k % 4];
        let s = case(k, n, 80 + 24 * (k as u32 % 3));
        let lattice = lattice(&s, &mut rng);
        paths_agree(&format!("{test} case {k}"), &gpu, &s, &lattice, 0.3);
    }
}

/// A 64×64 grid with a vehicle on every cell centre: each reduce tile holds far more
/// owners than the table's capacity.
fn crowded() -> (Scenario, Vec<LatticePoint>) {
    let s = scenario(
        "[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = 64\n[density]\nkind = \"gaussian\"\ncomponents = [{ center = [0.3, 0.6], sigma = 0.3, weight = 1.0 }]\n[cost]\nkind = \"squared\"\n[vehicles]\ncount = 4096\nseed = 3\n",
    );
    let grid = &s.problem.grid;
    let lattice = (0..4096u32)
        .map(|k| {
            [
                covgrid::grid::Grid::centre_lattice(k % grid.width),
                covgrid::grid::Grid::centre_lattice(k / grid.width),
            ]
        })
        .collect();
    (s, lattice)
}

#[test]
fn tiles_with_more_owners_than_the_table_sum_exactly() {
    let test = "tiles_with_more_owners_than_the_table_sum_exactly";
    let (s, lattice) = crowded();
    let Some(mut gpu) = common::gpu_backend(test, &s.problem, lattice.len()) else {
        return;
    };
    let g = gpu.evaluate(&lattice).unwrap();
    // 4096 owners in 8 tiles of 512 cells, one run each: in every tile the first
    // TABLE_CAPACITY runs take the slots and the others the direct path.
    assert_eq!(
        gpu.runs_past_table() as usize,
        lattice.len() - 8 * TABLE_CAPACITY as usize,
        "{test}: runs that took the direct path"
    );
    // Every vehicle owns its one cell, and the sums are the CPU twin's.
    assert!(g.iter().all(|v| v.cells == 1), "{test}: cells per vehicle");
    let mut cpu = CpuBackend::twin(&s.problem);
    compare_sums(
        &sums_at(&s, &mut gpu, &lattice),
        &sums_at(&s, &mut cpu, &lattice),
        1.0,
        1e-6,
    )
    .unwrap_or_else(|e| panic!("{test}: {e}"));
    if let Some(gpu) = int64_gpu(test) {
        paths_agree(test, &gpu, &s, &lattice, 0.0);
        let mut native = backend(&gpu, &s, lattice.len(), IntPath::Native);
        native.evaluate(&lattice).unwrap();
        assert!(native.runs_past_table() > 0, "{test}: native path");
    }
}

#[test]
fn few_owners_per_tile_fit_the_table() {
    let test = "few_owners_per_tile_fit_the_table";
    let s = case(1, 16, 256);
    let lattice: Vec<LatticePoint> = s
        .positions
        .iter()
        .map(|&p| s.problem.grid.snap(p))
        .collect();
    let Some(mut gpu) = common::gpu_backend(test, &s.problem, lattice.len()) else {
        return;
    };
    gpu.evaluate(&lattice).unwrap();
    assert_eq!(gpu.runs_past_table(), 0, "{test}: a run missed the table");
    // And a crowd on the same backend's device does miss it (the counter counts).
    let (c, crowd) = crowded();
    let mut crowded = common::gpu_backend(test, &c.problem, crowd.len()).unwrap();
    crowded.evaluate(&crowd).unwrap();
    assert!(crowded.runs_past_table() > 0, "{test}: the counter stays 0");
    if let Some(gpu) = int64_gpu(test) {
        paths_agree(test, &gpu, &s, &lattice, 0.0);
    }
}

/// `covgrid bench --backend gpu --json` on a tiny synthetic problem with
/// `COVGRID_GPU_INT64` set to `value` (unset for `None`).
fn bench(value: Option<&str>) -> std::process::Output {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_covgrid"));
    command.args([
        "bench",
        "--backend",
        "gpu",
        "--allow-software",
        "--json",
        "--resolution",
        "32",
        "--vehicles",
        "5",
        "--iterations",
        "1",
        "--warmup",
        "0",
    ]);
    command.env_remove("COVGRID_GPU_INT64");
    if let Some(v) = value {
        command.env("COVGRID_GPU_INT64", v);
    }
    command.output().expect("run covgrid")
}

#[test]
fn the_environment_picks_the_path_and_bench_names_it() {
    let test = "the_environment_picks_the_path_and_bench_names_it";
    let Some(gpu) = int64_gpu(test) else {
        return;
    };
    let int64 = |out: &std::process::Output| -> String {
        assert!(
            out.status.success(),
            "{test}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        json["gpu"]["int64"].as_str().unwrap_or("").to_string()
    };
    assert!(gpu.has_int64());
    assert_eq!(int64(&bench(None)), "native");
    assert_eq!(int64(&bench(Some("1"))), "native");
    assert_eq!(int64(&bench(Some("0"))), "emulated");
    let bad = bench(Some("yes"));
    assert_eq!(
        bad.status.code(),
        Some(2),
        "{test}: a bad value's exit code"
    );
    let message = String::from_utf8_lossy(&bad.stderr);
    assert!(message.contains("COVGRID_GPU_INT64"), "{test}: {message}");
}

/// The convert stage run by hand on `sums` (one `[u128; 6]` per vehicle) with these
/// fraction bits: the f64 bits it writes per sum, and the cell counts it copies.
fn convert_on_device(
    gpu: &Gpu,
    path: IntPath,
    sums: &[[u128; 6]],
    fraction_bits: [i32; 4],
) -> Vec<([u64; 6], u32)> {
    use covgrid::gpu::pipelines::{Pipeline, ShaderConfig, CONVERT};
    use covgrid::shader_data::{Params, STATUS_WORDS, VALUE_WORDS};
    use wgpu::util::DeviceExt;
    let device = &gpu.device;
    let n = sums.len();
    let params = Params {
        vehicle_count: n as u32,
        fraction_bits,
        ..Params::default()
    };
    let mut words: Vec<u32> = Vec::new();
    for (v, vehicle) in sums.iter().enumerate() {
        for s in vehicle {
            words.extend((0..4).map(|k| (s >> (32 * k)) as u32));
        }
        words.push(v as u32 + 3);
    }
    words.extend([0; STATUS_WORDS]);
    let init = |contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents,
            usage,
        })
    };
    let params = init(bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
    let accumulators = init(bytemuck::cast_slice(&words), wgpu::BufferUsages::STORAGE);
    let size = (n * VALUE_WORDS * 4) as u64;
    let buffer = |usage| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size,
            usage,
            mapped_at_creation: false,
        })
    };
    let values = buffer(wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let readback = buffer(wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
    let config = ShaderConfig::default().with_int_path(path).unwrap();
    let pipeline = Pipeline::build(device, &CONVERT, &config).unwrap();
    let group = pipeline.bind(device, &CONVERT, &[&params, &accumulators, &values]);
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline.pipeline);
        pass.set_bind_group(0, &group, &[]);
        let [x, y, z] = CONVERT.groups(n as u32, 1);
        pass.dispatch_workgroups(x, y, z);
    }
    encoder.copy_buffer_to_buffer(&values, 0, &readback, 0, Some(size));
    gpu.queue.submit(Some(encoder.finish()));
    let slice = readback.slice(..);
    let (send, receive) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| send.send(r).unwrap());
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(std::time::Duration::from_secs(60)),
        })
        .unwrap();
    receive.recv().unwrap().unwrap();
    let words: Vec<u32> = bytemuck::cast_slice(&slice.get_mapped_range().unwrap()).to_vec();
    gpu.errors.check().unwrap();
    words
        .chunks_exact(VALUE_WORDS)
        .map(|w| {
            let bits = std::array::from_fn(|s| u64::from(w[2 * s]) | u64::from(w[2 * s + 1]) << 32);
            (bits, w[12])
        })
        .collect()
}

/// Sums that exercise every branch of the conversion: zero, ±1, the ends of the range,
/// exact values up to 53 bits, ties between two f64 values (to even, both ways), just
/// above and below ties, carries into the exponent, and random values of every length.
fn awkward_sums() -> Vec<u128> {
    let mut list: Vec<u128> = vec![
        0,
        1,
        u128::MAX,
        i128::MAX as u128,
        i128::MIN as u128,
        (1 << 53) - 1,
        1 << 53,
        (1 << 53) + 1,
        (1 << 53) + 3,
        (1 << 54) + 2,
        (1 << 54) + 6,
        (1 << 54) + 5,
        ((1 << 53) - 1) << 40 | 1 << 39,
        (((1 << 53) - 1) << 40) | ((1 << 39) - 1),
        ((1 << 53) - 1) << 74 | 1 << 73,
        ((1 << 52) + 1) << 60 | 1 << 59,
        ((1 << 52) + 2) << 60 | 1 << 59,
        ((1 << 52) + 2) << 60 | 1 << 59 | 1,
    ];
    let mut rng = SplitMix64::new(17);
    for k in 0..1000 {
        let bits = k % 128;
        let x = (u128::from(rng.next_u64()) << 64 | u128::from(rng.next_u64())) >> (127 - bits);
        // Some with a tie's pattern below the 53 kept bits.
        let x = if k % 3 == 0 && bits > 60 {
            let below = bits - 53;
            (x >> below << below) | 1 << (below - 1)
        } else {
            x
        };
        list.push(x);
        list.push(x.wrapping_neg());
    }
    list
}

#[test]
fn the_convert_stage_is_fixed_to_f64_bit_for_bit() {
    let test = "the_convert_stage_is_fixed_to_f64_bit_for_bit";
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => return skip(test, &e),
    };
    let all = awkward_sums();
    let sums: Vec<[u128; 6]> = all
        .chunks(6)
        .map(|c| std::array::from_fn(|s| c.get(s).copied().unwrap_or(0)))
        .collect();
    let fraction_bits = [64, 40, 7, -3];
    let mut paths = vec![IntPath::Emulated];
    if gpu.has_int64() {
        paths.push(IntPath::Native);
    }
    for path in paths {
        let got = convert_on_device(&gpu, path, &sums, fraction_bits);
        for (v, ((bits, cells), vehicle)) in got.iter().zip(&sums).enumerate() {
            assert_eq!(*cells, v as u32 + 3, "{test}: cells of vehicle {v}");
            for s in 0..6 {
                let fb = fraction_bits[covgrid::fixed::QUANTITY_OF_SUM[s]];
                let want = covgrid::fixed::to_f64(vehicle[s], fb);
                assert_eq!(
                    bits[s],
                    want.to_bits(),
                    "{test} ({path:?}): sum {:#x} with {fb} fraction bits: {} against {want}",
                    vehicle[s],
                    f64::from_bits(bits[s])
                );
            }
        }
    }
}

#[test]
fn values_converted_on_the_device_equal_the_cpus_conversion() {
    let test = "values_converted_on_the_device_equal_the_cpus_conversion";
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => return skip(test, &e),
    };
    let mut paths = vec![IntPath::Emulated];
    if gpu.has_int64() {
        paths.push(IntPath::Native);
    }
    let mut rng = SplitMix64::new(23);
    for k in 0..8 {
        let s = case(k, [5, 300, 2000, 60][k % 4], 96);
        let lattice = lattice(&s, &mut rng);
        for &path in &paths {
            let mut b = backend(&gpu, &s, lattice.len(), path);
            b.set_time(0.2);
            let fixed = b.evaluate(&lattice).unwrap();
            let down = b.traffic().bytes_downloaded;
            let values = b
                .evaluate_values(&lattice)
                .unwrap()
                .expect("the GPU converts");
            // 52 bytes a vehicle come back (and the 3 status words and the 6 timestamps'
            // room).
            assert_eq!(
                b.traffic().bytes_downloaded - down,
                (lattice.len() * 52 + 12 + 48) as u64,
                "{test}: bytes read back"
            );
            for (v, (f, x)) in fixed.iter().zip(&values).enumerate() {
                let want = s.problem.sum_values(f);
                assert_eq!(x.cells, want.cells, "{test} case {k} vehicle {v}");
                for (a, b) in x.values.iter().zip(want.values) {
                    assert_eq!(a.to_bits(), b.to_bits(), "{test} case {k} vehicle {v}");
                }
            }
        }
    }
}
