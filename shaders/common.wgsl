// common.wgsl: declarations every stage shares. Prepended to each stage's source
// (see src/gpu/pipelines.rs). Structs: keep in sync with src/shader_data.rs.
//
// Core WGSL has no 64-bit integers and no float atomics, so this file carries, in the
// generated(wide_int) block:
// - exact 64-bit products and sums on vec2<u32> (lo, hi), for squared lattice distances
//   and cross products (twins: Rust's native i64/u64 in src/grid.rs, src/cpu/*.rs);
// - the 128-bit fixed-point format of src/fixed.rs as `Fixed`, vec4<u32> (little-endian
//   words).
// The block as written here emulates both on 32-bit words. Where the device has
// SHADER_INT64 and 64-bit atomics (and COVGRID_GPU_INT64 is not 0), gpu::pipelines
// replaces it by the native block of shaders/native64.wgsl: the same functions with the
// same signatures computed in u64/i64, and `Fixed` as vec2<u64> (lo, hi). Both give the
// same bits.
// - the norms' comparison keys (twin in src/metric.rs);
// - the density and cost kernels (twins in src/density.rs and src/cost.rs), with a
//   `generated(...)` block that src/gpu/pipelines.rs replaces by an expression's WGSL.
//
// The constants shared with Rust (cell markers, SUBCELL, TILE, STRIP, SUM_COUNT,
// ACCUMULATOR_WORDS, QUANTITY_OF_SUM, the METRIC_*, DENSITY_* and COST_* kind codes, and
// the stage's WORKGROUP_X, WORKGROUP_Y) are written from their Rust values into the
// prelude block (gpu::pipelines::prelude); they have no other definition.

// generated(prelude)
// end generated(prelude)

struct Params {
    width: u32,
    height: u32,
    vehicle_count: u32,
    tiles_x: u32,
    density_kind: u32,
    term_count: u32,
    cost_kind: u32,
    cost_a: f32,
    cell_size: f32,
    polygon_count: u32,
    time: f32,
    metric: u32,
    cost_b: f32,
    _pad: u32,
    origin: vec2<f32>,
    fraction_bits: vec4<i32>,
    limit_bits: vec4<i32>,
}

// The bucket grid's shape: written by buckets.wgsl, read by assign.wgsl.
struct BucketGrid {
    origin: vec2<i32>,
    size: i32,
    cols: u32,
    rows: u32,
    _pad: u32,
}

struct DensityTerm {
    offset: vec2<f32>,
    shape: f32,
    weight: f32,
    velocity: vec2<f32>,
    _pad: vec2<f32>,
}

struct Edge {
    a: vec2<i32>,
    b: vec2<i32>,
}

// Lattice coordinate of the centre of cell column (or row) i. Twin: Grid::centre_lattice.
fn centre_lattice(i: u32) -> i32 {
    return i32(i) * SUBCELL + SUBCELL / 2;
}

// generated(wide_int)
// ---- exact 64-bit arithmetic on vec2<u32>(lo, hi) ----

// a * b as a 64-bit unsigned product.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(lo, hi);
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    let carry = select(0u, 1u, lo < a.x);
    return vec2<u32>(lo, a.y + b.y + carry);
}

fn neg64(a: vec2<u32>) -> vec2<u32> {
    return add64(~a, vec2<u32>(1u, 0u));
}

// Unsigned a < b.
fn less64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y < b.y || (a.y == b.y && a.x < b.x);
}

// Signed (two's complement) a < b.
fn less_signed64(a: vec2<u32>, b: vec2<u32>) -> bool {
    let ha = bitcast<i32>(a.y);
    let hb = bitcast<i32>(b.y);
    return ha < hb || (ha == hb && a.x < b.x);
}

// a * b for |a|, |b| < 2^31, as 64-bit two's complement.
fn mul_signed(a: i32, b: i32) -> vec2<u32> {
    let m = mul_wide(u32(abs(a)), u32(abs(b)));
    if ((a < 0) != (b < 0)) {
        return neg64(m);
    }
    return m;
}

// ---- norms (twin: src/metric.rs) ----

// The norm's exact comparison key of absolute differences dx, dy (< 2^30): dx² + dy² for
// L2, dx + dy for L1, max(dx, dy) for L∞. Twin: LatticeNorm::key.
fn norm_key(metric: u32, dx: u32, dy: u32) -> vec2<u32> {
    switch metric {
        case METRIC_L1: {
            return vec2<u32>(dx + dy, 0u);
        }
        case METRIC_LINF: {
            return vec2<u32>(max(dx, dy), 0u);
        }
        default: {
            return add64(mul_wide(dx, dx), mul_wide(dy, dy));
        }
    }
}

// ---- 128-bit fixed point on vec4<u32>. Twin: src/fixed.rs ----

alias Fixed = vec4<u32>;

fn add128(a: Fixed, b: Fixed) -> Fixed {
    var r = vec4<u32>(0u);
    var carry = 0u;
    for (var k = 0u; k < 4u; k++) {
        let s = a[k] + b[k];
        let c1 = select(0u, 1u, s < a[k]);
        let s2 = s + carry;
        let c2 = select(0u, 1u, s2 < s);
        r[k] = s2;
        carry = c1 + c2;
    }
    return r;
}

fn neg128(a: Fixed) -> Fixed {
    return add128(~a, vec4<u32>(1u, 0u, 0u, 0u));
}

// v * 2^fraction_bits truncated toward zero. Twin: fixed::to_fixed (bit for bit).
fn to_fixed(v: f32, fraction_bits: i32) -> Fixed {
    let bits = bitcast<u32>(v);
    let exponent = i32((bits >> 23u) & 0xffu);
    if (exponent == 0) {
        return vec4<u32>(0u);
    }
    let shift = exponent - 150 + fraction_bits;
    var m = vec4<u32>(0u);
    if (exponent == 255 || shift > 103) {
        m = vec4<u32>(0xffffffffu, 0xffffffffu, 0xffffffffu, 0x7fffffffu);
    } else {
        let mantissa = (bits & 0x7fffffu) | 0x800000u;
        if (shift < 0) {
            let r = u32(-shift);
            if (r < 32u) {
                m.x = mantissa >> r;
            }
        } else {
            let word = u32(shift) / 32u;
            let bit = u32(shift) % 32u;
            m[word] = mantissa << bit;
            if (bit > 0u && word < 3u) {
                m[word + 1u] = mantissa >> (32u - bit);
            }
        }
    }
    if ((bits >> 31u) != 0u) {
        return neg128(m);
    }
    return m;
}

// Word k (0 = least significant) of a, as 32 bits.
fn fixed_word(a: Fixed, k: u32) -> u32 {
    return a[k];
}

// Whether a is zero.
fn fixed_is_zero(a: Fixed) -> bool {
    return all(a == vec4<u32>(0u));
}

// end generated(wide_int)

// The key between lattice points. Twin: metric::key.
fn dist_key(metric: u32, a: vec2<i32>, b: vec2<i32>) -> vec2<u32> {
    return norm_key(metric, u32(abs(a.x - b.x)), u32(abs(a.y - b.y)));
}

// (d, v) < (best_d, best_v) lexicographically: nearer, or as near with a lower index.
fn nearer(d: vec2<u32>, v: u32, best_d: vec2<u32>, best_v: u32) -> bool {
    return less64(d, best_d) || (all(d == best_d) && v < best_v);
}

// Whether v is finite and below 2^limit_bits in magnitude, on its exponent bits.
// Twin: fixed::fits.
fn value_fits(v: f32, limit_bits: i32) -> bool {
    return i32((bitcast<u32>(v) >> 23u) & 0xffu) < limit_bits + 127;
}

// ---- density (twin: density::density_at) ----

// ---- expressions (twin: src/expr/eval.rs) ----

// a^b as the expression language defines it. Twin: expr::pow.
fn expr_pow(a: f32, b: f32) -> f32 {
    if (a > 0.0) {
        return pow(a, b);
    }
    if (a == 0.0) {
        if (b > 0.0) {
            return 0.0;
        }
        if (b == 0.0) {
            return 1.0;
        }
        return 1.0 / a;
    }
    return sqrt(a);
}

// ---- cost (twin: cost::cost_kernel) ----

// (f(x), f'(x)) of an expression cost at world distance x. Replaced at pipeline creation
// by the cost's tape (src/expr/wgsl.rs, spliced by gpu::pipelines); this stand-in is x².
// generated(cost_expr)
fn cost_expr(x: f32) -> vec2<f32> {
    return vec2<f32>(x * x, 2.0 * x);
}
// end generated(cost_expr)

// 1 - exp(-x) without cancellation. Twin: cost::one_minus_exp_neg.
fn one_minus_exp_neg(x: f32) -> f32 {
    if (x < 0.5) {
        var t = 1.0;
        for (var k = 9; k >= 2; k--) {
            t = 1.0 - x / f32(k) * t;
        }
        return x * t;
    }
    return 1.0 - exp(-x);
}

// (k_f, k_g) for squared distance d2 in cell units². Twin: cost::cost_kernel.
// b scales d2 for the power kernel (a power of two, so exactly).
fn cost_kernel(kind: u32, a: f32, b: f32, d2: f32) -> vec2<f32> {
    if (d2 <= 0.0) {
        if (kind == COST_EXPRESSION) {
            return vec2<f32>(cost_expr(0.0).x, 0.0);
        }
        return vec2<f32>(0.0, 0.0);
    }
    switch kind {
        case COST_DISTANCE: {
            let d = sqrt(d2);
            return vec2<f32>(d, 1.0 / d);
        }
        case COST_EXPONENTIAL: {
            let d = sqrt(d2);
            return vec2<f32>(one_minus_exp_neg(a * d), a * exp(-a * d) / d);
        }
        case COST_POWER: {
            let u2 = d2 * b;
            return vec2<f32>(pow(u2, 0.5 * a), a * pow(u2, 0.5 * a - 1.0) * b);
        }
        case COST_EXPRESSION: {
            let d = sqrt(d2);
            let f = cost_expr(d * a);
            return vec2<f32>(f.x, f.y / d);
        }
        default: {
            return vec2<f32>(d2, 2.0);
        }
    }
}
