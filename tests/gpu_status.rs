//! The status stage on the device (shaders/status.wgsl, `backend::status`): in every slot
//! of a batch the device's total cost, total mass, largest step and 128-bit hash of the
//! positions moved to are the bits the CPU's `Status::of` gives from the slot's sums
//! (read back in full) and the CPU's own update of them, on both integer paths, for the
//! laws the device updates and for more vehicles than the stage has lanes (chunks of more
//! than one). A status-only batch gives the same statuses and the same positions to go on
//! from. The comparison is shown to catch a changed bit and a slot's status taken for
//! another's. The stage validates with naga's `f64` capability. Needs a GPU adapter with
//! `f64` (lavapipe has it); without one each case prints `SKIPPED` (fails with
//! `COVGRID_REQUIRE_GPU=1`).

mod common;

use covgrid::backend::interface::Status;
use covgrid::backend::{CellIntegrals, DeviceLaw};
use covgrid::gpu::pipelines::STATUS;
use covgrid::gpu::GpuBackend;
use covgrid::grid::LatticePoint;
use covgrid::scenario::Scenario;
use covgrid::simulation;

use common::trace::{case, law_cases, paths};
use common::{update_gpu, validate_stage};

#[test]
fn the_status_stage_validates_with_f64_and_only_with_it() {
    use naga::valid::Capabilities as C;
    validate_stage(&STATUS, C::FLOAT64 | C::SHADER_INT64).unwrap();
    assert!(
        validate_stage(&STATUS, C::SHADER_INT64).is_err(),
        "validated without f64"
    );
}

fn device_law(s: &Scenario) -> DeviceLaw {
    simulation::device_law(&s.file.control).expect("a device law")
}

/// One batch of `slots` from `s`'s start: each slot's device status and the CPU's status
/// of the same slot (from its sums in full and the CPU's update of them), and the batch's
/// statuses and next positions when no slot is asked for in full.
struct Batch {
    device: Vec<Status>,
    cpu: Vec<Status>,
    bare: Vec<Status>,
    next: Vec<LatticePoint>,
    bare_next: Vec<LatticePoint>,
}

fn batch(b: &mut GpuBackend, s: &Scenario, slots: u32) -> Batch {
    let grid = s.problem.grid;
    let lattice: Vec<LatticePoint> = s.positions.iter().map(|&p| grid.snap(p)).collect();
    let law = device_law(s);
    let full = vec![true; slots as usize];
    let batch = simulation::evaluate_batch(s, b, &lattice, (0, slots), law, &full).unwrap();
    let mut device = Vec::new();
    let mut cpu = Vec::new();
    for slot in batch.slots {
        let slot = slot.unwrap();
        let (at, sums): (Vec<LatticePoint>, Vec<CellIntegrals>) = slot.full.unwrap();
        let world: Vec<_> = at.iter().map(|&l| grid.to_world(l)).collect();
        let (next, max_step) = simulation::update(s, &world, &sums);
        let next: Vec<LatticePoint> = next.iter().map(|&p| grid.snap(p)).collect();
        device.push(slot.status);
        cpu.push(Status::of(&sums, &next, max_step));
    }
    let none = vec![false; slots as usize];
    let bare = simulation::evaluate_batch(s, b, &lattice, (0, slots), law, &none).unwrap();
    Batch {
        device,
        cpu,
        bare: bare.slots.into_iter().map(|r| r.unwrap().status).collect(),
        next: batch.next,
        bare_next: bare.next,
    }
}

/// The first slot whose statuses differ, as a message.
fn first_difference(a: &[Status], b: &[Status]) -> Option<String> {
    if a.len() != b.len() {
        return Some(format!("{} slots against {}", a.len(), b.len()));
    }
    (0..a.len())
        .find(|&j| !a[j].same_bits(&b[j]))
        .map(|j| format!("slot {j}: {:?} against {:?}", a[j], b[j]))
}

#[test]
fn the_device_status_is_the_cpus_bit_for_bit() {
    let test = "the_device_status_is_the_cpus_bit_for_bit";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    // 40 vehicles (one per lane) and 600 (chunks of 3 per lane).
    for n in [40, 600] {
        for (control, density, cost) in law_cases(10) {
            let s = case(&control, density, cost, n);
            for path in paths(&gpu) {
                let mut b =
                    GpuBackend::with_gpu_path(gpu.clone(), &s.problem, n as usize, path).unwrap();
                let r = batch(&mut b, &s, 10);
                if let Some(d) = first_difference(&r.device, &r.cpu) {
                    panic!("{test} ({path:?}, {n} vehicles, {control}): {d}");
                }
                if let Some(d) = first_difference(&r.bare, &r.device) {
                    panic!("{test} ({path:?}, {n}): status only against in full: {d}");
                }
                assert_eq!(r.bare_next, r.next, "{test} ({path:?}, {n})");
                // The vehicles moved: the hashes and costs change from slot to slot.
                assert!(r.device.iter().any(|s| s.max_step > 0.0), "{test}");
                assert_ne!(r.device[0].hash, r.device[1].hash, "{test}");
            }
        }
    }
}

#[test]
fn the_status_comparison_sees_a_changed_bit_and_a_shifted_slot() {
    let test = "the_status_comparison_sees_a_changed_bit_and_a_shifted_slot";
    let Some(gpu) = update_gpu(test) else {
        return;
    };
    let (control, density, cost) = &law_cases(6)[0];
    let s = case(control, density, cost, 30);
    let mut b = GpuBackend::with_gpu(gpu, &s.problem, 30).unwrap();
    let r = batch(&mut b, &s, 6);
    assert_eq!(first_difference(&r.device, &r.cpu), None, "{test}");
    let flips: [fn(&mut Status); 5] = [
        |s| s.cost = f64::from_bits(s.cost.to_bits() ^ 1),
        |s| s.mass = f64::from_bits(s.mass.to_bits() ^ 1),
        |s| s.max_step = f64::from_bits(s.max_step.to_bits() ^ 1),
        |s| s.hash[0] ^= 1 << 40,
        |s| s.hash[1] ^= 1,
    ];
    for (k, flip) in flips.iter().enumerate() {
        let mut wrong = r.cpu.clone();
        flip(&mut wrong[3]);
        assert!(
            first_difference(&r.device, &wrong).is_some(),
            "{test}: change {k}"
        );
    }
    // Each slot's status taken for the one before it.
    let shifted: Vec<Status> = r.cpu[1..].iter().chain(&r.cpu[5..]).copied().collect();
    assert!(first_difference(&r.device, &shifted).is_some(), "{test}");
}
