// native64.wgsl: the native 64-bit variants of two generated blocks, spliced by
// src/gpu/pipelines.rs (ShaderConfig::int64) in place of the emulated code that
// common.wgsl (wide_int) and reduce.wgsl (reduce_table) carry as written. Used where the
// device has SHADER_INT64 and SHADER_INT64_ATOMIC_ALL_OPS and COVGRID_GPU_INT64 is not 0.
// Every function has the emulated one's signature and gives the same bits; 64-bit values
// keep their vec2<u32>(lo, hi) form at the interfaces, so the stages that call them do
// not change. This file is not a stage: only the bodies between the markers are used.

// generated(wide_int)
// ---- 64-bit arithmetic, native u64/i64, on vec2<u32>(lo, hi) at the interfaces ----

fn wide(a: vec2<u32>) -> u64 {
    return (u64(a.y) << 32u) | u64(a.x);
}

fn narrow(a: u64) -> vec2<u32> {
    return vec2<u32>(u32(a & 0xfffffffflu), u32(a >> 32u));
}

// a * b as a 64-bit unsigned product.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    return narrow(u64(a) * u64(b));
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    return narrow(wide(a) + wide(b));
}

fn neg64(a: vec2<u32>) -> vec2<u32> {
    return narrow(~wide(a) + 1lu);
}

// Unsigned a < b.
fn less64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return wide(a) < wide(b);
}

// Signed (two's complement) a < b.
fn less_signed64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return bitcast<i64>(wide(a)) < bitcast<i64>(wide(b));
}

// a * b for |a|, |b| < 2^31, as 64-bit two's complement.
fn mul_signed(a: i32, b: i32) -> vec2<u32> {
    return narrow(bitcast<u64>(i64(a) * i64(b)));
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
            return narrow(u64(dx) * u64(dx) + u64(dy) * u64(dy));
        }
    }
}

// ---- 128-bit fixed point on vec2<u64>(lo, hi). Twin: src/fixed.rs ----

alias Fixed = vec2<u64>;

fn add128(a: Fixed, b: Fixed) -> Fixed {
    let lo = a.x + b.x;
    let carry = select(0lu, 1lu, lo < a.x);
    return Fixed(lo, a.y + b.y + carry);
}

fn neg128(a: Fixed) -> Fixed {
    let lo = ~a.x + 1lu;
    return Fixed(lo, ~a.y + select(0lu, 1lu, lo == 0lu));
}

// v * 2^fraction_bits truncated toward zero. Twin: fixed::to_fixed (bit for bit).
fn to_fixed(v: f32, fraction_bits: i32) -> Fixed {
    let bits = bitcast<u32>(v);
    let exponent = i32((bits >> 23u) & 0xffu);
    if (exponent == 0) {
        return Fixed(0lu, 0lu);
    }
    let shift = exponent - 150 + fraction_bits;
    var m = Fixed(0lu, 0lu);
    if (exponent == 255 || shift > 103) {
        m = Fixed(0xfffffffffffffffflu, 0x7ffffffffffffffflu);
    } else {
        let mantissa = u64((bits & 0x7fffffu) | 0x800000u);
        if (shift < 0) {
            let r = u32(-shift);
            if (r < 32u) {
                m.x = mantissa >> r;
            }
        } else if (shift < 64) {
            m.x = mantissa << u32(shift);
            if (shift > 0) {
                m.y = mantissa >> u32(64 - shift);
            }
        } else {
            m.y = mantissa << u32(shift - 64);
        }
    }
    if ((bits >> 31u) != 0u) {
        return neg128(m);
    }
    return m;
}

// Word k (0 = least significant) of a, as 32 bits.
fn fixed_word(a: Fixed, k: u32) -> u32 {
    return u32((a[k / 2u] >> (32u * (k % 2u))) & 0xfffffffflu);
}

// Whether a is zero.
fn fixed_is_zero(a: Fixed) -> bool {
    return (a.x | a.y) == 0lu;
}

// end generated(wide_int)

// generated(reduce_table)
// The table's sums: per slot, SUM_COUNT 128-bit sums as two u64 words (lo, hi).
var<workgroup> table_sums: array<atomic<u64>, TABLE_CAPACITY * SUM_COUNT * 2u>;

// Adds v to sum s of the table's slot: the low word, then the high word with the carry.
fn table_add(slot: u32, s: u32, v: Fixed) {
    let at = (slot * SUM_COUNT + s) * 2u;
    var carry = 0lu;
    if (v.x != 0lu) {
        let old = atomicAdd(&table_sums[at], v.x);
        carry = select(0lu, 1lu, old + v.x < old);
    }
    let hi = v.y + carry;
    if (hi != 0lu) {
        atomicAdd(&table_sums[at + 1u], hi);
    }
}

// Word k (0 = least significant, 32 bits) of sum s of the table's slot.
fn table_word(slot: u32, s: u32, k: u32) -> u32 {
    let w = atomicLoad(&table_sums[(slot * SUM_COUNT + s) * 2u + k / 2u]);
    return u32((w >> (32u * (k % 2u))) & 0xfffffffflu);
}
// end generated(reduce_table)
