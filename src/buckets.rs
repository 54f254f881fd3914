//! A uniform bucket grid over the vehicles, rebuilt every iteration: the CPU twin of
//! `shaders/buckets.wgsl` (`gpu::buckets`), which builds the same grid, word for word, on
//! the device.
//!
//! # How it works
//! The vehicles' bounding box `[lo, hi]` is split into square buckets of side `size`, the
//! smallest for which the grid, `cols = (hi.x − lo.x) / size + 1` by `rows = (hi.y − lo.y)
//! / size + 1`, has at most [`Buckets::capacity`] `= max(n / 2, 1)` buckets (about two
//! vehicles a bucket, so a tight cluster gets fine buckets, not one crowded bucket). The
//! bucket count falls as `size` grows, so `size` is found by bisection in `u32` arithmetic
//! ([`Buckets::shape`], the same on the device). A counting sort lists each bucket's
//! vehicles, ascending by index, in one array. A vehicle at the same lattice point as one
//! with a lower index is left out of the lists: ties go to the lowest index, so it can own
//! no cell, and a crowd of coincident vehicles (1,000 at one point: a 1×1 grid) is one
//! entry, not a list every cell must scan. Both backends' assign stages read it
//! (`cpu::assign`, `shaders/assign.wgsl`) to find, for each tile of cells, the few
//! vehicles that can own a cell in it. [`Buckets::build_into`] reuses the vectors of the
//! last build: the CPU backend allocates nothing per iteration.
//!
//! Lattice coordinates are below 2^30 in magnitude (`grid.rs`), so every extent and
//! quotient here fits `u32`.

use crate::grid::LatticePoint;

/// Vehicles sorted into a grid of square buckets.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Buckets {
    /// Lattice coordinates of the lower-left corner of bucket (0, 0): the smallest
    /// coordinates of the vehicles.
    pub origin: [i32; 2],
    /// Bucket side, lattice units (at least 1).
    pub size: i32,
    /// Buckets along x.
    pub cols: u32,
    /// Buckets along y.
    pub rows: u32,
    /// `starts[b]..starts[b + 1]` indexes `vehicles` for bucket `b = by · cols + bx`.
    pub starts: Vec<u32>,
    /// Vehicle indices, grouped by bucket, ascending within each; only the lowest index
    /// of the vehicles at one lattice point (the others can own no cell).
    pub vehicles: Vec<u32>,
}

impl Buckets {
    /// Most buckets ever used for `n` vehicles (GPU buffers are sized once, from this).
    pub fn capacity(n: usize) -> usize {
        (n / 2).max(1)
    }

    /// `(size, cols, rows)` of the grid over the box `[lo, hi]` for `n` vehicles: the
    /// smallest side whose grid has at most [`Buckets::capacity`] buckets. Twin of
    /// `bucket_shape` in shaders/buckets.wgsl (the same `u32` operations).
    pub fn shape(lo: [i32; 2], hi: [i32; 2], n: usize) -> (u32, u32, u32) {
        let capacity = Self::capacity(n) as u32;
        let span = [
            (hi[0] as u32).wrapping_sub(lo[0] as u32),
            (hi[1] as u32).wrapping_sub(lo[1] as u32),
        ];
        let fits = |size: u32| {
            let cols = span[0] / size + 1;
            let rows = span[1] / size + 1;
            rows <= capacity / cols
        };
        // fits(span.max() + 1) holds (a 1×1 grid); find the least size that fits.
        let (mut low, mut high) = (1u32, span[0].max(span[1]) + 1);
        while low < high {
            let mid = low + (high - low) / 2;
            if fits(mid) {
                high = mid;
            } else {
                low = mid + 1;
            }
        }
        (low, span[0] / low + 1, span[1] / low + 1)
    }

    /// Buckets over `positions` (at least one position).
    pub fn build(positions: &[LatticePoint]) -> Buckets {
        let mut buckets = Buckets::default();
        buckets.build_into(positions);
        buckets
    }

    /// Rebuilds `self` over `positions` (at least one position), reusing its vectors.
    pub fn build_into(&mut self, positions: &[LatticePoint]) {
        let n = positions.len();
        assert!(n > 0, "a bucket grid needs at least one vehicle");
        let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
        for p in positions {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let (size, cols, rows) = Self::shape(lo, hi, n);
        self.origin = lo;
        self.size = size as i32;
        self.cols = cols;
        self.rows = rows;
        let count = (cols * rows) as usize;
        self.starts.clear();
        self.starts.resize(count + 1, 0);
        self.vehicles.clear();
        self.vehicles.resize(n, 0);
        // Counting sort: sizes at b + 1, their prefix sums (starts[b] the beginning of b),
        // each vehicle placed at its bucket's cursor starts[b] (which ends at the next
        // bucket's beginning), then the starts moved back up by one.
        for &p in positions {
            let b = self.index_of(p);
            self.starts[b + 1] += 1;
        }
        for b in 0..count {
            self.starts[b + 1] += self.starts[b];
        }
        for (v, &p) in positions.iter().enumerate() {
            let b = self.index_of(p);
            self.vehicles[self.starts[b] as usize] = v as u32;
            self.starts[b] += 1;
        }
        self.starts.copy_within(0..count, 1);
        self.starts[0] = 0;
        self.drop_shadowed(positions);
    }

    /// Leaves out of every bucket's list the vehicles at the same lattice point as a lower
    /// index (coincident vehicles share a bucket), keeping each list ascending; in place.
    fn drop_shadowed(&mut self, positions: &[LatticePoint]) {
        let at = |v: u32| positions[v as usize];
        let mut kept = 0usize;
        let mut begin = 0usize;
        for b in 0..self.starts.len() - 1 {
            let end = self.starts[b + 1] as usize;
            let first = kept;
            if end - begin <= 8 {
                // Few: compare with the lower indices kept so far (the list ascends).
                for k in begin..end {
                    let v = self.vehicles[k];
                    if !self.vehicles[first..kept].iter().any(|&u| at(u) == at(v)) {
                        self.vehicles[kept] = v;
                        kept += 1;
                    }
                }
            } else {
                // Many: sort by (point, index), keep the first of each point, re-sort.
                let list = &mut self.vehicles[begin..end];
                list.sort_unstable_by_key(|&v| (at(v), v));
                let mut unique = 0;
                for k in 0..list.len() {
                    if k == 0 || at(list[k]) != at(list[unique - 1]) {
                        list[unique] = list[k];
                        unique += 1;
                    }
                }
                list[..unique].sort_unstable();
                self.vehicles.copy_within(begin..begin + unique, first);
                kept += unique;
            }
            begin = end;
            self.starts[b + 1] = kept as u32;
        }
        self.vehicles.truncate(kept);
    }

    /// Bucket column (or row) of lattice coordinate `x` along axis `axis`, clamped to the grid.
    pub fn coordinate(&self, x: i64, axis: usize) -> u32 {
        let last = if axis == 0 { self.cols } else { self.rows } - 1;
        let k = (x - i64::from(self.origin[axis])).div_euclid(i64::from(self.size));
        k.clamp(0, i64::from(last)) as u32
    }

    fn index_of(&self, p: LatticePoint) -> usize {
        let bx = self.coordinate(i64::from(p[0]), 0);
        let by = self.coordinate(i64::from(p[1]), 1);
        (by * self.cols + bx) as usize
    }

    /// The vehicles of bucket `(bx, by)`.
    pub fn bucket(&self, bx: u32, by: u32) -> &[u32] {
        let b = (by * self.cols + bx) as usize;
        &self.vehicles[self.starts[b] as usize..self.starts[b + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_vehicle_is_in_exactly_its_bucket() {
        let positions: Vec<LatticePoint> = (0..1000)
            .map(|k| [(k * 7919 % 100_003) * 37, (k * 104_729 % 99_991) * 41])
            .collect();
        let b = Buckets::build(&positions);
        assert!((b.cols * b.rows) as usize <= Buckets::capacity(positions.len()));
        let mut seen = vec![false; positions.len()];
        for by in 0..b.rows {
            for bx in 0..b.cols {
                let list = b.bucket(bx, by);
                assert!(list.windows(2).all(|w| w[0] < w[1]));
                for &v in list {
                    let p = positions[v as usize];
                    assert_eq!(
                        (b.coordinate(p[0].into(), 0), b.coordinate(p[1].into(), 1)),
                        (bx, by)
                    );
                    seen[v as usize] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn the_shape_is_the_smallest_side_that_fits() {
        // Against a scan over every side, in i64: boxes of every kind of extent.
        let boxes = [
            ([0, 0], [0, 0], 1),
            ([5, -7], [5, -7], 1000),
            ([0, 0], [1, 0], 2),
            ([-3, 4], [90, 4], 7),
            ([0, 0], [999, 999], 1000),
            ([10, 20], [300, 31], 64),
            ([0, 0], [4095, 17], 100),
            ([-1000, -1000], [1000, 2500], 999),
        ];
        for (lo, hi, n) in boxes {
            let (size, cols, rows) = Buckets::shape(lo, hi, n);
            let grid = |s: i64| {
                let c = (i64::from(hi[0]) - i64::from(lo[0])) / s + 1;
                let r = (i64::from(hi[1]) - i64::from(lo[1])) / s + 1;
                (c, r)
            };
            let fits = |s: i64| grid(s).0 * grid(s).1 <= Buckets::capacity(n) as i64;
            let least = (1..).find(|&s| fits(s)).unwrap();
            assert_eq!(i64::from(size), least, "{lo:?} {hi:?} {n}");
            assert_eq!((i64::from(cols), i64::from(rows)), grid(least));
        }
        // The largest lattice: 2^30 a side, a million vehicles.
        let (size, cols, rows) = Buckets::shape([0, 0], [1 << 30, 1 << 30], 1_000_000);
        assert!(u64::from(cols) * u64::from(rows) <= 500_000);
        let (c, r) = (
            (1u64 << 30) / u64::from(size - 1) + 1,
            (1u64 << 30) / u64::from(size - 1) + 1,
        );
        assert!(c * r > 500_000, "size {size} is not the least");
    }

    #[test]
    fn a_rebuild_reuses_its_vectors_and_equals_a_fresh_build() {
        let spread: Vec<LatticePoint> = (0..1000)
            .map(|k| [(k * 7919 % 100_003) * 37, (k * 104_729 % 99_991) * 41])
            .collect();
        let crowd = vec![[3, 4]; 1000];
        let mut b = Buckets::build(&spread);
        let (starts, vehicles) = (b.starts.as_ptr(), b.vehicles.as_ptr());
        b.build_into(&crowd);
        assert_eq!(b, Buckets::build(&crowd));
        b.build_into(&spread);
        assert_eq!(b, Buckets::build(&spread));
        assert_eq!((b.starts.as_ptr(), b.vehicles.as_ptr()), (starts, vehicles));
    }

    #[test]
    fn coincident_and_collinear_vehicles_fit_the_capacity() {
        for (positions, listed) in [
            (vec![[5, 5]; 100], 1),
            ((0..100).map(|k| [k << 20, 7]).collect(), 100),
        ] {
            let b = Buckets::build(&positions);
            assert!((b.cols * b.rows) as usize <= Buckets::capacity(positions.len()));
            assert_eq!(b.starts[(b.cols * b.rows) as usize], listed);
        }
    }

    #[test]
    fn coincident_vehicles_keep_only_the_lowest_index() {
        // 1,000 at one point: one bucket with vehicle 0. Then crowds at a few points among
        // spread vehicles (small and large buckets): each point keeps its lowest index.
        let b = Buckets::build(&vec![[123, -456]; 1000]);
        assert_eq!((b.cols, b.rows, b.vehicles.clone()), (1, 1, vec![0]));
        let mut positions: Vec<LatticePoint> = (0..3000)
            .map(|k| [(k * 7919 % 100_003) * 37, (k * 104_729 % 99_991) * 41])
            .collect();
        for k in (0..3000).step_by(3) {
            positions[k] = positions[[5, 17, 2999][k / 3 % 3]];
        }
        positions[2] = positions[5];
        let b = Buckets::build(&positions);
        let mut kept: Vec<u32> = Vec::new();
        for by in 0..b.rows {
            for bx in 0..b.cols {
                let list = b.bucket(bx, by);
                assert!(list.windows(2).all(|w| w[0] < w[1]));
                kept.extend_from_slice(list);
            }
        }
        kept.sort_unstable();
        let expected: Vec<u32> = (0..3000u32)
            .filter(|&v| (0..v).all(|u| positions[u as usize] != positions[v as usize]))
            .collect();
        assert_eq!(kept, expected);
        assert!(expected.len() < 2100, "the test must make crowds");
    }
}
