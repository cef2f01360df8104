//! Building the traversability navigation graph `G_P(V_P, E_P)` (paper §III-C, design.md §4.3).

use super::config::{PathGraphConfig, PathGraphError};
use super::traversability::{FloorBox, Passages, Traversability, norm_xy};
use super::visibility::{ObjectIndex, snapshot, view_similarity};
use super::{NavEdge, NavNode, NavNodeKind, PathGraph};
use crate::NavNodeId;
use crate::ObjectId;
use crate::mapping::MapResult;
use crate::scene_graph::{SceneGraph, SceneObject};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// What the construction did (counts per step, and what it could not do).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PathGraphStats {
    /// Nodes on the trajectory (step a).
    pub trajectory_nodes: usize,
    /// Doorway nodes (step b).
    pub doorway_nodes: usize,
    /// Doorways with no navigable cell within `doorway_snap_m` (no node).
    pub doorways_unplaced: usize,
    /// Free-space group nodes (step c).
    pub free_space_nodes: usize,
    /// Free-space samples drawn, all rounds.
    pub free_space_samples: usize,
    /// Bridge nodes (step e).
    pub bridge_nodes: usize,
    /// Nodes added to shorten routes (kind `Bridge`, step 7 of [`build_path_graph_with_stats`]).
    pub shortcut_nodes: usize,
    /// Approach nodes (step 4b): beside objects no node saw from within `approach_radius_m`.
    pub approach_nodes: usize,
    /// Objects that wanted an approach node but have no navigable cell within
    /// `approach_radius_m` that sees them (the middle of a large bed, a box on a high shelf
    /// behind a table).
    pub approach_unplaced: usize,
    /// Nodes merged into a near neighbour (step 7b), removed from the counts above' total.
    pub merged_nodes: usize,
    /// Edges.
    pub edges: usize,
    /// Connected components of the finished graph (1 when the graph is connected; more only
    /// when parts of the navigable floor are not joined by any free-space path, passages
    /// included).
    pub components: usize,
    /// Narrow passages opened to join regions of the free space (`passage_clearance_m`).
    pub passages: usize,
    /// Navigable cells below the robot's clearance (the passages' cells).
    pub passage_cells: usize,
    /// Navigable cells of the grid.
    pub navigable_cells: usize,
    /// Navigable cells in sight of a node within `coverage_radius_m` (by the construction's ray
    /// casting).
    pub covered_cells: usize,
    /// Trajectory poses skipped (not finite, or no navigable cell within `trajectory_snap_m`).
    pub poses_skipped: usize,
}

/// Builds the path graph (paper §III-C); see [`build_path_graph_with_stats`].
pub fn build_path_graph(
    scene: &SceneGraph,
    map: &MapResult,
    cfg: &PathGraphConfig,
) -> Result<PathGraph, PathGraphError> {
    build_path_graph_with_stats(scene, map, cfg).map(|(g, _)| g)
}

/// The footprints of the mapped objects that block traversal (`cfg.furniture_blocks`), in
/// object order: each floor-standing object (box bottom within `cfg.furniture_base_height_m`
/// of the floor), and each object it carries whose box bottom lies less than
/// `cfg.obstacle_height_m` above the floor (a regular object with a floor-standing object
/// among its supporters). The carried things mark their furniture where its own box came out
/// partial: a depth camera sees a table's top and front edge, a bed's near side, a counter in
/// pieces, and the mug, toaster or pillow on it stands over the rest.
pub fn blocking_boxes(scene: &SceneGraph, map: &MapResult, cfg: &PathGraphConfig) -> Vec<FloorBox> {
    if !cfg.furniture_blocks {
        return Vec::new();
    }
    let floor_z = floor_z(&map.structure_points).unwrap_or_else(|| {
        scene
            .objects
            .iter()
            .map(|o| o.bbox_min[2])
            .filter(|z| z.is_finite())
            .fold(0.0, f64::min)
    });
    let base = |o: &SceneObject| o.bbox_min[2] - floor_z;
    let floor_standing: BTreeSet<ObjectId> = scene
        .objects
        .iter()
        .filter(|o| base(o) <= cfg.furniture_base_height_m)
        .map(|o| o.id)
        .collect();
    let carried = |o: &SceneObject| {
        base(o) < cfg.obstacle_height_m
            && o.supporters.iter().any(|(s, _)| floor_standing.contains(s))
    };
    scene
        .objects
        .iter()
        .filter(|o| floor_standing.contains(&o.id) || carried(o))
        .map(|o| FloorBox {
            min_xy_m: [o.bbox_min[0], o.bbox_min[1]],
            max_xy_m: [o.bbox_max[0], o.bbox_max[1]],
        })
        .collect()
}

/// The floor height: the centre of the most populated 5 cm height bin of the structure points
/// (ties: the lower bin), as [`crate::scene_graph::estimate_floor_z`] defines it, counted in an
/// array over ±10 m (points beyond are ignored) rather than a tree: the map holds ~10⁵ points
/// and this runs on every build.
pub(crate) fn floor_z(points: &[[f32; 3]]) -> Option<f64> {
    const BINS: usize = 400;
    let mut count = vec![0u32; BINS];
    for p in points {
        let z = f64::from(p[2]);
        if z.is_finite() && z.abs() < 10.0 {
            let b = (z / 0.05).floor() as i64 + (BINS / 2) as i64;
            if (0..BINS as i64).contains(&b) {
                count[b as usize] += 1;
            }
        }
    }
    let mut best: Option<(usize, u32)> = None;
    for (b, &n) in count.iter().enumerate() {
        if n > 0 && best.is_none_or(|(_, m)| n > m) {
            best = Some((b, n));
        }
    }
    best.map(|(b, _)| (b as f64 - (BINS / 2) as f64 + 0.5) * 0.05)
}

/// The trajectory positions (m, world xy) of the map's frames; non-finite ones are dropped.
pub fn trajectory_xy(map: &MapResult) -> Vec<[f64; 2]> {
    map.frames
        .iter()
        .map(|f| {
            [
                f.world_from_base.translation[0],
                f.world_from_base.translation[1],
            ]
        })
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .collect()
}

/// The traversability layers the graph is built on (exposed for evaluation and rendering).
pub fn traversability(
    scene: &SceneGraph,
    map: &MapResult,
    cfg: &PathGraphConfig,
) -> Result<Traversability, PathGraphError> {
    cfg.validate()?;
    check_scene(scene)?;
    let traj = trajectory_xy(map);
    Ok(Traversability::with_passages(
        scene,
        &blocking_boxes(scene, map, cfg),
        &traj,
        cfg.robot_radius_m,
        cfg.trajectory_snap_m,
        &Passages {
            clearance_m: cfg.passage_clearance_m,
            min_region_m2: cfg.passage_min_region_m2,
        },
    ))
}

fn check_scene(scene: &SceneGraph) -> Result<(), PathGraphError> {
    let spec = scene.grid.spec;
    if scene.grid.cells.len() != spec.width.saturating_mul(spec.height)
        || !(spec.resolution_m.is_finite() && spec.resolution_m > 0.0)
        || !(spec.origin_xy_m[0].is_finite() && spec.origin_xy_m[1].is_finite())
    {
        return Err(PathGraphError::Grid {
            len: scene.grid.cells.len(),
            width: spec.width,
            height: spec.height,
            resolution_m: spec.resolution_m,
        });
    }
    if scene.room_of_cell.len() != scene.grid.cells.len() {
        return Err(PathGraphError::RoomTable {
            len: scene.room_of_cell.len(),
            cells: scene.grid.cells.len(),
        });
    }
    for (index, o) in scene.objects.iter().enumerate() {
        if o.id.index() != index {
            return Err(PathGraphError::ObjectIds { index, id: o.id.0 });
        }
    }
    Ok(())
}

/// Nodes under construction: kind, cell, view set.
struct Nodes {
    kind: Vec<NavNodeKind>,
    cell: Vec<usize>,
    view: Vec<Vec<usize>>,
    /// Per grid cell, the node there (`u32::MAX`: none): nodes sit at cell centres, one per cell.
    at_cell: Vec<u32>,
}

impl Nodes {
    fn add(&mut self, kind: NavNodeKind, cell: usize, view: Vec<usize>) -> Option<usize> {
        if self.at_cell[cell] != u32::MAX {
            return None;
        }
        let id = self.kind.len();
        self.at_cell[cell] = id as u32;
        self.kind.push(kind);
        self.cell.push(cell);
        self.view.push(view);
        Some(id)
    }
}

/// Builds the traversability navigation graph (paper §III-C, design.md §4.3).
///
/// Steps, each citing the paper:
/// 1. **Traversability** ([`Traversability`]): free cells of the scene graph's grid minus
///    furniture and the things it carries ([`blocking_boxes`]), with the robot radius as
///    clearance, connected to the trajectory.
/// 2. **Doorway nodes** ("doorway regions between rooms are explicitly inserted"): one per
///    doorway of `scene`, at the navigable cell nearest its centre.
/// 3. **Trajectory nodes** ("obtained from the recorded robot poses; a new node is added when
///    the surrounding view differs significantly from the previous node"): along the frames'
///    poses, a node where the view similarity `|V ∩ V_last| / |V ∪ V_last|` to the last node
///    drops below `view_similarity_threshold`. The view set `V` of a place is the objects in
///    line of sight within `snapshot_range_m` on the grid — panoramic, like the snapshot the node
///    stores — rather than a frame's camera detections, which change with the heading while
///    the robot turns on the spot. A place whose view is still similar to a node within
///    `revisit_radius_m` returns to that node instead of duplicating it.
/// 4. **Free-space nodes** ("for free-space regions not sufficiently covered, we randomly sample
///    candidate positions and group them according to view similarity; the mean position of each
///    group is selected"): navigable cells no node sees within `coverage_radius_m` are sampled
///    (`ChaCha8Rng`, `seed`); a sample joins the first group whose first sample is within
///    `group_radius_m`, in clear straight view (connectivity), and of view similarity at least
///    `group_similarity_threshold`; each group's mean, moved to the nearest navigable cell, is a
///    node. Repeated for `free_space_rounds` rounds over what is still uncovered.
///
///    Then **approach nodes** (4b, beyond the paper): an object that no node sees from within
///    `approach_radius_m` of its centroid gets a node at the nearest navigable cell within that
///    distance that has `approach_clearance_m` and sees it, so that its goal node is one a
///    robot can reach it from (the paper's goal-node protocol stops there).
/// 5. **Edges** ("when the straight-line path is collision-free"): every pair of nodes at most
///    `max_edge_length_m` apart whose segment passes [`Traversability::segment_clear`].
/// 6. **Bridging** ("additional nodes are inserted between neighbouring components"): while the
///    graph has several components, the shortest free-space path from the largest one to the
///    nearest node of another is walked, and bridge nodes are placed greedily at the farthest
///    path cell still in clear straight view of the previous node; their edges are added.
/// 7. **Shortcuts**: where a route through the graph is more than `shortcut_ratio` times the
///    free-space shortest path between two nodes within `shortcut_radius_m`, the bends of the
///    free-space path become nodes (kind `Bridge`: inserted along a free-space path), for
///    `shortcut_rounds` rounds.
///
///    Then **thinning** (7b): a node closer than `min_node_spacing_m` to a node of higher rank
///    (doorway > trajectory > approach > free space > bridge, then lower id) is merged into it
///    when each of its neighbours stays as close to the keeper as through it: by a new
///    collision-free edge of at most `max_edge_length_m`, or by a path of the graph (avoiding
///    the merged node) at most 2 × `min_node_spacing_m` longer. Nodes are visited lowest rank first, so bends that bridging
///    and shortcuts left side by side at one corner collapse into one.
/// 8. **Snapshots, rooms and goals** (design.md §4.3 step 6): each node's distinctive visible
///    objects ([`snapshot`]), its room (`scene.room_at_m`), and per object the closest node that
///    sees it.
///
/// Nodes sit at cell centres (≤ 3.5 cm from the pose at 5 cm cells), one per cell, so that the
/// segment between two 8-adjacent navigable cells is always clear: bridging then succeeds
/// wherever a free-space path exists.
///
/// # Arguments
/// - `scene`: the scene graph (grid, rooms, doorways, objects; object ids dense).
/// - `map`: the mapper's result (its frames' poses are the trajectory).
/// - `cfg`: settings.
///
/// # Returns
/// The graph (ids dense; doorway nodes first, then trajectory, free-space and bridge nodes;
/// edges sorted) and what the construction did. The result is the same at any thread count.
///
/// # Errors
/// A bad setting, an inconsistent scene graph, or no trajectory pose on navigable floor.
///
/// # Complexity
/// O(cells log cells) for the grid layers and bridging, O(poses · objects in range · range /
/// resolution) for the views, O(nodes · nodes within `max_edge_length_m` · length / resolution)
/// for the edges.
pub fn build_path_graph_with_stats(
    scene: &SceneGraph,
    map: &MapResult,
    cfg: &PathGraphConfig,
) -> Result<(PathGraph, PathGraphStats), PathGraphError> {
    let trav = traversability(scene, map, cfg)?;
    let navigable_cells = trav.navigable_count();
    if navigable_cells == 0 {
        return Err(PathGraphError::NoNavigableSpace {
            frames: map.frames.len(),
            snap_m: cfg.trajectory_snap_m,
            radius_m: cfg.robot_radius_m,
        });
    }
    let mut b = Builder {
        objects: ObjectIndex::new(&scene.objects, cfg.snapshot_range_m),
        trav: &trav,
        cfg,
        nodes: Nodes {
            kind: Vec::new(),
            cell: Vec::new(),
            view: Vec::new(),
            at_cell: vec![u32::MAX; trav.spec.len()],
        },
        edges: Vec::new(),
        stats: PathGraphStats {
            navigable_cells,
            ..Default::default()
        },
    };
    b.add_doorway_nodes(scene);
    b.add_trajectory_nodes(map);
    let covered = b.add_free_space_nodes();
    b.add_approach_nodes(scene);
    b.edges = edges_among(&trav, &b.nodes.cell, 0, cfg.max_edge_length_m);
    b.bridge_components();
    b.add_shortcuts();
    let Builder {
        nodes,
        edges,
        mut stats,
        ..
    } = b;
    // Step 7b: thin near-duplicate nodes.
    let (nodes, edges) = thin_nodes(&trav, nodes, edges, cfg, &mut stats);
    stats.edges = edges.len();
    stats.components = components(nodes.cell.len(), &edges)
        .into_iter()
        .max()
        .map_or(0, |m| m + 1);
    stats.passages = trav.passage_count;
    stats.passage_cells = trav.passage.iter().filter(|&&p| p).count();
    stats.covered_cells = (0..trav.spec.len())
        .filter(|&i| trav.navigable[i] && covered[i])
        .count();
    let graph = finish_nodes(&trav, scene, nodes, edges, cfg);
    Ok((graph, stats))
}

/// The path graph under construction: what each step of [`build_path_graph_with_stats`] reads
/// and extends.
struct Builder<'a> {
    trav: &'a Traversability,
    objects: ObjectIndex,
    cfg: &'a PathGraphConfig,
    nodes: Nodes,
    edges: Vec<NavEdge>,
    stats: PathGraphStats,
}

impl Builder<'_> {
    /// The objects in line of sight of `cell` within the snapshot range (a place's view set).
    fn view_at(&self, cell: usize) -> Vec<usize> {
        self.objects.visible_from(
            self.trav,
            self.trav.center_of(cell),
            self.cfg.snapshot_range_m,
            self.cfg.sight_tolerance_m,
        )
    }

    /// The view sets of the nodes from `first` on (added without one), in parallel.
    fn fill_views_from(&mut self, first: usize) {
        let views: Vec<Vec<usize>> = self.nodes.cell[first..]
            .par_iter()
            .map(|&c| self.view_at(c))
            .collect();
        for (k, v) in views.into_iter().enumerate() {
            self.nodes.view[first + k] = v;
        }
    }

    /// The edges of the nodes from `first` on, merged into the sorted, duplicate-free list.
    fn add_edges_from(&mut self, first: usize) {
        let more = edges_among(
            self.trav,
            &self.nodes.cell,
            first,
            self.cfg.max_edge_length_m,
        );
        self.edges.extend(more);
        self.sort_edges();
    }

    fn sort_edges(&mut self) {
        self.edges.sort_by_key(|x| (x.a, x.b));
        self.edges.dedup_by(|x, y| (x.a, x.b) == (y.a, y.b));
    }

    /// Step 2: a node at the navigable cell nearest each doorway's centre.
    fn add_doorway_nodes(&mut self, scene: &SceneGraph) {
        let (trav, cfg) = (self.trav, self.cfg);
        let door_cells: Vec<Option<usize>> = scene
            .doorways
            .iter()
            .map(|d| trav.nearest_navigable(d.center_xy_m, cfg.doorway_snap_m))
            .collect();
        let door_views: Vec<Vec<usize>> = door_cells
            .par_iter()
            .map(|c| c.map(|c| self.view_at(c)).unwrap_or_default())
            .collect();
        for (c, v) in door_cells.iter().zip(door_views) {
            match c {
                Some(c) => {
                    if self.nodes.add(NavNodeKind::Doorway, *c, v).is_some() {
                        self.stats.doorway_nodes += 1;
                    }
                }
                None => self.stats.doorways_unplaced += 1,
            }
        }
    }

    /// Step 3: trajectory nodes where the view changes.
    fn add_trajectory_nodes(&mut self, map: &MapResult) {
        let (trav, cfg) = (self.trav, self.cfg);
        let traj = trajectory_xy(map);
        // Consecutive poses within `PLACE_STEP_M` of the last place (turning on the spot, or
        // creeping) are one place: the view of a place changes little over a decimetre, and
        // every place costs a visibility query.
        const PLACE_STEP_M: f64 = 0.1;
        let mut places: Vec<usize> = Vec::new();
        for p in &traj {
            let cell = trav
                .spec
                .cell_of(p[0], p[1])
                .map(|(x, y)| trav.spec.index(x, y))
                .filter(|&i| trav.navigable[i])
                .or_else(|| trav.nearest_navigable(*p, cfg.trajectory_snap_m));
            match cell {
                Some(c)
                    if places.last().is_none_or(|&l| {
                        let (a, b) = (trav.center_of(l), trav.center_of(c));
                        norm_xy(a[0] - b[0], a[1] - b[1]) >= PLACE_STEP_M
                    }) =>
                {
                    places.push(c)
                }
                Some(_) => {}
                None => self.stats.poses_skipped += 1,
            }
        }
        self.stats.poses_skipped += map.frames.len() - traj.len();
        let place_views: Vec<Vec<usize>> = places.par_iter().map(|&c| self.view_at(c)).collect();
        let nodes = &mut self.nodes;
        let mut last: Option<usize> = None;
        for (&cell, view) in places.iter().zip(place_views) {
            if let Some(l) = last
                && (nodes.cell[l] == cell
                    || view_similarity(&view, &nodes.view[l]) >= cfg.view_similarity_threshold)
            {
                continue;
            }
            // The view changed (or this is the first place): return to a similar node nearby,
            // if any (best similarity, then nearest, then lowest id), else add one.
            let here = trav.center_of(cell);
            let mut best: Option<(f64, f64, usize)> = None;
            for (i, &c) in nodes.cell.iter().enumerate() {
                let q = trav.center_of(c);
                let d = norm_xy(q[0] - here[0], q[1] - here[1]);
                if d > cfg.revisit_radius_m {
                    continue;
                }
                let s = view_similarity(&view, &nodes.view[i]);
                if s >= cfg.view_similarity_threshold
                    && best.is_none_or(|(bs, bd, _)| s > bs || (s == bs && d < bd))
                {
                    best = Some((s, d, i));
                }
            }
            if let Some((_, _, i)) = best {
                last = Some(i);
                continue;
            }
            match nodes.add(NavNodeKind::Trajectory, cell, view) {
                Some(i) => {
                    self.stats.trajectory_nodes += 1;
                    last = Some(i);
                }
                None => last = Some(nodes.at_cell[cell] as usize),
            }
        }
    }

    /// Step 4: free-space nodes where no node sees; returns the coverage mask (navigable cells
    /// some node sees within `coverage_radius_m`).
    fn add_free_space_nodes(&mut self) -> Vec<bool> {
        let (trav, cfg) = (self.trav, self.cfg);
        let rays = ((std::f64::consts::TAU * cfg.coverage_radius_m / trav.spec.resolution_m) * 1.5)
            .ceil()
            .max(8.0) as usize;
        let mut covered = vec![false; trav.spec.len()];
        // Sequential: marking is cheap (rays × radius cells per node), and one shared mask needs
        // no merging.
        let mark = |covered: &mut Vec<bool>, cells: &[usize]| {
            for &c in cells {
                trav.mark_in_sight(trav.center_of(c), cfg.coverage_radius_m, rays, covered);
            }
        };
        mark(&mut covered, &self.nodes.cell);
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let cell_area = trav.spec.resolution_m * trav.spec.resolution_m;
        for _round in 0..cfg.free_space_rounds {
            let mut uncovered: Vec<usize> = (0..trav.spec.len())
                .filter(|&i| trav.navigable[i] && !covered[i])
                .collect();
            if uncovered.is_empty() {
                break;
            }
            let want = (uncovered.len() as f64 * cell_area * cfg.free_space_samples_per_m2).ceil();
            let count = (want as usize)
                .min(cfg.max_free_space_samples)
                .min(uncovered.len())
                .max(1);
            // Partial Fisher–Yates: `count` distinct cells in random order.
            for k in 0..count {
                let j = rng.random_range(k..uncovered.len());
                uncovered.swap(k, j);
            }
            let samples = &uncovered[..count];
            self.stats.free_space_samples += count;
            let views: Vec<Vec<usize>> = samples.par_iter().map(|&c| self.view_at(c)).collect();
            // Greedy grouping: (first sample, members).
            let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
            for (k, &c) in samples.iter().enumerate() {
                let p = trav.center_of(c);
                let g = groups.iter().position(|(first, _)| {
                    let q = trav.center_of(samples[*first]);
                    norm_xy(q[0] - p[0], q[1] - p[1]) <= cfg.group_radius_m
                        && view_similarity(&views[k], &views[*first])
                            >= cfg.group_similarity_threshold
                        && trav.segment_clear(q, p)
                });
                match g {
                    Some(g) => groups[g].1.push(k),
                    None => groups.push((k, vec![k])),
                }
            }
            let first_new = self.nodes.cell.len();
            for (_, members) in &groups {
                let n = members.len() as f64;
                let mean = members.iter().fold([0.0, 0.0], |s, &k| {
                    let p = trav.center_of(samples[k]);
                    [s[0] + p[0] / n, s[1] + p[1] / n]
                });
                if let Some(c) = trav.nearest_navigable(mean, cfg.group_radius_m)
                    && self.nodes.at_cell[c] == u32::MAX
                {
                    self.nodes.add(NavNodeKind::FreeSpace, c, Vec::new());
                    self.stats.free_space_nodes += 1;
                }
            }
            self.fill_views_from(first_new);
            mark(&mut covered, &self.nodes.cell[first_new..]);
        }
        covered
    }

    /// Step 4b (beyond the paper): an approach node beside each object that no node sees from
    /// within `approach_radius_m`, in object id order; a node added for one object counts for
    /// every object it sees within the radius.
    fn add_approach_nodes(&mut self, scene: &SceneGraph) {
        /// Candidate cells tried per object, nearest first, before it counts as unplaced: a
        /// bound on the line-of-sight queries (the nearest cells of an object against a wall
        /// can lie behind it, in the next room).
        const MAX_TRIES: usize = 24;
        let (trav, cfg) = (self.trav, self.cfg);
        let r = cfg.approach_radius_m;
        if r <= 0.0 || scene.objects.is_empty() {
            return;
        }
        let centroid = |o: usize| {
            let c = scene.objects[o].centroid;
            [c[0], c[1]]
        };
        // Per object, the distance (m) from its centroid to the nearest node that sees it.
        let mut nearest = vec![f64::INFINITY; scene.objects.len()];
        let see = |nearest: &mut [f64], cell: usize, view: &[usize]| {
            let p = trav.center_of(cell);
            for &o in view {
                let c = centroid(o);
                nearest[o] = nearest[o].min(norm_xy(c[0] - p[0], c[1] - p[1]));
            }
        };
        for (cell, view) in self.nodes.cell.iter().zip(&self.nodes.view) {
            see(&mut nearest, *cell, view);
        }
        let wanted: Vec<usize> = (0..scene.objects.len())
            .filter(|&o| nearest[o] > r)
            .collect();
        // Per wanted object, the nearest navigable cell within `r` that sees it, and its view
        // (in parallel; the choice below is sequential, in object order).
        let found: Vec<Option<(usize, Vec<usize>)>> = wanted
            .par_iter()
            .map(|&o| {
                let c = centroid(o);
                let spec = &trav.spec;
                let res = spec.resolution_m;
                let k = (r / res).ceil() as i64 + 1;
                let cx = ((c[0] - spec.origin_xy_m[0]) / res).floor() as i64;
                let cy = ((c[1] - spec.origin_xy_m[1]) / res).floor() as i64;
                let mut cells: Vec<(f64, usize)> = Vec::new();
                for iy in (cy - k).max(0)..=(cy + k).min(spec.height as i64 - 1) {
                    for ix in (cx - k).max(0)..=(cx + k).min(spec.width as i64 - 1) {
                        let i = spec.index(ix as usize, iy as usize);
                        if !trav.navigable[i]
                            || f64::from(trav.clearance_m[i]) < cfg.approach_clearance_m
                        {
                            continue;
                        }
                        let q = trav.center_of(i);
                        let d = norm_xy(q[0] - c[0], q[1] - c[1]);
                        if d <= r {
                            cells.push((d, i));
                        }
                    }
                }
                cells.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                cells.iter().take(MAX_TRIES).find_map(|&(_, i)| {
                    let view = self.view_at(i);
                    view.contains(&o).then_some((i, view))
                })
            })
            .collect();
        for (&o, found) in wanted.iter().zip(found) {
            if nearest[o] <= r {
                continue; // an approach node added for an earlier object sees it
            }
            match found {
                Some((cell, view)) => {
                    see(&mut nearest, cell, &view);
                    if self.nodes.add(NavNodeKind::Approach, cell, view).is_some() {
                        self.stats.approach_nodes += 1;
                    }
                }
                None => self.stats.approach_unplaced += 1,
            }
        }
    }

    /// Step 6: while the graph has several components, bridge nodes along the shortest
    /// free-space path from the largest one to the nearest node of another.
    fn bridge_components(&mut self) {
        let (trav, cfg) = (self.trav, self.cfg);
        loop {
            let comp = components(self.nodes.cell.len(), &self.edges);
            let count = comp.iter().copied().max().map_or(0, |m| m + 1);
            self.stats.components = count;
            if count <= 1 {
                return;
            }
            let mut sizes = vec![0usize; count];
            for &c in &comp {
                sizes[c] += 1;
            }
            // Largest component; ties by lowest label (components are labelled by lowest node
            // id).
            let main = (0..count)
                .max_by(|&a, &b| sizes[a].cmp(&sizes[b]).then(b.cmp(&a)))
                .unwrap_or(0);
            let sources: Vec<usize> = (0..self.nodes.cell.len())
                .filter(|&i| comp[i] == main)
                .map(|i| self.nodes.cell[i])
                .collect();
            let at_cell = &self.nodes.at_cell;
            let path = trav.shortest_path_to(&sources, |c| {
                at_cell[c] != u32::MAX && comp[at_cell[c] as usize] != main
            });
            // No other component is reachable through free space: the count stands.
            let Some((path, _)) = path else {
                return;
            };
            let first_new = self.nodes.cell.len();
            let pts: Vec<[f64; 2]> = path.iter().map(|&c| trav.center_of(c)).collect();
            let keep = trav.pull(&pts, cfg.max_edge_length_m);
            let last_i = path.len() - 1;
            for &k in &keep[1..keep.len().saturating_sub(1)] {
                if self
                    .nodes
                    .add(NavNodeKind::Bridge, path[k], Vec::new())
                    .is_some()
                {
                    self.stats.bridge_nodes += 1;
                }
            }
            let added = self.nodes.cell.len() - first_new;
            self.fill_views_from(first_new);
            if added == 0 {
                // The path joins two nodes in direct clear view but longer than an edge may be
                // (cannot happen: the scan stops at the edge length), or at the same cell: add
                // the edge from the path's ends directly.
                let (s, t) = (
                    self.nodes.at_cell[path[0]] as usize,
                    self.nodes.at_cell[path[last_i]] as usize,
                );
                let (ps, pt) = (trav.center_of(path[0]), trav.center_of(path[last_i]));
                self.edges.push(edge(s, t, ps, pt));
                self.sort_edges();
            } else {
                self.add_edges_from(first_new);
            }
        }
    }

    /// Step 7: nodes at the bends of free-space paths that the graph's routes detour around.
    /// Routes only get shorter as nodes are added, so a later round re-checks only the nodes
    /// that had a bad route and the nodes just added (against every node).
    fn add_shortcuts(&mut self) {
        let (trav, cfg) = (self.trav, self.cfg);
        let mut active: Vec<bool> = vec![true; self.nodes.cell.len()];
        for round in 0..cfg.shortcut_rounds {
            let first_new = self.nodes.cell.len();
            let proposals =
                shortcut_proposals(trav, &self.nodes.cell, &self.edges, cfg, &active, round > 0);
            active = proposals.iter().map(|p| !p.is_empty()).collect();
            for chain in proposals {
                // The chain's ends are nodes; each bend becomes a node, unless a node already
                // lies within `shortcut_merge_m` in clear view of the chain's previous and next
                // points (it then serves as the bend).
                let mut prev_p = match chain.first() {
                    Some(&c) => trav.center_of(c),
                    None => continue,
                };
                for k in 1..chain.len().saturating_sub(1) {
                    let p = trav.center_of(chain[k]);
                    let next_p = trav.center_of(chain[k + 1]);
                    let substitute = self
                        .nodes
                        .cell
                        .iter()
                        .map(|&q| trav.center_of(q))
                        .find(|q| {
                            norm_xy(q[0] - p[0], q[1] - p[1]) < cfg.shortcut_merge_m
                                && trav.segment_clear(prev_p, *q)
                                && trav.segment_clear(*q, next_p)
                        });
                    match substitute {
                        Some(q) => prev_p = q,
                        None => {
                            if self
                                .nodes
                                .add(NavNodeKind::Bridge, chain[k], Vec::new())
                                .is_some()
                            {
                                self.stats.shortcut_nodes += 1;
                            }
                            prev_p = p;
                        }
                    }
                }
            }
            if self.nodes.cell.len() == first_new {
                return;
            }
            active.resize(self.nodes.cell.len(), true);
            self.fill_views_from(first_new);
            self.add_edges_from(first_new);
        }
    }
}

/// Step 8: each node's snapshot ([`snapshot`]) and room, and per object the closest node that
/// sees it.
fn finish_nodes(
    trav: &Traversability,
    scene: &SceneGraph,
    nodes: Nodes,
    edges: Vec<NavEdge>,
    cfg: &PathGraphConfig,
) -> PathGraph {
    let positions: Vec<[f64; 2]> = nodes.cell.iter().map(|&c| trav.center_of(c)).collect();
    let snapshots: Vec<_> = (0..positions.len())
        .into_par_iter()
        .map(|i| {
            snapshot(
                positions[i],
                &nodes.view[i],
                &scene.objects,
                cfg.distinct_cosine,
            )
        })
        .collect();
    let mut goal: Vec<Option<(f64, usize)>> = vec![None; scene.objects.len()];
    for (i, view) in nodes.view.iter().enumerate() {
        for &o in view {
            let c = scene.objects[o].centroid;
            let d = norm_xy(c[0] - positions[i][0], c[1] - positions[i][1]);
            if goal[o].is_none_or(|(bd, _)| d < bd) {
                goal[o] = Some((d, i));
            }
        }
    }
    let graph_nodes: Vec<NavNode> = snapshots
        .into_iter()
        .enumerate()
        .map(|(i, snapshot)| NavNode {
            id: NavNodeId(i as u32),
            kind: nodes.kind[i],
            position_xy_m: positions[i],
            room: scene.room_at_m(positions[i][0], positions[i][1]),
            snapshot,
        })
        .collect();
    PathGraph {
        nodes: graph_nodes,
        edges,
        object_goals: goal
            .into_iter()
            .map(|g| g.map(|(_, i)| NavNodeId(i as u32)))
            .collect(),
    }
}

/// Per node, the cells where nodes would shorten its worst route (paper §III-C leaves route
/// quality to the sampling; this step makes it explicit): the grid distances from the node to
/// every node within `shortcut_radius_m` are compared with the graph's; for the node pair whose
/// graph path exceeds `shortcut_ratio` × the free-space path the most, the free-space path is
/// string-pulled and its vertices — the two nodes' cells and the bends between, at obstacle
/// corners — are proposed.
/// Only `active` nodes are sources; pairs are counted once (from the lower id) unless
/// `all_targets`.
///
/// # Complexity
/// O(nodes · k log k) for k cells within the radius, in parallel over nodes.
fn shortcut_proposals(
    trav: &Traversability,
    cells: &[usize],
    edges: &[NavEdge],
    cfg: &PathGraphConfig,
    active: &[bool],
    all_targets: bool,
) -> Vec<Vec<usize>> {
    let n = cells.len();
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for e in edges {
        adj[e.a.index()].push((e.b.index(), e.length_m));
        adj[e.b.index()].push((e.a.index(), e.length_m));
    }
    let limit = cfg.shortcut_radius_m;
    (0..n)
        .into_par_iter()
        .map(|s| {
            if !active[s] {
                return Vec::new();
            }
            let (grid, prev) = trav.distances_from(cells[s], limit);
            let graph = graph_distances(&adj, s, limit * 2.0 * cfg.shortcut_ratio.max(1.0));
            // Worst pair by excess over the ratio, checked against the string-pulled length
            // (the 8-connected distance overestimates the free-space one by up to 8 %).
            let first = if all_targets { 0 } else { s + 1 };
            let mut cands: Vec<(f64, usize)> = (first..n)
                .filter(|&t| t != s)
                .filter_map(|t| {
                    let g = grid[cells[t]];
                    (g.is_finite() && g > 0.0 && graph[t] > cfg.shortcut_ratio * g * 0.92)
                        .then(|| (graph[t] - g, t))
                })
                .collect();
            cands.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            for &(_, t) in cands.iter().take(4) {
                let mut path = vec![cells[t]];
                while let Some(&c) = path.last() {
                    let p = prev[c];
                    if p == u32::MAX {
                        break;
                    }
                    path.push(p as usize);
                }
                path.reverse();
                let pts: Vec<[f64; 2]> = path.iter().map(|&c| trav.center_of(c)).collect();
                let keep = trav.pull(&pts, cfg.max_edge_length_m);
                let pulled: f64 = keep
                    .windows(2)
                    .map(|w| norm_xy(pts[w[0]][0] - pts[w[1]][0], pts[w[0]][1] - pts[w[1]][1]))
                    .sum();
                if graph[t] > cfg.shortcut_ratio * pulled {
                    return keep.iter().map(|&k| path[k]).collect();
                }
            }
            Vec::new()
        })
        .collect()
}

/// Graph shortest-path lengths from `source` (Dijkstra over edge lengths), up to `max_m`.
fn graph_distances(adj: &[Vec<(usize, f64)>], source: usize, max_m: f64) -> Vec<f64> {
    use std::cmp::Reverse;
    let mut dist = vec![f64::INFINITY; adj.len()];
    let mut heap = std::collections::BinaryHeap::new();
    dist[source] = 0.0;
    heap.push(Reverse((crate::ordered::OrdF64(0.0), source)));
    while let Some(Reverse((crate::ordered::OrdF64(d), i))) = heap.pop() {
        if d > dist[i] {
            continue;
        }
        for &(j, w) in &adj[i] {
            let nd = d + w;
            if nd < dist[j] && nd <= max_m {
                dist[j] = nd;
                heap.push(Reverse((crate::ordered::OrdF64(nd), j)));
            }
        }
    }
    dist
}

/// Step 7b of [`build_path_graph_with_stats`]: merges near-duplicate nodes; returns the nodes
/// and edges with ids compacted (order kept).
///
/// # Complexity
/// O(n² + merges · degree · edge raster) for n nodes.
fn thin_nodes(
    trav: &Traversability,
    nodes: Nodes,
    edges: Vec<NavEdge>,
    cfg: &PathGraphConfig,
    stats: &mut PathGraphStats,
) -> (Nodes, Vec<NavEdge>) {
    let n = nodes.cell.len();
    if cfg.min_node_spacing_m <= 0.0 || n < 2 {
        return (nodes, edges);
    }
    let rank = |k: NavNodeKind| match k {
        NavNodeKind::Doorway => 0u8,
        NavNodeKind::Trajectory => 1,
        NavNodeKind::Approach => 2,
        NavNodeKind::FreeSpace => 3,
        NavNodeKind::Bridge => 4,
    };
    let pos: Vec<[f64; 2]> = nodes.cell.iter().map(|&c| trav.center_of(c)).collect();
    let dist = |a: usize, b: usize| norm_xy(pos[a][0] - pos[b][0], pos[a][1] - pos[b][1]);
    let mut adj: Vec<std::collections::BTreeSet<usize>> = vec![Default::default(); n];
    for e in &edges {
        adj[e.a.index()].insert(e.b.index());
        adj[e.b.index()].insert(e.a.index());
    }
    let mut alive = vec![true; n];
    // Lowest rank first, then highest id first.
    let mut order: Vec<usize> = (0..n).filter(|&i| rank(nodes.kind[i]) > 0).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(rank(nodes.kind[i])), std::cmp::Reverse(i)));
    for b in order {
        let outranks = |a: usize| (rank(nodes.kind[a]), a) < (rank(nodes.kind[b]), b);
        let mut keepers: Vec<(f64, usize)> = (0..n)
            .filter(|&a| a != b && alive[a] && outranks(a))
            .map(|a| (dist(a, b), a))
            .filter(|(d, _)| *d < cfg.min_node_spacing_m)
            .collect();
        keepers.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        for (_, a) in keepers {
            // Each neighbour m of b must stay as close to a as through b: by a new straight
            // edge a–m, or by a path that avoids b and is at most `slack` longer than a–b–m.
            let slack = 2.0 * cfg.min_node_spacing_m;
            let mut direct = Vec::new();
            let mut via_graph = Vec::new();
            for &m in adj[b].iter().filter(|&&m| m != a) {
                if adj[a].contains(&m)
                    || (dist(a, m) <= cfg.max_edge_length_m && trav.segment_clear(pos[a], pos[m]))
                {
                    direct.push(m);
                } else {
                    via_graph.push(m);
                }
            }
            if !via_graph.is_empty() {
                let limit = via_graph
                    .iter()
                    .map(|&m| dist(a, b) + dist(b, m) + slack)
                    .fold(0.0, f64::max);
                let d = bounded_distances(&adj, &alive, &dist, a, b, limit);
                let ok = via_graph.iter().all(|&m| {
                    d.get(&m)
                        .is_some_and(|&x| x <= dist(a, b) + dist(b, m) + slack)
                });
                if !ok {
                    continue;
                }
            }
            let moved: Vec<usize> = adj[b].iter().copied().collect();
            for m in moved {
                adj[m].remove(&b);
            }
            for m in direct {
                adj[m].insert(a);
                adj[a].insert(m);
            }
            adj[b].clear();
            alive[b] = false;
            stats.merged_nodes += 1;
            break;
        }
    }
    if alive.iter().all(|&x| x) {
        return (nodes, edges);
    }
    let mut new_id = vec![usize::MAX; n];
    let mut out = Nodes {
        kind: Vec::new(),
        cell: Vec::new(),
        view: Vec::new(),
        at_cell: nodes.at_cell,
    };
    let mut view = nodes.view;
    for i in 0..n {
        if alive[i] {
            new_id[i] = out.kind.len();
            out.kind.push(nodes.kind[i]);
            out.cell.push(nodes.cell[i]);
            out.view.push(std::mem::take(&mut view[i]));
        } else {
            out.at_cell[nodes.cell[i]] = u32::MAX;
        }
    }
    for (i, &c) in out.cell.iter().enumerate() {
        out.at_cell[c] = i as u32;
    }
    let mut new_edges: Vec<NavEdge> = Vec::new();
    for a in 0..n {
        for &m in &adj[a] {
            if a < m && alive[a] && alive[m] {
                new_edges.push(edge(new_id[a], new_id[m], pos[a], pos[m]));
            }
        }
    }
    new_edges.sort_by_key(|x| (x.a, x.b));
    new_edges.dedup_by(|x, y| (x.a, x.b) == (y.a, y.b));
    (out, new_edges)
}

/// Graph distances from `source` over alive nodes other than `skip`, up to `limit` (Dijkstra;
/// nodes farther than `limit` are absent).
fn bounded_distances(
    adj: &[std::collections::BTreeSet<usize>],
    alive: &[bool],
    dist: &dyn Fn(usize, usize) -> f64,
    source: usize,
    skip: usize,
    limit: f64,
) -> BTreeMap<usize, f64> {
    use crate::ordered::OrdF64 as D;
    use std::cmp::Reverse;
    let mut best: BTreeMap<usize, f64> = BTreeMap::new();
    let mut heap = std::collections::BinaryHeap::new();
    best.insert(source, 0.0);
    heap.push(Reverse((D(0.0), source)));
    while let Some(Reverse((D(d), u))) = heap.pop() {
        if best.get(&u).is_some_and(|&x| d > x) {
            continue;
        }
        for &v in &adj[u] {
            if v == skip || !alive[v] {
                continue;
            }
            let nd = d + dist(u, v);
            if nd <= limit && best.get(&v).is_none_or(|&x| nd < x) {
                best.insert(v, nd);
                heap.push(Reverse((D(nd), v)));
            }
        }
    }
    best
}

fn edge(a: usize, b: usize, pa: [f64; 2], pb: [f64; 2]) -> NavEdge {
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    NavEdge {
        a: NavNodeId(a as u32),
        b: NavNodeId(b as u32),
        length_m: norm_xy(pa[0] - pb[0], pa[1] - pb[1]),
    }
}

/// Collision-free edges of at most `max_len_m` between node `i ≥ from` and any node `j < i`
/// (so `from = 0` gives all pairs, and `from = first_new` the edges of the nodes added since),
/// sorted by `(a, b)`.
///
/// # Complexity
/// O(pairs within range · length / resolution); pairs found through buckets of `max_len_m`.
fn edges_among(
    trav: &Traversability,
    cells: &[usize],
    from: usize,
    max_len_m: f64,
) -> Vec<NavEdge> {
    let pos: Vec<[f64; 2]> = cells.iter().map(|&c| trav.center_of(c)).collect();
    let key = |p: [f64; 2]| {
        (
            (p[0] / max_len_m).floor() as i64,
            (p[1] / max_len_m).floor() as i64,
        )
    };
    let mut buckets: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
    for (i, p) in pos.iter().enumerate() {
        buckets.entry(key(*p)).or_default().push(i);
    }
    let mut edges: Vec<NavEdge> = (from..pos.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let (bx, by) = key(pos[i]);
            let mut out = Vec::new();
            for gy in by - 1..=by + 1 {
                for gx in bx - 1..=bx + 1 {
                    let Some(js) = buckets.get(&(gx, gy)) else {
                        continue;
                    };
                    for &j in js {
                        // Each pair once, from its higher end.
                        if j >= i {
                            continue;
                        }
                        let d = norm_xy(pos[i][0] - pos[j][0], pos[i][1] - pos[j][1]);
                        if d <= max_len_m && trav.segment_clear(pos[i], pos[j]) {
                            out.push(edge(i, j, pos[i], pos[j]));
                        }
                    }
                }
            }
            out
        })
        .collect();
    edges.sort_by_key(|x| (x.a, x.b));
    edges
}

/// Component label per node (labels dense from 0, in order of each component's lowest node).
pub(crate) fn components(n: usize, edges: &[NavEdge]) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for e in edges {
        let (a, b) = (e.a.index(), e.b.index());
        if a >= n || b >= n {
            continue;
        }
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut label = vec![usize::MAX; n];
    let mut next = 0;
    (0..n)
        .map(|i| {
            let r = find(&mut parent, i);
            if label[r] == usize::MAX {
                label[r] = next;
                next += 1;
            }
            label[r]
        })
        .collect()
}
