//! Pictures of the navigation experiments: the graph with a driven path (`opg sim nav
//! --render`) and E4's error plot (translation error vs snapshot size, one line per field of
//! view).

use super::RenderError;
use super::canvas::{
    Anchor, Canvas, CanvasLayout, LegendEntry, LineCap, Rgb, Style, Swatch, TextStyle,
};
use super::graph::{GraphRenderOptions, graph_canvas};
use super::scene::{PictureFormat, write_picture};
use opg_core::graph::ObjectPathGraph;
use std::path::Path;

/// Colour of the driven path.
pub const PATH_COLOR: Rgb = Rgb(255, 127, 14);

/// The graph ([`super::graph::graph_svg`], its route drawn from `opts.route`) with the robot's
/// driven path over it; `path_map_xy` are positions in the **graph's** (map) frame.
///
/// # Complexity
/// O(graph picture + path).
pub fn nav_svg(
    graph: &ObjectPathGraph,
    opts: &GraphRenderOptions,
    path_map_xy: &[[f64; 2]],
) -> String {
    let (mut canvas, mut legend) = graph_canvas(graph, opts);
    if path_map_xy.len() >= 2 {
        canvas.polyline(
            path_map_xy,
            &Style::stroke(PATH_COLOR, 2.5)
                .with_cap(LineCap::Round)
                .with_opacity(0.95),
        );
    }
    if let Some(end) = path_map_xy.last() {
        canvas.circle(
            *end,
            5.0,
            &Style::fill(PATH_COLOR).with_stroke(Rgb(255, 255, 255), 1.5),
        );
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: PATH_COLOR,
                width_px: 3.0,
            },
            label: "driven path (true poses in the map frame)".into(),
        });
    }
    canvas.set_legend(legend);
    canvas.finish()
}

/// Draws [`nav_svg`] to `path` (`.png` or `.svg`, written atomically).
pub fn render_nav_to_file(
    graph: &ObjectPathGraph,
    opts: &GraphRenderOptions,
    path_map_xy: &[[f64; 2]],
    path: &Path,
) -> Result<(), RenderError> {
    PictureFormat::from_path(path)?;
    write_picture(&nav_svg(graph, opts, path_map_xy), path)
}

/// One line of a [`line_plot_svg`].
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: Rgb,
    /// One value per x category (non-finite values leave a gap).
    pub values: Vec<f64>,
}

/// A line plot over categorical x values (E4's error plot): axes, ticks, grid, one polyline
/// with markers per series and a legend.
///
/// # Complexity
/// O(series · categories).
pub fn line_plot_svg(
    title: &str,
    x_label: &str,
    y_label: &str,
    categories: &[String],
    series: &[Series],
) -> String {
    let n = categories.len().max(1) as f64;
    let y_max_data = series
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    // A round top for the y axis.
    let step = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0]
        .into_iter()
        .find(|s| y_max_data / s <= 6.0)
        .unwrap_or(10.0);
    let y_top = (y_max_data / step).ceil().max(1.0) * step;
    // Plot units: x 0..n, y 0..h (the canvas keeps one scale for both axes).
    let h = n * 0.6;
    let sy = |v: f64| v / y_top * h;
    let sx = |i: usize| i as f64 + 0.5;
    let mut canvas = Canvas::new(
        [-0.9, -0.45, n + 0.1, h + 0.22],
        CanvasLayout {
            width_px: 900,
            margin_px: 24.0,
            header_px: 34.0,
        },
    );
    let axis = Style::stroke(Rgb(60, 60, 60), 1.5);
    let grid = Style::stroke(Rgb(210, 210, 210), 1.0);
    let tick = TextStyle::label(12.0);
    let mut k = 0.0;
    while k <= y_top + 1e-9 {
        canvas.line([0.0, sy(k)], [n, sy(k)], &grid);
        canvas.text(
            [-0.08, sy(k) - 0.03],
            &format!("{k:.2}"),
            &tick.with_anchor(Anchor::End),
        );
        k += step;
    }
    canvas.line([0.0, 0.0], [n, 0.0], &axis);
    canvas.line([0.0, 0.0], [0.0, h], &axis);
    for (i, c) in categories.iter().enumerate() {
        canvas.line([sx(i), 0.0], [sx(i), -0.05], &axis);
        canvas.text([sx(i), -0.2], c, &tick);
    }
    canvas.text([n / 2.0, -0.4], x_label, &TextStyle::label(13.0));
    canvas.text(
        [-0.85, h + 0.14],
        y_label,
        &TextStyle::label(13.0).with_anchor(Anchor::Start),
    );
    let mut legend = Vec::new();
    for s in series {
        let pts: Vec<[f64; 2]> = s
            .values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, v)| [sx(i), sy(*v)])
            .collect();
        canvas.polyline(&pts, &Style::stroke(s.color, 2.5).with_cap(LineCap::Round));
        for p in &pts {
            canvas.circle(*p, 4.0, &Style::fill(s.color));
        }
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: s.color,
                width_px: 3.0,
            },
            label: s.label.clone(),
        });
    }
    canvas.set_title(title.to_string(), None);
    canvas.set_legend(legend);
    canvas.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::NavNodeId;
    use opg_core::graph::example_graph;

    #[test]
    fn nav_picture_draws_the_path_and_parses() {
        let g = example_graph();
        let opts = GraphRenderOptions {
            route: Some(vec![NavNodeId(0), NavNodeId(1)]),
            ..Default::default()
        };
        let path = [[0.0, 0.0], [0.5, 0.2], [1.0, 0.1]];
        let svg = nav_svg(&g, &opts, &path);
        super::super::parse_svg(&svg).unwrap();
        assert!(svg.contains("driven path"));
        assert!(svg.contains(&PATH_COLOR.hex()));
        // Without a path: no path legend.
        assert!(!nav_svg(&g, &opts, &[]).contains("driven path"));
    }

    #[test]
    fn plot_has_every_series_and_parses() {
        let cats: Vec<String> = ["4", "8", "all"].iter().map(|s| s.to_string()).collect();
        let series = vec![
            Series {
                label: "FOV 90°".into(),
                color: Rgb(200, 0, 0),
                values: vec![0.4, 0.2, f64::NAN],
            },
            Series {
                label: "FOV 360°".into(),
                color: Rgb(0, 0, 200),
                values: vec![0.2, 0.1, 0.05],
            },
        ];
        let svg = line_plot_svg("E4", "snapshot size", "error (m)", &cats, &series);
        super::super::parse_svg(&svg).unwrap();
        for t in ["FOV 90°", "FOV 360°", "snapshot size", "all"] {
            assert!(svg.contains(t), "{t}");
        }
        assert!(
            super::super::svg_to_png(&svg)
                .unwrap()
                .starts_with(b"\x89PNG")
        );
    }
}
