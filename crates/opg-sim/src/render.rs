//! Pictures of worlds: a top-down SVG, rasterised to PNG.
