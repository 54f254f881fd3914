//! Stage 2, assign: each inside cell gets its nearest vehicle, ties to the lowest index.
//! Twin of `shaders/assign.wgsl`.
//!
//! # How it works
//! Cells are taken in tiles of `TILE × TILE`. For a tile whose cell centres span the
//! lattice rectangle `R`:
//! 1. *Seed*: search the bucket grid ring by ring outward from the tile's centre until a
//!    ring holds a vehicle; the nearest one found is `v0`.
//! 2. *Bound*: every cell `c` of the tile has `|c − v0| ≤ D0`, the largest distance from
//!    `v0` to a corner of `R` (for any norm the farthest point of a rectangle is a corner).
//!    A vehicle can own `c` only if it is at least as near as `v0`, so only vehicles
//!    within `D0` of `R` can own any cell of the tile.
//! 3. *Gather* those vehicles from the buckets that meet `R` grown by `D0` along each axis
//!    (enough for L2, L1 and L∞ alike), keeping those within `D0` of `R` (exact test).
//! 4. *Pick*, per cell, the candidate with the smallest `(key, index)`.
//!
//! Distances are compared through the norm's exact integer key (`metric.rs`: the squared
//! distance for L2, the distance for L1 and L∞), so the result is exactly what a
//! brute-force scan over every vehicle gives ([`assign_brute_force`]), at a cost per cell
//! that depends on how many vehicles crowd a tile, not on how many there are. The CPU loop
//! is compiled once per norm; the shader switches on `Params::metric`.

use rayon::prelude::*;

use crate::buckets::Buckets;
use crate::grid::{Grid, LatticePoint};
use crate::metric::{self, key, LatticeNorm, L1, L2};
use crate::shader_data::TILE;
use crate::shader_data::{Params, OUTSIDE};

/// Step 1: a vehicle near `target` (the nearest in the first non-empty ring of buckets).
pub fn seed<N: LatticeNorm>(
    buckets: &Buckets,
    positions: &[LatticePoint],
    target: LatticePoint,
) -> u32 {
    let cx = i64::from(buckets.coordinate(target[0].into(), 0));
    let cy = i64::from(buckets.coordinate(target[1].into(), 1));
    let (cols, rows) = (i64::from(buckets.cols), i64::from(buckets.rows));
    let mut best = (u64::MAX, u32::MAX);
    for r in 0..cols.max(rows) {
        for by in (cy - r).max(0)..=(cy + r).min(rows - 1) {
            let edge_row = by == cy - r || by == cy + r;
            let step = if edge_row { 1 } else { (2 * r).max(1) };
            let mut bx = cx - r;
            while bx <= cx + r {
                if (0..cols).contains(&bx) {
                    for &v in buckets.bucket(bx as u32, by as u32) {
                        let d = key::<N>(positions[v as usize], target);
                        if (d, v) < best {
                            best = (d, v);
                        }
                    }
                }
                bx += step;
            }
        }
        if best.1 != u32::MAX {
            break;
        }
    }
    best.1
}

/// The key of the distance from `p` to the rectangle `[lo, hi]` (the norm of the gaps).
/// Twin of `key_to_rect` in shaders/assign.wgsl.
pub fn key_to_rect<N: LatticeNorm>(p: LatticePoint, lo: LatticePoint, hi: LatticePoint) -> u64 {
    let gap = |k: usize| {
        (i64::from(lo[k]) - i64::from(p[k]))
            .max(i64::from(p[k]) - i64::from(hi[k]))
            .max(0) as u64
    };
    N::key(gap(0), gap(1))
}

/// Steps 1–3: the vehicles that can own a cell whose centre lies in `[lo, hi]`.
pub fn candidates<N: LatticeNorm>(
    buckets: &Buckets,
    positions: &[LatticePoint],
    lo: LatticePoint,
    hi: LatticePoint,
    out: &mut Vec<u32>,
) {
    out.clear();
    let centre = [
        ((i64::from(lo[0]) + i64::from(hi[0])) / 2) as i32,
        ((i64::from(lo[1]) + i64::from(hi[1])) / 2) as i32,
    ];
    let v0 = positions[seed::<N>(buckets, positions, centre) as usize];
    let bound_key = [lo, hi, [lo[0], hi[1]], [hi[0], lo[1]]]
        .into_iter()
        .map(|corner| key::<N>(v0, corner))
        .max()
        .unwrap_or(0);
    let bound = N::radius(bound_key);
    let bx0 = buckets.coordinate(i64::from(lo[0]) - bound, 0);
    let bx1 = buckets.coordinate(i64::from(hi[0]) + bound, 0);
    let by0 = buckets.coordinate(i64::from(lo[1]) - bound, 1);
    let by1 = buckets.coordinate(i64::from(hi[1]) + bound, 1);
    for by in by0..=by1 {
        for bx in bx0..=bx1 {
            out.extend(
                buckets
                    .bucket(bx, by)
                    .iter()
                    .filter(|&&v| key_to_rect::<N>(positions[v as usize], lo, hi) <= bound_key),
            );
        }
    }
}

/// Step 4: the owner of the cell centred at `c` among `candidates`.
pub fn nearest<N: LatticeNorm>(
    candidates: &[u32],
    positions: &[LatticePoint],
    c: LatticePoint,
) -> u32 {
    let mut best = (u64::MAX, u32::MAX);
    for &v in candidates {
        let d = key::<N>(positions[v as usize], c);
        if (d, v) < best {
            best = (d, v);
        }
    }
    best.1
}

/// Writes the owner of every inside cell of `owners` (a `width × height` grid, row-major),
/// under the norm `params.metric`.
pub fn assign(params: &Params, owners: &mut [u32], positions: &[LatticePoint], buckets: &Buckets) {
    match params.metric {
        metric::kind::L1 => assign_with::<L1>(params, owners, positions, buckets),
        metric::kind::LINF => assign_with::<metric::Linf>(params, owners, positions, buckets),
        _ => assign_with::<L2>(params, owners, positions, buckets),
    }
}

fn assign_with<N: LatticeNorm>(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
) {
    let (width, height) = (params.width, params.height);
    let band = (TILE * width) as usize;
    owners
        .par_chunks_mut(band)
        .enumerate()
        .for_each(|(ty, rows)| {
            let mut list = Vec::new();
            let j0 = ty as u32 * TILE;
            let j1 = (j0 + TILE).min(height);
            for i0 in (0..width).step_by(TILE as usize) {
                let i1 = (i0 + TILE).min(width);
                let lo = [Grid::centre_lattice(i0), Grid::centre_lattice(j0)];
                let hi = [Grid::centre_lattice(i1 - 1), Grid::centre_lattice(j1 - 1)];
                let any_inside = (j0..j1).any(|j| {
                    let row = &rows[((j - j0) * width) as usize..][..width as usize];
                    row[i0 as usize..i1 as usize].iter().any(|&o| o != OUTSIDE)
                });
                if !any_inside {
                    continue;
                }
                candidates::<N>(buckets, positions, lo, hi, &mut list);
                for j in j0..j1 {
                    let row = &mut rows[((j - j0) * width) as usize..][..width as usize];
                    for i in i0..i1 {
                        let cell = &mut row[i as usize];
                        if *cell != OUTSIDE {
                            let c = [Grid::centre_lattice(i), Grid::centre_lattice(j)];
                            *cell = nearest::<N>(&list, positions, c);
                        }
                    }
                }
            }
        });
}

/// The reference definition: every inside cell scanned against every vehicle, under the
/// norm `params.metric`. For tests.
pub fn assign_brute_force(params: &Params, owners: &mut [u32], positions: &[LatticePoint]) {
    match params.metric {
        metric::kind::L1 => brute_force_with::<L1>(params, owners, positions),
        metric::kind::LINF => brute_force_with::<metric::Linf>(params, owners, positions),
        _ => brute_force_with::<L2>(params, owners, positions),
    }
}

fn brute_force_with<N: LatticeNorm>(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
) {
    let all: Vec<u32> = (0..positions.len() as u32).collect();
    for (k, cell) in owners.iter_mut().enumerate() {
        if *cell != OUTSIDE {
            let (i, j) = (
                (k % params.width as usize) as u32,
                (k / params.width as usize) as u32,
            );
            *cell = nearest::<N>(
                &all,
                positions,
                [Grid::centre_lattice(i), Grid::centre_lattice(j)],
            );
        }
    }
}
