//! A static density that is not uniform, under f = x²: each vehicle's sums are integrals
//! of the piecewise-constant density φ̃ (φ at the centre of each cell, over the whole
//! cell) over its Voronoi cell clipped to the domain, taken along the polygon's boundary
//! by Green's theorem from per-row sums of φ made once per run.
//!
//! # Why this is the grid's answer
//! Exact geometry gives every cell `S` φ at its centre times the exact moments of its parts;
//! a vehicle's parts tile its clipped Voronoi cell `P` (as in `clipped.rs`), so its sums
//! are `∬_P φ̃ g` for `g` ∈ {1, x − p_x, y − p_y, |q − p|²}: the per-cell path's sums (up to
//! rounding), with no cell visited but those `P`'s boundary crosses.
//!
//! # How it works
//! By Green's theorem `∬_P F dA = ∮_∂P G dy` with `G(x, y) = ∫_0^x F(s, y) ds` (the
//! boundary counter-clockwise), each row's integral taken from the row's start: the same
//! lower bound for every polygon, so that an edge's integrals do not depend on the polygon
//! it bounds (`shared.rs` walks an edge between two cells once). In row `r`, with `c =
//! ⌊x⌋` and `u = x − o_x` about an origin `o`:
//! - `F = φ̃ (x − o_x)^m`, m = 0, 1, 2: `G_m = P_m[c] + φ_c ∫_{c−o_x}^{u} s^m ds`, where
//!   `P_m[c] = Σ_{0 ≤ j < c} φ_j ∫_{j−o_x}^{j+1−o_x} s^m ds` (the row's prefix);
//! - `F = φ̃ (y − o_y)^n`, n = 1, 2: `G = (y − o_y)^n G_0`.
//!
//! Each edge is split at the row and column lines; on each piece `r` and `c` are fixed
//! and `x` is linear in `y`, so the integrand is a polynomial of degree at most 3 in `y`
//! and 2-point Gauss–Legendre is exact. A piece is placed by its midpoint (so a vertex on
//! a line, or rounding by a few ulps, cannot put it in the wrong cell). Consecutive pieces
//! of one row move the prefix by one cell; a piece in another row (or farther along)
//! takes it afresh: the row's cumulative sum at the start of `c`'s [`BLOCK`]-column block
//! plus that block's cells before `c`, or the one at the next block's start less the
//! cells from `c` on, whichever is nearer (at most `BLOCK / 2` cells of the φ table).
//! The cumulative sums are stored about their block's start and shifted to `o_x` once per
//! prefix. The prefix's terms are of the row's size, not the polygon's: what the
//! polygon's two sides in a row do not share cancels, which at 1024² costs about 1e-12 of
//! the sums' size. The sums are linear in the origin's powers, so moving them to another
//! origin is a few multiply-adds ([`shifted`]).
//!
//! A path is done in three passes: its pieces listed (no table read), the fresh
//! prefixes taken (first one read of each one's lines in a tight loop, so that their
//! cache misses overlap), then each piece integrated.
//!
//! Memory: φ (`f32`, 4 bytes per cell, row-major) and three `f64` per row and block (1.5
//! bytes per cell). Work per edge: one step per piece (the cells it
//! crosses) and a fresh prefix per row it enters (at most `BLOCK` / 2 cells and one
//! cumulative sum), independent of the polygon's area.

use glam::DVec2;

use crate::geometry::Moments;

/// Columns per block of the row sums.
pub const BLOCK: u32 = 16;

/// The 2-point Gauss–Legendre nodes on [−1, 1]: ±1/√3.
const GAUSS: f64 = 0.577_350_269_189_625_8;

/// The weights `∫_t^{t+1} s^m ds` of a cell starting `t` columns after the origin,
/// m = 0, 1, 2.
fn cell_weights(t: f64) -> [f64; 3] {
    [1.0, t + 0.5, t * t + t + 1.0 / 3.0]
}

/// [`cell_weights`] m = 1, 2 of the cells `t` = −[`BLOCK`] to [`BLOCK`] − 1 columns from a
/// block's start (index `t + BLOCK`), exact in `f64` but for the thirds.
const WEIGHTS: [[f64; 2]; 2 * BLOCK as usize] = {
    let mut w = [[0.0; 2]; 2 * BLOCK as usize];
    let mut i = 0;
    while i < 2 * BLOCK as usize {
        let x = i as f64 - BLOCK as f64;
        w[i] = [x + 0.5, x * x + x + 1.0 / 3.0];
        i += 1;
    }
    w
};

/// φ per cell and its per-row cumulative block sums, for a static density (once per run).
#[derive(Debug, Clone, Default)]
pub struct RowSums {
    width: u32,
    height: u32,
    /// Blocks per row.
    blocks_x: usize,
    /// φ at each cell's centre, row-major.
    phi: Vec<f32>,
    /// Per row, at each block's end `b = k·BLOCK` (k = 1 to the number of blocks; at k = 0
    /// it is zero): the row's prefix up to `b` about `b`, `Σ_{j<b} φ_j ∫_{j−b}^{j+1−b} s^m
    /// ds`, m = 0, 1, 2.
    cumulative: Vec<[f64; 3]>,
}

/// The integrals being summed about an origin `o`: `∮ G_m dy` with `G_m(x, y) = ∫_0^x φ̃
/// (s − o_x)^m ds` for m = 0, 1, 2, then `∮ (y − o_y)^n G_0 dy` for n = 1, 2.
pub type Sums = [f64; 5];

/// [`Sums`] about `o` moved to the origin `o + d`.
pub fn shifted(s: &Sums, d: DVec2) -> Sums {
    let [g0, g1, g2, h1, h2] = *s;
    [
        g0,
        g1 - d.x * g0,
        g2 - d.x * (2.0 * g1 - d.x * g0),
        h1 - d.y * g0,
        h2 - d.y * (2.0 * h1 - d.y * g0),
    ]
}

/// The moments about `o` of [`Sums`] about `o` over a closed boundary.
pub fn moments_of(s: &Sums) -> Moments {
    Moments {
        area: s[0],
        first: DVec2::new(s[1], s[3]),
        second: s[2] + s[4],
    }
}

impl RowSums {
    /// The table of a `width` × `height` grid from φ per cell (row-major).
    pub fn new(width: u32, height: u32, phi: Vec<f32>) -> RowSums {
        assert_eq!(phi.len(), width as usize * height as usize);
        let blocks_x = width.div_ceil(BLOCK) as usize;
        let mut cumulative = Vec::with_capacity(blocks_x * height as usize);
        for row in phi.chunks(width as usize) {
            // The prefix about the current block's start, moved on block by block.
            let mut s = [0.0f64; 3];
            for block in row.chunks(BLOCK as usize) {
                for (w, &f) in WEIGHTS[BLOCK as usize..].iter().zip(block) {
                    let f = f64::from(f);
                    s = [s[0] + f, s[1] + f * w[0], s[2] + f * w[1]];
                }
                let e = -f64::from(BLOCK);
                s = [s[0], s[1] + e * s[0], s[2] + e * (2.0 * s[1] + e * s[0])];
                cumulative.push(s);
            }
        }
        RowSums {
            width,
            height,
            blocks_x,
            phi,
            cumulative,
        }
    }

    /// The bytes the table holds.
    pub fn bytes(&self) -> usize {
        4 * self.phi.len() + 24 * self.cumulative.len()
    }

    /// φ of cell `(c, r)`.
    pub fn phi(&self, c: u32, r: u32) -> f32 {
        self.phi[(r * self.width + c) as usize]
    }

    /// The row `r`'s prefix up to block `k`'s start, about it.
    fn cumulative(&self, r: u32, k: u32) -> [f64; 3] {
        match k.checked_sub(1) {
            Some(k) => self.cumulative[r as usize * self.blocks_x + k as usize],
            None => [0.0; 3],
        }
    }

    /// `P_m[c] = Σ_{0 ≤ j < c} φ_j ∫_{j−x}^{j+1−x} s^m ds` of row `r` about `x`: the
    /// cumulative sum at the start of `c`'s block plus its cells before `c`, or, when `c`
    /// lies in the second half of its block, the one at the next block's start less the
    /// cells from `c` on (at most `BLOCK / 2` cells either way).
    fn prefix(&self, r: u32, c: u32, x: f64) -> [f64; 3] {
        let start = c / BLOCK * BLOCK;
        let back = c - start > BLOCK / 2;
        let row = (r * self.width) as usize;
        let (k, b, cells, first, sign) = if back {
            let end = (start + BLOCK).min(self.width);
            let cells = &self.phi[row + c as usize..row + end as usize];
            (c / BLOCK + 1, start + BLOCK, cells, c - start, -1.0)
        } else {
            let cells = &self.phi[row + start as usize..row + c as usize];
            (c / BLOCK, start, cells, BLOCK, 1.0)
        };
        let s = self.cumulative(r, k);
        // The cells about the base's block start (weights from a table), then shifted to
        // `x` once.
        let mut q = [0.0; 3];
        for (f, w) in cells.iter().zip(&WEIGHTS[first as usize..]) {
            let f = f64::from(*f);
            q[0] += f;
            q[1] += f * w[0];
            q[2] += f * w[1];
        }
        let s = [s[0] + sign * q[0], s[1] + sign * q[1], s[2] + sign * q[2]];
        let e = f64::from(b) - x;
        [s[0], s[1] + e * s[0], s[2] + e * (2.0 * s[1] + e * s[0])]
    }

    /// The moments about `p` of `∬ φ̃` over the polygon `poly` (cell coordinates, within the
    /// grid; counter-clockwise gives positive mass, clockwise negative).
    pub fn moments(&self, poly: &[DVec2], p: DVec2) -> Moments {
        self.moments_with(poly, p, &mut Scratch::default())
    }

    /// [`RowSums::moments`] with buffers reused from polygon to polygon.
    pub fn moments_with(&self, poly: &[DVec2], p: DVec2, scratch: &mut Scratch) -> Moments {
        if poly.len() < 3 {
            return Moments::default();
        }
        moments_of(&self.sums(poly, true, p, scratch))
    }

    /// The [`Sums`] about `o` of the segments from each vertex of `path` to the next (and
    /// from the last to the first when `closed`): Green's theorem's boundary integrals,
    /// whose sum over a closed boundary gives its moments ([`moments_of`]). A segment
    /// walked the other way gives the negatives, the same bits.
    pub fn sums(&self, path: &[DVec2], closed: bool, o: DVec2, scratch: &mut Scratch) -> Sums {
        let n = path.len();
        let segments = if closed { n } else { n.saturating_sub(1) };
        // 1. The pieces, with no table read.
        let Scratch { pieces, fresh } = scratch;
        pieces.clear();
        for k in 0..segments {
            let (a, b) = (path[k], path[(k + 1) % n]);
            // A horizontal edge adds nothing (dy = 0).
            if a.y < b.y {
                self.pieces(a, b, 1.0, pieces);
            } else if a.y > b.y {
                self.pieces(b, a, -1.0, pieces);
            }
        }
        // 2. The fresh prefixes: first one read of each one's table lines in a tight loop
        // (their cache misses overlap, where the prefixes' own loops would take them one
        // after another), then the prefixes.
        let mut touch = 0.0;
        for piece in pieces.iter().filter(|p| !p.steps) {
            let (r, c) = (piece.row, piece.col);
            touch += self.phi(c, r) + self.cumulative(r, (c / BLOCK).max(1))[0] as f32;
        }
        std::hint::black_box(touch);
        fresh.clear();
        fresh.extend(
            pieces
                .iter()
                .filter(|p| !p.steps)
                .map(|p| self.prefix(p.row, p.col, o.x)),
        );
        // 3. Each piece's integrals, the prefix moved by one cell along a row.
        let mut fresh = fresh.iter().copied();
        let mut sums = [0.0; 3];
        let mut acc: Sums = [0.0; 5];
        for k in 0..pieces.len() {
            let piece = &pieces[k];
            let (r, c) = (piece.row, piece.col);
            if piece.steps {
                let before = pieces[k - 1].col;
                let (j, sign) = if c > before { (before, 1.0) } else { (c, -1.0) };
                if c != before {
                    let f = sign * f64::from(self.phi(j, r));
                    let w = cell_weights(f64::from(j) - o.x);
                    for (s, w) in sums.iter_mut().zip(w) {
                        *s += f * w;
                    }
                }
            } else {
                sums = fresh.next().unwrap_or_default();
            }
            let phi = f64::from(self.phi(c, r));
            let uc = f64::from(c) - o.x;
            let [p0, p1, p2] = sums;
            for (yg, e) in piece.y.into_iter().zip(piece.e) {
                let u = uc + e;
                let g0 = p0 + phi * e;
                let g1 = p1 + phi * e * (u + uc) * 0.5;
                let g2 = p2 + phi * e * (u * u + u * uc + uc * uc) * (1.0 / 3.0);
                let t = yg - o.y;
                let wg0 = piece.weight * g0;
                acc[0] += wg0;
                acc[1] += piece.weight * g1;
                acc[2] += piece.weight * g2;
                acc[3] += wg0 * t;
                acc[4] += wg0 * t * t;
            }
        }
        acc
    }

    /// The column of `x`, within the grid.
    fn column(&self, x: f64) -> u32 {
        // `as` truncates: ⌊x⌋ for x ≥ 0 (and a call-free conversion, unlike `floor`).
        (x.max(0.0) as u32).min(self.width - 1)
    }

    /// The row of `y`, within the grid.
    fn row(&self, y: f64) -> u32 {
        (y.max(0.0) as u32).min(self.height - 1)
    }

    /// Appends the pieces of the segment from `lo` up to `hi` (`lo.y < hi.y`), walked in
    /// the direction `sign` (−1: from `hi` down to `lo`), to `out`.
    fn pieces(&self, lo: DVec2, hi: DVec2, sign: f64, out: &mut Vec<Piece>) {
        let (dx, dy) = (hi.x - lo.x, hi.y - lo.y);
        let x_per_y = dx / dy;
        let y_per_x = dy / dx;
        let x_at = |y: f64| lo.x + (y - lo.y) * x_per_y;
        let step = if dx > 0.0 { 1.0 } else { -1.0 };
        // ⌊·⌋ of values ≥ 0 by truncation (a few ulps below 0 give 0: the line above, which
        // only adds a piece of zero length).
        let floor = |v: f64| (v.max(0.0) as u64) as f64;
        let mut next_row = floor(lo.y) + 1.0;
        // The next column line the edge crosses, in its direction (none when vertical).
        let mut next_col = if dx > 0.0 {
            floor(lo.x) + 1.0
        } else {
            // ⌈x⌉ − 1.
            let t = floor(lo.x);
            if t < lo.x {
                t
            } else {
                t - 1.0
            }
        };
        let crosses = |xc: f64| (dx > 0.0 && xc < hi.x) || (dx < 0.0 && xc > hi.x);
        let mut y = lo.y;
        loop {
            let y_row = next_row.min(hi.y);
            let col = crosses(next_col);
            let y_col = if col {
                (lo.y + (next_col - lo.x) * y_per_x).min(hi.y)
            } else {
                hi.y
            };
            let y_next = y_row.min(y_col);
            if y_next > y {
                // The piece [y, y_next], placed by its midpoint.
                let mid = 0.5 * (y + y_next);
                let (row, col) = (self.row(mid), self.column(x_at(mid)));
                let half = 0.5 * (y_next - y);
                let g = half * GAUSS;
                let y = [mid - g, mid + g];
                // The prefix moves by one cell from the piece before (listed just before,
                // of this edge or the last).
                let steps = out
                    .last()
                    .is_some_and(|p| p.row == row && p.col.abs_diff(col) <= 1);
                out.push(Piece {
                    row,
                    col,
                    steps,
                    weight: sign * half,
                    y,
                    e: y.map(|y| x_at(y) - f64::from(col)),
                });
            }
            if y_next >= hi.y {
                break;
            }
            if y_row <= y_next {
                next_row += 1.0;
            }
            if col && y_col <= y_next {
                next_col += step;
            }
            y = y.max(y_next);
        }
    }
}

/// Buffers [`RowSums::moments_with`] reuses.
#[derive(Debug, Default)]
pub struct Scratch {
    pieces: Vec<Piece>,
    fresh: Vec<[f64; 3]>,
}

/// A piece of an edge within one cell: its row and column, whether it follows the one
/// before, the Gauss weight (half its
/// `dy`, signed by the direction of travel), the Gauss points' `y` and their `x − col`.
#[derive(Debug, Clone, Copy)]
struct Piece {
    row: u32,
    col: u32,
    /// Whether the prefix steps from the piece before (same row, at most one column off)
    /// instead of being taken afresh.
    steps: bool,
    weight: f64,
    y: [f64; 2],
    e: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// `∬ φ̃ g` over `poly` cell by cell: each cell's square clipped to the polygon (convex
    /// polygons only), its exact moments times φ.
    fn brute(rows: &RowSums, poly: &[DVec2], p: DVec2) -> Moments {
        let mut m = Moments::default();
        for r in 0..rows.height {
            for c in 0..rows.width {
                let lo = DVec2::new(f64::from(c), f64::from(r));
                let part = crate::geometry::clip_all(
                    poly,
                    crate::geometry::box_halves(lo, lo + DVec2::ONE),
                );
                let q = Moments::of_polygon(&part, p);
                let f = f64::from(rows.phi(c, r));
                m = m + Moments {
                    area: f * q.area,
                    first: f * q.first,
                    second: f * q.second,
                };
            }
        }
        m
    }

    fn random_rows(rng: &mut SplitMix64, w: u32, h: u32) -> RowSums {
        let phi = (0..w * h).map(|_| 0.1 + rng.next_f64() as f32).collect();
        RowSums::new(w, h, phi)
    }

    fn close(a: &Moments, b: &Moments, tol: f64) -> bool {
        let s = b.area.abs().max(1e-300);
        (a.area - b.area).abs() <= tol * s
            && (a.first - b.first).length() <= tol * (b.first.length() + s)
            && (a.second - b.second).abs() <= tol * b.second.abs()
    }

    #[test]
    fn green_matches_cell_by_cell_clipping_on_random_convex_polygons() {
        let mut rng = SplitMix64::new(3);
        for (w, h) in [(37u32, 23u32), (40, 40), (5, 61)] {
            let rows = random_rows(&mut rng, w, h);
            for _ in 0..20 {
                // A random convex polygon: points on an ellipse, within the grid.
                let c = DVec2::new(rng.next_f64() * f64::from(w), rng.next_f64() * f64::from(h));
                let k = 3 + (rng.next_u64() % 7) as usize;
                let rx = rng.next_f64() * f64::from(w) / 2.0;
                let ry = rng.next_f64() * f64::from(h) / 2.0;
                let poly: Vec<DVec2> = (0..k)
                    .map(|m| {
                        let a =
                            std::f64::consts::TAU * (m as f64 + 0.5 * rng.next_f64()) / k as f64;
                        (c + DVec2::new(rx * a.cos(), ry * a.sin()))
                            .clamp(DVec2::ZERO, DVec2::new(f64::from(w), f64::from(h)))
                    })
                    .collect();
                let p = DVec2::new(rng.next_f64() * f64::from(w), rng.next_f64() * f64::from(h));
                let want = brute(&rows, &poly, p);
                let got = rows.moments(&poly, p);
                assert!(
                    close(&got, &want, 1e-11),
                    "{w}x{h} {poly:?}: {got:?} vs {want:?}"
                );
                // Clockwise: the negatives.
                let back: Vec<DVec2> = poly.iter().rev().copied().collect();
                let neg = rows.moments(&back, p);
                assert!((neg.area + got.area).abs() <= 1e-11 * got.area.abs().max(1e-300));
            }
        }
    }

    #[test]
    fn lines_on_cell_sides_and_corners_are_placed_by_the_midpoint() {
        // Squares and triangles with vertices on lattice corners and edges along cell
        // sides, through corners, and a polygon with a vertex in a cell's interior.
        let mut rng = SplitMix64::new(8);
        let rows = random_rows(&mut rng, 20, 20);
        let p = DVec2::new(7.3, 9.1);
        let polys: [Vec<DVec2>; 4] = [
            vec![
                DVec2::new(2.0, 3.0),
                DVec2::new(18.0, 3.0),
                DVec2::new(18.0, 17.0),
                DVec2::new(2.0, 17.0),
            ],
            vec![
                DVec2::new(0.0, 0.0),
                DVec2::new(20.0, 0.0),
                DVec2::new(0.0, 20.0),
            ],
            vec![
                DVec2::new(4.0, 4.0),
                DVec2::new(12.0, 8.0),
                DVec2::new(4.0, 12.0),
            ],
            vec![
                DVec2::new(1.5, 0.0),
                DVec2::new(19.25, 7.5),
                DVec2::new(3.0, 20.0),
            ],
        ];
        for poly in polys {
            let want = brute(&rows, &poly, p);
            let got = rows.moments(&poly, p);
            assert!(close(&got, &want, 1e-12), "{poly:?}: {got:?} vs {want:?}");
        }
        // The whole grid: the table's own sums.
        let grid = [
            DVec2::new(0.0, 0.0),
            DVec2::new(20.0, 0.0),
            DVec2::new(20.0, 20.0),
            DVec2::new(0.0, 20.0),
        ];
        let total: f64 = rows.phi.iter().map(|&f| f64::from(f)).sum();
        assert!((rows.moments(&grid, p).area - total).abs() <= 1e-12 * total);
    }

    #[test]
    fn the_comparison_sees_one_cell_off() {
        // Negative check: one cell's φ changed in the brute force is caught.
        let mut rng = SplitMix64::new(5);
        let rows = random_rows(&mut rng, 16, 16);
        let poly = [
            DVec2::new(2.2, 1.7),
            DVec2::new(13.1, 3.4),
            DVec2::new(9.9, 14.2),
        ];
        let p = DVec2::new(8.0, 6.0);
        let got = rows.moments(&poly, p);
        assert!(close(&got, &brute(&rows, &poly, p), 1e-12));
        let mut phi = rows.phi.clone();
        phi[6 * 16 + 8] += 1e-3;
        let other = RowSums::new(16, 16, phi);
        assert!(!close(&got, &brute(&other, &poly, p), 1e-9));
        assert!(!close(&got, &got.shifted(DVec2::new(1e-6, 0.0)), 1e-9));
    }
}
