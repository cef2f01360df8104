//! # opg-viz
//!
//! Pictures of worlds and object–path graphs: a top-down SVG, rasterised to PNG. Depends on
//! `opg-core` only.
//!
//! Layers, so that `opg render` (graphs with nodes, edges and a route) can reuse what
//! `opg world show` uses:
//! - [`canvas`]: an SVG builder with a world→pixel transform (y up is image up), shapes in
//!   world metres, haloed labels with a greedy overlap test, a legend and a scale bar;
//! - [`raster`]: SVG → PNG with resvg and only the bundled DejaVu Sans face, so that a picture
//!   is the same on every machine;
//! - [`picture`]: what a scene picture draws ([`ScenePicture`], plain geometry);
//! - [`scene`]: the picture of a [`ScenePicture`];
//! - [`graph`]: the picture of an object–path graph (`opg render`);
//! - [`nav`]: a graph with a driven path, and line plots (the evaluation's figures).
//!
//! Every document is deterministic: same input, same bytes.

#![deny(missing_docs)]

pub mod canvas;
pub mod graph;
pub mod nav;
pub mod picture;
pub mod raster;
pub mod scene;

pub use canvas::{Canvas, CanvasLayout, LegendEntry, Rgb, Style, Swatch, TextStyle};
pub use picture::{
    PictureDoor, PictureObject, PictureRoom, PictureWall, Relation, ScenePicture, Support,
};
pub use raster::{parse_svg, svg_to_png};
pub use scene::{
    PictureFormat, RenderOptions, render_scene_to_file, room_fill, scene_svg, write_picture,
};

/// Why a picture could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The output path's extension names no format this module writes.
    #[error(
        "{path}: cannot tell the picture format from extension {extension:?}; use .svg or .png"
    )]
    UnknownExtension {
        /// The output path.
        path: String,
        /// Its extension, lower case (empty when it has none).
        extension: String,
    },
    /// The file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The output path.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The SVG document does not parse.
    #[error("the SVG document is not valid: {0}")]
    Svg(String),
    /// The document parsed but could not be rasterised or encoded (too large, empty, …).
    #[error("cannot rasterise the SVG document: {0}")]
    Raster(String),
}
