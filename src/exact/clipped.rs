//! Uniform density and f = x²: each vehicle's sums are the moments of its Voronoi cell
//! clipped to the lattice-snapped domain (within the grid), computed per vehicle from
//! polygons, independent of the resolution.
//!
//! # Why this is the grid's answer
//! Exact geometry gives every cell `S` its part inside the domain, divided among the
//! vehicles whose Voronoi cells meet it; with φ = 1 and f = x² each part adds its area,
//! first moment and second moment about its vehicle. Summed over the cells, a vehicle's
//! parts tile its Voronoi cell ∩ domain ∩ grid (the cells tile the grid, and each cell's
//! parts its domain part), and moments add over a tiling. So the sums are those of one
//! polygon per vehicle: the domain's boundary polygon clipped by the grid's rectangle and
//! the vehicle's bisector half-planes, minus each obstacle clipped the same way (the
//! obstacles lie inside the boundary and apart from each other). The grid adds nothing
//! else: cells wholly outside the domain and the outer parts of crossed cells carry no
//! area of it.
//!
//! # How
//! The vehicle's Voronoi cell is built as in `split.rs` ([`split::voronoi_cell_with`]),
//! keeping the bisector half-planes that cut it. A polygon of the domain whose edges all
//! miss the cell's bounding box (widened by [`split::PAD`]) holds the cell wholly or not at
//! all, which one point-in-polygon test of an inner point of the cell tells: the moments
//! are then the cell's own or zero. Otherwise the polygon is clipped by the grid's four
//! sides and the kept bisectors (Sutherland–Hodgman, `geometry::clip`; a non-convex
//! polygon may come out with zero-area edges along a bisector, which bound no area), and
//! its moments are taken about the vehicle. Clipping by the bisectors themselves, not by
//! the cell's edges, keeps every line well defined: an edge between two vertices that
//! rounding put almost on one point has no reliable direction, a bisector always has one.
//!
//! The work is O(neighbours) per vehicle plus O(vertices) per domain polygon near it, and
//! one vehicle's sums depend on the positions only: the same on every backend and for any
//! thread count.

use glam::DVec2;
use rayon::prelude::*;

use crate::geometry::{
    bounding_box, box_halves, clip_all_into, contains, signed_area, HalfPlane, Moments,
};
use crate::grid::LatticePoint;

use super::owned::{self, Inside};
use super::split::{self, Buckets, PAD};

/// The lattice-snapped domain in cell coordinates: the boundary polygon first, then the
/// obstacles, each counter-clockwise, with their bounding boxes.
#[derive(Debug, Clone)]
pub struct Domain {
    polygons: Vec<Vec<DVec2>>,
    boxes: Vec<(DVec2, DVec2)>,
    width: u32,
    height: u32,
    /// Whether the domain is the grid's rectangle (one polygon with its box and area).
    rectangle: bool,
}

/// The four half-planes of the rectangle `[0, width] × [0, height]`.
pub(super) fn grid_halves(width: u32, height: u32) -> [HalfPlane; 4] {
    box_halves(DVec2::ZERO, DVec2::new(f64::from(width), f64::from(height)))
}

/// Whether some edge of `poly` has a bounding box that meets the box `[lo, hi]`: false
/// only when no edge meets the box.
fn edges_near(poly: &[DVec2], lo: DVec2, hi: DVec2) -> bool {
    let n = poly.len();
    (0..n).any(|k| {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        a.x.min(b.x) <= hi.x && a.x.max(b.x) >= lo.x && a.y.min(b.y) <= hi.y && a.y.max(b.y) >= lo.y
    })
}

impl Domain {
    /// The domain of a `width` × `height` grid from its polygons (cell coordinates,
    /// counter-clockwise, the boundary first).
    pub fn new(polygons: Vec<Vec<DVec2>>, width: u32, height: u32) -> Domain {
        let boxes: Vec<(DVec2, DVec2)> = polygons.iter().map(|p| bounding_box(p)).collect();
        let grid = (DVec2::ZERO, DVec2::new(f64::from(width), f64::from(height)));
        // A polygon within the grid's box with the box's area is the box.
        let rectangle = polygons.len() == 1
            && boxes[0] == grid
            && signed_area(&polygons[0]) == grid.1.x * grid.1.y;
        Domain {
            polygons,
            boxes,
            width,
            height,
            rectangle,
        }
    }

    /// The moments about `o` of the convex polygon `cell` (counter-clockwise: the part of
    /// the plane inside every one of `halves`, the grid's sides among them) intersected
    /// with the domain.
    pub fn moments(
        &self,
        cell: &[DVec2],
        halves: &[HalfPlane],
        o: DVec2,
        scratch: &mut (Vec<DVec2>, Vec<DVec2>),
    ) -> Moments {
        self.integrate(cell, halves, scratch, |poly| Moments::of_polygon(poly, o))
    }

    /// [`Domain::moments`] with the polygons' moments taken by `of` (a polygon within the
    /// grid, counter-clockwise, to its moments): `of` of the cell, or of each domain
    /// polygon clipped by `halves`, the obstacles' subtracted from the boundary's.
    pub fn integrate(
        &self,
        cell: &[DVec2],
        halves: &[HalfPlane],
        scratch: &mut (Vec<DVec2>, Vec<DVec2>),
        mut of: impl FnMut(&[DVec2]) -> Moments,
    ) -> Moments {
        if cell.len() < 3 || signed_area(cell) <= 0.0 {
            return Moments::default();
        }
        let (lo, hi) = bounding_box(cell);
        let (lo, hi) = (lo - PAD, hi + PAD);
        // An inner point: the mean of the vertices of a convex polygon with area.
        let inner = cell.iter().copied().sum::<DVec2>() / cell.len() as f64;
        let (a, b) = scratch;
        let mut total = Moments::default();
        for (k, (poly, &(plo, phi))) in self.polygons.iter().zip(&self.boxes).enumerate() {
            let m = if plo.x > hi.x || phi.x < lo.x || plo.y > hi.y || phi.y < lo.y {
                // The polygon lies beside the cell's box: neither holds the other.
                Moments::default()
            } else if !edges_near(poly, lo, hi) {
                if contains(poly, inner) {
                    of(cell)
                } else {
                    Moments::default()
                }
            } else {
                clip_all_into(poly, halves, a, b);
                of(a)
            };
            total = if k == 0 { m } else { total - m };
        }
        total
    }
}

impl Domain {
    /// Whether the domain is the grid's rectangle: a Voronoi cell clipped to the grid is
    /// then its part in the domain.
    pub fn is_grid(&self) -> bool {
        self.rectangle
    }

    /// Whether the domain holds the convex polygon `cell` (counter-clockwise, with area)
    /// wholly, within the grid and no domain edge within [`PAD`] of its bounding box:
    /// [`Domain::integrate`] of it is then `of(cell)`.
    pub fn holds(&self, cell: &[DVec2]) -> bool {
        if cell.len() < 3 || signed_area(cell) <= 0.0 {
            return false;
        }
        let (lo, hi) = bounding_box(cell);
        let (lo, hi) = (lo - PAD, hi + PAD);
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if lo.x < 0.0 || lo.y < 0.0 || hi.x > w || hi.y > h {
            return false;
        }
        let inner = cell.iter().copied().sum::<DVec2>() / cell.len() as f64;
        self.polygons
            .iter()
            .zip(&self.boxes)
            .enumerate()
            .all(|(k, (poly, &(plo, phi)))| {
                if plo.x > hi.x || phi.x < lo.x || plo.y > hi.y || phi.y < lo.y {
                    // Beside the boundary: outside; beside an obstacle: not in it.
                    k > 0
                } else {
                    !edges_near(poly, lo, hi) && contains(poly, inner) == (k == 0)
                }
            })
    }
}

/// Each vehicle's moments (cell units, about the vehicle) of its Voronoi cell clipped to
/// `domain`; zero for a vehicle at the same lattice point as a lower index (`alive`).
pub fn vehicle_moments(
    domain: &Domain,
    lattice: &[LatticePoint],
    alive: &[bool],
    buckets: &Buckets,
) -> Vec<Moments> {
    vehicle_integrals(domain, lattice, alive, buckets, None).0
}

/// [`vehicle_moments`], the vehicles taken in bucket order (so that neighbours, which
/// share edges, follow each other). With `inside`, also each vehicle's count of the
/// centres in the domain it owns, from the same Voronoi polygon (`owned.rs`; at least the
/// true count, see there); empty without.
pub fn vehicle_integrals(
    domain: &Domain,
    lattice: &[LatticePoint],
    alive: &[bool],
    buckets: &Buckets,
    inside: Option<&Inside>,
) -> (Vec<Moments>, Vec<u32>) {
    let found = for_each_cell(domain, lattice, buckets, inside, |cell| {
        domain.integrate(cell.clipped, cell.halves, cell.scratch, |poly| {
            Moments::of_polygon(poly, cell.o)
        })
    });
    let mut moments = vec![Moments::default(); lattice.len()];
    let mut counts = vec![0; if inside.is_some() { lattice.len() } else { 0 }];
    for (&v, (m, cells)) in buckets.members().iter().zip(found) {
        debug_assert!(alive[v as usize]);
        moments[v as usize] = m;
        if let Some(c) = counts.get_mut(v as usize) {
            *c = cells;
        }
    }
    (moments, counts)
}

/// One vehicle's Voronoi cell as the per-vehicle paths take it ([`for_each_cell`]).
pub struct VehicleCell<'a> {
    /// The vehicle.
    pub v: u32,
    /// Its Voronoi cell within the box around the grid (`split::voronoi_cell_seen`),
    /// counter-clockwise.
    pub cell: &'a [DVec2],
    /// `labels[k]`: the neighbour whose bisector bounds the edge from `cell[k]`
    /// ([`split::BOX_SIDE`] for the box).
    pub labels: &'a [u32],
    /// The cell clipped to the grid.
    pub clipped: &'a [DVec2],
    /// `clipped`'s edges' labels as `labels` ([`split::BOX_SIDE`] along the grid's sides).
    pub clipped_labels: &'a [u32],
    /// The bisector half-planes that cut the cell, then the grid's four sides.
    pub halves: &'a [HalfPlane],
    /// The vehicle's position in cell units.
    pub o: DVec2,
    /// Buffers for [`Domain::integrate`].
    pub scratch: &'a mut (Vec<DVec2>, Vec<DVec2>),
}

/// `f(cell)` for every vehicle in bucket order, with, when `inside` is given, its count of
/// the centres in the domain it owns (`owned.rs`; 0 without).
pub fn for_each_cell<T: Send>(
    domain: &Domain,
    lattice: &[LatticePoint],
    buckets: &Buckets,
    inside: Option<&Inside>,
    f: impl Fn(VehicleCell) -> T + Sync,
) -> Vec<(T, u32)> {
    let (w, h) = (domain.width, domain.height);
    buckets
        .members()
        .par_iter()
        .map_init(Worker::default, |worker, &v| {
            let Worker {
                cell,
                halves,
                near,
                bounds,
                rows,
                clipped: (a, la),
                spare: (b, lb),
                scratch,
            } = worker;
            halves.clear();
            near.clear();
            split::voronoi_cell_seen(v, lattice, buckets, w, h, cell, |u, half, worst| {
                if worst > 0.0 {
                    halves.push(*half);
                }
                if worst > -owned::NEAR * half.normal.length() {
                    near.push(u);
                }
            });
            let cells = inside.map_or(0, |inside| {
                owned::bounds(v, lattice, &cell.poly, near, bounds);
                owned::count(
                    lattice[v as usize],
                    &cell.poly,
                    bounds,
                    inside,
                    (w, h),
                    rows,
                )
            });
            halves.extend(grid_halves(w, h));
            // The Voronoi cell within the grid.
            a.clone_from(&cell.poly);
            la.clone_from(&cell.labels);
            // A cell within the grid is its own clip (every vertex kept, none added).
            let (lo, hi) = bounding_box(&cell.poly);
            if lo.x < 0.0 || lo.y < 0.0 || hi.x > f64::from(w) || hi.y > f64::from(h) {
                for half in &grid_halves(w, h) {
                    split::clip_labelled(a, la, half, split::BOX_SIDE, b, lb);
                    std::mem::swap(a, b);
                    std::mem::swap(la, lb);
                }
            }
            let o = split::cell_point(lattice[v as usize]);
            let t = f(VehicleCell {
                v,
                cell: &cell.poly,
                labels: &cell.labels,
                clipped: a,
                clipped_labels: la,
                halves,
                o,
                scratch,
            });
            (t, cells)
        })
        .collect()
}

/// The buffers of one worker of [`for_each_cell`], reused from vehicle to vehicle.
#[derive(Default)]
struct Worker {
    /// The Voronoi cell being built.
    cell: split::CellBuffers,
    /// The bisector half-planes that cut it, then the grid's sides.
    halves: Vec<HalfPlane>,
    /// The vehicles whose bisectors came near it, and their bounds (`owned.rs`).
    near: Vec<u32>,
    bounds: Vec<owned::Bound>,
    /// Each row's span of owned centres (`owned::count`).
    rows: Vec<(i64, i64)>,
    /// The cell clipped to the grid, with its labels, and the clip's other pair.
    clipped: (Vec<DVec2>, Vec<u32>),
    spare: (Vec<DVec2>, Vec<u32>),
    /// [`Domain::integrate`]'s.
    scratch: (Vec<DVec2>, Vec<DVec2>),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::clip_all;
    use crate::grid::SUBCELL;
    use crate::rng::SplitMix64;

    /// A star-shaped boundary about the grid's middle and a pentagon hole in it, cell
    /// coordinates, counter-clockwise.
    fn star_domain(rng: &mut SplitMix64, w: u32, h: u32) -> Vec<Vec<DVec2>> {
        let c = DVec2::new(f64::from(w), f64::from(h)) / 2.0;
        let r = f64::from(w.min(h)) / 2.0;
        let ring = |rng: &mut SplitMix64, k: usize, lo: f64, hi: f64| -> Vec<DVec2> {
            (0..k)
                .map(|m| {
                    let a = std::f64::consts::TAU * (m as f64 + 0.4 * rng.next_f64()) / k as f64;
                    let s = lo + (hi - lo) * rng.next_f64();
                    c + DVec2::new(a.cos(), a.sin()) * s * r
                })
                .collect()
        };
        vec![ring(rng, 9, 0.55, 0.98), ring(rng, 5, 0.08, 0.2)]
    }

    /// Brute force: every polygon clipped by the grid and the bisectors against every
    /// other vehicle, the holes subtracted.
    fn brute(
        polys: &[Vec<DVec2>],
        points: &[DVec2],
        v: usize,
        w: u32,
        h: u32,
        skip: Option<usize>,
    ) -> Moments {
        let p = points[v];
        let halves: Vec<HalfPlane> = points
            .iter()
            .enumerate()
            .filter(|&(u, &q)| u != v && q != p && Some(u) != skip)
            .map(|(_, &q)| HalfPlane::nearer(p, q))
            .chain(grid_halves(w, h))
            .collect();
        let part = |poly: &[DVec2]| Moments::of_polygon(&clip_all(poly, halves.clone()), p);
        polys[1..]
            .iter()
            .fold(part(&polys[0]), |m, hole| m - part(hole))
    }

    fn close(a: &Moments, b: &Moments, scale: f64) -> bool {
        (a.area - b.area).abs() <= 1e-10 * scale
            && (a.first - b.first).length() <= 1e-10 * scale * scale
            && (a.second - b.second).abs() <= 1e-10 * scale * scale * scale
    }

    #[test]
    fn per_vehicle_cells_match_brute_force_clipping() {
        let mut rng = SplitMix64::new(11);
        let (w, h) = (40u32, 31u32);
        let polys = star_domain(&mut rng, w, h);
        let domain = Domain::new(polys.clone(), w, h);
        let mut lattice: Vec<LatticePoint> = (0..60)
            .map(|_| {
                [
                    (rng.next_f64() * f64::from(w) * SUBCELL as f64) as i32,
                    (rng.next_f64() * f64::from(h) * SUBCELL as f64) as i32,
                ]
            })
            .collect();
        // A coincident pair (the second owns nothing) and a vehicle on a cell corner.
        lattice.push(lattice[3]);
        lattice.push([7 * SUBCELL as i32, 9 * SUBCELL as i32]);
        let alive = split::alive(&lattice);
        let buckets = Buckets::new(&lattice, w, h, &alive);
        let got = vehicle_moments(&domain, &lattice, &alive, &buckets);
        let points: Vec<DVec2> = lattice.iter().map(|&l| split::cell_point(l)).collect();
        let scale = f64::from(w.max(h));
        let mut total = 0.0;
        for v in 0..lattice.len() {
            let want = if alive[v] {
                brute(&polys, &points, v, w, h, None)
            } else {
                Moments::default()
            };
            assert!(
                close(&got[v], &want, scale),
                "{v}: {:?} vs {want:?}",
                got[v]
            );
            total += got[v].area;
        }
        // The cells tile the domain.
        let area = Moments::of_polygon(&polys[0], DVec2::ZERO).area
            - Moments::of_polygon(&polys[1], DVec2::ZERO).area;
        assert!((total - area).abs() <= 1e-9 * area, "{total} vs {area}");
        // Every path was taken: cells beside the boundary's box are not possible here, but
        // cells wholly inside, cut by the boundary and holding part of the hole are.
        let inside = (0..lattice.len())
            .filter(|&v| {
                alive[v] && {
                    let mut halves = Vec::new();
                    let cell = split::voronoi_cell_with(v as u32, &lattice, &buckets, w, h, |x| {
                        halves.push(*x)
                    });
                    let cell = clip_all(&cell, grid_halves(w, h));
                    let (lo, hi) = bounding_box(&cell);
                    !edges_near(&polys[0], lo - PAD, hi + PAD)
                        && !edges_near(&polys[1], lo - PAD, hi + PAD)
                }
            })
            .count();
        assert!(inside > 5 && inside < 55, "{inside} cells wholly inside");
    }

    #[test]
    fn the_comparison_sees_a_missing_bisector_or_a_wrong_origin() {
        // Negative check: a vehicle's brute-force cell without its nearest neighbour's
        // bisector, or its moments about a shifted origin, are told apart.
        let mut rng = SplitMix64::new(4);
        let (w, h) = (24u32, 24u32);
        let polys = star_domain(&mut rng, w, h);
        let points = [
            DVec2::new(12.3, 11.1),
            DVec2::new(13.9, 12.4),
            DVec2::new(8.0, 15.5),
        ];
        let lattice: Vec<LatticePoint> = points
            .iter()
            .map(|p| [(p.x * SUBCELL as f64) as i32, (p.y * SUBCELL as f64) as i32])
            .collect();
        let points: Vec<DVec2> = lattice.iter().map(|&l| split::cell_point(l)).collect();
        let alive = split::alive(&lattice);
        let buckets = Buckets::new(&lattice, w, h, &alive);
        let got = vehicle_moments(
            &Domain::new(polys.clone(), w, h),
            &lattice,
            &alive,
            &buckets,
        );
        let want = brute(&polys, &points, 0, w, h, None);
        assert!(close(&got[0], &want, 24.0));
        assert!(!close(
            &got[0],
            &brute(&polys, &points, 0, w, h, Some(1)),
            24.0
        ));
        assert!(!close(&got[0], &want.shifted(DVec2::new(1e-6, 0.0)), 24.0));
    }

    #[test]
    fn a_polygon_that_misses_the_cell_holds_it_wholly_or_not_at_all() {
        // One vehicle: its cell is the grid. A square domain covering the grid gives the
        // grid's moments; a hole beside the cell's box removes nothing; a hole wholly
        // around the box (impossible as an obstacle, but the test is the point) takes all.
        let (w, h) = (10u32, 10u32);
        let lattice = [[3 * SUBCELL as i32, 4 * SUBCELL as i32]];
        let alive = split::alive(&lattice);
        let buckets = Buckets::new(&lattice, w, h, &alive);
        let grid = vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(10.0, 0.0),
            DVec2::new(10.0, 10.0),
            DVec2::new(0.0, 10.0),
        ];
        let o = DVec2::new(3.0, 4.0);
        let m = vehicle_moments(
            &Domain::new(vec![grid.clone()], w, h),
            &lattice,
            &alive,
            &buckets,
        );
        assert!(close(&m[0], &Moments::of_polygon(&grid, o), 10.0), "{m:?}");
        let far: Vec<DVec2> = grid.iter().map(|&c| c * 0.1 + DVec2::splat(20.0)).collect();
        let m = vehicle_moments(
            &Domain::new(vec![grid.clone(), far], w, h),
            &lattice,
            &alive,
            &buckets,
        );
        assert!(close(&m[0], &Moments::of_polygon(&grid, o), 10.0), "{m:?}");
        let around: Vec<DVec2> = grid.iter().map(|&c| c * 3.0 - DVec2::splat(10.0)).collect();
        let m = vehicle_moments(
            &Domain::new(vec![grid.clone(), around], w, h),
            &lattice,
            &alive,
            &buckets,
        );
        assert!(close(&m[0], &Moments::default(), 10.0), "{m:?}");
        // A boundary that misses the cell's box, beside it: nothing.
        let beside: Vec<DVec2> = grid.iter().map(|&c| c + DVec2::splat(30.0)).collect();
        let m = vehicle_moments(&Domain::new(vec![beside], w, h), &lattice, &alive, &buckets);
        assert_eq!(m[0], Moments::default());
    }
}
