//! The fast path's candidates: for every row of cells, a short list of vehicles that holds
//! each of the row's owners, found by two sweeps over the rows. No tile bound, no buckets:
//! the work grows with the Voronoi cells each row crosses, not with a search radius.
//!
//! # How it works
//! Along the row at lattice height `Y`, vehicle `v` is the line `L_v(X) = k_v − 2·px_v·X`
//! with `k_v = px_v² + (Y − py_v)²` (its squared distance, less the common `X²`). Split the
//! vehicles into those at or below the row (`py ≤ Y`) and those above it. A vehicle owns a
//! cell of the row only if it is the nearest of its own half, so the row's owners are among
//! the members of two lower envelopes over the grid's width `[0, W·S]`: `below(Y)` of the
//! lower half's lines, `above(Y)` of the upper half's.
//!
//! `below` is carried from row to row, upward. Take `v` with `py_v ≤ Y` that is no member
//! of `below(Y)`: its closed Voronoi cell among the lower half, cut to the strip
//! `0 ≤ x ≤ W·S`, is convex, holds `v`'s own position (the strip holds every position) and
//! misses the line `y = Y`, so it lies wholly below that line. Rows above add vehicles, which
//! only shrink that cell, so `v` is never a member again. Hence `below(Y')` for the next
//! row `Y' > Y` is the envelope of `below(Y)` and the vehicles with `Y < py ≤ Y'` alone.
//! `above` is carried downward in the same way. A row costs a merge and, every other row,
//! a convex-hull pass over a list already sorted by `px`, about as long as the row's own
//! envelope (the rows between keep the merged list: a superset serves as well).
//!
//! Exactness: the hull keeps a line that touches the envelope at a single point (the
//! tests are exact 128-bit cross products, and only strict losers are dropped), so the
//! sets are supersets of the true members, which is all the argument needs. Of the
//! vehicles at one position only the lowest index ever owns a cell (ties go to it), and of
//! lines with the same `px` only the lowest (then the lowest index) is kept.
//!
//! The vehicles are numbered by `px`, then index (their *rank*), so that a list sorted in
//! slope order is a list of ascending ranks, and two lists merge by comparing integers.
//!
//! Memory: the ranked vehicles (12 bytes each, plus 12 of sorting buffers) and two lists of
//! 4-byte ranks per row, in all about 8 bytes per vehicle for each row its cell spans; the
//! buffers are kept from one iteration to the next.

use crate::grid::{Grid, LatticePoint, SUBCELL};

/// A vehicle in sweep order: lattice position and its index among the vehicles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Site {
    pub x: i32,
    pub y: i32,
    pub v: u32,
}

/// For every row, the vehicles among which its owners are (see the module docs), as ranks
/// into [`RowCandidates::sites`].
#[derive(Debug, Default)]
pub struct RowCandidates {
    /// The vehicles by `px`, then index: a list of ranks in ascending order is a list of
    /// lines in slope order.
    sites: Vec<Site>,
    /// Ranks grouped by the row they join the upward sweep at, ascending within a group:
    /// `joining[group[r]..group[r + 1]]` are the vehicles with `Y_(r−1) < py ≤ Y_r`.
    joining: Vec<u32>,
    group: Vec<u32>,
    below: Sweep,
    above: Sweep,
    /// Sorting buffers: the order, its scratch and the digit counts.
    order: Vec<u32>,
    scratch: Vec<u32>,
    digits: Vec<u32>,
}

/// One sweep's output: per row, a range of `ranks`.
#[derive(Debug, Default)]
struct Sweep {
    rows: Vec<(u32, u32)>,
    ranks: Vec<u32>,
    /// Scratch kept from one iteration to the next: the merged list, the hull's stack and
    /// the current members.
    merged: Vec<u32>,
    stack: Vec<(Line, i64, i64)>,
    members: Vec<u32>,
}

impl Sweep {
    /// Bytes held by the lists and scratch, by capacity (the per-row table aside).
    fn bytes(&self) -> usize {
        (self.ranks.capacity() + self.merged.capacity() + self.members.capacity()) * 4
            + self.stack.capacity() * size_of::<(Line, i64, i64)>()
    }

    fn row(&self, j: u32) -> &[u32] {
        let (start, len) = self.rows[j as usize];
        &self.ranks[start as usize..][..len as usize]
    }
}

/// One vehicle's line along a row: `L(X) = k − 2·px·X` (its squared distance to `(X, Y)`
/// less `X²`), with its index `v` and sweep rank.
#[derive(Debug, Clone, Copy)]
pub struct Line {
    pub px: i64,
    pub k: i64,
    pub v: u32,
    pub rank: u32,
}

impl Line {
    /// The line of `site` (rank `rank`) along the row at lattice height `y`.
    pub fn new(site: Site, rank: u32, y: i32) -> Line {
        let (px, dy) = (i64::from(site.x), i64::from(y) - i64::from(site.y));
        Line {
            px,
            k: px * px + dy * dy,
            v: site.v,
            rank,
        }
    }
}

/// Calls `each` with the best line of every run of equal `px` in `ranks` (ascending): the
/// lowest `k`, then the lowest index. The others never own a cell of the row: they are
/// parallel and above it, or the same line with a higher index.
pub fn best_per_px(ranks: &[u32], sites: &[Site], y: i32, mut each: impl FnMut(Line)) {
    let mut pending: Option<Line> = None;
    for &r in ranks {
        let line = Line::new(sites[r as usize], r, y);
        match pending {
            Some(p) if p.px == line.px => {
                if (line.k, line.v) < (p.k, p.v) {
                    pending = Some(line);
                }
            }
            Some(p) => {
                each(p);
                pending = Some(line);
            }
            None => pending = Some(line),
        }
    }
    if let Some(p) = pending {
        each(p);
    }
}

/// Two ascending lists of ranks merged into `out`, ascending (without branches on the
/// data, which would be mispredicted about every other element).
pub fn merge_ranks(a: &[u32], b: &[u32], out: &mut Vec<u32>) {
    out.clear();
    out.resize(a.len() + b.len(), 0);
    let (mut i, mut j, mut k) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        let (x, y) = (a[i], b[j]);
        let take_a = x <= y;
        out[k] = if take_a { x } else { y };
        i += usize::from(take_a);
        j += usize::from(!take_a);
        k += 1;
    }
    out[k..k + a.len() - i].copy_from_slice(&a[i..]);
    k += a.len() - i;
    out[k..].copy_from_slice(&b[j..]);
}

/// `a · b < c · d`, exactly.
fn product_less(a: i64, b: i64, c: i64, d: i64) -> bool {
    i128::from(a) * i128::from(b) < i128::from(c) * i128::from(d)
}

/// The members of the lower envelope of the lines of `ranks` (ascending) at height `y`
/// over `0 ≤ X ≤ x_max`, appended to `out` in order: every line that is lowest somewhere
/// there, ties included (a line touching the envelope at one point is kept).
fn envelope_members(
    ranks: &[u32],
    sites: &[Site],
    y: i32,
    x_max: i64,
    stack: &mut Vec<(Line, i64, i64)>,
    out: &mut Vec<u32>,
) {
    // Each entry holds a line and the X, as a fraction num / den (den > 0), from which it
    // is lowest. |k| < 2^61 and |px| < 2^30, so every num and den fits in i64.
    stack.clear();
    best_per_px(ranks, sites, y, |b| loop {
        let Some(&(a, from_num, from_den)) = stack.last() else {
            stack.push((b, 0, 1));
            return;
        };
        // b is below a exactly for X > (k_b − k_a) / (2(px_b − px_a)) (px_a < px_b).
        let (num, den) = (b.k - a.k, 2 * (b.px - a.px));
        if product_less(num, from_den, from_num, den) {
            // b undercuts a before a's piece starts: a is lowest nowhere.
            stack.pop();
            continue;
        }
        if num <= x_max * den {
            stack.push((b, num, den));
        }
        return;
    });
    out.extend(stack.iter().map(|(line, _, _)| line.rank));
}

/// Vehicle indices sorted by lattice `x`, then index: two stable counting passes over
/// 15-bit digits (lattice coordinates are below 2^30).
/// `count` is scratch for the digit counts.
fn sorted_by_x(
    positions: &[LatticePoint],
    out: &mut Vec<u32>,
    scratch: &mut Vec<u32>,
    count: &mut Vec<u32>,
) {
    out.clear();
    out.extend(0..positions.len() as u32);
    scratch.clear();
    scratch.resize(positions.len(), 0);
    count.resize((1 << 15) + 1, 0);
    for shift in [0, 15] {
        let digit = |v: u32| ((positions[v as usize][0] as u32 >> shift) & 0x7fff) as usize;
        count.iter_mut().for_each(|c| *c = 0);
        for &v in out.iter() {
            count[digit(v) + 1] += 1;
        }
        for d in 0..1 << 15 {
            count[d + 1] += count[d];
        }
        for &v in out.iter() {
            let d = digit(v);
            scratch[count[d] as usize] = v;
            count[d] += 1;
        }
        std::mem::swap(out, scratch);
    }
}

/// The row a vehicle at height `py` is added at going up: the lowest row `r` with
/// `py ≤ Y_r`, or `height` when it is above every row's centre.
fn row_group(py: i32, height: u32) -> usize {
    let above_first = i64::from(py) - SUBCELL / 2;
    if above_first <= 0 {
        return 0;
    }
    (((above_first + SUBCELL - 1) / SUBCELL) as usize).min(height as usize)
}

impl RowCandidates {
    /// The candidate lists of every row of a `width × height` grid for `positions`.
    pub fn build(&mut self, positions: &[LatticePoint], width: u32, height: u32) {
        sorted_by_x(
            positions,
            &mut self.order,
            &mut self.scratch,
            &mut self.digits,
        );
        self.sites.clear();
        self.sites.extend(self.order.iter().map(|&v| {
            let p = positions[v as usize];
            Site {
                x: p[0],
                y: p[1],
                v,
            }
        }));
        // Group the ranks by row, stably: each group stays ascending.
        let groups = height as usize + 1;
        self.group.clear();
        self.group.resize(groups + 1, 0);
        for s in &self.sites {
            self.group[row_group(s.y, height) + 1] += 1;
        }
        for r in 0..groups {
            self.group[r + 1] += self.group[r];
        }
        self.joining.clear();
        self.joining.resize(positions.len(), 0);
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.group);
        for (rank, s) in self.sites.iter().enumerate() {
            let r = row_group(s.y, height);
            self.joining[self.scratch[r] as usize] = rank as u32;
            self.scratch[r] += 1;
        }

        let x_max = i64::from(width) * SUBCELL;
        let (sites, group, joining) = (&self.sites, &self.group, &self.joining);
        let joining = |r: usize| &joining[group[r] as usize..group[r + 1] as usize];
        let (below, above) = (&mut self.below, &mut self.above);
        rayon::join(
            || below.run(0..height, |j| joining(j as usize), sites, height, x_max),
            || {
                let rows = (0..height).rev();
                above.run(rows, |j| joining(j as usize + 1), sites, height, x_max)
            },
        );
    }

    /// Bytes held, by capacity: per-row tables, and what grows with the vehicles (the
    /// ranked vehicles, sorting buffers and the candidate lists, whose length is about the
    /// rows each vehicle's cell spans).
    pub fn state_bytes(&self) -> (usize, usize) {
        let [below, above] = [&self.below, &self.above];
        let rows = (below.rows.capacity() + above.rows.capacity()) * 8
            + (self.group.capacity() + self.digits.capacity()) * 4;
        let vehicles = self.sites.capacity() * size_of::<Site>()
            + (self.joining.capacity() + self.order.capacity() + self.scratch.capacity()) * 4
            + [below, above].iter().map(|s| s.bytes()).sum::<usize>();
        (rows, vehicles)
    }

    /// The vehicles by `px`, then index; the candidate lists hold ranks into it.
    pub fn sites(&self) -> &[Site] {
        &self.sites
    }

    /// The vehicles at or below row `j`'s centre that may own a cell of it, as ascending
    /// ranks.
    pub fn below(&self, j: u32) -> &[u32] {
        self.below.row(j)
    }

    /// The vehicles above row `j`'s centre that may own a cell of it, sorted likewise.
    pub fn above(&self, j: u32) -> &[u32] {
        self.above.row(j)
    }
}

impl Sweep {
    /// Carries the envelope's members through `rows` in order, adding the ranks
    /// `joining(j)` at row `j`.
    fn run<'a>(
        &mut self,
        rows: impl Iterator<Item = u32>,
        joining: impl Fn(u32) -> &'a [u32],
        sites: &[Site],
        height: u32,
        x_max: i64,
    ) {
        self.rows.clear();
        self.rows.resize(height as usize, (0, 0));
        self.ranks.clear();
        let (merged, stack, members) = (&mut self.merged, &mut self.stack, &mut self.members);
        members.clear();
        for (n, j) in rows.enumerate() {
            merge_ranks(members, joining(j), merged);
            members.clear();
            if n % 2 == 0 {
                let y = Grid::centre_lattice(j);
                envelope_members(merged, sites, y, x_max, stack, members);
            } else {
                // Every other row keeps the merged list as it is: a superset of the members
                // is all the next row needs. Half the hull passes, for the 49 or so
                // vehicles joining per row (at 100,000 on 2048²) kept one row longer.
                members.extend_from_slice(merged);
            }
            self.rows[j as usize] = (self.ranks.len() as u32, members.len() as u32);
            self.ranks.extend_from_slice(members);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::assign::nearest;
    use crate::metric::L2;
    use crate::rng::SplitMix64;

    /// Random positions on a `w × h` grid, some snapped to cell centres, edges and corners,
    /// some repeated, some on the grid's border.
    fn positions(rng: &mut SplitMix64, n: usize, w: u32, h: u32) -> Vec<LatticePoint> {
        let mut out: Vec<LatticePoint> = Vec::new();
        for _ in 0..n {
            let mut c = |cells: u32| (rng.next_u64() % (u64::from(cells) << 16)) as i32;
            let mut p = [c(w), c(h)];
            match rng.next_u64() % 8 {
                0 => p = [p[0] & !0xffff | 0x8000, p[1] & !0xffff | 0x8000],
                1 => p = [p[0] & !0xffff, p[1] & !0xffff | 0x8000],
                2 => p[1] = p[1] & !0xffff | 0x8000,
                3 if !out.is_empty() => p = out[(rng.next_u64() % out.len() as u64) as usize],
                4 => p[0] = 0,
                5 => p[1] = (h << 16) as i32,
                _ => {}
            }
            out.push(p);
        }
        out
    }

    #[test]
    fn every_owner_is_a_candidate_of_its_row() {
        let mut rng = SplitMix64::new(11);
        let mut rows = RowCandidates::default();
        for case in 0..300 {
            let (w, h) = (
                1 + (rng.next_u64() % 40) as u32,
                1 + (rng.next_u64() % 40) as u32,
            );
            let n = 1 + (rng.next_u64() % [3, 30, 200][case % 3]) as usize;
            let pts = positions(&mut rng, n, w, h);
            rows.build(&pts, w, h);
            let all: Vec<u32> = (0..n as u32).collect();
            for j in 0..h {
                let sites = rows.sites();
                let ids = |list: &[u32]| list.iter().map(|&r| sites[r as usize]).collect();
                let (below, above): (Vec<Site>, Vec<Site>) =
                    (ids(rows.below(j)), ids(rows.above(j)));
                let y = Grid::centre_lattice(j);
                for list in [&below, &above] {
                    assert!(list.windows(2).all(|p| (p[0].x, p[0].v) < (p[1].x, p[1].v)));
                    assert!(list.iter().all(|s| [s.x, s.y] == pts[s.v as usize]));
                }
                assert!(below.iter().all(|s| s.y <= y));
                assert!(above.iter().all(|s| s.y > y));
                let below: Vec<u32> = below.iter().map(|s| s.v).collect();
                let above: Vec<u32> = above.iter().map(|s| s.v).collect();
                for i in 0..w {
                    let owner = nearest::<L2>(&all, &pts, [Grid::centre_lattice(i), y]);
                    assert!(
                        below.contains(&owner) || above.contains(&owner),
                        "case {case}: owner {owner} of ({i}, {j}) is no candidate"
                    );
                }
            }
        }
    }

    #[test]
    fn a_vehicle_lowest_at_a_single_point_stays_a_candidate() {
        // Vehicles 1 and 2 on the row of cell (5, j), three cells either side of its
        // centre, and vehicle 0 three cells below it: all three are as near the centre, so
        // vehicle 0 owns it, though its line touches the envelope only there.
        for j in [4, 5] {
            let (c, d) = ([Grid::centre_lattice(5), Grid::centre_lattice(j)], 3 << 16);
            let pts = vec![[c[0], c[1] - d], [c[0] - d, c[1]], [c[0] + d, c[1]]];
            let mut rows = RowCandidates::default();
            rows.build(&pts, 10, 10);
            assert_eq!(nearest::<L2>(&[0, 1, 2], &pts, c), 0);
            let sites = rows.sites();
            assert!(
                rows.below(j).iter().any(|&r| sites[r as usize].v == 0),
                "row {j}"
            );
        }
    }

    #[test]
    fn candidates_stay_near_the_row() {
        // A Poisson–Voronoi diagram of intensity λ meets a line in about (4/π)·√λ cells per
        // unit length: about 80 per row here. The two lists together stay within twice
        // that; without the carried envelopes they would hold every vehicle (4,000).
        let mut rng = SplitMix64::new(5);
        let (side, n) = (256u32, 4000usize);
        let pts: Vec<LatticePoint> = (0..n)
            .map(|_| [0, 0].map(|_: i32| (rng.next_u64() % (u64::from(side) << 16)) as i32))
            .collect();
        let mut rows = RowCandidates::default();
        rows.build(&pts, side, side);
        let mean = (0..side)
            .map(|j| (rows.below(j).len() + rows.above(j).len()) as f64)
            .sum::<f64>()
            / f64::from(side);
        let crossed = 4.0 / std::f64::consts::PI * (n as f64).sqrt();
        assert!(
            mean < 2.0 * crossed,
            "mean candidates per row {mean}, cells crossed {crossed}"
        );
    }

    #[test]
    fn sorting_by_x_is_stable_and_complete() {
        let mut rng = SplitMix64::new(2);
        let pts = positions(&mut rng, 5000, 4000, 10);
        let (mut out, mut scratch, mut count) = (Vec::new(), Vec::new(), Vec::new());
        sorted_by_x(&pts, &mut out, &mut scratch, &mut count);
        let mut expected: Vec<u32> = (0..pts.len() as u32).collect();
        expected.sort_by_key(|&v| (pts[v as usize][0], v));
        assert_eq!(out, expected);
    }
}
