//! The lossless JSON export (design.md §7): networkx's *node-link* format, so that
//! `networkx.node_link_graph(data, edges="edges")` loads it as a `MultiGraph`, and
//! [`from_node_link`] loads it back into an [`ObjectPathGraph`] equal to the original.
//!
//! Layout (`docs/graph-format.md` §6):
//! - `directed: false`, `multigraph: true`;
//! - `graph`: `format` (`"opg.graph"`), `version`, the [`super::GraphMeta`] strings,
//!   `feature_dim`, and `grid` (`origin_xy_m`, `resolution_m`, `width`, `height`, `cells` as
//!   codes 0 unknown / 1 free / 2 occupied, `room_of_cell` as room ids or `null`, row-major);
//! - `nodes`: `room:<id>`, `object:<id>` and `nav:<id>` (attribute `type` = `room`, `object`,
//!   `nav`), each carrying every field of its record (`room_id`, `object_id`, `nav_id` for the
//!   id; an object's `goal` is its goal node);
//! - `edges` (attribute `type`): `door` (room–room, a doorway), `relation` (subject →
//!   object), `nav` (a navigation edge), and, for graph users only, `contains` (room → object
//!   without a supporter), `supported_by` (object → supporter) and `goal` (object → its goal
//!   node). The reader rebuilds supporters and goals from the node attributes and ignores
//!   these derived edges.
//!
//! Every `f32` (features, scores, confidences) is written as the exact decimal of its value
//! (`f64::from`), so that parsing it as a double and narrowing gives the same bits back.

use super::{FORMAT_VERSION, GraphMeta, InvalidGraph, ObjectPathGraph};
use crate::path_graph::{NavEdge, NavNode, PathGraph};
use crate::scene_graph::{
    Cell, Doorway, GridSpec, OccupancyGrid, Relation, RelationLabel, Room, SceneGraph, SceneObject,
};
use crate::{NavNodeId, ObjectId, RoomId};
use serde_json::{Map, Value, json};

/// The `graph.format` string of an export.
pub const FORMAT: &str = "opg.graph";

/// Why a node-link document could not be read back into a graph.
#[derive(Debug, thiserror::Error)]
pub enum NodeLinkError {
    /// Not JSON.
    #[error("not JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A field is missing or has the wrong shape.
    #[error("{at}: {what}")]
    Field {
        /// Where (`"graph.grid"`, `"nodes[3]"`, `"edges[12]"`…).
        at: String,
        /// What is wrong.
        what: String,
    },
    /// The document decodes but breaks a rule of the graph format.
    #[error("invalid graph: {0}")]
    Invalid(#[from] InvalidGraph),
}

fn field(at: impl Into<String>, what: impl Into<String>) -> NodeLinkError {
    NodeLinkError::Field {
        at: at.into(),
        what: what.into(),
    }
}

fn exact(v: f32) -> Value {
    // Finite by validation; a non-finite value would become null and fail to load back.
    json!(f64::from(v))
}

fn exact_all(vs: &[f32]) -> Value {
    Value::Array(vs.iter().map(|&v| exact(v)).collect())
}

fn to_map<T: serde::Serialize>(v: &T) -> Map<String, Value> {
    match serde_json::to_value(v) {
        Ok(Value::Object(m)) => m,
        // The graph types are plain structs of numbers, strings and vectors.
        _ => Map::new(),
    }
}

/// Moves the record's own `id` to `id_key`, and sets the networkx node key and type.
fn node(mut m: Map<String, Value>, kind: &str, id_key: &str) -> Value {
    let id = m.remove("id").unwrap_or(Value::Null);
    let mut out = Map::new();
    out.insert("id".into(), json!(format!("{kind}:{id}")));
    out.insert("type".into(), json!(kind));
    out.insert(id_key.into(), id);
    out.extend(m);
    Value::Object(out)
}

fn label_name(l: RelationLabel) -> Value {
    serde_json::to_value(l).unwrap_or(Value::Null)
}

/// The node-link document of `graph` (call [`ObjectPathGraph::validate`] first to be sure it
/// loads back).
///
/// # Complexity
/// O(size of the graph).
pub fn to_node_link(graph: &ObjectPathGraph) -> Value {
    let s = &graph.scene;
    let p = &graph.path;
    let mut grid = to_map(&s.grid.spec);
    grid.insert(
        "cells".into(),
        Value::Array(
            s.grid
                .cells
                .iter()
                .map(|&c| json!(super::codec::cell_code(c)))
                .collect(),
        ),
    );
    grid.insert(
        "room_of_cell".into(),
        Value::Array(
            s.room_of_cell
                .iter()
                .map(|r| json!(r.map(|r| r.0)))
                .collect(),
        ),
    );
    let mut nodes = Vec::with_capacity(s.rooms.len() + s.objects.len() + p.nodes.len());
    for r in &s.rooms {
        let mut m = to_map(r);
        m.insert("label_score".into(), exact(r.label_score));
        nodes.push(node(m, "room", "room_id"));
    }
    for o in &s.objects {
        let mut m = to_map(o);
        m.insert("feature".into(), exact_all(&o.feature));
        m.insert("goal".into(), json!(p.goal_of(o.id).map(|n| n.0)));
        nodes.push(node(m, "object", "object_id"));
    }
    for n in &p.nodes {
        let mut m = to_map(n);
        let snapshot: Vec<Value> = n
            .snapshot
            .iter()
            .map(|k| {
                let mut km = to_map(k);
                km.insert("feature".into(), exact_all(&k.feature));
                km.insert("confidence".into(), exact(k.confidence));
                Value::Object(km)
            })
            .collect();
        m.insert("snapshot".into(), Value::Array(snapshot));
        nodes.push(node(m, "nav", "nav_id"));
    }
    let mut edges = Vec::new();
    for d in &s.doorways {
        edges.push(json!({
            "source": format!("room:{}", d.rooms[0]),
            "target": format!("room:{}", d.rooms[1]),
            "type": "door",
            "center_xy_m": d.center_xy_m,
            "width_m": d.width_m,
        }));
    }
    for r in &s.relations {
        edges.push(json!({
            "source": format!("object:{}", r.subject),
            "target": format!("object:{}", r.object),
            "type": "relation",
            "label": label_name(r.label),
            "phrase": r.label.phrase(),
            "confidence": exact(r.confidence),
        }));
    }
    for e in &p.edges {
        edges.push(json!({
            "source": format!("nav:{}", e.a),
            "target": format!("nav:{}", e.b),
            "type": "nav",
            "length_m": e.length_m,
        }));
    }
    for o in &s.objects {
        if o.supporters.is_empty()
            && let Some(r) = o.room
        {
            edges.push(json!({
                "source": format!("room:{r}"),
                "target": format!("object:{}", o.id),
                "type": "contains",
            }));
        }
        for (sup, kind) in &o.supporters {
            edges.push(json!({
                "source": format!("object:{}", o.id),
                "target": format!("object:{sup}"),
                "type": "supported_by",
                "kind": kind,
            }));
        }
        if let Some(g) = p.goal_of(o.id) {
            edges.push(json!({
                "source": format!("object:{}", o.id),
                "target": format!("nav:{g}"),
                "type": "goal",
            }));
        }
    }
    json!({
        "directed": false,
        "multigraph": true,
        "graph": {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "source": graph.meta.source,
            "mapper_config_json": graph.meta.mapper_config_json,
            "build_config_json": graph.meta.build_config_json,
            "feature_dim": s.feature_dim,
            "grid": grid,
        },
        "nodes": nodes,
        "edges": edges,
    })
}

/// The node-link document as compact JSON text with a final newline.
pub fn to_node_link_string(graph: &ObjectPathGraph) -> String {
    let mut s = to_node_link(graph).to_string();
    s.push('\n');
    s
}

fn get<'a>(m: &'a Map<String, Value>, at: &str, key: &str) -> Result<&'a Value, NodeLinkError> {
    m.get(key)
        .ok_or_else(|| field(at, format!("missing field {key:?}")))
}

fn as_obj<'a>(v: &'a Value, at: &str) -> Result<&'a Map<String, Value>, NodeLinkError> {
    v.as_object().ok_or_else(|| field(at, "expected an object"))
}

fn as_str<'a>(v: &'a Value, at: &str, key: &str) -> Result<&'a str, NodeLinkError> {
    v.as_str()
        .ok_or_else(|| field(at, format!("{key:?} must be a string")))
}

fn as_u32(v: &Value, at: &str, key: &str) -> Result<u32, NodeLinkError> {
    v.as_u64()
        .and_then(|v| u32::try_from(v).ok())
        .ok_or_else(|| field(at, format!("{key:?} must be an integer in 0..2^32")))
}

fn from_map<T: serde::de::DeserializeOwned>(
    m: Map<String, Value>,
    at: &str,
) -> Result<T, NodeLinkError> {
    serde_json::from_value(Value::Object(m)).map_err(|e| field(at, e.to_string()))
}

/// `"<kind>:<id>"` → id.
fn node_ref(v: &Value, at: &str, key: &str, kind: &str) -> Result<u32, NodeLinkError> {
    let s = as_str(v, at, key)?;
    s.strip_prefix(kind)
        .and_then(|r| r.strip_prefix(':'))
        .and_then(|r| r.parse().ok())
        .ok_or_else(|| {
            field(
                at,
                format!("{key:?} = {s:?} must name a {kind} node ({kind}:<id>)"),
            )
        })
}

/// Reads a node-link document made by [`to_node_link`] back into a graph, validated.
///
/// Errors name the field (`graph.grid.cells[12]`, `nodes[3]`, `edges[7]`) and what is wrong.
pub fn from_node_link(doc: &Value) -> Result<ObjectPathGraph, NodeLinkError> {
    let top = as_obj(doc, "document")?;
    let g = as_obj(get(top, "document", "graph")?, "graph")?;
    let format = as_str(get(g, "graph", "format")?, "graph", "format")?;
    if format != FORMAT {
        return Err(field(
            "graph.format",
            format!("is {format:?}, expected {FORMAT:?} (not an opg graph export)"),
        ));
    }
    let version = as_u32(get(g, "graph", "version")?, "graph", "version")?;
    if !super::SUPPORTED_VERSIONS.contains(&version) {
        return Err(field(
            "graph.version",
            format!(
                "is {version}; this build reads {} to {}{}",
                super::SUPPORTED_VERSIONS.start(),
                super::SUPPORTED_VERSIONS.end(),
                if version > *super::SUPPORTED_VERSIONS.end() {
                    " (written by a newer opg; upgrade opg)"
                } else {
                    ""
                }
            ),
        ));
    }
    let text = |key: &str| -> Result<String, NodeLinkError> {
        Ok(as_str(get(g, "graph", key)?, "graph", key)?.to_string())
    };
    let meta = GraphMeta {
        source: text("source")?,
        mapper_config_json: text("mapper_config_json")?,
        build_config_json: text("build_config_json")?,
    };
    let feature_dim = as_u32(get(g, "graph", "feature_dim")?, "graph", "feature_dim")?;

    let grid = as_obj(get(g, "graph", "grid")?, "graph.grid")?;
    let mut spec_map = grid.clone();
    spec_map.remove("cells");
    spec_map.remove("room_of_cell");
    let spec: GridSpec = from_map(spec_map, "graph.grid")?;
    let cells_v = get(grid, "graph.grid", "cells")?
        .as_array()
        .ok_or_else(|| field("graph.grid.cells", "expected an array"))?;
    let mut cells = Vec::with_capacity(cells_v.len());
    for (i, c) in cells_v.iter().enumerate() {
        cells.push(match c.as_u64() {
            Some(0) => Cell::Unknown,
            Some(1) => Cell::Free,
            Some(2) => Cell::Occupied,
            _ => {
                return Err(field(
                    format!("graph.grid.cells[{i}]"),
                    format!("{c} is not a cell code (0 unknown, 1 free, 2 occupied)"),
                ));
            }
        });
    }
    let roc_v = get(grid, "graph.grid", "room_of_cell")?
        .as_array()
        .ok_or_else(|| field("graph.grid.room_of_cell", "expected an array"))?;
    let mut room_of_cell = Vec::with_capacity(roc_v.len());
    for (i, r) in roc_v.iter().enumerate() {
        room_of_cell.push(match r {
            Value::Null => None,
            v => Some(RoomId(as_u32(
                v,
                &format!("graph.grid.room_of_cell[{i}]"),
                "room",
            )?)),
        });
    }

    let mut rooms: Vec<Room> = Vec::new();
    let mut objects: Vec<SceneObject> = Vec::new();
    let mut goals: Vec<Option<NavNodeId>> = Vec::new();
    let mut nodes: Vec<NavNode> = Vec::new();
    let nodes_v = get(top, "document", "nodes")?
        .as_array()
        .ok_or_else(|| field("nodes", "expected an array"))?;
    for (i, n) in nodes_v.iter().enumerate() {
        let at = format!("nodes[{i}]");
        let mut m = as_obj(n, &at)?.clone();
        let kind = as_str(get(&m, &at, "type")?, &at, "type")?.to_string();
        m.remove("type");
        m.remove("id");
        let mut rename = |key: &str| -> Result<(), NodeLinkError> {
            let id = m
                .remove(key)
                .ok_or_else(|| field(&at, format!("missing field {key:?}")))?;
            m.insert("id".into(), id);
            Ok(())
        };
        match kind.as_str() {
            "room" => {
                rename("room_id")?;
                rooms.push(from_map(m, &at)?);
            }
            "object" => {
                rename("object_id")?;
                let goal = match m.remove("goal") {
                    None | Some(Value::Null) => None,
                    Some(v) => Some(NavNodeId(as_u32(&v, &at, "goal")?)),
                };
                goals.push(goal);
                objects.push(from_map(m, &at)?);
            }
            "nav" => {
                rename("nav_id")?;
                nodes.push(from_map(m, &at)?);
            }
            other => {
                return Err(field(
                    at,
                    format!("type {other:?} is not a node type (room, object, nav)"),
                ));
            }
        }
    }

    let mut doorways = Vec::new();
    let mut relations = Vec::new();
    let mut edges = Vec::new();
    let edges_v = get(top, "document", "edges")?.as_array().ok_or_else(|| {
        field(
            "edges",
            "expected an array (networkx ≥ 3.4: edges=\"edges\")",
        )
    })?;
    for (i, e) in edges_v.iter().enumerate() {
        let at = format!("edges[{i}]");
        let m = as_obj(e, &at)?;
        let kind = as_str(get(m, &at, "type")?, &at, "type")?;
        let src = get(m, &at, "source")?;
        let tgt = get(m, &at, "target")?;
        let num = |key: &str| -> Result<f64, NodeLinkError> {
            get(m, &at, key)?
                .as_f64()
                .ok_or_else(|| field(&at, format!("{key:?} must be a number")))
        };
        match kind {
            "door" => {
                let c = get(m, &at, "center_xy_m")?;
                let center_xy_m: [f64; 2] = serde_json::from_value(c.clone())
                    .map_err(|e| field(&at, format!("center_xy_m: {e}")))?;
                doorways.push(Doorway {
                    rooms: [
                        RoomId(node_ref(src, &at, "source", "room")?),
                        RoomId(node_ref(tgt, &at, "target", "room")?),
                    ],
                    center_xy_m,
                    width_m: num("width_m")?,
                });
            }
            "relation" => {
                let label: RelationLabel = serde_json::from_value(get(m, &at, "label")?.clone())
                    .map_err(|e| field(&at, format!("label: {e}")))?;
                relations.push(Relation {
                    subject: ObjectId(node_ref(src, &at, "source", "object")?),
                    object: ObjectId(node_ref(tgt, &at, "target", "object")?),
                    label,
                    confidence: num("confidence")? as f32,
                });
            }
            "nav" => edges.push(NavEdge {
                a: NavNodeId(node_ref(src, &at, "source", "nav")?),
                b: NavNodeId(node_ref(tgt, &at, "target", "nav")?),
                length_m: num("length_m")?,
            }),
            // Derived from node attributes; kept in the export for graph users only.
            "contains" | "supported_by" | "goal" => {}
            other => {
                return Err(field(
                    at,
                    format!(
                        "type {other:?} is not an edge type (door, relation, nav, contains, supported_by, goal)"
                    ),
                ));
            }
        }
    }
    let graph = ObjectPathGraph {
        meta,
        scene: SceneGraph {
            grid: OccupancyGrid { spec, cells },
            room_of_cell,
            rooms,
            doorways,
            objects,
            relations,
            feature_dim,
        },
        path: PathGraph {
            nodes,
            edges,
            object_goals: goals,
        },
    };
    graph.validate()?;
    Ok(graph)
}

/// [`from_node_link`] of JSON text.
pub fn from_node_link_str(text: &str) -> Result<ObjectPathGraph, NodeLinkError> {
    from_node_link(&serde_json::from_str(text)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_round_trips_and_names_bad_fields() {
        let g = super::super::example_graph();
        let text = to_node_link_string(&g);
        assert_eq!(from_node_link_str(&text).unwrap(), g);
        let mut doc: Value = serde_json::from_str(&text).unwrap();
        doc["graph"]["grid"]["cells"][5] = json!(7);
        let e = from_node_link(&doc).unwrap_err();
        assert!(e.to_string().contains("graph.grid.cells[5]"), "{e}");
        let mut doc: Value = serde_json::from_str(&text).unwrap();
        doc["graph"]["version"] = json!(FORMAT_VERSION + 1);
        let e = from_node_link(&doc).unwrap_err();
        assert!(e.to_string().contains("newer opg"), "{e}");
        let mut doc: Value = serde_json::from_str(&text).unwrap();
        doc["edges"][0]["source"] = json!("object:0");
        let e = from_node_link(&doc).unwrap_err();
        assert!(e.to_string().contains("must name a room node"), "{e}");
    }

    #[test]
    fn f32_values_are_written_exactly() {
        let mut g = super::super::example_graph();
        g.scene.objects[0].feature[0] = 0.1;
        g.scene.objects[0].feature[1] = f32::from_bits(1);
        g.scene.relations[0].confidence = 0.3;
        let back = from_node_link_str(&to_node_link_string(&g)).unwrap();
        assert_eq!(back, g);
        assert_eq!(back.scene.objects[0].feature[1].to_bits(), 1);
    }
}
