// reduce.wgsl: stage 3, per-vehicle exact fixed-point sums of mass, first moments, cost
// and gradient. Twin: src/cpu/reduce.rs. Each invocation walks a strip of STRIP cells of
// one row, sums runs of one owner in registers (128-bit, exact) and flushes a run to the
// owner's accumulator with 32-bit atomics and explicit carries, so the totals are the
// same bits whatever the order of the flushes. Two status words follow the accumulators:
// a cell whose density is negative or not finite raises the first to `cells - index`, a
// cell with a value out of its quantity's range (fixed::Scale), not finite, or a negative
// cost raises the second, so each maximum names the lowest such cell.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(2) var<storage, read> density_terms: array<DensityTerm>;
@group(0) @binding(3) var<storage, read> owners: array<u32>;
@group(0) @binding(4) var<storage, read_write> accumulators: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> density_samples: array<f32>;

// From the prelude: STRIP; SUM_COUNT; QUANTITY_OF_SUM, the fixed::Quantity of each sum
// (mass, moments, cost, gradient); ACCUMULATOR_WORDS, the u32 words per vehicle
// (shader_data::Accumulator: SUM_COUNT sums of 4 words, then the cell count).

// φ(x, y, t) of an expression density, already divided by its bound. Replaced at pipeline
// creation by the density's tape (src/expr/wgsl.rs, spliced by gpu::pipelines).
// generated(density_expr)
fn density_expr(x: f32, y: f32, t: f32) -> f32 {
    return 1.0;
}
// end generated(density_expr)

// The image's shape: texels along x and y, and texels per cell. Replaced at pipeline
// creation from density::DensityImage.
// generated(density_image_shape)
const IMAGE_COLS: u32 = 1u;
const IMAGE_ROWS: u32 = 1u;
const IMAGE_SCALE: vec2<f32> = vec2<f32>(1.0, 1.0);
// end generated(density_image_shape)

fn texel(c: u32, r: u32) -> f32 {
    return density_samples[r * IMAGE_COLS + c];
}

// Bilinear image value at the centre of cell (i, j), clamped to the edge texels.
// Twin: density::density_image and DensityImage::bilinear.
fn density_image(i: u32, j: u32) -> f32 {
    let s0 = (f32(i) + 0.5) * IMAGE_SCALE.x - 0.5;
    let r0 = f32(IMAGE_ROWS) - (f32(j) + 0.5) * IMAGE_SCALE.y - 0.5;
    let s = min(max(s0, 0.0), f32(IMAGE_COLS - 1u));
    let r = min(max(r0, 0.0), f32(IMAGE_ROWS - 1u));
    let c0 = u32(floor(s));
    let q0 = u32(floor(r));
    let c1 = min(c0 + 1u, IMAGE_COLS - 1u);
    let q1 = min(q0 + 1u, IMAGE_ROWS - 1u);
    let fs = s - f32(c0);
    let fr = r - f32(q0);
    let top = texel(c0, q0) + (texel(c1, q0) - texel(c0, q0)) * fs;
    let bottom = texel(c0, q1) + (texel(c1, q1) - texel(c0, q1)) * fs;
    return top + (bottom - top) * fr;
}

// Packed density at the centre of cell (i, j) at params.time. Twin: density::density_at.
fn density_at(i: u32, j: u32) -> f32 {
    let cx = (f32(i) + 0.5) * params.cell_size;
    let cy = (f32(j) + 0.5) * params.cell_size;
    switch params.density_kind {
        case DENSITY_GAUSSIAN: {
            var sum = 0.0;
            for (var k = 0u; k < params.term_count; k++) {
                let t = density_terms[k];
                let dx = cx + t.offset.x - t.velocity.x * params.time;
                let dy = cy + t.offset.y - t.velocity.y * params.time;
                sum += t.weight * exp(-(dx * dx + dy * dy) * t.shape);
            }
            return sum;
        }
        case DENSITY_EXPONENTIAL: {
            let t = density_terms[0];
            let dx = cx + t.offset.x;
            let dy = cy + t.offset.y;
            return t.weight * exp(-t.shape * sqrt(dx * dx + dy * dy));
        }
        case DENSITY_EXPRESSION: {
            return density_expr(cx + params.origin.x, cy + params.origin.y, params.time);
        }
        case DENSITY_IMAGE: {
            return density_image(i, j);
        }
        default: {
            return 1.0;
        }
    }
}

// Negative (below -0) or not finite, decided on the bits (shaders may assume floats are
// finite). Twin: density::density_is_bad.
fn density_is_bad(w: f32) -> bool {
    let bits = bitcast<u32>(w);
    return (bits & 0x7f800000u) == 0x7f800000u || value_is_negative(w);
}

// Below -0 (NaN with the sign bit too). Twin: reduce::is_negative.
fn value_is_negative(v: f32) -> bool {
    return bitcast<u32>(v) > 0x80000000u;
}

// The gradient direction for L1 (sign per component) and L∞ (the larger component, half
// each on a tie) from the exact lattice offset. Twin: reduce::direction.
fn direction(dx: i32, dy: i32) -> vec2<f32> {
    let s = vec2<f32>(f32(sign(dx)), f32(sign(dy)));
    if (params.metric == METRIC_L1) {
        return s;
    }
    let ax = abs(dx);
    let ay = abs(dy);
    if (ax > ay) {
        return vec2<f32>(s.x, 0.0);
    }
    if (ay > ax) {
        return vec2<f32>(0.0, s.y);
    }
    return 0.5 * s;
}

// The summed values of cell (i, j) owned by the vehicle at p, in the order of
// shader_data::sum. Twin: reduce::cell_values.
fn cell_values(p: vec2<i32>, i: u32, j: u32) -> array<f32, 6> {
    let dx = centre_lattice(i) - p.x;
    let dy = centre_lattice(j) - p.y;
    let ox = f32(dx) / f32(SUBCELL);
    let oy = f32(dy) / f32(SUBCELL);
    let w = density_at(i, j);
    if (params.metric != METRIC_L1 && params.metric != METRIC_LINF) {
        let k = cost_kernel(params.cost_kind, params.cost_a, params.cost_b, ox * ox + oy * oy);
        let wg = w * k.y;
        return array<f32, 6>(w, w * ox, w * oy, w * k.x, wg * ox, wg * oy);
    }
    // L1 and L∞: the exact lattice distance, in cell units; f'(d) = G * k_g * d_c.
    let ax = u32(abs(dx));
    let ay = u32(abs(dy));
    let lattice = select(max(ax, ay), ax + ay, params.metric == METRIC_L1);
    let d = f32(lattice) / f32(SUBCELL);
    let k = cost_kernel(params.cost_kind, params.cost_a, params.cost_b, d * d);
    let wg = w * (k.y * d);
    let u = direction(dx, dy);
    return array<f32, 6>(w, w * ox, w * oy, w * k.x, wg * u.x, wg * u.y);
}

// Adds v to the 128-bit sum at word `base`, carrying between words. Twin: AtomicFixed::add.
fn atomic_add_128(base: u32, v: vec4<u32>) {
    var carry = 0u;
    for (var k = 0u; k < 4u; k++) {
        let add = v[k] + carry;
        carry = select(0u, 1u, add < carry);
        if (add != 0u) {
            let old = atomicAdd(&accumulators[base + k], add);
            if (old + add < old) {
                carry += 1u;
            }
        }
    }
}

struct Run {
    owner: u32,
    cells: u32,
    sums: array<vec4<u32>, 6>,
}

fn flush(run: ptr<function, Run>) {
    if ((*run).cells == 0u) {
        return;
    }
    let base = (*run).owner * ACCUMULATOR_WORDS;
    for (var s = 0u; s < SUM_COUNT; s++) {
        atomic_add_128(base + 4u * s, (*run).sums[s]);
        (*run).sums[s] = vec4<u32>(0u);
    }
    atomicAdd(&accumulators[base + 4u * SUM_COUNT], (*run).cells);
    (*run).cells = 0u;
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y, 1)
fn reduce(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.y;
    let start = id.x * STRIP;
    if (j >= params.height || start >= params.width) {
        return;
    }
    var run: Run;
    run.owner = OUTSIDE;
    run.cells = 0u;
    for (var s = 0u; s < SUM_COUNT; s++) {
        run.sums[s] = vec4<u32>(0u);
    }
    for (var i = start; i < min(start + STRIP, params.width); i++) {
        let owner = owners[j * params.width + i];
        if (owner >= params.vehicle_count) {
            continue;
        }
        if (owner != run.owner) {
            flush(&run);
            run.owner = owner;
        }
        var values = cell_values(positions[owner], i, j);
        let cells = params.width * params.height;
        let status = params.vehicle_count * ACCUMULATOR_WORDS;
        if (density_is_bad(values[0])) {
            atomicMax(&accumulators[status], cells - (j * params.width + i));
        }
        var fits = !value_is_negative(values[3]);
        for (var s = 0u; s < SUM_COUNT; s++) {
            let q = QUANTITY_OF_SUM[s];
            fits = fits && value_fits(values[s], params.limit_bits[q]);
            run.sums[s] = add128(run.sums[s], to_fixed(values[s], params.fraction_bits[q]));
        }
        if (!fits) {
            atomicMax(&accumulators[status + 1u], cells - (j * params.width + i));
        }
        run.cells += 1u;
    }
    flush(&run);
}
