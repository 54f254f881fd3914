//! The GPU backend's one upload per iteration (src/gpu/upload.rs): every evaluation fills
//! the persistent upload buffer once, with exactly the constants and the positions (the
//! bucket grid is built on the device, `gpu::buckets`), and waits on the device once (the read-back's map, which waits for the
//! submission; the upload buffer's map for the next iteration completes in that wait); a
//! buffer reused across evaluations whose bucket grids differ in size gives what a fresh
//! backend gives, and the brute force's owners. Counts come from `GpuBackend::traffic`, not from timing. Needs a GPU adapter
//! (lavapipe counts); without one each case prints `SKIPPED` (fails with
//! `COVGRID_REQUIRE_GPU=1`). Both integer paths run where the adapter has 64-bit integers.

mod common;

use covgrid::backend::Backend;
use covgrid::gpu::pipelines::IntPath;
use covgrid::gpu::{GpuBackend, Traffic};
use covgrid::grid::LatticePoint;
use covgrid::problem::FixedCellSums;
use covgrid::rng::SplitMix64;
use covgrid::scenario::Scenario;
use covgrid::shader_data::Params;

use common::{compare_owners, reference_owners, scenario, shared_gpu, skip};

fn case(n: u32) -> Scenario {
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.8, 0.6], [1.1, 1.2], [0.0, 1.3]]\nobstacles = [[[0.2, 0.2], [0.5, 0.2], [0.4, 0.5]]]\n[grid]\nresolution = 96\n[density]\nkind = \"gaussian\"\ncomponents = [{{ center = [0.3, 0.4], sigma = 0.25, weight = 2.0, velocity = [0.1, 0.0] }}]\n[vehicles]\ncount = {n}\nseed = 3\n"
    ))
}

/// Lattice positions of kinds whose bucket grids differ: the scenario's (spread), a tight
/// cluster, all at one point, and spread again with a third moved onto others.
fn lattices(s: &Scenario) -> Vec<Vec<LatticePoint>> {
    let grid = &s.problem.grid;
    let spread: Vec<LatticePoint> = s.positions.iter().map(|&p| grid.snap(p)).collect();
    let n = spread.len();
    let mut rng = SplitMix64::new(41);
    let centre = spread[0];
    let cluster: Vec<LatticePoint> = (0..n)
        .map(|_| {
            let d = |r: &mut SplitMix64| (r.next_u64() % 4001) as i32 - 2000;
            [centre[0] + d(&mut rng), centre[1] + d(&mut rng)]
        })
        .collect();
    let coincident = vec![centre; n];
    let mut crowded = spread.clone();
    for c in crowded.iter_mut().take(n / 3) {
        *c = spread[(rng.next_u64() % n as u64) as usize];
    }
    vec![spread, cluster, coincident, crowded]
}

/// The bytes one evaluation at `lattice` must upload: the constants and the positions
/// (the bucket grid is built on the device).
fn upload_bytes(lattice: &[LatticePoint]) -> u64 {
    (std::mem::size_of::<Params>() + 8 * lattice.len()) as u64
}

/// What one evaluation returned, bit for bit.
#[derive(Debug, PartialEq)]
enum Sums {
    Fixed(Vec<FixedCellSums>),
    /// Each vehicle's values as `f64` bits, and its cell count.
    Values(Vec<(Vec<u64>, u32)>),
}

/// One evaluation (the fixed sums, or the values converted on the device), with what it
/// moved.
fn evaluate(b: &mut GpuBackend, lattice: &[LatticePoint], values: bool) -> (Sums, Traffic) {
    let before = b.traffic();
    let sums = if values {
        let v = b
            .evaluate_values(lattice)
            .unwrap()
            .expect("the GPU converts");
        Sums::Values(
            v.iter()
                .map(|v| (v.values.iter().map(|x| x.to_bits()).collect(), v.cells))
                .collect(),
        )
    } else {
        Sums::Fixed(b.evaluate(lattice).unwrap())
    };
    (sums, b.traffic().since(&before))
}

#[test]
fn every_evaluation_is_one_upload_of_exactly_its_constants_and_positions() {
    let test = "every_evaluation_is_one_upload_of_exactly_its_constants_and_positions";
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => return skip(test, &e),
    };
    let mut paths = vec![IntPath::Emulated];
    if gpu.has_int64() {
        paths.push(IntPath::Native);
    }
    for n in [1u32, 300] {
        let s = case(n);
        let lattices = lattices(&s);
        for &path in &paths {
            let mut reused = GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n as usize, path)
                .unwrap_or_else(|e| panic!("{path:?}: {e}"));
            // Twice round the kinds, so each follows one with a grid of another size.
            for (k, lattice) in lattices.iter().chain(&lattices).enumerate() {
                let values = k % 2 == 1;
                let at = format!("{test}: {path:?}, {n} vehicles, lattice {k}");
                reused.set_time(0.1 * k as f64);
                let (got, t) = evaluate(&mut reused, lattice, values);
                assert_eq!(t.uploads, 1, "{at}: {t:?}");
                assert_eq!(t.bytes_uploaded, upload_bytes(lattice), "{at}: {t:?}");
                // One round trip: the read-back's map, which waits for the submission;
                // the upload buffer's own map completed in that wait.
                assert_eq!((t.submissions_waited, t.maps), (0, 1), "{at}: {t:?}");

                let mut fresh =
                    GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n as usize, path).unwrap();
                fresh.set_time(0.1 * k as f64);
                let (want, _) = evaluate(&mut fresh, lattice, values);
                assert_eq!(got, want, "{at}: the reused upload buffer changed the sums");
                compare_owners(
                    &reused.owners().unwrap(),
                    &reference_owners(&s.problem, lattice),
                    s.problem.grid.width as usize,
                )
                .unwrap_or_else(|e| panic!("{at}: {e}"));
            }
        }
    }
}

#[test]
fn traffic_since_subtracts_every_counter() {
    let later = Traffic {
        submissions_waited: 5,
        maps: 7,
        uploads: 3,
        bytes_uploaded: 1000,
        bytes_downloaded: 2000,
        batches: 9,
        overlapped: 6,
        discarded: 2,
    };
    let earlier = Traffic {
        submissions_waited: 2,
        maps: 3,
        uploads: 1,
        bytes_uploaded: 400,
        bytes_downloaded: 500,
        batches: 4,
        overlapped: 2,
        discarded: 1,
    };
    let d = later.since(&earlier);
    assert_eq!(
        d,
        Traffic {
            submissions_waited: 3,
            maps: 4,
            uploads: 2,
            bytes_uploaded: 600,
            bytes_downloaded: 1500,
            batches: 5,
            overlapped: 4,
            discarded: 1,
        }
    );
    assert_eq!(d.round_trips(), 7);
    assert_eq!(d + earlier, later);
}

/// The upload buffer on its own: parts that fill it exactly are taken, parts past its size
/// or of a length that is not a multiple of 4 are refused before anything is written, and
/// a fill that follows a fill with no map asked for in between (as after an error between a
/// fill and its read-back) maps the buffer itself and says that it waited, with the bytes
/// it was given arriving in the parts' buffers.
#[test]
fn the_upload_buffer_takes_what_fits_and_maps_itself_when_nobody_asked() {
    use covgrid::gpu::upload::Upload;
    let test = "the_upload_buffer_takes_what_fits_and_maps_itself_when_nobody_asked";
    let gpu = match shared_gpu() {
        Ok(gpu) => gpu,
        Err(e) => return skip(test, &e),
    };
    let device = &gpu.device;
    let target = |label| {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: 64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    };
    let (a, b) = (target("a"), target("b"));
    let mut upload = Upload::new(device, 32, std::time::Duration::from_secs(60));
    assert_eq!(upload.size(), 32);
    let encoder = || device.create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    let first: Vec<u8> = (0..16).collect();
    let second: Vec<u8> = (100..116).collect();

    let mut e = encoder();
    let fill = upload
        .fill(device, &mut e, &[(&a, &first), (&b, &second)])
        .expect("32 bytes fill a 32-byte buffer");
    assert_eq!((fill.bytes, fill.waited), (32, false), "mapped at creation");
    gpu.queue.submit(Some(e.finish()));

    for (parts, why) in [
        (
            vec![(&a, &first[..]), (&b, &second[..]), (&a, &first[..4])],
            "36 bytes",
        ),
        (vec![(&a, &first[..6])], "a 6-byte part"),
        (vec![(&a, &first[..4]), (&b, &second[..3])], "a 3-byte part"),
    ] {
        let err = upload
            .fill(device, &mut encoder(), &parts)
            .expect_err(why)
            .to_string();
        assert!(
            err.contains("does not fit the 32-byte upload buffer"),
            "{why}: {err}"
        );
    }

    // No map asked for since the first fill: this one must map and wait.
    let third: Vec<u8> = (200..216).collect();
    let mut e = encoder();
    let fill = upload
        .fill(device, &mut e, &[(&b, &third)])
        .expect("a fill after a fill maps the buffer");
    assert_eq!((fill.bytes, fill.waited), (16, true));
    let read = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("read"),
        size: 32,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    e.copy_buffer_to_buffer(&a, 0, &read, 0, Some(16));
    e.copy_buffer_to_buffer(&b, 0, &read, 16, Some(16));
    gpu.queue.submit(Some(e.finish()));
    let slice = read.slice(..);
    slice.map_async(wgpu::MapMode::Read, |r| r.expect("the read-back maps"));
    device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: Some(std::time::Duration::from_secs(60)),
        })
        .expect("the device finishes");
    let bytes = slice.get_mapped_range().expect("mapped").to_vec();
    assert_eq!(&bytes[..16], &first[..], "the first fill's part a");
    assert_eq!(
        &bytes[16..],
        &third[..],
        "the third fill's part b replaced the first's"
    );
}
