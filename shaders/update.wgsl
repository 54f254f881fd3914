// update.wgsl: the control law's update of each vehicle on the device, in f64, operation
// by operation as the CPU makes it, so that the new lattice positions and step lengths
// are the same bits. Twin: simulation::update (plain Lloyd or gradient law, no formation,
// no speed limit), through Problem::integrals_of (centroid `p + (h·m)/M`, gradient
// `(−g)·k`), control::next_position (`p + gain·(C − p)` or `p − dt·∇H`, kept at p when not
// finite), simulation::step (`p + 1·(t − p)`), Grid::snap (`(t − o)/u` rounded half away
// from zero, NaN to 0, clamped to the grid's box) and Grid::to_world (`o + l·u`), and the
// step `sqrt(dx·dx + dy·dy)` (glam's `length`). The vehicle's position p is its lattice
// point in world units, as every iteration after the first has it.
//
// Exactness: every product that feeds a sum goes through `unfused`, a select on a word
// that is always zero, so a compiler cannot contract it into a fused multiply-add (naga
// emits no NoContraction). Each division is corrected to the correctly rounded quotient
// with its exact residual `fma(−q, b, a)` (`divide`), and each square root likewise
// (`square_root`); both assume a fused f64 fma (Vulkan promises neither a correctly
// rounded f64 division or square root nor a fused fma). Needs SHADER_F64 and SHADER_INT64 (f64 values are assembled from u32 words
// with u64 bitcasts). One invocation per vehicle; it writes 4 words: the new lattice x
// and y, and the step's f64 bits as (lo, hi); and the new lattice point over the
// vehicle's position, which the next iteration of a batch reads (gpu::batch).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> constants: array<u32>;
@group(0) @binding(2) var<storage, read_write> positions: array<vec2<i32>>;
@group(0) @binding(3) var<storage, read> values: array<u32>;
@group(0) @binding(4) var<storage, read_write> moved: array<u32>;

// The f64 constants (pairs of words), in `gpu::update::Constants` order.
const ORIGIN_X: u32 = 0u;
const ORIGIN_Y: u32 = 1u;
const UNIT: u32 = 2u;
const CELL: u32 = 3u;
const GAIN: u32 = 4u;
const DT: u32 = 5u;
const GRADIENT_SCALE: u32 = 6u;
const EXTENT_X: u32 = 7u;
const EXTENT_Y: u32 = 8u;
const LAW: u32 = 9u;
// The word after the constants: always 0 (the contraction barrier's condition).
const BARRIER_WORD: u32 = 20u;

// Value slots (shader_data::sum).
const MASS: u32 = 0u;
const MOMENT_X: u32 = 1u;
const MOMENT_Y: u32 = 2u;
const GRAD_X: u32 = 4u;
const GRAD_Y: u32 = 5u;

fn is_finite(x: f64) -> bool {
    let bits = bitcast<u64>(x);
    return (bits & 0x7ff0000000000000lu) != 0x7ff0000000000000lu;
}

// The next f64 towards +∞ (up) or −∞ (down) from a finite x.
fn step_bits(x: f64, up: bool) -> f64 {
    let bits = bitcast<u64>(x);
    if (x == 0.0lf) {
        let tiny = bitcast<f64>(1lu);
        return select(-tiny, tiny, up);
    }
    let away = (x > 0.0lf) == up;
    return bitcast<f64>(select(bits - 1lu, bits + 1lu, away));
}

fn is_even(x: f64) -> bool {
    return (bitcast<u64>(x) & 1lu) == 0lu;
}

// a / b correctly rounded (ties to even): the device's quotient moved to a neighbour
// while that one's exact residual |a − q·b| is smaller.
fn divide(a: f64, b: f64) -> f64 {
    var q = a / b;
    if (!is_finite(q) || !is_finite(a) || !is_finite(b) || b == 0.0lf) {
        return q;
    }
    for (var k = 0; k < 4; k++) {
        let r = abs(fma(-q, b, a));
        let up = step_bits(q, true);
        let down = step_bits(q, false);
        let ru = abs(fma(-up, b, a));
        let rd = abs(fma(-down, b, a));
        if (ru < r || (ru == r && is_even(up) && !is_even(q))) {
            q = up;
        } else if (rd < r || (rd == r && is_even(down) && !is_even(q))) {
            q = down;
        } else {
            break;
        }
    }
    return q;
}

// sqrt(x) correctly rounded: the device's root moved to a neighbour while x lies beyond
// the midpoint between them. With e = x − s² (exact by fma) and u the gap to the next f64
// up (d down), x > (s + u/2)² exactly when e > s·u, and x < (s − d/2)² exactly when
// e ≤ −s·d: e, s·u and s·d are multiples of the square of the gap, and x never equals a
// midpoint's square.
fn square_root(x: f64) -> f64 {
    var s = sqrt(x);
    if (!(x > 0.0lf) || !is_finite(x) || !is_finite(s)) {
        return s;
    }
    for (var k = 0; k < 4; k++) {
        let e = fma(-s, s, x);
        let up = step_bits(s, true);
        let down = step_bits(s, false);
        if (e > s * (up - s)) {
            s = up;
        } else if (e <= -(s * (s - down))) {
            s = down;
        } else {
            break;
        }
    }
    return s;
}

// x rounded toward zero, from its bits: the mantissa's bits below the binary point
// cleared. Not the built-in `trunc`, which lavapipe (Mesa 22.3) returns unchanged for an
// f64 of magnitude 2^23 or more (an f32 threshold): a lattice coordinate beyond that, on
// grids of 128 cells or more, rounded as if it were already whole.
fn truncate(x: f64) -> f64 {
    let bits = bitcast<u64>(x);
    let exponent = i32((bits >> 52u) & 0x7fflu) - 1023;
    if (exponent < 0) {
        return bitcast<f64>(bits & 0x8000000000000000lu);
    }
    if (exponent >= 52) {
        return x;
    }
    let fraction = (1lu << u32(52 - exponent)) - 1lu;
    return bitcast<f64>(bits & ~fraction);
}

// Rust's f64::round: half away from zero.
fn round_half_away(x: f64) -> f64 {
    let t = truncate(x);
    if (abs(x - t) >= 0.5lf) {
        return t + select(-1.0lf, 1.0lf, x > 0.0lf);
    }
    return t;
}

// Grid::snap along one axis.
fn snap(world: f64, origin: f64, extent: f64) -> i32 {
    let l = divide(world - origin, constant(UNIT));
    if (l != l) {
        return 0;
    }
    return i32(clamp(round_half_away(l), 0.0lf, extent));
}

// Grid::to_world along one axis.
fn to_world(l: i32, origin: f64) -> f64 {
    return origin + unfused(f64(l), constant(UNIT));
}

@compute @workgroup_size(WORKGROUP_X, 1, 1)
fn update(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vehicle_count) {
        return;
    }
    let ox = constant(ORIGIN_X);
    let oy = constant(ORIGIN_Y);
    let lattice = positions[v];
    let px = to_world(lattice.x, ox);
    let py = to_world(lattice.y, oy);
    var nx: f64;
    var ny: f64;
    if (constant(LAW) == 0.0lf) {
        // Lloyd: the centroid p + (h·m)/M, or p without mass.
        let mass = value(v, MASS);
        var cx = px;
        var cy = py;
        if (mass > 0.0lf) {
            let h = constant(CELL);
            cx = px + divide(h * value(v, MOMENT_X), mass);
            cy = py + divide(h * value(v, MOMENT_Y), mass);
        }
        let gain = constant(GAIN);
        nx = px + unfused(gain, cx - px);
        ny = py + unfused(gain, cy - py);
    } else {
        // Gradient: ∇H = (−g)·k, then p − dt·∇H.
        let k = constant(GRADIENT_SCALE);
        let dt = constant(DT);
        nx = px - unfused(dt, (-value(v, GRAD_X)) * k);
        ny = py - unfused(dt, (-value(v, GRAD_Y)) * k);
    }
    if (!is_finite(nx) || !is_finite(ny)) {
        nx = px;
        ny = py;
    }
    // simulation::step with ω = 1: p + 1·(t − p).
    let tx = px + (nx - px);
    let ty = py + (ny - py);
    let qx = snap(tx, ox, constant(EXTENT_X));
    let qy = snap(ty, oy, constant(EXTENT_Y));
    let dx = to_world(qx, ox) - px;
    let dy = to_world(qy, oy) - py;
    let length = square_root(unfused(dx, dx) + unfused(dy, dy));
    let bits = bitcast<u64>(length);
    moved[4u * v] = bitcast<u32>(qx);
    moved[4u * v + 1u] = bitcast<u32>(qy);
    moved[4u * v + 2u] = u32(bits & 0xfffffffflu);
    moved[4u * v + 3u] = u32(bits >> 32u);
    // In place: this invocation alone reads and writes vehicle v's point, so the next
    // iteration of a batch finds its positions where the bucket, assign and reduce
    // passes read them.
    positions[v] = vec2<i32>(qx, qy);
}
