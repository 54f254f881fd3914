// convert.wgsl: stage 4, each vehicle's 128-bit fixed-point sums as the f64 values the
// control law takes: sum * 2^-fraction_bits rounded to nearest, ties to even, as IEEE
// binary64 bit patterns assembled with 32-bit integer operations. Twin: fixed::to_f64
// (`(sum as i128) as f64 * 2^-fraction_bits`, bit for bit: the scaling by a power of two is
// exact because every nonzero sum is at least 2^-fraction_bits, far above f64's
// subnormals). One invocation per vehicle; it writes VALUE_WORDS words: SUM_COUNT f64
// values as (lo, hi) u32 pairs, then the cell count, so that 52 bytes per vehicle come back
// instead of the accumulator's 100.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> accumulators: array<u32>;
@group(0) @binding(2) var<storage, read_write> values: array<u32>;

// From the prelude: SUM_COUNT, ACCUMULATOR_WORDS, QUANTITY_OF_SUM, VALUE_WORDS.

// x >> s for s < 128, on little-endian words.
fn shr128(x: vec4<u32>, s: u32) -> vec4<u32> {
    let w = s / 32u;
    let b = s % 32u;
    var r = vec4<u32>(0u);
    for (var k = 0u; k < 4u; k++) {
        let src = k + w;
        if (src < 4u) {
            var v = x[src] >> b;
            if (b > 0u && src + 1u < 4u) {
                v |= x[src + 1u] << (32u - b);
            }
            r[k] = v;
        }
    }
    return r;
}

// Whether any of the lowest `s` bits of x is set (s <= 128).
fn any_below(x: vec4<u32>, s: u32) -> bool {
    var found = false;
    for (var k = 0u; k < 4u; k++) {
        let start = 32u * k;
        if (s >= start + 32u) {
            found = found || x[k] != 0u;
        } else if (s > start) {
            found = found || (x[k] & ((1u << (s - start)) - 1u)) != 0u;
        }
    }
    return found;
}

// The f64 bits (lo, hi) of the two's-complement 128-bit `sum` times 2^-fraction_bits.
fn fixed_to_f64(sum: vec4<u32>, fraction_bits: i32) -> vec2<u32> {
    let negative = (sum.w >> 31u) != 0u;
    var x = sum;
    if (negative) {
        // |sum|; -2^127 stays 2^127 as an unsigned magnitude.
        var carry = 1u;
        for (var k = 0u; k < 4u; k++) {
            let v = ~sum[k] + carry;
            carry = select(0u, 1u, carry == 1u && v == 0u);
            x[k] = v;
        }
    }
    var top = 3;
    while (top >= 0 && x[top] == 0u) {
        top--;
    }
    if (top < 0) {
        return vec2<u32>(0u, 0u);
    }
    // p: the position of the highest set bit.
    var p = 32u * u32(top) + 31u - countLeadingZeros(x[top]);
    var m = vec2<u32>(0u, 0u);
    if (p <= 52u) {
        // Exact: x << (52 - p), at most 53 bits.
        let t = 52u - p;
        if (t >= 32u) {
            m = vec2<u32>(0u, x.x << (t - 32u));
        } else if (t > 0u) {
            m = vec2<u32>(x.x << t, (x.y << t) | (x.x >> (32u - t)));
        } else {
            m = vec2<u32>(x.x, x.y);
        }
    } else {
        let s = p - 52u;
        let kept = shr128(x, s);
        m = vec2<u32>(kept.x, kept.y);
        let round = (shr128(x, s - 1u).x & 1u) != 0u;
        let sticky = any_below(x, s - 1u);
        if (round && (sticky || (m.x & 1u) != 0u)) {
            m.x += 1u;
            if (m.x == 0u) {
                m.y += 1u;
            }
            if (m.y == 0x200000u) {
                m = vec2<u32>(0u, 0x100000u);
                p += 1u;
            }
        }
    }
    let exponent = i32(p) - fraction_bits + 1023;
    let sign = select(0u, 0x80000000u, negative);
    return vec2<u32>(m.x, sign | (u32(exponent) << 20u) | (m.y & 0xfffffu));
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y, 1)
fn convert(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= params.vehicle_count) {
        return;
    }
    let base = v * ACCUMULATOR_WORDS;
    let out = v * VALUE_WORDS;
    for (var s = 0u; s < SUM_COUNT; s++) {
        let at = base + 4u * s;
        let sum = vec4<u32>(
            accumulators[at],
            accumulators[at + 1u],
            accumulators[at + 2u],
            accumulators[at + 3u]
        );
        let bits = fixed_to_f64(sum, params.fraction_bits[QUANTITY_OF_SUM[s]]);
        values[out + 2u * s] = bits.x;
        values[out + 2u * s + 1u] = bits.y;
    }
    values[out + 2u * SUM_COUNT] = accumulators[base + 4u * SUM_COUNT];
}
