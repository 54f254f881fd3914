// status.wgsl: after the update stage, what the simulation loop's stop rules read of the
// slot, without the vehicles' positions and sums: the total cost and total mass of the
// evaluated state in world units, the largest step of the update, and a 128-bit hash of
// the lattice positions it moved to. Twin: backend::status (`Status::of`, `total`,
// `lattice_hash`), bit for bit.
//
// One workgroup of LANES (256) invocations. Lane l adds the vehicles of its chunk,
// [l·c, (l + 1)·c) with c = ceil(n / 256), in index order from 0 (each vehicle's cost
// `(value · f_scale) · area` and mass `value · area`, every product kept out of fused
// multiply-adds as in update.wgsl), takes the largest step's bits (steps are finite and
// not negative, so the bits order as the values) and the wrapping sums of the hash's two
// terms; then the lanes' partials are combined in workgroup memory in a tree: lane l takes
// lane l + w for w = 128, 64, …, 1. It writes 10 words: the cost, the mass, the largest
// step (f64 bits as (lo, hi)) and the hash's two u64 words. Needs SHADER_F64 and
// SHADER_INT64, as the update stage.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> constants: array<u32>;
@group(0) @binding(2) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(3) var<storage, read> values: array<u32>;
@group(0) @binding(4) var<storage, read> moved: array<u32>;
@group(0) @binding(5) var<storage, read_write> out: array<u32>;

// The f64 constants (pairs of words), in `gpu::update::status_constants` order.
const COST_SCALE: u32 = 0u;
const AREA: u32 = 1u;
// The word after the constants: always 0 (the contraction barrier's condition).
const BARRIER_WORD: u32 = 4u;

// Value slots (shader_data::sum).
const MASS: u32 = 0u;
const COST: u32 = 3u;

const LANES: u32 = 256u;

// The hash's keys (backend::status::KEYS).
const KEY_A: u64 = 0x243f6a8885a308d3lu;
const KEY_B: u64 = 0x13198a2e03707344lu;

var<workgroup> cost_part: array<u64, LANES>;
var<workgroup> mass_part: array<u64, LANES>;
var<workgroup> step_part: array<u64, LANES>;
var<workgroup> hash_a: array<u64, LANES>;
var<workgroup> hash_b: array<u64, LANES>;

// SplitMix64's finalizer (rng::finalize, the twin's mix).
fn mix(x: u64) -> u64 {
    var z = (x ^ (x >> 30u)) * 0xbf58476d1ce4e5b9lu;
    z = (z ^ (z >> 27u)) * 0x94d049bb133111eblu;
    return z ^ (z >> 31u);
}

fn write(k: u32, bits: u64) {
    out[2u * k] = u32(bits & 0xfffffffflu);
    out[2u * k + 1u] = u32(bits >> 32u);
}

@compute @workgroup_size(WORKGROUP_X, 1, 1)
fn status(@builtin(local_invocation_index) lane: u32) {
    let n = params.vehicle_count;
    let chunk = max((n + LANES - 1u) / LANES, 1u);
    let f_scale = constant(COST_SCALE);
    let area = constant(AREA);
    var cost = 0.0lf;
    var mass = 0.0lf;
    var step = 0lu;
    var a = 0lu;
    var b = 0lu;
    let end = min((lane + 1u) * chunk, n);
    for (var v = min(lane * chunk, n); v < end; v++) {
        cost = cost + unfused(unfused(value(v, COST), f_scale), area);
        mass = mass + unfused(value(v, MASS), area);
        step = max(step, u64(moved[4u * v + 2u]) | (u64(moved[4u * v + 3u]) << 32u));
        let p = positions[v];
        let point = u64(bitcast<u32>(p.x)) | (u64(bitcast<u32>(p.y)) << 32u);
        a = a + mix(mix(u64(v) ^ KEY_A) ^ point);
        b = b + mix(mix(u64(v) ^ KEY_B) ^ point);
    }
    cost_part[lane] = bitcast<u64>(cost);
    mass_part[lane] = bitcast<u64>(mass);
    step_part[lane] = step;
    hash_a[lane] = a;
    hash_b[lane] = b;
    workgroupBarrier();
    for (var w = LANES / 2u; w >= 1u; w = w / 2u) {
        if (lane < w) {
            cost_part[lane] = bitcast<u64>(bitcast<f64>(cost_part[lane]) + bitcast<f64>(cost_part[lane + w]));
            mass_part[lane] = bitcast<u64>(bitcast<f64>(mass_part[lane]) + bitcast<f64>(mass_part[lane + w]));
            step_part[lane] = max(step_part[lane], step_part[lane + w]);
            hash_a[lane] = hash_a[lane] + hash_a[lane + w];
            hash_b[lane] = hash_b[lane] + hash_b[lane + w];
        }
        workgroupBarrier();
    }
    if (lane == 0u) {
        write(0u, cost_part[0]);
        write(1u, mass_part[0]);
        write(2u, step_part[0]);
        write(3u, hash_a[0]);
        write(4u, hash_b[0]);
    }
}
