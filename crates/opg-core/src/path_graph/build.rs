//! Building the traversability navigation graph `G_P(V_P, E_P)` (paper §III-C, design.md §4.3).

use super::config::{PathGraphConfig, PathGraphError};
use super::traversability::{FloorBox, Traversability};
use super::visibility::{ObjectIndex, snapshot, view_similarity};
use super::{NavEdge, NavNode, NavNodeKind, PathGraph};
use crate::NavNodeId;
use crate::mapping::MapResult;
use crate::scene_graph::{SceneGraph, estimate_floor_z};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// Edges.
    pub edges: usize,
    /// Connected components after bridging (1 when the graph is connected; more only when parts
    /// of the navigable floor are not joined by any free-space path).
    pub components: usize,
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

/// The floor-standing objects' footprints that block traversal (`cfg.furniture_blocks`).
pub fn blocking_boxes(scene: &SceneGraph, map: &MapResult, cfg: &PathGraphConfig) -> Vec<FloorBox> {
    if !cfg.furniture_blocks {
        return Vec::new();
    }
    let floor_z = estimate_floor_z(&map.structure_points).unwrap_or_else(|| {
        scene
            .objects
            .iter()
            .map(|o| o.bbox_min[2])
            .filter(|z| z.is_finite())
            .fold(0.0, f64::min)
    });
    scene
        .objects
        .iter()
        .filter(|o| o.bbox_min[2] - floor_z <= cfg.furniture_base_height_m)
        .map(|o| FloorBox {
            min_xy_m: [o.bbox_min[0], o.bbox_min[1]],
            max_xy_m: [o.bbox_max[0], o.bbox_max[1]],
        })
        .collect()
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
    Ok(Traversability::new(
        scene,
        &blocking_boxes(scene, map, cfg),
        &traj,
        cfg.robot_radius_m,
        cfg.trajectory_snap_m,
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
///    floor-standing objects, with the robot radius as clearance, connected to the trajectory.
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
/// 5. **Edges** ("when the straight-line path is collision-free"): every pair of nodes at most
///    `max_edge_length_m` apart whose segment passes [`Traversability::segment_clear`].
/// 6. **Bridging** ("additional nodes are inserted between neighbouring components"): while the
///    graph has several components, the shortest free-space path from the largest one to the
///    nearest node of another is walked, and bridge nodes are placed greedily at the farthest
///    path cell still in clear straight view of the previous node; their edges are added.
/// 7. **Snapshots, rooms and goals** (design.md §4.3 step 6): each node's distinctive visible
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
    let traj = trajectory_xy(map);
    let mut stats = PathGraphStats {
        navigable_cells: trav.navigable_count(),
        ..Default::default()
    };
    if stats.navigable_cells == 0 {
        return Err(PathGraphError::NoNavigableSpace {
            frames: map.frames.len(),
            snap_m: cfg.trajectory_snap_m,
            radius_m: cfg.robot_radius_m,
        });
    }
    let objects = ObjectIndex::new(&scene.objects, cfg.snapshot_range_m);
    let view_at = |cell: usize| {
        objects.visible_from(
            &trav,
            trav.center_of(cell),
            cfg.snapshot_range_m,
            cfg.sight_tolerance_m,
        )
    };
    let mut nodes = Nodes {
        kind: Vec::new(),
        cell: Vec::new(),
        view: Vec::new(),
        at_cell: vec![u32::MAX; trav.spec.len()],
    };

    // Step 2: doorway nodes.
    let door_cells: Vec<Option<usize>> = scene
        .doorways
        .iter()
        .map(|d| trav.nearest_navigable(d.center_xy_m, cfg.doorway_snap_m))
        .collect();
    let door_views: Vec<Vec<usize>> = door_cells
        .par_iter()
        .map(|c| c.map(view_at).unwrap_or_default())
        .collect();
    for (c, v) in door_cells.iter().zip(door_views) {
        match c {
            Some(c) => {
                if nodes.add(NavNodeKind::Doorway, *c, v).is_some() {
                    stats.doorway_nodes += 1;
                }
            }
            None => stats.doorways_unplaced += 1,
        }
    }

    // Step 3: trajectory nodes. Consecutive poses in one cell (turning on the spot) are one
    // place.
    let mut places: Vec<usize> = Vec::new();
    for p in &traj {
        let cell = trav
            .spec
            .cell_of(p[0], p[1])
            .map(|(x, y)| trav.spec.index(x, y))
            .filter(|&i| trav.navigable[i])
            .or_else(|| trav.nearest_navigable(*p, cfg.trajectory_snap_m));
        match cell {
            Some(c) if places.last() != Some(&c) => places.push(c),
            Some(_) => {}
            None => stats.poses_skipped += 1,
        }
    }
    stats.poses_skipped += map.frames.len() - traj.len();
    let place_views: Vec<Vec<usize>> = places.par_iter().map(|&c| view_at(c)).collect();
    let mut last: Option<usize> = None;
    for (&cell, view) in places.iter().zip(place_views) {
        if let Some(l) = last
            && (nodes.cell[l] == cell
                || view_similarity(&view, &nodes.view[l]) >= cfg.view_similarity_threshold)
        {
            continue;
        }
        // The view changed (or this is the first place): return to a similar node nearby, if
        // any (best similarity, then nearest, then lowest id), else add one.
        let here = trav.center_of(cell);
        let mut best: Option<(f64, f64, usize)> = None;
        for (i, &c) in nodes.cell.iter().enumerate() {
            let q = trav.center_of(c);
            let d = (q[0] - here[0]).hypot(q[1] - here[1]);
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
                stats.trajectory_nodes += 1;
                last = Some(i);
            }
            None => last = Some(nodes.at_cell[cell] as usize),
        }
    }

    // Step 4: free-space nodes.
    let rays = ((std::f64::consts::TAU * cfg.coverage_radius_m / trav.spec.resolution_m) * 1.5)
        .ceil()
        .max(8.0) as usize;
    let mut covered = vec![false; trav.spec.len()];
    let mark = |covered: &mut Vec<bool>, cells: &[usize]| {
        let marks: Vec<Vec<bool>> = cells
            .par_iter()
            .map(|&c| {
                let mut m = vec![false; trav.spec.len()];
                trav.mark_in_sight(trav.center_of(c), cfg.coverage_radius_m, rays, &mut m);
                m
            })
            .collect();
        for m in marks {
            for (a, b) in covered.iter_mut().zip(m) {
                *a |= b;
            }
        }
    };
    mark(&mut covered, &nodes.cell);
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
        stats.free_space_samples += count;
        let views: Vec<Vec<usize>> = samples.par_iter().map(|&c| view_at(c)).collect();
        // Greedy grouping: (first sample, members).
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (k, &c) in samples.iter().enumerate() {
            let p = trav.center_of(c);
            let g = groups.iter().position(|(first, _)| {
                let q = trav.center_of(samples[*first]);
                (q[0] - p[0]).hypot(q[1] - p[1]) <= cfg.group_radius_m
                    && view_similarity(&views[k], &views[*first]) >= cfg.group_similarity_threshold
                    && trav.segment_clear(q, p)
            });
            match g {
                Some(g) => groups[g].1.push(k),
                None => groups.push((k, vec![k])),
            }
        }
        let mut new_cells = Vec::new();
        for (_, members) in &groups {
            let n = members.len() as f64;
            let mean = members.iter().fold([0.0, 0.0], |s, &k| {
                let p = trav.center_of(samples[k]);
                [s[0] + p[0] / n, s[1] + p[1] / n]
            });
            if let Some(c) = trav.nearest_navigable(mean, cfg.group_radius_m)
                && nodes.at_cell[c] == u32::MAX
            {
                new_cells.push(c);
                nodes.add(NavNodeKind::FreeSpace, c, Vec::new());
                stats.free_space_nodes += 1;
            }
        }
        let new_views: Vec<Vec<usize>> = new_cells.par_iter().map(|&c| view_at(c)).collect();
        for (c, v) in new_cells.iter().zip(new_views) {
            nodes.view[nodes.at_cell[*c] as usize] = v;
        }
        mark(&mut covered, &new_cells);
    }

    // Step 5: edges.
    let mut edges = edges_among(&trav, &nodes.cell, 0, cfg.max_edge_length_m);

    // Step 6: bridging.
    let mut unreachable_from_main = false;
    loop {
        let comp = components(nodes.cell.len(), &edges);
        let count = comp.iter().copied().max().map_or(0, |m| m + 1);
        if count <= 1 || unreachable_from_main {
            stats.components = count;
            break;
        }
        let mut sizes = vec![0usize; count];
        for &c in &comp {
            sizes[c] += 1;
        }
        // Largest component; ties by lowest label (components are labelled by lowest node id).
        let main = (0..count)
            .max_by(|&a, &b| sizes[a].cmp(&sizes[b]).then(b.cmp(&a)))
            .unwrap_or(0);
        let sources: Vec<usize> = (0..nodes.cell.len())
            .filter(|&i| comp[i] == main)
            .map(|i| nodes.cell[i])
            .collect();
        let at_cell = &nodes.at_cell;
        let path = trav.shortest_path_to(&sources, |c| {
            at_cell[c] != u32::MAX && comp[at_cell[c] as usize] != main
        });
        let Some((path, _)) = path else {
            unreachable_from_main = true;
            continue;
        };
        let first_new = nodes.cell.len();
        let mut a = 0;
        let last_i = path.len() - 1;
        while a < last_i {
            let pa = trav.center_of(path[a]);
            // The farthest path cell in clear straight view (and edge range) of the anchor;
            // a few failures in a row end the scan (clearance is not monotone along a path).
            let mut j = a + 1;
            let mut misses = 0;
            for k in a + 1..=last_i {
                let pk = trav.center_of(path[k]);
                if (pk[0] - pa[0]).hypot(pk[1] - pa[1]) > cfg.max_edge_length_m {
                    break;
                }
                if trav.segment_clear(pa, pk) {
                    j = k;
                    misses = 0;
                } else {
                    misses += 1;
                    if misses > 8 {
                        break;
                    }
                }
            }
            if j < last_i
                && nodes
                    .add(NavNodeKind::Bridge, path[j], Vec::new())
                    .is_some()
            {
                stats.bridge_nodes += 1;
            }
            a = j;
        }
        let added = nodes.cell.len() - first_new;
        let new_views: Vec<Vec<usize>> = nodes.cell[first_new..]
            .par_iter()
            .map(|&c| view_at(c))
            .collect();
        for (k, v) in new_views.into_iter().enumerate() {
            nodes.view[first_new + k] = v;
        }
        if added == 0 {
            // The path joins two nodes in direct clear view but longer than an edge may be
            // (cannot happen: the scan stops at the edge length), or at the same cell: add the
            // edge from the path's ends directly.
            let (s, t) = (
                nodes.at_cell[path[0]] as usize,
                nodes.at_cell[path[last_i]] as usize,
            );
            let (ps, pt) = (trav.center_of(path[0]), trav.center_of(path[last_i]));
            edges.push(edge(s, t, ps, pt));
        } else {
            edges.extend(edges_among(
                &trav,
                &nodes.cell,
                first_new,
                cfg.max_edge_length_m,
            ));
        }
        edges.sort_by(|x, y| (x.a, x.b).cmp(&(y.a, y.b)));
        edges.dedup_by(|x, y| (x.a, x.b) == (y.a, y.b));
    }
    stats.edges = edges.len();
    stats.covered_cells = (0..trav.spec.len())
        .filter(|&i| trav.navigable[i] && covered[i])
        .count();

    // Step 7: snapshots, rooms, goals.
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
            let d = (c[0] - positions[i][0]).hypot(c[1] - positions[i][1]);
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
    let graph = PathGraph {
        nodes: graph_nodes,
        edges,
        object_goals: goal
            .into_iter()
            .map(|g| g.map(|(_, i)| NavNodeId(i as u32)))
            .collect(),
    };
    Ok((graph, stats))
}

fn edge(a: usize, b: usize, pa: [f64; 2], pb: [f64; 2]) -> NavEdge {
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    NavEdge {
        a: NavNodeId(a as u32),
        b: NavNodeId(b as u32),
        length_m: (pa[0] - pb[0]).hypot(pa[1] - pb[1]),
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
                        let d = (pos[i][0] - pos[j][0]).hypot(pos[i][1] - pos[j][1]);
                        if d <= max_len_m && trav.segment_clear(pos[i], pos[j]) {
                            out.push(edge(i, j, pos[i], pos[j]));
                        }
                    }
                }
            }
            out
        })
        .collect();
    edges.sort_by(|x, y| (x.a, x.b).cmp(&(y.a, y.b)));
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
    let mut out = vec![0; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        if label[r] == usize::MAX {
            label[r] = next;
            next += 1;
        }
        out[i] = label[r];
    }
    out
}
