// assign.wgsl: stage 2, each inside cell gets its nearest vehicle, ties to the lowest
// index. Twin: src/cpu/assign.rs (the algorithm is described there). One workgroup per
// TILE×TILE tile (the workgroup is TILE×TILE, from the prelude): invocation 0 finds the
// seed vehicle and the bound, all gather the candidates into workgroup memory, then each
// picks its cell's owner among them.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(2) var<storage, read> bucket_starts: array<u32>;
@group(0) @binding(3) var<storage, read> bucket_vehicles: array<u32>;
@group(0) @binding(4) var<storage, read_write> owners: array<u32>;

const CAPACITY: u32 = 256u;

var<workgroup> candidates: array<u32, CAPACITY>;
var<workgroup> candidate_count: atomic<u32>;
var<workgroup> any_inside: atomic<u32>;
// Bucket range [x0, x1] x [y0, y1] and the squared bound, set by invocation 0.
var<workgroup> range_lo: vec2<u32>;
var<workgroup> range_hi: vec2<u32>;
var<workgroup> bound2: vec2<u32>;

// Bucket column (axis 0) or row (axis 1) of lattice coordinate x, clamped.
// Twin: Buckets::coordinate.
fn bucket_coordinate(x: i32, axis: u32) -> u32 {
    let last = select(params.bucket_rows, params.bucket_cols, axis == 0u) - 1u;
    let rel = x - params.bucket_origin[axis];
    if (rel < 0) {
        return 0u;
    }
    return min(u32(rel) / u32(params.bucket_size), last);
}

// Bucket of x - r and of x + r (r <= 2^31), clamped, without overflow.
fn bucket_below(x: i32, r: u32, axis: u32) -> u32 {
    let rel = x - params.bucket_origin[axis];
    if (rel < 0 || u32(rel) <= r) {
        return 0u;
    }
    let last = select(params.bucket_rows, params.bucket_cols, axis == 0u) - 1u;
    return min((u32(rel) - r) / u32(params.bucket_size), last);
}

fn bucket_above(x: i32, r: u32, axis: u32) -> u32 {
    let rel = x - params.bucket_origin[axis];
    let last = select(params.bucket_rows, params.bucket_cols, axis == 0u) - 1u;
    var reach = 0u;
    if (rel < 0) {
        if (u32(-rel) > r) {
            return 0u;
        }
        reach = r - u32(-rel);
    } else {
        reach = u32(rel) + r;
    }
    return min(reach / u32(params.bucket_size), last);
}

// Step 1: the nearest vehicle in the first non-empty ring of buckets. Twin: assign::seed.
fn seed(target_point: vec2<i32>) -> u32 {
    let cx = i32(bucket_coordinate(target_point.x, 0u));
    let cy = i32(bucket_coordinate(target_point.y, 1u));
    let cols = i32(params.bucket_cols);
    let rows = i32(params.bucket_rows);
    var best_d = vec2<u32>(0xffffffffu, 0xffffffffu);
    var best_v = 0xffffffffu;
    for (var r = 0; r < max(cols, rows); r++) {
        for (var by = max(cy - r, 0); by <= min(cy + r, rows - 1); by++) {
            let edge_row = by == cy - r || by == cy + r;
            let step = select(max(2 * r, 1), 1, edge_row);
            for (var bx = cx - r; bx <= cx + r; bx += step) {
                if (bx >= 0 && bx < cols) {
                    let b = u32(by) * params.bucket_cols + u32(bx);
                    for (var k = bucket_starts[b]; k < bucket_starts[b + 1u]; k++) {
                        let v = bucket_vehicles[k];
                        let d = dist_key(params.metric, positions[v], target_point);
                        if (nearer(d, v, best_d, best_v)) {
                            best_d = d;
                            best_v = v;
                        }
                    }
                }
            }
        }
        if (best_v != 0xffffffffu) {
            break;
        }
    }
    return best_v;
}

// The key of the distance from p to the rectangle [lo, hi]. Twin: assign::key_to_rect.
fn key_to_rect(p: vec2<i32>, lo: vec2<i32>, hi: vec2<i32>) -> vec2<u32> {
    let gap = max(max(lo - p, p - hi), vec2<i32>(0));
    return norm_key(params.metric, u32(gap.x), u32(gap.y));
}

// A conservative (never smaller) integer square root of a 64-bit value.
fn sqrt_upper(d2: vec2<u32>) -> u32 {
    let approx = sqrt(f32(d2.y) * 4294967296.0 + f32(d2.x));
    return u32(min(approx * (1.0 + 1e-5) + 2.0, 2147483648.0));
}

// The distance along one axis a key can stand for, never smaller: the key itself for L1
// and L∞ (below 2^31), a square root for L2. Twin: LatticeNorm::radius.
fn key_radius(key: vec2<u32>) -> u32 {
    if (params.metric == METRIC_L1 || params.metric == METRIC_LINF) {
        return key.x;
    }
    return sqrt_upper(key);
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y, 1)
fn assign(
    @builtin(workgroup_id) tile: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let i0 = tile.x * TILE;
    let j0 = tile.y * TILE;
    let i1 = min(i0 + TILE, params.width);
    let j1 = min(j0 + TILE, params.height);
    let i = i0 + local.x;
    let j = j0 + local.y;
    let mine = i < i1 && j < j1;
    var cell = OUTSIDE;
    if (mine) {
        cell = owners[j * params.width + i];
        if (cell != OUTSIDE) {
            atomicStore(&any_inside, 1u);
        }
    }
    let lo = vec2<i32>(centre_lattice(i0), centre_lattice(j0));
    let hi = vec2<i32>(centre_lattice(i1 - 1u), centre_lattice(j1 - 1u));
    workgroupBarrier();
    let tile_has_cells = atomicLoad(&any_inside) != 0u;

    // Steps 1 and 2: seed and bound.
    if (lane == 0u && tile_has_cells) {
        let centre = (lo + hi) / 2;
        let v0 = positions[seed(centre)];
        var b2 = dist_key(params.metric, v0, lo);
        for (var c = 0u; c < 3u; c++) {
            let corner = select(select(hi, vec2<i32>(lo.x, hi.y), c == 1u), vec2<i32>(hi.x, lo.y), c == 2u);
            let d = dist_key(params.metric, v0, corner);
            if (less64(b2, d)) {
                b2 = d;
            }
        }
        bound2 = b2;
        let r = key_radius(b2);
        range_lo = vec2<u32>(bucket_below(lo.x, r, 0u), bucket_below(lo.y, r, 1u));
        range_hi = vec2<u32>(bucket_above(hi.x, r, 0u), bucket_above(hi.y, r, 1u));
    }
    workgroupBarrier();

    // Step 3: gather every vehicle within the bound of the tile, buckets split over lanes.
    let b2 = bound2;
    let span = range_hi - range_lo + vec2<u32>(1u);
    if (tile_has_cells) {
        for (var b = lane; b < span.x * span.y; b += TILE * TILE) {
            let bucket = (range_lo.y + b / span.x) * params.bucket_cols + range_lo.x + b % span.x;
            for (var k = bucket_starts[bucket]; k < bucket_starts[bucket + 1u]; k++) {
                let v = bucket_vehicles[k];
                if (!less64(b2, key_to_rect(positions[v], lo, hi))) {
                    let slot = atomicAdd(&candidate_count, 1u);
                    if (slot < CAPACITY) {
                        candidates[slot] = v;
                    }
                }
            }
        }
    }
    workgroupBarrier();

    // Step 4: each lane picks its cell's owner. Twin: assign::nearest.
    if (!mine || cell == OUTSIDE) {
        return;
    }
    let c = vec2<i32>(centre_lattice(i), centre_lattice(j));
    var best_d = vec2<u32>(0xffffffffu, 0xffffffffu);
    var best_v = 0xffffffffu;
    let count = atomicLoad(&candidate_count);
    if (count <= CAPACITY) {
        for (var k = 0u; k < count; k++) {
            let v = candidates[k];
            let d = dist_key(params.metric, positions[v], c);
            if (nearer(d, v, best_d, best_v)) {
                best_d = d;
                best_v = v;
            }
        }
    } else {
        // Too many candidates for workgroup memory (a crowd of coincident vehicles, say):
        // scan the same buckets directly. Slower, equally exact.
        for (var b = 0u; b < span.x * span.y; b++) {
            let bucket = (range_lo.y + b / span.x) * params.bucket_cols + range_lo.x + b % span.x;
            for (var k = bucket_starts[bucket]; k < bucket_starts[bucket + 1u]; k++) {
                let v = bucket_vehicles[k];
                let d = dist_key(params.metric, positions[v], c);
                if (nearer(d, v, best_d, best_v)) {
                    best_d = d;
                    best_v = v;
                }
            }
        }
    }
    owners[j * params.width + i] = best_v;
}
