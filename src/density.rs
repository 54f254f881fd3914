//! The density φ: its kinds, and their evaluation at cell centres.
//!
//! # How it works
//! A density is packed once per run ([`PackedDensity::new`]) into what both backends read:
//! [`DensityTerm`]s (see `shader_data.rs`) for the built-in kinds, the compiled tape of an
//! expression (`expr`), or an image's texels. [`density_at`] below is the CPU twin of
//! `density_at` in `shaders/reduce.wgsl`, line for line, in `f32`. Offsets are taken
//! relative to each term's centre (`(i + ½)·h + (x0 − cx)`) so that large world coordinates
//! do not cost `f32` precision; an expression sees world coordinates
//! `x = (i + ½)·h + x0` in `f32`.
//!
//! φ is normalised by an upper bound (the peak for a uniform or exponential density, the
//! sum of weights for a Gaussian mixture, 1 for an image, a power of two near the largest
//! sampled value for an expression, so that scaling is exact) and the backends undo the
//! factor in `f64` when they report masses and costs.
//!
//! # Time
//! φ may depend on t = iteration × dt: an expression through `t`, a Gaussian component
//! through its `velocity` (its centre is `center + velocity·t`). The time reaches the
//! shaders in `Params::time`, so nothing is re-uploaded when it changes.
//!
//! # Images
//! An image covers the domain's bounding box, row 0 at the top (largest y). Each texel's
//! value is its gray level, or the Rec. 709 luminance `0.2126 R + 0.7152 G + 0.0722 B` of
//! the stored (gamma-encoded) channels, in [0, 1]; then `1 − v` if `invert`, then `v^gamma`.
//! φ at a cell centre is the bilinear interpolation between the four nearest texel centres,
//! clamped to the edge texels beyond the outermost centres.

use std::path::Path;
use std::sync::Arc;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::expr::{self, Program};
use crate::grid::Grid;
use crate::shader_data::{DensityTerm, Params};
use crate::Result;

/// One Gaussian bump `weight · exp(−|q − c(t)|² / (2 sigma²))` with centre
/// `c(t) = center + velocity · t` (peak value `weight`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianComponent {
    pub center: [f64; 2],
    pub sigma: f64,
    pub weight: f64,
    /// World units per unit of time (default: at rest).
    #[serde(default)]
    pub velocity: [f64; 2],
}

fn default_gamma() -> f64 {
    1.0
}

/// The density φ over the domain, as a scenario writes it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Density {
    /// φ = 1.
    #[default]
    Uniform,
    /// φ = Σ weight · exp(−|q − center − velocity·t|² / (2 sigma²)).
    Gaussian { components: Vec<GaussianComponent> },
    /// φ = exp(−rate · |q − center|) (seed Fig. 3).
    Exponential { center: [f64; 2], rate: f64 },
    /// φ(x, y, t) written in the expression language (`expr` module).
    Expression { expr: String },
    /// An image (PNG or GIF) over the domain's bounding box; `path` is relative to the
    /// scenario file.
    Image {
        path: std::path::PathBuf,
        #[serde(default)]
        invert: bool,
        #[serde(default = "default_gamma")]
        gamma: f64,
    },
}

/// Kind codes, shared with `shaders/common.wgsl` (keep in sync).
pub mod kind {
    pub const UNIFORM: u32 = 0;
    pub const GAUSSIAN: u32 = 1;
    pub const EXPONENTIAL: u32 = 2;
    pub const EXPRESSION: u32 = 3;
    pub const IMAGE: u32 = 4;
}

impl Density {
    /// The kind code the shaders switch on.
    pub fn code(&self) -> u32 {
        match self {
            Density::Uniform => kind::UNIFORM,
            Density::Gaussian { .. } => kind::GAUSSIAN,
            Density::Exponential { .. } => kind::EXPONENTIAL,
            Density::Expression { .. } => kind::EXPRESSION,
            Density::Image { .. } => kind::IMAGE,
        }
    }
}

/// An image's texels, ready for bilinear lookup (values after `invert` and `gamma`).
#[derive(Debug, Clone, PartialEq)]
pub struct DensityImage {
    pub cols: u32,
    pub rows: u32,
    /// Row-major, row 0 at the top.
    pub samples: Vec<f32>,
    /// Texels per cell along x and y (`h · cols / width`, `h · rows / height` of the
    /// bounding box).
    pub scale: [f32; 2],
}

/// Ok when `path` is a regular file (symbolic links followed). A folder, a FIFO or a device
/// is an error, told from its metadata without opening it: opening a FIFO for reading
/// blocks until a writer comes. Used for the scenario file and image densities.
pub(crate) fn regular_file(path: &Path) -> std::io::Result<()> {
    let kind = std::fs::metadata(path)?.file_type();
    if kind.is_file() {
        return Ok(());
    }
    let what = if kind.is_dir() {
        "a folder"
    } else {
        special_kind(&kind)
    };
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("not a regular file ({what})"),
    ))
}

#[cfg(unix)]
fn special_kind(kind: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_socket() {
        "a socket"
    } else if kind.is_char_device() || kind.is_block_device() {
        "a device"
    } else {
        "a special file"
    }
}

#[cfg(not(unix))]
fn special_kind(_: &std::fs::FileType) -> &'static str {
    "a special file"
}

/// Largest image side accepted.
pub const MAX_IMAGE_SIDE: u32 = 16384;

impl DensityImage {
    /// Reads `path` (PNG or GIF) into texel values: gray level or Rec. 709 luminance in
    /// [0, 1], inverted if asked, raised to `gamma`. Errors are messages for the scenario.
    pub fn load(path: &Path, invert: bool, gamma: f64) -> std::result::Result<Self, String> {
        regular_file(path).map_err(|e| format!("cannot read '{}': {e}", path.display()))?;
        let image = image::ImageReader::open(path)
            .map_err(|e| format!("cannot read '{}': {e}", path.display()))?
            .with_guessed_format()
            .map_err(|e| format!("cannot read '{}': {e}", path.display()))?
            .decode()
            .map_err(|e| format!("cannot decode '{}': {e}", path.display()))?;
        let (cols, rows) = (image.width(), image.height());
        if cols == 0 || rows == 0 || cols > MAX_IMAGE_SIDE || rows > MAX_IMAGE_SIDE {
            return Err(format!(
                "'{}' is {cols}×{rows}; sides must be between 1 and {MAX_IMAGE_SIDE}",
                path.display()
            ));
        }
        let gray: Vec<f64> = if image.color().has_color() {
            image
                .to_rgb32f()
                .pixels()
                .map(|p| {
                    0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
                })
                .collect()
        } else {
            image
                .to_luma32f()
                .pixels()
                .map(|p| f64::from(p[0]))
                .collect()
        };
        let samples = gray
            .into_iter()
            .map(|v| {
                let v = v.clamp(0.0, 1.0);
                let v = if invert { 1.0 - v } else { v };
                v.powf(gamma) as f32
            })
            .collect();
        Ok(DensityImage {
            cols,
            rows,
            samples,
            scale: [1.0, 1.0],
        })
    }

    /// This image stretched over the box `[lo, hi]` for cells of side `h`.
    fn over(mut self, lo: DVec2, hi: DVec2, h: f64) -> Self {
        let extent = hi - lo;
        self.scale = [
            (h * f64::from(self.cols) / extent.x) as f32,
            (h * f64::from(self.rows) / extent.y) as f32,
        ];
        self
    }

    fn texel<R: expr::Real>(&self, c: u32, r: u32) -> R {
        R::of(f64::from(self.samples[(r * self.cols + c) as usize]))
    }

    /// Bilinear value at continuous texel coordinates `(s, r)` (texel centres at
    /// integers), clamped to the edge. Twin of `density_image` in shaders/reduce.wgsl
    /// (in `f32`), and the exact value (in `f64`).
    fn bilinear<R: expr::Real>(&self, s: R, r: R) -> R {
        let zero = R::of(0.0);
        let s = s.max(zero).min(R::of(f64::from(self.cols - 1)));
        let r = r.max(zero).min(R::of(f64::from(self.rows - 1)));
        let (c0, r0) = (floor_u32(s), floor_u32(r));
        let (c1, r1) = ((c0 + 1).min(self.cols - 1), (r0 + 1).min(self.rows - 1));
        let fs = s - R::of(f64::from(c0));
        let fr = r - R::of(f64::from(r0));
        let top =
            self.texel::<R>(c0, r0) + (self.texel::<R>(c1, r0) - self.texel::<R>(c0, r0)) * fs;
        let bottom =
            self.texel::<R>(c0, r1) + (self.texel::<R>(c1, r1) - self.texel::<R>(c0, r1)) * fs;
        top + (bottom - top) * fr
    }
}

/// `floor` of a non-negative value, as `u32` (WGSL: `u32(floor(v))`).
fn floor_u32<R: expr::Real>(v: R) -> u32 {
    v.floor().to_f64() as u32
}

/// A density resolved for one grid: the spec, and what the backends read.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedDensity {
    /// As the scenario wrote it.
    pub spec: Density,
    /// The packed terms (at least one, so buffers are never empty).
    pub terms: Vec<DensityTerm>,
    /// The expression's tape, scaled by `1 / bound`.
    pub program: Option<Program>,
    /// The image's texels.
    pub image: Option<Arc<DensityImage>>,
    /// The upper bound packed values are divided by.
    pub bound: f64,
}

impl PackedDensity {
    /// Packs `spec` for `grid`, which covers the domain's bounding box `[lo, hi]`. An image
    /// must be loaded already (`image`); expressions are compiled here.
    pub fn new(
        spec: &Density,
        grid: &Grid,
        lo: DVec2,
        hi: DVec2,
        image: Option<DensityImage>,
    ) -> Result<PackedDensity> {
        let offset = |c: [f64; 2]| [(grid.origin.x - c[0]) as f32, (grid.origin.y - c[1]) as f32];
        let term = |offset: [f32; 2], shape: f64, weight: f64, velocity: [f64; 2]| DensityTerm {
            offset,
            shape: shape as f32,
            weight: weight as f32,
            velocity: [velocity[0] as f32, velocity[1] as f32],
            _pad: [0.0; 2],
        };
        let mut packed = PackedDensity {
            spec: spec.clone(),
            terms: vec![term([0.0; 2], 0.0, 1.0, [0.0; 2])],
            program: None,
            image: None,
            bound: 1.0,
        };
        match spec {
            Density::Uniform => {}
            Density::Gaussian { components } => {
                let total: f64 = components.iter().map(|c| c.weight).sum();
                packed.bound = if total > 0.0 { total } else { 1.0 };
                packed.terms = components
                    .iter()
                    .map(|c| {
                        term(
                            offset(c.center),
                            1.0 / (2.0 * c.sigma * c.sigma),
                            c.weight / packed.bound,
                            c.velocity,
                        )
                    })
                    .collect();
            }
            Density::Exponential { center, rate } => {
                packed.terms = vec![term(offset(*center), *rate, 1.0, [0.0; 2])];
            }
            Density::Expression { expr: source } => {
                let raw = expr::density(source, 1.0)?;
                packed.bound = expression_bound(&raw, grid);
                packed.program = Some(expr::density(source, 1.0 / packed.bound)?);
            }
            Density::Image { .. } => {
                let image = image.expect("the scenario loads the image before packing");
                packed.image = Some(Arc::new(image.over(lo, hi, grid.cell_size)));
            }
        }
        Ok(packed)
    }

    /// Whether φ does not depend on t.
    pub fn is_static(&self) -> bool {
        match &self.spec {
            Density::Gaussian { components } => components.iter().all(|c| c.velocity == [0.0; 2]),
            Density::Expression { .. } => !self
                .program
                .as_ref()
                .is_some_and(|p| p.depends_on(expr::TIME)),
            _ => true,
        }
    }

    /// The exact φ (not normalised) at world point `q` and time `t`, in `f64`, for tests
    /// and figures. For an image, the bilinear interpolation of its (`f32`) texels.
    pub fn value(&self, grid: &Grid, q: DVec2, t: f64) -> f64 {
        match &self.spec {
            Density::Uniform => 1.0,
            Density::Gaussian { components } => components
                .iter()
                .map(|c| {
                    let centre = DVec2::from(c.center) + DVec2::from(c.velocity) * t;
                    let r2 = (q - centre).length_squared();
                    c.weight * (-r2 / (2.0 * c.sigma * c.sigma)).exp()
                })
                .sum(),
            Density::Exponential { center, rate } => {
                (-rate * (q - DVec2::from(*center)).length()).exp()
            }
            Density::Expression { .. } => {
                let program = self.program.as_ref().expect("compiled");
                program.eval_f64(&[q.x, q.y, t])[0] * self.bound
            }
            Density::Image { .. } => {
                let image = self.image.as_ref().expect("loaded");
                let c = (q - grid.origin) / grid.cell_size;
                let s = c.x * f64::from(image.scale[0]) - 0.5;
                let r = f64::from(image.rows) - c.y * f64::from(image.scale[1]) - 0.5;
                image.bilinear(s, r) * self.bound
            }
        }
    }

    /// The texels the GPU binds (a single zero when there is no image).
    pub fn samples(&self) -> &[f32] {
        match &self.image {
            Some(image) => &image.samples,
            None => &[0.0],
        }
    }
}

/// A power of two at or above the largest finite value of `program` at t = 0 over a
/// coarse sample of cell centres (at most 64 × 64), so that packed values are near [0, 1]
/// and dividing by the bound is exact. 1 when nothing positive is found.
fn expression_bound(program: &Program, grid: &Grid) -> f64 {
    let step = |n: u32| n.div_ceil(64).max(1);
    let mut largest = 0.0f64;
    for j in (0..grid.height).step_by(step(grid.height) as usize) {
        for i in (0..grid.width).step_by(step(grid.width) as usize) {
            let q = grid.cell_centre(i, j);
            let v = program.eval_f64(&[q.x, q.y, 0.0])[0];
            if v.is_finite() {
                largest = largest.max(v);
            }
        }
    }
    if largest > 0.0 {
        2f64.powi((largest.log2().ceil() as i32).clamp(-100, 100))
    } else {
        1.0
    }
}

/// Whether a packed density value is unusable: negative (below −0) or not finite, decided
/// on its bits. Twin of `density_is_bad` in shaders/reduce.wgsl (bits, because shaders may
/// assume floats are finite).
pub fn density_is_bad(w: f32) -> bool {
    let bits = w.to_bits();
    (bits & 0x7f80_0000) == 0x7f80_0000 || bits > 0x8000_0000
}

/// Packed φ at the centre of cell `(i, j)` at time `params.time`. Twin of `density_at` in
/// `shaders/reduce.wgsl`.
pub fn density_at(params: &Params, density: &PackedDensity, i: u32, j: u32) -> f32 {
    // Through i32 (the same value: i, j < 2^31) so the pair converts as one vector with
    // clean upper lanes; from u32, stale lanes made the multiply below take denormal
    // assists and the CPU reduce 65% slower.
    let cx = (i as i32 as f32 + 0.5) * params.cell_size;
    let cy = (j as i32 as f32 + 0.5) * params.cell_size;
    let terms = &density.terms;
    match params.density_kind {
        kind::GAUSSIAN => {
            let mut sum = 0.0f32;
            for t in terms {
                let dx = cx + t.offset[0] - t.velocity[0] * params.time;
                let dy = cy + t.offset[1] - t.velocity[1] * params.time;
                sum += t.weight * (-(dx * dx + dy * dy) * t.shape).exp();
            }
            sum
        }
        kind::EXPONENTIAL => {
            let t = &terms[0];
            let dx = cx + t.offset[0];
            let dy = cy + t.offset[1];
            t.weight * (-t.shape * (dx * dx + dy * dy).sqrt()).exp()
        }
        kind::EXPRESSION => {
            let program = density.program.as_ref().expect("an expression density");
            let x = cx + params.origin[0];
            let y = cy + params.origin[1];
            program.eval_f32::<1>(&[x, y, params.time])[0]
        }
        kind::IMAGE => density_image(density.image.as_ref().expect("an image density"), i, j),
        _ => 1.0,
    }
}

/// For a Gaussian density, each component's column factor at time `params.time`, for the
/// batched rows of [`density_row`]: `exp(−dx²·shape)` per column (`dx` as [`density_at`]
/// computes it), component after component, `params.width` values each. Empty for
/// other kinds. Made once per iteration.
pub fn gaussian_columns(params: &Params, density: &PackedDensity, out: &mut Vec<f32>) {
    out.clear();
    if params.density_kind != kind::GAUSSIAN {
        return;
    }
    for t in &density.terms {
        let shift = t.offset[0] - t.velocity[0] * params.time;
        out.extend((0..params.width).map(|i| {
            let dx = (i as i32 as f32 + 0.5) * params.cell_size + shift;
            (-(dx * dx) * t.shape).exp()
        }));
    }
}

/// Packed φ at the centres of columns `[i0, i1)` of row `j`, into `out[i0..i1]`, at time
/// `params.time`: one match on the kind for the row, then one loop over the columns.
/// - Gaussian: each component factorises, `exp(−(dx² + dy²)·s) = exp(−dx²·s)·exp(−dy²·s)`,
///   so a cell is one multiply-add per component with `columns` from
///   [`gaussian_columns`]. Within a few `f32` roundings (relative) of [`density_at`],
///   which takes one `exp` of the sum.
/// - expression: over blocks of [`expr::LANES`] cells by `lanes`
///   (`Lanes::new(program, &[false, true, true])`: `y` and `t` uniform along the row), the
///   operations of `y` and `t` alone once per row; bit-identical to [`density_at`].
/// - other kinds (static, so not met on the fast path's timed rows): [`density_at`].
#[allow(clippy::too_many_arguments)]
pub fn density_row(
    params: &Params,
    density: &PackedDensity,
    columns: &[f32],
    lanes: Option<&mut expr::Lanes>,
    j: u32,
    i0: usize,
    i1: usize,
    out: &mut [f32],
) {
    let cy = (j as i32 as f32 + 0.5) * params.cell_size;
    let out = &mut out[i0..i1];
    let width = params.width as usize;
    match (params.density_kind, lanes, density.program.as_ref()) {
        (kind::GAUSSIAN, _, _) if columns.len() == density.terms.len() * width => {
            out.fill(0.0);
            for (t, gx) in density.terms.iter().zip(columns.chunks(width)) {
                let dy = cy + t.offset[1] - t.velocity[1] * params.time;
                let k = t.weight * (-(dy * dy) * t.shape).exp();
                for (w, &g) in out.iter_mut().zip(&gx[i0..i1]) {
                    *w += k * g;
                }
            }
        }
        (kind::EXPRESSION, Some(lanes), Some(program)) => {
            lanes.set_uniform(program, &[0.0, cy + params.origin[1], params.time]);
            let mut x = [0f32; expr::LANES];
            for (b, block) in out.chunks_mut(expr::LANES).enumerate() {
                let first = i0 + b * expr::LANES;
                for (k, x) in x.iter_mut().enumerate().take(block.len()) {
                    let cx = ((first + k) as i32 as f32 + 0.5) * params.cell_size;
                    *x = cx + params.origin[0];
                }
                lanes.eval(program, block.len(), |_| &x);
                block.copy_from_slice(lanes.output(program, 0));
            }
        }
        _ => {
            for (k, w) in out.iter_mut().enumerate() {
                *w = density_at(params, density, (i0 + k) as u32, j);
            }
        }
    }
}

/// Bilinear image value at the centre of cell `(i, j)`. Twin of `density_image` in
/// shaders/reduce.wgsl.
pub fn density_image(image: &DensityImage, i: u32, j: u32) -> f32 {
    // Through i32 as in `density_at`.
    let s = (i as i32 as f32 + 0.5) * image.scale[0] - 0.5;
    let r = image.rows as f32 - (j as i32 as f32 + 0.5) * image.scale[1] - 0.5;
    image.bilinear(s, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(grid: &Grid, d: &PackedDensity, time: f32) -> Params {
        Params {
            density_kind: d.spec.code(),
            cell_size: grid.cell_size as f32,
            origin: [grid.origin.x as f32, grid.origin.y as f32],
            time,
            ..Params::default()
        }
    }

    #[test]
    fn packed_density_matches_the_exact_value_over_its_bound() {
        let (lo, hi) = (DVec2::new(10.0, 20.0), DVec2::new(11.0, 21.0));
        let grid = Grid::covering(lo, hi, 64);
        let gaussian = |velocity| Density::Gaussian {
            components: vec![
                GaussianComponent {
                    center: [10.3, 20.4],
                    sigma: 0.2,
                    weight: 2.0,
                    velocity,
                },
                GaussianComponent {
                    center: [10.8, 20.7],
                    sigma: 0.1,
                    weight: 1.0,
                    velocity: [0.0; 2],
                },
            ],
        };
        let densities = [
            Density::Uniform,
            gaussian([0.0; 2]),
            gaussian([0.1, -0.2]),
            Density::Exponential {
                center: [10.1, 20.1],
                rate: 3.0,
            },
            Density::Expression {
                expr: "3 + sin(4 * x) * cos(3 * y) + t".into(),
            },
        ];
        for d in &densities {
            let packed = PackedDensity::new(d, &grid, lo, hi, None).unwrap();
            for time in [0.0, 1.5] {
                for (i, j) in [(0, 0), (13, 40), (63, 63)] {
                    let p = params(&grid, &packed, time as f32);
                    let got = density_at(&p, &packed, i, j);
                    let exact = packed.value(&grid, grid.cell_centre(i, j), time) / packed.bound;
                    assert!(
                        (f64::from(got) - exact).abs() <= 2e-6 * exact.max(1.0),
                        "{d:?} at {i},{j}, t = {time}: {got} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn rows_equal_the_cell_by_cell_density() {
        let (lo, hi) = (DVec2::new(10.0, 20.0), DVec2::new(11.0, 21.0));
        let grid = Grid::covering(lo, hi, 150);
        let moving = Density::Gaussian {
            components: vec![
                GaussianComponent {
                    center: [10.3, 20.4],
                    sigma: 0.2,
                    weight: 2.0,
                    velocity: [0.1, -0.2],
                },
                GaussianComponent {
                    center: [10.8, 20.7],
                    sigma: 0.1,
                    weight: 1.0,
                    velocity: [0.0; 2],
                },
            ],
        };
        let expression = Density::Expression {
            expr: "3 + sin(4 * x + t) * cos(3 * y - t) + exp(-(x - 10.5)^2) * y".into(),
        };
        for d in [moving, expression, Density::Uniform] {
            let packed = PackedDensity::new(&d, &grid, lo, hi, None).unwrap();
            for time in [0.0f32, 0.7, 3.0] {
                let mut p = params(&grid, &packed, time);
                p.width = grid.width;
                let mut columns = Vec::new();
                gaussian_columns(&p, &packed, &mut columns);
                let mut lanes = packed
                    .program
                    .as_ref()
                    .map(|program| expr::Lanes::new(program, &[false, true, true]));
                let mut row = vec![0f32; grid.width as usize];
                for (j, i0, i1) in [(0, 0, 150), (77, 3, 141), (149, 60, 61)] {
                    density_row(&p, &packed, &columns, lanes.as_mut(), j, i0, i1, &mut row);
                    for (i, &got) in row.iter().enumerate().take(i1).skip(i0) {
                        let one = density_at(&p, &packed, i as u32, j);
                        // A Gaussian factorises: within a few roundings; the rest exactly.
                        let close = if packed.program.is_some() || packed.terms.len() == 1 {
                            got == one
                        } else {
                            (got - one).abs() <= 1e-6 * one
                        };
                        assert!(close, "{d:?} at ({i}, {j}), t = {time}: {got} vs {one}");
                    }
                }
            }
        }
    }

    #[test]
    fn bilinear_interpolates_between_texel_centres_and_clamps_at_the_edges() {
        let image = DensityImage {
            cols: 2,
            rows: 2,
            samples: vec![0.0, 1.0, 0.5, 0.25],
            scale: [1.0, 1.0],
        };
        assert_eq!(image.bilinear(0.0f64, 0.0), 0.0);
        assert_eq!(image.bilinear(1.0f64, 0.0), 1.0);
        assert_eq!(image.bilinear(0.5f64, 0.0), 0.5);
        assert_eq!(image.bilinear(-3.0f64, 1.0), 0.5);
        assert_eq!(image.bilinear(0.5f64, 0.5), 0.4375);
        assert_eq!(image.bilinear(7.0f32, 9.0), 0.25);
        assert_eq!(floor_u32(3.999f32), 3);
        assert_eq!(floor_u32(4.0f64), 4);
    }

    #[test]
    fn bad_values_are_negative_or_not_finite() {
        for (w, bad) in [
            (0.0f32, false),
            (-0.0, false),
            (1.0, false),
            (-1e-30, true),
            (f32::NAN, true),
            (f32::INFINITY, true),
            (f32::NEG_INFINITY, true),
            (f32::MAX, false),
        ] {
            assert_eq!(density_is_bad(w), bad, "{w}");
        }
    }
}
