//! Pictures of a run: PNG frames, summary figures (PNG, SVG, PDF) and an animation.
//!
//! # How it works
//! Every picture is described once as a [`scene`] (a display list of polygons, paths,
//! dots, text runs and embedded images) at `[output] frame_size` pixels on the longer
//! side, through one world→pixel [`View`] of the grid's box. The raster backend draws a
//! scene into a tiny-skia pixmap on the CPU; the SVG writer writes it out, and [`vector`]
//! makes the PDF from that SVG.
//! - Once per run, a [`Backdrop`] precomputes what never changes: which grid cell lies
//!   under each pixel (the domain mask at picture resolution), the density heat map
//!   ([`colormap`]), and the static vector layer (obstacles and outlines).
//! - A frame ([`FrameRenderer`]) is then one pass that recolours pixels by their cell's
//!   owner (heat map ⊕ the vehicle's tint, dark where owners change), the static layer
//!   composited on top, and the few moving vectors: trajectories, centroid crosses,
//!   vehicle dots, and a caption in an embedded sans-serif [`font`] (DejaVu Sans).
//! - During a run, [`RenderObserver`] hands each due owner grid to a worker thread over a
//!   bounded channel, so the solver never waits on drawing or PNG encoding (only, when
//!   frames come faster than they can be drawn, on the channel's two free slots).
//! - When the run ends the worker writes the [`figures`] (scenes, in each format of
//!   `[output] figures`; the Voronoi cells as exact polygons from [`crate::voronoi`]) and
//!   the [`animation`].
//!   [`redraw`] makes the same figures later from a run's files, recomputing the initial and
//!   final owner grids on the CPU.
//!
//! All drawing is single-threaded and free of randomness, so the same input gives the same
//! bytes in every format.

pub mod animation;
pub mod backdrop;
pub mod colorbar;
pub mod colormap;
pub mod draw;
pub mod figures;
pub mod files;
pub mod font;
pub mod frame;
pub mod observer;
pub mod options;
pub mod palette;
pub mod plot;
pub mod rundir;
pub mod scene;
pub mod vector;
pub mod view;

pub use backdrop::Backdrop;
pub use figures::History;
pub use files::{decode_png, decode_png_bytes, encode_png, frame_path, write_png};
pub use frame::{FrameRenderer, Snapshot};
pub use observer::RenderObserver;
pub use rundir::redraw;
pub use view::View;
