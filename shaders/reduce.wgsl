// reduce.wgsl: stage 3, per-vehicle exact fixed-point sums of mass, first moments, cost
// and gradient. Twin: src/cpu/reduce.rs. Each invocation walks a strip of STRIP cells of
// one row, sums runs of one owner in registers (128-bit, exact) and flushes a run to the
// owner's accumulator with 32-bit atomics and explicit carries, so the totals are the
// same bits whatever the order of the flushes.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(2) var<storage, read> density_terms: array<DensityTerm>;
@group(0) @binding(3) var<storage, read> owners: array<u32>;
@group(0) @binding(4) var<storage, read_write> accumulators: array<atomic<u32>>;

const STRIP: u32 = 16u;
const SUM_COUNT: u32 = 6u;
// u32 words per vehicle: SUM_COUNT sums of 4 words, then the cell count.
// Keep in sync with shader_data::Accumulator.
const ACCUMULATOR_WORDS: u32 = 25u;

// Packed density at the centre of cell (i, j). Twin: density::density_at.
fn density_at(i: u32, j: u32) -> f32 {
    let cx = (f32(i) + 0.5) * params.cell_size;
    let cy = (f32(j) + 0.5) * params.cell_size;
    switch params.density_kind {
        case DENSITY_GAUSSIAN: {
            var sum = 0.0;
            for (var k = 0u; k < params.term_count; k++) {
                let t = density_terms[k];
                let dx = cx + t.offset.x;
                let dy = cy + t.offset.y;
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
        default: {
            return 1.0;
        }
    }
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

@compute @workgroup_size(64, 1, 1)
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
        // Twin: reduce::cell_values.
        let p = positions[owner];
        let ox = f32(centre_lattice(i) - p.x) / f32(SUBCELL);
        let oy = f32(centre_lattice(j) - p.y) / f32(SUBCELL);
        let w = density_at(i, j);
        let k = cost_kernel(params.cost_kind, params.cost_a, ox * ox + oy * oy);
        let wg = w * k.y;
        var values = array<f32, 6>(w, w * ox, w * oy, w * k.x, wg * ox, wg * oy);
        for (var s = 0u; s < SUM_COUNT; s++) {
            run.sums[s] = add128(run.sums[s], to_fixed(values[s]));
        }
        run.cells += 1u;
    }
    flush(&run);
}
