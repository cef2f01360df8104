//! The graph for RViz and Foxglove as a `visualization_msgs/MarkerArray` in the `map` frame:
//! rooms (a label at each centroid), objects (boxes and labels), navigation nodes (spheres),
//! edges (lines) and the route (a thicker line). Published transient local, so a viewer that
//! joins late gets the latest.

use crate::msg::{ColorRGBA, Header, Marker, MarkerArray, Point, Pose, Vector3};
use opg_core::NavNodeId;
use opg_core::graph::ObjectPathGraph;

const ROOM: ColorRGBA = ColorRGBA {
    r: 0.3,
    g: 0.3,
    b: 0.9,
    a: 1.0,
};
const OBJECT: ColorRGBA = ColorRGBA {
    r: 0.9,
    g: 0.6,
    b: 0.2,
    a: 0.6,
};
const LABEL: ColorRGBA = ColorRGBA {
    r: 1.0,
    g: 1.0,
    b: 1.0,
    a: 1.0,
};
const NODE: ColorRGBA = ColorRGBA {
    r: 0.2,
    g: 0.8,
    b: 0.3,
    a: 1.0,
};
const EDGE: ColorRGBA = ColorRGBA {
    r: 0.5,
    g: 0.5,
    b: 0.5,
    a: 0.8,
};
const ROUTE: ColorRGBA = ColorRGBA {
    r: 0.9,
    g: 0.1,
    b: 0.1,
    a: 1.0,
};

fn base(ns: &str, id: i32, type_: i32, frame: &str, stamp_ns: i64) -> Marker {
    Marker {
        header: Header::at(stamp_ns, frame),
        ns: ns.into(),
        id,
        type_,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        ..Marker::default()
    }
}

fn point(xy: [f64; 2], z: f64) -> Point {
    Point {
        x: xy[0],
        y: xy[1],
        z,
    }
}

/// Every marker of `graph` with `route` (node ids) drawn over it, in `frame` at `stamp_ns`. The
/// first marker deletes what an earlier array drew (`DELETEALL`).
pub fn graph_markers(
    graph: &ObjectPathGraph,
    route: &[NavNodeId],
    frame: &str,
    stamp_ns: i64,
) -> MarkerArray {
    let mut markers = vec![Marker {
        action: Marker::DELETEALL,
        ..base("", 0, Marker::CUBE, frame, stamp_ns)
    }];
    for (i, room) in graph.scene.rooms.iter().enumerate() {
        let mut m = base("rooms", i as i32, Marker::TEXT_VIEW_FACING, frame, stamp_ns);
        m.pose.position = point(room.centroid_xy_m, 2.5);
        m.scale.z = 0.4;
        m.color = ROOM;
        m.text = room.label.clone();
        markers.push(m);
    }
    for (i, o) in graph.scene.objects.iter().enumerate() {
        let mut m = base("objects", i as i32, Marker::CUBE, frame, stamp_ns);
        m.pose.position = Point {
            x: (o.bbox_min[0] + o.bbox_max[0]) / 2.0,
            y: (o.bbox_min[1] + o.bbox_max[1]) / 2.0,
            z: (o.bbox_min[2] + o.bbox_max[2]) / 2.0,
        };
        m.scale = Vector3 {
            x: (o.bbox_max[0] - o.bbox_min[0]).max(0.02),
            y: (o.bbox_max[1] - o.bbox_min[1]).max(0.02),
            z: (o.bbox_max[2] - o.bbox_min[2]).max(0.02),
        };
        m.color = OBJECT;
        markers.push(m);
        let mut t = base(
            "object_labels",
            i as i32,
            Marker::TEXT_VIEW_FACING,
            frame,
            stamp_ns,
        );
        t.pose.position = Point {
            x: o.centroid[0],
            y: o.centroid[1],
            z: o.bbox_max[2] + 0.15,
        };
        t.scale.z = 0.15;
        t.color = LABEL;
        t.text = format!("{} #{}", o.label, o.id.0);
        markers.push(t);
    }
    let mut nodes = base("nodes", 0, Marker::SPHERE_LIST, frame, stamp_ns);
    nodes.scale = Vector3 {
        x: 0.15,
        y: 0.15,
        z: 0.15,
    };
    nodes.color = NODE;
    nodes.points = graph
        .path
        .nodes
        .iter()
        .map(|n| point(n.position_xy_m, 0.05))
        .collect();
    markers.push(nodes);
    let mut edges = base("edges", 0, Marker::LINE_LIST, frame, stamp_ns);
    edges.scale.x = 0.03;
    edges.color = EDGE;
    for e in &graph.path.edges {
        if let (Some(a), Some(b)) = (
            graph.path.nodes.get(e.a.index()),
            graph.path.nodes.get(e.b.index()),
        ) {
            edges.points.push(point(a.position_xy_m, 0.02));
            edges.points.push(point(b.position_xy_m, 0.02));
        }
    }
    markers.push(edges);
    if !route.is_empty() {
        let mut r = base("route", 0, Marker::LINE_STRIP, frame, stamp_ns);
        r.scale.x = 0.08;
        r.color = ROUTE;
        r.points = route
            .iter()
            .filter_map(|n| graph.path.nodes.get(n.index()))
            .map(|n| point(n.position_xy_m, 0.1))
            .collect();
        markers.push(r);
    }
    MarkerArray { markers }
}
