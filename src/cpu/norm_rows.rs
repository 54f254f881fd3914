//! The CPU assignment under the L1 and L∞ norms: each row of a segment of cells walked
//! from owner to owner, one scan of the segment's candidates per step instead of one per
//! cell. The same owners as the twin (`assign.rs`) and brute force: the nearest vehicle,
//! ties to the lowest index.
//!
//! # How it works
//! The grid is cut into segments of [`SEGMENT_ROWS`] × [`SEGMENT_COLS`] cells; bands of
//! [`SEGMENT_ROWS`] rows run in parallel. For a segment whose cell centres span the lattice
//! rectangle `R`:
//! 1. *Seed*: of the previous owners of the segment's cells (the owner grid still holds
//!    the last evaluation's), the one nearest the centre of `R`; without one, the twin's
//!    ring search of the buckets (`assign::seed`).
//! 2. *Candidates*: the twin's bucket search for the rectangle `R` (`assign::candidates`):
//!    a vehicle `v` can own a cell `q` of `R` only if `d(v, q) ≤ d(v0, q) ≤ D0`, the seed's
//!    largest distance to a corner of `R` (the farthest point of a rectangle is a corner
//!    under any norm), so only if `v` is within `D0` of `R`; the search gathers those from
//!    the bucket rows and columns that bound reaches. This bound holds for every norm, so
//!    the candidates hold every owner of the segment's cells.
//! 3. *Walk* each row of the segment at lattice height `Y`. Along it, vehicle `v` at
//!    `(px, py)` has the key `k_v(X) = |X − px| + |Y − py|` (L1: a V in `X` raised by a
//!    constant) or `max(|X − px|, |Y − py|)` (L∞: a V with a flat bottom), the metric's exact
//!    integer key (`metric.rs`) at the cell centre `X = i·S + S/2` (`S` = `SUBCELL` lattice
//!    units per cell, `Grid::centre_lattice`). At a cell `X` one scan of the candidates
//!    gives the owner `o` (the smallest `(k_v(X), v)`) and each other candidate's margin
//!    `m_b = k_b(X) − k_o(X) − [b < o]` (at least 0: a lower index that ties would have
//!    won); `o` keeps beating `b` (strictly, or on a tie with `b > o`) at `X + t` while
//!    `h_b = k_b − k_o` has fallen by at most `m_b` from `X` to `X + t`. Two bounds give a
//!    `t_b` up to which that holds for every `t ≤ t_b`:
//!    - *Lipschitz*: each key changes by at most `t` when `X` moves by `t` (`|X − px|`
//!      does, and so do a sum with a constant and a maximum with one), so `h_b` by at most
//!      `2t`: it holds for `t ≤ m_b / 2`.
//!    - *Pieces*: each key is linear, with slope −1, 0 or 1, between its breakpoints
//!      (L1: `px`; L∞: `px ± |Y − py|`), so `h_b` is linear with slope `s` up to the first
//!      breakpoint `E` of either key after `X`: it holds for `t ≤ E − X` when `s ≥ 0`,
//!      and for `t ≤ min(E − X, m_b / |s|)` otherwise.
//!
//!    `t_b` is the larger of the two (integer divisions round down, so both stay within
//!    what holds). Hence `o` owns the next `min_b t_b / S` cells as well, without looking
//!    at them, and the walk scans again at the first cell after those: at the next
//!    breakpoint where two Vs run parallel, at the boundary itself where they slope
//!    against each other. A row of a segment costs a scan per step, a few steps per run
//!    of one owner, and a write per cell.
//!
//! Only inside cells are written; the walk itself does not look at which cells are inside
//! (a run may cross outside cells, which keep `OUTSIDE`). All arithmetic is on `u64` and
//! `i64` lattice distances below 2^32, as the twin's keys. The L2 norm's key is the
//! squared distance, which this bound does not cover: under L2 [`assign`] runs the twin.

use rayon::prelude::*;

use crate::buckets::Buckets;
use crate::cpu::assign::{candidates, seed};
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric::{self, key, LatticeNorm, Linf, Norm, L1};
use crate::shader_data::{Params, OUTSIDE, TILE};

/// Rows per segment: the unit of parallel work.
pub const SEGMENT_ROWS: u32 = TILE;
/// Columns per segment: wider than the twin's tiles, since a row's cost grows with the
/// runs it crosses, not with its cells; the candidate bound grows with the segment too.
pub const SEGMENT_COLS: u32 = 32;

/// Writes the owner of every inside cell of `owners` (a `width × height` grid, row-major),
/// under the norm `params.metric`, and returns the number of candidate scans made (one per
/// step of a walk; at most one per inside cell or so, fewer where runs are long). Under L2,
/// the twin (`assign::assign`) and 0 scans.
pub fn assign(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
) -> u64 {
    match params.metric {
        metric::kind::L1 => assign_with::<L1>(params, owners, positions, buckets),
        metric::kind::LINF => assign_with::<Linf>(params, owners, positions, buckets),
        _ => {
            crate::cpu::assign::assign(params, owners, positions, buckets);
            0
        }
    }
}

/// One candidate along a row: lattice `x`, distance along `y` to the row, index.
#[derive(Clone, Copy)]
struct Candidate {
    px: i64,
    dy: u64,
    v: u32,
}

fn assign_with<N: LatticeNorm + 'static>(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
) -> u64 {
    let (width, height) = (params.width, params.height);
    let band = (SEGMENT_ROWS * width) as usize;
    owners
        .par_chunks_mut(band)
        .enumerate()
        .map(|(t, rows)| {
            let (mut list, mut row) = (Vec::new(), Vec::new());
            let mut scans = 0u64;
            let j0 = t as u32 * SEGMENT_ROWS;
            let j1 = (j0 + SEGMENT_ROWS).min(height);
            for i0 in (0..width).step_by(SEGMENT_COLS as usize) {
                let i1 = (i0 + SEGMENT_COLS).min(width);
                let cells =
                    |j: u32| &rows[((j - j0) * width + i0) as usize..][..(i1 - i0) as usize];
                if !(j0..j1).any(|j| cells(j).iter().any(|&o| o != OUTSIDE)) {
                    continue;
                }
                let lo = [Grid::centre_lattice(i0), Grid::centre_lattice(j0)];
                let hi = [Grid::centre_lattice(i1 - 1), Grid::centre_lattice(j1 - 1)];
                let centre = [
                    ((i64::from(lo[0]) + i64::from(hi[0])) / 2) as i32,
                    ((i64::from(lo[1]) + i64::from(hi[1])) / 2) as i32,
                ];
                // Step 1: the previous owner nearest the centre (each run of one previous
                // owner looked at once), else the ring search.
                let mut best: Option<(u64, u32)> = None;
                for j in j0..j1 {
                    let mut last = OUTSIDE;
                    for &o in cells(j) {
                        if o != last && (o as usize) < positions.len() {
                            let k = (key::<N>(positions[o as usize], centre), o);
                            best = Some(best.map_or(k, |b| b.min(k)));
                        }
                        last = o;
                    }
                }
                let v0 = match best {
                    Some((_, o)) => o,
                    None => seed::<N>(buckets, positions, centre),
                };
                // Step 2.
                candidates::<N>(buckets, positions, lo, hi, v0, &mut list);
                // Step 3, row by row.
                for j in j0..j1 {
                    let y = i64::from(Grid::centre_lattice(j));
                    row.clear();
                    row.extend(list.iter().map(|&v| {
                        let p = positions[v as usize];
                        Candidate {
                            px: i64::from(p[0]),
                            dy: (y - i64::from(p[1])).unsigned_abs(),
                            v,
                        }
                    }));
                    let out = &mut rows[((j - j0) * width) as usize..][..width as usize];
                    scans += walk::<N>(&row, i0, i1, out);
                }
            }
            scans
        })
        .sum()
}

/// Step 3 along one row: the owners of cells `[i0, i1)` among `row`, written into the
/// inside cells of `out` (the whole row); returns the scans made.
#[inline(never)]
fn walk<N: LatticeNorm>(row: &[Candidate], i0: u32, i1: u32, out: &mut [u32]) -> u64 {
    let mut scans = 0;
    let Some(&first) = row.first() else {
        // No candidate (never so for a vehicle in the buckets): no owner, as the twin says.
        for cell in &mut out[i0 as usize..i1 as usize] {
            if *cell != OUTSIDE {
                *cell = u32::MAX;
            }
        }
        return scans;
    };
    let mut i = i0;
    while i < i1 {
        let x = i64::from(Grid::centre_lattice(i));
        let key_at = |c: &Candidate| N::key((x - c.px).unsigned_abs(), c.dy);
        let (mut best_key, mut o) = (key_at(&first), first);
        for c in &row[1..] {
            let key = key_at(c);
            if (key, c.v) < (best_key, o.v) {
                (best_key, o) = (key, *c);
            }
        }
        let (slope_o, end_o) = piece::<N>(&o, x);
        // How far right of x (lattice units) the owner keeps beating every rival.
        let mut reach = i64::MAX;
        for c in row.iter().filter(|c| c.v != o.v) {
            // key > best_key when c.v < o.v (else c would own the cell): no underflow.
            let margin = (key_at(c) - best_key - u64::from(c.v < o.v)) as i64;
            if margin / 2 >= reach {
                // The Lipschitz bound alone reaches as far: c cannot shorten the reach.
                continue;
            }
            let (slope_c, end_c) = piece::<N>(c, x);
            let (slope, end) = (slope_c - slope_o, end_c.min(end_o) - x);
            let along = if slope >= 0 {
                end
            } else {
                end.min(margin / -slope)
            };
            reach = reach.min(along.max(margin / 2));
        }
        scans += 1;
        let more = (reach / SUBCELL) as u64;
        let end = (u64::from(i) + 1 + more).min(u64::from(i1)) as u32;
        for cell in &mut out[i as usize..end as usize] {
            if *cell != OUTSIDE {
                *cell = o.v;
            }
        }
        i = end;
    }
    scans
}

/// The slope of `c`'s key along the row just right of `x` (−1, 0 or 1) and where that
/// linear piece ends: the key's next breakpoint after `x` (`i64::MAX` for none). L1: the
/// V's bottom `px`; L∞: the flat bottom's ends `px ± dy`.
fn piece<N: LatticeNorm>(c: &Candidate, x: i64) -> (i64, i64) {
    let (u, dy) = (x - c.px, c.dy as i64);
    if N::NORM == Norm::Linf {
        if u >= dy {
            (1, i64::MAX)
        } else if u >= -dy {
            (0, c.px + dy)
        } else {
            (-1, c.px - dy)
        }
    } else if u >= 0 {
        (1, i64::MAX)
    } else {
        (-1, c.px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::assign::assign_brute_force;
    use crate::rng::SplitMix64;

    /// The first cell where two owner grids differ, with both owners.
    fn first_difference(a: &[u32], b: &[u32]) -> Option<(usize, u32, u32)> {
        a.iter()
            .zip(b)
            .position(|(x, y)| x != y)
            .map(|k| (k, a[k], b[k]))
            .or_else(|| (a.len() != b.len()).then_some((a.len().min(b.len()), 0, 0)))
    }

    /// `n` vehicles on a `w × h` grid laid out by `layout`: 0 random, 1 clustered, 2 many
    /// coincident, 3 collinear along a row, a column and a diagonal, 4 on cell centres and
    /// edges (ties everywhere).
    fn layout(rng: &mut SplitMix64, layout: u64, n: usize, w: u32, h: u32) -> Vec<LatticePoint> {
        let mut r = |m: u64| (rng.next_u64() % m.max(1)) as i64;
        let (wl, hl) = (i64::from(w) * SUBCELL, i64::from(h) * SUBCELL);
        let mut out = Vec::new();
        let (cx, cy) = (r(wl as u64), r(hl as u64));
        let (ax, ay) = (r(wl as u64), r(hl as u64));
        for k in 0..n {
            let p = match layout {
                0 => [r(wl as u64 + 1), r(hl as u64 + 1)],
                1 => [cx + r(3 * SUBCELL as u64), cy + r(3 * SUBCELL as u64)],
                2 => [[cx, cy], [ax, ay]][k % 2],
                3 => match k % 3 {
                    0 => [r(wl as u64), cy],
                    1 => [cx, r(hl as u64)],
                    _ => {
                        let t = r(w.min(h) as u64) * SUBCELL;
                        [t, t]
                    }
                },
                _ => [
                    r(u64::from(w) + 1) * SUBCELL + r(2) * (SUBCELL / 2),
                    r(u64::from(h) + 1) * SUBCELL + r(2) * (SUBCELL / 2),
                ],
            };
            out.push([p[0].clamp(0, wl) as i32, p[1].clamp(0, hl) as i32]);
        }
        out
    }

    #[test]
    fn owners_equal_brute_force_and_the_twin() {
        let mut rng = SplitMix64::new(14);
        for case in 0..240u64 {
            let (w, h) = (
                1 + (rng.next_u64() % 75) as u32,
                1 + (rng.next_u64() % 75) as u32,
            );
            let n = 1 + (rng.next_u64() % [2, 12, 90][(case % 3) as usize]) as usize;
            let metric = [metric::kind::L1, metric::kind::LINF][(case / 3 % 2) as usize];
            let params = Params {
                width: w,
                height: h,
                vehicle_count: n as u32,
                metric,
                ..Params::default()
            };
            // Some cells outside (holes), in blocks and one by one.
            let (hx, hy) = (rng.next_u64() % u64::from(w), rng.next_u64() % u64::from(h));
            let grid: Vec<u32> = (0..w * h)
                .map(|k| {
                    let (i, j) = (u64::from(k % w), u64::from(k / w));
                    let hole = case % 4 == 1 && i.abs_diff(hx) < 5 && j.abs_diff(hy) < 4;
                    let speck = case % 4 == 2 && rng.next_u64() % 7 == 0;
                    if hole || speck {
                        OUTSIDE
                    } else {
                        0
                    }
                })
                .collect();
            let mut positions = layout(&mut rng, case / 6 % 5, n, w, h);
            // Twice: without previous owners (the ring search seeds), then after a move
            // (previous owners seed).
            let (mut walked, mut twin) = (grid.clone(), grid.clone());
            for step in 0..2 {
                let buckets = Buckets::build(&positions);
                let mut expected = grid.clone();
                assign_brute_force(&params, &mut expected, &positions);
                assign(&params, &mut walked, &positions, &buckets);
                crate::cpu::assign::assign(&params, &mut twin, &positions, &buckets);
                let what =
                    format!("case {case} step {step}: {w}×{h}, {n} vehicles, metric {metric}");
                assert_eq!(first_difference(&walked, &expected), None, "{what}");
                assert_eq!(first_difference(&twin, &expected), None, "{what} (twin)");
                for p in &mut positions {
                    p[0] = (p[0] + (rng.next_u64() % 200_000) as i32 - 100_000)
                        .clamp(0, (w << 16) as i32);
                }
            }
        }
    }

    #[test]
    fn the_comparison_catches_a_wrong_owner() {
        let a = vec![0, 1, 1, OUTSIDE, 2];
        assert_eq!(first_difference(&a, &a.clone()), None);
        let mut b = a.clone();
        b[2] = 0;
        assert_eq!(first_difference(&a, &b), Some((2, 1, 0)));
        assert_eq!(first_difference(&a, &a[..4]), Some((4, 0, 0)));
    }

    #[test]
    fn long_runs_take_few_scans() {
        // Two vehicles on a 200 × 200 grid: every row is two runs, a few scans each, far
        // fewer than its cells.
        for metric in [metric::kind::L1, metric::kind::LINF] {
            let (w, h) = (200, 200);
            let params = Params {
                width: w,
                height: h,
                vehicle_count: 2,
                metric,
                ..Params::default()
            };
            let positions = vec![[30 << 16, 70 << 16], [150 << 16, 90 << 16]];
            let buckets = Buckets::build(&positions);
            let mut owners = vec![0; (w * h) as usize];
            let scans = assign(&params, &mut owners, &positions, &buckets);
            let mut expected = vec![0; (w * h) as usize];
            assign_brute_force(&params, &mut expected, &positions);
            assert_eq!(first_difference(&owners, &expected), None);
            let segment_rows = u64::from(h) * u64::from(w.div_ceil(SEGMENT_COLS));
            assert!(scans >= segment_rows, "{scans}");
            assert!(
                scans < u64::from(w * h) / 8,
                "metric {metric}: {scans} scans"
            );
        }
    }
}
