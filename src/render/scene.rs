//! One drawing description per picture: a small display list that the raster backend
//! (tiny-skia, [`Scene::rasterize`] and [`paint`]) draws into PNG pixels and the SVG writer
//! ([`Scene::to_svg`]) into vector markup, from which [`super::vector`] makes the PDF.
//!
//! # How it works
//! A [`Scene`] is a size, a background and a list of [`Item`]s drawn in order: filled
//! polygons, stroked polylines, dots and circles, crosses, pixel rectangles, text runs (a
//! top-left or anchored position and a size in [`font`] scale steps) and embedded raster
//! images (the density's heat map, a colour bar's strip). Geometry is in world coordinates
//! ([`Coords::World`], mapped through the scene's [`View`]) or in pixels
//! ([`Coords::Pixel`]); widths and radii are always pixels.
//!
//! The raster backend is the tiny-skia code of [`draw`] and [`font`]: world points go
//! through [`View::to_pixel`], polylines drop points closer than a quarter pixel, text is
//! blended glyph by glyph, images are composited source-over at whole pixels. Frames use
//! it too, over the pixels their cell pass painted ([`paint`]).
//!
//! The SVG document's user units are the picture's pixels (`viewBox="0 0 W H"`); its
//! `width` and `height` give it a size on paper, [`PAPER_WIDTH_PT`] (6.5 inches) wide at the
//! picture's aspect, whatever its pixel size: a paper's text width.
//!
//! The SVG writer puts world items in a group whose `transform` is the view's affine map,
//! so their coordinates are the world's, printed exactly (the shortest decimal that reads
//! back as the same `f64`), with widths divided by the scale; text is `<text>` in DejaVu
//! Sans at the raster's size, starting at the raster's pixel and on its baseline (the
//! anchor is resolved with the embedded font's measure, so both formats place the glyphs
//! alike); images are PNG data URLs. An item may carry an `id` (a Voronoi cell: `cell-K`, K the vehicle).

use std::fmt::Write as _;
use std::sync::Arc;

use glam::DVec2;
use tiny_skia::{
    Color, FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform,
};

use super::view::View;
use super::{draw, font, palette};

/// Where an item's points live.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coords {
    /// World coordinates, drawn through the scene's [`View`].
    World,
    /// Pixels, y down.
    Pixel,
}

/// A stroke's ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cap {
    Round,
    Butt,
}

/// Where a text run's `x` is: its left end, its middle or its right end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Start,
    Middle,
    End,
}

/// An embedded raster image: premultiplied RGBA, row-major from the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Arc<Vec<u8>>,
}

/// One mark of a scene.
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// Polygons filled even-odd, each closed.
    Fill {
        coords: Coords,
        parts: Vec<Vec<DVec2>>,
        rgb: [u8; 3],
        alpha: f32,
        id: Option<String>,
    },
    /// Polylines stroked as one path (where they overlap, a translucent colour does not
    /// darken twice); round joins.
    Stroke {
        coords: Coords,
        lines: Vec<Vec<DVec2>>,
        closed: bool,
        rgb: [u8; 3],
        alpha: f32,
        width: f32,
        cap: Cap,
    },
    /// Discs of `radius` pixels, filled in `fill` when given, ringed `ring.1` pixels wide in
    /// `ring.0` when given.
    Dots {
        coords: Coords,
        centres: Vec<DVec2>,
        radius: f32,
        fill: Option<[u8; 3]>,
        ring: Option<([u8; 3], f32)>,
    },
    /// Diagonal crosses with arms `arm` pixels long.
    Crosses {
        coords: Coords,
        centres: Vec<DVec2>,
        arm: f32,
        rgb: [u8; 3],
        width: f32,
    },
    /// The pixel rectangle `[x0, x1) × [y0, y1)`, not anti-aliased.
    Rect {
        x0: f32,
        y0: f32,
        x1: f32,
        y1: f32,
        rgb: [u8; 3],
        alpha: f32,
    },
    /// A line of text whose top is at pixel `y`, anchored at pixel `x`, at [`font`]
    /// scale `scale`.
    Text {
        x: f32,
        y: f32,
        scale: u32,
        anchor: Anchor,
        text: String,
        rgb: [u8; 3],
    },
    /// An image with its top-left pixel at `(x, y)`, one image pixel per picture pixel.
    Image { x: i32, y: i32, image: Image },
}

/// The width of a vector figure on paper, points: 6.5 inches, a page's text width with
/// 1-inch margins on US Letter (a little under A4's 6.7).
pub const PAPER_WIDTH_PT: f64 = 468.0;

/// A picture: its size in pixels, background, world→pixel map and items.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub width: u32,
    pub height: u32,
    pub background: [u8; 3],
    /// The map of [`Coords::World`] items (none in plots).
    pub view: Option<View>,
    pub items: Vec<Item>,
}

impl Scene {
    /// An empty scene of `width × height` pixels on the background colour.
    pub fn new(width: u32, height: u32, view: Option<View>) -> Scene {
        Scene {
            width,
            height,
            background: palette::BACKGROUND,
            view,
            items: Vec::new(),
        }
    }

    /// Appends `item`.
    pub fn push(&mut self, item: Item) {
        self.items.push(item);
    }

    /// The scene in pixels (raster backend).
    pub fn rasterize(&self) -> Pixmap {
        let mut pixmap = Pixmap::new(self.width.max(1), self.height.max(1))
            .expect("scene sizes are 1 to 8192 pixels");
        let [r, g, b] = self.background;
        pixmap.fill(Color::from_rgba8(r, g, b, 255));
        paint(&mut pixmap, self.view.as_ref(), &self.items);
        pixmap
    }

    /// The scene's size on paper, points: [`PAPER_WIDTH_PT`] wide, at its aspect.
    pub fn paper_size(&self) -> (f64, f64) {
        let (w, h) = (f64::from(self.width.max(1)), f64::from(self.height.max(1)));
        (PAPER_WIDTH_PT, PAPER_WIDTH_PT * h / w)
    }

    /// The scene as an SVG document (see the module docs).
    pub fn to_svg(&self) -> String {
        let (w, h) = (self.width, self.height);
        let (paper_w, paper_h) = self.paper_size();
        let mut s = String::with_capacity(4096);
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" version="1.1" width="{paper_w}pt" height="{paper_h}pt" viewBox="0 0 {w} {h}">"#
        );
        let _ = writeln!(
            s,
            r#"<rect x="0" y="0" width="{w}" height="{h}" fill="{}"/>"#,
            hex(self.background)
        );
        let mut in_world = false;
        for item in &self.items {
            let world = item_coords(item) == Some(Coords::World) && self.view.is_some();
            if world != in_world {
                if in_world {
                    s.push_str("</g>\n");
                } else if let Some(view) = &self.view {
                    let (k, tx, ty) = view.affine();
                    let _ = writeln!(s, r#"<g transform="matrix({k} 0 0 {} {tx} {ty})">"#, -k);
                }
                in_world = world;
            }
            // Pixel widths in the world group are divided by the scale.
            let unit = match (&self.view, world) {
                (Some(v), true) => 1.0 / v.scale,
                _ => 1.0,
            };
            svg_item(&mut s, item, unit);
        }
        if in_world {
            s.push_str("</g>\n");
        }
        s.push_str("</svg>\n");
        s
    }
}

fn item_coords(item: &Item) -> Option<Coords> {
    match item {
        Item::Fill { coords, .. }
        | Item::Stroke { coords, .. }
        | Item::Dots { coords, .. }
        | Item::Crosses { coords, .. } => Some(*coords),
        Item::Rect { .. } | Item::Text { .. } | Item::Image { .. } => None,
    }
}

/// `#rrggbb`.
fn hex(rgb: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", rgb[0], rgb[1], rgb[2])
}

/// An opacity attribute, empty when opaque.
fn opacity(name: &str, alpha: f32) -> String {
    if alpha >= 1.0 {
        String::new()
    } else {
        format!(r#" {name}="{}""#, alpha.clamp(0.0, 1.0))
    }
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            c if (c as u32) < 0x20 => {}
            c => out.push(c),
        }
    }
    out
}

/// `x,y x,y ...`.
fn points_attr(points: &[DVec2]) -> String {
    let mut s = String::with_capacity(points.len() * 24);
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{},{}", p.x, p.y);
    }
    s
}

/// Path data of `lines`, each closed when `closed`.
fn path_data(lines: &[Vec<DVec2>], closed: bool) -> String {
    let mut s = String::new();
    for line in lines.iter().filter(|l| !l.is_empty()) {
        let _ = write!(s, "M{},{}", line[0].x, line[0].y);
        for p in &line[1..] {
            let _ = write!(s, " L{},{}", p.x, p.y);
        }
        if closed {
            s.push('Z');
        }
    }
    s
}

fn svg_item(s: &mut String, item: &Item, unit: f64) {
    let wd = |w: f32| f64::from(w) * unit;
    match item {
        Item::Fill {
            parts,
            rgb,
            alpha,
            id,
            ..
        } => {
            let id = id
                .as_ref()
                .map_or(String::new(), |i| format!(r#" id="{}""#, escape(i)));
            let fill = format!(r#"fill="{}"{}"#, hex(*rgb), opacity("fill-opacity", *alpha));
            match parts.as_slice() {
                [one] => {
                    let _ = writeln!(s, r#"<polygon{id} {fill} points="{}"/>"#, points_attr(one));
                }
                _ => {
                    let _ = writeln!(
                        s,
                        r#"<path{id} {fill} fill-rule="evenodd" d="{}"/>"#,
                        path_data(parts, true)
                    );
                }
            }
        }
        Item::Stroke {
            lines,
            closed,
            rgb,
            alpha,
            width,
            cap,
            ..
        } => {
            // An axis-aligned segment with butt ends is exactly a rectangle; written as
            // one, since SVG renderers (usvg, and svg2pdf through it) drop a path whose
            // bounding box has no height or no width (plot grid lines and ticks).
            if let ([line], Cap::Butt, false) = (lines.as_slice(), cap, closed) {
                if let [a, b] = line.as_slice() {
                    let (lo, hi) = (a.min(*b), a.max(*b));
                    let half = wd(*width) / 2.0;
                    let rect = if a.y == b.y {
                        Some((lo.x, lo.y - half, hi.x - lo.x, 2.0 * half))
                    } else if a.x == b.x {
                        Some((lo.x - half, lo.y, 2.0 * half, hi.y - lo.y))
                    } else {
                        None
                    };
                    if let Some((x, y, w, h)) = rect {
                        let _ = writeln!(
                            s,
                            r#"<rect x="{x}" y="{y}" width="{w}" height="{h}" fill="{}"{}/>"#,
                            hex(*rgb),
                            opacity("fill-opacity", *alpha)
                        );
                        return;
                    }
                }
            }
            let cap = match cap {
                Cap::Round => "round",
                Cap::Butt => "butt",
            };
            let _ = writeln!(
                s,
                r#"<path fill="none" stroke="{}"{} stroke-width="{}" stroke-linecap="{cap}" stroke-linejoin="round" d="{}"/>"#,
                hex(*rgb),
                opacity("stroke-opacity", *alpha),
                wd(*width),
                path_data(lines, *closed)
            );
        }
        Item::Dots {
            centres,
            radius,
            fill,
            ring,
            ..
        } => {
            let fill = fill.map_or(r#"fill="none""#.to_string(), |f| {
                format!(r#"fill="{}""#, hex(f))
            });
            let ring = ring.map_or(String::new(), |(c, w)| {
                format!(r#" stroke="{}" stroke-width="{}""#, hex(c), wd(w))
            });
            let _ = writeln!(s, "<g {fill}{ring}>");
            for c in centres {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{}" cy="{}" r="{}"/>"#,
                    c.x,
                    c.y,
                    wd(*radius)
                );
            }
            s.push_str("</g>\n");
        }
        Item::Crosses {
            centres,
            arm,
            rgb,
            width,
            ..
        } => {
            let a = wd(*arm);
            let lines: Vec<Vec<DVec2>> = centres
                .iter()
                .flat_map(|&c| {
                    [
                        vec![c + DVec2::new(-a, -a), c + DVec2::new(a, a)],
                        vec![c + DVec2::new(-a, a), c + DVec2::new(a, -a)],
                    ]
                })
                .collect();
            let _ = writeln!(
                s,
                r#"<path fill="none" stroke="{}" stroke-width="{}" stroke-linecap="round" d="{}"/>"#,
                hex(*rgb),
                wd(*width),
                path_data(&lines, false)
            );
        }
        Item::Rect {
            x0,
            y0,
            x1,
            y1,
            rgb,
            alpha,
        } => {
            let (x0, y0, x1, y1) = (x0.round(), y0.round(), x1.round(), y1.round());
            if x1 > x0 && y1 > y0 {
                let _ = writeln!(
                    s,
                    r#"<rect x="{x0}" y="{y0}" width="{}" height="{}" fill="{}"{} shape-rendering="crispEdges"/>"#,
                    x1 - x0,
                    y1 - y0,
                    hex(*rgb),
                    opacity("fill-opacity", *alpha)
                );
            }
        }
        Item::Text {
            x,
            y,
            scale,
            anchor,
            text,
            rgb,
        } => {
            // At the raster's pixel position, so both formats place the glyphs alike.
            let (left, top) = text_origin(*x, *y, *scale, *anchor, text);
            let _ = writeln!(
                s,
                r#"<text x="{left}" y="{}" font-family="DejaVu Sans" font-size="{}" fill="{}" xml:space="preserve">{}</text>"#,
                top as f32 + font::ascent(*scale),
                font::em_pixels(*scale),
                hex(*rgb),
                escape(text)
            );
        }
        Item::Image { x, y, image } => {
            let _ = writeln!(
                s,
                r#"<image x="{x}" y="{y}" width="{}" height="{}" preserveAspectRatio="none" xlink:href="data:image/png;base64,{}"/>"#,
                image.width,
                image.height,
                base64(&image_png(image))
            );
        }
    }
}

/// The image as an RGBA PNG (un-premultiplied).
fn image_png(image: &Image) -> Vec<u8> {
    let rgba: Vec<u8> = image
        .rgba
        .chunks_exact(4)
        .flat_map(|c| {
            let a = u32::from(c[3]);
            let un = |v: u8| {
                (u32::from(v) * 255 + a / 2)
                    .checked_div(a)
                    .map_or(0, |c| c.min(255) as u8)
            };
            [un(c[0]), un(c[1]), un(c[2]), c[3]]
        })
        .collect();
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, image.width, image.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    // Writing to a vector cannot fail but for sizes the scene never has.
    if let Ok(mut writer) = encoder.write_header() {
        let _ = writer.write_image_data(&rgba);
        let _ = writer.finish();
    }
    bytes
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let v = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ABC[((v >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Draws `items` over `pixmap` (raster backend), world items through `view` (skipped
/// without one).
pub fn paint(pixmap: &mut Pixmap, view: Option<&View>, items: &[Item]) {
    for item in items {
        match (item_coords(item), view) {
            (Some(Coords::World), None) => continue,
            _ => paint_item(pixmap, view, item),
        }
    }
}

/// An anti-aliased paint of one colour ([`draw::solid`]).
fn solid(rgb: [u8; 3], alpha: f32) -> Paint<'static> {
    draw::solid(rgb, alpha, true)
}

/// Appends the path through `points` to `pb`: world points mapped and decimated to a
/// quarter pixel, pixel points as they are.
fn push_line(pb: &mut PathBuilder, view: Option<&View>, points: &[DVec2], closed: bool) {
    match view {
        Some(view) => draw::push_polyline(pb, view, points, closed),
        None => {
            for (k, p) in points.iter().enumerate() {
                let (x, y) = (p.x as f32, p.y as f32);
                if k == 0 {
                    pb.move_to(x, y);
                } else {
                    pb.line_to(x, y);
                }
            }
            if closed && !points.is_empty() {
                pb.close();
            }
        }
    }
}

fn to_px(view: Option<&View>, p: DVec2) -> (f32, f32) {
    match view {
        Some(v) => v.to_pixel(p),
        None => (p.x as f32, p.y as f32),
    }
}

fn paint_item(pixmap: &mut Pixmap, view: Option<&View>, item: &Item) {
    // The map for this item's points: the view for world items, none for pixel ones.
    let map = |coords: &Coords| match coords {
        Coords::World => view,
        Coords::Pixel => None,
    };
    match item {
        Item::Fill {
            coords,
            parts,
            rgb,
            alpha,
            ..
        } => {
            let mut pb = PathBuilder::new();
            for part in parts {
                push_line(&mut pb, map(coords), part, true);
            }
            if let Some(path) = pb.finish() {
                pixmap.fill_path(
                    &path,
                    &solid(*rgb, *alpha),
                    FillRule::EvenOdd,
                    Transform::identity(),
                    None,
                );
            }
        }
        Item::Stroke {
            coords,
            lines,
            closed,
            rgb,
            alpha,
            width,
            cap,
        } => {
            let mut pb = PathBuilder::new();
            for line in lines.iter().filter(|l| *closed || l.len() >= 2) {
                push_line(&mut pb, map(coords), line, *closed);
            }
            if let Some(path) = pb.finish() {
                let stroke = Stroke {
                    width: *width,
                    line_cap: match cap {
                        Cap::Round => LineCap::Round,
                        Cap::Butt => LineCap::Butt,
                    },
                    line_join: LineJoin::Round,
                    ..Stroke::default()
                };
                pixmap.stroke_path(
                    &path,
                    &solid(*rgb, *alpha),
                    &stroke,
                    Transform::identity(),
                    None,
                );
            }
        }
        Item::Dots {
            coords,
            centres,
            radius,
            fill,
            ring,
        } => {
            let mut pb = PathBuilder::new();
            for &c in centres {
                let (x, y) = to_px(map(coords), c);
                pb.push_circle(x, y, *radius);
            }
            let Some(path) = pb.finish() else {
                return;
            };
            if let Some(rgb) = fill {
                pixmap.fill_path(
                    &path,
                    &solid(*rgb, 1.0),
                    FillRule::Winding,
                    Transform::identity(),
                    None,
                );
            }
            if let Some((rgb, width)) = ring.filter(|r| r.1 > 0.0) {
                pixmap.stroke_path(
                    &path,
                    &solid(rgb, 1.0),
                    &draw::round_stroke(width),
                    Transform::identity(),
                    None,
                );
            }
        }
        Item::Crosses {
            coords,
            centres,
            arm,
            rgb,
            width,
        } => {
            let mut pb = PathBuilder::new();
            for &c in centres {
                let (x, y) = to_px(map(coords), c);
                pb.move_to(x - arm, y - arm);
                pb.line_to(x + arm, y + arm);
                pb.move_to(x - arm, y + arm);
                pb.line_to(x + arm, y - arm);
            }
            if let Some(path) = pb.finish() {
                pixmap.stroke_path(
                    &path,
                    &solid(*rgb, 1.0),
                    &draw::round_stroke(*width),
                    Transform::identity(),
                    None,
                );
            }
        }
        Item::Rect {
            x0,
            y0,
            x1,
            y1,
            rgb,
            alpha,
        } => draw::rect_px(pixmap, *x0, *y0, *x1, *y1, *rgb, *alpha),
        Item::Text {
            x,
            y,
            scale,
            anchor,
            text,
            rgb,
        } => {
            let (left, top) = text_origin(*x, *y, *scale, *anchor, text);
            font::draw_text(pixmap, left, top, *scale, text, *rgb);
        }
        Item::Image { x, y, image } => composite(pixmap, *x, *y, image),
    }
}

/// The whole pixel at which a text run's line starts (its top-left corner): `x` moved left
/// by the anchor's share of the measured width.
fn text_origin(x: f32, y: f32, scale: u32, anchor: Anchor, text: &str) -> (i32, i32) {
    let tw = font::text_width(text, scale) as f32;
    let left = match anchor {
        Anchor::Start => x,
        Anchor::Middle => x - tw / 2.0,
        Anchor::End => x - tw,
    };
    (left as i32, y as i32)
}

/// `image` source-over onto `pixmap` at `(x0, y0)`, clipped.
fn composite(pixmap: &mut Pixmap, x0: i32, y0: i32, image: &Image) {
    let (w, h) = (pixmap.width() as i64, pixmap.height() as i64);
    let data = pixmap.data_mut();
    for iy in 0..i64::from(image.height) {
        let py = i64::from(y0) + iy;
        if py < 0 || py >= h {
            continue;
        }
        for ix in 0..i64::from(image.width) {
            let px = i64::from(x0) + ix;
            if px < 0 || px >= w {
                continue;
            }
            let s = ((iy * i64::from(image.width) + ix) * 4) as usize;
            let src = &image.rgba[s..s + 4];
            let d = ((py * w + px) * 4) as usize;
            match src[3] {
                0 => {}
                255 => data[d..d + 4].copy_from_slice(src),
                a => {
                    let keep = 255 - u32::from(a);
                    for c in 0..4 {
                        let dst = u32::from(data[d + c]);
                        data[d + c] = (u32::from(src[c]) + (dst * keep + 127) / 255).min(255) as u8;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_of_known_strings() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn svg_escapes_text_and_keeps_world_coordinates_exact() {
        let grid = crate::grid::Grid::covering(DVec2::ZERO, DVec2::new(2.0, 1.0), 64);
        let view = View::new(&grid, 200);
        let mut scene = Scene::new(view.width, view.height, Some(view));
        let p = DVec2::new(0.1 + 0.2, 1.0 / 3.0);
        scene.push(Item::Fill {
            coords: Coords::World,
            parts: vec![vec![DVec2::ZERO, p, DVec2::new(1.0, 0.0)]],
            rgb: [1, 2, 3],
            alpha: 0.5,
            id: Some("cell-0".into()),
        });
        scene.push(Item::Text {
            x: 3.0,
            y: 4.0,
            scale: 1,
            anchor: Anchor::Middle,
            text: "a<b & \"c\"".into(),
            rgb: [0, 0, 0],
        });
        let svg = scene.to_svg();
        assert!(svg.contains(&format!("{},{}", p.x, p.y)), "{svg}");
        assert!(svg.contains("a&lt;b &amp; &quot;c&quot;</text>"), "{svg}");
        assert!(svg.contains(r#"id="cell-0""#));
        let pixmap = scene.rasterize();
        assert_eq!((pixmap.width(), pixmap.height()), (view.width, view.height));
    }
}
