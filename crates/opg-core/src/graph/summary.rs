//! What `opg inspect` reports about a graph: counts by label and kind, connected components,
//! feature dimension and file version.

use super::ObjectPathGraph;
use crate::path_graph::NavNodeKind;
use crate::path_graph::connected_components;
use crate::scene_graph::{Cell, ObjectRole, RelationLabel};
use serde::Serialize;
use std::collections::BTreeMap;

/// The grid's size and cell counts.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GridSummary {
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Cell edge (m).
    pub resolution_m: f64,
    /// Free cells.
    pub free: usize,
    /// Occupied cells.
    pub occupied: usize,
    /// Unknown cells.
    pub unknown: usize,
}

/// Counts of a graph (`opg inspect --json`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GraphSummary {
    /// The file's format version (the version this build writes for a graph in memory).
    pub file_version: u32,
    /// Where the graph came from.
    pub source: String,
    /// The feature dimension.
    pub feature_dim: u32,
    /// The occupancy grid.
    pub grid: GridSummary,
    /// Rooms.
    pub rooms: usize,
    /// Rooms per label (`""` for unlabelled).
    pub rooms_by_label: BTreeMap<String, usize>,
    /// Doorways (room–room door edges).
    pub doorways: usize,
    /// Objects (supporters and regular objects).
    pub objects: usize,
    /// Supporters.
    pub supporters: usize,
    /// Supporters per label.
    pub supporters_by_label: BTreeMap<String, usize>,
    /// Regular objects.
    pub regular_objects: usize,
    /// Regular objects per label.
    pub regular_objects_by_label: BTreeMap<String, usize>,
    /// Relations.
    pub relations: usize,
    /// Relations per label (every label, 0 included).
    pub relations_by_label: BTreeMap<String, usize>,
    /// Navigation nodes.
    pub nav_nodes: usize,
    /// Navigation nodes per kind (every kind, 0 included).
    pub nav_nodes_by_kind: BTreeMap<String, usize>,
    /// Navigation edges.
    pub edges: usize,
    /// Sum of the edge lengths (m).
    pub edge_length_m: f64,
    /// Connected components of the navigation graph.
    pub components: usize,
    /// Their sizes (nodes), largest first.
    pub component_sizes: Vec<usize>,
    /// Snapshot keypoints over all nodes.
    pub snapshot_keypoints: usize,
    /// Objects without a goal node.
    pub objects_without_goal: usize,
}

/// Counts `graph`; `file_version` is the version of the file it was read from.
///
/// # Complexity
/// O(cells + objects + nodes + edges).
pub fn summarize(graph: &ObjectPathGraph, file_version: u32) -> GraphSummary {
    let s = &graph.scene;
    let p = &graph.path;
    let count = |it: &mut dyn Iterator<Item = String>| {
        let mut m = BTreeMap::new();
        for k in it {
            *m.entry(k).or_insert(0) += 1;
        }
        m
    };
    let by_role = |role| {
        count(
            &mut s
                .objects
                .iter()
                .filter(move |o| o.role == role)
                .map(|o| o.label.clone()),
        )
    };
    let mut relations_by_label: BTreeMap<String, usize> = [
        RelationLabel::OnTopOf,
        RelationLabel::Inside,
        RelationLabel::Under,
        RelationLabel::NextTo,
    ]
    .iter()
    .map(|l| (l.phrase().to_string(), 0))
    .collect();
    for r in &s.relations {
        *relations_by_label
            .entry(r.label.phrase().into())
            .or_insert(0) += 1;
    }
    let mut nav_nodes_by_kind: BTreeMap<String, usize> = NavNodeKind::ALL
        .iter()
        .map(|&k| (k.name().to_string(), 0))
        .collect();
    for n in &p.nodes {
        *nav_nodes_by_kind.entry(n.kind.name().into()).or_insert(0) += 1;
    }
    let components = connected_components(p);
    let mut component_sizes = components.sizes.clone();
    component_sizes.sort_by(|a, b| b.cmp(a));
    let supporters = s
        .objects
        .iter()
        .filter(|o| o.role == ObjectRole::Supporter)
        .count();
    GraphSummary {
        file_version,
        source: graph.meta.source.clone(),
        feature_dim: s.feature_dim,
        grid: GridSummary {
            width: s.grid.spec.width,
            height: s.grid.spec.height,
            resolution_m: s.grid.spec.resolution_m,
            free: s.grid.count(Cell::Free),
            occupied: s.grid.count(Cell::Occupied),
            unknown: s.grid.count(Cell::Unknown),
        },
        rooms: s.rooms.len(),
        rooms_by_label: count(&mut s.rooms.iter().map(|r| r.label.clone())),
        doorways: s.doorways.len(),
        objects: s.objects.len(),
        supporters,
        supporters_by_label: by_role(ObjectRole::Supporter),
        regular_objects: s.objects.len() - supporters,
        regular_objects_by_label: by_role(ObjectRole::Regular),
        relations: s.relations.len(),
        relations_by_label,
        nav_nodes: p.nodes.len(),
        nav_nodes_by_kind,
        edges: p.edges.len(),
        edge_length_m: p.edges.iter().map(|e| e.length_m).sum(),
        components: components.count(),
        component_sizes,
        snapshot_keypoints: p.nodes.iter().map(|n| n.snapshot.len()).sum(),
        objects_without_goal: p.object_goals.iter().filter(|g| g.is_none()).count(),
    }
}

fn list(m: &BTreeMap<String, usize>) -> String {
    if m.is_empty() {
        return "—".into();
    }
    m.iter()
        .map(|(k, v)| {
            let k = if k.is_empty() { "(unlabelled)" } else { k };
            format!("{k} {v}")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl GraphSummary {
    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let g = &self.grid;
        let mut s = String::new();
        s.push_str(&format!(
            "graph file version {}, source {:?}, feature dimension {}\n",
            self.file_version, self.source, self.feature_dim
        ));
        s.push_str(&format!(
            "grid: {} × {} cells at {} m ({} free, {} occupied, {} unknown)\n",
            g.width, g.height, g.resolution_m, g.free, g.occupied, g.unknown
        ));
        s.push_str(&format!(
            "rooms: {} ({}); doorways: {}\n",
            self.rooms,
            list(&self.rooms_by_label),
            self.doorways
        ));
        s.push_str(&format!(
            "supporters: {} ({})\n",
            self.supporters,
            list(&self.supporters_by_label)
        ));
        s.push_str(&format!(
            "regular objects: {} ({})\n",
            self.regular_objects,
            list(&self.regular_objects_by_label)
        ));
        s.push_str(&format!(
            "relations: {} ({})\n",
            self.relations,
            list(&self.relations_by_label)
        ));
        s.push_str(&format!(
            "nav nodes: {} ({}); {} snapshot keypoints\n",
            self.nav_nodes,
            list(&self.nav_nodes_by_kind),
            self.snapshot_keypoints
        ));
        s.push_str(&format!(
            "edges: {} ({:.1} m); connected components: {}{}\n",
            self.edges,
            self.edge_length_m,
            self.components,
            if self.components > 1 {
                format!(" (sizes {:?})", self.component_sizes)
            } else {
                String::new()
            }
        ));
        if self.objects_without_goal > 0 {
            s.push_str(&format!(
                "objects without a goal node: {}\n",
                self.objects_without_goal
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_summary() {
        let g = super::super::example_graph();
        let s = summarize(&g, 1);
        assert_eq!(s.rooms, 2);
        assert_eq!(s.rooms_by_label["kitchen"], 1);
        assert_eq!((s.supporters, s.regular_objects), (4, 4));
        assert_eq!(s.regular_objects_by_label["book"], 2);
        assert_eq!(s.relations_by_label["on top of"], 2);
        assert_eq!(s.relations_by_label["under"], 0);
        assert_eq!(s.nav_nodes_by_kind["bridge"], 1);
        assert_eq!((s.nav_nodes, s.edges, s.components), (7, 8, 1));
        assert_eq!(s.feature_dim, 8);
        let text = s.to_text();
        assert!(text.contains("connected components: 1"), "{text}");
        assert!(text.contains("book 2"), "{text}");
    }
}
