//! SVG → PNG with resvg, using only the bundled DejaVu Sans face (never system fonts), so that
//! the same document gives the same pixels on every machine.

use super::RenderError;
use super::canvas::FONT_FAMILY;
use resvg::usvg;
use std::sync::{Arc, OnceLock};

/// The bundled font file (see `crates/opg-viz/assets/fonts/` for its licence).
static DEJAVU_SANS_TTF: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

/// Largest raster side (px): a bound on memory for arbitrary documents.
pub const MAX_RASTER_SIDE_PX: u32 = 16_384;

/// The font database with exactly the bundled face, built once per process.
fn fontdb() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_font_data(DEJAVU_SANS_TTF.to_vec());
        // Any generic family a document may name resolves to the bundled face.
        db.set_sans_serif_family(FONT_FAMILY);
        db.set_serif_family(FONT_FAMILY);
        db.set_monospace_family(FONT_FAMILY);
        db.set_cursive_family(FONT_FAMILY);
        db.set_fantasy_family(FONT_FAMILY);
        Arc::new(db)
    })
    .clone()
}

/// Parsing options: bundled font, and no `<image>` hrefs resolved from disk (a picture never
/// depends on files beside it).
fn options() -> usvg::Options<'static> {
    usvg::Options {
        font_family: FONT_FAMILY.into(),
        fontdb: fontdb(),
        image_href_resolver: usvg::ImageHrefResolver {
            resolve_data: usvg::ImageHrefResolver::default_data_resolver(),
            resolve_string: Box::new(|_, _| None),
        },
        ..usvg::Options::default()
    }
}

/// Parses an SVG document with the options [`svg_to_png`] uses (bundled font only), e.g. to
/// check that a document is well-formed.
pub fn parse_svg(svg: &str) -> Result<usvg::Tree, RenderError> {
    usvg::Tree::from_str(svg, &options()).map_err(|e| RenderError::Svg(e.to_string()))
}

/// Rasterises an SVG document at its own size (1 SVG unit = 1 px) and encodes it as PNG.
///
/// Errors: [`RenderError::Svg`] when the document does not parse, [`RenderError::Raster`] when
/// it is empty, larger than [`MAX_RASTER_SIDE_PX`] on a side, or cannot be encoded.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, RenderError> {
    let tree = parse_svg(svg)?;
    let size = tree.size().to_int_size();
    let (w, h) = (size.width(), size.height());
    if w > MAX_RASTER_SIDE_PX || h > MAX_RASTER_SIDE_PX {
        return Err(RenderError::Raster(format!(
            "the picture is {w}×{h} px; each side must be at most {MAX_RASTER_SIDE_PX} px"
        )));
    }
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h)
        .ok_or_else(|| RenderError::Raster(format!("cannot allocate a {w}×{h} px image")))?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| RenderError::Raster(format!("PNG encoding failed: {e}")))
}
