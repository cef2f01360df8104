//! The traversability navigation graph `G_P` (paper §III-C, design.md §4.3): sparse navigation
//! nodes with panoramic snapshots, joined by collision-free straight edges.
//!
//! This module holds the data (what the graph file stores); the construction is in
//! [`build`] ([`build_path_graph`]), its settings in [`config`], the grid layers it works on in
//! [`traversability`] and [`raster`], and what a place sees in [`visibility`].

pub mod build;
pub mod config;
pub mod raster;
pub mod traversability;
pub mod visibility;

#[cfg(test)]
mod tests;

pub use build::{PathGraphStats, build_path_graph, build_path_graph_with_stats};
pub use config::{PathGraphConfig, PathGraphError};
pub use traversability::{FloorBox, Passages, Traversability};
pub use visibility::{ObjectIndex, snapshot, view_similarity};

use crate::observation::Keypoint;
use crate::{NavNodeId, ObjectId, RoomId};
use serde::{Deserialize, Serialize};

/// Why a navigation node exists (paper §III-C, design.md §4.3 steps 1–3 and 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NavNodeKind {
    /// On the trajectory, where the view similarity to the last node dropped.
    Trajectory,
    /// At a doorway.
    Doorway,
    /// The mean of a group of free-space samples the trajectory missed.
    FreeSpace,
    /// Inserted along a free-space path to join disconnected components (or, by the
    /// construction's route-shortening step, at the bends of a free-space path the graph's
    /// route was much longer than).
    Bridge,
    /// Beside an object no other node saw from within reach (beyond the paper: its goal node,
    /// where a robot that stops there can reach the object; `PathGraphConfig::approach_radius_m`).
    Approach,
}

impl NavNodeKind {
    /// Every kind, in the order of the graph file's kind codes (0 trajectory … 4 approach;
    /// docs/graph-format.md): for tables and legends that list each kind.
    pub const ALL: [NavNodeKind; 5] = [
        NavNodeKind::Trajectory,
        NavNodeKind::Doorway,
        NavNodeKind::FreeSpace,
        NavNodeKind::Bridge,
        NavNodeKind::Approach,
    ];

    /// The snake_case name (as in JSON and the exports).
    pub fn name(self) -> &'static str {
        match self {
            NavNodeKind::Trajectory => "trajectory",
            NavNodeKind::Doorway => "doorway",
            NavNodeKind::FreeSpace => "free_space",
            NavNodeKind::Bridge => "bridge",
            NavNodeKind::Approach => "approach",
        }
    }
}

/// A navigation node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavNode {
    /// Dense id, 0.. (its position in [`PathGraph::nodes`]).
    pub id: NavNodeId,
    /// Why it exists.
    pub kind: NavNodeKind,
    /// Position (m, world xy).
    pub position_xy_m: [f64; 2],
    /// The room it lies in.
    pub room: Option<RoomId>,
    /// Its panoramic snapshot: the distinctive objects visible from it, bearings in the
    /// **world** frame (rad), ranges (m), labels and features (design.md §4.3 step 6).
    pub snapshot: Vec<Keypoint>,
}

/// An undirected edge whose straight segment is collision-free with the robot's clearance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavEdge {
    /// One end (the lower id).
    pub a: NavNodeId,
    /// The other end.
    pub b: NavNodeId,
    /// Euclidean length (m).
    pub length_m: f64,
}

/// The navigation graph's data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PathGraph {
    /// Nodes, ids dense from 0.
    pub nodes: Vec<NavNode>,
    /// Edges, sorted by `(a, b)`, `a < b`, no duplicates.
    pub edges: Vec<NavEdge>,
    /// Per object (indexed by `ObjectId`), its goal node: the closest node that sees it.
    pub object_goals: Vec<Option<NavNodeId>>,
}

impl PathGraph {
    /// The goal node of `object`, if it has one.
    pub fn goal_of(&self, object: ObjectId) -> Option<NavNodeId> {
        self.object_goals.get(object.index()).copied().flatten()
    }

    /// The connected components: per node (indexed by id), its component's label, labels
    /// dense from 0 in order of each component's lowest node id. Edges naming a node that does
    /// not exist are ignored.
    ///
    /// # Complexity
    /// O(nodes + edges · α(nodes)) (union–find).
    pub fn component_labels(&self) -> Vec<usize> {
        build::components(self.nodes.len(), &self.edges)
    }

    /// The number of connected components (0 for an empty graph).
    pub fn component_count(&self) -> usize {
        self.component_labels()
            .into_iter()
            .max()
            .map_or(0, |m| m + 1)
    }
}

/// Connected-component labels of a graph's nodes.
#[derive(Clone, Debug, PartialEq)]
pub struct Components {
    /// Per node, its component: components are numbered 0.. in the order of their smallest
    /// node id.
    pub label: Vec<u32>,
    /// Nodes per component.
    pub sizes: Vec<usize>,
}

impl Components {
    /// Number of components.
    pub fn count(&self) -> usize {
        self.sizes.len()
    }
}

/// The connected components of `graph`; edges with an end out of range are ignored.
///
/// # Complexity
/// O((nodes + edges) · α(nodes)) (union–find).
pub fn connected_components(graph: &PathGraph) -> Components {
    let n = graph.nodes.len();
    let mut uf = petgraph::unionfind::UnionFind::<u32>::new(n);
    for e in &graph.edges {
        if e.a.index() < n && e.b.index() < n {
            uf.union(e.a.0, e.b.0);
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut root_label = vec![u32::MAX; n];
    let mut sizes = Vec::new();
    for (i, l) in label.iter_mut().enumerate() {
        let root = uf.find_mut(i as u32) as usize;
        if root_label[root] == u32::MAX {
            root_label[root] = sizes.len() as u32;
            sizes.push(0);
        }
        *l = root_label[root];
        sizes[*l as usize] += 1;
    }
    Components { label, sizes }
}
