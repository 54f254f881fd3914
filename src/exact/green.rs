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
//! and 2-point Gauss–Legendre is exact, summed in closed form about the piece's midpoint.
//! The pieces are found in integer steps from the cell the edge starts in: a line met a
//! few ulps early or late by rounding moves only a piece of that length to the
//! neighbouring cell, where `G`, continuous across column lines, differs by terms of that
//! size. Consecutive pieces of one row move the prefix by one cell; a piece in another
//! row (or farther along) takes it afresh: the row's cumulative sum at the start of
//! `c`'s [`BLOCK`]-column block plus that block's cells before `c`, or the one at the
//! next block's start less the cells from `c` on, whichever is nearer (at most
//! `BLOCK / 2` cells of the φ table).
//! The cumulative sums are stored about their block's start and shifted to `o_x` once per
//! prefix. The prefix's terms are of the row's size, not the polygon's: what the
//! polygon's two sides in a row do not share cancels, which at 1024² costs about 1e-12 of
//! the sums' size. The sums are linear in the origin's powers, so moving them to another
//! origin is a few multiply-adds ([`shifted`]).
//!
//! A path is done in one pass: each piece is integrated as it is found, nothing stored
//! per piece. The tables are stored by 16-column strips ([`RowSums`]), so that an edge
//! walking up a strip reads memory in order.
//!
//! Memory: φ (`f32`, 4 bytes per cell, the last strip padded to 16 columns) and three
//! `f64` per row and block (1.5 bytes per cell). Work per edge: one step per piece (the
//! cells it crosses) and a fresh prefix per row it enters (at most `BLOCK` / 2 cells and
//! one cumulative sum), independent of the polygon's area.

use glam::DVec2;

use crate::geometry::Moments;

/// Columns per block of the row sums.
pub const BLOCK: u32 = 16;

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
///
/// Both are stored by [`BLOCK`]-column strips, the strip's rows one after another: a
/// block of a row (16 `f32`, a cache line) is followed by the same block of the next row,
/// and a block's sums by the next row's, so that an edge's walk up a strip reads memory
/// in order (which the processor fetches ahead) instead of a line per row a row apart.
#[derive(Debug, Clone, Default)]
pub struct RowSums {
    width: u32,
    height: u32,
    /// φ at each cell's centre, cell `(c, r)` at [`RowSums::index`] (the last strip
    /// padded with zeros to a whole block).
    phi: Vec<f32>,
    /// Per block end `b = k·BLOCK` (k = 1 to the number of blocks; at k = 0 it is zero)
    /// and row, at `(k − 1)·height + r`: the row's prefix up to `b` about `b`,
    /// `Σ_{j<b} φ_j ∫_{j−b}^{j+1−b} s^m ds`, m = 0, 1, 2.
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
        let (w, h, b) = (width as usize, height as usize, BLOCK as usize);
        let mut strips = vec![0.0f32; blocks_x * h * b];
        let mut cumulative = vec![[0.0f64; 3]; blocks_x * h];
        for (r, row) in phi.chunks(w).enumerate() {
            // The prefix about the current block's start, moved on block by block.
            let mut s = [0.0f64; 3];
            for (k, block) in row.chunks(b).enumerate() {
                let at = (k * h + r) * b;
                strips[at..at + block.len()].copy_from_slice(block);
                for (w, &f) in WEIGHTS[b..].iter().zip(block) {
                    let f = f64::from(f);
                    s = [s[0] + f, s[1] + f * w[0], s[2] + f * w[1]];
                }
                let e = -f64::from(BLOCK);
                s = [s[0], s[1] + e * s[0], s[2] + e * (2.0 * s[1] + e * s[0])];
                cumulative[k * h + r] = s;
            }
        }
        RowSums {
            width,
            height,
            phi: strips,
            cumulative,
        }
    }

    /// The bytes the table holds.
    pub fn bytes(&self) -> usize {
        4 * self.phi.len() + 24 * self.cumulative.len()
    }

    /// Where cell `(c, r)`'s φ is stored.
    fn index(&self, c: u32, r: u32) -> usize {
        ((c / BLOCK) as usize * self.height as usize + r as usize) * BLOCK as usize
            + (c % BLOCK) as usize
    }

    /// φ of cell `(c, r)`.
    pub fn phi(&self, c: u32, r: u32) -> f32 {
        self.phi[self.index(c, r)]
    }

    /// The row `r`'s prefix up to block `k`'s start, about it.
    fn cumulative(&self, r: u32, k: u32) -> [f64; 3] {
        match k.checked_sub(1) {
            Some(k) => self.cumulative[k as usize * self.height as usize + r as usize],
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
        let block = self.index(start, r);
        let (k, b, cells, first, sign) = if back {
            let end = (start + BLOCK).min(self.width);
            let cells = &self.phi[block + (c - start) as usize..block + (end - start) as usize];
            (c / BLOCK + 1, start + BLOCK, cells, c - start, -1.0)
        } else {
            let cells = &self.phi[block..block + (c - start) as usize];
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
        if poly.len() < 3 {
            return Moments::default();
        }
        moments_of(&self.sums(poly, true, p))
    }

    /// The [`Sums`] about `o` of the segments from each vertex of `path` to the next (and
    /// from the last to the first when `closed`): Green's theorem's boundary integrals,
    /// whose sum over a closed boundary gives its moments ([`moments_of`]). A segment
    /// walked the other way gives the negatives, the same bits.
    pub fn sums(&self, path: &[DVec2], closed: bool, o: DVec2) -> Sums {
        let n = path.len();
        let segments = if closed { n } else { n.saturating_sub(1) };
        let mut walk = Walk {
            o,
            last: None,
            prefix: [0.0; 3],
            acc: [0.0; 5],
        };
        for k in 0..segments {
            let (a, b) = (path[k], path[(k + 1) % n]);
            // A horizontal edge adds nothing (dy = 0).
            if a.y < b.y {
                self.walk(a, b, 1.0, &mut walk);
            } else if a.y > b.y {
                self.walk(b, a, -1.0, &mut walk);
            }
        }
        walk.acc
    }

    /// Adds the integrals of the segment from `lo` up to `hi` (`lo.y < hi.y`), walked in
    /// the direction `sign` (−1: from `hi` down to `lo`), piece by piece, to `walk`.
    ///
    /// The pieces are found in integer steps: the cell holding `lo`, then at each row or
    /// column line the segment crosses the next cell, up or sideways; a segment a few
    /// ulps beyond the grid stays in its outer cells. A line met through rounding a few
    /// ulps early or late only moves a piece of that length to the neighbouring cell,
    /// where the integrand is the same but for terms of that size (`G` is continuous
    /// across column lines).
    fn walk(&self, lo: DVec2, hi: DVec2, sign: f64, walk: &mut Walk) {
        let (dx, dy) = (hi.x - lo.x, hi.y - lo.y);
        let x_per_y = dx / dy;
        let y_per_x = dy / dx;
        let x_at = |y: f64| lo.x + (y - lo.y) * x_per_y;
        // The next row line up, none past the grid's last (a segment can end a few ulps
        // beyond the grid).
        let row_line = |row: u32| {
            if row + 1 < self.height {
                f64::from(row + 1)
            } else {
                f64::INFINITY
            }
        };
        let mut row = cell_floor(lo.y).min(self.height - 1);
        let mut y_row = row_line(row);
        // The cell holding `lo` and the next column line crossed, on its right or its left
        // (a vertical segment crosses none). A segment leaving a column line to the left
        // first crosses that line, at `lo`: a piece of length 0, skipped.
        let right = dx > 0.0;
        let mut col = cell_floor(lo.x).min(self.width - 1);
        let mut line = if right { col + 1 } else { col };
        let y_of_line = |line: u32| {
            let x = f64::from(line);
            // Only the lines between two columns (a segment can pass a few ulps beyond
            // the grid's sides).
            let inner = 0 < line && line < self.width;
            let crosses = inner && if right { x < hi.x } else { x > hi.x };
            if crosses {
                lo.y + (x - lo.x) * y_per_x
            } else {
                f64::INFINITY
            }
        };
        let mut y_col = y_of_line(line);
        let mut y = lo.y;
        loop {
            let y_next = min(min(y_row, y_col), hi.y);
            if y_next > y {
                let half = 0.5 * (y_next - y);
                let mid = y + half;
                self.piece(row, col, sign, half, mid, x_at(mid), x_per_y, walk);
            }
            if y_next >= hi.y {
                break;
            }
            if y_row <= y_next {
                row += 1;
                y_row = row_line(row);
            }
            if y_col <= y_next {
                if right {
                    col += 1;
                    line += 1;
                } else {
                    col -= 1;
                    line -= 1;
                }
                y_col = y_of_line(line);
            }
            if y_next > y {
                y = y_next;
            }
        }
    }

    /// Adds one piece's integrals to `walk`: the piece in cell `(col, row)` of half height
    /// `half` about `y = mid`, where the segment is at `x` with slope `x_per_y`, walked
    /// in the direction `sign`. The prefix moves by one cell from the piece before (same
    /// row, at most one column off) or is taken afresh.
    ///
    /// The integrals are the 2-point Gauss–Legendre rule's (exact for these cubics),
    /// summed in closed form about the midpoint: with the nodes at `mid ± g`, `g² =
    /// half²/3`, and `e = x − col` moving by `±g·x_per_y`, the sums of `e`, `e²`, `e³`,
    /// `e·t` and `e·t²` over the two nodes are polynomials in `e`, `t` at the midpoint.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn piece(
        &self,
        row: u32,
        col: u32,
        sign: f64,
        half: f64,
        mid: f64,
        x: f64,
        x_per_y: f64,
        walk: &mut Walk,
    ) {
        let o = walk.o;
        match walk.last {
            Some((r, before)) if r == row && before.abs_diff(col) <= 1 => {
                if col != before {
                    let (j, sign) = if col > before {
                        (before, 1.0)
                    } else {
                        (col, -1.0)
                    };
                    let f = sign * f64::from(self.phi(j, row));
                    let w = cell_weights(f64::from(j) - o.x);
                    for (s, w) in walk.prefix.iter_mut().zip(w) {
                        *s += f * w;
                    }
                }
            }
            _ => walk.prefix = self.prefix(row, col, o.x),
        }
        walk.last = Some((row, col));
        let phi = f64::from(self.phi(col, row));
        let uc = f64::from(col) - o.x;
        let [p0, p1, p2] = walk.prefix;
        let e = x - f64::from(col);
        let t = mid - o.y;
        // g², (g·x_per_y)² and g²·x_per_y: the nodes' offsets' products.
        let g2 = half * half * (1.0 / 3.0);
        let d2 = g2 * x_per_y * x_per_y;
        let dg = g2 * x_per_y;
        let e2 = e * e + d2;
        let i0 = p0 + phi * e;
        let i1 = p1 + phi * (e * uc + 0.5 * e2);
        let i2 = p2 + phi * (uc * (e * uc + e2) + e * (e * e + 3.0 * d2) * (1.0 / 3.0));
        let j1 = i0 * t + phi * dg;
        let j2 = i0 * (t * t + g2) + 2.0 * phi * dg * t;
        // Twice the Gauss weight (`half`), signed: the piece's `dy` in the direction walked.
        let w = sign * 2.0 * half;
        let acc = &mut walk.acc;
        acc[0] += w * i0;
        acc[1] += w * i1;
        acc[2] += w * i2;
        acc[3] += w * j1;
        acc[4] += w * j2;
    }
}

/// ⌊v⌋ of a coordinate within the grid, by truncation (a few ulps below 0 give 0).
fn cell_floor(v: f64) -> u32 {
    if v > 0.0 {
        v as u32
    } else {
        0
    }
}

/// The smaller of two numbers that are not NaN, in one comparison.
fn min(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// A path's walk in progress: the origin, the last piece's cell and prefix, and the sums.
struct Walk {
    o: DVec2,
    last: Option<(u32, u32)>,
    prefix: [f64; 3],
    acc: Sums,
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
    fn lines_on_cell_sides_and_corners_give_the_cells_sums() {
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
    fn segments_a_few_ulps_beyond_the_grid_stay_in_its_outer_cells() {
        // A clip to the grid can leave a vertex an ulp outside it: here an edge leaves
        // the grid's left side going up and left (the walk once stepped past column 0
        // there and never ended), and a polygon a few ulps larger than the grid.
        let mut rng = SplitMix64::new(11);
        let rows = random_rows(&mut rng, 21, 13);
        let p = DVec2::new(4.2, 6.9);
        let skew = [
            DVec2::new(0.0, 2.3),
            DVec2::new(9.0, 1.0),
            DVec2::new(9.0, 8.0),
            DVec2::new(-1.1102230246251565e-16, 2.3000000000000003),
        ];
        let want = brute(&rows, &skew, p);
        assert!(close(&rows.moments(&skew, p), &want, 1e-12));
        let e = 4.0 * f64::EPSILON;
        let grid = [
            DVec2::new(-e, -e),
            DVec2::new(21.0 + 21.0 * e, -e),
            DVec2::new(21.0 + 21.0 * e, 13.0 + 13.0 * e),
            DVec2::new(-e, 13.0 + 13.0 * e),
        ];
        let total: f64 = rows.phi.iter().map(|&f| f64::from(f)).sum();
        assert!((rows.moments(&grid, p).area - total).abs() <= 1e-12 * total);
    }

    #[test]
    fn on_whole_strips_the_grid_s_outer_sides_are_never_passed() {
        // A width of whole 16-column strips leaves no padding past the last column: a
        // walk past the grid's right side or top reads outside the table there. The grid's
        // own square (its right side a vertical edge on x = width), a polygon reaching
        // 1e-12 past the right side, one whose top edge, not horizontal, lies a few ulps
        // above the grid in the last strip, and a rectangle with vertical edges between
        // column lines.
        let mut rng = SplitMix64::new(13);
        let (w, h) = (32.0, 16.0);
        let rows = random_rows(&mut rng, 32, 16);
        let p = DVec2::new(9.5, 4.25);
        let grid = [
            DVec2::new(0.0, 0.0),
            DVec2::new(w, 0.0),
            DVec2::new(w, h),
            DVec2::new(0.0, h),
        ];
        let total: f64 = rows.phi.iter().map(|&f| f64::from(f)).sum();
        assert!((rows.moments(&grid, p).area - total).abs() <= 1e-12 * total);
        let past = 1e-12;
        let polys = [
            vec![
                DVec2::new(20.5, 2.0),
                DVec2::new(w + past, 5.0),
                DVec2::new(w + past, 9.0),
                DVec2::new(21.0, 11.0),
            ],
            vec![
                DVec2::new(20.0, h - 3.0),
                DVec2::new(30.0, h - 3.0),
                DVec2::new(30.0, h + 1e-13),
                DVec2::new(20.0, h + 3e-13),
            ],
            // Vertical edges off the column lines.
            vec![
                DVec2::new(2.5, 1.5),
                DVec2::new(27.25, 1.5),
                DVec2::new(27.25, 14.5),
                DVec2::new(2.5, 14.5),
            ],
        ];
        for poly in polys {
            let want = brute(&rows, &poly, p);
            let got = rows.moments(&poly, p);
            assert!(close(&got, &want, 1e-12), "{poly:?}: {got:?} vs {want:?}");
        }
    }

    #[test]
    fn a_segment_walked_back_gives_the_negatives_bit_for_bit() {
        let mut rng = SplitMix64::new(12);
        let rows = random_rows(&mut rng, 40, 33);
        for _ in 0..200 {
            let mut point = || DVec2::new(rng.next_f64() * 40.0, rng.next_f64() * 33.0);
            let (a, b, o) = (point(), point(), point());
            let there = rows.sums(&[a, b], false, o);
            let back = rows.sums(&[b, a], false, o);
            assert_eq!(there.map(|x| -x), back, "{a} {b}");
        }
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
