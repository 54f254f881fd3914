// buckets.wgsl: the vehicle bucket grid, built on the device from the positions buffer,
// word for word the CPU's (twin: src/buckets.rs, `Buckets::build`); assign.wgsl reads
// what it writes. Entry points, dispatched in this order in one pass (src/gpu/buckets.rs):
// 1. bucket_bounds: the vehicles' bounding box, a workgroup's lanes folded with atomicMax
//    in workgroup memory, then one atomicMax per word and workgroup into `bounds` (cleared
//    to zero first; each coordinate stored so that zero is below every value, `order`);
// 2. bucket_shape (one lane): the grid's origin, side, columns and rows into `grid`, by
//    the twin's bisection (`Buckets::shape`);
// 3. bucket_mark: each vehicle at a lattice point not yet in the hash table `table`
//    (cleared to zero first) claims a slot for it; one at a point already there lowers
//    the slot to its index if smaller (atomicMin). Each point ends in exactly one slot,
//    holding its lowest index plus one. A vehicle at its predecessor's point is left out
//    at once (it is shadowed by that lower index), so a crowd at one point in index order
//    touches the table once;
// 4. bucket_keys: each vehicle's key, its bucket, or `cols · rows` (after every bucket)
//    for a vehicle whose point's slot holds a lower index; the values are the indices;
// 5. per 8-bit digit of the keys, a stable radix pass: bucket_count (each block of 256
//    keys counts its digits, `hist[digit · blocks + block]`), bucket_scan (each 256
//    words of `hist` to their exclusive prefix sums, their total into `totals`),
//    bucket_scan_totals (one workgroup: the totals to their exclusive prefix sums),
//    bucket_scatter (each key to its digit's offset plus the keys before it in its block
//    with the same digit). Keys tied on a digit keep their order, so the sorted keys list
//    each bucket's vehicles ascending by index, as the counting sort of the twin does;
// 6. bucket_starts: `starts[b]`, the first sorted key not below b, by bisection, for b up
//    to `cols · rows` (`starts[cols · rows]` is the number of listed vehicles).
// Every loop is bounded by 256 (a block), 32 (a bisection) or the table's size (probing,
// which ends within a few slots: the table has at least twice the vehicles' slots), not by
// a bucket's crowd: no loop grows with the vehicles at one point or in one bucket.

// Keep in sync with BucketConfig in src/shader_data.rs.
struct BucketConfig {
    // Vehicles.
    vehicles: u32,
    // Blocks of 256 vehicles: ceil(vehicles / 256).
    blocks: u32,
    // Bit offset of this radix pass's digit.
    shift: u32,
    // Slots of `table` minus one (a power of two minus one).
    table_mask: u32,
}

@group(0) @binding(0) var<storage, read> config: BucketConfig;
@group(0) @binding(1) var<storage, read> positions: array<vec2<i32>>;
// min x, min y (as `~order`), max x, max y (as `order`).
@group(0) @binding(2) var<storage, read_write> bounds: array<atomic<u32>, 4>;
@group(0) @binding(3) var<storage, read_write> grid: BucketGrid;
@group(0) @binding(4) var<storage, read_write> table: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> keys_in: array<u32>;
@group(0) @binding(6) var<storage, read> values_in: array<u32>;
@group(0) @binding(7) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(8) var<storage, read_write> values_out: array<u32>;
@group(0) @binding(9) var<storage, read_write> hist: array<u32>;
@group(0) @binding(10) var<storage, read_write> totals: array<u32>;
@group(0) @binding(11) var<storage, read_write> starts: array<u32>;

const BLOCK: u32 = 256u;
const RADIX: u32 = 256u;
const NO_DIGIT: u32 = 0xffffffffu;

var<workgroup> folded: array<atomic<u32>, 4>;
var<workgroup> digits: array<u32, BLOCK>;
var<workgroup> bins: array<atomic<u32>, RADIX>;
var<workgroup> scan: array<u32, BLOCK>;
var<workgroup> carry: u32;

// An i32 as a u32 of the same order (i32::MIN is 0).
fn order(x: i32) -> u32 {
    return bitcast<u32>(x) ^ 0x80000000u;
}

fn unorder(u: u32) -> i32 {
    return bitcast<i32>(u ^ 0x80000000u);
}

@compute @workgroup_size(256)
fn bucket_bounds(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    if (id.x < config.vehicles) {
        let p = positions[id.x];
        atomicMax(&folded[0], ~order(p.x));
        atomicMax(&folded[1], ~order(p.y));
        atomicMax(&folded[2], order(p.x));
        atomicMax(&folded[3], order(p.y));
    }
    workgroupBarrier();
    if (lane < 4u) {
        atomicMax(&bounds[lane], atomicLoad(&folded[lane]));
    }
}

// Twin: Buckets::shape.
@compute @workgroup_size(1)
fn bucket_shape() {
    let lo = vec2<i32>(unorder(~atomicLoad(&bounds[0])), unorder(~atomicLoad(&bounds[1])));
    let hi = vec2<i32>(unorder(atomicLoad(&bounds[2])), unorder(atomicLoad(&bounds[3])));
    let span = bitcast<vec2<u32>>(hi) - bitcast<vec2<u32>>(lo);
    let capacity = max(config.vehicles / 2u, 1u);
    var low = 1u;
    var high = max(span.x, span.y) + 1u;
    while (low < high) {
        let mid = low + (high - low) / 2u;
        let cols = span.x / mid + 1u;
        let rows = span.y / mid + 1u;
        if (rows <= capacity / cols) {
            high = mid;
        } else {
            low = mid + 1u;
        }
    }
    grid.origin = lo;
    grid.size = i32(low);
    grid.cols = span.x / low + 1u;
    grid.rows = span.y / low + 1u;
    grid._pad = 0u;
}

// A well-mixed hash of a lattice point.
fn point_hash(p: vec2<i32>) -> u32 {
    var h = bitcast<u32>(p.x) * 0x9e3779b1u ^ bitcast<u32>(p.y);
    h ^= h >> 16u;
    h *= 0x7feb352du;
    h ^= h >> 15u;
    h *= 0x846ca68bu;
    h ^= h >> 16u;
    return h;
}

// Whether vehicle v sits at the point of vehicle v − 1 (then v is shadowed).
fn repeats_predecessor(v: u32) -> bool {
    return v > 0u && all(positions[v] == positions[v - 1u]);
}

@compute @workgroup_size(256)
fn bucket_mark(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= config.vehicles || repeats_predecessor(v)) {
        return;
    }
    let p = positions[v];
    var slot = point_hash(p) & config.table_mask;
    // At most every slot once, and a retry per spurious failure of the weak exchange.
    for (var tries = 0u; tries <= 2u * config.table_mask + 1u; tries++) {
        let r = atomicCompareExchangeWeak(&table[slot], 0u, v + 1u);
        if (r.exchanged) {
            return;
        }
        if (r.old_value == 0u) {
            continue;
        }
        // Every index a slot holds is at the point its first claimant brought.
        if (all(positions[r.old_value - 1u] == p)) {
            atomicMin(&table[slot], v + 1u);
            return;
        }
        slot = (slot + 1u) & config.table_mask;
    }
}

// The bucket of lattice point p, inside the grid's box. Twin: Buckets::index_of.
fn bucket_of(p: vec2<i32>) -> u32 {
    let rel = bitcast<vec2<u32>>(p) - bitcast<vec2<u32>>(grid.origin);
    let size = u32(grid.size);
    let bx = min(rel.x / size, grid.cols - 1u);
    let by = min(rel.y / size, grid.rows - 1u);
    return by * grid.cols + bx;
}

@compute @workgroup_size(256)
fn bucket_keys(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if (v >= config.vehicles) {
        return;
    }
    let p = positions[v];
    var listed = !repeats_predecessor(v);
    if (listed) {
        var slot = point_hash(p) & config.table_mask;
        for (var probe = 0u; probe <= config.table_mask; probe++) {
            let held = atomicLoad(&table[slot]);
            if (held != 0u && all(positions[held - 1u] == p)) {
                listed = held == v + 1u;
                break;
            }
            slot = (slot + 1u) & config.table_mask;
        }
    }
    keys_out[v] = select(grid.cols * grid.rows, bucket_of(p), listed);
    values_out[v] = v;
}

fn digit_of(key: u32) -> u32 {
    return (key >> config.shift) & (RADIX - 1u);
}

@compute @workgroup_size(256)
fn bucket_count(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let k = group.x * BLOCK + lane;
    if (k < config.vehicles) {
        atomicAdd(&bins[digit_of(keys_in[k])], 1u);
    }
    workgroupBarrier();
    hist[lane * config.blocks + group.x] = atomicLoad(&bins[lane]);
}

// The exclusive prefix sums of scan[0..BLOCK) in place; returns their total. Every lane
// of the workgroup calls it.
fn scan_block(lane: u32) -> u32 {
    for (var step = 1u; step < BLOCK; step <<= 1u) {
        workgroupBarrier();
        var add = 0u;
        if (lane >= step) {
            add = scan[lane - step];
        }
        workgroupBarrier();
        scan[lane] += add;
    }
    workgroupBarrier();
    let total = scan[BLOCK - 1u];
    var exclusive = 0u;
    if (lane > 0u) {
        exclusive = scan[lane - 1u];
    }
    workgroupBarrier();
    scan[lane] = exclusive;
    workgroupBarrier();
    return total;
}

@compute @workgroup_size(256)
fn bucket_scan(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let k = group.x * BLOCK + lane;
    scan[lane] = hist[k];
    let total = scan_block(lane);
    hist[k] = scan[lane];
    if (lane == 0u) {
        totals[group.x] = total;
    }
}

@compute @workgroup_size(256)
fn bucket_scan_totals(@builtin(local_invocation_index) lane: u32) {
    // `hist` holds RADIX · blocks words: `blocks` totals, BLOCK at a time.
    if (lane == 0u) {
        carry = 0u;
    }
    for (var first = 0u; first < config.blocks; first += BLOCK) {
        let k = first + lane;
        scan[lane] = select(0u, totals[k], k < config.blocks);
        let total = scan_block(lane);
        if (k < config.blocks) {
            totals[k] = scan[lane] + carry;
        }
        workgroupBarrier();
        if (lane == 0u) {
            carry += total;
        }
        workgroupBarrier();
    }
}

@compute @workgroup_size(256)
fn bucket_scatter(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let k = group.x * BLOCK + lane;
    var key = 0u;
    var digit = NO_DIGIT;
    if (k < config.vehicles) {
        key = keys_in[k];
        digit = digit_of(key);
    }
    digits[lane] = digit;
    workgroupBarrier();
    if (digit == NO_DIGIT) {
        return;
    }
    var rank = 0u;
    for (var j = 0u; j < lane; j++) {
        rank += u32(digits[j] == digit);
    }
    let at = digit * config.blocks + group.x;
    let to = totals[at / BLOCK] + hist[at] + rank;
    keys_out[to] = key;
    values_out[to] = values_in[k];
}

@compute @workgroup_size(256)
fn bucket_starts(@builtin(global_invocation_id) id: vec3<u32>) {
    let b = id.x;
    if (b > grid.cols * grid.rows) {
        return;
    }
    var low = 0u;
    var high = config.vehicles;
    while (low < high) {
        let mid = low + (high - low) / 2u;
        if (keys_in[mid] < b) {
            low = mid + 1u;
        } else {
            high = mid;
        }
    }
    starts[b] = low;
}
