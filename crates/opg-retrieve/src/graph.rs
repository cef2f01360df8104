//! Node localisation over a navigation graph (paper §III-D.2): the descriptors of a
//! [`PathGraph`]'s node snapshots, built at load time, and queries answered in `NavNodeId`s.
//!
//! Descriptors are not stored in the graph file: they follow deterministically from the node
//! snapshots (which are stored) and the [`DescriptorConfig`], and building them for 10⁴ nodes
//! takes milliseconds (`opg bench`), so a stored copy would only add a way for the two to
//! disagree.

use crate::{DescriptorConfig, IndexConfig, Localizer, RetrieveError};
use opg_core::ids::NavNodeId;
use opg_core::observation::Observation;
use opg_core::path_graph::PathGraph;
use rayon::prelude::*;
use serde::Serialize;

/// One retrieved node.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NodeMatch {
    /// The node.
    pub node: NavNodeId,
    /// Cosine of the observation's descriptor and the node's at the best circular shift.
    pub score: f32,
    /// The robot's heading in the graph's (world) frame at the best shift (rad, (−π, π]).
    pub heading_rad: f64,
}

/// A [`Localizer`] over the nodes of a navigation graph that have a snapshot; nodes whose
/// snapshot is empty (nothing distinctive in sight) cannot be told apart by their view and are
/// left out (counted in [`GraphLocalizer::skipped`]).
#[derive(Clone, Debug)]
pub struct GraphLocalizer {
    localizer: Localizer,
    /// `nodes[i]` = the node of descriptor `i`.
    nodes: Vec<NavNodeId>,
    skipped: usize,
}

impl GraphLocalizer {
    /// Builds the descriptors of every node of `graph` with a non-empty snapshot, in parallel
    /// (the result does not depend on the thread count).
    ///
    /// # Errors
    /// An invalid configuration, `config.dim > feature_dim`, or a snapshot that is not valid
    /// (named by node id).
    ///
    /// # Complexity
    /// O(nodes · K · D · d) for K keypoints per snapshot.
    pub fn new(
        graph: &PathGraph,
        feature_dim: usize,
        config: DescriptorConfig,
        index_config: IndexConfig,
    ) -> Result<GraphLocalizer, RetrieveError> {
        let empty = Localizer::new(feature_dim, config.clone(), index_config.clone())?;
        let with_view: Vec<_> = graph
            .nodes
            .iter()
            .filter(|n| !n.snapshot.is_empty())
            .collect();
        let descriptors = with_view
            .par_iter()
            .map(|n| {
                empty
                    .describe(&n.snapshot)
                    .map_err(|e| RetrieveError::Node {
                        node: n.id.0,
                        source: Box::new(e),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let localizer =
            Localizer::from_descriptors(feature_dim, config, index_config, &descriptors)?;
        Ok(GraphLocalizer {
            localizer,
            nodes: with_view.iter().map(|n| n.id).collect(),
            skipped: graph.nodes.len() - with_view.len(),
        })
    }

    /// The `top_k` nodes for a live observation (base-frame bearings), best first.
    ///
    /// # Errors
    /// As [`Localizer::localize`]: no keypoints, a feature of the wrong dimension, a bad field.
    pub fn localize(
        &self,
        observation: &Observation,
        top_k: usize,
    ) -> Result<Vec<NodeMatch>, RetrieveError> {
        if self.nodes.is_empty() {
            return Err(RetrieveError::NoNodes);
        }
        Ok(self
            .localizer
            .localize(observation, top_k)?
            .into_iter()
            .map(|m| NodeMatch {
                node: self.nodes[m.node],
                score: m.score,
                heading_rad: m.heading_rad,
            })
            .collect())
    }

    /// Nodes that can be retrieved.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether no node can be retrieved.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Nodes left out for an empty snapshot.
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// The underlying localiser.
    pub fn localizer(&self) -> &Localizer {
        &self.localizer
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::observation::Keypoint;
    use opg_core::path_graph::{NavNode, NavNodeKind};

    fn unit(i: usize, dim: usize) -> Vec<f32> {
        let mut v = vec![0.0; dim];
        v[i % dim] = 1.0;
        v
    }

    fn kp(bearing_rad: f64, label: &str, feature: Vec<f32>) -> Keypoint {
        Keypoint {
            bearing_rad,
            range_m: Some(2.0),
            label: label.into(),
            feature,
            confidence: 1.0,
            object: None,
        }
    }

    /// Node i sees objects (i, i+1, i+2) at bearings 0, 2, −2 rad; node 2 sees nothing.
    fn graph(dim: usize) -> PathGraph {
        let nodes = (0..5)
            .map(|i| NavNode {
                id: NavNodeId(i as u32),
                kind: NavNodeKind::Trajectory,
                position_xy_m: [i as f64, 0.0],
                room: None,
                snapshot: if i == 2 {
                    Vec::new()
                } else {
                    vec![
                        kp(0.0, "a", unit(i, dim)),
                        kp(2.0, "b", unit(i + 1, dim)),
                        kp(-2.0, "c", unit(i + 2, dim)),
                    ]
                },
            })
            .collect();
        PathGraph {
            nodes,
            edges: Vec::new(),
            object_goals: Vec::new(),
        }
    }

    #[test]
    fn retrieves_the_node_and_its_heading_in_node_ids() {
        let dim = 32;
        let g = graph(dim);
        let loc = GraphLocalizer::new(&g, dim, DescriptorConfig::default(), IndexConfig::default())
            .unwrap();
        assert_eq!((loc.len(), loc.skipped()), (4, 1));
        // Node 3's view from a robot facing yaw 0.5: base bearing = world bearing − 0.5.
        let yaw = 0.5;
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: g.nodes[3]
                .snapshot
                .iter()
                .map(|k| Keypoint {
                    bearing_rad: opg_core::geometry::wrap_angle(k.bearing_rad - yaw),
                    ..k.clone()
                })
                .collect(),
        };
        let m = loc.localize(&obs, 3).unwrap();
        assert_eq!(m[0].node, NavNodeId(3));
        assert!(
            (m[0].heading_rad - yaw).abs() < 0.05,
            "{}",
            m[0].heading_rad
        );
        assert!(m.iter().all(|x| x.node != NavNodeId(2)));
    }

    #[test]
    fn a_wrong_dimension_names_the_keypoint() {
        let g = graph(32);
        let loc = GraphLocalizer::new(&g, 32, DescriptorConfig::default(), IndexConfig::default())
            .unwrap();
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: vec![kp(0.0, "mug", vec![1.0; 8])],
        };
        let e = loc.localize(&obs, 1).unwrap_err().to_string();
        assert!(
            e.contains("8") && e.contains("32") && e.contains("mug"),
            "{e}"
        );
    }

    #[test]
    fn a_graph_without_views_is_an_error_at_query_time() {
        let g = PathGraph {
            nodes: Vec::new(),
            edges: Vec::new(),
            object_goals: Vec::new(),
        };
        let loc = GraphLocalizer::new(&g, 32, DescriptorConfig::default(), IndexConfig::default())
            .unwrap();
        assert!(loc.is_empty());
        let obs = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: vec![kp(0.0, "mug", unit(0, 32))],
        };
        assert!(matches!(loc.localize(&obs, 1), Err(RetrieveError::NoNodes)));
    }
}
