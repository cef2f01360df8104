//! What `opg localize` reports: the retrieved nodes with their kind, room, position, score,
//! heading and verified offset, as JSON (serde) or as a table ([`LocalizeReport::to_text`]).

use crate::{GraphLocalizer, NodeMatch};
use opg_core::graph::ObjectPathGraph;
use opg_core::path_graph::NavNodeKind;
use serde::Serialize;
use std::fmt::Write as _;

/// A localisation answer for a person or a script.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocalizeReport {
    /// The graph, as the caller names it (a path).
    pub graph: String,
    /// The observation, as the caller names it.
    pub observation: String,
    /// Keypoints in the observation.
    pub keypoints: usize,
    /// Nodes that have a snapshot (the others cannot be told apart by their view).
    pub nodes_indexed: usize,
    /// Nodes left out for an empty snapshot.
    #[serde(skip)]
    pub nodes_skipped: usize,
    /// The nodes found, best first.
    pub matches: Vec<LocalizedNode>,
    /// Building the node descriptors (ms, measured by the caller).
    pub index_ms: f64,
    /// Answering the query (ms, measured by the caller).
    pub query_ms: f64,
}

/// One retrieved node.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocalizedNode {
    /// 1 for the best.
    pub rank: usize,
    /// The node id.
    pub node: u32,
    /// Its kind.
    pub kind: NavNodeKind,
    /// Its room's label.
    pub room: Option<String>,
    /// Its position (m, graph frame).
    pub position_xy_m: [f64; 2],
    /// Descriptor cosine at the best shift.
    pub score: f32,
    /// The robot's heading in the graph frame (rad).
    pub heading_rad: f64,
    /// The same in degrees.
    pub heading_deg: f64,
    /// The robot's estimated offset from the node (m, graph frame), when verification placed
    /// it.
    pub offset_xy_m: Option<[f64; 2]>,
    /// Detections paired with this node's snapshot (the node that placed the robot).
    pub inliers: usize,
}

impl LocalizeReport {
    /// The report of `found` (what `localizer.localize` answered on `graph`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        graph: &ObjectPathGraph,
        localizer: &GraphLocalizer,
        found: &[NodeMatch],
        graph_name: &str,
        observation_name: &str,
        keypoints: usize,
        index_ms: f64,
        query_ms: f64,
    ) -> LocalizeReport {
        let matches = found
            .iter()
            .enumerate()
            .filter_map(|(i, m)| {
                let n = graph.path.nodes.get(m.node.index())?;
                Some(LocalizedNode {
                    rank: i + 1,
                    node: m.node.0,
                    kind: n.kind,
                    room: n
                        .room
                        .and_then(|r| graph.scene.rooms.get(r.index()))
                        .map(|r| r.label.clone()),
                    position_xy_m: n.position_xy_m,
                    score: m.score,
                    heading_rad: m.heading_rad,
                    heading_deg: m.heading_rad.to_degrees(),
                    offset_xy_m: m.offset_xy_m,
                    inliers: m.inliers,
                })
            })
            .collect();
        LocalizeReport {
            graph: graph_name.into(),
            observation: observation_name.into(),
            keypoints,
            nodes_indexed: localizer.len(),
            nodes_skipped: localizer.skipped(),
            matches,
            index_ms,
            query_ms,
        }
    }

    /// The table `opg localize` prints.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} keypoints against {} nodes with a view ({} without); index {:.1} ms, query {:.2} ms",
            self.keypoints, self.nodes_indexed, self.nodes_skipped, self.index_ms, self.query_ms
        );
        let _ = writeln!(
            s,
            "{:>4} {:>6} {:<11} {:<14} {:>16} {:>7} {:>9} {:>16}",
            "rank", "node", "kind", "room", "position (m)", "score", "heading", "offset (m)"
        );
        for m in &self.matches {
            let _ = writeln!(
                s,
                "{:>4} {:>6} {:<11} {:<14} {:>16} {:>7.3} {:>8.1}° {:>16}",
                m.rank,
                m.node,
                m.kind.name(),
                m.room.as_deref().unwrap_or("-"),
                format!("({:.2}, {:.2})", m.position_xy_m[0], m.position_xy_m[1]),
                m.score,
                m.heading_deg,
                m.offset_xy_m
                    .map_or("-".into(), |o| format!("({:+.2}, {:+.2})", o[0], o[1]))
            );
        }
        s
    }
}
