//! The top-down picture of an object–path graph (`opg render`): rooms coloured from the
//! scene graph's `room_of_cell`, walls from the occupancy grid, doorways, object boxes with
//! labels (supporters filled, regular objects outlined), navigation edges, nodes by kind, and
//! an optional route, with a legend and a scale bar.

use super::RenderError;
use super::canvas::{
    Anchor, Canvas, CanvasLayout, LegendEntry, LineCap, Rgb, Style, Swatch, TextStyle,
};
use super::scene::{
    DOOR_COLOR, END_COLOR, PictureFormat, START_COLOR, SUPPORTER_FILL, SUPPORTER_STROKE,
    WALL_COLOR, room_fill, write_picture,
};
use opg_core::NavNodeId;
use opg_core::graph::ObjectPathGraph;
use opg_core::path_graph::NavNodeKind;
use opg_core::scene_graph::{Cell, ObjectRole};
use std::path::Path;

/// What to draw and how large.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphRenderOptions {
    /// Width of the picture (px); the scale follows from it.
    pub width_px: u32,
    /// Draw room and object labels.
    pub labels: bool,
    /// A route (node sequence) drawn as a thick line with start and end markers; ids out of
    /// range are skipped.
    pub route: Option<Vec<NavNodeId>>,
    /// Title; the graph's source when `None`.
    pub title: Option<String>,
}

impl Default for GraphRenderOptions {
    fn default() -> Self {
        GraphRenderOptions {
            width_px: 1400,
            labels: true,
            route: None,
            title: None,
        }
    }
}

/// Fill of free cells that belong to no room.
pub const UNASSIGNED_FREE: Rgb = Rgb(236, 236, 236);
/// Navigation edge colour.
pub const EDGE_COLOR: Rgb = Rgb(120, 120, 120);
/// Route colour.
pub const ROUTE_COLOR: Rgb = Rgb(214, 39, 40);
/// Outline of regular objects.
pub const REGULAR_COLOR: Rgb = Rgb(31, 119, 180);

/// The marker colour of a navigation node kind.
pub fn kind_color(kind: NavNodeKind) -> Rgb {
    match kind {
        NavNodeKind::Trajectory => Rgb(31, 78, 156),
        NavNodeKind::Doorway => DOOR_COLOR,
        NavNodeKind::FreeSpace => Rgb(44, 160, 44),
        NavNodeKind::Bridge => Rgb(148, 52, 170),
        NavNodeKind::Approach => Rgb(23, 190, 207),
    }
}

fn kind_text(kind: NavNodeKind) -> &'static str {
    match kind {
        NavNodeKind::Trajectory => "trajectory node",
        NavNodeKind::Doorway => "doorway node",
        NavNodeKind::FreeSpace => "free-space node",
        NavNodeKind::Bridge => "bridge node",
        NavNodeKind::Approach => "approach node",
    }
}

/// A room's fill: its label's colour ([`room_fill`]), a shade darker for each earlier room of
/// the same label so that neighbours of one type stay apart.
fn room_colors(graph: &ObjectPathGraph) -> Vec<Rgb> {
    let rooms = &graph.scene.rooms;
    rooms
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let repeat = rooms[..i].iter().filter(|q| q.label == r.label).count();
            let base = room_fill(&r.label);
            let f = 1.0 - 0.07 * (repeat % 4) as f64;
            let d = |c: u8| (f64::from(c) * f) as u8;
            Rgb(d(base.0), d(base.1), d(base.2))
        })
        .collect()
}

fn bounds(graph: &ObjectPathGraph) -> [f64; 4] {
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    let mut add = |p: [f64; 2]| {
        if p[0].is_finite() && p[1].is_finite() {
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
        }
    };
    let spec = &graph.scene.grid.spec;
    if !spec.is_empty() {
        add(spec.origin_xy_m);
        add([
            spec.origin_xy_m[0] + spec.width as f64 * spec.resolution_m,
            spec.origin_xy_m[1] + spec.height as f64 * spec.resolution_m,
        ]);
    }
    for n in &graph.path.nodes {
        add(n.position_xy_m);
    }
    for o in &graph.scene.objects {
        add([o.bbox_min[0], o.bbox_min[1]]);
        add([o.bbox_max[0], o.bbox_max[1]]);
    }
    if b[0] > b[2] {
        return [0.0, 0.0, 1.0, 1.0];
    }
    [b[0] - 0.3, b[1] - 0.3, b[2] + 0.3, b[3] + 0.3]
}

/// Label candidates around a pixel point: above, below, right, left.
fn around(p: [f64; 2], gap_px: f64) -> [([f64; 2], Anchor); 4] {
    [
        ([p[0], p[1] - gap_px], Anchor::Middle),
        ([p[0], p[1] + gap_px], Anchor::Middle),
        ([p[0] + gap_px, p[1]], Anchor::Start),
        ([p[0] - gap_px, p[1]], Anchor::End),
    ]
}

/// The SVG document of `graph`.
///
/// # Complexity
/// O(cells + objects + nodes + edges); cells are drawn as one rectangle per run of equal cells
/// in a row, so the document stays small.
pub fn graph_svg(graph: &ObjectPathGraph, opts: &GraphRenderOptions) -> String {
    let (mut canvas, legend) = graph_canvas(graph, opts);
    canvas.set_legend(legend);
    canvas.finish()
}

/// The canvas of [`graph_svg`] before its legend is set, with the legend entries, so that
/// other pictures (the driven path of `opg sim nav`) can draw over the graph and extend the
/// legend.
pub fn graph_canvas(
    graph: &ObjectPathGraph,
    opts: &GraphRenderOptions,
) -> (Canvas, Vec<LegendEntry>) {
    let s = &graph.scene;
    let p = &graph.path;
    let mut canvas = Canvas::new(
        bounds(graph),
        CanvasLayout {
            width_px: opts.width_px,
            margin_px: 24.0,
            header_px: 34.0,
        },
    );
    let colors = room_colors(graph);

    // Cells: runs of one room (or wall, or room-less free space) along each row.
    let spec = &s.grid.spec;
    let sized = s.grid.cells.len() == spec.len() && s.room_of_cell.len() == spec.len();
    if sized && spec.resolution_m > 0.0 {
        let r = spec.resolution_m;
        #[derive(PartialEq, Clone, Copy)]
        enum Fill {
            None,
            Room(usize),
            Free,
            Wall,
        }
        let fill_of = |i: usize| match (s.grid.cells[i], s.room_of_cell[i]) {
            (Cell::Occupied, _) => Fill::Wall,
            (_, Some(room)) if room.index() < colors.len() => Fill::Room(room.index()),
            (Cell::Free, _) => Fill::Free,
            _ => Fill::None,
        };
        for iy in 0..spec.height {
            let mut ix = 0;
            while ix < spec.width {
                let f = fill_of(spec.index(ix, iy));
                let start = ix;
                while ix < spec.width && fill_of(spec.index(ix, iy)) == f {
                    ix += 1;
                }
                let color = match f {
                    Fill::None => continue,
                    Fill::Room(k) => colors[k],
                    Fill::Free => UNASSIGNED_FREE,
                    Fill::Wall => WALL_COLOR,
                };
                let x0 = spec.origin_xy_m[0] + start as f64 * r;
                let x1 = spec.origin_xy_m[0] + ix as f64 * r;
                let y0 = spec.origin_xy_m[1] + iy as f64 * r;
                let y1 = y0 + r;
                // A hairline of the same colour closes the anti-aliasing seams between rows.
                canvas.polygon(
                    &[[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                    &Style::fill(color).with_stroke(color, 0.6),
                );
            }
        }
    }

    // Doorways.
    for d in &s.doorways {
        let half = d.width_m / 2.0;
        canvas.circle(
            d.center_xy_m,
            canvas.transform().length(half).clamp(3.0, 12.0),
            &Style::fill(DOOR_COLOR).with_opacity(0.35),
        );
    }

    // Object footprints: supporters filled under regular objects.
    for role in [ObjectRole::Supporter, ObjectRole::Regular] {
        for o in s.objects.iter().filter(|o| o.role == role) {
            let corners = [
                [o.bbox_min[0], o.bbox_min[1]],
                [o.bbox_max[0], o.bbox_min[1]],
                [o.bbox_max[0], o.bbox_max[1]],
                [o.bbox_min[0], o.bbox_max[1]],
            ];
            match role {
                ObjectRole::Supporter => canvas.polygon(
                    &corners,
                    &Style::fill(SUPPORTER_FILL).with_stroke(SUPPORTER_STROKE, 1.2),
                ),
                ObjectRole::Regular => {
                    canvas.polygon(&corners, &Style::stroke(REGULAR_COLOR, 1.2));
                    canvas.circle(
                        [o.centroid[0], o.centroid[1]],
                        2.5,
                        &Style::fill(REGULAR_COLOR),
                    );
                }
            }
        }
    }

    // Navigation edges, then the route above them, then the nodes on top.
    let pos = |id: NavNodeId| p.nodes.get(id.index()).map(|n| n.position_xy_m);
    for e in &p.edges {
        if let (Some(a), Some(b)) = (pos(e.a), pos(e.b)) {
            canvas.line(a, b, &Style::stroke(EDGE_COLOR, 1.2).with_opacity(0.8));
        }
    }
    let route: Vec<[f64; 2]> = opts
        .route
        .iter()
        .flatten()
        .filter_map(|&id| pos(id))
        .collect();
    if route.len() >= 2 {
        canvas.polyline(
            &route,
            &Style::stroke(ROUTE_COLOR, 4.5)
                .with_cap(LineCap::Round)
                .with_opacity(0.85),
        );
    }
    for n in &p.nodes {
        canvas.circle(
            n.position_xy_m,
            4.0,
            &Style::fill(kind_color(n.kind)).with_stroke(Rgb(255, 255, 255), 1.0),
        );
        let c = canvas.transform().point(n.position_xy_m);
        canvas.reserve_px([c[0] - 4.0, c[1] - 4.0, c[0] + 4.0, c[1] + 4.0]);
    }
    if let (Some(first), Some(last)) = (route.first(), route.last()) {
        canvas.circle(
            *first,
            7.0,
            &Style::fill(Rgb(255, 255, 255)).with_stroke(START_COLOR, 3.0),
        );
        canvas.circle(
            *last,
            7.0,
            &Style::fill(Rgb(255, 255, 255)).with_stroke(END_COLOR, 3.0),
        );
    }

    // Labels: rooms first (required), then supporters, then regular objects (where free).
    if opts.labels {
        let style = TextStyle::label(15.0).bold();
        for r in &s.rooms {
            if r.label.is_empty() {
                continue;
            }
            let c = canvas.transform().point(r.centroid_xy_m);
            canvas.place_label(&around(c, 0.0), &r.label, &style, true);
        }
        for role in [ObjectRole::Supporter, ObjectRole::Regular] {
            let (size, color) = match role {
                ObjectRole::Supporter => (12.0, SUPPORTER_STROKE),
                ObjectRole::Regular => (11.0, REGULAR_COLOR),
            };
            let style = TextStyle::label(size).with_color(color);
            for o in s.objects.iter().filter(|o| o.role == role) {
                let c = canvas.transform().point([o.centroid[0], o.centroid[1]]);
                canvas.place_label(&around(c, 9.0), &o.label, &style, false);
            }
        }
    }

    let title = opts.title.clone().unwrap_or_else(|| {
        if graph.meta.source.is_empty() {
            "object–path graph".into()
        } else {
            graph.meta.source.clone()
        }
    });
    let supporters = s
        .objects
        .iter()
        .filter(|o| o.role == ObjectRole::Supporter)
        .count();
    let mut subtitle = format!(
        "{} rooms, {} supporters, {} objects, {} nav nodes, {} edges",
        s.rooms.len(),
        supporters,
        s.objects.len() - supporters,
        p.nodes.len(),
        p.edges.len()
    );
    if route.len() >= 2 {
        subtitle.push_str(&format!(", route of {} nodes", route.len()));
    }
    canvas.set_title(title, Some(subtitle));

    let mut legend = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (r, c) in s.rooms.iter().zip(&colors) {
        if seen.insert(r.label.clone()) {
            legend.push(LegendEntry {
                swatch: Swatch::Area {
                    fill: *c,
                    stroke: *c,
                },
                label: if r.label.is_empty() {
                    "room (unlabelled)".into()
                } else {
                    r.label.clone()
                },
            });
        }
    }
    legend.push(LegendEntry {
        swatch: Swatch::Line {
            color: WALL_COLOR,
            width_px: 4.0,
        },
        label: "occupied".into(),
    });
    legend.push(LegendEntry {
        swatch: Swatch::Area {
            fill: SUPPORTER_FILL,
            stroke: SUPPORTER_STROKE,
        },
        label: "supporter".into(),
    });
    legend.push(LegendEntry {
        swatch: Swatch::Dot {
            color: REGULAR_COLOR,
        },
        label: "object".into(),
    });
    for kind in NavNodeKind::ALL {
        if p.nodes.iter().any(|n| n.kind == kind) {
            legend.push(LegendEntry {
                swatch: Swatch::Dot {
                    color: kind_color(kind),
                },
                label: kind_text(kind).into(),
            });
        }
    }
    legend.push(LegendEntry {
        swatch: Swatch::Line {
            color: EDGE_COLOR,
            width_px: 1.5,
        },
        label: "nav edge".into(),
    });
    if route.len() >= 2 {
        legend.push(LegendEntry {
            swatch: Swatch::Line {
                color: ROUTE_COLOR,
                width_px: 4.0,
            },
            label: "route".into(),
        });
    }
    canvas.set_scale_bar(true);
    (canvas, legend)
}

/// Draws the graph ([`graph_svg`]) and writes it to `path` as `.svg` or `.png` (atomically);
/// any other extension is an error and nothing is written.
pub fn render_graph_to_file(
    graph: &ObjectPathGraph,
    opts: &GraphRenderOptions,
    path: &Path,
) -> Result<(), RenderError> {
    PictureFormat::from_path(path)?;
    write_picture(&graph_svg(graph, opts), path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::graph::example_graph;

    #[test]
    fn example_picture_has_rooms_nodes_route_and_parses() {
        let g = example_graph();
        let opts = GraphRenderOptions {
            route: Some(vec![NavNodeId(0), NavNodeId(1), NavNodeId(2), NavNodeId(3)]),
            ..Default::default()
        };
        let svg = graph_svg(&g, &opts);
        super::super::parse_svg(&svg).unwrap();
        for text in ["kitchen", "living room", "sofa", "route", "doorway node"] {
            assert!(svg.contains(text), "{text}");
        }
        let kitchen = room_fill("kitchen").hex();
        assert!(svg.contains(&kitchen), "{kitchen}");
        assert!(svg.contains("<polyline"), "a route line");
        // Same graph, same bytes.
        assert_eq!(svg, graph_svg(&g, &opts));
        let png = super::super::svg_to_png(&svg).unwrap();
        assert!(png.starts_with(b"\x89PNG"));
    }

    #[test]
    fn an_empty_graph_still_draws() {
        let mut g = example_graph();
        g.path.nodes.clear();
        g.path.edges.clear();
        g.scene.objects.clear();
        let svg = graph_svg(
            &g,
            &GraphRenderOptions {
                route: Some(vec![NavNodeId(5)]),
                ..Default::default()
            },
        );
        super::super::parse_svg(&svg).unwrap();
    }
}
