//! The CPU backend's fast path: exact owners by row envelopes, and the squared cost's sums
//! per run of cells from the moments of the (static) density.
//!
//! # How it works
//! Cells are taken in square tiles of side `T` (chosen per run from the cells per vehicle).
//! For each tile the candidate vehicles come from `assign::candidates` (the same exact
//! bound as the twin). Along one row of the tile, at lattice height `Y`, vehicle v's squared
//! distance to the centre `X` is `X² − 2·px_v·X + K_v` with `K_v = px_v² + (Y − py_v)²`:
//! dropping the common `X²`, each vehicle is a line in `X`, and the owners along the row
//! follow the lower envelope of those lines. For two lines with `px_a < px_b`, `b` beats `a`
//! (strictly nearer, or as near with the lower index) on a suffix of the row, from a cell
//! `t_ab` computed exactly in 128-bit integers; the usual convex-hull stack over these
//! discrete thresholds leaves, in order, the vehicles that own a cell and the cells where
//! ownership passes on. That is exactly the brute-force owner of every cell, ties included,
//! at a cost per row that grows with the tile's candidates, not with the cells.
//!
//! For the squared cost each run of cells `[a, b)` of one owner needs `Σw`, `Σw·o` and
//! `Σw·|o|²` (o the cell's offset from the vehicle, cell units). The loop that writes the
//! run's owners also sums `M0 = Σw`, `M1 = Σw·m`, `M2 = Σw·m²` in `f64` (w the packed
//! density, evaluated once per run; m the column within the tile); the offsets are
//! `o = (m + dx, dy)` with `dx`, `dy` constant on the run, so the sums follow in a few
//! multiply-adds per run, with no per-cell distance or cost evaluation. Each tile's
//! per-vehicle sums are added in `f64` in a fixed order, converted to the fixed-point format
//! of `fixed.rs` and merged by integer addition, so the result does not depend on the
//! thread count.
//!
//! Memory: the owner grid and the density, 4 bytes each: 8 bytes per cell.

use rayon::prelude::*;

use crate::backend::FixedSums;
use crate::buckets::Buckets;
use crate::cpu::assign::candidates;
use crate::density::{density_at, PackedDensity};
use crate::fixed::to_fixed_f64;
use crate::grid::{Grid, LatticePoint, SUBCELL};
use crate::metric::L2;
use crate::shader_data::{sum, Params, OUTSIDE, SUM_COUNT};

/// Whether the fast path computes `problem`: the squared cost under the L2 metric over a
/// density that does not change in time (its values are made once per run).
pub fn applies(problem: &crate::problem::Problem) -> bool {
    problem.cost.spec == crate::cost::Cost::Squared
        && problem.metric == crate::metric::Norm::L2
        && problem.density.is_static()
}

/// Tile side for `vehicles` vehicles on `cells` inside cells: about one mean Voronoi cell
/// across (the smallest power of two at least `sqrt(cells / vehicles)`), from 8 to 64 —
/// the best of 8, 16, 32 and 64 at 16, 1,000 and 100,000 vehicles on a 1024² grid
/// (docs/PERFORMANCE.md). `COVGRID_TILE` overrides it, for benchmarking; results do not
/// depend on it.
pub fn tile_side(cells: u64, vehicles: usize) -> u32 {
    if let Some(t) = std::env::var("COVGRID_TILE")
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    {
        return t.clamp(1, 256);
    }
    let side = (cells as f64 / vehicles.max(1) as f64).sqrt();
    let mut t = 8u32;
    while t < 64 && f64::from(t) < side {
        t *= 2;
    }
    t
}

/// The packed density at every cell centre (zero outside the domain), made once per run:
/// the fast path's only per-cell state beside the owner grid.
pub struct Weights {
    tile: u32,
    width: usize,
    w: Vec<f32>,
}

impl Weights {
    /// φ for the inside cells of `owners` (`OUTSIDE` elsewhere), for tiles of side `tile`.
    pub fn new(params: &Params, density: &PackedDensity, owners: &[u32], tile: u32) -> Weights {
        let width = params.width as usize;
        let mut w = vec![0f32; owners.len()];
        w.par_chunks_mut(width).enumerate().for_each(|(j, row)| {
            let inside = &owners[j * width..][..width];
            for (i, (w, &o)) in row.iter_mut().zip(inside).enumerate() {
                if o != OUTSIDE {
                    *w = density_at(params, density, i as u32, j as u32);
                }
            }
        });
        Weights { tile, width, w }
    }
}

/// One vehicle's line along a row: `L(X) = k − 2·px·X`.
#[derive(Clone, Copy)]
struct Line {
    px: i64,
    k: i64,
    v: u32,
}

/// The first column `i` (cell centre `X_i = i·S + S/2`) at which `b` beats `a`, for
/// `a.px < b.px`: `L_b < L_a`, or equal with `b`'s lower index; exact, but clamped to
/// `[i0, i1 + 1]` (every value at or below `i0` acts alike, and so does every value past `i1`).
fn takes_over(a: &Line, b: &Line, i0: i64, i1: i64) -> i64 {
    // L_b − L_a = N − Dn·X with N = k_b − k_a, Dn = 2(px_b − px_a) > 0, and
    // Dn·(S·i + S/2) > N  ⇔  i > (N − Dn·S/2) / (Dn·S). All fit in i64 (|N| < 2^62).
    let dn = 2 * (b.px - a.px);
    let num = (b.k - a.k) - dn * (SUBCELL / 2);
    let den = dn * SUBCELL;
    // An f64 estimate of num / den (truncated: off by at most one or two), then exact
    // correction to the floor.
    let estimate = (num as f64 / den as f64).trunc();
    if estimate < (i0 - 2) as f64 {
        return i0;
    }
    if estimate > (i1 + 2) as f64 {
        return i1 + 1;
    }
    let mut q = estimate as i64;
    let (num, den) = (i128::from(num), i128::from(den));
    while i128::from(q) * den > num {
        q -= 1;
    }
    while i128::from(q + 1) * den <= num {
        q += 1;
    }
    let exact = i128::from(q) * den == num;
    let t = if exact && b.v < a.v { q } else { q + 1 };
    t.clamp(i0, i1 + 1)
}

/// The owners of columns `[i0, i1)` of the row at lattice height `y`, as runs
/// `(start, end, vehicle)`, from `sorted` candidates (ascending `px`, then index).
fn row_envelope(
    all: &[(LatticePoint, u32)],
    y: i32,
    i0: i64,
    i1: i64,
    near: &mut Vec<(LatticePoint, u32)>,
    hull: &mut Vec<(Line, i64)>,
    runs: &mut Vec<(i64, i64, u32)>,
) {
    // Prune first, as assign::candidates does for the tile, now for this row's segment:
    // with v0 the candidate nearest the segment's middle and D its distance to the farther
    // end, only candidates within D of the segment can own one of its cells.
    let (x0, x1) = (
        i64::from(Grid::centre_lattice(i0 as u32)),
        i64::from(Grid::centre_lattice(i1 as u32 - 1)),
    );
    let y = i64::from(y);
    let d2 = |p: LatticePoint, x: i64| {
        let (dx, dy) = (i64::from(p[0]) - x, i64::from(p[1]) - y);
        (dx * dx + dy * dy) as u64
    };
    let middle = (x0 + x1) / 2;
    let v0 = all
        .iter()
        .min_by_key(|(p, v)| (d2(*p, middle), *v))
        .expect("a tile has candidates")
        .0;
    let bound = d2(v0, x0).max(d2(v0, x1));
    near.clear();
    near.extend(all.iter().filter(|(p, _)| {
        let gap = (x0 - i64::from(p[0])).max(i64::from(p[0]) - x1).max(0);
        let dy = i64::from(p[1]) - y;
        (gap * gap + dy * dy) as u64 <= bound
    }));
    let sorted = &near[..];
    let y = y as i32;
    hull.clear();
    let mut k = 0;
    while k < sorted.len() {
        // Of the candidates sharing one px, only the nearest (then lowest index) can own.
        let px = sorted[k].0[0];
        let mut best: Option<Line> = None;
        while k < sorted.len() && sorted[k].0[0] == px {
            let (p, v) = sorted[k];
            let dy = i64::from(y) - i64::from(p[1]);
            let line = Line {
                px: i64::from(px),
                k: i64::from(px) * i64::from(px) + dy * dy,
                v,
            };
            if best.is_none_or(|b| (line.k, line.v) < (b.k, b.v)) {
                best = Some(line);
            }
            k += 1;
        }
        let line = best.expect("at least one candidate in the group");
        // Pop lines that own no column: b (top) owns [t_ab, t_bc) among a, b, c.
        let mut from = i0;
        while let Some(&(top, top_from)) = hull.last() {
            let t = takes_over(&top, &line, i0, i1);
            if t <= top_from {
                hull.pop();
                continue;
            }
            from = t;
            break;
        }
        if from < i1 {
            hull.push((line, if hull.is_empty() { i0 } else { from }));
        }
    }
    runs.clear();
    for (n, &(line, start)) in hull.iter().enumerate() {
        let end = hull.get(n + 1).map_or(i1, |&(_, s)| s);
        if start < end {
            runs.push((start, end, line.v));
        }
    }
}

/// Per-vehicle sums of one tile, in `f64`, keyed by vehicle.
type TileSums = Vec<(u32, [f64; SUM_COUNT], u32)>;

/// Assigns every inside cell and reduces the squared-cost sums (see the module docs).
pub fn assign_reduce_squared(
    params: &Params,
    owners: &mut [u32],
    positions: &[LatticePoint],
    buckets: &Buckets,
    weights: &Weights,
) -> Vec<FixedSums> {
    let (width, height) = (params.width, params.height);
    let tile = weights.tile;
    let band = (tile * width) as usize;
    let sub = SUBCELL as f64;
    let tiles: Vec<TileSums> = owners
        .par_chunks_mut(band)
        .enumerate()
        .flat_map_iter(|(ty, rows)| {
            let j0 = ty as u32 * tile;
            let j1 = (j0 + tile).min(height);
            let mut list = Vec::new();
            let mut sorted = Vec::new();
            let (mut near, mut hull, mut runs) = (Vec::new(), Vec::new(), Vec::new());
            let mut out = Vec::new();
            for i0 in (0..width).step_by(tile as usize) {
                let i1 = (i0 + tile).min(width);
                let lo = [Grid::centre_lattice(i0), Grid::centre_lattice(j0)];
                let hi = [Grid::centre_lattice(i1 - 1), Grid::centre_lattice(j1 - 1)];
                let inside = (j0..j1).any(|j| {
                    rows[((j - j0) * width) as usize..][i0 as usize..i1 as usize]
                        .iter()
                        .any(|&o| o != OUTSIDE)
                });
                if !inside {
                    continue;
                }
                candidates::<L2>(buckets, positions, lo, hi, &mut list);
                sorted.clear();
                sorted.extend(list.iter().map(|&v| (positions[v as usize], v)));
                sorted.sort_unstable_by_key(|&(p, v)| (p[0], v));
                let mut sums: TileSums = Vec::new();
                for j in j0..j1 {
                    let y = Grid::centre_lattice(j);
                    row_envelope(
                        &sorted,
                        y,
                        i64::from(i0),
                        i64::from(i1),
                        &mut near,
                        &mut hull,
                        &mut runs,
                    );
                    let row = &mut rows[((j - j0) * width) as usize..][..width as usize];
                    let row_w = &weights.w[j as usize * weights.width..][..width as usize];
                    for &(a, b, v) in &runs {
                        let (a, b) = (a as usize, b as usize);
                        // Write the owner into the run's inside cells, and sum Σw, Σw·m and
                        // Σw·m² (m the column within the tile) on the way, in f64.
                        let mut cells = 0u32;
                        for c in &mut row[a..b] {
                            if *c != OUTSIDE {
                                *c = v;
                                cells += 1;
                            }
                        }
                        // Two loops, so that each vectorizes (w is 0 outside the domain).
                        let (mut m0, mut m1, mut m2) = (0f64, 0f64, 0f64);
                        let mut m = (a - i0 as usize) as f64;
                        for &w in &row_w[a..b] {
                            let w = f64::from(w);
                            m0 += w;
                            m1 += w * m;
                            m2 += w * m * m;
                            m += 1.0;
                        }
                        if cells == 0 {
                            continue;
                        }
                        let p = positions[v as usize];
                        // Offsets in cells: o_x = m + dx for local column m, o_y = dy.
                        let dx = f64::from(i0) + 0.5 - f64::from(p[0]) / sub;
                        let dy = f64::from(j) + 0.5 - f64::from(p[1]) / sub;
                        let mx = m1 + dx * m0;
                        let my = dy * m0;
                        let cost = m2 + 2.0 * dx * m1 + (dx * dx + dy * dy) * m0;
                        // The squared cost's kernel gradient is 2·o (cost.rs), so its sums are
                        // twice the moments.
                        let mut add = [0f64; SUM_COUNT];
                        add[sum::MASS] = m0;
                        add[sum::MOMENT_X] = mx;
                        add[sum::MOMENT_Y] = my;
                        add[sum::COST] = cost;
                        add[sum::GRAD_X] = 2.0 * mx;
                        add[sum::GRAD_Y] = 2.0 * my;
                        match sums.iter_mut().find(|(u, _, _)| *u == v) {
                            Some((_, s, n)) => {
                                for (x, y) in s.iter_mut().zip(add) {
                                    *x += y;
                                }
                                *n += cells;
                            }
                            None => sums.push((v, add, cells)),
                        }
                    }
                }
                out.push(sums);
            }
            out
        })
        .collect();
    let mut result = vec![FixedSums::default(); positions.len()];
    for (v, s, n) in tiles.into_iter().flatten() {
        let r = &mut result[v as usize];
        for (acc, x) in r.sums.iter_mut().zip(s) {
            *acc = acc.wrapping_add(to_fixed_f64(x));
        }
        r.cells += n;
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::assign::nearest;
    use crate::rng::SplitMix64;

    #[test]
    fn row_envelope_equals_scanning_every_candidate() {
        let mut rng = SplitMix64::new(3);
        let (mut near, mut hull, mut runs) = (Vec::new(), Vec::new(), Vec::new());
        for case in 0..2000 {
            let n = 1 + (rng.next_u64() % 12) as usize;
            let spread = [1i64 << 16, 1 << 20, 1 << 24][case % 3];
            let mut pts: Vec<(LatticePoint, u32)> = (0..n)
                .map(|v| {
                    let mut c = || (rng.next_u64() % spread as u64) as i32;
                    let mut p = [c(), c()];
                    // Snap some to cell centres and edges, and repeat some.
                    match rng.next_u64() % 4 {
                        0 => p = [p[0] & !0xffff | 0x8000, p[1] & !0xffff],
                        1 => p = [p[0] & !0xffff, p[1]],
                        _ => {}
                    }
                    (p, v as u32)
                })
                .collect();
            if n > 2 && case % 5 == 0 {
                pts[1].0 = pts[0].0;
            }
            let all: Vec<u32> = (0..n as u32).collect();
            let positions: Vec<LatticePoint> = pts.iter().map(|p| p.0).collect();
            let mut sorted = pts.clone();
            sorted.sort_unstable_by_key(|&(p, v)| (p[0], v));
            let j = (rng.next_u64() % (spread as u64 >> 16).max(1)) as u32;
            let (i0, i1) = (0i64, (spread >> 16).max(8));
            row_envelope(
                &sorted,
                Grid::centre_lattice(j),
                i0,
                i1,
                &mut near,
                &mut hull,
                &mut runs,
            );
            let mut i = i0;
            for &(a, b, v) in &runs {
                assert_eq!(a, i, "case {case}: runs must tile the row");
                for c in a..b {
                    let expected = nearest::<L2>(
                        &all,
                        &positions,
                        [Grid::centre_lattice(c as u32), Grid::centre_lattice(j)],
                    );
                    assert_eq!(v, expected, "case {case}: column {c}");
                }
                i = b;
            }
            assert_eq!(i, i1, "case {case}: runs end at the row's end");
        }
    }
}
