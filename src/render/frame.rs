//! One picture of an iteration: the heat map under tinted Voronoi cells, the domain, the
//! trajectories so far, vehicles, centroids and a caption.
//!
//! # How it works
//! [`FrameRenderer::render`] makes two passes over the pixels. The first reads, through the
//! [`Backdrop`]'s pixel→cell map, the owner of the cell under each pixel. The second
//! colours each inside pixel as its heat map colour blended with its owner's tint, or as a
//! dark boundary pixel when the pixel to its right or below belongs to another vehicle
//! (lines `ui` pixels wide). Then come the precomputed static layer, and tiny-skia's
//! anti-aliased vectors: trajectories, density centres, centroid crosses, vehicle dots;
//! last the caption in the embedded font on a light box in the top-left corner.

use std::sync::Arc;

use glam::DVec2;
use tiny_skia::Pixmap;

use super::backdrop::{Backdrop, NO_CELL};
use super::scene::{self, Anchor, Cap, Coords, Image, Item};
use super::view::View;
use super::{draw, font, palette};

/// One iteration's state, as frames and figures draw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub iteration: u32,
    /// Total cost H.
    pub cost: f64,
    /// The owner grid (row-major, `OUTSIDE` outside the domain).
    pub owners: Vec<u32>,
    pub positions: Vec<DVec2>,
    /// Each vehicle's Voronoi-cell centroid.
    pub centroids: Vec<DVec2>,
}

impl Snapshot {
    /// The caption `[prefix] iteration k  cost H`, shortened until it fits `view`'s width.
    pub fn caption(&self, prefix: &str, view: &View) -> String {
        let (k, h) = (self.iteration, self.cost);
        let join = |a: &str, b: String| if a.is_empty() { b } else { format!("{a}  {b}") };
        let forms = [
            join(prefix, format!("iteration {k}  cost {h:.5e}")),
            join(prefix, format!("it {k}  H {h:.3e}")),
            format!("{k}  H {h:.2e}"),
        ];
        let room = caption_room(view);
        let s = view.font_scale();
        forms
            .iter()
            .find(|f| font::text_width(f, s) <= room)
            .unwrap_or(&forms[2])
            .clone()
    }
}

/// Draws frames (and the Voronoi figures) of one run.
#[derive(Debug, Clone)]
pub struct FrameRenderer {
    backdrop: Backdrop,
}

impl FrameRenderer {
    pub fn new(backdrop: Backdrop) -> Self {
        FrameRenderer { backdrop }
    }

    pub fn backdrop(&self) -> &Backdrop {
        &self.backdrop
    }

    pub fn view(&self) -> &View {
        self.backdrop.view()
    }

    /// The picture of `state` with `trails` (each vehicle's positions so far; empty for
    /// none) and `caption` (empty for none).
    pub fn render(&self, state: &Snapshot, trails: &[Vec<DVec2>], caption: &str) -> Pixmap {
        let mut pixmap = self.backdrop.blank();
        self.paint_cells(&mut pixmap, &state.owners, state.positions.len());
        self.backdrop.paint_overlay(&mut pixmap);
        let view = self.view();
        let mut items = vec![self.trails(trails)];
        items.extend(self.marks(state));
        if !caption.is_empty() {
            items.extend(caption_items(view, caption));
        }
        scene::paint(&mut pixmap, Some(view), &items);
        pixmap
    }

    /// The cells pass alone, transparent outside the domain: how vector figures show the
    /// cells of a metric whose cells are not polygons of bisectors (L1, L∞).
    pub fn cells_image(&self, state: &Snapshot) -> Image {
        let view = self.view();
        let mut pixmap =
            Pixmap::new(view.width, view.height).expect("view sizes are 3 to 8192 pixels");
        self.paint_cells(&mut pixmap, &state.owners, state.positions.len());
        Image {
            width: view.width,
            height: view.height,
            rgba: Arc::new(pixmap.take()),
        }
    }

    /// The trajectories so far, thin dark lines.
    pub fn trails(&self, trails: &[Vec<DVec2>]) -> Item {
        Item::Stroke {
            coords: Coords::World,
            lines: trails
                .iter()
                .filter(|t| t.len() >= 2)
                .map(|t| draw::decimate(self.view(), t))
                .collect(),
            closed: false,
            rgb: palette::INK,
            alpha: 0.7,
            width: self.view().ui(),
            cap: Cap::Round,
        }
    }

    /// What a frame draws over its cells and trails: the density's centres as large open
    /// circles, centroids as crosses, vehicles as black dots with a white ring.
    pub fn marks(&self, state: &Snapshot) -> [Item; 3] {
        let ui = self.view().ui();
        [
            Item::Dots {
                coords: Coords::World,
                centres: self.backdrop.markers().to_vec(),
                radius: 11.0 * ui,
                fill: None,
                ring: Some((palette::INK, 2.0 * ui)),
            },
            Item::Crosses {
                coords: Coords::World,
                centres: state.centroids.clone(),
                arm: 4.5 * ui,
                rgb: palette::INK,
                width: 1.5 * ui,
            },
            Item::Dots {
                coords: Coords::World,
                centres: state.positions.clone(),
                radius: 4.0 * ui,
                fill: Some(palette::INK),
                ring: Some((palette::BACKGROUND, 1.2 * ui)),
            },
        ]
    }

    /// The cells pass: heat ⊕ tint inside, boundaries dark, background outside.
    fn paint_cells(&self, pixmap: &mut Pixmap, owners: &[u32], vehicles: usize) {
        const NONE: u32 = u32::MAX;
        let view = self.view();
        let (w, h) = (view.width as usize, view.height as usize);
        let n = vehicles as u32;
        let owner: Vec<u32> = self
            .backdrop
            .cells()
            .iter()
            .map(|&c| match owners.get(c as usize) {
                Some(&o) if c != NO_CELL && o < n => o,
                _ => NONE,
            })
            .collect();
        let tints: Vec<[u32; 3]> = (0..n)
            .map(|k| palette::vehicle(k).map(|c| u32::from(c) * palette::TINT_WEIGHT))
            .collect();
        let keep = 256 - palette::TINT_WEIGHT;
        let thick = view.ui().round().max(1.0) as usize;
        let heat = self.backdrop.heat();
        let data = pixmap.data_mut();
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let o = owner[p];
                if o == NONE {
                    continue;
                }
                let differs = |q: usize| owner[q] != o && owner[q] != NONE;
                let edge = (1..=thick)
                    .any(|d| (x + d < w && differs(p + d)) || (y + d < h && differs(p + d * w)));
                let rgb = if edge {
                    palette::CELL_EDGE
                } else {
                    let (t, hc) = (&tints[o as usize], heat[p]);
                    std::array::from_fn(|c| ((u32::from(hc[c]) * keep + t[c] + 128) >> 8) as u8)
                };
                data[p * 4..p * 4 + 4].copy_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
            }
        }
    }
}

/// Padding around captions, pixels.
fn caption_pad(view: &View) -> i32 {
    3 * view.font_scale() as i32
}

/// The widest caption that fits inside the margins, pixels.
fn caption_room(view: &View) -> u32 {
    (view.width as i32 - 2 * (view.margin as i32 + caption_pad(view))).max(0) as u32
}

/// `text` in the embedded font on a light box in the top-left corner.
pub fn caption_box(pixmap: &mut Pixmap, view: &View, text: &str) {
    scene::paint(pixmap, Some(view), &caption_items(view, text));
}

/// The caption box's items: the box and the text.
pub fn caption_items(view: &View, text: &str) -> [Item; 2] {
    let s = view.font_scale();
    let pad = caption_pad(view);
    let (x, y) = (view.margin as i32 + pad, view.margin as i32 + pad);
    let (tw, th) = (
        font::text_width(text, s) as i32,
        font::text_height(s) as i32,
    );
    [
        Item::Rect {
            x0: (x - pad) as f32,
            y0: (y - pad) as f32,
            x1: (x + tw + pad) as f32,
            y1: (y + th + pad) as f32,
            rgb: palette::BACKGROUND,
            alpha: 0.85,
        },
        Item::Text {
            x: x as f32,
            y: y as f32,
            scale: s,
            anchor: Anchor::Start,
            text: text.to_string(),
            rgb: palette::INK,
        },
    ]
}
