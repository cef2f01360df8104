//! Settings of the path-graph construction and its errors.

use serde::{Deserialize, Serialize};

/// Settings of [`super::build_path_graph`], every default with its reason.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PathGraphConfig {
    /// Robot radius used as clearance (m): a cell is traversable for the robot's centre when its
    /// centre is at least this far from every non-traversable cell centre. Default 0.2: the
    /// simulated robot's radius (`opg_sim::trajectory`), the same footprint the occupancy grid
    /// marks free around the trajectory.
    pub robot_radius_m: f64,
    /// A new trajectory node is added when the view similarity `|V ∩ V_last| / |V ∪ V_last|` to
    /// the last node drops below this (paper §III-C). Default 0.6 (tuned on the evaluation
    /// scenes together with `max_edge_length_m` for coverage and path ratio: lower leaves long
    /// stretches of a room with one node, higher puts a node every few decimetres).
    pub view_similarity_threshold: f64,
    /// When the view has changed, an existing node within this distance whose view is still
    /// similar becomes the last node instead of adding a new one (m), so that a trajectory
    /// passing the same place twice does not duplicate its nodes. Default 1.0.
    pub revisit_radius_m: f64,
    /// Objects farther than this from a node are not in its snapshot (m). Default 6.0: the
    /// detector's maximum range in the standard condition (evaluation.md).
    pub snapshot_range_m: f64,
    /// Line of sight to an object ends this short of the object's nearest box point (m), so that
    /// an object standing against or hanging on a wall is not hidden by the wall cells its own
    /// box overlaps. Default 0.1: two cells at 5 cm.
    pub sight_tolerance_m: f64,
    /// A keypoint is distinctive when its label is unique in the snapshot, or when its feature's
    /// cosine to every same-label keypoint's is below this (design.md §4.3 step 6). Default 0.9:
    /// an observation's feature is at cosine ≈ 0.95 to its instance (evaluation.md), while two
    /// instances of one category are at ≈ 0.75–0.8; above 0.9 two keypoints cannot be told
    /// apart by feature under observation noise.
    pub distinct_cosine: f64,
    /// The least clearance a bridge may use where no path of full clearance joins two regions
    /// of the free space (m; `Passages::clearance_m`, design.md §4.3 step 5): the cells of the
    /// cheapest path between the regions with at least this clearance become navigable
    /// (`Traversability::passage`). At or above `robot_radius_m` no passage is opened.
    /// Default 0.1 = the robot radius less two 5 cm cells: the mapped walls narrow a door by
    /// 0.1–0.2 m (one to two cells each side; `opg_sim::world::realistic`), so a passage at
    /// 0.1 m of grid clearance is a real gap of about the robot's diameter — what a real robot
    /// passes only slowly and with its local obstacle avoidance, not on the graph's word.
    /// Measured (`opg-eval` example `path_graph_debug`, seed 0, docs/path-graph.md): with it
    /// every scene of both sets in both conditions is one component (realistic set 7 → 13 of
    /// 13 in the standard condition, 6 → 13 in the realistic one), mean path ratio unchanged
    /// (1.062, 1.060), coverage ≥ 0.993 per scene. Other values were not measured.
    pub passage_clearance_m: f64,
    /// Regions of clear cells the robot never drove in are joined through a passage too when at
    /// least this large (m²; `Passages::min_region_m2`): the floor behind a gap between pieces
    /// of furniture in a large furnished room. Default 1.0 (a 1 m × 1 m floor patch, the area
    /// a node's snapshot can tell apart; not tuned); smaller pockets are left out of the
    /// navigable floor. `inf` joins only the regions the robot drove in.
    pub passage_min_region_m2: f64,
    /// Floor-standing objects (box bottom within `furniture_base_height_m` of the floor), and
    /// the things they carry below `obstacle_height_m`, block traversal, except where the robot
    /// drove. Default true: the occupancy grid holds only walls (objects do not stop structure
    /// rays), but the robot cannot drive through a sofa.
    pub furniture_blocks: bool,
    /// Height above the floor below which an object's box bottom counts as standing on the floor
    /// (m). Default 0.3: the simulator's free-space rule (`opg_sim::trajectory::FreeGrid`).
    pub furniture_base_height_m: f64,
    /// A regular object carried by a floor-standing one (one of its `supporters`) blocks its
    /// own footprint too when its box bottom lies less than this above the floor (m; 0 = off;
    /// [`super::build::blocking_boxes`]). The carried things mark their furniture where its
    /// box came out partial: a depth camera sees a table's top and front edge, a bed's near
    /// side, a counter in pieces. Default 1.2: the simulated robot's camera height
    /// (`opg_sim::sensors::CameraMount::height_m`), so the body reaches at least that high.
    /// Measured with `opg eval --only path_graph,E5,E2` (realistic set and condition, seeds 0
    /// and 1; the standard set, seed 0), against off:
    /// - realistic, seed 0: E2 SPL 0.396 → 0.437, at the goal node 0.300 → 0.312, E5 NSR
    ///   0.902 → 0.904; seed 1: E2 0.363 → 0.388, at the goal node 0.193 → 0.218, E5 0.874 →
    ///   0.876;
    /// - nodes whose true position lies more than 0.1 m inside true furniture
    ///   (`nodes_in_furniture` example), realistic set 25 → 15; the committed fixture
    ///   recording's graph 4 → 6 (it maps no bed, and its pillows split the bed's floor);
    /// - the standard set: E2 SPL 0.605 → 0.599, at the goal node 0.498 → 0.487, E5 0.975 →
    ///   0.981; one component per scene on both sets, coverage 1.000, worst path ratio 1.107
    ///   (realistic) and 1.098.
    ///
    /// Tried beside it: every object below 1.2 m blocking, carried or not (realistic seed 0:
    /// E2 0.435 / 0.327, seed 1: 0.408 / 0.242; but the fixture's graph got 9 nodes in its
    /// unmapped bed, and the fixture's E5 fell from 1.00 to 0.68 over 22 transitions, routes
    /// ending in that bed); growing each supporter's box to cover what it carries (seed 0:
    /// E2 0.431 / 0.290, E5 0.883; the union of boxes over-blocks around L-shaped counters).
    pub obstacle_height_m: f64,
    /// A free cell counts as covered when a node within this distance has line of sight to it
    /// (m). Default 3.0: the coverage target of issue 5 (evaluation of `path_graph.coverage`).
    pub coverage_radius_m: f64,
    /// Free-space samples drawn per m² of uncovered navigable floor in each round (paper §III-C,
    /// "we randomly sample candidate positions"). Default 4.0: a sample every 0.5 m on average,
    /// several per group of `group_radius_m`.
    pub free_space_samples_per_m2: f64,
    /// Upper bound on the samples of one round (a bound on work for huge maps). Default 20 000.
    pub max_free_space_samples: usize,
    /// Rounds of sampling and grouping; each samples only the cells still uncovered. Default 4:
    /// a group's mean covers most of its samples, so the uncovered area shrinks fast.
    pub free_space_rounds: usize,
    /// Samples further than this from a group's first sample start their own group (m).
    /// Default 1.5: half the coverage radius, so a group's mean sees all of it.
    pub group_radius_m: f64,
    /// Samples join a group only when their view similarity to its first sample is at least this
    /// (paper §III-C, "group them according to view similarity"). Default 0.6, as
    /// `view_similarity_threshold`.
    pub group_similarity_threshold: f64,
    /// Edges longer than this are not considered (m). Default 5.0: below the snapshot range, so
    /// the objects that guide the robot along an edge are seen from both ends.
    pub max_edge_length_m: f64,
    /// Rounds of route shortening (step 7 of the construction). Default 2: each round adds
    /// the bends of the worst route per node; the second catches what the first left (a third
    /// changed the evaluation's mean path ratio by < 0.01 and doubled the step's cost).
    pub shortcut_rounds: usize,
    /// A route through the graph longer than this × the free-space shortest path gets the
    /// free-space path's bends as nodes. Default 1.1: below the evaluation's 1.15 target for the
    /// mean, so that the worst pairs, not only the mean, are close to it.
    pub shortcut_ratio: f64,
    /// Routes are compared up to this free-space distance (m). Default 6.0: a room and its
    /// doors; longer routes are chains of shorter ones.
    pub shortcut_radius_m: f64,
    /// A proposed bend closer than this to an existing node is not added (m). Default 0.3.
    pub shortcut_merge_m: f64,
    /// Nodes closer than this to a node of higher rank (doorway > trajectory > approach >
    /// free space > bridge, then lower id) are merged into it when each neighbour of the merged node stays
    /// as close to it (a new clear edge, or a graph path at most 2 × this longer; m; step 7b;
    /// 0 = off). Default 0.5: bridging and shortcut bends around a door came out 0.07–0.2 m
    /// apart (56 of 83 nodes of the graph of `fixtures/apartment.mcap` were bridges, 28 node
    /// pairs < 0.3 m), places that neither the snapshots (node retrieval) nor the servo can tell
    /// apart. Measured (`opg eval --only path_graph,E3`, 7 scenes): 472 nodes without thinning;
    /// 439 when a node may only be merged if all its edges can be redrawn straight (E3 R@1 0.876,
    /// descriptor alone 0.619, mean path ratio 1.018); 344 with the graph-path rule (R@1 0.909,
    /// descriptor alone 0.708, path ratio 1.040); coverage unchanged.
    pub min_node_spacing_m: f64,
    /// An object that no node sees from within this distance of its centroid gets an
    /// **approach node** (m; beyond the paper, step 4b of the construction; 0 = off): a node at
    /// the navigable cell nearest the object's centroid, when that cell lies within this
    /// distance and sees the object. The object's goal node (the closest node that sees it) is
    /// then one a robot can stop at and reach the object from: E2's success radius is 1.0 m
    /// from the object's centre, and before this step only 32 % of the realistic set's E2
    /// targets (37 % of the standard set's) had their goal node within it, which bounds the
    /// paper's goal-node protocol. Default 0.8: E2's 1.0 m success radius less 0.2 m for the
    /// mapped centroid's error and the stop error (not swept). Measured on the standard set:
    /// goal node within 1.0 m for 0.371 → 0.800 of E2's targets, E2 SPL at the goal node
    /// 0.221 → 0.497; docs/path-graph.md, "Approach nodes".
    pub approach_radius_m: f64,
    /// The least clearance (m, to the nearest non-traversable cell) of an approach node's
    /// cell. Default 0.35 = the 0.2 m robot radius + 0.15 m: the mapped boxes of furniture are
    /// a few centimetres to a decimetre off their true extent, and a node at exactly the
    /// robot's clearance from a mapped box can lie where the true furniture stops the robot
    /// (measured on the fixture recording's E5: with 0.2 m, 0.44 of 27 transitions succeeded,
    /// most cut short by timeouts; see docs/path-graph.md).
    pub approach_clearance_m: f64,
    /// A doorway node is placed at the navigable cell nearest the doorway's centre, if one lies
    /// within this distance (m). Default 1.0: half a wide door.
    pub doorway_snap_m: f64,
    /// A trajectory pose whose own cell is not navigable (a pose grazing a wall in the map) is
    /// moved to the nearest navigable cell within this distance, or skipped (m). Default 0.3.
    pub trajectory_snap_m: f64,
    /// Seed of the free-space sampler (`ChaCha8Rng`).
    pub seed: u64,
}

impl Default for PathGraphConfig {
    fn default() -> Self {
        PathGraphConfig {
            robot_radius_m: 0.2,
            passage_clearance_m: 0.1,
            passage_min_region_m2: 1.0,
            view_similarity_threshold: 0.6,
            revisit_radius_m: 1.0,
            snapshot_range_m: 6.0,
            sight_tolerance_m: 0.1,
            distinct_cosine: 0.9,
            furniture_blocks: true,
            furniture_base_height_m: 0.3,
            obstacle_height_m: 1.2,
            coverage_radius_m: 3.0,
            free_space_samples_per_m2: 4.0,
            max_free_space_samples: 20_000,
            free_space_rounds: 4,
            shortcut_rounds: 2,
            shortcut_ratio: 1.1,
            shortcut_radius_m: 6.0,
            shortcut_merge_m: 0.3,
            min_node_spacing_m: 0.5,
            approach_radius_m: 0.8,
            approach_clearance_m: 0.35,
            group_radius_m: 1.5,
            group_similarity_threshold: 0.6,
            max_edge_length_m: 5.0,
            doorway_snap_m: 1.0,
            trajectory_snap_m: 0.3,
            seed: 0,
        }
    }
}

impl PathGraphConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PathGraphError> {
        let bad = |field: &'static str, value: f64, reason: &'static str| {
            Err(PathGraphError::Config {
                field,
                value,
                reason,
            })
        };
        for (field, v) in [
            ("robot_radius_m", self.robot_radius_m),
            ("snapshot_range_m", self.snapshot_range_m),
            ("coverage_radius_m", self.coverage_radius_m),
            ("group_radius_m", self.group_radius_m),
            ("max_edge_length_m", self.max_edge_length_m),
            ("shortcut_radius_m", self.shortcut_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "must be finite and > 0");
            }
        }
        for (field, v) in [
            ("revisit_radius_m", self.revisit_radius_m),
            ("sight_tolerance_m", self.sight_tolerance_m),
            ("furniture_base_height_m", self.furniture_base_height_m),
            ("obstacle_height_m", self.obstacle_height_m),
            ("free_space_samples_per_m2", self.free_space_samples_per_m2),
            ("doorway_snap_m", self.doorway_snap_m),
            ("trajectory_snap_m", self.trajectory_snap_m),
            ("shortcut_merge_m", self.shortcut_merge_m),
            ("min_node_spacing_m", self.min_node_spacing_m),
            ("approach_radius_m", self.approach_radius_m),
            ("approach_clearance_m", self.approach_clearance_m),
            ("passage_clearance_m", self.passage_clearance_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "must be finite and ≥ 0");
            }
        }
        for (field, v) in [
            ("view_similarity_threshold", self.view_similarity_threshold),
            (
                "group_similarity_threshold",
                self.group_similarity_threshold,
            ),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, v, "must be in [0, 1]");
            }
        }
        // Infinity means "only the regions the robot drove in".
        if self.passage_min_region_m2.is_nan() || self.passage_min_region_m2 < 0.0 {
            return bad(
                "passage_min_region_m2",
                self.passage_min_region_m2,
                "must be ≥ 0 (inf: join only the regions the trajectory seeds)",
            );
        }
        if !(self.shortcut_ratio.is_finite() && self.shortcut_ratio >= 1.0) {
            return bad(
                "shortcut_ratio",
                self.shortcut_ratio,
                "must be finite and ≥ 1",
            );
        }
        if !(-1.0..=1.0).contains(&self.distinct_cosine) {
            return bad(
                "distinct_cosine",
                self.distinct_cosine,
                "must be in [-1, 1]",
            );
        }
        // Bounds on work for untrusted configuration: a window search of snap radius and one
        // node's sight rays are quadratic in these over the cell size.
        for (field, v) in [
            ("doorway_snap_m", self.doorway_snap_m),
            ("trajectory_snap_m", self.trajectory_snap_m),
            ("coverage_radius_m", self.coverage_radius_m),
            ("snapshot_range_m", self.snapshot_range_m),
            ("max_edge_length_m", self.max_edge_length_m),
            ("group_radius_m", self.group_radius_m),
            ("shortcut_radius_m", self.shortcut_radius_m),
        ] {
            if v > 100.0 {
                return bad(field, v, "must be ≤ 100 m");
            }
        }
        Ok(())
    }
}

/// Why a path graph cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathGraphError {
    /// A setting out of range.
    #[error("path graph config: {field} = {value} {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// The scene graph's per-cell room table does not match its grid.
    #[error(
        "scene graph: room_of_cell has {len} entries but the grid has {cells} cells; the scene graph is inconsistent"
    )]
    RoomTable {
        /// Entries in `room_of_cell`.
        len: usize,
        /// Cells of the grid.
        cells: usize,
    },
    /// The grid's cell vector does not match its size, or its resolution is not usable.
    #[error(
        "scene graph: the grid has {len} cells for {width} × {height} at {resolution_m} m; the grid is inconsistent"
    )]
    Grid {
        /// Cells stored.
        len: usize,
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
        /// Cell edge (m).
        resolution_m: f64,
    },
    /// Object ids are not dense.
    #[error("scene graph: objects[{index}] has id {id}; object ids must be dense from 0")]
    ObjectIds {
        /// Position in `objects`.
        index: usize,
        /// Its id.
        id: u32,
    },
    /// No trajectory pose lies on navigable floor.
    #[error(
        "no navigable start: none of the map's {frames} frame poses lies within {snap_m} m of a free cell with {radius_m} m clearance (is the map empty, or the robot radius larger than the corridors?)"
    )]
    NoNavigableSpace {
        /// Frames in the map.
        frames: usize,
        /// The snap distance used.
        snap_m: f64,
        /// The clearance used.
        radius_m: f64,
    },
}
