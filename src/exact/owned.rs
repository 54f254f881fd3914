//! The centre rule's cell counts (`FixedCellSums::cells`: how many centres in the domain
//! each vehicle owns) from the vehicles' Voronoi polygons, in O(perimeter), for the
//! per-vehicle paths, which run no pass over the grid.
//!
//! # How it works
//! The owner of a centre `q` is the vehicle nearest it by exact lattice distances, ties to
//! the lowest index (`cpu/assign.rs`). Vehicle `v` keeps `q` against `u` when
//! `|q − p_v|² < |q − p_u|²`, or `=` and `v < u`: with `D = p_u − p_v` and `q' = q − p_v`
//! (lattice units), `2 q'·D − |D|² < 0` (or `≤ 0`), an integer inequality linear in `q`.
//! In row `r` (centre `y` fixed) it bounds the column `i` of the centre
//! `x = i·2^16 + 2^15` from one side (`D_x ≠ 0`) or keeps or drops the whole row
//! (`D_x = 0`); the bound is a floor division of 128-bit integers, estimated in `f64` and
//! corrected by exact products once per vehicle pair, then moved from row to row by the
//! quotient and remainder of the row step (integer adds). The columns `v` owns in a row are the intersection of those
//! bounds over every other vehicle: an interval, since each bound is a half-line.
//!
//! Only the vehicles whose bisectors come near `v`'s Voronoi polygon (`split.rs`) are
//! taken: those that cut it while it was built, and those whose bisector passed within
//! [`NEAR`] cells of it (a vertex of the polygon on or near the line: a centre there may
//! be tied between three or four vehicles, and the tie goes to the lowest index). Each
//! bounds the rows within one row of the polygon's vertices near its line; the rows
//! between a polygon's vertices are bounded by its edges' lines there. The rows are those
//! within one row of the polygon's vertical extent, the columns those of the grid. The
//! interval's centres in the domain are counted from one bit per cell of the rasterizer's
//! inside mask and a count per 64 cells (none when every centre is inside).
//!
//! Why the result is exact or detected: every bound is a true constraint, and the rows
//! taken hold every centre `v` owns (its exact Voronoi cell lies within rounding, far
//! below a row, of the polygon), so each count is at least the vehicle's true count. The
//! true counts add up to the number of centres in the domain (each has one owner); so when
//! the counts add up to that number too, every count is the true one. The caller checks
//! that sum and otherwise takes the backend's counts ([`super::Exact::alone`]).

use glam::DVec2;

use crate::geometry::HalfPlane;
use crate::grid::{Grid, LatticePoint, SUBCELL};

use super::split::{cell_point, PAD};

/// How near (cells) a bisector must come to a Voronoi polygon's vertex to bound its rows
/// there: far above the polygon's rounding, below the distance [`super::split`] leaves
/// untested vehicles at (`PAD` / 2).
pub const NEAR: f64 = PAD / 4.0;

/// The centres in the domain, row by row: one bit per cell (row-major) and the number of
/// set bits before each 64-bit word; both empty when every centre is inside.
#[derive(Debug, Clone, Default)]
pub struct Inside {
    width: u32,
    bits: Vec<u64>,
    before: Vec<u32>,
}

impl Inside {
    /// From the rasterizer's mask (`OUTSIDE` outside the domain) of a `width`-column grid.
    pub fn new(mask: &[u32], width: u32) -> Inside {
        let outside = crate::shader_data::OUTSIDE;
        if mask.iter().all(|&o| o != outside) {
            return Inside {
                width,
                ..Inside::default()
            };
        }
        // One word more than the cells need: the count up to the last cell reads it.
        let mut bits = vec![0u64; mask.len() / 64 + 1];
        for (k, &o) in mask.iter().enumerate() {
            if o != outside {
                bits[k / 64] |= 1 << (k % 64);
            }
        }
        let mut before = Vec::with_capacity(bits.len());
        let mut total = 0u32;
        for word in &bits {
            before.push(total);
            total += word.count_ones();
        }
        Inside {
            width,
            bits,
            before,
        }
    }

    /// The bytes it holds.
    pub fn bytes(&self) -> usize {
        8 * self.bits.len() + 4 * self.before.len()
    }

    /// Centres in the domain before cell `k` (row-major).
    fn before(&self, k: usize) -> u32 {
        let below = self.bits[k / 64] & ((1u64 << (k % 64)) - 1);
        self.before[k / 64] + below.count_ones()
    }

    /// Centres in the domain in row `row`, columns `lo..=hi` (`lo ≤ hi < width`).
    pub fn count(&self, row: u32, lo: u32, hi: u32) -> u32 {
        if self.bits.is_empty() {
            return hi - lo + 1;
        }
        let start = row as usize * self.width as usize;
        self.before(start + hi as usize + 1) - self.before(start + lo as usize)
    }
}

/// One other vehicle's bound on the centres `v` keeps: `D = p_u − p_v` (lattice units),
/// whether `v` keeps ties against it (`v < u`), and the centre heights (cells) whose rows
/// it bounds.
#[derive(Debug, Clone, Copy)]
pub struct Bound {
    dx: i64,
    dy: i64,
    keeps_ties: bool,
    low: f64,
    high: f64,
}

/// The bounds on vehicle `v`'s centres from `near` (the vehicles whose bisectors came near
/// its Voronoi polygon `poly` while it was built), into `out`: each one with a vertex of
/// `poly` within [`NEAR`] of its bisector, for the rows within one row of those vertices.
pub fn bounds(
    v: u32,
    lattice: &[LatticePoint],
    poly: &[DVec2],
    near: &[u32],
    out: &mut Vec<Bound>,
) {
    out.clear();
    let p = cell_point(lattice[v as usize]);
    for &u in near {
        let pu = cell_point(lattice[u as usize]);
        let half = HalfPlane::nearer(p, pu);
        let reach = -NEAR * half.normal.length();
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in poly {
            if half.side(*c) > reach {
                low = low.min(c.y);
                high = high.max(c.y);
            }
        }
        if low <= high {
            let (a, b) = (lattice[v as usize], lattice[u as usize]);
            out.push(Bound {
                dx: i64::from(b[0]) - i64::from(a[0]),
                dy: i64::from(b[1]) - i64::from(a[1]),
                keeps_ties: v < u,
                low: low - 1.0,
                high: high + 1.0,
            });
        }
    }
}

/// `⌊t / a⌋` for `a > 0` (a quotient within `i64`): the `f64` quotient corrected by exact
/// products.
fn floor_div(t: i128, a: i64) -> i64 {
    let a128 = i128::from(a);
    let mut q = (t as f64 / a as f64).floor() as i64;
    while a128 * i128::from(q) > t {
        q -= 1;
    }
    while a128 * (i128::from(q) + 1) <= t {
        q += 1;
    }
    q
}

/// `⌊t / a⌋` row after row, `t` growing by `dt` each row: the quotient and remainder moved
/// by those of `dt` (integer adds, no division per row).
struct Steps {
    q: i64,
    rem: i64,
    a: i64,
    q_step: i64,
    rem_step: i64,
}

impl Steps {
    fn new(t: i128, dt: i128, a: i64) -> Steps {
        let (q, q_step) = (floor_div(t, a), floor_div(dt, a));
        Steps {
            q,
            rem: (t - i128::from(a) * i128::from(q)) as i64,
            a,
            q_step,
            rem_step: (dt - i128::from(a) * i128::from(q_step)) as i64,
        }
    }

    fn next(&mut self) {
        self.q += self.q_step;
        self.rem += self.rem_step;
        if self.rem >= self.a {
            self.rem -= self.a;
            self.q += 1;
        }
    }
}

/// How many centres in the domain (`inside`) vehicle `v` at `p` (lattice) owns on a
/// `width` × `height` grid, given its Voronoi polygon `poly` and its `bounds`; `rows` is
/// a buffer.
pub fn count(
    p: LatticePoint,
    poly: &[DVec2],
    bounds: &[Bound],
    inside: &Inside,
    (width, height): (u32, u32),
    rows: &mut Vec<(i64, i64)>,
) -> u32 {
    if poly.len() < 3 {
        return 0;
    }
    let (low, high) = poly
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |m, c| {
            (m.0.min(c.y), m.1.max(c.y))
        });
    // Rows whose centre `r + 1/2` lies within one row of the polygon.
    let first = (low - 1.5).ceil().max(0.0);
    let last = (high + 0.5).floor().min(f64::from(height) - 1.0);
    if first > last {
        return 0;
    }
    let (first, last) = (first as i64, last as i64);
    let right = i64::from(width) - 1;
    rows.clear();
    rows.resize((last - first + 1) as usize, (0, right));
    let s = i128::from(SUBCELL);
    let (px, py) = (i128::from(p[0]), i128::from(p[1]));
    for b in bounds {
        // Its rows: centres from `b.low` to `b.high`.
        let r0 = ((b.low - 0.5).ceil() as i64).max(first);
        let r1 = ((b.high - 0.5).floor() as i64).min(last);
        if r0 > r1 {
            continue;
        }
        // v keeps column i of row r when a·i < t (a·i ≤ t with ties kept), a = 2·2^16·D_x,
        // t = |D|² − 2 y' D_y − 2 D_x (2^15 − p_x), y' the centre's height from p (lattice).
        let (dx, dy) = (i128::from(b.dx), i128::from(b.dy));
        let yp = i128::from(Grid::centre_lattice(r0 as u32)) - py;
        let t = dx * dx + dy * dy - 2 * yp * dy - 2 * dx * (s / 2 - px) - i128::from(!b.keeps_ties);
        // One row up: y' grows by 2^16.
        let dt = -2 * s * dy;
        let span = &mut rows[(r0 - first) as usize..=(r1 - first) as usize];
        let a = 2 * SUBCELL * b.dx;
        if a > 0 {
            let mut steps = Steps::new(t, dt, a);
            for row in span {
                row.1 = row.1.min(steps.q);
                steps.next();
            }
        } else if a < 0 {
            // a·i ≤ t with a < 0: i ≥ −⌊t / −a⌋.
            let mut steps = Steps::new(t, dt, -a);
            for row in span {
                row.0 = row.0.max(-steps.q);
                steps.next();
            }
        } else {
            let mut t = t;
            for row in span {
                if t < 0 {
                    row.1 = -1;
                }
                t += dt;
            }
        }
    }
    let mut total = 0;
    for (r, &(lo, hi)) in (first..).zip(rows.iter()) {
        if lo <= hi {
            total += inside.count(r as u32, lo as u32, hi as u32);
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exact::split::{self, Buckets};
    use crate::rng::SplitMix64;

    const S: i32 = SUBCELL as i32;

    /// Each vehicle's centres by brute force: the nearest of all (exact, ties to the
    /// lowest index), over the centres `inside` holds.
    fn brute(lattice: &[LatticePoint], w: u32, h: u32, inside: &Inside) -> Vec<u32> {
        let mut counts = vec![0; lattice.len()];
        for j in 0..h {
            for i in 0..w {
                if inside.count(j, i, i) == 0 {
                    continue;
                }
                let q = [
                    i64::from(Grid::centre_lattice(i)),
                    i64::from(Grid::centre_lattice(j)),
                ];
                let d2 = |p: &LatticePoint| {
                    let (dx, dy) = (i64::from(p[0]) - q[0], i64::from(p[1]) - q[1]);
                    dx * dx + dy * dy
                };
                let owner = (0..lattice.len())
                    .min_by_key(|&v| (d2(&lattice[v]), v))
                    .unwrap();
                counts[owner] += 1;
            }
        }
        counts
    }

    /// Every vehicle's count from its polygon, and each one's bounds.
    fn counted(
        lattice: &[LatticePoint],
        w: u32,
        h: u32,
        inside: &Inside,
    ) -> (Vec<u32>, Vec<Vec<Bound>>, Vec<Vec<DVec2>>) {
        let alive = split::alive(lattice);
        let buckets = Buckets::new(lattice, w, h, &alive);
        let mut counts = vec![0; lattice.len()];
        let mut all_bounds = vec![Vec::new(); lattice.len()];
        let mut polys = vec![Vec::new(); lattice.len()];
        for &v in buckets.members() {
            let mut near = Vec::new();
            let mut cell = split::CellBuffers::default();
            split::voronoi_cell_seen(v, lattice, &buckets, w, h, &mut cell, |u, half, worst| {
                if worst > -NEAR * half.normal.length() {
                    near.push(u);
                }
            });
            let poly = cell.poly;
            let mut b = Vec::new();
            bounds(v, lattice, &poly, &near, &mut b);
            counts[v as usize] = count(
                lattice[v as usize],
                &poly,
                &b,
                inside,
                (w, h),
                &mut Vec::new(),
            );
            all_bounds[v as usize] = b;
            polys[v as usize] = poly;
        }
        (counts, all_bounds, polys)
    }

    /// A mask with a few rows and a block outside the domain.
    fn holed_mask(w: u32, h: u32) -> Vec<u32> {
        (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                let out = j == 0 || (i * 3 > w && i * 2 < w && j * 3 > h) || (i + j) % 17 == 0;
                if out {
                    crate::shader_data::OUTSIDE
                } else {
                    0
                }
            })
            .collect()
    }

    #[test]
    fn counts_equal_brute_force_in_general_and_degenerate_placements() {
        let mut rng = SplitMix64::new(7);
        for (w, h) in [(37u32, 23u32), (16, 16), (41, 40)] {
            let mut coordinate = |n: u32| (rng.next_f64() * f64::from(n) * f64::from(S)) as i32;
            let mut lattice: Vec<LatticePoint> =
                (0..40).map(|_| [coordinate(w), coordinate(h)]).collect();
            // Coincident vehicles, a vehicle on a cell corner, two in one cell, and four
            // (then three) vehicles equidistant from the centre of cell (5, 6).
            lattice.push(lattice[2]);
            lattice.push([3 * S, 4 * S]);
            lattice.push([9 * S + 100, 9 * S + 200]);
            lattice.push([9 * S + 300, 9 * S + 250]);
            let c = [5 * S + S / 2, 6 * S + S / 2];
            for (dx, dy) in [(3, 2), (-3, 2), (3, -2), (-3, -2)] {
                lattice.push([c[0] + dx * S / 2, c[1] + dy * S / 2]);
            }
            for mask in [vec![0; (w * h) as usize], holed_mask(w, h)] {
                let inside = Inside::new(&mask, w);
                let (got, _, _) = counted(&lattice, w, h, &inside);
                assert_eq!(got, brute(&lattice, w, h, &inside), "{w}x{h}");
                let total: u32 = got.iter().sum();
                let want = mask.iter().filter(|&&o| o == 0).count() as u32;
                assert_eq!(total, want);
            }
        }
    }

    #[test]
    fn a_missing_bound_gives_a_larger_count_and_the_total_shows_it() {
        // Negative check: a vehicle's count without one of its bounds is never smaller
        // than the true one, and for some bound larger, so the counts' total exceeds the
        // centres in the domain (what `Exact::alone` checks).
        let mut rng = SplitMix64::new(9);
        let (w, h) = (30u32, 30u32);
        let lattice: Vec<LatticePoint> = (0..25)
            .map(|_| {
                [
                    (rng.next_f64() * f64::from(w * SUBCELL as u32)) as i32,
                    (rng.next_f64() * f64::from(h * SUBCELL as u32)) as i32,
                ]
            })
            .collect();
        let inside = Inside::new(&holed_mask(w, h), w);
        let (counts, bounds, polys) = counted(&lattice, w, h, &inside);
        let total: u32 = counts.iter().sum();
        let mut larger = 0;
        for v in 0..lattice.len() {
            for k in 0..bounds[v].len() {
                let mut fewer = bounds[v].clone();
                fewer.remove(k);
                let c = count(
                    lattice[v],
                    &polys[v],
                    &fewer,
                    &inside,
                    (w, h),
                    &mut Vec::new(),
                );
                assert!(c >= counts[v]);
                if c > counts[v] {
                    larger += 1;
                    assert!(total - counts[v] + c > total);
                }
            }
        }
        assert!(larger > 20, "{larger}");
    }

    #[test]
    fn inside_counts_rows_and_every_centre_when_all_are_inside() {
        let (w, h) = (70u32, 3u32);
        let mask = holed_mask(w, h);
        let inside = Inside::new(&mask, w);
        for r in 0..h {
            for lo in [0u32, 5, 63, 64, 69] {
                for hi in lo..w {
                    let want = (lo..=hi)
                        .filter(|&i| mask[(r * w + i) as usize] == 0)
                        .count() as u32;
                    assert_eq!(inside.count(r, lo, hi), want, "{r} {lo} {hi}");
                }
            }
        }
        let all = Inside::new(&vec![0; (w * h) as usize], w);
        assert_eq!(all.bytes(), 0);
        assert_eq!(all.count(2, 3, 9), 7);
    }
}
