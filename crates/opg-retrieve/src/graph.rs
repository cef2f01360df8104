//! Node localisation over a navigation graph (paper §III-D.2): the descriptors of a
//! [`PathGraph`]'s node snapshots, built at load time, and queries answered in `NavNodeId`s.
//!
//! Descriptors are not stored in the graph file: they follow deterministically from the node
//! snapshots (which are stored) and the [`DescriptorConfig`], and building them for 10⁴ nodes
//! takes milliseconds (`opg bench`), so a stored copy would only add a way for the two to
//! disagree.

use crate::scan_match::{self, FitField, ScanMatchConfig};
use crate::structure::{self, StructureConfig, StructureScan};
use crate::verify::{VerifyConfig, verify};
use crate::{Descriptor, DescriptorConfig, DescriptorIndex, IndexConfig, Localizer, RetrieveError};
use opg_core::graph::ObjectPathGraph;
use opg_core::ids::NavNodeId;
use opg_core::observation::{Keypoint, Observation, ObservationError, validate_keypoints};
use opg_core::path_graph::{NavNode, PathGraph};
use opg_core::scene_graph::OccupancyGrid;
use rayon::prelude::*;
use serde::Serialize;

/// One retrieved node.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NodeMatch {
    /// The node.
    pub node: NavNodeId,
    /// Cosine of the observation's descriptor and the node's at the best circular shift (with
    /// the structure channel: the joint score `(1 − w)·cos_objects + w·corr_walls`).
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

/// One index space's nodes: `nodes[i]` is the node of descriptor `i`, `snapshots[i]` its
/// snapshot keypoints without features (verification needs only labels, bearings and ranges),
/// `positions[i]` its position (m, world xy).
#[derive(Clone, Debug, Default)]
struct Tables {
    nodes: Vec<NavNodeId>,
    snapshots: Vec<Vec<Keypoint>>,
    positions: Vec<[f64; 2]>,
}

impl Tables {
    fn of<'a>(nodes: impl Iterator<Item = &'a NavNode>) -> Tables {
        let mut t = Tables::default();
        for n in nodes {
            t.nodes.push(n.id);
            t.snapshots.push(
                n.snapshot
                    .iter()
                    .map(|k| Keypoint {
                        feature: Vec::new(),
                        ..k.clone()
                    })
                    .collect(),
            );
            t.positions.push(n.position_xy_m);
        }
        t
    }
}

/// The structure channel ([`crate::structure`]): the joint (objects + walls) descriptors of
/// every node that has either, and their nodes; the map's grid (line of sight) and, when
/// structure verification is on ([`crate::scan_match`]), its fit field.
#[derive(Clone, Debug)]
struct StructureChannel {
    cfg: StructureConfig,
    index: DescriptorIndex,
    tables: Tables,
    skipped: usize,
    grid: OccupancyGrid,
    scan_match: Option<(ScanMatchConfig, FitField)>,
}

/// A [`Localizer`] over the nodes of a navigation graph that have a snapshot; nodes whose
/// snapshot is empty (nothing distinctive in sight) cannot be told apart by their view and are
/// left out (counted in [`GraphLocalizer::skipped`]) — unless the structure channel is on
/// ([`GraphLocalizer::with_structure`]), which indexes every node by its walls as well.
///
/// Queries rank by descriptor (the paper's `v* = argmax cos`; with the structure channel and a
/// scan, by the joint objects + walls score); then, unless turned off with
/// [`GraphLocalizer::set_verification`], the first [`VERIFY_CANDIDATES`] are verified
/// geometrically ([`crate::verify`]). The candidate with the most paired detections places the
/// robot (its position plus the verified offset, with the refined heading), and the result is
/// the nodes nearest that position, nearest first — the node the robot stands at, even when its
/// descriptor was not among the candidates, and not one of its look-alike neighbours a metre
/// away. When no candidate verifies (no ranges, too few objects in common), the result is the
/// descriptor order.
///
/// With the structure channel, a scan and structure verification on (the default,
/// [`GraphLocalizer::set_scan_match`]), the walls verify first ([`crate::scan_match`]): the scan
/// is aligned to the map's occupancy grid around every candidate, and the best alignment, when
/// its fit is trusted, places the robot (position and heading); the result is then the nodes
/// nearest that position, the nearest in line of sight first. Otherwise the objects verify, as
/// above.
#[derive(Clone, Debug)]
pub struct GraphLocalizer {
    localizer: Localizer,
    /// The object descriptors' nodes (index `i` of `localizer`'s index).
    objects: Tables,
    structure: Option<StructureChannel>,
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
            objects: Tables::of(with_view.iter().copied()),
            structure: None,
            verification: Some(VerifyConfig::default()),
            skipped: graph.nodes.len() - with_view.len(),
        })
    }

    /// Turns the structure channel on ([`crate::structure`]): every node of `graph` (the graph
    /// this localiser was built from) gets a joint descriptor from its snapshot's objects and
    /// the walls around it on `grid` (the scene graph's occupancy grid, world frame), in
    /// parallel. A node is left out only when it has neither an object in sight nor a wall
    /// profile (nothing within `cfg.max_range_m`). Queries with a scan
    /// ([`GraphLocalizer::localize_with_structure`]) then use the joint descriptors; queries
    /// without one are answered by the objects alone, as before.
    ///
    /// # Errors
    /// An invalid `cfg`, or a snapshot that is not valid (named by node id).
    ///
    /// # Complexity
    /// O(nodes · (K · D · d + grid_rays · max_range / resolution)).
    pub fn with_structure(
        mut self,
        graph: &PathGraph,
        grid: &OccupancyGrid,
        cfg: StructureConfig,
    ) -> Result<GraphLocalizer, RetrieveError> {
        cfg.validate()?;
        let (bins, dim) = (self.localizer.config().bins, self.localizer.config().dim);
        let joint = graph
            .nodes
            .par_iter()
            .map(|n| {
                let objects =
                    if n.snapshot.is_empty() {
                        None
                    } else {
                        Some(self.localizer.describe(&n.snapshot).map_err(|e| {
                            RetrieveError::Node {
                                node: n.id.0,
                                source: Box::new(e),
                            }
                        })?)
                    };
                let walls = structure::signature(
                    &structure::grid_scan(grid, n.position_xy_m, &cfg),
                    bins,
                    &cfg,
                );
                Ok(structure::joint(
                    objects.as_ref().map(Descriptor::as_raw),
                    walls.as_deref(),
                    bins,
                    dim,
                    cfg.weight,
                )
                .map(|v| (n, Descriptor::from_raw_unnormalised(bins, dim + 1, v))))
            })
            .collect::<Result<Vec<_>, RetrieveError>>()?;
        let kept: Vec<_> = joint.into_iter().flatten().collect();
        let index_config = self.localizer.index().config().clone();
        let index = if kept.is_empty() {
            DescriptorIndex::new(bins, dim + 1, index_config)?
        } else {
            let ds: Vec<Descriptor> = kept.iter().map(|(_, d)| d.clone()).collect();
            DescriptorIndex::from_descriptors(&ds, index_config)?
        };
        let scan_cfg = ScanMatchConfig::default();
        let field = FitField::new(grid, &scan_cfg);
        self.structure = Some(StructureChannel {
            cfg,
            index,
            tables: Tables::of(kept.iter().map(|(n, _)| *n)),
            skipped: graph.nodes.len() - kept.len(),
            grid: grid.clone(),
            scan_match: Some((scan_cfg, field)),
        });
        Ok(self)
    }

    /// Sets structure verification ([`crate::scan_match`]; on with the default
    /// [`ScanMatchConfig`] once the structure channel is on) or turns it off (`None`: the
    /// joint descriptor ranks and object verification places, as before structure
    /// verification: the measurement "without scan matching"). No effect without the
    /// structure channel.
    ///
    /// # Errors
    /// An invalid `cfg`.
    pub fn set_scan_match(&mut self, cfg: Option<ScanMatchConfig>) -> Result<(), RetrieveError> {
        if let Some(c) = &cfg {
            c.validate()?;
        }
        if let Some(ch) = &mut self.structure {
            ch.scan_match = cfg.map(|c| {
                let field = FitField::new(&ch.grid, &c);
                (c, field)
            });
        }
        Ok(())
    }

    /// Whether structure verification is on.
    pub fn has_scan_match(&self) -> bool {
        self.structure
            .as_ref()
            .is_some_and(|c| c.scan_match.is_some())
    }

    /// The default localiser with the default structure channel over `graph`'s occupancy grid
    /// (what E3 and the navigator use; see [`GraphLocalizer::with_structure`]).
    ///
    /// # Errors
    /// As [`GraphLocalizer::new`].
    pub fn with_defaults_and_structure(
        graph: &ObjectPathGraph,
        feature_dim: usize,
    ) -> Result<GraphLocalizer, RetrieveError> {
        GraphLocalizer::with_defaults(&graph.path, feature_dim)?.with_structure(
            &graph.path,
            &graph.scene.grid,
            StructureConfig::default(),
        )
    }

    /// Turns geometric verification on (with `cfg`) or off (`None`: descriptor ranking only,
    /// the paper's method).
    pub fn set_verification(&mut self, cfg: Option<VerifyConfig>) {
        self.verification = cfg;
    }

    /// Turns the structure channel off (queries answered by objects alone, whatever scan they
    /// bring): the measurement "without structure".
    pub fn without_structure(mut self) -> GraphLocalizer {
        self.structure = None;
        self
    }

    /// Whether the structure channel is on.
    pub fn has_structure(&self) -> bool {
        self.structure.is_some()
    }

    /// The `top_k` nodes for a live observation (base-frame bearings), best first, by its
    /// objects alone.
    ///
    /// # Errors
    /// As [`Localizer::localize`]: no keypoints, a feature of the wrong dimension, a bad field.
    pub fn localize(
        &self,
        observation: &Observation,
        top_k: usize,
    ) -> Result<Vec<NodeMatch>, RetrieveError> {
        self.localize_with_structure(observation, None, top_k)
    }

    /// The `top_k` nodes for a live observation and, when given, a structure scan of the same
    /// moment (both in the base frame), best first. With the structure channel on and a scan,
    /// the joint descriptor ranks (an observation without any detection is then allowed: the
    /// walls alone localise); otherwise as [`GraphLocalizer::localize`].
    ///
    /// # Errors
    /// As [`Localizer::localize`] (without a scan, or the channel off); a scan ray that is not
    /// finite; neither a detection that counts nor a wall profile.
    pub fn localize_with_structure(
        &self,
        observation: &Observation,
        scan: Option<&StructureScan>,
        top_k: usize,
    ) -> Result<Vec<NodeMatch>, RetrieveError> {
        let feature_dim = self.localizer.projection().feature_dim();
        if let (Some(ch), Some(scan)) = (&self.structure, scan) {
            if ch.tables.nodes.is_empty() {
                return Err(RetrieveError::NoNodes);
            }
            if !(observation.fov_rad > 0.0 && observation.fov_rad <= std::f64::consts::TAU + 1e-9) {
                return Err(ObservationError::Fov(observation.fov_rad).into());
            }
            validate_keypoints(&observation.keypoints, feature_dim)?;
            structure::validate_scan(scan)?;
            let objects = if observation.keypoints.is_empty() {
                None
            } else {
                match self.localizer.describe(&observation.keypoints) {
                    Ok(d) => Some(d),
                    Err(RetrieveError::Degenerate { .. }) => None,
                    Err(e) => return Err(e),
                }
            };
            let (bins, dim) = (self.localizer.config().bins, self.localizer.config().dim);
            let walls = structure::signature(scan, bins, &ch.cfg);
            let Some(values) = structure::joint(
                objects.as_ref().map(Descriptor::as_raw),
                walls.as_deref(),
                bins,
                dim,
                ch.cfg.weight,
            ) else {
                return Err(ObservationError::Empty.into());
            };
            let query = Descriptor::from_raw_unnormalised(bins, dim + 1, values);
            let points = ch.scan_match.as_ref().map(|(c, _)| {
                scan_match::scan_points(scan, ch.cfg.min_range_m, ch.cfg.max_range_m, c.max_points)
            });
            return self.rank(
                &ch.index,
                &ch.tables,
                &query,
                observation,
                Some((ch, points.as_deref().unwrap_or_default())),
                top_k,
            );
        }
        if self.objects.nodes.is_empty() {
            return Err(RetrieveError::NoNodes);
        }
        observation.validate(feature_dim)?;
        let query = self.localizer.describe(&observation.keypoints)?;
        self.rank(
            self.localizer.index(),
            &self.objects,
            &query,
            observation,
            None,
            top_k,
        )
    }

    /// Ranks `index` (whose descriptor `i` is node `tables.nodes[i]`) for `query`, then
    /// verifies (see the type's docs): by the walls first when `structure` brings the channel
    /// with structure verification on and the scan's points, else by the objects.
    fn rank(
        &self,
        index: &DescriptorIndex,
        tables: &Tables,
        query: &Descriptor,
        observation: &Observation,
        structure: Option<(&StructureChannel, &[[f64; 2]])>,
        top_k: usize,
    ) -> Result<Vec<NodeMatch>, RetrieveError> {
        let descriptor_order = |candidates: Vec<crate::Match>| {
            candidates
                .into_iter()
                .take(top_k)
                .map(|m| NodeMatch {
                    node: tables.nodes[m.node],
                    score: m.score,
                    heading_rad: m.heading_rad,
                    offset_xy_m: None,
                    inliers: 0,
                })
                .collect()
        };
        let Some(vcfg) = &self.verification else {
            return Ok(descriptor_order(index.query(query, top_k)?));
        };
        let candidates = index.query(query, top_k.max(VERIFY_CANDIDATES))?;
        // Structure verification (crate::scan_match): the candidate whose walls the scan fits
        // best places the robot, when the fit is trusted.
        if let Some((ch, points)) = structure
            && let Some((scfg, field)) = &ch.scan_match
            && points.len() >= scan_match::MIN_POINTS
        {
            let mut best: Option<scan_match::Aligned> = None;
            for m in &candidates {
                let Some(a) =
                    scan_match::align(field, points, tables.positions[m.node], m.heading_rad, scfg)
                else {
                    continue;
                };
                if best.as_ref().is_none_or(|b| a.score > b.score) {
                    best = Some(a);
                }
            }
            if let Some(b) = best
                && b.fit >= scfg.min_fit
            {
                let heading = opg_core::geometry::wrap_angle(b.heading_rad);
                return Ok(self.nearest(
                    index,
                    tables,
                    query,
                    b.position_xy_m,
                    Some(&ch.grid),
                    heading,
                    None,
                    top_k,
                ));
            }
        }
        // Verify every candidate; the anchor is the one with the most pairs (ties: descriptor
        // order), and its offset places the robot: p̂ = node + offset.
        let mut anchor: Option<(usize, crate::verify::Verified, f64)> = None;
        let mut placed: Vec<([f64; 2], usize)> = Vec::new();
        for m in &candidates {
            let Some(v) = verify(
                &observation.keypoints,
                m.heading_rad,
                &tables.snapshots[m.node],
                vcfg,
            ) else {
                continue;
            };
            let q = tables.positions[m.node];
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
            return Ok(descriptor_order(candidates));
        };
        // Every verified candidate placed the robot from its own snapshot (other objects, other
        // map errors): the estimate is the inlier-weighted mean of the placements that agree
        // with the anchor's within CONSENSUS_M.
        let pa = [
            tables.positions[a][0] + v.offset_xy_m[0],
            tables.positions[a][1] + v.offset_xy_m[1],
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
        Ok(self.nearest(
            index,
            tables,
            query,
            p,
            None,
            heading_rad,
            Some((a, v.inliers)),
            top_k,
        ))
    }

    /// The `top_k` nodes nearest the estimated position `p` (m, map frame; ties: lower index),
    /// each with the offset of the estimate from it and its descriptor score. With `grid`, the
    /// nearest node in line of sight of `p` ([`opg_core::route::line_of_sight`], among the
    /// first `top_k`) comes first: the node a robot standing there is at
    /// ([`opg_core::route::nearest_node`]'s rule). `anchor` is the verified node and its
    /// inlier count.
    #[allow(clippy::too_many_arguments)]
    fn nearest(
        &self,
        index: &DescriptorIndex,
        tables: &Tables,
        query: &Descriptor,
        p: [f64; 2],
        grid: Option<&OccupancyGrid>,
        heading_rad: f64,
        anchor: Option<(usize, usize)>,
        top_k: usize,
    ) -> Vec<NodeMatch> {
        let d2 = |q: &[f64; 2]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        let mut near: Vec<(f64, usize)> = tables
            .positions
            .iter()
            .enumerate()
            .map(|(i, q)| (d2(q), i))
            .collect();
        let k = top_k.min(near.len());
        if k == 0 {
            return Vec::new();
        }
        near.select_nth_unstable_by(k - 1, |x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        near.truncate(k);
        near.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        if let Some(g) = grid
            && let Some(first) = near
                .iter()
                .position(|&(_, i)| opg_core::route::line_of_sight(g, p, tables.positions[i]))
        {
            near[..=first].rotate_right(1);
        }
        let (bins, dim) = (query.bins(), query.dim());
        let mut shift_scores = vec![0.0f32; bins];
        near.into_iter()
            .map(|(_, i)| {
                // The node's score at its own best shift (the index holds every descriptor in
                // the query's shape).
                let raw = index.descriptor(i).unwrap_or_default();
                crate::kernels::shift_scores(query.as_raw(), raw, bins, dim, &mut shift_scores);
                let (_, score, _) = crate::kernels::best_shift(&shift_scores);
                NodeMatch {
                    node: tables.nodes[i],
                    score,
                    heading_rad,
                    offset_xy_m: Some([
                        p[0] - tables.positions[i][0],
                        p[1] - tables.positions[i][1],
                    ]),
                    inliers: match anchor {
                        Some((a, n)) if a == i => n,
                        _ => 0,
                    },
                }
            })
            .collect()
    }

    /// Nodes that can be retrieved (by the structure channel's joint descriptors when it is on).
    pub fn len(&self) -> usize {
        self.structure
            .as_ref()
            .map_or(self.objects.nodes.len(), |c| c.tables.nodes.len())
    }

    /// Whether no node can be retrieved.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Nodes left out: for an empty snapshot, or with the structure channel, for having
    /// neither objects nor walls in sight.
    pub fn skipped(&self) -> usize {
        self.structure.as_ref().map_or(self.skipped, |c| c.skipped)
    }

    /// The underlying (objects-only) localiser.
    pub fn localizer(&self) -> &Localizer {
        &self.localizer
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opg_core::observation::Keypoint;
    use opg_core::path_graph::NavNodeKind;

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

    /// Rectangular rooms `[x0, x1] × [y0, y1]` walled on a 0.05 m grid over [−1, 11] × [−1, 7].
    fn rooms(rects: &[[f64; 4]]) -> OccupancyGrid {
        use opg_core::scene_graph::{Cell, GridSpec};
        let spec = GridSpec {
            origin_xy_m: [-1.0, -1.0],
            resolution_m: 0.05,
            width: 240,
            height: 160,
        };
        let mut g = OccupancyGrid::unknown(spec);
        for iy in 0..spec.height {
            for ix in 0..spec.width {
                let [x, y] = spec.center_m(ix, iy);
                for &[x0, y0, x1, y1] in rects {
                    let near = |v: f64, a: f64| (v - a).abs() < 0.05;
                    let within = |v: f64, a: f64, b: f64| v > a - 0.05 && v < b + 0.05;
                    let i = spec.index(ix, iy);
                    if (near(x, x0) || near(x, x1)) && within(y, y0, y1)
                        || (near(y, y0) || near(y, y1)) && within(x, x0, x1)
                    {
                        g.cells[i] = Cell::Occupied;
                    } else if x > x0 && x < x1 && y > y0 && y < y1 && g.cells[i] == Cell::Unknown {
                        g.cells[i] = Cell::Free;
                    }
                }
            }
        }
        g
    }

    /// Node 0 in a long room, node 1 in a square-ish one, both seeing the same object at the
    /// same world bearing and range; node 2 in a corner of the second room sees no object.
    fn walled(dim: usize) -> (PathGraph, OccupancyGrid) {
        let chair = || vec![kp(0.7, "chair", unit(1, dim))];
        let node = |i: u32, p: [f64; 2], snapshot| NavNode {
            id: NavNodeId(i),
            kind: NavNodeKind::Trajectory,
            position_xy_m: p,
            room: None,
            snapshot,
        };
        let g = PathGraph {
            nodes: vec![
                node(0, [1.0, 1.0], chair()),
                node(1, [7.5, 2.0], chair()),
                node(2, [6.4, 4.6], Vec::new()),
            ],
            edges: Vec::new(),
            object_goals: Vec::new(),
        };
        (g, rooms(&[[0.0, 0.0, 5.0, 2.0], [6.0, 0.0, 9.5, 5.0]]))
    }

    /// The grid's scan from `p` seen by a robot facing `yaw` (base-frame bearings).
    fn scan_at(grid: &OccupancyGrid, p: [f64; 2], yaw: f64) -> StructureScan {
        let s = structure::grid_scan(grid, p, &StructureConfig::default());
        StructureScan {
            rays: s
                .rays
                .into_iter()
                .map(|r| crate::StructureRay {
                    bearing_rad: opg_core::geometry::wrap_angle(r.bearing_rad - yaw),
                    ..r
                })
                .collect(),
        }
    }

    fn view_of(g: &PathGraph, node: usize, yaw: f64) -> Observation {
        Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: g.nodes[node]
                .snapshot
                .iter()
                .map(|k| Keypoint {
                    bearing_rad: opg_core::geometry::wrap_angle(k.bearing_rad - yaw),
                    ..k.clone()
                })
                .collect(),
        }
    }

    fn structured(dim: usize) -> (PathGraph, OccupancyGrid, GraphLocalizer) {
        let (g, grid) = walled(dim);
        let loc = GraphLocalizer::new(&g, dim, DescriptorConfig::default(), IndexConfig::default())
            .unwrap()
            .with_structure(&g, &grid, StructureConfig::default())
            .unwrap();
        (g, grid, loc)
    }

    #[test]
    fn walls_tell_apart_nodes_that_see_the_same_objects() {
        let dim = 16;
        let (g, grid, loc) = structured(dim);
        let yaw = 0.0;
        // From 0.2 m off node 1, facing along world x.
        let obs = view_of(&g, 1, yaw);
        let scan = scan_at(&grid, [7.7, 1.9], yaw);
        // Objects alone: nodes 0 and 1 look the same, the tie goes to node 0.
        let plain = loc.localize(&obs, 2).unwrap();
        assert_eq!(plain[0].node, NavNodeId(0));
        assert_eq!(plain[0].score, plain[1].score);
        let without = loc.clone().without_structure();
        let m = without
            .localize_with_structure(&obs, Some(&scan), 2)
            .unwrap();
        assert_eq!(
            m[0].node,
            NavNodeId(0),
            "the scan is ignored without the channel"
        );
        // With the walls: node 1.
        let m = loc.localize_with_structure(&obs, Some(&scan), 3).unwrap();
        assert_eq!(m[0].node, NavNodeId(1), "{m:?}");
        assert!(m[0].score > m[1].score);
        // And from node 0's room, node 0.
        let m = loc
            .localize_with_structure(
                &view_of(&g, 0, yaw),
                Some(&scan_at(&grid, [1.1, 0.9], yaw)),
                3,
            )
            .unwrap();
        assert_eq!(m[0].node, NavNodeId(0), "{m:?}");
    }

    #[test]
    fn a_node_without_objects_is_indexed_and_found_by_its_walls() {
        let dim = 16;
        let (_, grid, loc) = structured(dim);
        let objects_only = loc.clone().without_structure();
        assert_eq!((objects_only.len(), objects_only.skipped()), (2, 1));
        assert_eq!((loc.len(), loc.skipped()), (3, 0));
        // No detection at all, only the walls, robot turned by −2 rad.
        let empty = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: Vec::new(),
        };
        let m = loc
            .localize_with_structure(&empty, Some(&scan_at(&grid, [6.5, 4.5], -2.0)), 3)
            .unwrap();
        assert_eq!(m[0].node, NavNodeId(2), "{m:?}");
        // Objects alone cannot answer an empty observation.
        assert!(objects_only.localize(&empty, 1).is_err());
        // A scan with a non-finite range is named.
        let mut bad = scan_at(&grid, [6.5, 4.5], 0.0);
        bad.rays[7].range_m = Some(f64::INFINITY);
        let e = loc
            .localize_with_structure(&empty, Some(&bad), 1)
            .unwrap_err();
        assert!(e.to_string().contains("ray 7"), "{e}");
    }

    #[test]
    fn a_turned_query_finds_its_node_and_heading_with_both_channels() {
        let dim = 16;
        let (g, grid, loc) = structured(dim);
        for yaw in [1.0f64, -2.3, 3.0] {
            let m = loc
                .localize_with_structure(
                    &view_of(&g, 1, yaw),
                    Some(&scan_at(&grid, [7.5, 2.0], yaw)),
                    3,
                )
                .unwrap();
            assert_eq!(m[0].node, NavNodeId(1), "yaw {yaw}: {m:?}");
            let err = opg_core::geometry::wrap_angle(m[0].heading_rad - yaw).abs();
            assert!(
                err < 4f64.to_radians(),
                "yaw {yaw}: heading {}",
                m[0].heading_rad
            );
            // The score at the best shift is the full joint score (both channels agree).
            assert!(m[0].score > 0.75, "{m:?}");
        }
    }

    #[test]
    fn structure_verification_places_the_robot_between_look_alike_nodes() {
        // A 5 m × 2 m room with a 0.3 m pillar (no symmetry), six nodes 0.5 m apart on a line,
        // none seeing an object: their wall signatures differ by little.
        let grid = rooms(&[[0.0, 0.0, 5.0, 2.0], [3.5, 1.4, 3.8, 1.7]]);
        let nodes: Vec<NavNode> = (0..6)
            .map(|i| NavNode {
                id: NavNodeId(i),
                kind: NavNodeKind::Trajectory,
                position_xy_m: [0.5 + 0.5 * f64::from(i), 1.0],
                room: None,
                snapshot: Vec::new(),
            })
            .collect();
        let g = PathGraph {
            nodes,
            edges: Vec::new(),
            object_goals: Vec::new(),
        };
        let loc = GraphLocalizer::new(&g, 16, DescriptorConfig::default(), IndexConfig::default())
            .unwrap()
            .with_structure(&g, &grid, StructureConfig::default())
            .unwrap();
        assert!(loc.has_scan_match());
        let empty = Observation {
            fov_rad: std::f64::consts::TAU,
            keypoints: Vec::new(),
        };
        for (p, yaw) in [
            ([0.8, 0.75], 0.3),
            ([1.65, 1.2], -2.0),
            ([2.2, 0.8], 2.9),
            ([2.85, 1.15], -0.7),
        ] {
            let truth = (0..6)
                .min_by(|&a, &b| {
                    let d = |i: usize| (g.nodes[i].position_xy_m[0] - p[0]).hypot(1.0 - p[1]);
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let m = loc
                .localize_with_structure(&empty, Some(&scan_at(&grid, p, yaw)), 3)
                .unwrap();
            assert_eq!(m[0].node, NavNodeId(truth as u32), "at {p:?}: {m:?}");
            // The aligned position is within a few centimetres of the robot's.
            let q = g.nodes[truth].position_xy_m;
            let o = m[0].offset_xy_m.unwrap();
            let err = (q[0] + o[0] - p[0]).hypot(q[1] + o[1] - p[1]);
            assert!(err < 0.08, "at {p:?}: position error {err} m");
            let herr = opg_core::geometry::wrap_angle(m[0].heading_rad - yaw).abs();
            assert!(herr < 3f64.to_radians(), "at {p:?}: heading error {herr}");
        }
        // Turned off, the joint descriptor alone ranks (no offset).
        let mut plain = loc.clone();
        plain.set_scan_match(None).unwrap();
        assert!(!plain.has_scan_match());
        let m = plain
            .localize_with_structure(&empty, Some(&scan_at(&grid, [1.65, 1.2], -2.0)), 3)
            .unwrap();
        assert!(m.iter().all(|x| x.offset_xy_m.is_none()), "{m:?}");
        // A bad configuration is named.
        let e = plain
            .set_scan_match(Some(crate::ScanMatchConfig {
                sigma_m: -1.0,
                ..crate::ScanMatchConfig::default()
            }))
            .unwrap_err();
        assert!(e.to_string().contains("sigma_m"), "{e}");
    }

    #[test]
    fn the_structure_channel_is_deterministic_at_any_thread_count() {
        let dim = 16;
        let (g, grid) = walled(dim);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let loc = GraphLocalizer::new(
                        &g,
                        dim,
                        DescriptorConfig::default(),
                        IndexConfig::default(),
                    )
                    .unwrap()
                    .with_structure(&g, &grid, StructureConfig::default())
                    .unwrap();
                    [
                        ([7.7, 1.9], 0.4, 1),
                        ([1.2, 1.1], -1.0, 0),
                        ([6.5, 4.4], 2.0, 2),
                    ]
                    .map(|(p, yaw, n)| {
                        loc.localize_with_structure(
                            &view_of(&g, n, yaw),
                            Some(&scan_at(&grid, p, yaw)),
                            3,
                        )
                        .unwrap()
                    })
                })
        };
        let a = run(1);
        assert_eq!(a, run(4));
        assert_eq!(a, run(1));
    }
}
