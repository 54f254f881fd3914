// reduce.wgsl: stage 3, per-vehicle exact fixed-point sums of mass, first moments, cost
// and gradient. Twin: src/cpu/reduce.rs.
//
// One workgroup covers a tile of WORKGROUP_X × STRIP by WORKGROUP_Y cells; each lane
// walks a strip of STRIP cells of one row and sums runs of one owner in registers
// (128-bit `Fixed`, exact). A run that ends goes into the workgroup's table of the tile's
// owners (owner, 128-bit partial sums, cells; TABLE_CAPACITY slots, open addressing with
// atomics in workgroup memory). After a barrier the lanes flush the table to the owners'
// global accumulators once per owner per tile, one 32-bit word per lane: each word is one
// atomicAdd, and only a word that overflows adds its carry to the next word. A run whose
// owner finds the table full is flushed straight to the global accumulators, carrying
// word by word, and counted in the third status word. All additions are integer
// additions modulo 2^128, so the totals are the same bits whatever the order of the
// flushes and whether a run went through the table.
//
// The 128-bit arithmetic and the table's sums come from two generated blocks: emulated on
// u32 words as written (common.wgsl's wide_int, this file's reduce_table), or native
// u64 (shaders/native64.wgsl) where the device has 64-bit integers and atomics.
//
// Three status words follow the accumulators: a cell whose density is negative or not
// finite raises the first to `cells - index`, a cell with a value out of its quantity's
// range (fixed::Scale), not finite, or a negative cost raises the second, so each maximum
// names the lowest such cell; the third counts the runs that found the table full.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(2) var<storage, read> density_terms: array<DensityTerm>;
@group(0) @binding(3) var<storage, read> owners: array<u32>;
@group(0) @binding(4) var<storage, read_write> accumulators: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> density_samples: array<f32>;

// From the prelude: STRIP; TABLE_CAPACITY (2^TABLE_BITS), the slots of the tile's table;
// SUM_COUNT; QUANTITY_OF_SUM, the fixed::Quantity of each sum (mass, moments, cost,
// gradient); ACCUMULATOR_WORDS, the u32 words per vehicle (shader_data::Accumulator:
// SUM_COUNT sums of 4 words, then the cell count).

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

// Adds word k (0 = least significant) v of a 128-bit value to the 128-bit sum at word
// `base`: one atomic, then the carry into the words above while a word overflows.
fn atomic_add_word(base: u32, k: u32, v: u32) {
    var old = atomicAdd(&accumulators[base + k], v);
    var carry = old + v < old;
    var q = k + 1u;
    while (carry && q < 4u) {
        old = atomicAdd(&accumulators[base + q], 1u);
        carry = old == 0xffffffffu;
        q++;
    }
}

// Adds v to the 128-bit sum at word `base`, carrying between words. Twin: AtomicFixed::add.
fn atomic_add_128(base: u32, v: Fixed) {
    var carry = 0u;
    for (var k = 0u; k < 4u; k++) {
        let w = fixed_word(v, k);
        let add = w + carry;
        carry = select(0u, 1u, add < carry);
        if (add != 0u) {
            let old = atomicAdd(&accumulators[base + k], add);
            if (old + add < old) {
                carry += 1u;
            }
        }
    }
}

// ---- the tile's table of owners ----

// Key of each slot: owner + 1, 0 while free (workgroup memory starts zeroed).
var<workgroup> table_keys: array<atomic<u32>, TABLE_CAPACITY>;
var<workgroup> table_cells: array<atomic<u32>, TABLE_CAPACITY>;
// The slots taken, in the order they were taken (table_count of them).
var<workgroup> table_used: array<u32, TABLE_CAPACITY>;
var<workgroup> table_count: atomic<u32>;

// generated(reduce_table)
// The table's sums: per slot, SUM_COUNT 128-bit sums as four u32 words.
var<workgroup> table_sums: array<atomic<u32>, TABLE_CAPACITY * SUM_COUNT * 4u>;

// Adds v to sum s of the table's slot, carrying between words.
fn table_add(slot: u32, s: u32, v: Fixed) {
    let at = (slot * SUM_COUNT + s) * 4u;
    var carry = 0u;
    for (var k = 0u; k < 4u; k++) {
        let add = v[k] + carry;
        carry = select(0u, 1u, add < carry);
        if (add != 0u) {
            let old = atomicAdd(&table_sums[at + k], add);
            if (old + add < old) {
                carry += 1u;
            }
        }
    }
}

// Word k (0 = least significant) of sum s of the table's slot.
fn table_word(slot: u32, s: u32, k: u32) -> u32 {
    return atomicLoad(&table_sums[(slot * SUM_COUNT + s) * 4u + k]);
}
// end generated(reduce_table)

// The slot of `owner`, taken if it has none; TABLE_CAPACITY when the table is full.
fn table_slot(owner: u32) -> u32 {
    let key = owner + 1u;
    let start = (owner * 2654435761u) >> (32u - TABLE_BITS);
    for (var probe = 0u; probe < TABLE_CAPACITY; probe++) {
        let slot = (start + probe) % TABLE_CAPACITY;
        var seen = atomicLoad(&table_keys[slot]);
        while (seen == 0u) {
            let r = atomicCompareExchangeWeak(&table_keys[slot], 0u, key);
            if (r.exchanged) {
                table_used[atomicAdd(&table_count, 1u)] = slot;
                return slot;
            }
            seen = r.old_value;
        }
        if (seen == key) {
            return slot;
        }
    }
    return TABLE_CAPACITY;
}

struct Run {
    owner: u32,
    cells: u32,
    sums: array<Fixed, 6>,
}

// Adds the run to its owner's slot of the table, or to the global accumulators when the
// table is full, and empties it.
fn flush(run: ptr<function, Run>) {
    if ((*run).cells == 0u) {
        return;
    }
    let slot = table_slot((*run).owner);
    if (slot < TABLE_CAPACITY) {
        for (var s = 0u; s < SUM_COUNT; s++) {
            if (!fixed_is_zero((*run).sums[s])) {
                table_add(slot, s, (*run).sums[s]);
            }
        }
        atomicAdd(&table_cells[slot], (*run).cells);
    } else {
        let base = (*run).owner * ACCUMULATOR_WORDS;
        for (var s = 0u; s < SUM_COUNT; s++) {
            atomic_add_128(base + 4u * s, (*run).sums[s]);
        }
        atomicAdd(&accumulators[base + 4u * SUM_COUNT], (*run).cells);
        atomicAdd(&accumulators[params.vehicle_count * ACCUMULATOR_WORDS + 2u], 1u);
    }
    for (var s = 0u; s < SUM_COUNT; s++) {
        (*run).sums[s] = Fixed();
    }
    (*run).cells = 0u;
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y, 1)
fn reduce(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let j = id.y;
    let start = id.x * STRIP;
    if (j < params.height && start < params.width) {
        var run: Run;
        run.owner = OUTSIDE;
        run.cells = 0u;
        for (var s = 0u; s < SUM_COUNT; s++) {
            run.sums[s] = Fixed();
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
    workgroupBarrier();
    // One word of one owner's sums per lane: SUM_COUNT × 4 sum words, then the cells.
    let words = ACCUMULATOR_WORDS;
    let count = atomicLoad(&table_count);
    for (var w = lane; w < count * words; w += WORKGROUP_X * WORKGROUP_Y) {
        let slot = table_used[w / words];
        let base = (atomicLoad(&table_keys[slot]) - 1u) * words;
        let k = w % words;
        if (k == 4u * SUM_COUNT) {
            atomicAdd(&accumulators[base + k], atomicLoad(&table_cells[slot]));
        } else {
            let v = table_word(slot, k / 4u, k % 4u);
            if (v != 0u) {
                atomic_add_word(base + k - k % 4u, k % 4u, v);
            }
        }
    }
}
