//! Node localisation over a navigation graph (paper §III-D.2): the descriptors of a
//! [`PathGraph`]'s node snapshots, built at load time, and queries answered in `NavNodeId`s.
//!
//! Descriptors are not stored in the graph file: they follow deterministically from the node
//! snapshots (which are stored) and the [`DescriptorConfig`], and building them for 10⁴ nodes
//! takes milliseconds (`opg bench`), so a stored copy would only add a way for the two to
//! disagree.

use crate::verify::{VerifyConfig, verify};
use crate::{DescriptorConfig, IndexConfig, Localizer, RetrieveError};
use opg_core::ids::NavNodeId;
use opg_core::observation::{Keypoint, Observation};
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
    /// The robot's heading in the graph's (world) frame (rad, (−π, π]): the best shift's,
    /// refined by verification when it succeeded.
    pub heading_rad: f64,
    /// The robot's estimated offset from the node (m, world frame) when geometric verification
    /// placed the robot ([`crate::verify`]); `None` for a descriptor-only result.
    pub offset_xy_m: Option<[f64; 2]>,
    /// Detections paired with this node's snapshot keypoints when it is the node that placed the
    /// robot (0 otherwise).
    pub inliers: usize,
}

/// Descriptor candidates geometric verification checks (at least `top_k`). Default 10: the
/// right node is among the first 5 descriptors in 95 % of E3's queries (R@5 0.954), and any
/// verified candidate near the robot places it.
pub const VERIFY_CANDIDATES: usize = 10;

/// Placements of the robot by different verified candidates that agree within this distance
/// are averaged (m). Default 0.3: twice the largest error of a correct placement seen in E3's
/// misses (estimated and true distances to a node differed by up to ~0.15 m: range noise and
/// map centroid error), below the node spacing (0.5 m) that a wrong placement is off by.
pub const CONSENSUS_M: f64 = 0.3;

/// A [`Localizer`] over the nodes of a navigation graph that have a snapshot; nodes whose
/// snapshot is empty (nothing distinctive in sight) cannot be told apart by their view and are
/// left out (counted in [`GraphLocalizer::skipped`]).
///
/// Queries rank by descriptor (the paper's `v* = argmax cos`); then, unless turned off with
/// [`GraphLocalizer::set_verification`], the first [`VERIFY_CANDIDATES`] are verified
/// geometrically ([`crate::verify`]). The candidate with the most paired detections places the
/// robot (its position plus the verified offset, with the refined heading), and the result is
/// the nodes nearest that position, nearest first — the node the robot stands at, even when its
/// descriptor was not among the candidates, and not one of its look-alike neighbours a metre
/// away. When no candidate verifies (no ranges, too few objects in common), the result is the
/// descriptor order.
#[derive(Clone, Debug)]
pub struct GraphLocalizer {
    localizer: Localizer,
    /// `nodes[i]` = the node of descriptor `i`.
    nodes: Vec<NavNodeId>,
    /// `snapshots[i]`: node `nodes[i]`'s snapshot keypoints without features (verification
    /// needs only labels, bearings and ranges).
    snapshots: Vec<Vec<Keypoint>>,
    /// `positions[i]`: node `nodes[i]`'s position (m, world xy).
    positions: Vec<[f64; 2]>,
    verification: Option<VerifyConfig>,
    skipped: usize,
}

impl GraphLocalizer {
    /// The localiser `opg localize`, `opg demo` and the evaluation use: descriptors sized for
    /// the feature dimension ([`DescriptorConfig::for_feature_dim`]), the default index.
    ///
    /// # Errors
    /// As [`GraphLocalizer::new`].
    pub fn with_defaults(
        graph: &PathGraph,
        feature_dim: usize,
    ) -> Result<GraphLocalizer, RetrieveError> {
        GraphLocalizer::new(
            graph,
            feature_dim,
            DescriptorConfig::for_feature_dim(feature_dim),
            IndexConfig::default(),
        )
    }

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
            snapshots: with_view
                .iter()
                .map(|n| {
                    n.snapshot
                        .iter()
                        .map(|k| Keypoint {
                            feature: Vec::new(),
                            ..k.clone()
                        })
                        .collect()
                })
                .collect(),
            positions: with_view.iter().map(|n| n.position_xy_m).collect(),
            verification: Some(VerifyConfig::default()),
            skipped: graph.nodes.len() - with_view.len(),
        })
    }

    /// Turns geometric verification on (with `cfg`) or off (`None`: descriptor ranking only,
    /// the paper's method).
    pub fn set_verification(&mut self, cfg: Option<VerifyConfig>) {
        self.verification = cfg;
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
        let Some(vcfg) = &self.verification else {
            return Ok(self
                .localizer
                .localize(observation, top_k)?
                .into_iter()
                .map(|m| NodeMatch {
                    node: self.nodes[m.node],
                    score: m.score,
                    heading_rad: m.heading_rad,
                    offset_xy_m: None,
                    inliers: 0,
                })
                .collect());
        };
        // Described once: the candidates' search and the scores of the nearest nodes below
        // share it.
        observation.validate(self.localizer.projection().feature_dim())?;
        let query = self.localizer.describe(&observation.keypoints)?;
        let candidates = self
            .localizer
            .index()
            .query(&query, top_k.max(VERIFY_CANDIDATES))?;
        // Verify every candidate; the anchor is the one with the most pairs (ties: descriptor
        // order), and its offset places the robot: p̂ = node + offset.
        let mut anchor: Option<(usize, crate::verify::Verified, f64)> = None;
        let mut placed: Vec<([f64; 2], usize)> = Vec::new();
        for m in &candidates {
            let Some(v) = verify(
                &observation.keypoints,
                m.heading_rad,
                &self.snapshots[m.node],
                vcfg,
            ) else {
                continue;
            };
            let q = self.positions[m.node];
            placed.push((
                [q[0] + v.offset_xy_m[0], q[1] + v.offset_xy_m[1]],
                v.inliers,
            ));
            if anchor
                .as_ref()
                .is_none_or(|(_, a, _)| v.inliers > a.inliers)
            {
                let heading =
                    opg_core::geometry::wrap_angle(m.heading_rad + v.heading_correction_rad);
                anchor = Some((m.node, v, heading));
            }
        }
        let Some((a, v, heading_rad)) = anchor else {
            // Nothing verified (no ranges, too few objects): descriptor order.
            return Ok(candidates
                .into_iter()
                .take(top_k)
                .map(|m| NodeMatch {
                    node: self.nodes[m.node],
                    score: m.score,
                    heading_rad: m.heading_rad,
                    offset_xy_m: None,
                    inliers: 0,
                })
                .collect());
        };
        // Every verified candidate placed the robot from its own snapshot (other objects, other
        // map errors): the estimate is the inlier-weighted mean of the placements that agree
        // with the anchor's within CONSENSUS_M.
        let pa = [
            self.positions[a][0] + v.offset_xy_m[0],
            self.positions[a][1] + v.offset_xy_m[1],
        ];
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for (q, w) in &placed {
            if (q[0] - pa[0]).hypot(q[1] - pa[1]) <= CONSENSUS_M {
                let w = *w as f64;
                sx += w * q[0];
                sy += w * q[1];
                sw += w;
            }
        }
        let p = [sx / sw, sy / sw];
        // The nodes nearest the estimated position (ties: lower index), each with the offset
        // of the estimate from it and its descriptor score.
        let d2 = |q: &[f64; 2]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        let mut near: Vec<(f64, usize)> = self
            .positions
            .iter()
            .enumerate()
            .map(|(i, q)| (d2(q), i))
            .collect();
        let k = top_k.min(near.len());
        if k == 0 {
            return Ok(Vec::new());
        }
        near.select_nth_unstable_by(k - 1, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        near.truncate(k);
        near.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let (bins, dim) = (query.bins(), query.dim());
        let mut shift_scores = vec![0.0f32; bins];
        near.into_iter()
            .map(|(_, i)| {
                // The node's score at its own best shift (the index holds every descriptor in
                // the query's shape).
                let raw = self.localizer.index().descriptor(i).unwrap_or_default();
                crate::kernels::shift_scores(query.as_raw(), raw, bins, dim, &mut shift_scores);
                let (_, score, _) = crate::kernels::best_shift(&shift_scores);
                Ok(NodeMatch {
                    node: self.nodes[i],
                    score,
                    heading_rad,
                    offset_xy_m: Some([p[0] - self.positions[i][0], p[1] - self.positions[i][1]]),
                    inliers: if i == a { v.inliers } else { 0 },
                })
            })
            .collect()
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
