//! Stage 2, assign: each inside cell gets its nearest vehicle, ties to the lowest index.
//! Twin of `shaders/assign.wgsl`.
//!
//! # How it works
//! Cells are taken in tiles of `TILE × TILE`. For a tile whose cell centres span the
//! lattice rectangle `R`:
//! 1. *Seed* `v0`: among the previous owners of the tile's cells (the owner grid still
//!    holds the last evaluation's), the one nearest the centre of `R`; without one (the
//!    first evaluation), a ring search of the bucket grid outward from the centre's
//!    bucket until a ring holds a vehicle, within a budget of bucket visits, else a walk
//!    from that bucket to the grid's middle one. Any vehicle will do: the seed only
//!    bounds the search.
//! 2. *Bound*: the seed's keys `K_c` to the four corners `c` of `R`. For L2, a vehicle `v`
//!    can own a cell `q` of `R` only if `|q − v|² ≤ |q − v0|²`; the difference of the two
//!    squared distances is affine in `q`, so its largest value over `R` is at a corner:
//!    `v` is a candidate only if `|c − v|² ≤ K_c` for some corner `c` (the union of four
//!    discs). For L1 and L∞ (not affine), only if `v` is within `D0 = max K_c` of `R`.
//! 3. *Gather* those vehicles from the bucket rows the bound reaches, the rows nearest the
//!    centre's first and each read outward from the centre's column, each row cut to the
//!    columns its band can hold a candidate in (the discs' chords for L2, `R` grown by
//!    `D0` less the row's gap for L1 and `D0` for L∞), so that a far tile reads a thin
//!    lens of a dense cluster, not the whole cluster. They are gathered in rounds of at
//!    most [`CAPACITY`].
//! 4. *Pick*, per cell, the candidate with the smallest `(key, index)` among each round's,
//!    then *tighten* the bounds before the next round: no cell's owner is farther from it
//!    than its best so far, so every owner lies within the largest of the cells' best keys
//!    of `R` (`reach`: a test per vehicle and a cut of the rows and columns read next),
//!    and the best vehicle whose farthest corner of `R` is nearest replaces the seed when
//!    its corner keys are smaller. A tile in a dense cluster thus reads the ring of
//!    vehicles around it rather than the seed's four discs, and one whose seed was poor
//!    (the first evaluation's ring search, a stale previous owner) corrects it after a
//!    round.
//!
//! Distances are compared through the norm's exact integer key (`metric.rs`: the squared
//! distance for L2, the distance for L1 and L∞), so the result is exactly what a
//! brute-force scan over every vehicle gives ([`assign_brute_force`]), at a cost per cell
//! that depends on how many vehicles crowd a tile, not on how many there are. Vehicles at
//! the same point as a lower index are not in the bucket lists (`buckets.rs`). The CPU
//! loop is compiled once per norm and reads the rows in order; the shader switches on
//! `Params::metric`, splits the rows over its lanes, keeps each round's candidates and
//! their positions in workgroup memory and compares in `f32` first, exactly only near the
//! best, so its rounds hold other candidates than the twin's, and the owners are the same.

use rayon::prelude::*;

use crate::buckets::Buckets;
use crate::grid::{Grid, LatticePoint};
use crate::metric::{self, key, LatticeNorm, Norm, L1, L2};
use crate::shader_data::TILE;
use crate::shader_data::{Params, OUTSIDE};

/// Bucket visits the ring search of [`seed`] may make (`SEED_BUDGET` in assign.wgsl).
pub const SEED_BUDGET: i64 = 2048;

/// Step 1 without previous owners: a vehicle near `target` (the nearest in the first
/// non-empty ring of buckets, within [`SEED_BUDGET`] bucket visits, else the nearest in the
/// first non-empty bucket on the straight walk from the target's bucket to the middle
/// one, else the first listed).
pub fn seed<N: LatticeNorm>(
    buckets: &Buckets,
    positions: &[LatticePoint],
    target: LatticePoint,
) -> u32 {
    let cx = i64::from(buckets.coordinate(target[0].into(), 0));
    let cy = i64::from(buckets.coordinate(target[1].into(), 1));
    let (cols, rows) = (i64::from(buckets.cols), i64::from(buckets.rows));
    let mut best = (u64::MAX, u32::MAX);
    let mut visits = 0;
    for r in 0..cols.max(rows) {
        if visits >= SEED_BUDGET {
            break;
        }
        visits += (8 * r).max(1);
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
    // Past the budget: the first bucket holding a vehicle on the way to the middle bucket.
    let (dx, dy) = (cols / 2 - cx, rows / 2 - cy);
    let steps = dx.abs().max(dy.abs());
    for s in 0..=steps {
        if best.1 != u32::MAX {
            break;
        }
        let (bx, by) = if steps > 0 {
            (cx + dx * s / steps, cy + dy * s / steps)
        } else {
            (cx, cy)
        };
        for &v in buckets.bucket(bx as u32, by as u32) {
            let d = key::<N>(positions[v as usize], target);
            if (d, v) < best {
                best = (d, v);
            }
        }
    }
    if best.1 == u32::MAX {
        buckets.vehicles[0]
    } else {
        best.1
    }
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

/// The gap along y between lattice coordinate `y` and bucket row `by` (the first and last
/// rows reach without end). Twin of `row_gap` in shaders/assign.wgsl.
fn row_gap(buckets: &Buckets, y: i64, by: u32) -> u64 {
    let size = i64::from(buckets.size);
    let band0 = i64::from(buckets.origin[1]) + i64::from(by) * size;
    let band1 = band0 + size - 1;
    if by > 0 && y < band0 {
        (band0 - y) as u64
    } else if by + 1 < buckets.rows && y > band1 {
        (y - band1) as u64
    } else {
        0
    }
}

/// The bucket columns `(first, last)` of row `by` that can hold a candidate (step 3), or
/// `None`. Twin of `row_columns` in shaders/assign.wgsl.
fn row_columns<N: LatticeNorm + 'static>(
    buckets: &Buckets,
    by: u32,
    lo: LatticePoint,
    hi: LatticePoint,
    corner_keys: &[(LatticePoint, u64); 4],
    bound: u64,
) -> Option<(u32, u32)> {
    let columns = |x0: i64, x1: i64| (buckets.coordinate(x0, 0), buckets.coordinate(x1, 0));
    if N::NORM != Norm::L2 {
        let gap = row_gap_to_band(buckets, lo, hi, by);
        if gap > bound {
            return None;
        }
        let is_l1 = N::NORM == Norm::L1;
        let reach = if is_l1 { bound - gap } else { bound } as i64;
        return Some(columns(i64::from(lo[0]) - reach, i64::from(hi[0]) + reach));
    }
    let mut out: Option<(u32, u32)> = None;
    for &(corner, key) in corner_keys {
        let g = row_gap(buckets, i64::from(corner[1]), by);
        if g * g > key {
            continue;
        }
        let reach = metric::ceil_sqrt(key - g * g);
        let (a, b) = columns(i64::from(corner[0]) - reach, i64::from(corner[0]) + reach);
        out = Some(out.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
    }
    out
}

/// Candidates a tile gathers before its cells pick among them and its bounds tighten
/// (`CAPACITY` in shaders/assign.wgsl: the workgroup's list).
pub const CAPACITY: usize = 256;

/// The seed's bound (step 2): its keys to the four corners of `[lo, hi]` and the largest.
fn corner_bound<N: LatticeNorm>(
    p0: LatticePoint,
    lo: LatticePoint,
    hi: LatticePoint,
) -> ([(LatticePoint, u64); 4], u64) {
    let corners = [lo, [lo[0], hi[1]], [hi[0], lo[1]], hi];
    let corner_keys = corners.map(|c| (c, key::<N>(p0, c)));
    let bound = corner_keys.iter().map(|&(_, k)| k).max().unwrap_or(0);
    (corner_keys, bound)
}

/// Every vehicle that can own a cell whose centre lies in `[lo, hi]`, from the seed `v0`, in
/// one list: those within the seed's bound of some corner (L2) or of the rectangle (L1,
/// L∞), from the bucket rows and columns that bound reaches. The L1/L∞ row walks
/// (`cpu::norm_rows`) scan it per segment; the tiles of [`tile_owners`] gather the same
/// vehicles in rounds that tighten the bound.
pub fn candidates<N: LatticeNorm + 'static>(
    buckets: &Buckets,
    positions: &[LatticePoint],
    lo: LatticePoint,
    hi: LatticePoint,
    v0: u32,
    out: &mut Vec<u32>,
) {
    out.clear();
    let (corner_keys, bound) = corner_bound::<N>(positions[v0 as usize], lo, hi);
    let reach = N::radius(bound);
    let l2 = N::NORM == Norm::L2;
    let by0 = buckets.coordinate(i64::from(lo[1]) - reach, 1);
    let by1 = buckets.coordinate(i64::from(hi[1]) + reach, 1);
    for by in by0..=by1 {
        let Some((bx0, bx1)) = row_columns::<N>(buckets, by, lo, hi, &corner_keys, bound) else {
            continue;
        };
        for bx in bx0..=bx1 {
            out.extend(buckets.bucket(bx, by).iter().filter(|&&v| {
                let p = positions[v as usize];
                if l2 {
                    corner_keys.iter().any(|&(c, k)| key::<N>(p, c) <= k)
                } else {
                    key_to_rect::<N>(p, lo, hi) <= bound
                }
            }));
        }
    }
}

/// What [`tile_owners`] did for one tile.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TileWork {
    /// Candidates gathered over all rounds (each scanned by every cell of the tile).
    pub candidates: usize,
    /// Rounds of at most [`CAPACITY`] candidates.
    pub rounds: usize,
    /// Vehicles read from the bucket lists (each tested against the bounds).
    pub reads: usize,
}

/// Steps 2 to 4 for the tile whose cell centres span `[lo, hi]`, from the seed `v0`:
/// `cells` holds the tile's inside cells' centres and receives their owners (`best`,
/// `(key, vehicle)`, starts at `(u64::MAX, u32::MAX)`). The bucket rows the seed's bound
/// reaches are read in order; the vehicles that pass the tests are gathered in rounds of
/// [`CAPACITY`], and each round's cells pick among them. After each round the bounds
/// tighten: every owner lies within the worst cell's best key of the tile (`reach`,
/// which also cuts the rows and columns read next), and the best whose farthest corner is
/// nearest replaces the seed when its corner keys are smaller. Twin of steps 2 to 4 in
/// shaders/assign.wgsl (which splits the rows over its lanes, so its rounds hold other
/// candidates; the owners are the same).
#[allow(clippy::too_many_arguments)]
pub fn tile_owners<N: LatticeNorm + 'static>(
    buckets: &Buckets,
    positions: &[LatticePoint],
    lo: LatticePoint,
    hi: LatticePoint,
    v0: u32,
    cells: &[LatticePoint],
    best: &mut [(u64, u32)],
    list: &mut Vec<u32>,
) -> TileWork {
    let (mut corner_keys, mut bound) = corner_bound::<N>(positions[v0 as usize], lo, hi);
    let mut reach = u64::MAX;
    let mut work = TileWork::default();
    let l2 = N::NORM == Norm::L2;
    let radius = N::radius(bound);
    let by0 = buckets.coordinate(i64::from(lo[1]) - radius, 1);
    let by1 = buckets.coordinate(i64::from(hi[1]) + radius, 1);
    list.clear();
    // Picks among the round's candidates, then tightens the bounds.
    let mut round = |list: &mut Vec<u32>,
                     corner_keys: &mut [(LatticePoint, u64); 4],
                     bound: &mut u64,
                     reach: &mut u64| {
        work.candidates += list.len();
        work.rounds += 1;
        for (&c, b) in cells.iter().zip(best.iter_mut()) {
            for &v in list.iter() {
                let d = key::<N>(positions[v as usize], c);
                if (d, v) < *b {
                    *b = (d, v);
                }
            }
        }
        list.clear();
        *reach = best.iter().map(|b| b.0).max().unwrap_or(u64::MAX);
        let proposal = best
            .iter()
            .filter(|b| b.1 != u32::MAX)
            .map(|b| {
                let (keys, bound) = corner_bound::<N>(positions[b.1 as usize], lo, hi);
                (bound, keys)
            })
            .min_by_key(|&(bound, _)| bound);
        if let Some((b1, keys)) = proposal {
            if b1 < *bound {
                *bound = b1;
                *corner_keys = keys;
            }
        }
    };
    // The rows nearest the centre's first, each read outward from the centre's column,
    // alternately to the right and to the left (the shader's order, without its lanes).
    let row_c = buckets
        .coordinate((i64::from(lo[1]) + i64::from(hi[1])) / 2, 1)
        .clamp(by0, by1);
    let col_c = buckets.coordinate((i64::from(lo[0]) + i64::from(hi[0])) / 2, 0);
    let turns = 2 * (row_c - by0).max(by1 - row_c) + 1;
    let mut reads = 0;
    for turn in 0..turns {
        let (up, offset) = (turn & 1 == 1, turn.div_ceil(2));
        if (up && offset > by1 - row_c) || (!up && offset > row_c - by0) {
            continue;
        }
        let by = if up { row_c + offset } else { row_c - offset };
        let Some((bx0, bx1)) = cut_columns::<N>(buckets, by, lo, hi, &corner_keys, bound, reach)
        else {
            continue;
        };
        let start = |bx: u32| buckets.starts[(by * buckets.cols + bx) as usize] as usize;
        let (mut low, split, mut end) = (start(bx0), start(col_c.clamp(bx0, bx1)), start(bx1 + 1));
        let (mut k, mut top, mut left) = (split, split, false);
        while k < end || top > low {
            reads += 1;
            left = !left;
            if k >= end {
                left = true;
            } else if top <= low {
                left = false;
            }
            let v = if left {
                top -= 1;
                buckets.vehicles[top]
            } else {
                k += 1;
                buckets.vehicles[k - 1]
            };
            let p = positions[v as usize];
            let may_own = if l2 {
                corner_keys.iter().any(|&(c, k)| key::<N>(p, c) <= k)
            } else {
                key_to_rect::<N>(p, lo, hi) <= bound
            };
            if may_own && key_to_rect::<N>(p, lo, hi) <= reach {
                list.push(v);
                if list.len() == CAPACITY {
                    round(list, &mut corner_keys, &mut bound, &mut reach);
                    // The rest of the row, cut to the tightened bounds.
                    match cut_columns::<N>(buckets, by, lo, hi, &corner_keys, bound, reach) {
                        Some((c0, c1)) => {
                            let (first, last) = (start(c0), start(c1 + 1));
                            (k, end, low, top) =
                                (k.max(first), end.min(last), low.max(first), top.min(last));
                        }
                        None => (k, top) = (end, low),
                    }
                }
            }
        }
    }
    if !list.is_empty() {
        round(list, &mut corner_keys, &mut bound, &mut reach);
    }
    work.reads = reads;
    work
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

/// The columns `(first, last)` of row `by` that can hold a candidate ([`row_columns`]),
/// cut to those within `reach` (a key) of `[lo, hi]`, or `None`. Twin of `cut_columns` in
/// shaders/assign.wgsl.
fn cut_columns<N: LatticeNorm + 'static>(
    buckets: &Buckets,
    by: u32,
    lo: LatticePoint,
    hi: LatticePoint,
    corner_keys: &[(LatticePoint, u64); 4],
    bound: u64,
    reach: u64,
) -> Option<(u32, u32)> {
    let (bx0, bx1) = row_columns::<N>(buckets, by, lo, hi, corner_keys, bound)?;
    if reach == u64::MAX {
        return Some((bx0, bx1));
    }
    let r = N::radius(reach);
    if row_gap_to_band(buckets, lo, hi, by) > r as u64 {
        return None;
    }
    let (bx0, bx1) = (
        bx0.max(buckets.coordinate(i64::from(lo[0]) - r, 0)),
        bx1.min(buckets.coordinate(i64::from(hi[0]) + r, 0)),
    );
    (bx0 <= bx1).then_some((bx0, bx1))
}

/// The gap along y between bucket row `by` and the tile's rows `[lo.y, hi.y]` (0 where
/// they meet). Twin of `band_gap` in shaders/assign.wgsl.
fn row_gap_to_band(buckets: &Buckets, lo: LatticePoint, hi: LatticePoint, by: u32) -> u64 {
    let size = i64::from(buckets.size);
    let band0 = i64::from(buckets.origin[1]) + i64::from(by) * size;
    let band1 = band0 + size - 1;
    if by + 1 < buckets.rows && i64::from(lo[1]) > band1 {
        (i64::from(lo[1]) - band1) as u64
    } else if by > 0 && i64::from(hi[1]) < band0 {
        (band0 - i64::from(hi[1])) as u64
    } else {
        0
    }
}

/// Writes the owner of every inside cell of `owners` (a `width × height` grid, row-major),
/// under the norm `params.metric`.
pub fn assign(params: &Params, owners: &mut [u32], positions: &[LatticePoint], buckets: &Buckets) {
    assign_counted(params, owners, positions, buckets);
}

/// [`assign`], returning what each tile with an inside cell did, tiles in row-major order.
pub fn assign_counted(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
) -> Vec<TileWork> {
    match params.metric {
        metric::kind::L1 => assign_with::<L1>(params, owners, positions, buckets),
        metric::kind::LINF => assign_with::<metric::Linf>(params, owners, positions, buckets),
        _ => assign_with::<L2>(params, owners, positions, buckets),
    }
}

fn assign_with<N: LatticeNorm + 'static>(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
) -> Vec<TileWork> {
    let (width, height) = (params.width, params.height);
    let band = (TILE * width) as usize;
    let works: Vec<Vec<TileWork>> = owners
        .par_chunks_mut(band)
        .enumerate()
        .map(|(ty, rows)| {
            let mut works = Vec::new();
            let (mut list, mut cells, mut best) = (Vec::new(), Vec::new(), Vec::new());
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
                let centre = [
                    ((i64::from(lo[0]) + i64::from(hi[0])) / 2) as i32,
                    ((i64::from(lo[1]) + i64::from(hi[1])) / 2) as i32,
                ];
                // Step 1: the previous owner nearest the centre, else the ring search.
                let previous = (j0..j1)
                    .flat_map(|j| {
                        let row = &rows[((j - j0) * width) as usize..][..width as usize];
                        row[i0 as usize..i1 as usize].to_vec()
                    })
                    .filter(|&o| (o as usize) < positions.len())
                    .min_by_key(|&o| (key::<N>(positions[o as usize], centre), o));
                let v0 = previous.unwrap_or_else(|| seed::<N>(buckets, positions, centre));
                cells.clear();
                for j in j0..j1 {
                    let row = &rows[((j - j0) * width) as usize..][..width as usize];
                    for i in i0..i1 {
                        if row[i as usize] != OUTSIDE {
                            cells.push([Grid::centre_lattice(i), Grid::centre_lattice(j)]);
                        }
                    }
                }
                best.clear();
                best.resize(cells.len(), (u64::MAX, u32::MAX));
                works.push(tile_owners::<N>(
                    buckets, positions, lo, hi, v0, &cells, &mut best, &mut list,
                ));
                let mut picked = best.iter();
                for j in j0..j1 {
                    let row = &mut rows[((j - j0) * width) as usize..][..width as usize];
                    for cell in &mut row[i0 as usize..i1 as usize] {
                        if *cell != OUTSIDE {
                            *cell = picked.next().map_or(u32::MAX, |b| b.1);
                        }
                    }
                }
            }
            works
        })
        .collect();
    works.concat()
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
