//! The world→pixel transform shared by frames and figures.
//!
//! # How it works
//! The picture shows the grid's box (the domain's bounding box, rounded out to whole cells)
//! inside a margin of [`View::margin`] pixels. One world unit is `scale` pixels along both
//! axes, chosen so the longer side of the picture is exactly the requested size; the
//! shorter side follows the box's aspect. Pixel `(x, y)` covers `[x, x + 1) × [y, y + 1)`
//! with `y` growing downwards, so world `y` is flipped: the grid's top edge is row
//! `margin`, its bottom edge row `height − margin`.

use glam::DVec2;

use crate::grid::Grid;
use crate::render::options::FRAME_SIZE_RANGE;

/// How world coordinates map to the pixels of a picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Picture width, pixels.
    pub width: u32,
    /// Picture height, pixels.
    pub height: u32,
    /// Pixels per world unit.
    pub scale: f64,
    /// Blank pixels around the grid's box.
    pub margin: f64,
    /// World x of the box's left edge.
    left: f64,
    /// World y of the box's top edge.
    top: f64,
}

impl View {
    /// The view of `grid`'s box with `size` pixels along the longer side (clamped to
    /// [`FRAME_SIZE_RANGE`]).
    pub fn new(grid: &Grid, size: u32) -> View {
        let size = size.clamp(*FRAME_SIZE_RANGE.start(), *FRAME_SIZE_RANGE.end());
        let extent = DVec2::new(f64::from(grid.width), f64::from(grid.height)) * grid.cell_size;
        let margin = (f64::from(size) / 50.0).round().clamp(1.0, 64.0);
        let longer = extent.x.max(extent.y);
        let scale = (f64::from(size) - 2.0 * margin) / longer;
        let side = |e: f64| ((e * scale).round() + 2.0 * margin).clamp(3.0, f64::from(size)) as u32;
        View {
            width: side(extent.x),
            height: side(extent.y),
            scale,
            margin,
            left: grid.origin.x,
            top: grid.origin.y + extent.y,
        }
    }

    /// Pixel coordinates of world point `p` (continuous: the centre of pixel `(x, y)` is
    /// `(x + 0.5, y + 0.5)`).
    pub fn to_pixel(&self, p: DVec2) -> (f32, f32) {
        let x = self.margin + (p.x - self.left) * self.scale;
        let y = self.margin + (self.top - p.y) * self.scale;
        (x as f32, y as f32)
    }

    /// The map as `(k, tx, ty)`: pixel = `(k·x + tx, −k·y + ty)`, the SVG
    /// `matrix(k 0 0 −k tx ty)` of world coordinates.
    pub fn affine(&self) -> (f64, f64, f64) {
        let k = self.scale;
        (k, self.margin - self.left * k, self.margin + self.top * k)
    }

    /// The world point at continuous pixel coordinates `(x, y)`.
    pub fn to_world(&self, x: f64, y: f64) -> DVec2 {
        DVec2::new(
            self.left + (x - self.margin) / self.scale,
            self.top - (y - self.margin) / self.scale,
        )
    }

    /// The world point under the centre of pixel `(x, y)`.
    pub fn pixel_centre(&self, x: u32, y: u32) -> DVec2 {
        self.to_world(f64::from(x) + 0.5, f64::from(y) + 0.5)
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Size multiplier for line widths and marks: 1 at 800 pixels, growing as the square
    /// root of the size (so marks stay visible in small pictures).
    pub fn ui(&self) -> f32 {
        (self.width.max(self.height) as f32 / 800.0).sqrt()
    }

    /// Integer scale of the text ([`super::font`]): 2 at 800 pixels, at least 1.
    pub fn font_scale(&self) -> u32 {
        (self.width.max(self.height) as f32 / 400.0)
            .round()
            .max(1.0) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn longer_side_is_the_size_and_the_transform_round_trips() {
        let grid = Grid::covering(DVec2::new(1.0, -2.0), DVec2::new(4.0, -0.5), 300);
        let v = View::new(&grid, 800);
        assert_eq!(v.width, 800);
        assert_eq!(v.height, 16 + 384 + 16);
        let (x, y) = v.to_pixel(grid.origin);
        assert_eq!((x as f64, y as f64), (v.margin, 416.0 - v.margin));
        let p = DVec2::new(2.5, -1.0);
        let (x, y) = v.to_pixel(p);
        assert!((v.to_world(f64::from(x), f64::from(y)) - p).length() < 1e-5);
        let tall = View::new(&Grid::covering(DVec2::ZERO, DVec2::new(1.0, 5.0), 10), 16);
        assert_eq!((tall.width, tall.height), (5, 16));
        assert_eq!(View::new(&grid, 1).width, 16);
    }
}
