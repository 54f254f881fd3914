//! The [`Problem`] built from a validated file: the polygons checked and kept, the grid
//! sized within its memory limit, the density image read, φ and f packed for the
//! backends, the domain rasterized, and the checks that need the grid (lattice precision,
//! an expression's values at every cell or distance).

use glam::DVec2;

use crate::cost::{Cost, PackedCost};
use crate::cpu::BYTES_PER_CELL;
use crate::density::{Density, DensityImage, PackedDensity};
use crate::error::{self, number, Result};
use crate::geometry;
use crate::grid::{Grid, MAX_RESOLUTION};
use crate::metric::Norm;
use crate::problem::{Problem, Quadrature};

use super::locate::{FieldStep, Validator};
use super::schema::ScenarioFile;
use super::validate::WORLD_LIMIT;

impl Validator<'_> {
    fn polygon(&self, points: &[[f64; 2]], steps: &[FieldStep]) -> Result<Vec<DVec2>> {
        if points.len() < 3 {
            return Err(self.invalid(
                steps,
                format!("a polygon needs at least 3 points, got {}", points.len()),
            ));
        }
        let poly: Vec<DVec2> = points.iter().map(|&p| DVec2::from(p)).collect();
        if let Some(k) = poly
            .iter()
            .position(|p| p.abs().max_element() > WORLD_LIMIT)
        {
            return Err(self.invalid(
                steps,
                format!(
                    "the coordinates are too large: point {k} is farther than {WORLD_LIMIT:e} from the origin, and the backends square world lengths in f32; scale the domain down"
                ),
            ));
        }
        let (area, bbox) = (geometry::signed_area(&poly).abs(), bbox_area(&poly));
        if !area.is_finite() || !bbox.is_finite() {
            return Err(self.invalid(
                steps,
                "the coordinates are too large: the polygon's area overflows",
            ));
        }
        // Collinear points first: they also fold back onto themselves, but "zero area" is
        // what is wrong. A self-intersecting polygon (a symmetric bow tie) can have zero
        // signed area too, so the area test comes after the simplicity test.
        if collinear(&poly) {
            return Err(self.invalid(steps, "the polygon has zero area"));
        }
        // Before the general test, which would report the edges next to the repeat.
        let n = poly.len();
        if let Some(k) = (0..n).find(|&k| poly[k] == poly[(k + 1) % n]) {
            let message = if k == n - 1 {
                format!("the last point repeats the first (point {k}): polygons close by themselves, leave it out")
            } else {
                format!("point {k} repeats the next one")
            };
            return Err(self.invalid(steps, message));
        }
        if let Some((k, m)) = geometry::self_intersection(&poly) {
            let message = if k == m {
                format!("point {k} repeats the next one")
            } else {
                format!("the polygon intersects itself: edges {k} and {m} meet")
            };
            return Err(self.invalid(steps, message));
        }
        if area <= 1e-12 * bbox.max(f64::MIN_POSITIVE) {
            return Err(self.invalid(steps, "the polygon has zero area"));
        }
        Ok(poly)
    }

    pub(super) fn problem(&self, file: &ScenarioFile) -> Result<Problem> {
        let d = &file.domain;
        let boundary = self.polygon(
            &d.boundary,
            &[FieldStep::Key("domain"), FieldStep::Key("boundary")],
        )?;
        let mut obstacles = Vec::new();
        for (k, o) in d.obstacles.iter().enumerate() {
            let steps = [
                FieldStep::Key("domain"),
                FieldStep::Key("obstacles"),
                FieldStep::Index(k),
            ];
            let poly = self.polygon(o, &steps)?;
            if !geometry::polygon_inside(&poly, &boundary) {
                return Err(self.invalid(&steps, "the obstacle is not inside the boundary"));
            }
            obstacles.push(poly);
        }
        let g = &file.grid;
        let res = [FieldStep::Key("grid"), FieldStep::Key("resolution")];
        if g.resolution == 0 || g.resolution > MAX_RESOLUTION {
            return Err(self.invalid(
                &res,
                format!(
                    "must be between 1 and {MAX_RESOLUTION}, got {}",
                    g.resolution
                ),
            ));
        }
        let (lo, hi) = geometry::bounding_box(&boundary);
        let grid = Grid::covering(lo, hi, g.resolution);
        let bytes = grid.cells() as u64 * BYTES_PER_CELL;
        if bytes > g.max_memory_mb.saturating_mul(1 << 20) {
            return Err(self.invalid(
                &res,
                format!(
                    "a {}×{} grid needs {}, over the limit grid.max_memory_mb = {} MiB",
                    grid.width,
                    grid.height,
                    error::bytes(bytes),
                    g.max_memory_mb
                ),
            ));
        }
        self.lattice_precision(&boundary, &grid, &file.density)?;
        let horizon = file.control.dt * f64::from(file.control.iterations);
        self.density(&file.density, horizon)?;
        self.cost(&file.cost, grid.cell_size)?;
        let at = |table: &'static str, field: &'static str| {
            [FieldStep::Key(table), FieldStep::Key(field)]
        };
        let image = match &file.density {
            Density::Image {
                path,
                invert,
                gamma,
            } => {
                let resolved = self
                    .path
                    .parent()
                    .map_or_else(|| path.clone(), |dir| dir.join(path));
                Some(
                    DensityImage::load(&resolved, *invert, *gamma)
                        .map_err(|m| self.invalid(&at("density", "path"), m))?,
                )
            }
            _ => None,
        };
        let density = PackedDensity::new(&file.density, &grid, lo, hi, image)
            .map_err(|e| self.invalid_expression(&at("density", "expr"), e))?;
        let cost = PackedCost::new(&file.cost)
            .map_err(|e| self.invalid_expression(&at("cost", "expr"), e))?;
        if cost.program.is_some() {
            self.cost_values(&grid, file.metric.norm, &cost)?;
        }
        if g.quadrature == Quadrature::Exact && file.metric.norm != Norm::L2 {
            return Err(self.invalid(
                &[FieldStep::Key("grid"), FieldStep::Key("quadrature")],
                "\"exact\" needs metric.norm = \"l2\" (the Voronoi cells of l1 and linf are not cut by straight bisectors)",
            ));
        }
        let mut problem = Problem::new(grid, boundary, obstacles, density, cost, file.metric.norm)
            .map_err(|e| self.invalid(&cost_field(&file.cost), e.to_string()))?;
        problem.quadrature = g.quadrature;
        if problem.cells_inside() == 0 {
            let e = hi - lo;
            let (long, short) = (e.x.max(e.y), e.x.min(e.y));
            let message = if short * f64::from(MAX_RESOLUTION) < long {
                format!(
                    "no cell centre lies inside the domain: its bounding box is {} by {} (aspect ratio {}:1), and even at the largest resolution, {MAX_RESOLUTION}, a cell ({}) is wider than the short side; make the domain less elongated",
                    number(e.x),
                    number(e.y),
                    number((long / short.max(f64::MIN_POSITIVE)).round()),
                    number(long / f64::from(MAX_RESOLUTION))
                )
            } else {
                format!(
                    "no cell centre lies inside the domain: cells of {} miss it; raise the resolution (at most {MAX_RESOLUTION})",
                    number(grid.cell_size)
                )
            };
            return Err(self.invalid(&res, message));
        }
        if problem.density.program.is_some() {
            if let Some(bad) = problem.first_bad_density_cell(0.0) {
                return Err(self.invalid(&at("density", "expr"), bad.to_string()));
            }
        }
        Ok(problem)
    }

    /// An expression cost must give finite f and f', and f not negative, at every distance a
    /// cell can be from a vehicle: checked with the backends' `f32` kernel at 4097 distances from 0 to the
    /// grid box's diameter in the scenario's norm.
    fn cost_values(&self, g: &Grid, metric: Norm, cost: &PackedCost) -> Result<()> {
        let extent = DVec2::new(f64::from(g.width), f64::from(g.height));
        let diameter = metric.length(extent);
        let (kind, a, b) = cost.code(g.cell_size);
        const SAMPLES: u32 = 4096;
        for k in 0..=SAMPLES {
            let dc = diameter * f64::from(k) / f64::from(SAMPLES);
            let (kf, kg) = cost.kernel(kind, a, b, (dc * dc) as f32);
            let x = dc * g.cell_size;
            let bad = if !kf.is_finite() {
                Some(format!("f(x) = {kf}"))
            } else if kf < 0.0 {
                Some(format!("f(x) = {kf:e} is negative"))
            } else if !kg.is_finite() {
                Some("f'(x) is not finite".to_string())
            } else {
                None
            };
            if let Some(what) = bad {
                return Err(self.invalid(
                    &[FieldStep::Key("cost"), FieldStep::Key("expr")],
                    format!(
                        "{what} at x = {x}: the cost must be finite and not negative at every distance from 0 to {}",
                        diameter * g.cell_size
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Lattice points must be distinct in `f64` world coordinates, and an expression
    /// density, which sees world coordinates in `f32`, must tell neighbouring cells apart.
    fn lattice_precision(&self, boundary: &[DVec2], grid: &Grid, density: &Density) -> Result<()> {
        let at = [FieldStep::Key("domain"), FieldStep::Key("boundary")];
        let far = boundary
            .iter()
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max);
        let step64 = far * f64::EPSILON;
        if grid.unit() < step64 {
            return Err(self.invalid(
                &at,
                format!(
                    "the domain is too small for its distance from the origin: its lattice pitch ({}) is below the f64 precision of coordinates near {} ({}); move the domain nearer the origin or lower grid.resolution",
                    number(grid.unit()),
                    number(far),
                    number(step64)
                ),
            ));
        }
        let step32 = far * f64::from(f32::EPSILON);
        if matches!(density, Density::Expression { .. }) && grid.cell_size < step32 {
            return Err(self.invalid(
                &at,
                format!(
                    "density.expr sees world coordinates in f32, which near {} step by {}, too coarse for cells of {}; move the domain nearer the origin or lower grid.resolution",
                    number(far),
                    number(step32),
                    number(grid.cell_size)
                ),
            ));
        }
        Ok(())
    }
}

/// The field a range error of the cost names: the parameter that sets its size.
fn cost_field(cost: &Cost) -> [FieldStep<'static>; 2] {
    let field = match cost {
        Cost::Power { .. } => "exponent",
        Cost::Exponential { .. } => "scale",
        Cost::Expression { .. } => "expr",
        Cost::Squared | Cost::Distance => "kind",
    };
    [FieldStep::Key("cost"), FieldStep::Key(field)]
}

/// Whether all of `poly`'s points lie on one line (to a relative 1e-12).
fn collinear(poly: &[DVec2]) -> bool {
    let a = poly[0];
    let far = poly
        .iter()
        .copied()
        .max_by(|p, q| {
            (*p - a)
                .length_squared()
                .total_cmp(&(*q - a).length_squared())
        })
        .unwrap_or(a);
    let d = far - a;
    poly.iter()
        .all(|&p| (p - a).perp_dot(d).abs() <= 1e-12 * d.length_squared())
}

fn bbox_area(poly: &[DVec2]) -> f64 {
    let (lo, hi) = geometry::bounding_box(poly);
    let e = hi - lo;
    e.x * e.y
}
