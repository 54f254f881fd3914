//! Exact cell geometry (`[grid] quadrature = "exact"`): a stage after any backend's
//! `evaluate` that corrects its per-vehicle sums from the centre rule to exact cell
//! geometry, the same way after either backend, without touching their inner loops.
//!
//! # What it computes
//! The centre rule counts each cell wholly for the vehicle nearest its centre, and wholly
//! in or out of the domain by its centre. Exact geometry takes, for every cell `S`, the part
//! of `S` inside the lattice-snapped domain (the polygon the rasterizer's centre test
//! uses), divided among the vehicles whose Voronoi cells meet it, and adds for each part
//! φ at the cell's centre times the part's exact area, first moment and, for f = x², its
//! second moment about the vehicle (the cost; the gradient is −2φ times the first moment).
//! For other costs a part adds f and f' at its centroid times its area (second order in
//! h). With a uniform density and f = x² the sums are then the polygon formulas of the
//! clipped Voronoi cells (seed IV-B), up to rounding.
//!
//! # How
//! Only *special* cells differ from the centre rule in more than a closed form:
//! - cells the domain's boundary or an obstacle crosses, found once per simulation with
//!   their clipped pieces (`coverage.rs`), and
//! - cells a Voronoi edge crosses, found per iteration with the vehicles whose Voronoi
//!   cells meet each one, exactly (`split.rs`, `edges.rs`).
//!
//! Under f = x² with a density that moves (or [`SplitPath::Walk`]) the split cells are
//! found by walking each Voronoi edge once (`edges.rs`):
//! a cell that one edge alone crosses, wholly inside the domain, is corrected there in
//! closed form (the part beyond the bisector moves from the owner of its centre to the
//! other vehicle); the cells at Voronoi vertices, the degenerate lines and the domain's
//! crossed cells go to the per-cell path below, with the vehicles of the edges that met
//! them. Other costs, and [`SplitPath::PerCell`] (the tests' reference), take every
//! special cell by the per-cell path, its walkers from every Voronoi polygon's edges
//! (`split::crossings`). φ at the centre comes from a table made once per simulation (the
//! walk forced for a static density), and is evaluated per special cell otherwise.
//!
//! The per-cell path: a special cell's parts are its domain pieces clipped by each
//! candidate's bisectors
//! against the others; without a domain edge, a cell with one candidate is a whole square
//! of its centre's owner (the unsplit cells' rule below) and one with two is cut by one
//! bisector, its two parts from the fixed-size path of `halfsquare.rs`. The owner of a
//! special cell's centre is searched for only within the distance of the vehicles walked
//! through it.
//!
//! For each special cell the stage subtracts the values the backend added for it (the
//! centre rule for the owner of its centre when its centre is in the domain, in `f64`:
//! the values `cpu::reduce::cell_values` rounds to `f32`) and adds each part's exact
//! values. Every other cell inside the domain is
//! an unsplit square wholly owned by the owner of its centre, whose centre-rule mass, first
//! moment and gradient are already exact; under f = x² its second moment about the vehicle
//! is the centre's value plus φ/6 (cell units: a unit square's second moment about its
//! centre), so each vehicle's cost gains a sixth of its mass over those cells. The sums
//! are corrected in `f64` (cell units, the backend's fixed-point scales) and converted back
//! to fixed point with the same scales; a sum that leaves its range is an error, as on the
//! fast path. The work is O(perimeter) per iteration: the domain's and the Voronoi
//! diagram's. Crossed cells whose domain part is the whole square (a domain edge along a
//! side) or empty are not special.
//!
//! With a uniform density and f = x² the stage computes every vehicle's sums itself
//! instead, from polygons (`clipped.rs`): its Voronoi cell clipped to the domain, whose
//! moments are the sum of its parts of the cells. The result then does not carry the
//! `f32` rounding of the backends' per-cell cost (the GPU's and the CPU twins') and is the
//! same bits on every backend; the crossed cells and the inside mask are not built. With
//! a static density that is not uniform under f = x² ([`SplitPath::Polygons`], the
//! default) it does the same with the same polygons, integrating φ per cell over them by
//! Green's theorem from per-row cumulative sums of φ made once per run (`green.rs`), each
//! Voronoi edge between two cells inside the domain walked once for both (`shared.rs`).
//!
//! On both per-vehicle paths the backend's own pass over the grid does not run
//! ([`Exact::alone`], [`ExactBackend`]): the cell counts (centres in the domain owned,
//! the centre rule's) come from the same Voronoi polygons by exact integer bisector
//! tests per row (`owned.rs`), checked to add up to the centres in the domain; the owner
//! grid is the backend's, evaluated at the last positions only when asked for. The
//! backend's checks of φ on the cells it counts are made once per run instead (a static
//! density; `alone_inside`); where one fails, where a vehicle is outside the grid, or
//! where the counts do not add up, the backend's pass runs as on the other paths.
//!
//! Only the L2 norm is supported (the Voronoi cells of L1 and L∞ are not polygons of
//! bisector half-planes); `Problem::quadrature` is refused with another norm when the
//! scenario is built.

pub mod clipped;
pub mod coverage;
pub mod edges;
pub mod green;
pub mod halfsquare;
pub mod owned;
pub mod shared;
pub mod split;

use std::sync::Mutex;

use glam::DVec2;
use rayon::prelude::*;

use crate::backend::interface::Backend;
use crate::cost::kind as cost_kind;
use crate::cpu::rasterize;
use crate::density::kind as density_kind;
use crate::density::{density_at, density_is_bad};
use crate::fixed::{to_f64, to_fixed_f64, QUANTITY_OF_SUM};
use crate::geometry::{self, clip_all_into, HalfPlane, Moments};
use crate::grid::{Grid, LatticePoint};
use crate::metric::Norm;
use crate::problem::{FixedCellSums, Problem};
use crate::shader_data::{sum, Params, OUTSIDE, SUM_COUNT};
use crate::Result;

use coverage::{BoundaryCell, Coverage};

/// Per-vehicle corrections in the backend's units: one per `shader_data::sum`, and the
/// centre-rule mass of the vehicle's special cells (taken out of the sixth-of-mass term).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Delta {
    sums: [f64; SUM_COUNT],
    special_mass: f64,
}

/// How the stage finds and corrects the split cells of a density that is not uniform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SplitPath {
    /// Under f = x² with a static density, every vehicle's sums from its clipped Voronoi
    /// cell by Green's theorem over the rows' sums of φ (`green.rs`); the walk for a
    /// density that moves, the per-cell path for other costs.
    Polygons,
    /// Under f = x², each Voronoi edge walked once and the cells it alone crosses
    /// corrected in closed form (`edges.rs`), the rest cell by cell; the per-cell path
    /// for other costs.
    Walk,
    /// Every special cell by the per-cell path (the reference the tests hold the walk to).
    PerCell,
}

/// How many special cells the last correction took by each path (a uniform density and
/// f = x² take neither: the per-vehicle polygons).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PathCounts {
    /// Vehicles whose sums came from their polygons (a uniform density under f = x², or
    /// [`SplitPath::Polygons`] with a static one).
    pub polygons: usize,
    /// Cells one Voronoi edge crosses, corrected in closed form along the walk.
    pub clean: usize,
    /// Cells taken by the per-cell path (Voronoi vertices, domain edges, degenerate lines).
    pub per_cell: usize,
    /// Voronoi edges walked once for both of their vehicles (the polygons under a static
    /// φ, `shared.rs`): each is counted once, by the vehicle that borrows it.
    pub shared: usize,
}

/// The exact-geometry stage of one problem: its crossed cells and the inside mask.
pub struct Exact {
    problem: Problem,
    /// The cells the domain's edges cross whose domain part is neither the whole square
    /// nor empty (those behave as inside and outside cells).
    coverage: Coverage,
    /// One bit per cell: the centre is in the domain.
    inside: Vec<u64>,
    /// One bit per cell: a cell of `coverage`.
    boundary: Vec<u64>,
    /// φ per cell for a static density under f = x² (the walk's clean cells), tiled
    /// (`edges::tiled`); empty otherwise (φ evaluated per cell).
    phi: Vec<f32>,
    /// One byte per cell, tiled, zero between iterations: the walk's edge counts.
    marks: Mutex<Vec<u8>>,
    path: SplitPath,
    counts: Mutex<PathCounts>,
    /// Every vehicle's sums from its polygon (a uniform density and f = x²).
    per_vehicle: bool,
    /// The domain's polygons, for the per-vehicle path (a uniform density and f = x²).
    domain: clipped::Domain,
    /// φ and its row sums, for the per-vehicle path of a static density that is not
    /// uniform under f = x² (`green.rs`); `None` otherwise.
    rows: Option<green::RowSums>,
    /// On the per-vehicle path, the centres in the domain when the stage can stand in for
    /// the backend's pass ([`Exact::alone`]: no inside cell's φ that the backend would
    /// refuse); `None` otherwise.
    alone: Option<owned::Inside>,
}

fn bit(bits: &[u64], k: u32) -> bool {
    bits[k as usize / 64] >> (k % 64) & 1 == 1
}

/// What one special cell contributes: `(vehicle, values)` to add (negative for the
/// centre rule taken out), and the centre-rule mass taken out of its centre's owner.
type CellDelta = Vec<(u32, [f64; SUM_COUNT], f64)>;

impl Exact {
    /// The stage for `problem` (L2 only).
    pub fn new(problem: &Problem) -> Result<Exact> {
        Exact::with_path(problem, SplitPath::Polygons)
    }

    /// The stage for `problem` taking its split cells by `path`.
    pub fn with_path(problem: &Problem, path: SplitPath) -> Result<Exact> {
        let params = problem.params(0);
        let green = path == SplitPath::Polygons
            && params.cost_kind == cost_kind::SQUARED
            && problem.density.is_static();
        Exact::build(problem, path, whole(&params) || green)
    }

    /// The stage for `problem` correcting the backend's sums cell by cell, by `path`, even
    /// for a uniform density under f = x² (whose sums [`Exact::new`] takes from polygons
    /// instead): for the tests, which hold these paths to the polygon formulas.
    pub fn on_the_grid(problem: &Problem, path: SplitPath) -> Result<Exact> {
        Exact::build(problem, path, false)
    }

    fn build(problem: &Problem, path: SplitPath, per_vehicle: bool) -> Result<Exact> {
        if problem.metric != Norm::L2 {
            return Err(crate::Error::Cost(
                "grid.quadrature = \"exact\" needs metric.norm = \"l2\"".into(),
            ));
        }
        let params = problem.params(0);
        let (w, h) = (problem.grid.width, problem.grid.height);
        if per_vehicle {
            // The per-vehicle path needs neither the crossed cells nor the inside mask;
            // a density that is not uniform needs φ per cell.
            let domain = clipped::Domain::new(coverage::polygons(problem), w, h);
            let rows = if whole(&params) {
                None
            } else {
                Some(green::RowSums::new(w, h, phi_table(problem, &domain)?))
            };
            let alone = alone_inside(problem, rows.as_ref());
            return Ok(Exact {
                problem: problem.clone(),
                coverage: Coverage::default(),
                inside: Vec::new(),
                boundary: Vec::new(),
                phi: Vec::new(),
                marks: Mutex::new(Vec::new()),
                path,
                counts: Mutex::new(PathCounts::default()),
                per_vehicle,
                domain,
                rows,
                alone,
            });
        }
        let mask = rasterize::rasterize(&params, &problem.edges, &problem.polygon_starts);
        let mut inside = vec![0u64; mask.len().div_ceil(64)];
        for (k, &o) in mask.iter().enumerate() {
            if o != OUTSIDE {
                inside[k / 64] |= 1 << (k % 64);
            }
        }
        let bit_of = |k: u32| inside[k as usize / 64] >> (k % 64) & 1 == 1;
        let mut coverage = Coverage::new(problem);
        // A crossed cell whose domain part is the whole square (a domain edge along its
        // side) is an inside cell like any other, one with none of it an outside cell.
        coverage.cells.retain(|c| {
            let area = c.moments(DVec2::ZERO).area;
            if bit_of(c.index) {
                area < 1.0 - 1e-12
            } else {
                area > 1e-12
            }
        });
        let mut boundary = vec![0u64; inside.len()];
        for c in &coverage.cells {
            boundary[c.index as usize / 64] |= 1 << (c.index % 64);
        }
        let walk = path != SplitPath::PerCell && params.cost_kind == cost_kind::SQUARED;
        let phi = if walk && problem.density.is_static() {
            // Tiled (`edges::tiled`): the walk reads it along the edges.
            let side = edges::TILE as usize;
            let tiles_x = w.div_ceil(edges::TILE) as usize;
            let mut phi = vec![0f32; edges::tiled_len(w, h)];
            phi.par_chunks_mut(side * side)
                .enumerate()
                .for_each(|(t, values)| {
                    for (k, value) in values.iter_mut().enumerate() {
                        let i = ((t % tiles_x) * side + k % side) as u32;
                        let j = ((t / tiles_x) * side + k / side) as u32;
                        if i < w && j < h {
                            *value = density_at(&params, &problem.density, i, j);
                        }
                    }
                });
            phi
        } else {
            Vec::new()
        };
        let marks = if walk {
            vec![0u8; edges::tiled_len(w, h)]
        } else {
            Vec::new()
        };
        Ok(Exact {
            problem: problem.clone(),
            coverage,
            inside,
            boundary,
            phi,
            marks: Mutex::new(marks),
            path,
            counts: Mutex::new(PathCounts::default()),
            per_vehicle,
            domain: clipped::Domain::new(
                coverage::polygons(problem),
                problem.grid.width,
                problem.grid.height,
            ),
            rows: None,
            alone: None,
        })
    }

    fn centre_inside(&self, k: u32) -> bool {
        bit(&self.inside, k)
    }

    /// The cells the domain's edges cross, but those whose domain part is the whole square
    /// or empty.
    pub fn coverage(&self) -> &Coverage {
        &self.coverage
    }

    /// The bytes of the per-cell tables held across iterations: the inside and boundary
    /// bits, φ (4 bytes per cell) and the walk's counts (1), as far as built.
    pub fn cell_bytes(&self) -> u64 {
        let marks = self.marks.lock().unwrap_or_else(|e| e.into_inner()).len();
        let rows = self.rows.as_ref().map_or(0, green::RowSums::bytes);
        let alone = self.alone.as_ref().map_or(0, owned::Inside::bytes);
        (8 * (self.inside.len() + self.boundary.len()) + 4 * self.phi.len() + marks + rows + alone)
            as u64
    }

    /// How many special cells the last [`Exact::correct`] took by each path.
    pub fn path_counts(&self) -> PathCounts {
        *self.counts.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// φ at the centre of `cell` at `time`, from the table when there is one; an error when
    /// it is negative or not finite.
    fn phi_at(&self, params: &Params, cell: u32, time: f64) -> Result<f64> {
        let problem = &self.problem;
        let w = problem.grid.width;
        let phi = match self.phi.get(edges::tiled(cell, w)) {
            Some(&phi) => phi,
            None => density_at(params, &problem.density, cell % w, cell / w),
        };
        if density_is_bad(phi) {
            return Err(crate::Error::Density(
                problem.bad_cell(cell, time).to_string(),
            ));
        }
        Ok(f64::from(phi))
    }

    /// The exact sums from a backend's centre-rule sums `fixed` for `lattice` at `time`.
    pub fn correct(
        &self,
        fixed: &[FixedCellSums],
        lattice: &[LatticePoint],
        time: f64,
    ) -> Result<Vec<FixedCellSums>> {
        let (deltas, _) = self.deltas(lattice, time, None)?;
        self.finish(fixed, lattice, time, &deltas)
    }

    /// Every vehicle's exact sums and its count of the centres in the domain it owns (the
    /// centre rule's, `FixedCellSums::cells`) for `lattice` at `time`, without the
    /// backend's sums: on the per-vehicle paths, from the polygons (`owned.rs` for the
    /// counts). `None` where the backend's pass is needed: on the other paths, where the
    /// backend would refuse a cell's φ, for a vehicle outside the grid (whose cells' values
    /// the backend checks against their ranges), and when the counts do not add up to the
    /// centres in the domain (then some count is not exact; `owned.rs`).
    pub fn alone(&self, lattice: &[LatticePoint], time: f64) -> Result<Option<Vec<FixedCellSums>>> {
        let Some(inside) = &self.alone else {
            return Ok(None);
        };
        let [ex, ey] = self.problem.grid.lattice_extent();
        if lattice
            .iter()
            .any(|p| p[0] < 0 || p[1] < 0 || p[0] > ex || p[1] > ey)
        {
            return Ok(None);
        }
        let (deltas, counts) = self.deltas(lattice, time, Some(inside))?;
        let total: u64 = counts.iter().map(|&c| u64::from(c)).sum();
        if total != self.problem.cells_inside() {
            return Ok(None);
        }
        let fixed: Vec<FixedCellSums> = counts
            .iter()
            .map(|&cells| FixedCellSums {
                sums: [0; SUM_COUNT],
                cells,
            })
            .collect();
        self.finish(&fixed, lattice, time, &deltas).map(Some)
    }

    /// Each vehicle's corrections (on the per-vehicle path its whole sums), and with
    /// `inside` (the per-vehicle path only) its count of owned centres in the domain.
    fn deltas(
        &self,
        lattice: &[LatticePoint],
        time: f64,
        inside: Option<&owned::Inside>,
    ) -> Result<(Vec<Delta>, Vec<u32>)> {
        let problem = &self.problem;
        let grid = &problem.grid;
        let mut params = problem.params(lattice.len() as u32);
        params.time = time as f32;
        let alive = split::alive(lattice);
        let buckets = split::Buckets::new(lattice, grid.width, grid.height, &alive);
        let whole = self.per_vehicle;
        let mut counts = Vec::new();
        let mut shared = 0;
        let deltas = if whole {
            // Every vehicle's Voronoi cell clipped to the domain, from polygons.
            let (moments, cells) = match &self.rows {
                None => clipped::vehicle_integrals(&self.domain, lattice, &alive, &buckets, inside),
                Some(rows) => {
                    let (moments, cells, borrowed) = shared::vehicle_moments(
                        &self.domain,
                        rows,
                        lattice,
                        &alive,
                        &buckets,
                        inside,
                    );
                    shared = borrowed;
                    (moments, cells)
                }
            };
            counts = cells;
            self.set_counts(PathCounts {
                polygons: buckets.members().len(),
                shared,
                ..PathCounts::default()
            });
            moments
                .iter()
                .map(|m| Delta {
                    sums: part_values(&params, problem, 1.0, m),
                    special_mass: 0.0,
                })
                .collect()
        } else if self.path != SplitPath::PerCell && params.cost_kind == cost_kind::SQUARED {
            self.walk_deltas(&params, lattice, &alive, &buckets, time)?
        } else {
            let pairs = split::crossings(lattice, &alive, &buckets, grid.width, grid.height);
            let mut deltas = vec![Delta::default(); lattice.len()];
            let per_cell =
                self.grid_deltas(&params, lattice, &buckets, time, &pairs, &mut deltas)?;
            self.set_counts(PathCounts {
                per_cell,
                ..PathCounts::default()
            });
            deltas
        };
        Ok((deltas, counts))
    }

    /// The backend's sums `fixed` with `deltas` applied (on the per-vehicle path replaced
    /// by them, the cell counts kept), back in fixed point; an error for a sum out of range.
    fn finish(
        &self,
        fixed: &[FixedCellSums],
        lattice: &[LatticePoint],
        time: f64,
        deltas: &[Delta],
    ) -> Result<Vec<FixedCellSums>> {
        let problem = &self.problem;
        let mut params = problem.params(lattice.len() as u32);
        params.time = time as f32;
        let whole = self.per_vehicle;
        let squared = params.cost_kind == cost_kind::SQUARED;
        let bits = |k: usize| problem.scales[QUANTITY_OF_SUM[k]].fraction_bits;
        // Within the 128-bit range with room to spare, as the backends' sums.
        let limits: [f64; SUM_COUNT] = std::array::from_fn(|k| 2f64.powi(126 - bits(k)));
        fixed
            .iter()
            .zip(deltas)
            .enumerate()
            .map(|(v, (f, d))| {
                let mut out = *f;
                let inner = |k: usize| to_f64(f.sums[k], bits(k));
                for (k, &limit) in limits.iter().enumerate() {
                    let mut s = if whole {
                        d.sums[k]
                    } else {
                        inner(k) + d.sums[k]
                    };
                    if k == sum::COST && squared && !whole {
                        // The unsplit cells' second moments about their centres.
                        s += (inner(sum::MASS) - d.special_mass) / 6.0;
                    }
                    if !s.is_finite() || s.abs() >= limit {
                        return Err(problem.sums_out_of_range(v as u32));
                    }
                    out.sums[k] = to_fixed_f64(s, bits(k));
                }
                Ok(out)
            })
            .collect()
    }

    fn set_counts(&self, counts: PathCounts) {
        *self.counts.lock().unwrap_or_else(|e| e.into_inner()) = counts;
    }

    /// Each vehicle's corrections by the walk (`edges.rs`, f = x²): the clean cells in
    /// closed form, then the others and the domain's crossed cells by the per-cell path.
    fn walk_deltas(
        &self,
        params: &Params,
        lattice: &[LatticePoint],
        alive: &[bool],
        buckets: &split::Buckets,
        time: f64,
    ) -> Result<Vec<Delta>> {
        let problem = &self.problem;
        let grid = &problem.grid;
        let mut deltas = vec![Delta::default(); lattice.len()];
        let mut clean = 0;
        let place = |c: u32| {
            if bit(&self.boundary, c) {
                edges::Place::Boundary
            } else if self.centre_inside(c) {
                edges::Place::Inside
            } else {
                edges::Place::Outside
            }
        };
        let pairs = {
            let mut marks = self.marks.lock().unwrap_or_else(|e| e.into_inner());
            edges::walk_edges(
                lattice,
                alive,
                buckets,
                grid.width,
                grid.height,
                &mut marks,
                place,
                |c| {
                    let phi = self.phi_at(params, c.cell, time)?;
                    let take = part_values(params, problem, phi, &c.about_owner);
                    let give = part_values(params, problem, phi, &c.about_other);
                    for (s, x) in deltas[c.owner as usize].sums.iter_mut().zip(take) {
                        *s -= x;
                    }
                    for (s, x) in deltas[c.other as usize].sums.iter_mut().zip(give) {
                        *s += x;
                    }
                    clean += 1;
                    Ok(())
                },
            )?
        };
        let per_cell = self.grid_deltas(params, lattice, buckets, time, &pairs, &mut deltas)?;
        self.set_counts(PathCounts {
            clean,
            per_cell,
            ..PathCounts::default()
        });
        Ok(deltas)
    }

    /// Adds to `deltas` each vehicle's corrections from the special cells: the domain's
    /// crossed cells and the cells of `pairs` (`(cell, vehicle)` for each vehicle walked
    /// through the cell, sorted), each with its walkers. Returns how many cells it took.
    fn grid_deltas(
        &self,
        params: &Params,
        lattice: &[LatticePoint],
        buckets: &split::Buckets,
        time: f64,
        pairs: &[(u32, u32)],
        deltas: &mut [Delta],
    ) -> Result<usize> {
        // The special cells: the domain's crossed cells and the Voronoi edges' cells, merged
        // by index, each with its walkers (a range of `pairs`).
        let bcs = &self.coverage.cells;
        let mut special: Vec<(u32, Option<usize>, usize, usize)> = Vec::new();
        let (mut b, mut p) = (0, 0);
        while b < bcs.len() || p < pairs.len() {
            let next_b = bcs.get(b).map_or(u32::MAX, |c| c.index);
            let next_p = pairs.get(p).map_or(u32::MAX, |c| c.0);
            let cell = next_b.min(next_p);
            let start = p;
            while p < pairs.len() && pairs[p].0 == cell {
                p += 1;
            }
            let bc = (next_b == cell).then_some(b);
            if bc.is_some() {
                b += 1;
            }
            special.push((cell, bc, start, p));
        }
        // Fixed chunks, each one's corrections in cell order: the sums below take them in
        // the same order whatever the thread count.
        let per_chunk: Vec<Result<CellDelta>> = special
            .par_chunks(256)
            .map_init(Scratch::default, |scratch, chunk| {
                let mut out = Vec::with_capacity(chunk.len() * 3);
                for &(cell, bc, start, end) in chunk {
                    scratch.candidates.clear();
                    scratch
                        .candidates
                        .extend(pairs[start..end].iter().map(|q| q.1));
                    self.cell_delta(
                        params,
                        lattice,
                        buckets,
                        cell,
                        bc.map(|k| &bcs[k]),
                        time,
                        scratch,
                        &mut out,
                    )?;
                }
                Ok(out)
            })
            .collect();
        for chunk in per_chunk {
            for (v, values, special_mass) in chunk? {
                let d = &mut deltas[v as usize];
                for (s, x) in d.sums.iter_mut().zip(values) {
                    *s += x;
                }
                d.special_mass += special_mass;
            }
        }
        Ok(special.len())
    }

    /// The corrections of one special cell, appended to `out`: the centre rule taken out,
    /// the exact parts added. `scratch.candidates` holds the vehicles walked through it.
    #[allow(clippy::too_many_arguments)]
    fn cell_delta(
        &self,
        params: &Params,
        lattice: &[LatticePoint],
        buckets: &split::Buckets,
        cell: u32,
        bc: Option<&BoundaryCell>,
        time: f64,
        scratch: &mut Scratch,
        out: &mut CellDelta,
    ) -> Result<()> {
        let problem = &self.problem;
        let width = problem.grid.width;
        let (i, j) = (cell % width, cell / width);
        let centre_inside = self.centre_inside(cell);
        if bc.is_none() && !centre_inside {
            // Wholly outside the domain: nothing was added, nothing to add.
            return Ok(());
        }
        let centre = [
            i64::from(Grid::centre_lattice(i)),
            i64::from(Grid::centre_lattice(j)),
        ];
        // The walkers are near the centre: they bound its owner's distance.
        let owner = buckets.nearest_from(lattice, centre, &scratch.candidates);
        let phi = self.phi_at(params, cell, time)?;
        let Scratch {
            candidates,
            halves,
            a,
            b,
        } = scratch;
        candidates.push(owner);
        candidates.sort_unstable();
        candidates.dedup();
        if bc.is_none() && candidates.len() == 1 {
            // A whole square of its centre's owner: the unsplit cells' rule holds.
            return Ok(());
        }
        if centre_inside {
            let values = centre_values(params, problem, phi, lattice[owner as usize], i, j);
            out.push((owner, values.map(|x| -x), values[0]));
        }
        let corner = DVec2::new(f64::from(i), f64::from(j));
        let local = |v: u32| split::cell_point(lattice[v as usize]) - corner;
        let square = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let (boundary, obstacles): (&[DVec2], &[Vec<DVec2>]) = match bc {
            Some(c) => (&c.boundary, &c.obstacles),
            None => (&square, &[]),
        };
        if bc.is_none() && candidates.len() == 2 {
            // One bisector cuts the square in two: the fixed-size path.
            let (p, q) = (local(candidates[0]), local(candidates[1]));
            for (w, m) in [
                (
                    candidates[0],
                    halfsquare::square_part(&HalfPlane::nearer(p, q), p),
                ),
                (
                    candidates[1],
                    halfsquare::square_part(&HalfPlane::nearer(q, p), q),
                ),
            ] {
                if m.area > 0.0 {
                    out.push((w, part_values(params, problem, phi, &m), 0.0));
                }
            }
            return Ok(());
        }
        let mut part = |poly: &[DVec2], halves: &[HalfPlane], o: DVec2| -> Moments {
            clip_all_into(poly, halves, a, b);
            Moments::of_polygon(a, o)
        };
        for &w in candidates.iter() {
            let p = local(w);
            halves.clear();
            halves.extend(
                candidates
                    .iter()
                    .filter(|&&u| u != w)
                    .map(|&u| HalfPlane::nearer(p, local(u))),
            );
            let m = if bc.is_none() && halves.len() <= halfsquare::MAX_HALVES {
                // The square alone: in fixed-size arrays.
                halfsquare::square_clipped(halves, p)
            } else {
                obstacles
                    .iter()
                    .fold(part(boundary, halves, p), |m, piece| {
                        m - part(piece, halves, p)
                    })
            };
            if m.area <= 0.0 {
                continue;
            }
            out.push((w, part_values(params, problem, phi, &m), 0.0));
        }
        Ok(())
    }
}

/// Whether the stage computes every vehicle's sums itself (a uniform density and the
/// squared cost: the moments of its clipped Voronoi cell, `clipped.rs`), instead of
/// correcting the backend's sums (which, on the GPU and the CPU's twins, carry each
/// cell's `f32` rounding of `|c − p|²`).
fn whole(params: &Params) -> bool {
    params.density_kind == density_kind::UNIFORM && params.cost_kind == cost_kind::SQUARED
}

/// φ at every cell's centre (row-major) of a static density; an error for a cell with area
/// in `domain` where it is negative or not finite (the cells the centre rule or the
/// per-cell path would read). Such a cell outside the domain holds 0: the row sums pass
/// over it between a polygon's sides, where its value cancels.
fn phi_table(problem: &Problem, domain: &clipped::Domain) -> Result<Vec<f32>> {
    let params = problem.params(0);
    let w = problem.grid.width;
    let mut phi = vec![0f32; problem.grid.width as usize * problem.grid.height as usize];
    phi.par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(j, row)| {
            for (i, value) in row.iter_mut().enumerate() {
                *value = density_at(&params, &problem.density, i as u32, j as u32);
            }
        });
    let mut scratch = (Vec::new(), Vec::new());
    for (cell, value) in phi.iter_mut().enumerate() {
        if density_is_bad(*value) {
            let lo = DVec2::new((cell % w as usize) as f64, (cell / w as usize) as f64);
            let hi = lo + DVec2::ONE;
            let square = [lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)];
            let halves = geometry::box_halves(lo, hi);
            if domain.moments(&square, &halves, lo, &mut scratch).area > 0.0 {
                let at = problem.bad_cell(cell as u32, 0.0);
                return Err(crate::Error::Density(at.to_string()));
            }
            *value = 0.0;
        }
    }
    Ok(phi)
}

/// The centres in the domain, for [`Exact::alone`], when no centre in the domain has a φ
/// the backends would refuse: negative, not finite, or too large for its cells' values at
/// any distance within the grid (φ, φ times an offset, φ·d², 2φ times an offset, d at most
/// the grid's diagonal; `cpu::reduce`'s checks, which the backends make every iteration
/// and which, for a static density and vehicles in the grid, then cannot fail). `None`
/// otherwise: the backend's pass runs and reports such a cell as it would without the
/// stage.
fn alone_inside(problem: &Problem, rows: Option<&green::RowSums>) -> Option<owned::Inside> {
    let params = problem.params(0);
    let w = problem.grid.width;
    let mask = rasterize::rasterize(&params, &problem.edges, &problem.polygon_starts);
    let uniform = density_at(&params, &problem.density, 0, 0);
    let mut largest = 0f32;
    for (k, _) in mask.iter().enumerate().filter(|(_, &o)| o != OUTSIDE) {
        let (i, j) = (k as u32 % w, k as u32 / w);
        let phi = match rows {
            // The table holds 0 for a bad φ outside the domain: look again.
            Some(rows) if rows.phi(i, j) != 0.0 => rows.phi(i, j),
            Some(_) => density_at(&params, &problem.density, i, j),
            None => uniform,
        };
        if density_is_bad(phi) {
            return None;
        }
        largest = largest.max(phi);
    }
    let d = f64::from(w).hypot(f64::from(problem.grid.height));
    let bound = [1.0, d, d, d * d, 2.0 * d, 2.0 * d];
    let fits = (0..SUM_COUNT).all(|k| {
        let limit = problem.scales[QUANTITY_OF_SUM[k]].limit_bits;
        f64::from(largest) * bound[k] * (1.0 + 1e-6) < 2f64.powi(limit)
    });
    fits.then(|| owned::Inside::new(&mask, w))
}

/// Buffers one worker reuses from cell to cell.
#[derive(Default)]
struct Scratch {
    candidates: Vec<u32>,
    halves: Vec<HalfPlane>,
    a: Vec<DVec2>,
    b: Vec<DVec2>,
}

/// The centre rule's values of cell `(i, j)` for the vehicle at `p` (φ = `phi` at the
/// centre), in `f64`: what `cpu::reduce::cell_values` computes in `f32`, and what the CPU's
/// fast path sums in `f64` for the squared cost. Under f = x² these are exact; other costs
/// take the `f32` kernel the backends evaluate.
fn centre_values(
    params: &Params,
    problem: &Problem,
    phi: f64,
    p: LatticePoint,
    i: u32,
    j: u32,
) -> [f64; SUM_COUNT] {
    let o = DVec2::new(
        f64::from(Grid::centre_lattice(i) - p[0]),
        f64::from(Grid::centre_lattice(j) - p[1]),
    ) / crate::grid::SUBCELL as f64;
    let d2 = o.length_squared();
    let (kf, kg) = if params.cost_kind == cost_kind::SQUARED {
        (d2, 2.0)
    } else {
        let (kf, kg) =
            problem
                .cost
                .kernel(params.cost_kind, params.cost_a, params.cost_b, d2 as f32);
        (f64::from(kf), f64::from(kg))
    };
    [
        phi,
        phi * o.x,
        phi * o.y,
        phi * kf,
        phi * kg * o.x,
        phi * kg * o.y,
    ]
}

/// A part's values (moments `m` about its vehicle, cell units) for φ = `phi` at the cell's
/// centre, in the order of `shader_data::sum`.
fn part_values(params: &Params, problem: &Problem, phi: f64, m: &Moments) -> [f64; SUM_COUNT] {
    let (cost, grad) = if params.cost_kind == cost_kind::SQUARED {
        (m.second, 2.0 * m.first)
    } else {
        // f and f' at the part's centroid, times its area.
        let o = m.centroid();
        let (kf, kg) = problem.cost.kernel(
            params.cost_kind,
            params.cost_a,
            params.cost_b,
            o.length_squared() as f32,
        );
        (f64::from(kf) * m.area, f64::from(kg) * m.area * o)
    };
    [
        phi * m.area,
        phi * m.first.x,
        phi * m.first.y,
        phi * cost,
        phi * grad.x,
        phi * grad.y,
    ]
}

/// Any backend, with its sums corrected to exact cell geometry. Where the stage computes
/// every vehicle's sums and cell count itself ([`Exact::alone`]) the backend's pass does
/// not run; the owner grid is then the backend's at the last positions, evaluated when
/// asked for.
pub struct ExactBackend<B: ?Sized = dyn Backend + Send> {
    inner: Box<B>,
    exact: Exact,
    time: f64,
    stage_ms: f64,
    /// The positions and time of the last `evaluate`, when the backend has not evaluated
    /// them (its owner grid is then not theirs).
    pending: Option<(Vec<LatticePoint>, f64)>,
    /// How many times the backend's pass ran.
    inner_passes: u64,
}

impl<B: Backend + ?Sized> ExactBackend<B> {
    /// `inner` (made for `problem`) with the exact-geometry stage.
    pub fn new(inner: Box<B>, problem: &Problem) -> Result<ExactBackend<B>> {
        Ok(ExactBackend {
            inner,
            exact: Exact::new(problem)?,
            time: 0.0,
            stage_ms: 0.0,
            pending: None,
            inner_passes: 0,
        })
    }

    /// How many times the backend's own pass ran (each `evaluate` off the per-vehicle
    /// paths, each `owners` after an `evaluate` that did not run it).
    pub fn inner_passes(&self) -> u64 {
        self.inner_passes
    }
}

impl<B: Backend + ?Sized> Backend for ExactBackend<B> {
    fn name(&self) -> String {
        format!("{}, exact cells", self.inner.name())
    }

    fn cells_inside(&self) -> u64 {
        self.inner.cells_inside()
    }

    fn set_time(&mut self, time: f64) {
        self.time = time;
        self.inner.set_time(time);
    }

    fn evaluate(&mut self, positions: &[LatticePoint]) -> Result<Vec<FixedCellSums>> {
        let start = std::time::Instant::now();
        if let Some(out) = self.exact.alone(positions, self.time)? {
            self.stage_ms = start.elapsed().as_secs_f64() * 1e3;
            self.pending = Some((positions.to_vec(), self.time));
            return Ok(out);
        }
        self.pending = None;
        self.inner_passes += 1;
        let fixed = self.inner.evaluate(positions)?;
        let start = std::time::Instant::now();
        let out = self.exact.correct(&fixed, positions, self.time);
        self.stage_ms = start.elapsed().as_secs_f64() * 1e3;
        out
    }

    fn owners(&mut self) -> Result<Vec<u32>> {
        if let Some((positions, time)) = self.pending.take() {
            // The backend's pass at the last positions, for its owner grid.
            self.inner.set_time(time);
            self.inner_passes += 1;
            let done = self.inner.evaluate(&positions);
            self.inner.set_time(self.time);
            if let Err(e) = done {
                self.pending = Some((positions, time));
                return Err(e);
            }
        }
        self.inner.owners()
    }

    fn stage_times(&self) -> Vec<(&'static str, f64)> {
        let mut t = if self.pending.is_some() {
            // The backend's pass did not run.
            Vec::new()
        } else {
            self.inner.stage_times()
        };
        t.push(("exact", self.stage_ms));
        t
    }

    fn state_bytes(&self, cells: usize, vehicles: usize) -> (u64, u64) {
        let (c, v) = self.inner.state_bytes(cells, vehicles);
        // The per-cell tables; the crossed cells are O(perimeter).
        (c + self.exact.cell_bytes(), v)
    }
}
