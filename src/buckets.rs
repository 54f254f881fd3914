//! A uniform bucket grid over the vehicles, rebuilt on the CPU every iteration.
//!
//! # How it works
//! The vehicles' bounding box is split into square buckets of about two vehicles each
//! (so a tight cluster gets fine buckets, not one crowded bucket); a counting sort lists
//! each bucket's vehicles, in index order, in one array. A vehicle at the same lattice
//! point as one with a lower index is left out of the lists: ties go to the lowest index,
//! so it can own no cell, and a crowd of coincident vehicles (1,000 at one point: a 1×1
//! grid) is one entry, not a list every cell must scan. Both backends' assign stages read
//! it (the GPU gets it uploaded: O(n) words per iteration) to find, for each tile of cells,
//! the few vehicles that can own a cell in it (`cpu::assign`, `shaders/assign.wgsl`).

use crate::grid::LatticePoint;
use crate::shader_data::Params;

/// Vehicles sorted into a grid of square buckets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Buckets {
    /// Lattice coordinates of the lower-left corner of bucket (0, 0).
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
        2 * (n / 2).max(1) + 2
    }

    /// Buckets over `positions` (at least one position).
    pub fn build(positions: &[LatticePoint]) -> Buckets {
        let n = positions.len();
        let (mut lo, mut hi) = ([i32::MAX; 2], [i32::MIN; 2]);
        for p in positions {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let extent = [
            i64::from(hi[0]) - i64::from(lo[0]) + 1,
            i64::from(hi[1]) - i64::from(lo[1]) + 1,
        ];
        let target = (n / 2).max(1) as f64;
        let capacity = Self::capacity(n) as i64;
        let mut size = ((extent[0] as f64 * extent[1] as f64 / target).sqrt().ceil() as i64).max(1);
        let count = |size: i64| ((extent[0] + size - 1) / size, (extent[1] + size - 1) / size);
        while {
            let (c, r) = count(size);
            c * r > capacity
        } {
            size *= 2;
        }
        let (cols, rows) = count(size);
        let (cols, rows) = (cols as u32, rows as u32);
        let mut buckets = Buckets {
            origin: lo,
            size: size as i32,
            cols,
            rows,
            starts: vec![0; (cols * rows) as usize + 1],
            vehicles: vec![0; n],
        };
        let index: Vec<usize> = positions.iter().map(|&p| buckets.index_of(p)).collect();
        for &b in &index {
            buckets.starts[b + 1] += 1;
        }
        for b in 0..(cols * rows) as usize {
            buckets.starts[b + 1] += buckets.starts[b];
        }
        let mut fill = buckets.starts.clone();
        for (v, &b) in index.iter().enumerate() {
            buckets.vehicles[fill[b] as usize] = v as u32;
            fill[b] += 1;
        }
        buckets.drop_shadowed(positions);
        buckets
    }

    /// Leaves out of every bucket's list the vehicles at the same lattice point as a lower
    /// index (coincident vehicles share a bucket), keeping each list ascending.
    fn drop_shadowed(&mut self, positions: &[LatticePoint]) {
        let mut kept = 0usize;
        let mut scratch: Vec<u32> = Vec::new();
        let mut begin = 0usize;
        for b in 0..self.starts.len() - 1 {
            let end = self.starts[b + 1] as usize;
            let list = &self.vehicles[begin..end];
            let at = |v: u32| positions[v as usize];
            scratch.clear();
            if list.len() <= 8 {
                // Few: compare with the lower indices kept so far (the list ascends).
                for &v in list {
                    if !scratch.iter().any(|&u| at(u) == at(v)) {
                        scratch.push(v);
                    }
                }
            } else {
                // Many: sort by (point, index), keep the first of each point, re-sort.
                scratch.extend_from_slice(list);
                scratch.sort_unstable_by_key(|&v| (at(v), v));
                scratch.dedup_by_key(|v| at(*v));
                scratch.sort_unstable();
            }
            self.vehicles[kept..kept + scratch.len()].copy_from_slice(&scratch);
            kept += scratch.len();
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

    /// Writes the bucket grid's shape into the iteration constants.
    pub fn apply(&self, params: &mut Params) {
        params.bucket_origin = self.origin;
        params.bucket_size = self.size;
        params.bucket_cols = self.cols;
        params.bucket_rows = self.rows;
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
