// f64_words.wgsl: the helpers of the stages that compute in f64 (update.wgsl, status.wgsl),
// placed between common.wgsl and the stage (gpu::pipelines::F64_WORDS). The stage declares
// `constants` and `values` (array<u32>: f64 values as (lo, hi) word pairs) and BARRIER_WORD,
// the index of a word of `constants` that is always 0; VALUE_WORDS is the prelude's. Needs
// SHADER_F64 and SHADER_INT64 (the words are joined with a u64 bitcast).

fn to_f64(lo: u32, hi: u32) -> f64 {
    return bitcast<f64>(u64(lo) | (u64(hi) << 32u));
}

// The k-th f64 constant.
fn constant(k: u32) -> f64 {
    return to_f64(constants[2u * k], constants[2u * k + 1u]);
}

// Vehicle v's sum in value slot s (shader_data::sum).
fn value(v: u32, s: u32) -> f64 {
    let at = v * VALUE_WORDS + 2u * s;
    return to_f64(values[at], values[at + 1u]);
}

// a·b, rounded on its own: never fused with the sum it feeds. The select on a word that is
// always zero hides the product from a compiler's contraction (naga emits no NoContraction).
fn unfused(a: f64, b: f64) -> f64 {
    let p = a * b;
    return select(p, a, constants[BARRIER_WORD] != 0u);
}
