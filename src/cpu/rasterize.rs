//! Stage 1, rasterize: mark each cell inside or outside the domain. Twin of
//! `shaders/rasterize.wgsl`.
//!
//! # How it works
//! A cell counts when its centre is inside the boundary (polygon 0) and outside every
//! obstacle (polygons 1..). Each polygon is tested with the even-odd crossing rule on
//! lattice coordinates: an edge `a→b` that straddles the centre's row (`a.y > y` differs
//! from `b.y > y`) crosses to its right when the sign of the exact 64-bit cross product
//! says so. Half-open rules make centres on edges and vertices deterministic. Runs once per
//! run; the output is the initial owner grid (`UNASSIGNED` inside, `OUTSIDE` outside).

use rayon::prelude::*;

use crate::grid::Grid;
use crate::shader_data::{Edge, Params, OUTSIDE, UNASSIGNED};

/// Whether edge `e` crosses the horizontal ray from `(x, y)` towards +x.
/// Twin of `crosses` in shaders/rasterize.wgsl.
pub fn crosses(e: &Edge, x: i32, y: i32) -> bool {
    if (e.a[1] > y) == (e.b[1] > y) {
        return false;
    }
    let t = (i64::from(x) - i64::from(e.a[0])) * (i64::from(e.b[1]) - i64::from(e.a[1]))
        - (i64::from(y) - i64::from(e.a[1])) * (i64::from(e.b[0]) - i64::from(e.a[0]));
    if e.b[1] > e.a[1] {
        t < 0
    } else {
        t > 0
    }
}

/// Whether lattice point `(x, y)` is inside the polygon made of `edges`.
pub fn inside(edges: &[Edge], x: i32, y: i32) -> bool {
    edges.iter().filter(|e| crosses(e, x, y)).count() % 2 == 1
}

/// Whether lattice point `(x, y)` is in the domain: inside polygon 0, outside the others.
/// `polygon_starts[k]..polygon_starts[k + 1]` are polygon k's edges.
pub fn in_domain(edges: &[Edge], polygon_starts: &[u32], x: i32, y: i32) -> bool {
    let polygon = |k: usize| &edges[polygon_starts[k] as usize..polygon_starts[k + 1] as usize];
    inside(polygon(0), x, y) && (1..polygon_starts.len() - 1).all(|k| !inside(polygon(k), x, y))
}

/// The initial owner grid: `UNASSIGNED` for cells in the domain, `OUTSIDE` for the rest.
pub fn rasterize(params: &Params, edges: &[Edge], polygon_starts: &[u32]) -> Vec<u32> {
    let width = params.width as usize;
    let mut owners = vec![OUTSIDE; width * params.height as usize];
    owners
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(j, row)| {
            let y = Grid::centre_lattice(j as u32);
            // Only edges that straddle this row can cross; dropping the rest changes nothing.
            let mut starts = Vec::with_capacity(polygon_starts.len());
            let mut active = Vec::new();
            for k in 0..polygon_starts.len() - 1 {
                starts.push(active.len() as u32);
                let polygon = &edges[polygon_starts[k] as usize..polygon_starts[k + 1] as usize];
                active.extend(polygon.iter().filter(|e| (e.a[1] > y) != (e.b[1] > y)));
            }
            starts.push(active.len() as u32);
            for (i, cell) in row.iter_mut().enumerate() {
                if in_domain(&active, &starts, Grid::centre_lattice(i as u32), y) {
                    *cell = UNASSIGNED;
                }
            }
        });
    owners
}
