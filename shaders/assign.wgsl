// assign.wgsl: stage 2, each inside cell gets its nearest vehicle, ties to the lowest
// index. Twin: src/cpu/assign.rs (the algorithm is described there). One workgroup per
// TILE×TILE tile (the workgroup is TILE×TILE, from the prelude):
// 1. seed: among the previous iteration's owners of the tile's cells (still in `owners`),
//    the one nearest the tile's centre by an f32 key, one atomicMin over the lanes;
//    without one (the first iteration), a ring search of the bucket grid on one lane,
//    within a budget of bucket visits, then a walk towards the grid's middle bucket;
// 2. bound: the seed's exact keys to the tile's four corners;
// 3. gather, the bucket rows split over the lanes, nearest the tile's centre first: each
//    row the bound reaches, cut to the columns its band can hold a candidate in (one
//    contiguous run of `bucket_vehicles`, read outward from the centre's column),
//    each vehicle of the run tested (f32 tests that never reject a true candidate) and
//    kept with its position in workgroup memory, CAPACITY at a time (a round);
// 4. pick: each lane scans the round's list for its cell, an f32 pre-filter first and the
//    exact 64-bit key only for a candidate that may be as near as the best so far; then
//    the bounds tighten for the next round (the worst lane's best so far bounds every
//    owner's distance to the tile, and the lane's best nearest to the farthest corner
//    replaces the seed when its corner keys are smaller; each lane cuts the rest of the
//    row it is reading to them), until no lane has rows or a candidate left.
// Every loop is bounded by the candidates near one tile, not by the vehicle count (a lane
// runs one scan iteration per candidate of its tile and its share of the reads): Mesa's
// lavapipe ends every loop of an invocation after 65,535 iterations in all (later loops
// then run once), which silently gives wrong owners.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
@group(0) @binding(2) var<storage, read> bucket_starts: array<u32>;
@group(0) @binding(3) var<storage, read> bucket_vehicles: array<u32>;
@group(0) @binding(4) var<storage, read_write> owners: array<u32>;
// The bucket grid's shape, from the device's build (buckets.wgsl), like the lists above.
@group(0) @binding(5) var<storage, read> bucket_grid: BucketGrid;

const LANES: u32 = WORKGROUP_X * WORKGROUP_Y;
const CAPACITY: u32 = 256u;
// Bucket visits the ring search of step 1 may make.
const SEED_BUDGET: u32 = 2048u;
const NONE: u32 = 0xffffffffu;
// Relative margin of the f32 tests: the f32 keys are within 2^-21 of the exact ones.
const MARGIN: f32 = 1.0000038;

var<workgroup> cand_v: array<u32, CAPACITY>;
var<workgroup> cand_p: array<vec2<i32>, CAPACITY>;
var<workgroup> cand_count: atomic<u32>;
var<workgroup> any_inside: atomic<u32>;
// The seed: the f32 key's bits with the lane in the low byte, then the vehicle.
var<workgroup> seed_key: atomic<u32>;
var<workgroup> seed_vehicle: atomic<u32>;
// Set by a lane with rows or a candidate left for the next round.
var<workgroup> pending: atomic<u32>;
// The bits of the largest of the inside lanes' best f32 keys (times MARGIN).
var<workgroup> reach_key: atomic<u32>;

// Bucket column (axis 0) or row (axis 1) of lattice coordinate x, clamped.
// Twin: Buckets::coordinate.
fn bucket_coordinate(x: i32, axis: u32) -> u32 {
    let last = select(bucket_grid.rows, bucket_grid.cols, axis == 0u) - 1u;
    let rel = x - bucket_grid.origin[axis];
    if (rel < 0) {
        return 0u;
    }
    return min(u32(rel) / u32(bucket_grid.size), last);
}

// Bucket of x - r and of x + r (r <= 2^31), clamped, without overflow.
fn bucket_below(x: i32, r: u32, axis: u32) -> u32 {
    let rel = x - bucket_grid.origin[axis];
    if (rel < 0 || u32(rel) <= r) {
        return 0u;
    }
    let last = select(bucket_grid.rows, bucket_grid.cols, axis == 0u) - 1u;
    return min((u32(rel) - r) / u32(bucket_grid.size), last);
}

fn bucket_above(x: i32, r: u32, axis: u32) -> u32 {
    let rel = x - bucket_grid.origin[axis];
    let last = select(bucket_grid.rows, bucket_grid.cols, axis == 0u) - 1u;
    var reach = 0u;
    if (rel < 0) {
        if (u32(-rel) > r) {
            return 0u;
        }
        reach = r - u32(-rel);
    } else {
        reach = u32(rel) + r;
    }
    return min(reach / u32(bucket_grid.size), last);
}

// The norm's key of the offset d (non-negative) in f32.
fn approx_norm(d: vec2<f32>) -> f32 {
    if (params.metric == METRIC_L1) {
        return d.x + d.y;
    }
    if (params.metric == METRIC_LINF) {
        return max(d.x, d.y);
    }
    return d.x * d.x + d.y * d.y;
}

// The norm's key between a and b in f32, within a relative 2^-21 of the exact key
// (|a - b| < 2^31 per axis).
fn approx_key(a: vec2<i32>, b: vec2<i32>) -> f32 {
    return approx_norm(abs(vec2<f32>(a - b)));
}

// The f32 key of the distance from p to the rectangle [lo, hi], as approx_key.
fn gap_key(p: vec2<i32>, lo: vec2<i32>, hi: vec2<i32>) -> f32 {
    return approx_norm(vec2<f32>(max(max(lo - p, p - hi), vec2<i32>(0))));
}

// The largest of four exact keys.
fn max_key(a: vec2<u32>, b: vec2<u32>, c: vec2<u32>, d: vec2<u32>) -> vec2<u32> {
    var m = a;
    if (less64(m, b)) {
        m = b;
    }
    if (less64(m, c)) {
        m = c;
    }
    if (less64(m, d)) {
        m = d;
    }
    return m;
}

// An exact 64-bit key in f32 (relative error below 2^-23).
fn key_f32(k: vec2<u32>) -> f32 {
    return f32(k.y) * 4294967296.0 + f32(k.x);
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

// The distance along one axis an f32 key can stand for, never smaller (at most 2^31).
fn reach_radius(f: f32) -> u32 {
    var r = f;
    if (params.metric != METRIC_L1 && params.metric != METRIC_LINF) {
        r = sqrt(f);
    }
    return u32(min(r * (1.0 + 1e-5) + 2.0, 2147483648.0));
}

// The distance along one axis a key can stand for, never smaller: the key itself for L1
// and L∞ (below 2^31), a square root for L2. Twin: LatticeNorm::radius.
fn key_radius(key: vec2<u32>) -> u32 {
    if (params.metric == METRIC_L1 || params.metric == METRIC_LINF) {
        return key.x;
    }
    return sqrt_upper(key);
}

// The gap along y between lattice coordinate y and bucket row `by` (rows 0 and the last
// reach without end: every vehicle lies in some row). Twin: assign::row_gap.
fn row_gap(y: i32, by: u32) -> u32 {
    let rel = y - bucket_grid.origin.y;
    let size = u32(bucket_grid.size);
    if (rel < 0) {
        return select(0u, by * size + u32(-rel), by > 0u);
    }
    let r = u32(rel);
    if (by > 0u && r < by * size) {
        return by * size - r;
    }
    if (by + 1u < bucket_grid.rows && r >= (by + 1u) * size) {
        return r - ((by + 1u) * size - 1u);
    }
    return 0u;
}

// The bucket columns of row `by` within the L2 disc of squared radius `key` around
// `corner`, as (first, last); (1, 0) when the disc misses the row. Twin: assign::row_columns.
fn disc_columns(corner: vec2<i32>, key: vec2<u32>, by: u32) -> vec2<u32> {
    let g = row_gap(corner.y, by);
    let g2 = mul_wide(g, g);
    if (less64(key, g2)) {
        return vec2<u32>(1u, 0u);
    }
    let reach = sqrt_upper(add64(key, neg64(g2)));
    return vec2<u32>(bucket_below(corner.x, reach, 0u), bucket_above(corner.x, reach, 0u));
}

fn hull(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    if (a.x > a.y) {
        return b;
    }
    if (b.x > b.y) {
        return a;
    }
    return vec2<u32>(min(a.x, b.x), max(a.y, b.y));
}

// The gap along y between bucket row `by` and the rows [lo.y, hi.y] of the tile.
fn band_gap(lo_y: i32, hi_y: i32, by: u32) -> u32 {
    let size = u32(bucket_grid.size);
    let rel_lo = lo_y - bucket_grid.origin.y;
    let rel_hi = hi_y - bucket_grid.origin.y;
    if (by + 1u < bucket_grid.rows && rel_lo >= 0 && u32(rel_lo) >= (by + 1u) * size) {
        return row_gap(lo_y, by);
    }
    if (by > 0u && (rel_hi < 0 || u32(rel_hi) < by * size)) {
        return row_gap(hi_y, by);
    }
    return 0u;
}

// The bucket columns of row `by` that can hold a candidate, as (first, last), (1, 0) for
// none: for L2 those within the four corner discs (squared radii k0..k3), for L1 and L∞
// those within the bound of the rectangle [lo, hi]. Twin: assign::row_columns.
fn row_columns(by: u32, lo: vec2<i32>, hi: vec2<i32>, k0: vec2<u32>, k1: vec2<u32>, k2: vec2<u32>, k3: vec2<u32>, bound: vec2<u32>) -> vec2<u32> {
    if (params.metric == METRIC_L1 || params.metric == METRIC_LINF) {
        let gap = band_gap(lo.y, hi.y, by);
        if (gap > bound.x) {
            return vec2<u32>(1u, 0u);
        }
        let reach = select(bound.x, bound.x - gap, params.metric == METRIC_L1);
        return vec2<u32>(bucket_below(lo.x, reach, 0u), bucket_above(hi.x, reach, 0u));
    }
    var c = disc_columns(lo, k0, by);
    c = hull(c, disc_columns(vec2<i32>(lo.x, hi.y), k1, by));
    c = hull(c, disc_columns(vec2<i32>(hi.x, lo.y), k2, by));
    return hull(c, disc_columns(hi, k3, by));
}

// Step 3's test, never false for a vehicle that can own a cell of the tile: for L2, as
// near as the seed to some corner (the difference of two squared distances is affine, so
// a vehicle nearer than the seed to some cell is to some corner), within MARGIN in f32;
// for L1 and L∞, within the bound of the rectangle (exact). Twin: assign::candidates.
fn may_own(p: vec2<i32>, lo: vec2<i32>, hi: vec2<i32>, keys: vec4<f32>, bound: vec2<u32>) -> bool {
    if (params.metric == METRIC_L1 || params.metric == METRIC_LINF) {
        return !less64(bound, key_to_rect(p, lo, hi));
    }
    return approx_key(p, lo) <= keys.x || approx_key(p, vec2<i32>(lo.x, hi.y)) <= keys.y
        || approx_key(p, vec2<i32>(hi.x, lo.y)) <= keys.z || approx_key(p, hi) <= keys.w;
}

// The columns of row `by` that can hold a candidate (row_columns), cut to those within
// `reach` (an axis distance) of the rectangle [lo, hi]; (1, 0) for none.
// Twin: assign::cut_columns.
fn cut_columns(by: u32, lo: vec2<i32>, hi: vec2<i32>, k0: vec2<u32>, k1: vec2<u32>, k2: vec2<u32>, k3: vec2<u32>, bound: vec2<u32>, reach: u32) -> vec2<u32> {
    if (band_gap(lo.y, hi.y, by) > reach) {
        return vec2<u32>(1u, 0u);
    }
    let cols = row_columns(by, lo, hi, k0, k1, k2, k3, bound);
    return vec2<u32>(max(cols.x, bucket_below(lo.x, reach, 0u)), min(cols.y, bucket_above(hi.x, reach, 0u)));
}

// Bucket (bx, by) of ring r around (cx, cy), q-th of its 8r (1 for r = 0).
fn ring_bucket(cx: i32, cy: i32, r: i32, q: i32) -> vec2<i32> {
    if (r == 0) {
        return vec2<i32>(cx, cy);
    }
    let side = 2 * r + 1;
    if (q < side) {
        return vec2<i32>(cx - r + q, cy - r);
    }
    if (q < 2 * side) {
        return vec2<i32>(cx - r + q - side, cy + r);
    }
    let k = q - 2 * side;
    if (k < side - 2) {
        return vec2<i32>(cx - r, cy - r + 1 + k);
    }
    return vec2<i32>(cx + r, cy - r + 1 + k - (side - 2));
}

// Step 1 without previous owners: the nearest vehicle (by f32 key) in the first ring of
// buckets around the target's that holds one, within a budget of SEED_BUDGET bucket
// visits, else the nearest in the first bucket holding one on the straight walk to the
// grid's middle bucket, else the first listed vehicle (any vehicle gives an exact bound,
// a far one slower first rounds). Twin: assign::seed.
fn ring_seed(target_point: vec2<i32>) -> u32 {
    let cx = i32(bucket_coordinate(target_point.x, 0u));
    let cy = i32(bucket_coordinate(target_point.y, 1u));
    let cols = i32(bucket_grid.cols);
    let rows = i32(bucket_grid.rows);
    var best_d = 3.4e38;
    var best_v = NONE;
    var visits = 0u;
    for (var r = 0; r < max(cols, rows) && visits < SEED_BUDGET; r++) {
        for (var q = 0; q < max(8 * r, 1); q++) {
            let b = ring_bucket(cx, cy, r, q);
            if (b.x >= 0 && b.x < cols && b.y >= 0 && b.y < rows) {
                let bucket = u32(b.y) * bucket_grid.cols + u32(b.x);
                for (var k = bucket_starts[bucket]; k < bucket_starts[bucket + 1u]; k++) {
                    let v = bucket_vehicles[k];
                    let d = approx_key(positions[v], target_point);
                    if (d < best_d || (d == best_d && v < best_v)) {
                        best_d = d;
                        best_v = v;
                    }
                }
            }
        }
        visits += u32(max(8 * r, 1));
        if (best_v != NONE) {
            break;
        }
    }
    // Past the budget: the first bucket that holds a vehicle on the way from the target's
    // bucket to the grid's middle one (a vehicle on the near side of a far cluster).
    let mid = vec2<i32>(cols / 2, rows / 2);
    let dx = mid.x - cx;
    let dy = mid.y - cy;
    let steps = max(abs(dx), abs(dy));
    for (var s = 0; s <= steps && best_v == NONE; s++) {
        let b = vec2<i32>(cx + select(0, dx * s / steps, steps > 0), cy + select(0, dy * s / steps, steps > 0));
        let bucket = u32(b.y) * bucket_grid.cols + u32(b.x);
        for (var k = bucket_starts[bucket]; k < bucket_starts[bucket + 1u]; k++) {
            let v = bucket_vehicles[k];
            let d = approx_key(positions[v], target_point);
            if (d < best_d || (d == best_d && v < best_v)) {
                best_d = d;
                best_v = v;
            }
        }
    }
    return select(best_v, bucket_vehicles[0], best_v == NONE);
}

// Step 4 over the chunk's first `count` entries, for the cell centred at c.
fn scan(count: u32, c: vec2<i32>, best: ptr<function, vec4<u32>>) {
    // best: (key lo, key hi, vehicle, f32 key bits)
    var best_d = (*best).xy;
    var best_v = (*best).z;
    var best_f = bitcast<f32>((*best).w);
    for (var k = 0u; k < count; k++) {
        let p = cand_p[k];
        let f = approx_key(p, c);
        if (f <= best_f * MARGIN) {
            let d = dist_key(params.metric, p, c);
            let v = cand_v[k];
            if (nearer(d, v, best_d, best_v)) {
                best_d = d;
                best_v = v;
                best_f = f;
            }
        }
    }
    *best = vec4<u32>(best_d, best_v, bitcast<u32>(best_f));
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
    }
    let inside = cell != OUTSIDE;
    let lo = vec2<i32>(centre_lattice(i0), centre_lattice(j0));
    let hi = vec2<i32>(centre_lattice(i1 - 1u), centre_lattice(j1 - 1u));
    let centre = (lo + hi) / 2;
    if (lane == 0u) {
        atomicStore(&seed_key, NONE);
        atomicStore(&seed_vehicle, NONE);
        atomicStore(&cand_count, 0u);
        atomicStore(&any_inside, 0u);
        atomicStore(&pending, 0u);
        atomicStore(&reach_key, 0u);
    }
    workgroupBarrier();

    // Step 1: the seed, from the previous owners.
    if (inside) {
        atomicStore(&any_inside, 1u);
        if (cell < params.vehicle_count) {
            let d = approx_key(positions[cell], centre);
            atomicMin(&seed_key, (bitcast<u32>(d) & 0xffffff00u) | lane);
        }
    }
    workgroupBarrier();
    let key = atomicLoad(&seed_key);
    if (key != NONE && (key & 0xffu) == lane) {
        atomicStore(&seed_vehicle, cell);
    }
    workgroupBarrier();
    if (workgroupUniformLoad(&any_inside) == 0u) {
        return;
    }
    let seeded = workgroupUniformLoad(&seed_vehicle);
    if (seeded == NONE && lane == 0u) {
        atomicStore(&seed_vehicle, ring_seed(centre));
    }
    let v0 = workgroupUniformLoad(&seed_vehicle);
    if (lane == 0u) {
        atomicStore(&seed_key, NONE);
    }

    // Step 2: the bound, the seed's keys to the corners.
    var v_seed = v0;
    var p0 = positions[v0];
    var k0 = dist_key(params.metric, p0, lo);
    var k1 = dist_key(params.metric, p0, vec2<i32>(lo.x, hi.y));
    var k2 = dist_key(params.metric, p0, vec2<i32>(hi.x, lo.y));
    var k3 = dist_key(params.metric, p0, hi);
    var bound = max_key(k0, k1, k2, k3);
    var keys = vec4<f32>(key_f32(k0), key_f32(k1), key_f32(k2), key_f32(k3)) * MARGIN;
    let r = key_radius(bound);
    let row0 = bucket_below(lo.y, r, 1u);
    let row1 = bucket_above(hi.y, r, 1u);

    // Steps 3 and 4 in rounds: the lanes gather (each its own bucket rows) until the
    // workgroup's list holds CAPACITY candidates or the rows are done, then every inside
    // lane scans the list for its cell; a candidate that found the list full is taken
    // again in the next round. After each round the bound tightens: the worst cell's best
    // so far bounds every cell's owner (`reach`: a candidate lies within it of the tile),
    // and the lane's best whose farthest corner is nearest replaces the seed when its keys
    // are smaller. Twin: assign::tile_owners.
    let c = vec2<i32>(centre_lattice(i), centre_lattice(j));
    var best = vec4<u32>(NONE, NONE, NONE, bitcast<u32>(3.4e38));
    var reach_f = 3.4e38;
    var reach_r = 2147483648u;
    // The rows in order of their distance from the centre's (the lanes take every LANES-th
    // of that order), each read outward from the centre's column, alternately to the right
    // and to the left: near candidates come in the first rounds and tighten the bounds.
    let row_c = clamp(bucket_coordinate(centre.y, 1u), row0, row1);
    let turns = 2u * max(row_c - row0, row1 - row_c) + 1u;
    let col_c = bucket_coordinate(centre.x, 0u);
    var turn = lane;
    var row = 0u;
    // Forward run [k, end) and backward run [low, top) of the row being read.
    var k = 0u;
    var end = 0u;
    var low = 0u;
    var top = 0u;
    var left = false;
    loop {
        // Gather.
        loop {
            if (k >= end && top <= low) {
                if (turn >= turns) {
                    break;
                }
                let up = (turn & 1u) == 1u;
                let offset = (turn + 1u) / 2u;
                turn += LANES;
                if ((up && offset > row1 - row_c) || (!up && offset > row_c - row0)) {
                    continue;
                }
                row = select(row_c - offset, row_c + offset, up);
                let cols = cut_columns(row, lo, hi, k0, k1, k2, k3, bound, reach_r);
                if (cols.x <= cols.y) {
                    let split = clamp(col_c, cols.x, cols.y);
                    low = bucket_starts[row * bucket_grid.cols + cols.x];
                    k = bucket_starts[row * bucket_grid.cols + split];
                    top = k;
                    end = bucket_starts[row * bucket_grid.cols + cols.y + 1u];
                }
                continue;
            }
            left = !left;
            if (k >= end) {
                left = true;
            } else if (top <= low) {
                left = false;
            }
            let at = select(k, top - 1u, left);
            let v = bucket_vehicles[at];
            let p = positions[v];
            if (may_own(p, lo, hi, keys, bound) && gap_key(p, lo, hi) <= reach_f) {
                let slot = atomicAdd(&cand_count, 1u);
                if (slot >= CAPACITY) {
                    // Taken again in the next round.
                    left = !left;
                    break;
                }
                cand_v[slot] = v;
                cand_p[slot] = p;
            }
            if (left) {
                top -= 1u;
            } else {
                k++;
            }
        }
        if (k < end || top > low || turn < turns) {
            atomicStore(&pending, 1u);
        }
        workgroupBarrier();
        // Pick, and propose the bounds of the next round.
        let count = min(atomicLoad(&cand_count), CAPACITY);
        if (inside) {
            scan(count, c, &best);
            var worst = 3.4e38;
            if (best.z != NONE) {
                worst = key_f32(best.xy) * MARGIN;
                let pb = positions[best.z];
                let score = max(max(approx_key(pb, lo), approx_key(pb, vec2<i32>(lo.x, hi.y))),
                    max(approx_key(pb, vec2<i32>(hi.x, lo.y)), approx_key(pb, hi)));
                atomicMin(&seed_key, (bitcast<u32>(score) & 0xffffff00u) | lane);
            }
            atomicMax(&reach_key, bitcast<u32>(worst));
        }
        if (workgroupUniformLoad(&pending) == 0u) {
            break;
        }
        let proposal = atomicLoad(&seed_key);
        if (proposal != NONE && (proposal & 0xffu) == lane) {
            atomicStore(&seed_vehicle, best.z);
        }
        reach_f = bitcast<f32>(atomicLoad(&reach_key));
        workgroupBarrier();
        if (lane == 0u) {
            atomicStore(&cand_count, 0u);
            atomicStore(&pending, 0u);
            atomicStore(&seed_key, NONE);
            atomicStore(&reach_key, 0u);
        }
        reach_r = reach_radius(reach_f);
        let v1 = atomicLoad(&seed_vehicle);
        if (v1 != v_seed && proposal != NONE) {
            let p1 = positions[v1];
            let q0 = dist_key(params.metric, p1, lo);
            let q1 = dist_key(params.metric, p1, vec2<i32>(lo.x, hi.y));
            let q2 = dist_key(params.metric, p1, vec2<i32>(hi.x, lo.y));
            let q3 = dist_key(params.metric, p1, hi);
            let b1 = max_key(q0, q1, q2, q3);
            if (less64(b1, bound)) {
                v_seed = v1;
                k0 = q0;
                k1 = q1;
                k2 = q2;
                k3 = q3;
                bound = b1;
                keys = vec4<f32>(key_f32(k0), key_f32(k1), key_f32(k2), key_f32(k3)) * MARGIN;
            }
        }
        // The rest of the row being read, cut to the tightened bounds.
        if (k < end || top > low) {
            let cols = cut_columns(row, lo, hi, k0, k1, k2, k3, bound, reach_r);
            if (cols.x <= cols.y) {
                let first = bucket_starts[row * bucket_grid.cols + cols.x];
                let last = bucket_starts[row * bucket_grid.cols + cols.y + 1u];
                k = max(k, first);
                end = min(end, last);
                low = max(low, first);
                top = min(top, last);
            } else {
                k = end;
                top = low;
            }
        }
        workgroupBarrier();
    }
    if (inside) {
        owners[j * params.width + i] = best.z;
    }
}
