//! GraphML and DOT exports of a graph (design.md §7), for graph tools (networkx
//! `read_graphml`, yEd, Gephi, Graphviz). They hold the same nodes and edges as the node-link
//! JSON ([`super::node_link`]) with scalar attributes only (no features, snapshots or grid):
//! the JSON is the lossless export.
//!
//! Nodes are `room:<id>`, `object:<id>`, `nav:<id>`; edges are `door`, `relation`, `nav`,
//! `contains`, `supported_by` and `goal`, as in the JSON. Output is deterministic.

use super::ObjectPathGraph;
use crate::scene_graph::ObjectRole;
use std::fmt::Write as _;

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 forbids most control characters, even escaped.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

fn dot_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' | '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

fn role_name(r: ObjectRole) -> &'static str {
    match r {
        ObjectRole::Supporter => "supporter",
        ObjectRole::Regular => "regular",
    }
}

/// An attribute value of a node or edge.
enum Attr {
    S(String),
    F(f64),
    I(i64),
}

struct Item {
    id_or_ends: (String, Option<String>),
    attrs: Vec<(&'static str, Attr)>,
}

/// The nodes and edges with their scalar attributes, in the node-link order.
fn items(g: &ObjectPathGraph) -> (Vec<Item>, Vec<Item>) {
    use Attr::{F, I, S};
    let s = &g.scene;
    let p = &g.path;
    let mut nodes = Vec::new();
    for r in &s.rooms {
        nodes.push(Item {
            id_or_ends: (format!("room:{}", r.id), None),
            attrs: vec![
                ("type", S("room".into())),
                ("label", S(r.label.clone())),
                ("x", F(r.centroid_xy_m[0])),
                ("y", F(r.centroid_xy_m[1])),
                ("area_m2", F(r.area_m2)),
            ],
        });
    }
    for o in &s.objects {
        let mut attrs = vec![
            ("type", S("object".into())),
            ("label", S(o.label.clone())),
            ("caption", S(o.caption.clone())),
            ("role", S(role_name(o.role).into())),
            ("x", F(o.centroid[0])),
            ("y", F(o.centroid[1])),
            ("z", F(o.centroid[2])),
            ("volume_m3", F(o.volume_m3)),
        ];
        if let Some(r) = o.room {
            attrs.push(("room", I(i64::from(r.0))));
        }
        nodes.push(Item {
            id_or_ends: (format!("object:{}", o.id), None),
            attrs,
        });
    }
    for n in &p.nodes {
        let mut attrs = vec![
            ("type", S("nav".into())),
            ("label", S(format!("{} {}", n.kind.name(), n.id))),
            ("kind", S(n.kind.name().into())),
            ("x", F(n.position_xy_m[0])),
            ("y", F(n.position_xy_m[1])),
            ("snapshot_size", I(n.snapshot.len() as i64)),
        ];
        if let Some(r) = n.room {
            attrs.push(("room", I(i64::from(r.0))));
        }
        nodes.push(Item {
            id_or_ends: (format!("nav:{}", n.id), None),
            attrs,
        });
    }
    let mut edges = Vec::new();
    let mut edge = |a: String, b: String, attrs| {
        edges.push(Item {
            id_or_ends: (a, Some(b)),
            attrs,
        })
    };
    for d in &s.doorways {
        edge(
            format!("room:{}", d.rooms[0]),
            format!("room:{}", d.rooms[1]),
            vec![("type", S("door".into())), ("width_m", F(d.width_m))],
        );
    }
    for r in &s.relations {
        edge(
            format!("object:{}", r.subject),
            format!("object:{}", r.object),
            vec![
                ("type", S("relation".into())),
                ("label", S(r.label.phrase().into())),
                ("confidence", F(f64::from(r.confidence))),
            ],
        );
    }
    for e in &p.edges {
        edge(
            format!("nav:{}", e.a),
            format!("nav:{}", e.b),
            vec![("type", S("nav".into())), ("length_m", F(e.length_m))],
        );
    }
    for o in &s.objects {
        if o.supporters.is_empty()
            && let Some(r) = o.room
        {
            edge(
                format!("room:{r}"),
                format!("object:{}", o.id),
                vec![("type", S("contains".into()))],
            );
        }
        for (sup, kind) in &o.supporters {
            let kind = serde_json::to_value(kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default();
            edge(
                format!("object:{}", o.id),
                format!("object:{sup}"),
                vec![("type", S("supported_by".into())), ("label", S(kind))],
            );
        }
        if let Some(goal) = p.goal_of(o.id) {
            edge(
                format!("object:{}", o.id),
                format!("nav:{goal}"),
                vec![("type", S("goal".into()))],
            );
        }
    }
    (nodes, edges)
}

/// The GraphML document (undirected; keys declared with their types).
pub fn to_graphml(g: &ObjectPathGraph) -> String {
    let (nodes, edges) = items(g);
    let mut out = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<graphml xmlns=\"http://graphml.graphdrawing.org/xmlns\" xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:schemaLocation=\"http://graphml.graphdrawing.org/xmlns http://graphml.graphdrawing.org/xmlns/1.0/graphml.xsd\">\n",
    );
    // Keys: every attribute name, per domain, with the type of its first use.
    for (domain, list) in [("node", &nodes), ("edge", &edges)] {
        let mut seen: Vec<&str> = Vec::new();
        for item in list.iter() {
            for (name, v) in &item.attrs {
                if seen.contains(name) {
                    continue;
                }
                seen.push(name);
                let ty = match v {
                    Attr::S(_) => "string",
                    Attr::F(_) => "double",
                    Attr::I(_) => "long",
                };
                let _ = writeln!(
                    out,
                    "  <key id=\"{domain}_{name}\" for=\"{domain}\" attr.name=\"{name}\" attr.type=\"{ty}\"/>"
                );
            }
        }
    }
    out.push_str("  <graph id=\"opg\" edgedefault=\"undirected\">\n");
    let data = |out: &mut String, domain: &str, attrs: &[(&str, Attr)]| {
        for (name, v) in attrs {
            let v = match v {
                Attr::S(s) => xml_escape(s),
                Attr::F(f) => format!("{f:?}"),
                Attr::I(i) => i.to_string(),
            };
            let _ = writeln!(out, "      <data key=\"{domain}_{name}\">{v}</data>");
        }
    };
    for n in &nodes {
        let _ = writeln!(out, "    <node id=\"{}\">", xml_escape(&n.id_or_ends.0));
        data(&mut out, "node", &n.attrs);
        out.push_str("    </node>\n");
    }
    for e in &edges {
        let _ = writeln!(
            out,
            "    <edge source=\"{}\" target=\"{}\">",
            xml_escape(&e.id_or_ends.0),
            xml_escape(e.id_or_ends.1.as_deref().unwrap_or_default())
        );
        data(&mut out, "edge", &e.attrs);
        out.push_str("    </edge>\n");
    }
    out.push_str("  </graph>\n</graphml>\n");
    out
}

/// The DOT document (an undirected `graph`, positions pinned in metres for `neato -n`;
/// rooms are boxes, supporters double circles, regular objects ellipses, nav nodes points).
pub fn to_dot(g: &ObjectPathGraph) -> String {
    let (nodes, edges) = items(g);
    let mut out = String::from(
        "graph opg {\n  graph [layout=neato, overlap=true, splines=false];\n  node [fontname=\"DejaVu Sans\", fontsize=10];\n",
    );
    let attr_list = |attrs: &[(&str, Attr)], extra: Vec<String>| -> String {
        let mut parts = extra;
        let mut xy = (None, None);
        for (name, v) in attrs {
            match (name, v) {
                (&"x", Attr::F(f)) => xy.0 = Some(*f),
                (&"y", Attr::F(f)) => xy.1 = Some(*f),
                _ => {}
            }
            let v = match v {
                Attr::S(s) => format!("\"{}\"", dot_escape(s)),
                Attr::F(f) => format!("{f:?}"),
                Attr::I(i) => i.to_string(),
            };
            // `type` is not a Graphviz attribute; Graphviz keeps unknown ones as data.
            parts.push(format!("{name}={v}"));
        }
        if let (Some(x), Some(y)) = xy {
            parts.push(format!("pos=\"{x:.3},{y:.3}!\""));
        }
        parts.join(", ")
    };
    for n in &nodes {
        let ty = n
            .attrs
            .iter()
            .find_map(|(k, v)| match (k, v) {
                (&"type", Attr::S(s)) => Some(s.as_str()),
                _ => None,
            })
            .unwrap_or_default();
        let supporter = n
            .attrs
            .iter()
            .any(|(k, v)| *k == "role" && matches!(v, Attr::S(s) if s == "supporter"));
        let shape = match ty {
            "room" => "box",
            "nav" => "point",
            _ if supporter => "doublecircle",
            _ => "ellipse",
        };
        let _ = writeln!(
            out,
            "  \"{}\" [{}];",
            dot_escape(&n.id_or_ends.0),
            attr_list(&n.attrs, vec![format!("shape={shape}")])
        );
    }
    for e in &edges {
        let _ = writeln!(
            out,
            "  \"{}\" -- \"{}\" [{}];",
            dot_escape(&e.id_or_ends.0),
            dot_escape(e.id_or_ends.1.as_deref().unwrap_or_default()),
            attr_list(&e.attrs, Vec::new())
        );
    }
    out.push_str("}\n");
    out
}

/// An export format of `opg export`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// networkx node-link JSON, lossless ([`super::node_link`]).
    Json,
    /// GraphML ([`to_graphml`]).
    Graphml,
    /// Graphviz DOT ([`to_dot`]).
    Dot,
}

/// The document of `graph` in `format`.
pub fn export(graph: &ObjectPathGraph, format: ExportFormat) -> String {
    match format {
        ExportFormat::Json => super::node_link::to_node_link_string(graph),
        ExportFormat::Graphml => to_graphml(graph),
        ExportFormat::Dot => to_dot(graph),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graphml_and_dot_hold_every_node_and_edge() {
        let mut g = super::super::example_graph();
        g.scene.objects[1].caption = "a <red> \"mug\" & more".into();
        let xml = to_graphml(&g);
        let n = g.scene.rooms.len() + g.scene.objects.len() + g.path.nodes.len();
        assert_eq!(xml.matches("<node id=").count(), n);
        assert!(xml.contains("a &lt;red&gt; &quot;mug&quot; &amp; more"));
        assert!(xml.contains("<edge source=\"nav:0\" target=\"nav:1\">"));
        let dot = to_dot(&g);
        assert!(dot.starts_with("graph opg {"));
        assert_eq!(dot.matches(" -- ").count(), xml.matches("<edge ").count());
        assert!(dot.contains(r#"caption="a <red> \"mug\" & more""#), "{dot}");
        assert!(dot.contains("\"room:0\" [shape=box"));
    }
}
