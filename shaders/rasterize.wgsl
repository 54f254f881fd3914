// rasterize.wgsl: stage 1, mark each cell inside or outside the domain, once per run.
// Twin: src/cpu/rasterize.rs. One invocation per cell.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> edges: array<Edge>;
@group(0) @binding(2) var<storage, read> polygon_starts: array<u32>;
@group(0) @binding(3) var<storage, read_write> owners: array<u32>;

// Whether edge e crosses the ray from (x, y) towards +x. Twin: rasterize::crosses.
fn crosses(e: Edge, x: i32, y: i32) -> bool {
    if ((e.a.y > y) == (e.b.y > y)) {
        return false;
    }
    // t = (x - a.x)(b.y - a.y) - (y - a.y)(b.x - a.x), exact in 64 bits.
    let p = mul_signed(x - e.a.x, e.b.y - e.a.y);
    let q = mul_signed(y - e.a.y, e.b.x - e.a.x);
    if (e.b.y > e.a.y) {
        return less_signed64(p, q);
    }
    return less_signed64(q, p);
}

// Even-odd test against polygon k. Twin: rasterize::inside.
fn inside(k: u32, x: i32, y: i32) -> bool {
    var odd = false;
    for (var e = polygon_starts[k]; e < polygon_starts[k + 1u]; e++) {
        if (crosses(edges[e], x, y)) {
            odd = !odd;
        }
    }
    return odd;
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y, 1)
fn rasterize(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x >= params.width || id.y >= params.height) {
        return;
    }
    let x = centre_lattice(id.x);
    let y = centre_lattice(id.y);
    // Twin: rasterize::in_domain.
    var counted = inside(0u, x, y);
    for (var k = 1u; k < params.polygon_count && counted; k++) {
        counted = !inside(k, x, y);
    }
    owners[id.y * params.width + id.x] = select(OUTSIDE, UNASSIGNED, counted);
}
