//! The bucket grid built on the device (shaders/buckets.wgsl, `gpu::buckets::GpuBuckets`)
//! equals the CPU's `Buckets::build` word for word (shape, starts, lists) for random,
//! clustered and coincident vehicles (1,000 and 100,000 at one point, crowds at a few
//! points among spread vehicles), one vehicle, two, vehicles at the grid's corners, and
//! counts that take one, two and three radix passes; one build reused for new positions
//! forgets the last; the comparator finds a perturbed grid. The build has no 64-bit
//! arithmetic: the same code runs on both integer paths. Needs a GPU adapter (lavapipe
//! counts); without one each case prints `SKIPPED` (fails with `COVGRID_REQUIRE_GPU=1`).

mod common;

use covgrid::buckets::Buckets;
use covgrid::gpu::buckets::GpuBuckets;
use covgrid::gpu::Gpu;
use covgrid::grid::LatticePoint;
use covgrid::rng::SplitMix64;
use wgpu::util::DeviceExt;

use common::{shared_gpu, skip};

/// Lattice units per cell.
const SUB: i64 = covgrid::grid::SUBCELL;
/// The lattice extent of a 1024-cell side.
const SIDE: i64 = 1024 * SUB;

fn gpu(test: &str) -> Option<Gpu> {
    match shared_gpu() {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            skip(test, &e);
            None
        }
    }
}

fn positions_buffer(gpu: &Gpu, positions: &[LatticePoint]) -> wgpu::Buffer {
    gpu.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("test::positions"),
            contents: bytemuck::cast_slice(positions),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        })
}

/// One build of `buckets` over what `positions` holds, read back.
fn build(gpu: &Gpu, buckets: &GpuBuckets) -> Buckets {
    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    buckets.encode(&mut encoder, None);
    gpu.queue.submit(Some(encoder.finish()));
    buckets.read(gpu).unwrap()
}

/// The device's grid over `positions`.
fn device_grid(gpu: &Gpu, positions: &[LatticePoint]) -> Buckets {
    let buffer = positions_buffer(gpu, positions);
    let buckets = GpuBuckets::new(&gpu.device, positions.len(), &buffer).unwrap();
    build(gpu, &buckets)
}

/// The first word where `device` and `twin` differ (shape, then starts, then lists), or
/// `None` when they agree word for word.
fn first_difference(device: &Buckets, twin: &Buckets) -> Option<String> {
    let shape = |b: &Buckets| {
        [
            b.origin[0],
            b.origin[1],
            b.size,
            b.cols as i32,
            b.rows as i32,
        ]
    };
    let names = ["origin x", "origin y", "size", "cols", "rows"];
    for (k, (d, t)) in shape(device).iter().zip(shape(twin)).enumerate() {
        if *d != t {
            return Some(format!("{}: device {d}, twin {t}", names[k]));
        }
    }
    for (what, d, t) in [
        ("starts", &device.starts, &twin.starts),
        ("vehicles", &device.vehicles, &twin.vehicles),
    ] {
        if let Some(k) = (0..d.len().min(t.len())).find(|&k| d[k] != t[k]) {
            return Some(format!("{what}[{k}]: device {}, twin {}", d[k], t[k]));
        }
        if d.len() != t.len() {
            return Some(format!(
                "{what}: device {} words, twin {}",
                d.len(),
                t.len()
            ));
        }
    }
    None
}

/// The device's grid over `positions` equals the twin's.
fn check(gpu: &Gpu, case: &str, positions: &[LatticePoint]) {
    let device = device_grid(gpu, positions);
    let twin = Buckets::build(positions);
    if let Some(d) = first_difference(&device, &twin) {
        panic!("{case} ({} vehicles): {d}", positions.len());
    }
}

fn random(n: usize, side: i64, seed: u64) -> Vec<LatticePoint> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            [
                (rng.next_u64() % (side as u64 + 1)) as i32,
                (rng.next_u64() % (side as u64 + 1)) as i32,
            ]
        })
        .collect()
}

/// `n` vehicles in a disc of radius `r` (a fraction of SIDE) around the square's centre.
fn disc(n: usize, r: f64, seed: u64) -> Vec<LatticePoint> {
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let (x, y) = (2.0 * rng.next_f64() - 1.0, 2.0 * rng.next_f64() - 1.0);
        if x * x + y * y <= 1.0 {
            let at = |t: f64| ((0.5 + r * t) * SIDE as f64).round() as i32;
            out.push([at(x), at(y)]);
        }
    }
    out
}

#[test]
fn random_vehicles_give_the_twins_grid() {
    let Some(gpu) = gpu("random_vehicles_give_the_twins_grid") else {
        return;
    };
    // 300: one radix pass; 1,000 and 10,000: two; 140,000: three.
    for (n, seed) in [(300, 1), (1000, 2), (10_000, 3), (140_000, 4)] {
        check(&gpu, "random", &random(n, SIDE, seed));
    }
    // Small spreads: buckets of a few lattice units.
    check(&gpu, "random in 40 lattice units", &random(5000, 40, 5));
}

#[test]
fn clustered_vehicles_give_the_twins_grid() {
    let Some(gpu) = gpu("clustered_vehicles_give_the_twins_grid") else {
        return;
    };
    check(&gpu, "disc of radius 0.05", &disc(100_000, 0.05, 6));
    // A dense cluster and one far vehicle: most of the cluster in a few buckets.
    let mut lopsided = disc(20_000, 0.001, 7);
    lopsided.push([0, 0]);
    check(&gpu, "cluster and one far vehicle", &lopsided);
}

#[test]
fn coincident_vehicles_give_the_twins_grid() {
    let Some(gpu) = gpu("coincident_vehicles_give_the_twins_grid") else {
        return;
    };
    for n in [1000, 100_000] {
        let p = [12_345, 67_890];
        check(&gpu, "one point", &vec![p; n]);
        let device = device_grid(&gpu, &vec![p; n]);
        assert_eq!(
            (device.cols, device.rows, device.vehicles),
            (1, 1, vec![0]),
            "{n} at one point"
        );
    }
    // Crowds at a few points, interleaved with spread vehicles (not in index runs), and
    // a point whose lowest index comes after others of it.
    let mut positions = random(3000, SIDE, 8);
    for k in (0..3000).step_by(3) {
        positions[k] = positions[[5, 17, 2999][k / 3 % 3]];
    }
    positions[2] = positions[5];
    check(&gpu, "crowds among spread vehicles", &positions);
    // Every vehicle at one of 7 points, in a shuffled order: big buckets of duplicates.
    let mut rng = SplitMix64::new(9);
    let points = random(7, SIDE, 10);
    let shuffled: Vec<LatticePoint> = (0..50_000)
        .map(|_| points[(rng.next_u64() % 7) as usize])
        .collect();
    check(&gpu, "7 points, shuffled", &shuffled);
}

#[test]
fn one_two_and_corner_vehicles_give_the_twins_grid() {
    let Some(gpu) = gpu("one_two_and_corner_vehicles_give_the_twins_grid") else {
        return;
    };
    check(&gpu, "one vehicle", &[[777, 4242]]);
    check(&gpu, "one vehicle at the origin", &[[0, 0]]);
    check(&gpu, "two vehicles", &[[10, 20], [SIDE as i32, 5]]);
    check(&gpu, "two coincident vehicles", &[[10, 20], [10, 20]]);
    check(
        &gpu,
        "two on a vertical line",
        &[[10, 0], [10, SIDE as i32]],
    );
    // The largest lattice (16384 cells a side: 2^30) and the grid's four corners.
    let top = (16_384 * SUB) as i32;
    let corners = [[0, 0], [top, 0], [0, top], [top, top]];
    check(&gpu, "four corners", &corners);
    let mut spread = random(2000, i64::from(top), 11);
    spread[..4].copy_from_slice(&corners);
    spread[1999] = corners[3];
    check(&gpu, "corners and spread vehicles", &spread);
    // A line: a grid one bucket high.
    let line: Vec<LatticePoint> = (0..1000).map(|k| [k * 997, 3]).collect();
    check(&gpu, "a horizontal line", &line);
}

#[test]
fn one_build_reused_forgets_the_last_positions() {
    let Some(gpu) = gpu("one_build_reused_forgets_the_last_positions") else {
        return;
    };
    // The backend's use: one GpuBuckets, new positions written into its buffer each time.
    let n = 4000;
    let sets = [
        vec![[5, 5]; n],
        random(n, SIDE, 12),
        disc(n, 0.01, 13),
        vec![[9, 9]; n],
    ];
    let buffer = positions_buffer(&gpu, &sets[0]);
    let buckets = GpuBuckets::new(&gpu.device, n, &buffer).unwrap();
    for (k, positions) in sets.iter().enumerate() {
        gpu.queue
            .write_buffer(&buffer, 0, bytemuck::cast_slice(positions));
        let device = build(&gpu, &buckets);
        let twin = Buckets::build(positions);
        assert_eq!(first_difference(&device, &twin), None, "set {k}");
    }
}

#[test]
fn the_comparator_finds_a_perturbed_grid() {
    let positions = random(1000, SIDE, 14);
    let twin = Buckets::build(&positions);
    assert_eq!(first_difference(&twin, &twin.clone()), None);
    let busy = (0..twin.starts.len() - 1)
        .find(|&b| twin.starts[b + 1] - twin.starts[b] >= 2)
        .expect("a bucket of two");
    let at = twin.starts[busy] as usize;
    let mut perturbed: Vec<(&str, Buckets)> = Vec::new();
    let mut b = twin.clone();
    b.vehicles.swap(at, at + 1);
    perturbed.push(("two vehicles of a bucket swapped", b));
    let mut b = twin.clone();
    b.starts[busy + 1] -= 1;
    perturbed.push(("a start moved", b));
    let mut b = twin.clone();
    b.size += 1;
    perturbed.push(("the size", b));
    let mut b = twin.clone();
    b.origin[1] -= 1;
    perturbed.push(("the origin", b));
    let mut b = twin.clone();
    b.vehicles.push(0);
    perturbed.push(("one more vehicle", b));
    let mut b = twin.clone();
    b.starts.pop();
    perturbed.push(("one start fewer", b));
    for (what, b) in &perturbed {
        assert!(first_difference(b, &twin).is_some(), "{what} not found");
        assert!(
            first_difference(&twin, b).is_some(),
            "{what} not found (swapped)"
        );
    }
    // On the device: its grid against the twin of positions one vehicle moved.
    let Some(gpu) = gpu("the_comparator_finds_a_perturbed_grid") else {
        return;
    };
    let device = device_grid(&gpu, &positions);
    assert_eq!(first_difference(&device, &twin), None);
    let mut moved = positions.clone();
    moved[500] = moved[501];
    assert!(first_difference(&device, &Buckets::build(&moved)).is_some());
}

#[test]
fn radix_passes_cover_the_largest_key() {
    // Keys go up to capacity(n) (the key after the last bucket).
    for n in [1usize, 2, 511, 512, 131_071, 131_072, 1_000_000, 33_554_432] {
        let passes = GpuBuckets::radix_passes(n);
        let largest = Buckets::capacity(n) as u64;
        assert!(largest < 1u64 << (8 * passes), "{n}: {passes} passes");
        assert!(
            passes == 1 || largest >= 1u64 << (8 * (passes - 1)),
            "{n}: {passes} passes"
        );
    }
    assert_eq!(GpuBuckets::radix_passes(300), 1);
    assert_eq!(GpuBuckets::radix_passes(1000), 2);
    assert_eq!(GpuBuckets::radix_passes(140_000), 3);
}
