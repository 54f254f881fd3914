//! PDF from a scene's SVG, so that every format of a figure comes from one drawing
//! description ([`super::scene`]).
//!
//! # How it works
//! The SVG is parsed by `usvg` with a font database that holds only the embedded DejaVu
//! Sans (no system fonts are looked up, so the output is the same on every machine) and
//! converted by `svg2pdf` into a one-page PDF whose page is the SVG's size in points (its
//! `width` and `height`, [`super::scene::PAPER_WIDTH_PT`] wide), the drawing scaled from
//! its pixels to fill it: paths stay paths, text stays text (DejaVu Sans embedded as a
//! subset), images are embedded images.

use std::sync::{Arc, OnceLock};

use svg2pdf::usvg;

use super::font;

/// The font database: DejaVu Sans alone.
fn fonts() -> Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(font::DEJAVU_SANS.to_vec());
            db.set_sans_serif_family("DejaVu Sans");
            Arc::new(db)
        })
        .clone()
}

/// The PDF of the SVG document `svg`, or why it could not be made.
pub fn svg_to_pdf(svg: &str) -> Result<Vec<u8>, String> {
    let options = usvg::Options {
        // Points read as one user unit each, which `svg2pdf` (at its 72 per inch) writes
        // as one PDF point: the page has the SVG's size in points.
        dpi: 72.0,
        font_family: "DejaVu Sans".into(),
        fontdb: fonts(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| format!("SVG: {e}"))?;
    svg2pdf::to_pdf(
        &tree,
        svg2pdf::ConversionOptions::default(),
        svg2pdf::PageOptions::default(),
    )
    .map_err(|e| format!("PDF: {e}"))
}
