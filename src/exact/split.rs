//! Per iteration: the cells Voronoi edges cross, and the vehicles whose Voronoi cells meet
//! each of them.
//!
//! # How it works
//! Positions are taken in cell coordinates (lattice / 2^16, exact in `f64`). Each vehicle's
//! Voronoi cell, within a box one cell larger than the grid on every side, is the box
//! clipped by its bisector half-planes against the other vehicles, nearest buckets first,
//! until the next ring of buckets is farther than twice the cell's farthest vertex (no
//! vehicle beyond can cut it). Each edge of that polygon is walked through the cells it
//! passes within [`PAD`] of (a supercover of the segment, slightly widened so that the
//! rounding of the polygon's vertices cannot drop a cell an exact edge crosses). The
//! vehicles walked through a cell, together with the owner of its centre (the exact
//! nearest vehicle, ties to the lowest index: the backends' owner), are its
//! candidates.
//!
//! Why that set holds every vehicle whose Voronoi cell meets the square's interior: such
//! a Voronoi cell either holds the whole square (then it holds the centre, and its vehicle
//! is the centre's owner, because a bisector through the centre would leave part of the
//! square to another vehicle) or it does not, and then its boundary crosses the square and
//! its vehicle walked through it. A candidate whose Voronoi cell only touches the square
//! gets a part of zero area. Each candidate's part is the square (or the domain's part of
//! it) clipped by its bisectors against the other candidates: a vehicle that is not a
//! candidate owns no point inside the square, so no bisector is missing.
//!
//! Coincident vehicles: the lowest index keeps the position's Voronoi cell, the others own
//! nothing (the backends' tie rule), so they take no part here.

use glam::DVec2;
use rayon::prelude::*;

use crate::geometry::HalfPlane;
use crate::grid::{LatticePoint, SUBCELL};

/// How far (in cells) beyond a Voronoi edge the walk still marks cells.
pub const PAD: f64 = 1e-6;

/// The vehicles sorted into square buckets, for nearest-vehicle and ring searches.
pub struct Buckets {
    /// Bucket side, lattice units.
    side: i64,
    nx: i64,
    ny: i64,
    /// `starts[b]..starts[b + 1]` index `members`.
    starts: Vec<u32>,
    members: Vec<u32>,
}

impl Buckets {
    /// About one vehicle per bucket over a grid of `width` × `height` cells.
    pub fn new(lattice: &[LatticePoint], width: u32, height: u32, alive: &[bool]) -> Buckets {
        let (w, h) = (i64::from(width) * SUBCELL, i64::from(height) * SUBCELL);
        let n = alive.iter().filter(|&&a| a).count().max(1) as f64;
        let side = (((w as f64) * (h as f64) / n).sqrt().ceil() as i64).max(SUBCELL);
        let (nx, ny) = (w / side + 1, h / side + 1);
        let bucket = |p: &LatticePoint| {
            let bx = (i64::from(p[0]) / side).clamp(0, nx - 1);
            let by = (i64::from(p[1]) / side).clamp(0, ny - 1);
            (by * nx + bx) as usize
        };
        let mut counts = vec![0u32; (nx * ny) as usize + 1];
        for (p, _) in lattice.iter().zip(alive).filter(|(_, &a)| a) {
            counts[bucket(p) + 1] += 1;
        }
        for k in 1..counts.len() {
            counts[k] += counts[k - 1];
        }
        let mut fill = counts.clone();
        let mut members = vec![0u32; counts[counts.len() - 1] as usize];
        for (v, p) in lattice.iter().enumerate() {
            if alive[v] {
                let b = bucket(p);
                members[fill[b] as usize] = v as u32;
                fill[b] += 1;
            }
        }
        Buckets {
            side,
            nx,
            ny,
            starts: counts,
            members,
        }
    }

    /// The vehicles that are alive, bucket by bucket (row-major): neighbours near each
    /// other in the list.
    pub fn members(&self) -> &[u32] {
        &self.members
    }

    fn cell(&self, x: i64, y: i64) -> (i64, i64) {
        (
            (x / self.side).clamp(0, self.nx - 1),
            (y / self.side).clamp(0, self.ny - 1),
        )
    }

    /// The vehicles of the buckets at Chebyshev distance `r` from bucket `(bx, by)`;
    /// `false` when the ring lies wholly outside the bucket grid.
    fn ring(&self, bx: i64, by: i64, r: i64, mut visit: impl FnMut(u32)) -> bool {
        let (x0, x1, y0, y1) = (bx - r, bx + r, by - r, by + r);
        if x0 < 0 && y0 < 0 && x1 >= self.nx && y1 >= self.ny {
            return false;
        }
        let mut bucket = |x: i64, y: i64| {
            if x >= 0 && y >= 0 && x < self.nx && y < self.ny {
                let b = (y * self.nx + x) as usize;
                for &v in &self.members[self.starts[b] as usize..self.starts[b + 1] as usize] {
                    visit(v);
                }
            }
        };
        if r == 0 {
            bucket(bx, by);
            return true;
        }
        for x in x0..=x1 {
            bucket(x, y0);
            bucket(x, y1);
        }
        for y in y0 + 1..y1 {
            bucket(x0, y);
            bucket(x1, y);
        }
        true
    }

    /// The vehicle nearest lattice point `q` (exact squared distances, ties to the lowest
    /// index): the owner the backends give a cell centre at `q`.
    pub fn nearest(&self, lattice: &[LatticePoint], q: [i64; 2]) -> u32 {
        let (bx, by) = self.cell(q[0], q[1]);
        let mut best = (u64::MAX, u32::MAX);
        for r in 0.. {
            // Vehicles in ring r and beyond are at least (r − 1)·side away.
            let reach = (r.max(1) as u64 - 1).saturating_mul(self.side as u64);
            if best.1 != u32::MAX && reach.saturating_mul(reach) > best.0 {
                break;
            }
            let more = self.ring(bx, by, r, |v| {
                let p = lattice[v as usize];
                let (dx, dy) = (i64::from(p[0]) - q[0], i64::from(p[1]) - q[1]);
                let d2 = (dx * dx + dy * dy) as u64;
                best = best.min((d2, v));
            });
            if !more {
                break;
            }
        }
        best.1
    }

    /// The vehicle nearest lattice point `q`, as [`Buckets::nearest`], searching only the
    /// buckets within the distance of the nearest of `seeds` (any vehicles: the nearer
    /// they are, the fewer buckets): every vehicle at least as near as the best seed lies
    /// in them. Falls back to [`Buckets::nearest`] without seeds.
    pub fn nearest_from(&self, lattice: &[LatticePoint], q: [i64; 2], seeds: &[u32]) -> u32 {
        let d2 = |v: u32| {
            let p = lattice[v as usize];
            let (dx, dy) = (i64::from(p[0]) - q[0], i64::from(p[1]) - q[1]);
            (dx * dx + dy * dy) as u64
        };
        let Some(mut best) = seeds.iter().map(|&v| (d2(v), v)).min() else {
            return self.nearest(lattice, q);
        };
        // Beyond `reach` on either axis a vehicle is farther than the best seed (the `f64`
        // root of a squared distance below 2^62 is off by far less than the margin of 2).
        let reach = (best.0 as f64).sqrt() as i64 + 2;
        let (x0, y0) = self.cell(q[0] - reach, q[1] - reach);
        let (x1, y1) = self.cell(q[0] + reach, q[1] + reach);
        for y in y0..=y1 {
            let row = (y * self.nx) as usize;
            let members = &self.members[self.starts[row + x0 as usize] as usize
                ..self.starts[row + x1 as usize + 1] as usize];
            for &v in members {
                best = best.min((d2(v), v));
            }
        }
        best.1
    }
}

/// Vehicle `v`'s position in cell coordinates.
pub fn cell_point(p: LatticePoint) -> DVec2 {
    DVec2::new(f64::from(p[0]), f64::from(p[1])) / SUBCELL as f64
}

/// `alive[v]`: whether no vehicle of lower index shares `v`'s lattice point.
pub fn alive(lattice: &[LatticePoint]) -> Vec<bool> {
    let mut order: Vec<u32> = (0..lattice.len() as u32).collect();
    order.par_sort_unstable_by_key(|&v| (lattice[v as usize], v));
    let mut alive = vec![true; lattice.len()];
    for w in order.windows(2) {
        if lattice[w[0] as usize] == lattice[w[1] as usize] {
            alive[w[1] as usize] = false;
        }
    }
    alive
}

/// Vehicle `v`'s Voronoi cell within the box `[-1, width + 1] × [-1, height + 1]` (cell
/// coordinates), counter-clockwise.
pub fn voronoi_cell(
    v: u32,
    lattice: &[LatticePoint],
    buckets: &Buckets,
    width: u32,
    height: u32,
) -> Vec<DVec2> {
    voronoi_cell_with(v, lattice, buckets, width, height, |_| {})
}

/// [`voronoi_cell`], calling `cut` with each bisector half-plane that cut the cell when it
/// was applied (a vertex on its far side): the cell is the box inside all of them, since a
/// half-plane that cut nothing held the cell then and so holds it at the end.
pub fn voronoi_cell_with(
    v: u32,
    lattice: &[LatticePoint],
    buckets: &Buckets,
    width: u32,
    height: u32,
    cut: impl FnMut(&HalfPlane),
) -> Vec<DVec2> {
    let mut labels = Vec::new();
    voronoi_cell_labelled(v, lattice, buckets, width, height, &mut labels, cut)
}

/// [`voronoi_cell_with`], with each edge's neighbour into `labels`: `labels[k]` is the
/// vehicle whose bisector with `v` bounds the edge from vertex `k` to vertex `k + 1`,
/// [`BOX_SIDE`] for a side of the box.
pub fn voronoi_cell_labelled(
    v: u32,
    lattice: &[LatticePoint],
    buckets: &Buckets,
    width: u32,
    height: u32,
    labels: &mut Vec<u32>,
    mut cut: impl FnMut(&HalfPlane),
) -> Vec<DVec2> {
    let mut cell = CellBuffers::default();
    voronoi_cell_seen(
        v,
        lattice,
        buckets,
        width,
        height,
        &mut cell,
        |_, half, worst| {
            if worst > 0.0 {
                cut(half);
            }
        },
    );
    *labels = cell.labels;
    cell.poly
}

/// A Voronoi cell ([`voronoi_cell_seen`]) and its edges' labels, with the buffers its
/// clips alternate with: made once per worker and reused from vehicle to vehicle.
#[derive(Debug, Default)]
pub struct CellBuffers {
    /// The cell, counter-clockwise.
    pub poly: Vec<DVec2>,
    /// `labels[k]`: the neighbour whose bisector bounds the edge from `poly[k]`.
    pub labels: Vec<u32>,
    next: Vec<DVec2>,
    next_labels: Vec<u32>,
}

/// [`voronoi_cell_labelled`] into `cell`, calling `seen(u, half, worst)` for every vehicle
/// `u` whose bisector half-plane `half` was tested against the cell, with the largest
/// [`HalfPlane::side`] of the cell's vertices then (`> 0`: it cut the cell). A vehicle
/// never tested lies farther than twice the cell's reach: its bisector misses the cell
/// by more than [`PAD`] / 2.
pub fn voronoi_cell_seen(
    v: u32,
    lattice: &[LatticePoint],
    buckets: &Buckets,
    width: u32,
    height: u32,
    cell: &mut CellBuffers,
    mut seen: impl FnMut(u32, &HalfPlane, f64),
) {
    let p = cell_point(lattice[v as usize]);
    let (w, h) = (f64::from(width) + 1.0, f64::from(height) + 1.0);
    let CellBuffers {
        poly,
        labels,
        next,
        next_labels,
    } = cell;
    poly.clear();
    poly.extend([
        DVec2::new(-1.0, -1.0),
        DVec2::new(w, -1.0),
        DVec2::new(w, h),
        DVec2::new(-1.0, h),
    ]);
    labels.clear();
    labels.extend([BOX_SIDE; 4]);
    let q = lattice[v as usize];
    let (bx, by) = buckets.cell(i64::from(q[0]), i64::from(q[1]));
    let side = buckets.side as f64 / SUBCELL as f64;
    for r in 0.. {
        let reach = poly
            .iter()
            .map(|&c| (c - p).length_squared())
            .fold(0.0, f64::max)
            .sqrt();
        // Vehicles in rings beyond r − 1 are at least (r − 1)·side away; one farther than
        // twice the farthest vertex cannot cut the cell.
        if r > 0 && (r - 1) as f64 * side > 2.0 * reach * (1.0 + 1e-12) + PAD {
            break;
        }
        // A vehicle farther than that from `p` (the reach only shrinks within the ring).
        let far = 2.0 * reach * (1.0 + 1e-12) + PAD;
        let more = buckets.ring(bx, by, r, |u| {
            let pu = cell_point(lattice[u as usize]);
            if u != v && lattice[u as usize] != q && !poly.is_empty() && (pu - p).length() <= far {
                let half = HalfPlane::nearer(p, pu);
                let worst = poly
                    .iter()
                    .fold(f64::NEG_INFINITY, |m, &c| m.max(half.side(c)));
                // A half-plane with every vertex inside leaves the cell as it is.
                if worst > 0.0 {
                    clip_labelled(poly, labels, &half, u, next, next_labels);
                    std::mem::swap(poly, next);
                    std::mem::swap(labels, next_labels);
                }
                seen(u, &half, worst);
            }
        });
        if !more {
            break;
        }
    }
}

/// The label of a Voronoi cell's edge along the box around the grid (no neighbour).
pub const BOX_SIDE: u32 = u32::MAX;

/// `geometry::clip` of `poly` by `half` (the bisector against vehicle `label`), carrying
/// each edge's label (`labels[k]`: the edge from vertex `k`): an edge kept wholly or in
/// part keeps its label, and the edge the clip adds along the line gets `label`.
pub fn clip_labelled(
    poly: &[DVec2],
    labels: &[u32],
    half: &HalfPlane,
    label: u32,
    out: &mut Vec<DVec2>,
    out_labels: &mut Vec<u32>,
) {
    out.clear();
    out_labels.clear();
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        let (sa, sb) = (half.side(a), half.side(b));
        if sa <= 0.0 {
            out.push(a);
            // From a vertex on the line towards an outer one, the next output vertex is
            // where the polygon comes back in: along the line.
            out_labels.push(if sa == 0.0 && sb > 0.0 {
                label
            } else {
                labels[k]
            });
        }
        if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
            out.push(a + (b - a) * (sa / (sa - sb)));
            // Leaving: the line follows; coming in: the rest of the edge.
            out_labels.push(if sa < 0.0 { label } else { labels[k] });
        }
    }
}

/// The cells `(i, j)` inside a `width` × `height` grid that the segment `a b` (cell
/// coordinates) passes within [`PAD`] of, as row-major indices.
pub fn walk(a: DVec2, b: DVec2, width: u32, height: u32, mut mark: impl FnMut(u32)) {
    let (a, b) = if a.x <= b.x { (a, b) } else { (b, a) };
    let (w, h) = (i64::from(width), i64::from(height));
    let c0 = ((a.x - PAD).floor() as i64).max(0);
    let c1 = ((b.x + PAD).floor() as i64).min(w - 1);
    let dx = b.x - a.x;
    for c in c0..=c1 {
        let (lo, hi) = (c as f64 - PAD, c as f64 + 1.0 + PAD);
        let (t0, t1) = if dx > 0.0 {
            (((lo - a.x) / dx).max(0.0), ((hi - a.x) / dx).min(1.0))
        } else {
            (0.0, 1.0)
        };
        if t0 > t1 {
            continue;
        }
        let (y0, y1) = (a.y + (b.y - a.y) * t0, a.y + (b.y - a.y) * t1);
        let r0 = ((y0.min(y1) - PAD).floor() as i64).max(0);
        let r1 = ((y0.max(y1) + PAD).floor() as i64).min(h - 1);
        for r in r0..=r1 {
            mark((r * w + c) as u32);
        }
    }
}

/// Every `(cell, vehicle)` with a Voronoi edge of the vehicle passing through the cell,
/// sorted and without repeats.
pub fn crossings(
    lattice: &[LatticePoint],
    alive: &[bool],
    buckets: &Buckets,
    width: u32,
    height: u32,
) -> Vec<(u32, u32)> {
    // (cell << 32 | vehicle): sorting the keys sorts the pairs.
    let keys: Vec<u64> = (0..lattice.len() as u32)
        .into_par_iter()
        .filter(|&v| alive[v as usize])
        .flat_map_iter(|v| {
            let poly = voronoi_cell(v, lattice, buckets, width, height);
            let mut cells = Vec::new();
            let n = poly.len();
            for k in 0..n {
                walk(poly[k], poly[(k + 1) % n], width, height, |c| cells.push(c));
            }
            cells.sort_unstable();
            cells.dedup();
            cells
                .into_iter()
                .map(move |c| u64::from(c) << 32 | u64::from(v))
        })
        .collect();
    // In cell order: a counting pass by row, then each row's few keys sorted.
    let row = |k: u64| ((k >> 32) as u32 / width) as usize;
    let mut starts = vec![0usize; height as usize + 1];
    for &k in &keys {
        starts[row(k) + 1] += 1;
    }
    for r in 1..starts.len() {
        starts[r] += starts[r - 1];
    }
    let mut fill = starts.clone();
    let mut sorted = vec![0u64; keys.len()];
    for &k in &keys {
        let r = row(k);
        sorted[fill[r]] = k;
        fill[r] += 1;
    }
    let mut rows = Vec::with_capacity(height as usize);
    let mut rest = &mut sorted[..];
    for r in 0..height as usize {
        let (this, next) = std::mem::take(&mut rest).split_at_mut(starts[r + 1] - starts[r]);
        rows.push(this);
        rest = next;
    }
    rows.par_iter_mut().for_each(|r| r.sort_unstable());
    sorted.dedup();
    sorted
        .into_iter()
        .map(|k| ((k >> 32) as u32, k as u32))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: i32 = SUBCELL as i32;

    #[test]
    fn nearest_ties_go_to_the_lowest_index() {
        let lattice = [[0, 0], [2 * S, 0], [0, 0]];
        let alive = alive(&lattice);
        assert_eq!(alive, vec![true, true, false]);
        let b = Buckets::new(&lattice, 4, 4, &alive);
        assert_eq!(b.nearest(&lattice, [i64::from(S), 0]), 0);
        assert_eq!(b.nearest(&lattice, [i64::from(S) + 1, 0]), 1);
        // Seeded by the farther vehicle, or by the coincident one that owns nothing.
        assert_eq!(b.nearest_from(&lattice, [i64::from(S), 0], &[1]), 0);
        assert_eq!(b.nearest_from(&lattice, [i64::from(S), 0], &[2]), 0);
        assert_eq!(b.nearest_from(&lattice, [i64::from(S) + 1, 0], &[0, 2]), 1);
    }

    #[test]
    fn seeded_nearest_is_the_exact_nearest() {
        let mut rng = crate::rng::SplitMix64::new(3);
        let (w, h) = (64u32, 48u32);
        let mut coordinate = |n: u32| (rng.next_f64() * f64::from(n) * f64::from(S)) as i32;
        let mut lattice: Vec<LatticePoint> =
            (0..300).map(|_| [coordinate(w), coordinate(h)]).collect();
        lattice.push(lattice[5]);
        let queries: Vec<[i64; 2]> = (0..3000)
            .map(|k| {
                if k % 3 == 0 {
                    // On a vehicle, or exactly between two (ties).
                    let (a, b) = (lattice[k % 301], lattice[(k * 7) % 301]);
                    [
                        (i64::from(a[0]) + i64::from(b[0])) / 2,
                        (i64::from(a[1]) + i64::from(b[1])) / 2,
                    ]
                } else {
                    [i64::from(coordinate(w)), i64::from(coordinate(h))]
                }
            })
            .collect();
        let alive = alive(&lattice);
        let b = Buckets::new(&lattice, w, h, &alive);
        let d2 = |v: usize, q: [i64; 2]| {
            let (dx, dy) = (
                i64::from(lattice[v][0]) - q[0],
                i64::from(lattice[v][1]) - q[1],
            );
            dx * dx + dy * dy
        };
        for (k, &q) in queries.iter().enumerate() {
            let brute = (0..lattice.len())
                .filter(|&v| alive[v])
                .min_by_key(|&v| (d2(v, q), v))
                .unwrap() as u32;
            let seeds: Vec<u32> = (0..k % 4)
                .map(|m| ((k * 13 + m * 101) % 301) as u32)
                .collect();
            assert_eq!(
                b.nearest_from(&lattice, q, &seeds),
                brute,
                "{q:?} {seeds:?}"
            );
            assert_eq!(b.nearest(&lattice, q), brute, "{q:?}");
        }
    }

    #[test]
    fn two_vehicles_split_the_middle_column() {
        // Vehicles at x = 1.5 and x = 2.5 cells on a 4×2 grid: the bisector x = 2 runs
        // along a cell side, so the walk marks columns 1 and 2 for both.
        let lattice = [[3 * S / 2, S], [5 * S / 2, S]];
        let alive = alive(&lattice);
        let b = Buckets::new(&lattice, 4, 2, &alive);
        let pairs = crossings(&lattice, &alive, &b, 4, 2);
        let cells0: Vec<u32> = pairs.iter().filter(|p| p.1 == 0).map(|p| p.0).collect();
        assert_eq!(cells0, vec![1, 2, 5, 6]);
        let poly = voronoi_cell(0, &lattice, &b, 4, 2);
        let area = crate::geometry::signed_area(&poly);
        assert!((area - 3.0 * 4.0).abs() < 1e-9, "{area}");
    }
}
